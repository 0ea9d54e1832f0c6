"""The twin as a miswired robot: what a lab's own build gets wrong, hidden in the emulated motors and the plant.

A ``Miswiring`` is the truth of one build, which the stack never reads (bring-up judges only from the motors'
replies, the IMU and the operator):

- ``offsets``: per motor, what its encoder reads at the description's zero minus the description's
  ``zero_offset`` (rad at the motor output); ``draw`` takes each within half a rotor turn (+-pi/gear);
- ``reversed``: motors mounted the other way round (the motor's frame is the description's times -1);
- ``swapped``: two motors of one bus whose CAN ids are exchanged (each answers to the other's id);
- ``silent``: motors that never answer (a loose connector, a dead driver);
- ``reply_length`` / ``firmware``: motors on another firmware (another reply length, other protocol ranges);
- ``stop_error``: per joint, the mechanical stops' error against the description's limits (lower, upper);
- ``rotor_turns``: a power cycle away from the calibration pose (the single-turn rotor encoder comes up a
  whole rotor turn away: 2*pi/gear at the output per turn);
- ``hung`` (the torso on a gantry, ``hang_height_m`` above its standing height, legs free) and ``jig`` (hip
  rolls, slides and feet held in a calibration jig at their nominal pose plus ``jig_error``, until the operator
  takes it off: hung legs would otherwise swing inward, their weight hangs 0.1 m outboard of the roll axes).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from slider_stack import config as C
from slider_stack.robot import description as D

JIG_JOINT_GROUPS = ("hip_roll", "slide", "foot_roll", "foot_pitch")


@dataclass(frozen=True)
class Miswiring:
    """The hidden faults of one build (see the module docstring); the default is a build that matches its file."""

    offsets: Mapping[str, float] = field(default_factory=dict)
    reversed: tuple[str, ...] = ()
    swapped: tuple[str, str] | None = None
    silent: tuple[str, ...] = ()
    reply_length: Mapping[str, int] = field(default_factory=dict)
    firmware: Mapping[str, str] = field(default_factory=dict)
    stop_error: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    rotor_turns: Mapping[str, int] = field(default_factory=dict)
    hung: bool = False
    hang_height_m: float = 0.5
    jig: bool = False
    jig_error: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.swapped is not None and (len(self.swapped) != 2 or self.swapped[0] == self.swapped[1]):
            raise ValueError(f"Miswiring.swapped: two different motor names, got {self.swapped!r}")
        for name, n in self.reply_length.items():
            if n not in (6, 7, 8):
                raise ValueError(f"Miswiring.reply_length[{name}]: 6, 7 or 8 bytes, got {n!r}")
        if not self.hang_height_m >= 0:
            raise ValueError(f"Miswiring.hang_height_m: >= 0 m, got {self.hang_height_m}")

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], source: str = "--miswire") -> Miswiring:
        """Build from a mapping (JSON) through the one config loader: unknown keys and wrong types refused, naming
        ``source`` and the key."""
        return C.parse(cls, raw, source)

    def check(self, desc: D.RobotDescription) -> None:
        """ValueError naming the entry if a motor or joint name is not the description's."""
        motors, joints = set(desc.motor_names), set(desc.joint_names)
        for key in ("offsets", "reply_length", "firmware", "rotor_turns"):
            for name in getattr(self, key):
                if name not in motors:
                    raise ValueError(f"Miswiring.{key}: unknown motor {name!r}; motors: {sorted(motors)}")
        for name in (*self.reversed, *self.silent, *(self.swapped or ())):
            if name not in motors:
                raise ValueError(f"Miswiring: unknown motor {name!r}; motors: {sorted(motors)}")
        if self.swapped is not None and desc.motor(self.swapped[0]).bus != desc.motor(self.swapped[1]).bus:
            raise ValueError(f"Miswiring.swapped: {self.swapped} are on different buses")
        for key in ("stop_error", "jig_error"):
            for name in getattr(self, key):
                if name not in joints:
                    raise ValueError(f"Miswiring.{key}: unknown joint {name!r}; joints: {sorted(joints)}")

    def offset(self, motor: D.Motor) -> float:
        """The motor's hidden offset now (rad at the output), rotor turns of the last power cycle included."""
        return self.offsets.get(motor.name, 0.0) + self.rotor_turns.get(motor.name, 0) * rotor_turn(motor)

    def sign(self, motor: D.Motor) -> float:
        """-1 for a reversed motor, else +1."""
        return -1.0 if motor.name in self.reversed else 1.0


def rotor_turn(motor: D.Motor) -> float:
    """One rotor turn at the output of ``motor`` (rad): 2*pi/gear."""
    return 2.0 * math.pi / motor.model.gear


def draw(desc: D.RobotDescription, seed: int, stop_error: float = 0.004, jig_error: float = 0.004,
         **changes: Any) -> Miswiring:
    """A random build: offsets within half a rotor turn per motor; stop errors up to ``stop_error`` (rad at the
    joint) on every hinge's stops; jig errors worth up to ``jig_error`` rad at the motors; hung, in the jig.
    ``changes`` replace fields (e.g. ``reversed=("right_pitch",)``)."""
    rng = np.random.default_rng(seed)
    offsets = {m.name: float(rng.uniform(-0.5, 0.5) * rotor_turn(m)) for m in desc.motors}
    stops = {j.name: (float(rng.uniform(-stop_error, stop_error)), float(rng.uniform(-stop_error, stop_error)))
             for j in desc.joints if j.kind == "hinge"}
    jig: dict[str, float] = {}
    for j in desc.joints:
        if j.group == "hip_roll":
            jig[j.name] = float(rng.uniform(-jig_error, jig_error))
        elif j.group == "slide":
            jig[j.name] = float(rng.uniform(-jig_error, jig_error)) * desc.slide_ratio
        elif j.group in ("foot_roll", "foot_pitch"):
            jig[j.name] = float(rng.uniform(-jig_error, jig_error)) / 5.0  # each crank moves about 2.4 + 1.3
            # times a foot angle: a fifth of the motor budget per foot joint keeps the crank error within it
    base = Miswiring(offsets=offsets, stop_error=stops, jig_error=jig, hung=True, jig=True)
    return Miswiring(**{**{f.name: getattr(base, f.name) for f in fields(base)}, **changes})


def from_options(desc: D.RobotDescription, miswire: str | None, seed: int | None,
                 power_cycle: tuple[str, ...] = ()) -> Miswiring | None:
    """The build the command-line options describe: ``miswire`` JSON (Miswiring keys), on top of a random build
    from ``seed`` (hung, in the jig) if given; ``power_cycle`` entries ``MOTOR[=TURNS]`` add rotor turns. None if
    no option is given."""
    if miswire is None and seed is None and not power_cycle:
        return None
    raw = json.loads(miswire) if miswire else {}
    given = Miswiring.from_dict(raw)
    mw = draw(desc, seed, **{k: getattr(given, k) for k in raw}) if seed is not None \
        else Miswiring.from_dict({"hung": True, "jig": True, **raw})
    turns = dict(mw.rotor_turns)
    for spec in power_cycle:
        name, _, k = spec.partition("=")
        turns[name] = int(k or 1)
    return Miswiring(**{**{f.name: getattr(mw, f.name) for f in fields(mw)}, "rotor_turns": turns})
