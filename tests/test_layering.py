"""The map's boundaries (../shared/ARCHITECTURE.md) as a test: who may import whom, and no import cycles.

The import graph is read from the source (every ``import`` of ``slider_stack``, at module level or inside a
function: an import hidden in a function is still a dependency). A deliberately added back-edge fails it.
"""

from __future__ import annotations

import ast
import collections
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from import_scan import modules, targets  # noqa: E402  (tests/ is not a package)

PACKAGE = Path(__file__).resolve().parent.parent / "slider_stack"

# Lower layers never import these (a layer: the first folder under slider_stack/).
TOP = ("graph", "nodes", "twin", "eval")
# layer -> layers it must not import; "*" (with OWN) means: nothing of ours but the listed ones
FORBIDDEN: dict[str, tuple[str, ...]] = {
    **{layer: TOP for layer in ("hardware", "estimation", "policy", "control", "sim", "learn")},
    "graph": ("nodes", "twin", "eval", "learn", "sim", "bench", "sysid", "bringup"),
}
# layer -> the only layers of ours it may import (besides itself)
ONLY: dict[str, tuple[str, ...]] = {
    "config": (),
    "robot": ("config",),
    "kinematics": ("robot", "config"),
}
# The MuJoCo model (MJCF) and its renderer sit above the transmission, whose joint-space view of the motors'
# gains and rotor inertia they use; the rest of robot/ (the description, the terrain) imports only the loader.
ABOVE_KINEMATICS = ("slider_stack.robot.model", "slider_stack.robot.render")
# only the CLI shells, the twin itself and the benchmarks import ``twin/`` (and tests, which are not scanned)
TWIN_USERS = ("twin", "cli", "bench")


def _is_shell(mod: str) -> bool:
    """A CLI shell (``slider_stack.cli`` or any ``commands`` module): the top of the stack, it may import any
    layer (lazily: `slider --help` must stay light)."""
    return mod == "slider_stack.cli" or mod.rsplit(".", 1)[-1].endswith("commands")


def _resolve(name: str, mods: Mapping[str, Path]) -> str | None:
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """module -> the modules of ours it imports (anywhere in the file, TYPE_CHECKING blocks aside)."""
    mods = modules(root)
    graph: dict[str, set[str]] = collections.defaultdict(set)
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                and "TYPE_CHECKING" in ast.unparse(node.test) for n in ast.walk(node)}
        for node in ast.walk(tree):
            if id(node) in skip or not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for name in targets(node, mod, path):
                if name.split(".")[0] == root.name:
                    target = _resolve(name, mods)
                    if target and target != mod:
                        graph[mod].add(target)
    return graph


def _layer(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else ""


def violations(graph: Mapping[str, Iterable[str]]) -> list[str]:
    """Every import that crosses the map's boundaries, as 'a -> b (rule)'."""
    out = []
    for a, targets in sorted(graph.items()):
        la = _layer(a)
        for b in sorted(targets):
            lb = _layer(b)
            if lb == la or b == PACKAGE.name or _is_shell(a):
                continue
            if a in ABOVE_KINEMATICS:
                if lb not in ("config", "kinematics"):
                    out.append(f"{a} -> {b} (the robot's model imports only robot/, kinematics/, config/)")
            elif la == "kinematics" and b in ABOVE_KINEMATICS:
                out.append(f"{a} -> {b} (kinematics/ sits below the robot's model)")
            elif la in ONLY and lb not in ONLY[la]:
                out.append(f"{a} -> {b} ({la}/ may import only {ONLY[la] or 'the stdlib'})")
            elif lb in FORBIDDEN.get(la, ()):
                out.append(f"{a} -> {b} ({la}/ never imports {lb}/)")
            elif lb == "twin" and la not in TWIN_USERS:
                out.append(f"{a} -> {b} (only the CLI, graph files and tests import twin/)")
    return out


def cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The import cycles between files (strongly connected groups of more than one module)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan; the graph is a few hundred modules deep at most
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_stack_keeps_the_maps_boundaries() -> None:
    bad = violations(import_graph())
    assert not bad, "imports across the map's boundaries:\n" + "\n".join(bad)


def test_no_import_cycles_between_files() -> None:
    found = cycles(import_graph())
    assert not found, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in found)


@pytest.mark.parametrize("module, line, rule", [
    ("hardware/can/added.py", "from slider_stack.graph import node\n", "never imports graph/"),
    ("graph/added.py", "def f():\n    from slider_stack.nodes import policy\n", "never imports nodes/"),
    ("robot/added.py", "import slider_stack.kinematics.transmission\n", "may import only"),
    ("config/added.py", "from slider_stack.robot import description\n", "may import only"),
    ("sim/added.py", "from slider_stack.twin import plant\n", "never imports twin/"),
    ("estimation/added.py", "from ..eval import common\n", "never imports eval/"),
    ("kinematics/added.py", "from slider_stack.robot import model\n", "below the robot's model"),
    ("eval/added.py", "from slider_stack.twin import plant\n", "only the CLI"),
])
def test_an_added_back_edge_fails_the_check(tmp_path: Path, module: str, line: str, rule: str) -> None:
    root = tmp_path / "slider_stack"
    for d in ("hardware/can", "graph", "nodes", "robot", "kinematics", "config", "sim", "twin", "eval",
              "estimation"):
        (root / d).mkdir(parents=True, exist_ok=True)
        (root / d / "__init__.py").write_text("")
    for m in ("graph/node", "nodes/policy", "kinematics/transmission", "robot/description", "twin/plant",
              "eval/common", "robot/model"):
        (root / f"{m}.py").write_text("")
    (root / "robot" / "model.py").write_text("from slider_stack.kinematics import transmission\n")
    (root / "eval" / "commands.py").write_text("def f():\n    from slider_stack.twin import plant\n")
    assert not violations(import_graph(root))
    (root / module).write_text(line)
    bad = violations(import_graph(root))
    assert len(bad) == 1 and rule in bad[0], bad


def test_an_added_cycle_fails_the_check(tmp_path: Path) -> None:
    root = tmp_path / "slider_stack"
    (root / "sim").mkdir(parents=True)
    (root / "sim" / "a.py").write_text("from slider_stack.sim import b\n")
    (root / "sim" / "b.py").write_text("def f():\n    from slider_stack.sim import a\n")
    assert cycles(import_graph(root)) == [["slider_stack.sim.a", "slider_stack.sim.b"]]
