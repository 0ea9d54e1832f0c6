"""The typed robot description: the one source of truth for every SLIDER number.

Loaded from TOML (``robot/slider.toml`` ships with the package) and validated on load; every error names the
offending field. Everything else (model, transmission, hardware, env, deployment) reads these objects.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Literal, Mapping

Vec3 = tuple[float, float, float]

JOINT_GROUPS = ("hip_roll", "hip_pitch", "slide", "foot_roll", "foot_pitch")
SIDES = ("right", "left")
BODIES = ("torso", "pitch_casing", "slide_casing", "leg_rod", "foot_pitch_link", "foot")
MOTOR_ROLES = ("direct", "slide", "ankle")


class DescriptionError(ValueError):
    """A robot description file is missing a field or holds an invalid value; the message names the field."""


JOINT_FIT_FIELDS = ("kp", "kd", "armature", "damping", "frictionloss")


@dataclass(frozen=True)
class JointFit:
    """Joint-space values fitted by `slider sysid fit` (SI, joint side); None keeps the derived/passive value.

    kp (N m/rad or N/m), kd (N m s/rad or N s/m) replace the gains the motors and transmission imply; armature
    (kg m^2 or kg) replaces the reflected rotor inertia; damping and frictionloss replace the ``[passive]`` group
    values for this joint only.
    """

    kp: float | None = None
    kd: float | None = None
    armature: float | None = None
    damping: float | None = None
    frictionloss: float | None = None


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
    p_max: float
    v_max: float
    t_max: float
    kp_max: float
    kd_max: float
    gear: float
    rotor_inertia: float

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


def load(path: str | Path | None = None, overlay: str | Path | None = None) -> RobotDescription:
    """Load and validate a description (default: the shipped SLIDER); ``overlay`` is a TOML merged on top.

    Raises DescriptionError naming the field on any missing or invalid value, FileNotFoundError for a missing
    file.
    """
    p = Path(path) if path is not None else default_path()
    raw = _read_toml(p)
    if overlay is not None:
        raw = merge_overlay(raw, _read_toml(Path(overlay)))
    return from_dict(raw, source=str(p))


def _read_toml(p: Path) -> dict[str, Any]:
    if not p.exists():
        raise FileNotFoundError(f"robot description {p} does not exist")
    try:
        with p.open("rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise DescriptionError(f"{p}: not valid TOML: {e}") from e


def merge_overlay(base: dict[str, Any], overlay: Mapping[str, Any]) -> dict[str, Any]:
    """Deep-merge an overlay into a raw description dict (tables merge; ``[[joints]]``/``[[motors]]`` by name)."""
    out = dict(base)
    for key, val in overlay.items():
        if key in ("joints", "motors") and isinstance(val, list):
            by_name = {item["name"]: dict(item) for item in out.get(key, [])}
            for item in val:
                if "name" not in item:
                    raise DescriptionError(f"overlay {key}: every entry needs a name")
                if item["name"] not in by_name:
                    raise DescriptionError(f"overlay {key}: unknown name {item['name']!r}")
                by_name[item["name"]].update(item)
            out[key] = [by_name[i["name"]] for i in out.get(key, [])]
        elif isinstance(val, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_overlay(dict(out[key]), val)
        else:
            out[key] = val
    return out


def _get(d: Mapping[str, Any], key: str, where: str, kind: type | tuple[type, ...] = (int, float)) -> Any:
    if not isinstance(d, Mapping):
        raise DescriptionError(f"{where}: expected a table, got {type(d).__name__}")
    if key not in d:
        raise DescriptionError(f"{where}.{key}: missing")
    val = d[key]
    if kind == (int, float):
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise DescriptionError(f"{where}.{key}: expected a finite number, got {val!r}")
        return float(val)
    if not isinstance(val, kind):
        raise DescriptionError(f"{where}.{key}: expected {kind}, got {val!r}")
    return val


def _vec(d: Mapping[str, Any], key: str, where: str, n: int = 3) -> tuple[float, ...]:
    val = _get(d, key, where, list)
    if len(val) != n or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in val):
        raise DescriptionError(f"{where}.{key}: expected {n} numbers, got {val!r}")
    if not all(math.isfinite(x) for x in val):
        raise DescriptionError(f"{where}.{key}: values must be finite, got {val!r}")
    return tuple(float(x) for x in val)


def from_dict(raw: Mapping[str, Any], source: str = "<dict>") -> RobotDescription:
    """Build and validate a description from a raw TOML-shaped dict."""
    w = source
    models = {}
    for name, md in _get(raw, "motor_models", w, dict).items():
        ww = f"{w}: motor_models.{name}"
        models[name] = MotorModel(
            name, *(_get(md, k, ww) for k in ("p_max", "v_max", "t_max", "kp_max", "kd_max", "gear", "rotor_inertia"))
        )
    joints = []
    for i, jd in enumerate(_get(raw, "joints", w, list)):
        ww = f"{w}: joints[{i}]"
        name = _get(jd, "name", ww, str)
        ww = f"{w}: joints[{name}]"
        kind = _get(jd, "kind", ww, str)
        if kind not in ("hinge", "slide"):
            raise DescriptionError(f"{ww}.kind: must be 'hinge' or 'slide', got {kind!r}")
        lim = _vec(jd, "limits", ww, 2)
        joints.append(Joint(name, kind, _vec(jd, "origin", ww), _vec(jd, "axis", ww), lim, _get(jd, "nominal", ww),
                            _parse_fit(jd.get("fitted"), f"{ww}.fitted")))
    motors = []
    for i, md in enumerate(_get(raw, "motors", w, list)):
        ww = f"{w}: motors[{i}]"
        name = _get(md, "name", ww, str)
        ww = f"{w}: motors[{name}]"
        model_name = _get(md, "model", ww, str)
        if model_name not in models:
            raise DescriptionError(f"{ww}.model: unknown motor model {model_name!r}; known: {sorted(models)}")
        role = _get(md, "role", ww, str)
        if role not in MOTOR_ROLES:
            raise DescriptionError(f"{ww}.role: must be one of {MOTOR_ROLES}, got {role!r}")
        can_id = _get(md, "can_id", ww, int)
        direction = _get(md, "direction", ww, int)
        motors.append(
            Motor(
                name=name,
                model=models[model_name],
                bus=_get(md, "bus", ww, str),
                can_id=can_id,
                role=role,
                joint=_get(md, "joint", ww, str),
                direction=direction,
                zero_offset=_get(md, "zero_offset", ww),
                kp=_get(md, "kp", ww),
                kd=_get(md, "kd", ww),
                linkage_y_sign=int(md.get("linkage_y_sign", 0)),
            )
        )
    ad = _get(raw, "ankle", w, dict)
    ankle = AnkleLinkage(
        _vec(ad, "crank_pivot_mm", f"{w}: ankle"),
        _vec(ad, "rod_foot_mm", f"{w}: ankle"),
        _get(ad, "crank_mm", f"{w}: ankle"),
        _get(ad, "rod_mm", f"{w}: ankle"),
        _vec(ad, "motor_limits", f"{w}: ankle", 2),
    )
    fd = _get(raw, "foot", w, dict)
    foot = Foot(*(_get(fd, k, f"{w}: foot") for k in ("length", "width", "sole_below_ankle", "pad_radius", "friction")))
    td = _get(raw, "torso", w, dict)
    torso = Torso(_vec(td, "size", f"{w}: torso"), _vec(td, "center", f"{w}: torso"))
    pd = _get(raw, "passive", w, dict)
    damping = {g: _get(_get(pd, "damping", f"{w}: passive", dict), g, f"{w}: passive.damping") for g in JOINT_GROUPS}
    friction = {
        g: _get(_get(pd, "frictionloss", f"{w}: passive", dict), g, f"{w}: passive.frictionloss") for g in JOINT_GROUPS
    }
    masses = _parse_masses(_get(raw, "masses", w, dict), w)
    desc = RobotDescription(
        name=_get(raw, "name", w, str),
        mass_set=_get(raw, "mass_set", w, str),
        slide_ratio=_get(raw, "slide_ratio", w),
        motor_rate_hz=_get(raw, "motor_rate_hz", w),
        policy_rate_hz=_get(raw, "policy_rate_hz", w),
        physics_dt=_get(raw, "physics_dt", w),
        joints=tuple(joints),
        motors=tuple(motors),
        motor_models=models,
        ankle=ankle,
        foot=foot,
        torso=torso,
        damping=damping,
        frictionloss=friction,
        masses=masses,
    )
    _validate(desc, w)
    return desc


def _parse_fit(raw: Any, w: str) -> JointFit:
    """The optional ``fitted = { kp = ..., ... }`` table of a joint (written by `slider sysid fit`)."""
    if raw is None:
        return JointFit()
    if not isinstance(raw, Mapping):
        raise DescriptionError(f"{w}: expected a table of {JOINT_FIT_FIELDS}, got {raw!r}")
    unknown = sorted(set(raw) - set(JOINT_FIT_FIELDS))
    if unknown:
        raise DescriptionError(f"{w}: unknown key(s) {unknown}; allowed: {JOINT_FIT_FIELDS}")
    vals = {k: _get(raw, k, w) for k in raw}
    bad = [k for k, v in vals.items() if v < 0 or (k == "kp" and v == 0)]
    if bad:
        raise DescriptionError(f"{w}.{bad[0]}: must be >= 0 (kp > 0), got {vals[bad[0]]}")
    return JointFit(**vals)


def _parse_masses(raw: Mapping[str, Any], w: str) -> dict[str, dict[str, Inertial]]:
    if "cad" not in raw:
        raise DescriptionError(f"{w}: masses.cad: missing (the measured set borrows its COM and inertia shape)")
    out: dict[str, dict[str, Inertial]] = {}
    cad: dict[str, Inertial] = {}
    for b in BODIES:
        ww = f"{w}: masses.cad.{b}"
        bd = _get(raw["cad"], b, f"{w}: masses.cad", dict)
        cad[b] = Inertial(_get(bd, "mass", ww), _vec(bd, "com", ww), _vec(bd, "inertia", ww))
    out["cad"] = cad
    for set_name, sd in raw.items():
        if set_name == "cad":
            continue
        bodies = {}
        for b in BODIES:
            ww = f"{w}: masses.{set_name}.{b}"
            bd = _get(sd, b, f"{w}: masses.{set_name}", dict)
            mass = _get(bd, "mass", ww)
            com = _vec(bd, "com", ww) if "com" in bd else cad[b].com
            if "inertia" in bd:
                inertia = _vec(bd, "inertia", ww)
            else:
                inertia = tuple(i * mass / cad[b].mass for i in cad[b].inertia)
            bodies[b] = Inertial(mass, com, inertia)  # type: ignore[arg-type]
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
        if not 0 < m.can_id < 0x7FF:
            raise DescriptionError(f"{ww}.can_id: must be in 1..2046, got {m.can_id}")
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
