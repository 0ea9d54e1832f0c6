"""The lean robot install: the extras a command needs agree with pyproject.toml, and a missing one is named."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from slider_stack.extras import EXTRAS

PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"
IMPORT_NAME = {"stable-baselines3": "stable_baselines3", "imageio-ffmpeg": "imageio_ffmpeg"}
# what the robot computer must not get from the base install
NOT_ON_THE_ROBOT = ("gymnasium", "matplotlib", "imageio", "imageio-ffmpeg", "scipy", "vqf", "torch",
                    "stable-baselines3", "tqdm")


def _names(reqs: list[str]) -> set[str]:
    return {re.split(r"[<>=\[ ;]", r, maxsplit=1)[0] for r in reqs if not r.startswith("slider-stack")}


def test_each_extras_modules_match_pyproject() -> None:
    extras = tomllib.loads(PYPROJECT.read_text())["project"]["optional-dependencies"]
    for extra, modules in EXTRAS.items():
        assert {IMPORT_NAME.get(n, n) for n in _names(extras[extra])} == set(modules), extra
    assert set(extras["all"][0].split("[")[1].rstrip("]").split(",")) == {*EXTRAS, "test"}


def test_the_base_install_is_lean() -> None:
    base = _names(tomllib.loads(PYPROJECT.read_text())["project"]["dependencies"])
    assert not base & set(NOT_ON_THE_ROBOT), base & set(NOT_ON_THE_ROBOT)


@pytest.mark.parametrize("argv, extra", [(["walk", "--seconds", "1"], "sim"), (["eval", "track", "--policy", "x"],
                                                                              "sim")])
def test_a_command_without_its_extra_names_it(argv: list[str], extra: str) -> None:
    # an absent package: None in sys.modules is how Python marks a module that cannot be imported
    code = ("import sys; sys.modules['gymnasium'] = None; from slider_stack.cli import main; "
            f"sys.exit(main({argv!r}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 2 and f"install slider-stack[{extra}]" in r.stderr, r.stderr
