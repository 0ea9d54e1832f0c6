"""Shared pieces have one home each; a second definition elsewhere fails this test.

- quaternions: ``quat_*`` functions only in ``kinematics/quaternion.py``;
- the latency window: percentiles (p50/p99, one empty-case rule) only in ``latency.py``;
- the fall height: a number assigned to a ``fall_height`` / ``FALL_HEIGHT`` name only in ``sim/config.py``;
- the IMU noise model: ``class ImuNoise`` only in ``hardware/imu/noise.py``;
- the pty device base: ``openpty`` only in ``hardware/pty.py`` (the Pico and the slcan adapter subclass it);
- the service-thread owner: ``threading.Thread(...)`` only in ``service.py``.

``KNOWN`` lists second copies in files other issues own, to be folded in there (each names its owner); a new
copy anywhere else fails.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "slider_stack"

HOMES = {
    "quaternion": "kinematics/quaternion.py",
    "latency": "latency.py",
    "fall height": "sim/config.py",
    "IMU noise": "hardware/imu/noise.py",
    "pty device": "hardware/pty.py",
    "service thread": "service.py",
}
KNOWN: set[tuple[str, str]] = set()


def _is_number(node: ast.AST | None) -> bool:
    return isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value,
                                                                                                      bool)


def _pieces(tree: ast.AST) -> Iterator[str]:
    """The shared pieces a module defines."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.lstrip("_").startswith("quat_"):
            yield "quaternion"
        elif isinstance(node, ast.ClassDef) and node.name == "ImuNoise":
            yield "IMU noise"
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in ("percentile", "quantile", "nanpercentile")):
            yield "latency"
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "openpty":
            yield "pty device"
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "Thread":
            yield "service thread"
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [t.id if isinstance(t, ast.Name) else getattr(t, "attr", "") for t in targets]
            if _is_number(node.value) and any("fall" in n.lower() and "height" in n.lower() for n in names):
                yield "fall height"


def misplaced(root: Path = PACKAGE) -> list[str]:
    """'piece: file' for every definition of a shared piece outside its home (KNOWN aside)."""
    out = set()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        for piece in _pieces(ast.parse(path.read_text(), str(path))):
            if rel != HOMES[piece] and (piece, rel) not in KNOWN:
                out.add(f"{piece}: {rel} (its home is {HOMES[piece]})")
    return sorted(out)


def test_each_shared_piece_has_one_home() -> None:
    assert not misplaced(), "\n".join(misplaced())


@pytest.mark.parametrize("rel, text, piece", [
    ("twin/copy.py", "def quat_mul(a, b):\n    return a\n", "quaternion"),
    ("bench/copy.py", "import numpy as np\np99 = np.percentile([1.0], 99)\n", "latency"),
    ("twin/copy.py", "FALL_HEIGHT = 0.35\n", "fall height"),
    ("nodes/copy.py", "class P:\n    fall_height: float = 0.4\n", "fall height"),
    ("sim/copy.py", "class ImuNoise:\n    pass\n", "IMU noise"),
    ("twin/copy.py", "import os\nmaster, slave = os.openpty()\n", "pty device"),
    ("nodes/copy.py", "import threading\nt = threading.Thread(target=print)\n", "service thread"),
])
def test_a_second_copy_fails(tmp_path: Path, rel: str, text: str, piece: str) -> None:
    root = tmp_path / "slider_stack"
    for home in HOMES.values():
        (root / home).parent.mkdir(parents=True, exist_ok=True)
        (root / home).write_text((PACKAGE / home).read_text())
    assert misplaced(root) == []
    (root / rel).parent.mkdir(parents=True, exist_ok=True)
    (root / rel).write_text(text)
    assert misplaced(root) == [f"{piece}: {rel} (its home is {HOMES[piece]})"]
