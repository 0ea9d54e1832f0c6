"""The typed robot description: the one source of truth for every SLIDER number.

Loaded from TOML (``robot/slider.toml`` ships with the package) and validated on load; every error names the
offending field. Everything else (model, transmission, hardware, env, deployment) reads these objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Literal, Mapping

from slider_stack import config as C

Vec3 = tuple[float, float, float]

JOINT_GROUPS = ("hip_roll", "hip_pitch", "slide", "foot_roll", "foot_pitch")
SIDES = ("right", "left")
BODIES = ("torso", "pitch_casing", "slide_casing", "leg_rod", "foot_pitch_link", "foot")
MOTOR_ROLES = ("direct", "slide", "ankle")


class DescriptionError(C.ConfigError):
    """A robot description file is missing a field or holds an invalid value; the message names the file and
    field."""

    def __init__(self, reason: str, source: str = "", key: str = "") -> None:
        if source:
            super().__init__(source, key, reason)
        else:
            ValueError.__init__(self, reason)
            self.source, self.key, self.reason = source, key, reason


JOINT_FIT_FIELDS = ("kp", "kd", "armature", "damping", "frictionloss")


@dataclass(frozen=True)
class JointFit:
    """Joint-space values fitted by `slider sysid fit` (SI, joint side); None keeps the derived/passive value.

    kp (N m/rad or N/m), kd (N m s/rad or N s/m) replace the gains the motors and transmission imply; armature
    (kg m^2 or kg) replaces the reflected rotor inertia; damping and frictionloss replace the ``[passive]`` group
    values for this joint only.
    """

    kp: float | None = field(default=None, metadata=C.bounds(gt=0))
    kd: float | None = field(default=None, metadata=C.bounds(ge=0))
    armature: float | None = field(default=None, metadata=C.bounds(ge=0))
    damping: float | None = field(default=None, metadata=C.bounds(ge=0))
    frictionloss: float | None = field(default=None, metadata=C.bounds(ge=0))


@dataclass(frozen=True)
class Joint:
    """One joint: name (``<side>_<group>``), hinge or slide, origin in its parent (m), axis, limits, nominal."""

    name: str
    kind: Literal["hinge", "slide"]
    origin: Vec3
    axis: Vec3
    limits: tuple[float, float]
    nominal: float
    fitted: JointFit = JointFit()

    @property
    def side(self) -> str:
        """``right`` or ``left``."""
        return self.name.split("_", 1)[0]

    @property
    def group(self) -> str:
        """The joint group (one of JOINT_GROUPS), e.g. ``hip_roll``."""
        return self.name.split("_", 1)[1]


@dataclass(frozen=True)
class MotorModel:
    """An AK-series model: MIT protocol ranges, gear ratio, rotor inertia (kg m^2 at the rotor)."""

    name: str
    p_max: float = field(metadata=C.bounds(gt=0))
    v_max: float = field(metadata=C.bounds(gt=0))
    t_max: float = field(metadata=C.bounds(gt=0))
    kp_max: float = field(metadata=C.bounds(gt=0))
    kd_max: float = field(metadata=C.bounds(gt=0))
    gear: float = field(metadata=C.bounds(gt=0))
    rotor_inertia: float = field(metadata=C.bounds(ge=0))

    @property
    def armature(self) -> float:
        """Rotor inertia reflected to the output shaft (kg m^2)."""
        return self.rotor_inertia * self.gear**2


@dataclass(frozen=True)
class Motor:
    """One actuator: model, bus, CAN id, what it drives, mounting direction, zero offset, motor-side gains."""

    name: str
    model: MotorModel
    bus: str
    can_id: int
    role: Literal["direct", "slide", "ankle"]
    joint: str  # a joint name, or "<side>_foot" for the ankle pair
    direction: int
    zero_offset: float
    kp: float
    kd: float
    linkage_y_sign: int = 0

    @property
    def side(self) -> str:
        """``right`` or ``left``."""
        return self.joint.split("_", 1)[0]


@dataclass(frozen=True)
class AnkleLinkage:
    """Parallel ankle linkage geometry in the ankle frame (mm); y of A and C0 is mirrored per motor."""

    crank_pivot_mm: Vec3
    rod_foot_mm: Vec3
    crank_mm: float
    rod_mm: float
    motor_limits: tuple[float, float]


@dataclass(frozen=True)
class Foot:
    """Foot contact rectangle (m) with four pads at its corners, sole below the ankle centre."""

    length: float
    width: float
    sole_below_ankle: float
    pad_radius: float
    friction: float


@dataclass(frozen=True)
class Torso:
    """Torso box size and its centre in the base frame (m), for the collision-free visual geom."""

    size: Vec3
    center: Vec3


@dataclass(frozen=True)
class Inertial:
    """A body's mass (kg), centre of mass (m, body frame) and principal inertia (kg m^2)."""

    mass: float
    com: Vec3
    inertia: Vec3


@dataclass(frozen=True)
class RobotDescription:
    """The whole robot. ``joints`` and ``motors`` are in the report's order (right leg, then left)."""

    name: str
    mass_set: Literal["measured", "cad"]
    slide_ratio: float
    motor_rate_hz: float
    policy_rate_hz: float
    physics_dt: float
    joints: tuple[Joint, ...]
    motors: tuple[Motor, ...]
    motor_models: Mapping[str, MotorModel]
    ankle: AnkleLinkage
    foot: Foot
    torso: Torso
    damping: Mapping[str, float]
    frictionloss: Mapping[str, float]
    masses: Mapping[str, Mapping[str, Inertial]] = field(repr=False)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in order."""
        return tuple(j.name for j in self.joints)

    @property
    def motor_names(self) -> tuple[str, ...]:
        """Motor names in order."""
        return tuple(m.name for m in self.motors)

    def joint(self, name: str) -> Joint:
        """The joint called ``name``; KeyError names the known joints."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"no joint {name!r}; joints are {self.joint_names}")

    def motor(self, name: str) -> Motor:
        """The motor called ``name``."""
        for m in self.motors:
            if m.name == name:
                return m
        raise KeyError(f"no motor {name!r}; motors are {self.motor_names}")

    def inertials(self, mass_set: str | None = None) -> Mapping[str, Inertial]:
        """Body inertials of one mass set (default: the description's ``mass_set``)."""
        key = mass_set or self.mass_set
        if key not in self.masses:
            raise DescriptionError(f"mass_set: unknown {key!r}, choose one of {sorted(self.masses)}")
        return self.masses[key]

    def total_mass(self, mass_set: str | None = None) -> float:
        """Total robot mass (kg): torso plus both legs."""
        m = self.inertials(mass_set)
        return m["torso"].mass + 2 * sum(m[b].mass for b in BODIES if b != "torso")

    @property
    def joint_lower(self) -> tuple[float, ...]:
        """Lower joint limits in joint order."""
        return tuple(j.limits[0] for j in self.joints)

    @property
    def joint_upper(self) -> tuple[float, ...]:
        """Upper joint limits in joint order."""
        return tuple(j.limits[1] for j in self.joints)

    @property
    def nominal_pose(self) -> tuple[float, ...]:
        """The nominal standing joint positions in joint order."""
        return tuple(j.nominal for j in self.joints)

    @property
    def substeps(self) -> int:
        """Physics steps per policy step."""
        return int(round(1.0 / (self.policy_rate_hz * self.physics_dt)))

    def with_overrides(self, **changes: Any) -> "RobotDescription":
        """A copy with top-level fields replaced (e.g. ``mass_set="cad"``), validated again."""
        out = replace(self, **changes)
        _validate(out)
        return out


# ----------------------------------------------------------------------------------------------- loading


def default_path() -> Path:
    """Path of the shipped SLIDER description."""
    return Path(str(resources.files("slider_stack.robot").joinpath("slider.toml")))


# the named lists a child (``extends``) or an overlay changes entry by entry and may not add to
NAMED = ("joints", "motors")


def load(path: str | Path | None = None, overlay: str | Path | None = None) -> RobotDescription:
    """Load and validate a description (default: the shipped SLIDER); ``overlay`` is a TOML merged on top.

    A file may ``extends = "parent.toml"`` (the config loader's rule; ``[[joints]]``/``[[motors]]`` merge by
    name): a calibration overlay that extends its description is itself a description (``slider --robot FILE``).
    Raises DescriptionError naming the file and field on any missing, unknown or invalid value,
    FileNotFoundError for a missing file.
    """
    p = Path(path) if path is not None else default_path()
    raw = _read_toml(p)
    source = str(p)
    if overlay is not None:
        ov = _read_toml(Path(overlay))
        try:
            C.check_partial(_File, ov, str(overlay))
        except C.ConfigError as e:
            raise DescriptionError(e.reason, e.source, e.key) from None
        raw = merge_overlay(raw, ov, str(overlay))
        source = f"{p} with overlay {overlay}"
    return from_dict(raw, source=source)


def _read_toml(p: Path) -> dict[str, Any]:
    if not p.exists():
        raise FileNotFoundError(f"robot description {p} does not exist")
    try:
        return C.read(p, by_name=NAMED, closed=NAMED)
    except C.ConfigError as e:
        raise DescriptionError(e.reason, e.source, e.key) from None


def merge_overlay(base: Mapping[str, Any], overlay: Mapping[str, Any], source: str = "<overlay>") -> dict[str, Any]:
    """An overlay merged into a raw description dict (the config loader's merge: tables key by key, ``[[joints]]``
    and ``[[motors]]`` entry by entry by name, an unknown name refused naming ``source`` and the entry)."""
    try:
        return C.merge(base, overlay, source, by_name=NAMED, closed=NAMED)
    except C.ConfigError as e:
        raise DescriptionError(e.reason, e.source, e.key) from None


@dataclass(frozen=True)
class _MotorEntry:
    """A ``[[motors]]`` table as written (``model`` names a ``[motor_models]`` entry)."""

    name: str
    model: str
    bus: str
    can_id: int = field(metadata=C.bounds(ge=1, le=255))  # an MIT reply carries the id in one byte
    role: Literal["direct", "slide", "ankle"]
    joint: str
    direction: Literal[-1, 1]
    zero_offset: float
    kp: float = field(metadata=C.bounds(ge=0))
    kd: float = field(metadata=C.bounds(ge=0))
    linkage_y_sign: Literal[-1, 0, 1] = 0


@dataclass(frozen=True)
class _Groups:
    """One value per joint group (the ``[passive]`` tables)."""

    hip_roll: float = field(metadata=C.bounds(ge=0))
    hip_pitch: float = field(metadata=C.bounds(ge=0))
    slide: float = field(metadata=C.bounds(ge=0))
    foot_roll: float = field(metadata=C.bounds(ge=0))
    foot_pitch: float = field(metadata=C.bounds(ge=0))


@dataclass(frozen=True)
class _Passive:
    damping: _Groups
    frictionloss: _Groups


@dataclass(frozen=True)
class _Body:
    """One body of a mass set; a set other than ``cad`` may leave out com (the CAD one) and inertia (scaled)."""

    mass: float = field(metadata=C.bounds(gt=0))
    com: Vec3 | None = None
    inertia: Vec3 | None = field(default=None, metadata=C.bounds(gt=0))


@dataclass(frozen=True)
class _Bodies:
    torso: _Body
    pitch_casing: _Body
    slide_casing: _Body
    leg_rod: _Body
    foot_pitch_link: _Body
    foot: _Body


@dataclass(frozen=True)
class _File:
    """A description file as written; ``from_dict`` turns it into a RobotDescription."""

    name: str
    mass_set: str
    slide_ratio: float = field(metadata=C.bounds(gt=0))
    motor_rate_hz: float = field(metadata=C.bounds(gt=0))
    policy_rate_hz: float = field(metadata=C.bounds(gt=0))
    physics_dt: float = field(metadata=C.bounds(gt=0, le=0.01))
    motor_models: Mapping[str, Mapping[str, Any]]
    joints: tuple[Joint, ...]
    motors: tuple[_MotorEntry, ...]
    ankle: AnkleLinkage
    foot: Foot
    torso: Torso
    passive: _Passive
    masses: Mapping[str, _Bodies]


def from_dict(raw: Mapping[str, Any], source: str = "<dict>") -> RobotDescription:
    """Build and validate a description from a raw TOML-shaped dict (the one config loader's rules)."""
    try:
        f = C.parse(_File, raw, source)
        models = {n: C.parse(MotorModel, {**md, "name": n}, source, f"motor_models.{n}")
                  for n, md in f.motor_models.items()}
    except C.ConfigError as e:
        raise DescriptionError(e.reason, e.source, e.key) from None
    motors = []
    for m in f.motors:
        if m.model not in models:
            raise DescriptionError(f"unknown motor model {m.model!r}{C.did_you_mean(m.model, models)}; known: "
                                   f"{sorted(models)}", source, f"motors[{m.name}].model")
        if abs(m.zero_offset) > models[m.model].p_max:  # the encoder could not report the joint's zero
            raise DescriptionError(f"must be within {m.model}'s position range +-{models[m.model].p_max} rad, got "
                                   f"{m.zero_offset}", source, f"motors[{m.name}].zero_offset")
        motors.append(Motor(name=m.name, model=models[m.model], bus=m.bus, can_id=m.can_id, role=m.role,
                            joint=m.joint, direction=m.direction, zero_offset=m.zero_offset, kp=m.kp, kd=m.kd,
                            linkage_y_sign=m.linkage_y_sign))
    desc = RobotDescription(
        name=f.name,
        mass_set=f.mass_set,
        slide_ratio=f.slide_ratio,
        motor_rate_hz=f.motor_rate_hz,
        policy_rate_hz=f.policy_rate_hz,
        physics_dt=f.physics_dt,
        joints=f.joints,
        motors=tuple(motors),
        motor_models=models,
        ankle=f.ankle,
        foot=f.foot,
        torso=f.torso,
        damping={g: getattr(f.passive.damping, g) for g in JOINT_GROUPS},
        frictionloss={g: getattr(f.passive.frictionloss, g) for g in JOINT_GROUPS},
        masses=_masses(f.masses, source),
    )
    _validate(desc, source)
    return desc


def _masses(raw: Mapping[str, _Bodies], w: str) -> dict[str, dict[str, Inertial]]:
    if "cad" not in raw:
        raise DescriptionError(f"{w}: masses.cad: missing (the measured set borrows its COM and inertia shape)")
    out: dict[str, dict[str, Inertial]] = {}
    for set_name in ("cad", *(k for k in raw if k != "cad")):
        bodies = {}
        for b in BODIES:
            bd: _Body = getattr(raw[set_name], b)
            if set_name == "cad" and (bd.com is None or bd.inertia is None):
                raise DescriptionError(f"{w}: masses.cad.{b}: com and inertia: missing")
            cad = out["cad"][b] if set_name != "cad" else None
            com = bd.com if bd.com is not None else cad.com  # type: ignore[union-attr]
            inertia = bd.inertia if bd.inertia is not None else tuple(
                i * bd.mass / cad.mass for i in cad.inertia)  # type: ignore[union-attr]
            bodies[b] = Inertial(bd.mass, com, inertia)  # type: ignore[arg-type]
        out[set_name] = bodies
    return out


def _validate(d: RobotDescription, w: str = "description") -> None:
    expected = [f"{s}_{g}" for s in SIDES for g in JOINT_GROUPS]
    names = [j.name for j in d.joints]
    missing = [n for n in expected if n not in names]
    if missing:
        raise DescriptionError(f"{w}: joints: missing joint(s) {missing}")
    extra = [n for n in names if n not in expected]
    if extra or len(names) != len(set(names)):
        raise DescriptionError(f"{w}: joints: unknown or duplicate joint(s) {extra or names}")
    if names != expected:
        raise DescriptionError(f"{w}: joints: must be listed in the order {expected}")
    for j in d.joints:
        lo, hi = j.limits
        if lo >= hi:
            raise DescriptionError(f"{w}: joints[{j.name}].limits: min {lo} must be < max {hi}")
        if not lo <= j.nominal <= hi:
            raise DescriptionError(f"{w}: joints[{j.name}].nominal: {j.nominal} outside limits {j.limits}")
        if abs(math.hypot(*j.axis) - 1.0) > 1e-6:
            raise DescriptionError(f"{w}: joints[{j.name}].axis: must be a unit vector, got {j.axis}")
        want = "slide" if j.group == "slide" else "hinge"
        if j.kind != want:
            raise DescriptionError(f"{w}: joints[{j.name}].kind: must be {want!r}")
    if d.mass_set not in d.masses:
        raise DescriptionError(f"{w}: mass_set: unknown {d.mass_set!r}, choose one of {sorted(d.masses)}")
    for set_name, bodies in d.masses.items():
        for b, inert in bodies.items():
            if inert.mass <= 0 or min(inert.inertia) <= 0:
                raise DescriptionError(f"{w}: masses.{set_name}.{b}: mass and inertia must be positive")
    if len(d.motors) != 10:
        raise DescriptionError(f"{w}: motors: expected 10 motors, got {len(d.motors)}")
    seen: set[tuple[str, int]] = set()
    for m in d.motors:
        ww = f"{w}: motors[{m.name}]"
        if isinstance(m.can_id, bool) or not 1 <= m.can_id <= 255:  # an MIT reply carries the id in one byte
            raise DescriptionError(f"{ww}.can_id: must be in 1..255, got {m.can_id!r}")
        if (m.bus, m.can_id) in seen:
            raise DescriptionError(f"{ww}.can_id: id {m.can_id} used twice on bus {m.bus}")
        seen.add((m.bus, m.can_id))
        if m.direction not in (-1, 1):
            raise DescriptionError(f"{ww}.direction: must be +1 or -1, got {m.direction}")
        if m.role == "ankle":
            if m.joint not in ("right_foot", "left_foot"):
                raise DescriptionError(f"{ww}.joint: an ankle motor drives 'right_foot' or 'left_foot'")
            if m.linkage_y_sign not in (-1, 1):
                raise DescriptionError(f"{ww}.linkage_y_sign: must be +1 or -1 for an ankle motor")
        elif m.joint not in names:
            raise DescriptionError(f"{ww}.joint: unknown joint {m.joint!r}")
        if not 0 <= m.kp <= m.model.kp_max or not 0 <= m.kd <= m.model.kd_max:
            raise DescriptionError(f"{ww}: kp/kd outside the model's range 0..{m.model.kp_max} / 0..{m.model.kd_max}")
    for side in SIDES:
        pair = [m for m in d.motors if m.role == "ankle" and m.side == side]
        if sorted(m.linkage_y_sign for m in pair) != [-1, 1]:
            raise DescriptionError(f"{w}: motors: the {side} foot needs two ankle motors, linkage_y_sign -1 and +1")
    if not d.slide_ratio > 0:
        raise DescriptionError(f"{w}: slide_ratio: must be > 0, got {d.slide_ratio}")
    if not 0 < d.physics_dt <= 0.01:
        raise DescriptionError(f"{w}: physics_dt: must be in (0, 0.01] s, got {d.physics_dt}")
    ratio = 1.0 / (d.policy_rate_hz * d.physics_dt)
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise DescriptionError(f"{w}: policy_rate_hz: 1/(policy_rate_hz*physics_dt) must be a whole number")
    lo, hi = d.ankle.motor_limits
    if lo >= hi:
        raise DescriptionError(f"{w}: ankle.motor_limits: min {lo} must be < max {hi}")


_DEFAULT: RobotDescription | None = None


def default() -> RobotDescription:
    """The shipped SLIDER description, loaded once."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load()
    return _DEFAULT
