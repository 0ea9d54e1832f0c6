"""The pip extras a command needs beyond the robot's base install, and the error that names the one to install.

``pip install -e .`` is what the robot computer runs; the extras (pyproject.toml) only add. A command that needs
an extra says so with ``require("sim")`` before its work, and the CLI turns any missing module of an extra
into the same one-line error: ``slider walk: error: ... install slider-stack[sim]``.
"""

from __future__ import annotations

import importlib.util

# extra -> the modules it brings (the import names of its packages in pyproject.toml, the test checks they agree)
EXTRAS: dict[str, tuple[str, ...]] = {
    "sim": ("gymnasium", "scipy", "vqf", "imageio", "imageio_ffmpeg"),
    "viz": ("matplotlib", "imageio", "imageio_ffmpeg"),
    "train": ("torch", "stable_baselines3", "tensorboard", "onnx", "tqdm"),
    "sysid": ("cma", "pyarrow", "pandas", "scipy"),
}


class MissingExtra(ModuleNotFoundError):
    """A command needs a pip extra that is not installed; the message names it and how to install it."""

    def __init__(self, extra: str, missing: str) -> None:
        super().__init__(f"this command needs the {extra} extra ({missing} is not installed): "
                         f"install slider-stack[{extra}] (pip install -e \".[{extra}]\")", name=missing)
        self.extra = extra


def extra_of(module: str | None) -> str | None:
    """The first extra that brings ``module`` (a top-level import name), or None for a base or foreign one."""
    top = (module or "").split(".")[0]
    return next((e for e, mods in EXTRAS.items() if top in mods), None)


def require(extra: str) -> None:
    """Raise MissingExtra unless every module of ``extra`` can be imported (found, not imported: no cost)."""
    for mod in EXTRAS[extra]:
        if importlib.util.find_spec(mod) is None:
            raise MissingExtra(extra, mod)
