"""Per-model MIT-protocol ranges of the CubeMars AK series, with firmware variants.

The models in the robot description (SLIDER's AK80-80, AK10-9 and AK60-6) take their default ranges from it
(firmware ``"description"``): one source of truth. Other models, and other firmware releases of SLIDER's models,
come from the table below (the published CubeMars ranges; check them against your motor's firmware, which prints
its limits in the CubeMars tool).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from slider_stack.robot import description as D

DESCRIPTION_FIRMWARE = "description"


@dataclass(frozen=True)
class Ranges:
    """MIT-protocol ranges of one model and firmware: P in [-p_max, p_max] rad, V rad/s, T Nm, KP/KD in [0, max]."""

    model: str
    firmware: str
    p_max: float
    v_max: float
    t_max: float
    kp_max: float = 500.0
    kd_max: float = 5.0
    temperature_offset: float = 0.0  # deg C subtracted from the reply's temperature byte (40 on some firmwares)

    def __post_init__(self) -> None:
        for f in ("p_max", "v_max", "t_max", "kp_max", "kd_max"):
            val = getattr(self, f)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ValueError(f"Ranges({self.model}).{f}: must be a finite number > 0, got {val!r}")

    def as_dict(self) -> dict[str, float | str]:
        """The ranges as a plain dict (for JSON)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


# (p_max, v_max, t_max) per model and firmware; kp 0..500 and kd 0..5 on every model listed.
_TABLE: dict[str, dict[str, tuple[float, float, float]]] = {
    "AK80-80": {},
    "AK10-9": {"v1.1": (12.5, 50.0, 65.0)},
    "AK60-6": {"v1.1": (12.5, 45.0, 15.0)},
    "AK80-9": {"v1.1": (12.5, 50.0, 18.0)},
    "AK70-10": {"v1.1": (12.5, 50.0, 25.0)},
    "AK80-64": {"v1.1": (12.5, 8.0, 144.0)},
}


def known_models(desc: D.RobotDescription | None = None) -> list[str]:
    """Every model name with ranges: the description's models and the table's."""
    desc = desc or D.default()
    return sorted(set(desc.motor_models) | set(_TABLE))


def firmwares(model: str, desc: D.RobotDescription | None = None) -> list[str]:
    """The firmware variants known for ``model``, the default first."""
    desc = desc or D.default()
    out = [DESCRIPTION_FIRMWARE] if model in desc.motor_models else []
    out += list(_TABLE.get(model, {}))
    if not out:
        raise ValueError(f"unknown AK model {model!r}; known: {known_models(desc)}")
    return out


def ranges(model: str, firmware: str | None = None, desc: D.RobotDescription | None = None) -> Ranges:
    """The ranges of ``model`` on ``firmware`` (default: the description's values, else the first table entry)."""
    desc = desc or D.default()
    variants = firmwares(model, desc)
    fw = firmware or variants[0]
    if fw == DESCRIPTION_FIRMWARE and model in desc.motor_models:
        mm = desc.motor_models[model]
        return Ranges(model, fw, mm.p_max, mm.v_max, mm.t_max, mm.kp_max, mm.kd_max)
    if fw not in _TABLE.get(model, {}):
        raise ValueError(f"model {model}: unknown firmware {fw!r}; choose one of {variants}")
    p, v, t = _TABLE[model][fw]
    return Ranges(model, fw, p, v, t)


def motor_ranges(motor: D.Motor, firmware: str | None = None) -> Ranges:
    """The ranges of one described motor (its model's description values unless ``firmware`` names another)."""
    if firmware in (None, DESCRIPTION_FIRMWARE):
        mm = motor.model
        return Ranges(mm.name, DESCRIPTION_FIRMWARE, mm.p_max, mm.v_max, mm.t_max, mm.kp_max, mm.kd_max)
    p, v, t = _TABLE.get(motor.model.name, {}).get(firmware, (None, None, None))
    if p is None:
        raise ValueError(f"motor {motor.name} ({motor.model.name}): unknown firmware {firmware!r}")
    return Ranges(motor.model.name, firmware, p, v, t)
