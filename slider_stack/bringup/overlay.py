"""The calibration's files: a plain description overlay (``[[motors]]`` name and ``zero_offset``, which
``description.load(path, overlay=...)`` merges) and, beside it, the record the next start checks against."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from slider_stack.robot import description as D


def overlay_text(offsets: Mapping[str, float], header: str = "") -> str:
    """TOML text: one ``[[motors]]`` entry with ``zero_offset`` per calibrated motor."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    for name, off in offsets.items():
        if not math.isfinite(off):
            raise ValueError(f"calibration overlay: zero_offset of {name} is not finite ({off})")
        lines += ["", "[[motors]]", f'name = "{name}"', f"zero_offset = {off:.7f}"]
    return "\n".join(lines) + "\n"


def record_path(overlay: str | Path) -> Path:
    """Where the record of ``overlay`` lives: the same name, ``.json``."""
    return Path(overlay).with_suffix(".json")


def write_calibration(path: str | Path, offsets: Mapping[str, float], record: Mapping[str, Any],
                      header: str = "") -> Path:
    """Write the overlay and its record; returns the overlay's path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(overlay_text(offsets, header))
    record_path(p).write_text(json.dumps(dict(record), indent=1) + "\n")
    return p


def load_calibration(path: str | Path, robot: str | Path | None = None) -> tuple[D.RobotDescription, dict[str, Any]]:
    """The description with the overlay merged, and the record (FileNotFoundError naming what is missing)."""
    p = Path(path)
    rec = record_path(p)
    if not rec.exists():
        raise FileNotFoundError(f"calibration record {rec} does not exist (written by slider bringup calibrate "
                                f"beside {p.name})")
    record = json.loads(rec.read_text())
    for key in ("hung_readings", "methods"):
        if key not in record:
            raise ValueError(f"calibration record {rec}: missing {key!r}")
    return D.load(robot, overlay=p), record
