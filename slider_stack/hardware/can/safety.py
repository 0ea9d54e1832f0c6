"""The motor controller's pure core: goal checks and one control step with the report's safety, no I/O.

Everything here works in MOTOR space (rad at the motor output, the MIT protocol's frame), arrays of shape (N,) in
the controller's motor order. The threaded shell is ``controller.MotorController``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from slider_stack import config as C
from slider_stack.hardware.can.errors import GoalRejected

Array = npt.NDArray[np.float64]


class Mode(str, Enum):
    """Controller modes: idle (not started), hold (enabled, holding the measured pose until the first goal), run,
    watchdog (no goal in time: disabled or damping), error (refused goal or fault: disabled), stopped."""

    IDLE = "idle"
    HOLD = "hold"
    RUN = "run"
    WATCHDOG = "watchdog"
    ERROR = "error"
    STOPPED = "stopped"


SAFE_MODES = (Mode.WATCHDOG, Mode.ERROR, Mode.STOPPED, Mode.IDLE)
DISCONTINUITY_RAD = 1.0  # the facts' goal-jump limit at the motor


def discontinuity_thresholds(value: float | Mapping[str, float] | Sequence[float], names: Sequence[str]) -> Array:
    """Per-motor discontinuity limits (rad), (N,) in ``names``' order, from a SafetyConfig value: one number, a
    mapping by motor name (unnamed motors: DISCONTINUITY_RAD), or N numbers. ValueError names an unknown motor."""
    n = len(names)
    if isinstance(value, Mapping):
        unknown = [k for k in value if k not in names]
        if unknown:
            raise ValueError(f"SafetyConfig.discontinuity_rad: unknown motor {unknown[0]!r}"
                             f"{C.did_you_mean(unknown[0], names)}; motors: {', '.join(names)}")
        return np.array([float(value.get(m, DISCONTINUITY_RAD)) for m in names])
    out = np.atleast_1d(np.asarray(value, dtype=float))
    if out.size not in (1, n):
        raise ValueError(f"SafetyConfig.discontinuity_rad: one value, one per motor ({n}) or a mapping by motor "
                         f"name, got {out.size} values")
    return np.broadcast_to(out, (n,)).copy()


@dataclass(frozen=True)
class SafetyConfig:
    """Safety settings (facts: 500 ms watchdog, 1 rad discontinuity). ``discontinuity_rad`` (rad at the motor) is
    one value, or a mapping of motor names to values (the motors it does not name keep the facts' 1 rad), or one
    value per motor in the controller's order; ``damping_kd`` (Nm s/rad, motor side) is used when ``watchdog_action`` is
    ``damping``; ``stale_periods`` control periods without a reply fault the controller; the start-up ramp from the
    measured pose to the first goal lasts ``ramp_s``. A policy that sets its own stiffness (issue 21) is held to
    ``kp_band`` / ``kd_band`` (low, high factors on each motor's nominal gains, the controller's hold gains; a
    position goal's gains are clipped into them, counted) and ``kp_slew_per_s`` (the most each motor's commanded kp
    moves per second, as a factor of its nominal kp); None: no band, no slew limit."""

    watchdog_s: float = 0.5
    watchdog_action: Literal["disable", "damping"] = "disable"
    damping_kd: float = 1.0
    discontinuity_rad: float | Mapping[str, float] | tuple[float, ...] = DISCONTINUITY_RAD
    stale_periods: int = 10
    ramp_s: float = 1.0
    fault_on_motor_error: bool = True
    kp_band: tuple[float, float] | None = None
    kd_band: tuple[float, float] | None = None
    kp_slew_per_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.watchdog_s) and 0.005 <= self.watchdog_s <= 60.0):
            raise ValueError(f"SafetyConfig.watchdog_s: seconds in [0.005, 60], got {self.watchdog_s}")
        if self.watchdog_action not in ("disable", "damping"):
            raise ValueError(f"SafetyConfig.watchdog_action: 'disable' or 'damping', got {self.watchdog_action!r}")
        d = self.discontinuity_rad
        thr = np.atleast_1d(np.asarray(list(d.values()) if isinstance(d, Mapping) else d, dtype=float))
        if not np.all(np.isfinite(thr)) or np.any(thr <= 0):
            raise ValueError(f"SafetyConfig.discontinuity_rad: positive finite rad, got {self.discontinuity_rad}")
        if not isinstance(self.stale_periods, int) or self.stale_periods < 1:
            raise ValueError(f"SafetyConfig.stale_periods: an int >= 1, got {self.stale_periods!r}")
        if not self.ramp_s >= 0 or not self.damping_kd >= 0:
            raise ValueError("SafetyConfig: ramp_s and damping_kd must be >= 0")
        for name in ("kp_band", "kd_band"):
            band = getattr(self, name)
            if band is None:
                continue
            ok = isinstance(band, tuple) and len(band) == 2 and all(isinstance(x, (int, float)) for x in band)
            if not ok or not (math.isfinite(band[0]) and math.isfinite(band[1]) and 0 <= band[0] <= band[1]):
                raise ValueError(f"SafetyConfig.{name}: (low, high) finite factors with 0 <= low <= high, got "
                                 f"{band!r}")
        if self.kp_slew_per_s is not None and not (isinstance(self.kp_slew_per_s, (int, float))
                                                   and math.isfinite(self.kp_slew_per_s) and self.kp_slew_per_s > 0):
            raise ValueError(f"SafetyConfig.kp_slew_per_s: a positive finite factor per second, got "
                             f"{self.kp_slew_per_s!r}")

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], source: str = "SafetyConfig", key: str = "") -> SafetyConfig:
        """Build from a dict (e.g. YAML) by the config loader: unknown keys and wrong types refused."""
        return C.parse(cls, raw, source, key)


@dataclass(frozen=True)
class Goal:
    """A goal in motor space, (N,) each: ``position`` goals use p/v/kp/kd/t, ``torque`` goals t (and kd)."""

    kind: Literal["position", "torque"]
    p: Array
    v: Array
    kp: Array
    kd: Array
    t: Array
    stamp: float


@dataclass(frozen=True)
class Feedback:
    """Latest feedback, (N,) each: position (rad), velocity (rad/s), reply stamps (monotonic s), error codes."""

    position: Array
    velocity: Array
    stamp: Array
    error: npt.NDArray[np.int64]


@dataclass(frozen=True)
class CoreState:
    """The core's state: mode, why it is there, the ramp start pose and time, the time of the last goal, and the
    kp of the last position command and when it went out (the slew limit's start)."""

    mode: Mode = Mode.IDLE
    reason: str = ""
    ramp_from: Array | None = None
    ramp_t0: float = math.nan
    last_goal_t: float = -math.inf
    last_kp: Array | None = None
    last_kp_t: float = math.nan


@dataclass(frozen=True)
class Output:
    """What to put on the buses this tick: nothing, disable frames, or one MIT command per motor."""

    kind: Literal["none", "disable", "command"]
    p: Array | None = None
    v: Array | None = None
    kp: Array | None = None
    kd: Array | None = None
    t: Array | None = None


NOTHING = Output("none")
DISABLE = Output("disable")


def check_goal(p: npt.ArrayLike, measured: Array, lower: Array, upper: Array,
               threshold: npt.ArrayLike, names: tuple[str, ...]) -> tuple[Array, npt.NDArray[np.bool_]]:
    """Validate and clip a position goal: (clipped goal (N,), which entries were clipped).

    Raises GoalRejected (naming the motor) if the goal has the wrong shape, is not finite, or lies farther than
    ``threshold`` from the measured position after clipping.
    """
    goal = np.asarray(p, dtype=float)
    if goal.shape != measured.shape:
        raise GoalRejected(f"goal has shape {goal.shape}, expected {measured.shape} (one per motor)")
    if not np.isfinite(goal).all():
        bad = ~np.isfinite(goal)
        raise GoalRejected(f"goal not finite for motor(s) {[names[i] for i in np.flatnonzero(bad)]}: "
                           f"{goal[bad].tolist()}")
    clipped = goal.clip(lower, upper)
    jump = np.abs(clipped - measured)
    far = jump > threshold
    if far.any():
        i = int(np.flatnonzero(far)[0])
        raise GoalRejected(f"position discontinuity: motor {names[i]} goal {clipped[i]:+.3f} rad is "
                           f"{jump[i]:.3f} rad from its position {measured[i]:+.3f} (threshold "
                           f"{np.broadcast_to(threshold, far.shape)[i]:.3f})")
    return clipped, clipped != goal


def check_finite(name: str, values: npt.ArrayLike, n: int, names: tuple[str, ...]) -> Array:
    """``values`` as a finite (n,) array (a scalar broadcasts); GoalRejected otherwise."""
    a = np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy() if np.ndim(values) == 0 else \
        np.asarray(values, dtype=float)
    if a.shape != (n,):
        raise GoalRejected(f"{name} has shape {a.shape}, expected ({n},)")
    bad = ~np.isfinite(a)
    if bad.any():
        raise GoalRejected(f"{name} not finite for motor(s) {[names[i] for i in np.flatnonzero(bad)]}")
    return a


def check_gains(kp: Array, kd: Array, nominal_kp: Array, nominal_kd: Array, cfg: SafetyConfig
                ) -> tuple[Array, Array, npt.NDArray[np.bool_]]:
    """A position goal's finite gains clipped into the config's bands around the nominal gains: (kp, kd, which
    motors were clipped)."""
    out_kp, out_kd = kp, kd
    if cfg.kp_band is not None:
        out_kp = np.clip(kp, cfg.kp_band[0] * nominal_kp, cfg.kp_band[1] * nominal_kp)
    if cfg.kd_band is not None:
        out_kd = np.clip(kd, cfg.kd_band[0] * nominal_kd, cfg.kd_band[1] * nominal_kd)
    return out_kp, out_kd, (out_kp != kp) | (out_kd != kd)


def slew_kp(state: CoreState, kp: Array, now: float, nominal_kp: Array, cfg: SafetyConfig) -> Array:
    """The kp to send at ``now``: ``kp`` moved from the last command's at most ``kp_slew_per_s * nominal * dt``;
    the first command after a start goes out at the nominal (hold) kp."""
    if cfg.kp_slew_per_s is None:
        return kp
    if state.last_kp is None or not math.isfinite(state.last_kp_t):
        return nominal_kp.copy()
    step_max = cfg.kp_slew_per_s * nominal_kp * max(now - state.last_kp_t, 0.0)
    return np.clip(kp, state.last_kp - step_max, state.last_kp + step_max)


def step(state: CoreState, goal: Goal | None, fb: Feedback, now: float, period: float, cfg: SafetyConfig,
         hold_kp: Array, hold_kd: Array, names: tuple[str, ...]) -> tuple[CoreState, Output]:
    """One control tick at time ``now`` (s): the new state and what to send. Pure."""
    if state.mode in SAFE_MODES:
        if state.mode == Mode.WATCHDOG and cfg.watchdog_action == "damping":
            return state, _damping(fb, cfg)
        return state, NOTHING
    limit = cfg.stale_periods * period
    if not now - fb.stamp.min() <= limit:  # the oldest reply is the largest age (NaN too: the full check)
        age = now - fb.stamp
        stale = age > limit
        if stale.any():
            i = int(np.flatnonzero(stale)[0])
            return _fault(state, f"stale feedback: motor {names[i]} has not replied for "
                                 f"{min(age[i], 1e6) * 1e3:.0f} ms (limit {cfg.stale_periods} periods)")
    if cfg.fault_on_motor_error and fb.error.any():
        i = int(np.flatnonzero(fb.error != 0)[0])
        return _fault(state, f"motor fault: {names[i]} reports error code {int(fb.error[i])}")
    if math.isfinite(state.last_goal_t) and now - state.last_goal_t > cfg.watchdog_s:
        new = replace(state, mode=Mode.WATCHDOG, reason=f"watchdog: no goal for {(now - state.last_goal_t) * 1e3:.0f}"
                      f" ms (timeout {cfg.watchdog_s * 1e3:.0f} ms), motors {cfg.watchdog_action}")
        return new, (_damping(fb, cfg) if cfg.watchdog_action == "damping" else DISABLE)
    ramp_from = state.ramp_from if state.ramp_from is not None else fb.position
    if goal is None or state.mode == Mode.HOLD:
        zeros = np.zeros(fb.position.shape[0])
        if cfg.kp_slew_per_s is None:  # no slew limit: the state stays as it is (no replace on the hot path)
            return state, Output("command", ramp_from.copy(), zeros, hold_kp, hold_kd, zeros)
        kp = slew_kp(state, hold_kp, now, hold_kp, cfg)
        return replace(state, last_kp=kp, last_kp_t=now), Output("command", ramp_from.copy(), zeros, kp, hold_kd,
                                                                 zeros)
    alpha = 1.0 if cfg.ramp_s == 0 else min(1.0, max(0.0, (now - state.ramp_t0) / cfg.ramp_s))
    if goal.kind == "position":
        p = ramp_from + alpha * (goal.p - ramp_from)
        if cfg.kp_slew_per_s is None:
            return state, Output("command", p, goal.v * alpha, goal.kp, goal.kd, goal.t * alpha)
        kp = slew_kp(state, goal.kp, now, hold_kp, cfg)
        return replace(state, last_kp=kp, last_kp_t=now), Output("command", p, goal.v * alpha, kp, goal.kd,
                                                                 goal.t * alpha)
    zeros = np.zeros(fb.position.shape[0])
    return state, Output("command", fb.position.copy(), zeros, zeros, goal.kd, goal.t * alpha)


def accept_goal(state: CoreState, goal: Goal, hold_pose: Array) -> CoreState:
    """The state after a valid goal arrives: the first one starts the ramp from ``hold_pose``."""
    if state.mode == Mode.HOLD:
        return replace(state, mode=Mode.RUN, ramp_from=hold_pose.copy(), ramp_t0=goal.stamp, last_goal_t=goal.stamp)
    # every goal of a walk lands here: the constructor, not dataclasses.replace (its field walk costs more)
    return CoreState(state.mode, state.reason, state.ramp_from, state.ramp_t0, goal.stamp, state.last_kp,
                     state.last_kp_t)


def reject(state: CoreState, reason: str) -> CoreState:
    """The error state after a refused goal or a fault found outside the tick (the next tick disables)."""
    return replace(state, mode=Mode.ERROR, reason=reason)


def _fault(state: CoreState, reason: str) -> tuple[CoreState, Output]:
    return replace(state, mode=Mode.ERROR, reason=reason), DISABLE


def _damping(fb: Feedback, cfg: SafetyConfig) -> Output:
    n = fb.position.shape[0]
    z = np.zeros(n)
    pos = np.where(np.isfinite(fb.position), fb.position, 0.0)
    return Output("command", pos, z, z, np.full(n, cfg.damping_kd), z)
