"""Bring-up settings: what every motion may do (speed, torque, range), how to home, what to expect on the bus.

Everything is per motor model (``AK80-80``, ``AK10-9``, ``AK60-6``; motor side: rad, rad/s, Nm) or per joint
group, so a build with other motors adds a table entry instead of editing code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

from slider_stack import config as C
from slider_stack.robot import description as D


@dataclass(frozen=True)
class ModelLimits:
    """Bring-up bounds for one motor model (motor side).

    ``torque_nm``: no command's torque at the measured state exceeds it (kp, kd and feed-forward are scaled down
    together); ``speed``: faster than this aborts the run (rad/s); ``check_kp``/``check_kd``: the low gains of the
    direction check and of holding; ``check_amp``: the direction check's excursion (rad at the motor);
    ``home_speed``, ``home_kd``, ``home_torque``: homing with kp = 0 commands ``home_speed`` with ``home_kd`` and
    a feed-forward (integrated from the velocity error, so a leg is lifted at the commanded speed) capped at
    ``home_torque``: the stall torque is at most ``home_kd * home_speed + home_torque``.
    """

    torque_nm: float
    speed: float
    check_kp: float
    check_kd: float
    check_amp: float
    home_speed: float = 0.0
    home_kd: float = 0.0
    home_torque: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and v >= 0):
                raise ValueError(f"ModelLimits.{f.name}: a number >= 0, got {v!r}")
        if self.home_kd * self.home_speed + self.home_torque > self.torque_nm:
            raise ValueError(f"ModelLimits: homing stall torque {self.home_kd * self.home_speed + self.home_torque:.2f}"
                             f" Nm exceeds torque_nm {self.torque_nm}")


def _default_limits() -> dict[str, ModelLimits]:
    return {
        "AK80-80": ModelLimits(torque_nm=30.0, speed=1.0, check_kp=60.0, check_kd=3.0, check_amp=0.08,
                               home_speed=0.25, home_kd=5.0, home_torque=20.0),
        "AK10-9": ModelLimits(torque_nm=20.0, speed=1.5, check_kp=30.0, check_kd=2.0, check_amp=0.08,
                              home_speed=0.6, home_kd=3.0, home_torque=14.0),
        "AK60-6": ModelLimits(torque_nm=3.0, speed=6.0, check_kp=3.0, check_kd=0.2, check_amp=0.12),
    }


HomeMethod = Literal["stop_lower", "stop_upper", "jig"]


def _default_methods() -> dict[str, HomeMethod]:
    # hip pitch against its hard stop (backward, no jig); hip rolls, slides and feet from the calibration jig:
    # the slides' stops lie outside the +-12.5 rad protocol range at r = 0.0085 m/rad (the reply would saturate),
    # the ankle cranks' stops are not the feet's, and hung hip rolls swing inward (the leg's weight hangs 0.1 m
    # outboard of the roll axis) unless a spreader holds them
    return {"right_hip_pitch": "stop_upper", "left_hip_pitch": "stop_lower", "hip_roll": "jig", "slide": "jig",
            "foot": "jig"}


@dataclass(frozen=True)
class BringupConfig:
    """Bring-up settings (see the module docstring).

    ``limits``: per model; ``methods``: per joint (or group ``slide``/``foot``) how its motor's zero is found;
    ``reply_length``: the reply length the build's firmware sends (per model, else ``default_reply_length``);
    ``probe_ids``: the ids scanned on every bus; ``range_margin``: how far past its description limit a joint may
    go before the run aborts (rad or m at the joint); ``hang_tol``: how far a hung joint may sit from where the
    calibration left it (joint units; the rotor-turn check); ``jig_tol``: the same for jigged motors (motor rad);
    ``operator_timeout_s``: an unanswered question disables the motors; ``rate_hz``: the command rate;
    ``stale_ticks``: an enabled motor silent this long aborts; ``imu_still``: the gyro (rad/s) and tilt (rad)
    beyond which the torso is not hung still; ``stand_s``: the soft start's duration.
    """

    limits: Mapping[str, ModelLimits] = field(default_factory=_default_limits)
    methods: Mapping[str, HomeMethod] = field(default_factory=_default_methods)
    reply_length: Mapping[str, int] = field(default_factory=dict)
    default_reply_length: int = 8
    probe_ids: tuple[int, ...] = tuple(range(1, 128))
    range_margin: float = field(default=0.04, metadata=C.bounds(gt=0, le=0.05))
    hang_tol: Mapping[str, float] = field(default_factory=lambda: {"hip_roll": 0.025, "hip_pitch": 0.05})
    jig_tol: float = 0.02
    operator_timeout_s: float = field(default=120.0, metadata=C.bounds(gt=0))
    rate_hz: float = field(default=100.0, metadata=C.bounds(ge=10.0, le=1000.0))
    stale_ticks: int = field(default=10, metadata=C.bounds(ge=1))
    imu_still: tuple[float, float] = (0.15, 0.2)
    home_timeout_s: float = 15.0
    stall_s: float = 0.3
    stand_s: float = 3.0
    # the direction check's excursion per joint group where the model's check_amp would not show (joint units)
    check_amp_joint: Mapping[str, float] = field(default_factory=lambda: {"slide": 0.01})

    def __post_init__(self) -> None:  # the ranges a direct construction skips (the loader checks them by key)
        if not 10.0 <= self.rate_hz <= 1000.0:
            raise ValueError(f"BringupConfig.rate_hz: 10..1000 Hz, got {self.rate_hz}")
        if not 0 < self.range_margin <= 0.05:
            raise ValueError(f"BringupConfig.range_margin: in (0, 0.05], got {self.range_margin}")
        for k, m in self.methods.items():
            if m not in ("stop_lower", "stop_upper", "jig"):
                raise ValueError(f"BringupConfig.methods[{k}]: stop_lower, stop_upper or jig, got {m!r}")

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], source: str = "<bring-up config>") -> BringupConfig:
        """Build from a mapping (a TOML/JSON/YAML file's, ``source`` its name) through the one config loader: unknown
        keys, types and ranges refused naming ``source`` and the key; a ``limits`` table of a shipped model changes
        only the values it names."""
        d = dict(raw)
        if isinstance(d.get("limits"), Mapping):
            shipped = {k: asdict(v) for k, v in _default_limits().items()}
            d["limits"] = {**shipped, **{m: {**shipped.get(m, {}), **lim} if isinstance(lim, Mapping) else lim
                                         for m, lim in d["limits"].items()}}
        return C.parse(cls, d, source)

    def model_limits(self, motor: D.Motor) -> ModelLimits:
        """The limits of ``motor``'s model; ValueError naming the model if the table lacks it."""
        try:
            return self.limits[motor.model.name]
        except KeyError:
            raise ValueError(f"BringupConfig.limits: no entry for model {motor.model.name} (motor {motor.name}); "
                             f"have {sorted(self.limits)}") from None

    def method(self, motor: D.Motor) -> HomeMethod:
        """How ``motor``'s zero is found: by joint name, else by its role's group (slide, foot)."""
        if motor.joint in self.methods:
            return self.methods[motor.joint]
        group = "foot" if motor.role == "ankle" else "slide" if motor.role == "slide" else motor.joint.split("_", 1)[1]
        if group in self.methods:
            return self.methods[group]
        raise ValueError(f"BringupConfig.methods: no method for motor {motor.name} (joint {motor.joint})")

    def check_amp(self, motor: D.Motor, desc: D.RobotDescription) -> float:
        """The direction check's excursion of ``motor`` (motor rad)."""
        group = motor.joint.split("_", 1)[1] if motor.role != "ankle" else "foot"
        if group in self.check_amp_joint:
            return self.check_amp_joint[group] / (desc.slide_ratio if motor.role == "slide" else 1.0)
        return self.model_limits(motor).check_amp

    def expected_reply_length(self, motor: D.Motor) -> int:
        """The reply length ``motor``'s firmware should send."""
        return int(self.reply_length.get(motor.model.name, self.default_reply_length))
