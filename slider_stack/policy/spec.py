"""The policy contract: a frozen, versioned ``PolicySpec`` in the ONNX file's metadata (key ``policy_spec``).

Export writes it (``learn.export.to_onnx``); the env, the policy node and the lockstep read it back. Every field
is required: a missing, unknown or mistyped field, or an older file's flat metadata that disagrees with it, is a
``ValueError`` naming the field. A file from before the spec has none: ``slider policy upgrade FILE`` writes it
(``spec_from_legacy``). A spec newer than ``SPEC_VERSION`` is refused rather than half read.

Joint arrays follow ``joint_names``. The gains are joint-space (N m/rad, N s/rad; N/m, N s/m at the slides), what
the simulator's actuators had in training (``kinematics.drives.joint_drives`` times the training's gain scales);
``check_gains`` holds a controller's to them. The clock is ``cos, sin(2 pi t / clock_period_s)`` with t in
seconds since the walk's first step (``clock_start``). ``extra_outputs`` name the policy's outputs after the
joint actions, ``recurrent_state`` its recurrent inputs/outputs; both are empty for the report's policies, and a
file that has any is refused by the code that cannot use them. The outputs ``PolicyCore`` runs (issue 21):

* ``step_frequency`` (Hz, one value): the clock is then cos, sin of a phase that starts at 0 at the first step and
  integrates the chosen frequency over the time between steps (``observation.advance_phase``); ``clock_period_s``
  is not used.
* ``kp_factor.<side>_<group>`` (one value each; group hip_roll, hip_pitch, slide, ankle: the ankle's two motors
  together, foot roll and pitch): the joints' gains are then ``kp * f`` and ``kd * sqrt(min(f, 1))``
  (``KD_RULE``); on the robot the same factor multiplies the MIT command's kp of the group's motor(s).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping, Sequence

import numpy as np

from slider_stack.kinematics.drives import joint_drives
from slider_stack.policy.observation import N_JOINTS, observation_layout

SPEC_VERSION = 1
METADATA_KEY = "policy_spec"
STEP_FREQUENCY = "step_frequency"
KP_FACTOR = "kp_factor."
KP_GROUPS = ("hip_roll", "hip_pitch", "slide", "ankle")  # per leg; ankle: foot_roll and foot_pitch together
KD_RULE = "kp x f, kd x sqrt(min(f, 1))"
CLOCK_START = "first_step"  # t = 0 at the walk's (episode's) first policy step
# the flat metadata keys older files carry (and export still writes, for readers of the env config): each must
# agree with the spec where present
LEGACY_KEYS = ("joint_names", "nominal_pose", "action_scale", "lock_to_slides", "history", "gait_period_s",
               "policy_rate_hz")


@dataclass(frozen=True)
class ObsEntry:
    """One observation entry: name, unit, and its slice [start, stop) of the observation vector."""

    name: str
    unit: str
    start: int
    stop: int


@dataclass(frozen=True)
class OutputEntry:
    """One output after the joint actions: name, unit (after decoding), slice of the action vector, and how a raw
    value in [-1, 1] maps to it: ``offset + scale * a``, clipped to [lower, upper]."""

    name: str
    unit: str
    start: int
    stop: int
    offset: float
    scale: float
    lower: float
    upper: float


@dataclass(frozen=True)
class StateEntry:
    """One recurrent state tensor: its ONNX input name (the output is ``<name>_out``) and shape without batch."""

    name: str
    shape: tuple[int, ...]


@dataclass(frozen=True)
class PolicySpec:
    """What a policy was trained with; see the module docstring."""

    version: int
    task: str
    joint_names: tuple[str, ...]
    nominal_pose: tuple[float, ...]  # rad | m
    action_scale: tuple[float, ...]  # target = nominal + action_scale * a, a in [-1, 1]
    joint_lower: tuple[float, ...]  # targets are clipped to [joint_lower, joint_upper]
    joint_upper: tuple[float, ...]
    lock_to_slides: bool  # only the slide actions act (the others held at nominal)
    kp: tuple[float, ...]  # joint-space gains the policy was trained with
    kd: tuple[float, ...]
    policy_rate_hz: float
    history: int  # state frames in the observation, newest first
    clock_period_s: float
    clock_start: str
    observation: tuple[ObsEntry, ...]
    obs_size: int
    action_size: int  # joint actions + extra outputs
    extra_outputs: tuple[OutputEntry, ...] = ()
    recurrent_state: tuple[StateEntry, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        if n != N_JOINTS:
            raise ValueError(f"policy spec joint_names: {N_JOINTS} joints expected, got {n}")
        for name in ("nominal_pose", "action_scale", "joint_lower", "joint_upper", "kp", "kd"):
            v = getattr(self, name)
            if len(v) != n or not all(math.isfinite(x) for x in v):
                raise ValueError(f"policy spec {name}: {n} finite values (one per joint) expected, got {list(v)}")
        if any(lo > hi for lo, hi in zip(self.joint_lower, self.joint_upper)):
            raise ValueError("policy spec joint_lower: above joint_upper")
        if any(x <= 0 for x in self.kp) or any(x < 0 for x in self.kd):
            raise ValueError("policy spec kp/kd: kp > 0 and kd >= 0 per joint")
        if self.history < 1:
            raise ValueError(f"policy spec history: >= 1 expected, got {self.history}")
        if not (self.policy_rate_hz > 0 and self.clock_period_s > 0):
            raise ValueError("policy spec policy_rate_hz and clock_period_s: > 0 expected")
        if self.clock_start != CLOCK_START:
            raise ValueError(f"policy spec clock_start: only {CLOCK_START!r} is known, got {self.clock_start!r}")
        layout = tuple(ObsEntry(*e) for e in observation_layout(self.history))
        if self.observation != layout:
            bad = next((i for i, (a, b) in enumerate(zip(self.observation, layout)) if a != b),
                       min(len(self.observation), len(layout)))
            got = self.observation[bad] if bad < len(self.observation) else None
            want = layout[bad] if bad < len(layout) else None
            raise ValueError(f"policy spec observation[{bad}]: the observation code builds {want}, the spec says "
                             f"{got}")
        if self.obs_size != layout[-1].stop:
            raise ValueError(f"policy spec obs_size: {layout[-1].stop} for history {self.history}, got "
                             f"{self.obs_size}")
        at = n
        for e in self.extra_outputs:
            if e.start != at or e.stop <= e.start:
                raise ValueError(f"policy spec extra_outputs[{e.name}]: slice [{e.start}, {e.stop}) must follow "
                                 f"at {at}")
            if not all(math.isfinite(x) for x in (e.offset, e.scale, e.lower, e.upper)) or e.lower > e.upper:
                raise ValueError(f"policy spec extra_outputs[{e.name}]: finite offset, scale and lower <= upper "
                                 f"expected, got {e}")
            at = e.stop
        if self.action_size != at:
            raise ValueError(f"policy spec action_size: {at} (joints + extra outputs), got {self.action_size}")

    # ------------------------------------------------------------------------------------------ conversions
    @property
    def slide_mask(self) -> np.ndarray:
        """(10,) bool: the slide joints."""
        return np.array([n.endswith("_slide") for n in self.joint_names])

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data."""
        return json.loads(json.dumps(asdict(self)))

    @classmethod
    def from_dict(cls, raw: Any) -> "PolicySpec":
        """A spec from its JSON data; an error names the missing, unknown or mistyped field."""
        if not isinstance(raw, Mapping):
            raise ValueError(f"policy spec: a JSON object expected, got {type(raw).__name__}")
        version = raw.get("version")
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise ValueError(f"policy spec version: a positive integer expected, got {version!r}")
        if version > SPEC_VERSION:
            raise ValueError(f"policy spec version {version} is newer than this slider-stack reads "
                             f"({SPEC_VERSION}): update slider-stack to run this policy")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(raw) - names)
        if unknown:
            raise ValueError(f"policy spec {unknown[0]}: unknown field (version {version} has {sorted(names)})")
        missing = [f.name for f in fields(cls) if f.name not in raw]
        if missing:
            raise ValueError(f"policy spec {missing[0]}: missing (run `slider policy upgrade FILE` on an older "
                             "file)")
        kw: dict[str, Any] = {}
        for f in fields(cls):
            v = raw[f.name]
            try:
                kw[f.name] = _convert(f.name, v)
            except (TypeError, ValueError, KeyError) as e:
                if isinstance(e, ValueError) and str(e).startswith("policy spec"):
                    raise
                raise ValueError(f"policy spec {f.name}: {v!r} is not valid ({e})") from None
        return cls(**kw)

    def to_metadata(self) -> dict[str, Any]:
        """The ONNX metadata a file carries: the spec under ``policy_spec`` and the flat keys older readers use."""
        return {METADATA_KEY: self.to_dict(), "joint_names": list(self.joint_names),
                "nominal_pose": list(self.nominal_pose), "action_scale": list(self.action_scale),
                "lock_to_slides": self.lock_to_slides, "history": self.history,
                "gait_period_s": self.clock_period_s, "policy_rate_hz": self.policy_rate_hz, "task": self.task}

    @classmethod
    def from_metadata(cls, meta: Mapping[str, Any], source: str = "policy") -> "PolicySpec":
        """The spec of a file's (JSON-decoded) metadata; the flat keys beside it must agree with it."""
        if METADATA_KEY not in meta:
            raise ValueError(f"{source}: metadata field {METADATA_KEY!r} missing (a file from before the policy "
                             f"spec: run `slider policy upgrade {source}`)")
        try:
            spec = cls.from_dict(meta[METADATA_KEY])
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None
        flat = spec.to_metadata()
        for key in LEGACY_KEYS:
            if key in meta and not _same(meta[key], flat[key]):
                raise ValueError(f"{source}: metadata field {key!r} is {meta[key]!r}, its policy spec says "
                                 f"{flat[key]!r}")
        return spec


def _convert(name: str, v: Any) -> Any:
    floats = ("nominal_pose", "action_scale", "joint_lower", "joint_upper", "kp", "kd")
    if name in floats:
        if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise ValueError(f"policy spec {name}: a list of numbers expected, got {v!r}")
        return tuple(float(x) for x in v)
    if name == "joint_names":
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ValueError(f"policy spec {name}: a list of names expected, got {v!r}")
        return tuple(v)
    if name in ("version", "history", "obs_size", "action_size"):
        if not isinstance(v, int) or isinstance(v, bool):
            raise ValueError(f"policy spec {name}: an integer expected, got {v!r}")
        return v
    if name in ("policy_rate_hz", "clock_period_s"):
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise ValueError(f"policy spec {name}: a number expected, got {v!r}")
        return float(v)
    if name == "lock_to_slides":
        if not isinstance(v, bool):
            raise ValueError(f"policy spec {name}: true or false expected, got {v!r}")
        return v
    if name in ("task", "clock_start"):
        if not isinstance(v, str):
            raise ValueError(f"policy spec {name}: a string expected, got {v!r}")
        return v
    if name == "observation":
        return tuple(ObsEntry(str(e["name"]), str(e["unit"]), int(e["start"]), int(e["stop"])) for e in v)
    if name == "extra_outputs":
        return tuple(OutputEntry(str(e["name"]), str(e["unit"]), int(e["start"]), int(e["stop"]),
                                 *(float(e[k]) for k in ("offset", "scale", "lower", "upper"))) for e in v)
    if name == "recurrent_state":
        return tuple(StateEntry(str(e["name"]), tuple(int(x) for x in e["shape"])) for e in v)
    raise KeyError(name)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    return a == b


# ------------------------------------------------------------------------------------------------ builders
def trained_gains(desc: Any, kp_scale: float = 1.0, kd_scale: float = 1.0, hip_pitch_kp_scale: float = 1.0,
                  slide_kd_scale: float = 1.0) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Joint-space (kp, kd) the simulator's actuators get for a description and the training's gain scales (the
    same products as ``sim.core.BatchedEnv._scaled_model``)."""
    drives = joint_drives(desc)
    groups = np.array([j.group for j in desc.joints])
    kps = kp_scale * np.where(groups == "hip_pitch", hip_pitch_kp_scale, 1.0)
    kds = kd_scale * np.where(groups == "slide", slide_kd_scale, 1.0)
    kp = tuple(float(drives[j.name].kp * s) for j, s in zip(desc.joints, kps))
    kd = tuple(float(drives[j.name].kd * s) for j, s in zip(desc.joints, kds))
    return kp, kd


def build_spec(desc: Any, *, action_scale: Sequence[float], history: int, gait_period_s: float,
               lock_to_slides: bool, task: str, policy_rate_hz: float | None = None, kp_scale: float = 1.0,
               kd_scale: float = 1.0, hip_pitch_kp_scale: float = 1.0, slide_kd_scale: float = 1.0,
               frequency_hz: Sequence[float] = (0.0, 0.0), stiffness: Sequence[float] = (1.0, 1.0)) -> PolicySpec:
    """The spec of a policy trained on ``desc`` with these settings (no recurrent state). ``frequency_hz`` (low,
    high) other than (0, 0) adds the ``step_frequency`` output, ``stiffness`` other than (1, 1) the ``kp_factor``
    outputs, each mapping [-1, 1] linearly onto its band."""
    kp, kd = trained_gains(desc, kp_scale, kd_scale, hip_pitch_kp_scale, slide_kd_scale)
    layout = tuple(ObsEntry(*e) for e in observation_layout(int(history)))
    extras = extra_outputs(len(desc.joint_names), frequency_hz, stiffness)
    return PolicySpec(
        version=SPEC_VERSION, task=str(task), joint_names=tuple(desc.joint_names),
        nominal_pose=tuple(float(x) for x in desc.nominal_pose), action_scale=tuple(float(x) for x in action_scale),
        joint_lower=tuple(float(x) for x in desc.joint_lower), joint_upper=tuple(float(x) for x in desc.joint_upper),
        lock_to_slides=bool(lock_to_slides), kp=kp, kd=kd,
        policy_rate_hz=float(desc.policy_rate_hz if policy_rate_hz is None else policy_rate_hz),
        history=int(history), clock_period_s=float(gait_period_s), clock_start=CLOCK_START, observation=layout,
        obs_size=layout[-1].stop, action_size=extras[-1].stop if extras else len(desc.joint_names),
        extra_outputs=extras)


def extra_outputs(n_joints: int, frequency_hz: Sequence[float], stiffness: Sequence[float]
                  ) -> tuple[OutputEntry, ...]:
    """The outputs after the joint actions for a frequency band (Hz; (0, 0): none) and a stiffness band."""
    out: list[OutputEntry] = []
    at = n_joints

    def band(name: str, unit: str, lo: float, hi: float) -> None:
        nonlocal at
        out.append(OutputEntry(name, unit, at, at + 1, (lo + hi) / 2, (hi - lo) / 2, lo, hi))
        at += 1

    if tuple(frequency_hz) != (0.0, 0.0):
        band(STEP_FREQUENCY, "Hz", float(frequency_hz[0]), float(frequency_hz[1]))
    if tuple(stiffness) != (1.0, 1.0):
        for side in ("right", "left"):
            for g in KP_GROUPS:
                band(f"{KP_FACTOR}{side}_{g}", f"1: {KD_RULE}", float(stiffness[0]), float(stiffness[1]))
    return tuple(out)


def spec_from_env(cfg: Any, desc: Any) -> PolicySpec:
    """The spec of a policy trained in the env config ``cfg`` (``sim.config.EnvConfig``) on ``desc``."""
    a = cfg.action
    return build_spec(desc, action_scale=[getattr(a, j.group) for j in desc.joints], history=cfg.history,
                      gait_period_s=cfg.gait_period_s, lock_to_slides=cfg.lock_to_slides, task=cfg.task,
                      kp_scale=a.kp_scale, kd_scale=a.kd_scale, hip_pitch_kp_scale=a.hip_pitch_kp_scale,
                      slide_kd_scale=a.slide_kd_scale, frequency_hz=a.frequency_hz, stiffness=a.stiffness)


# flat keys an older file must have for an upgrade; the rest default as the training runner then wrote them
LEGACY_REQUIRED = ("action_scale", "history", "gait_period_s")


def spec_from_legacy(meta: Mapping[str, Any], desc: Any, env_action: Mapping[str, Any] | None = None) -> PolicySpec:
    """The spec of an older file's flat metadata on the description it was trained on. Limits and gains come from
    ``desc``; the gain scales from ``env_action`` (the run's ``config.env.action``, e.g. the sidecar .json) over
    the metadata's ``kp_scale``/``kd_scale``; absent: ``lock_to_slides`` false, ``task`` walk, scales 1."""
    missing = [k for k in LEGACY_REQUIRED if k not in meta]
    if missing:
        raise ValueError(f"metadata field {missing[0]!r} missing: cannot build a policy spec from this file")
    if "joint_names" in meta and tuple(meta["joint_names"]) != tuple(desc.joint_names):
        raise ValueError(f"metadata field 'joint_names' is {list(meta['joint_names'])}, the description has "
                         f"{list(desc.joint_names)}")
    if "nominal_pose" in meta and not _same(list(meta["nominal_pose"]), list(desc.nominal_pose)):
        raise ValueError(f"metadata field 'nominal_pose' is {meta['nominal_pose']}, the description has "
                         f"{list(desc.nominal_pose)}")
    act = dict(env_action or {})
    scales = {k: float(act.get(k, meta.get(k, 1.0))) for k in ("kp_scale", "kd_scale")}
    scales |= {k: float(act.get(k, 1.0)) for k in ("hip_pitch_kp_scale", "slide_kd_scale")}
    return build_spec(desc, action_scale=meta["action_scale"], history=int(meta["history"]),
                      gait_period_s=float(meta["gait_period_s"]), lock_to_slides=bool(meta.get("lock_to_slides",
                                                                                               False)),
                      task=str(meta.get("task", "walk")), policy_rate_hz=meta.get("policy_rate_hz"), **scales)


# ------------------------------------------------------------------------------------------- deploy checks
def check_robot(spec: PolicySpec, desc: Any, source: str = "policy") -> None:
    """The robot description must be the one the policy was trained for: joint order, nominal pose, limits."""
    if tuple(desc.joint_names) != spec.joint_names:
        raise ValueError(f"{source} was trained for joints {list(spec.joint_names)}, the robot description has "
                         f"{list(desc.joint_names)}")
    for name, robot in (("nominal_pose", desc.nominal_pose), ("joint_lower", desc.joint_lower),
                        ("joint_upper", desc.joint_upper)):
        ours = getattr(spec, name)
        for j, a, b in zip(spec.joint_names, ours, robot):
            if not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
                raise ValueError(f"{source}: {name} of {j} is {a} in the policy spec, {b} in the robot description")


def check_gains(spec: PolicySpec, kp: Sequence[float], kd: Sequence[float], source: str = "policy",
                rel_tol: float = 1e-6) -> None:
    """The controller's joint-space gains (joint order) must be the trained ones; a mismatch names joint and
    field (a policy run at other gains is another closed loop than the one it was trained in)."""
    for field_name, ours, theirs in (("kp", spec.kp, kp), ("kd", spec.kd, kd)):
        theirs = list(theirs)
        if len(theirs) != len(ours):
            raise ValueError(f"{source}: the controller has {len(theirs)} {field_name} gains, the policy "
                             f"{len(ours)}")
        for j, a, b in zip(spec.joint_names, ours, theirs):
            if not math.isclose(a, float(b), rel_tol=rel_tol, abs_tol=1e-12):
                raise ValueError(f"{source}: {j} {field_name} is {float(b):.6g} in the controller, the policy was "
                                 f"trained with {a:.6g}")


def controller_gains(desc: Any) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Joint-space (kp, kd) a controller sending the description's motor-side MIT gains applies."""
    return trained_gains(desc)
