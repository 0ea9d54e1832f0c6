"""Imports sit at the top of their module; only an optional or heavy one may wait inside a function.

A function-level import is allowed when what it imports is heavy: a package of ``HEAVY`` (a pip extra the robot's
base install lacks, or a base package a command must run without, so that `slider --help` and the lean commands
stay light), or a module of ours whose top-level imports reach one; and only when the module does not load that
package at its top already (then the wait buys nothing). ``if TYPE_CHECKING:`` blocks are not imports.
``KNOWN`` lists the function-level imports in files other issues own, to be moved there (each names its owner).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from import_scan import modules, targets  # noqa: E402  (tests/ is not a package)

PACKAGE = Path(__file__).resolve().parent.parent / "slider_stack"

# top-level package -> why an import of it may wait inside a function
HEAVY: dict[str, str] = {
    **dict.fromkeys(("torch", "stable_baselines3", "tensorboard", "onnx", "tqdm"), "the train extra"),
    **dict.fromkeys(("gymnasium", "scipy", "vqf", "imageio", "imageio_ffmpeg"), "the sim extra"),
    **dict.fromkeys(("matplotlib", "PIL"), "the viz extra (PIL comes with matplotlib and imageio)"),
    **dict.fromkeys(("cma", "pyarrow", "pandas"), "the sysid extra"),
    "mpremote": "the pico extra",
    **dict.fromkeys(("evdev", "pygame"), "a gamepad backend, in no extra: the node says which to install"),
    "mujoco": "base, but the CAN, IMU and bring-up commands run without the simulator",
    "onnxruntime": "base, but only the policy loads it; not on `slider --help`",
    "cyclonedds": "base, but only the node graph needs DDS; not on `slider --help`",
    **dict.fromkeys(("mcap", "foxglove"), "base, but only recording and the live view need them"),
    "can": "base (python-can, 0.2 s to import), but the IMU, sim and policy commands run without it",
}
# (file under slider_stack/, imported module) for function-level imports another issue folds in
KNOWN_OWNER = "issue 20 owns estimation/"
KNOWN: set[tuple[str, str]] = set()  # empty: issue 20 moved estimation/walks.py's to the top


def _is_type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _imports(tree: ast.AST) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
    """Every import statement outside ``if TYPE_CHECKING:``, with whether it sits inside a function."""
    def walk(node: ast.AST, in_function: bool) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, in_function
            yield from walk(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                                     ast.Lambda)))
    yield from walk(tree, False)


def _ours(name: str, mods: Mapping[str, Path]) -> list[str]:
    """The modules of ours that importing ``name`` runs: the longest module prefix and the packages above it."""
    while name and name not in mods:
        name = name.rpartition(".")[0]
    parts = name.split(".") if name else []
    return [m for m in (".".join(parts[:i]) for i in range(1, len(parts) + 1)) if m in mods]


def heavy_modules(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module of ours -> the heavy packages its top-level imports load (directly or through our modules)."""
    mods = modules(root)
    edges: dict[str, set[str]] = {}
    heavy: dict[str, set[str]] = {}
    for mod, path in mods.items():
        edges[mod], heavy[mod] = set(), set()
        for node, in_function in _imports(ast.parse(path.read_text(), str(path))):
            if in_function:
                continue
            for name in targets(node, mod, path):
                top = name.split(".")[0]
                if top == root.name:
                    edges[mod].update(m for m in _ours(name, mods) if m != mod)
                elif top in HEAVY and not (isinstance(node, ast.ImportFrom) and node.level):
                    heavy[mod].add(top)
    changed = True
    while changed:  # a fixed point over the import graph (a few hundred modules)
        changed = False
        for mod, deps in edges.items():
            for d in deps:
                if not heavy[d] <= heavy[mod]:
                    heavy[mod] |= heavy[d]
                    changed = True
    return heavy


def function_level_imports(root: Path = PACKAGE) -> Iterator[tuple[str, int, str, str | None]]:
    """(file under root, line, imported name, why it may wait) for each function-level import; why is None when
    it loads no heavy package that the module's own top-level imports do not load already."""
    mods = modules(root)
    heavy = heavy_modules(root)
    for mod, path in sorted(mods.items()):
        rel = path.relative_to(root).as_posix()
        for node, in_function in _imports(ast.parse(path.read_text(), str(path))):
            if not in_function:
                continue
            for name in targets(node, mod, path):
                top = name.split(".")[0]
                if top == root.name:
                    ours = _ours(name, mods)
                    brings = heavy[ours[-1]] if ours else set()
                else:
                    brings = {top} & set(HEAVY)
                new = sorted(brings - heavy[mod])
                yield rel, node.lineno, name, ", ".join(new) or None


def misplaced_imports(root: Path = PACKAGE) -> list[str]:
    """'file:line name' for every function-level import of something light (KNOWN aside)."""
    return [f"{rel}:{line} {name}" for rel, line, name, why in function_level_imports(root)
            if why is None and (rel, name) not in KNOWN]


def test_imports_sit_at_the_top_of_their_module() -> None:
    bad = misplaced_imports()
    assert not bad, "function-level imports of light modules (move them to the top):\n" + "\n".join(bad)


def test_known_function_level_imports_are_still_there() -> None:
    # a KNOWN entry whose import has moved to the top is removed from KNOWN, so the list only shrinks
    found = {(rel, name) for rel, _, name, why in function_level_imports() if why is None}
    assert KNOWN <= found, f"moved, drop from KNOWN ({KNOWN_OWNER}): {sorted(KNOWN - found)}"


LIGHT = "import json\n"
HEAVY_MODULE = "import mujoco\n"


@pytest.mark.parametrize("text, expected", [
    ("def f():\n    import json\n    return json\n", ["sim/a.py:2 json"]),
    ("class C:\n    def f(self):\n        from os import path\n", ["sim/a.py:3 os.path"]),
    ("def f():\n    from slider_stack.sim import light\n", ["sim/a.py:2 slider_stack.sim.light"]),
    ("def f():\n    from . import light\n", ["sim/a.py:2 slider_stack.sim.light"]),
    ("def f():\n    import mujoco\n", []),
    ("def f():\n    from torch import nn\n", []),
    ("def f():\n    from slider_stack.sim import heavy\n", []),  # heavy.py imports mujoco at its top
    ("def f():\n    from slider_stack.sim.via import x\n", []),  # via.py reaches mujoco through heavy.py
    ("import mujoco\n\ndef f():\n    from slider_stack.sim import heavy\n", ["sim/a.py:4 slider_stack.sim.heavy"]),
    ("from slider_stack.sim import via\n\ndef f():\n    import mujoco\n", ["sim/a.py:4 mujoco"]),
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import json\n", []),
    ("import json\n\ndef f():\n    return json\n", []),
])
def test_a_function_level_import_of_a_light_module_fails(tmp_path: Path, text: str, expected: list[str]) -> None:
    root = tmp_path / "slider_stack"
    (root / "sim").mkdir(parents=True)
    for name, body in {"__init__": "", "light": LIGHT, "heavy": HEAVY_MODULE,
                       "via": "from slider_stack.sim import heavy\nx = 1\n"}.items():
        (root / "sim" / f"{name}.py").write_text(body)
    (root / "__init__.py").write_text("")
    assert misplaced_imports(root) == []
    (root / "sim" / "a.py").write_text(text)
    assert misplaced_imports(root) == expected


# heavy packages `slider --help` still loads, each with its reason and owner (the list only shrinks)
KNOWN_ON_HELP = {
    # `import slider_stack` registers the Gymnasium ids so that gym.make("slider_stack:Slider-Walk-v0") works;
    # folding it needs another id prefix (a module that registers on import): issue 22, for the lead to decide
    "gymnasium",
}


def test_help_loads_no_heavy_package() -> None:
    code = ("import sys\nfrom slider_stack.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            f"print('LOADED', sorted({{m.split('.')[0] for m in sys.modules}} & set({sorted(HEAVY)!r})))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(ast.literal_eval(r.stdout.rsplit("LOADED", 1)[1].strip()))
    assert loaded <= KNOWN_ON_HELP, f"`slider --help` loads {sorted(loaded - KNOWN_ON_HELP)}"
