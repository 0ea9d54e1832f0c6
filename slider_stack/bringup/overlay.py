"""The calibration's files: a plain description overlay (``[[motors]]`` name and ``zero_offset``, which
``description.load(path, overlay=...)`` merges), beside it the record the next start checks against, and the
whole description with the overlay merged (``NAME.robot.toml``, for ``slider --robot FILE``)."""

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


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list) and all(not isinstance(x, (dict, list)) for x in v):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise ValueError(f"description TOML: cannot write {type(v).__name__} {v!r}")


def _table(d: Mapping[str, Any], prefix: str, out: list[str]) -> None:
    for k, v in d.items():
        if not isinstance(v, Mapping) and not (isinstance(v, list) and v and isinstance(v[0], Mapping)):
            out.append(f"{k} = {_value(v)}")
    for k, v in d.items():
        name = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping):
            out += ["", f"[{name}]"]
            _table(v, name, out)
        elif isinstance(v, list) and v and isinstance(v[0], Mapping):
            for item in v:
                out += ["", f"[[{name}]]"]
                _table(item, name, out)


def description_text(overlay: str | Path, robot: str | Path | None = None, header: str = "") -> str:
    """The whole description with the overlay merged, as TOML (for ``slider --robot FILE``)."""
    raw = D.merge_overlay(D._read_toml(Path(robot) if robot else D.default_path()), D._read_toml(Path(overlay)))
    out = [f"# {h}" for h in header.splitlines()]
    _table(raw, "", out)
    return "\n".join(out) + "\n"


def robot_path(overlay: str | Path) -> Path:
    """Where the merged description of ``overlay`` is written: ``NAME.robot.toml``."""
    p = Path(overlay)
    return p.with_name(p.stem + ".robot.toml")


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
    robot_path(p).write_text(description_text(p, record.get("robot"), f"the description with {p.name} merged "
                                              "(slider --robot THIS walk ...)"))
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
