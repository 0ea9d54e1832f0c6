"""The calibration's files, both read through the one config loader (slider_stack/config):

- the overlay (``calibration.toml``): a description that ``extends`` the one calibrated and sets each motor's
  ``zero_offset`` in a ``[[motors]]`` entry keyed by its name; ``slider --robot FILE walk`` loads it as it is, and
  an unknown motor or key, a wrong type or an offset outside the model's range is refused naming the file and key;
- beside it the record the next start checks against (``calibration.json``, a :class:`CalibrationRecord`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from slider_stack import config as C
from slider_stack.bringup.config import HomeMethod
from slider_stack.robot import description as D


@dataclass(frozen=True)
class CalibrationRecord:
    """What calibrate saw, per motor name: the hung pose's readings at the end (``hung_readings``, motor rad: the
    rotor-turn check of every start), how each zero was found (``methods``), the joint references (``references``),
    the homed motors' stop readings (``stops``), the offsets of the description calibrated (``description_offsets``)
    and that description's path (``robot``; None: the shipped one)."""

    hung_readings: Mapping[str, float]
    methods: Mapping[str, HomeMethod]
    references: Mapping[str, float] = field(default_factory=dict)
    stops: Mapping[str, float] = field(default_factory=dict)
    description_offsets: Mapping[str, float] = field(default_factory=dict)
    robot: str | None = None


def overlay_text(offsets: Mapping[str, float], extends: str, header: str = "") -> str:
    """TOML text: ``extends`` the description, one ``[[motors]]`` entry with ``zero_offset`` per motor."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines.append(f"extends = {json.dumps(extends)}")
    for name, off in offsets.items():
        if not math.isfinite(off):
            raise ValueError(f"calibration overlay: zero_offset of {name} is not finite ({off})")
        lines += ["", "[[motors]]", f'name = "{name}"', f"zero_offset = {off:.7f}"]
    return "\n".join(lines) + "\n"


def _extends(overlay: Path, robot: Path) -> str:
    """How the overlay names its description: relative to the overlay where both share a folder below the root
    (a checkout moves whole), else absolute."""
    a, b = overlay.parent.resolve(), robot.resolve()
    return os.path.relpath(b, a) if os.path.commonpath([a, b]) != os.sep else str(b)


def record_path(overlay: str | Path) -> Path:
    """Where the record of ``overlay`` lives: the same name, ``.json``."""
    return Path(overlay).with_suffix(".json")


def write_calibration(path: str | Path, offsets: Mapping[str, float], record: Mapping[str, Any],
                      header: str = "") -> Path:
    """Write the overlay (over ``record["robot"]``, else the shipped description) and its record, and load both
    back (a file the next step could not read is refused now); returns the overlay's path."""
    p = Path(path)
    robot = Path(record.get("robot") or D.default_path())
    if robot.resolve() == p.resolve():
        raise ValueError(f"calibrate against the description, not the overlay it writes ({p}): drop --robot or "
                         "name the description the overlay extends")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(overlay_text(offsets, _extends(p, robot), header))
    record_path(p).write_text(json.dumps(dict(record), indent=1) + "\n")
    load_calibration(p)
    return p


def load_calibration(path: str | Path) -> tuple[D.RobotDescription, dict[str, Any]]:
    """The calibrated description (the overlay over the description it extends) and the record, as a dict;
    FileNotFoundError naming what is missing, ConfigError naming the file and key of anything refused."""
    p = Path(path)
    rec = record_path(p)
    if not rec.exists():
        raise FileNotFoundError(f"calibration record {rec} does not exist (written by slider bringup calibrate "
                                f"beside {p.name})")
    desc = D.load(p)
    record = C.load(CalibrationRecord, rec)
    for table in ("hung_readings", "methods", "references", "stops", "description_offsets"):
        for name in getattr(record, table):
            if name not in desc.motor_names:
                near = C.did_you_mean(name, desc.motor_names)
                raise C.ConfigError(str(rec), f"{table}.{name}",
                                    f"unknown motor{near}; motors: {', '.join(desc.motor_names)}")
    return desc, {k: dict(v) if isinstance(v, Mapping) else v for k, v in dataclasses.asdict(record).items()}
