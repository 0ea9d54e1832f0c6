"""The composed control loop's update, with no I/O and an injected clock: read -> update -> write, as data.

One ``LoopCore`` owns, for one robot: the transmission (warm-started FK, feet clipping, IK), the estimator
(``estimation.estimator``'s public ``step``), the policy (``policy.core.PolicyCore``, the one step the env, the
policy node and the lockstep run, on a batch of one) and
the motor controller's safety core (``hardware.can.safety``: watchdog, limits, discontinuity, NaN, stale
feedback, motor faults). The shell (``control.loop.ControlLoop``) calls, every motor period:

    refresh(fb, now)             the safety core on the held goal: what to write at the tick's start (it also
                                 makes the motors reply)
    update(fb, tau, imu, in, now) on the replies: FK -> (every ``decimation``-th tick) policy -> IK -> safety;
                                 the command to write now, or a NOTHING output (no new goal this tick)
    estimate()                   the estimator on this tick's joint state (after the write when the policy acts
                                 on the previous tick's estimate, ``act_before_estimate``; inside ``update``
                                 otherwise)

Time (``now``, reply and IMU stamps) is monotonic seconds supplied by the caller; stage durations are read from
``perf_ns`` (default ``time.perf_counter_ns``), so a test drives the whole component in lockstep.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from slider_stack import config as C
from slider_stack.control.timing import StageTimes
from slider_stack.estimation import estimator as E
from slider_stack.hardware.can import safety as S
from slider_stack.hardware.can.controller import motor_limits
from slider_stack.hardware.can.errors import GoalRejected
from slider_stack.kinematics.transmission import Transmission, WarmMotorToJoint
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.policy.core import NONFINITE, PolicyCore, PolicyInputs
from slider_stack.policy.spec import check_gains, check_robot, controller_gains

Array = npt.NDArray[np.float64]

# stage names, in the order they run in a tick (the shell's stages included: one timer for the whole loop)
STAGES = ("refresh", "refresh_write", "reply_wait", "read", "fk", "policy", "ik", "safety", "write", "estimate",
          "handoff", "tick")


@dataclass(frozen=True)
class LoopConfig:
    """The composed loop: policy file and action scale, estimator kind and settings, whether the policy acts on
    the previous tick's estimate, decimation (0: motor rate / policy rate), the ankle clip margin (rad), the
    operator's and an external goal's freshness (s), the safety core's settings, how long a tick waits for the
    replies to its refresh (s), the loop thread's SCHED_FIFO priority (None: normal), the start-up reply wait (s)."""

    policy: str = "policies/walk.onnx"
    action_scale: float = 0.75
    estimator: str = "kalman"
    estimator_config: E.EstimatorConfig = field(default_factory=E.EstimatorConfig)
    act_before_estimate: bool = True
    decimation: int = 0
    ankle_margin: float = 0.0
    require_enable: bool = True
    max_operator_age_s: float = 0.5
    max_goal_age_s: float = 0.1  # an external joint goal (stand-up, a joystick pose) older than this is not used
    safety: S.SafetyConfig = field(default_factory=S.SafetyConfig)
    reply_wait_s: float = 0.004
    realtime_priority: int | None = None
    startup_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        if self.estimator not in ("kalman", "report"):
            raise ValueError(f"LoopConfig.estimator: kalman or report, got {self.estimator!r}")
        if self.decimation < 0:
            raise ValueError(f"LoopConfig.decimation: >= 0 (0: motor rate / policy rate), got {self.decimation}")
        if not 0.0 <= self.reply_wait_s < 0.01:
            raise ValueError(f"LoopConfig.reply_wait_s: in [0, 0.01) s, got {self.reply_wait_s}")
        if self.realtime_priority is not None and not 1 <= self.realtime_priority <= 99:
            raise ValueError(f"LoopConfig.realtime_priority: 1..99 or None, got {self.realtime_priority}")
        if not 0.0 < self.action_scale <= 1.5:
            raise ValueError(f"LoopConfig.action_scale: in (0, 1.5], got {self.action_scale}")

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], source: str = "LoopConfig", key: str = "") -> LoopConfig:
        """Build from a mapping (a graph file's ``loop:``; ``safety`` and ``estimator_config`` nested) by the config
        loader: unknown keys and wrong types refused, naming the key."""
        return C.parse(cls, raw, source, key)


@dataclass(frozen=True)
class Inputs:
    """What reaches the loop from outside it: the operator (enable, e-stop, its stamp, monotonic s), the reference
    velocity (2,) m/s, and the latest external joint goal (joint order) with its stamp (None: none)."""

    enable: bool = False
    estop: bool = False
    operator_t: float = -math.inf
    v_ref: tuple[float, float] = (0.0, 0.0)
    goal: Array | None = None
    goal_t: float = -math.inf


@dataclass
class Counters:
    """The loop's counts (for status and the summary)."""

    ticks: int = 0
    policy_steps: int = 0
    skipped_stale: int = 0
    skipped_disabled: int = 0
    skipped_nonfinite: int = 0
    external_goals: int = 0
    rejected_goals: int = 0
    dropped_joint_states: int = 0
    dropped_goals: int = 0
    health: dict[str, int] = field(default_factory=dict)


def load_policy(path: str, desc: Any, action_scale: float) -> PolicyCore:
    """The ``PolicyCore`` of an ONNX file for this robot: its spec must match the description's joints and the
    gains this loop sends (the description's motor gains); a ValueError naming the field otherwise."""
    onnx = OnnxPolicy(path)
    spec = onnx.spec
    check_robot(spec, desc, path)
    check_gains(spec, *controller_gains(desc), source=path)
    return PolicyCore(spec, onnx, action_scale)


class LoopCore:
    """FK, estimator, policy, IK and safety of one robot, stepped by the caller (see the module doc).

    Arrays in motor order are the description's motor order (the shell checks its buses give that order).
    """

    def __init__(self, desc: Any, cfg: LoopConfig, policy: PolicyCore | None = None,
                 perf_ns: Callable[[], int] = time.perf_counter_ns, times: StageTimes | None = None) -> None:
        self.desc, self.cfg, self.policy = desc, cfg, policy
        self.safety = cfg.safety
        self.names = tuple(desc.motor_names)
        self.joint_names = tuple(desc.joint_names)
        n = len(self.names)
        self.period = 1.0 / desc.motor_rate_hz
        rate = policy.spec.policy_rate_hz if policy is not None else desc.policy_rate_hz
        self.decimation = cfg.decimation or max(1, round(desc.motor_rate_hz / rate))
        self.tr = Transmission.from_description(desc)
        self.fk = WarmMotorToJoint(self.tr)
        cls = E.KalmanEstimator if cfg.estimator == "kalman" else E.ReportEstimator
        self.est = cls(desc, cfg.estimator_config)
        self.lower, self.upper = motor_limits(desc)
        self.kp = np.array([m.kp for m in desc.motors], dtype=float)
        self.kd = np.array([m.kd for m in desc.motors], dtype=float)
        self.threshold = S.discontinuity_thresholds(self.safety.discontinuity_rad, self.names)
        self.zeros = np.zeros(n)
        self.perf_ns = perf_ns
        self.times = times or StageTimes(STAGES)
        self._st = {s: i for i, s in enumerate(STAGES)}
        self.state = S.CoreState()
        self.goal: S.Goal | None = None
        self.hold_pose = np.zeros(n)
        self.disabled_sent = True
        self.policy_state = policy.initial_state(1) if policy is not None else None
        self.counts = Counters()
        self.joints: E.JointSample | None = None  # this tick's joint state (None: FK refused it)
        self.joint_t = -math.inf
        self.imu: E.ImuSample | None = None
        self.estimate: E.Estimate | None = None  # the latest estimate
        self.clips = np.zeros(n, dtype=np.int64)
        self.reason = ""
        self._estimated = True  # this tick's joint state went through the estimator
        self.goal_source = ""  # this tick's goal: "policy", "external" or "" (none)
        self.last_targets: Array | None = None  # joint targets of the latest accepted goal

    # ------------------------------------------------------------------------------------------- lifecycle
    def start(self, fb: S.Feedback, now: float) -> None:
        """Enabled and every motor replied: hold the measured pose (the first goal ramps from it)."""
        self.hold_pose = np.clip(fb.position, self.lower, self.upper)
        self.goal = None
        self.state = S.CoreState(mode=S.Mode.HOLD, ramp_from=self.hold_pose.copy())
        self.disabled_sent = False
        self.fk.reset()
        self._restart_policy()

    def warm_up(self, fb: S.Feedback, torque: Array) -> None:
        """Every stage once on the measured state, its results thrown away, before the deadlines start: the first
        calls pay for lazy imports, numpy's and onnxruntime's first paths (tens of ms on a loaded host, which
        made the first goal's tick run past the watchdog's timeout)."""
        try:
            js = self.tr.motor_to_joint(fb.position, fb.velocity, torque)  # cold: the warm FK's state untouched
            m = self.tr.joint_to_motor(self.tr.clip_feet(js.pos, self.cfg.ankle_margin))
            S.check_goal(m.pos, fb.position, self.lower, self.upper, np.full(len(self.names), np.inf), self.names)
            scratch = type(self.est)(self.desc, self.cfg.estimator_config)
            t = float(np.max(fb.stamp))
            imu = E.ImuSample(t, np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.array([0.0, 0.0, 9.81]))
            for dt in (0.0, self.period):
                est = scratch.step(t + dt, E.JointSample(t + dt, js.pos, js.vel, js.tau), imu)
            if self.policy is not None:
                self.policy.step(PolicyInputs(
                    quat=est.quat[None], gyro=np.zeros((1, 3)), linvel=np.zeros((1, 3)), height=np.array([0.6]),
                    joint_pos=js.pos[None], joint_vel=js.vel[None], v_ref=np.zeros((1, 2)), stamp=np.array([t])),
                    self.policy.initial_state(1))
        except (ValueError, ArithmeticError, GoalRejected):
            pass  # a pose the stages refuse still warmed what it reached; the real ticks report their own errors

    def stop(self, reason: str = "stopped") -> None:
        """The shell disabled the motors (stop, e-stop, shutdown)."""
        if self.state.mode not in (S.Mode.ERROR, S.Mode.WATCHDOG):
            self.state = S.CoreState(mode=S.Mode.STOPPED, reason=reason)
        self.disabled_sent = True

    def fault(self, reason: str) -> None:
        """Latch the error state from outside the update (a bus error, an internal error): the next output
        disables every motor."""
        self.state = S.reject(self.state, reason)

    # ------------------------------------------------------------------------------------------- the tick
    def refresh(self, fb: S.Feedback, now: float) -> S.Output:
        """The safety core on the held goal at the tick's start (ramp, watchdog, stale replies, faults)."""
        t0 = self.perf_ns()
        self.counts.ticks += 1
        out = self._safety(fb, now)
        self.times.record(self._st["refresh"], self.perf_ns() - t0)
        return out

    def update(self, fb: S.Feedback, torque: Array, imu: E.ImuSample | None, inputs: Inputs, now: float
               ) -> S.Output:
        """On this tick's replies (``torque``: the motors' reported torques, motor order): FK, policy on its ticks (or
        an external goal), IK, safety; what to write now (kind ``none`` when no new goal came this tick)."""
        perf, rec, st = self.perf_ns, self.times.record, self._st
        t0 = perf()
        self.imu = imu
        self._joint_state(fb, torque)
        t1 = perf()
        rec(st["fk"], t1 - t0)
        if inputs.estop and self.state.mode not in S.SAFE_MODES:
            self.state = S.reject(self.state, "operator e-stop")
        if self.state.mode in S.SAFE_MODES:  # latched (e-stop, a fault found outside the tick): disable now
            return self._safety(fb, now)
        if not self.cfg.act_before_estimate:
            self.estimate_now()
            t1 = perf()
        targets = None
        self.goal_source = ""
        if (self.counts.ticks - 1) % self.decimation == 0:
            targets = self._policy(inputs, now)
            self.goal_source = "policy" if targets is not None else ""
            t2 = perf()
            rec(st["policy"], t2 - t1)
            t1 = t2
        if targets is None and inputs.goal is not None and now - inputs.goal_t <= self.cfg.max_goal_age_s \
                and not self._policy_enabled(inputs, now):
            targets = inputs.goal  # an external goal (the stand-up routine) while the policy is not enabled
            self.counts.external_goals += 1
            self.goal_source = "external"
        if targets is None:
            return S.NOTHING
        accepted = self._ik(targets, fb, now)
        t2 = perf()
        rec(st["ik"], t2 - t1)
        if not accepted:
            self.goal_source = ""
            if self.state.mode not in S.SAFE_MODES:
                return S.NOTHING
        else:
            self.last_targets = targets
        out = self._safety(fb, now)
        rec(st["safety"], perf() - t2)
        return out

    def estimate_now(self) -> E.Estimate | None:
        """The estimator's step on this tick's joint state and the latest IMU sample (once per joint state)."""
        if self._estimated:
            return self.estimate
        t0 = self.perf_ns()
        self._estimated = True
        est = self.est.step(self.joint_t, self.joints, self.imu)
        self.estimate = est
        h = self.counts.health
        h[est.health.status] = h.get(est.health.status, 0) + 1
        self.times.record(self._st["estimate"], self.perf_ns() - t0)
        return est

    # ------------------------------------------------------------------------------------------- stages
    def _joint_state(self, fb: S.Feedback, torque: Array) -> None:
        self._estimated = False
        self.joint_t = float(fb.stamp.max())
        try:
            js = self.fk(fb.position, fb.velocity, torque)
        except (ValueError, ArithmeticError):  # NaN before the first replies, FK not converged
            self.fk.reset()
            self.counts.dropped_joint_states += 1
            self.joints = None
            return
        self.joints = E.JointSample(self.joint_t, js.pos, js.vel, js.tau)

    def _policy_enabled(self, inputs: Inputs, now: float) -> bool:
        if not self.cfg.require_enable:
            return True
        return inputs.enable and not inputs.estop and now - inputs.operator_t < self.cfg.max_operator_age_s

    def _policy(self, inputs: Inputs, now: float) -> Array | None:
        if self.policy is None:
            return None
        if not self._policy_enabled(inputs, now):
            self.counts.skipped_disabled += 1
            self._restart_policy()  # the next enable starts a fresh walk (history and clock)
            return None
        est, imu, js = self.estimate, self.imu, self.joints
        if est is None or js is None or imu is None or est.health.status != "ok" \
                or not (np.isfinite(est.position).all() and np.isfinite(est.velocity_world).all()):
            self.counts.skipped_stale += 1
            return None
        targets, self.policy_state = self.policy.step(PolicyInputs(
            quat=est.quat[None], gyro=np.asarray(imu.gyro, dtype=float)[None], linvel=est.velocity_world[None],
            height=est.position[2:3], joint_pos=js.q[None], joint_vel=js.qd[None],
            v_ref=np.asarray(inputs.v_ref, dtype=float)[None], stamp=np.array([js.t])), self.policy_state)
        if self.policy_state.status[0] == NONFINITE:
            self.counts.skipped_nonfinite += 1
            return None
        self.counts.policy_steps += 1
        return targets[0]

    def _restart_policy(self) -> None:
        if self.policy is not None:
            self.policy_state = self.policy.initial_state(1)

    def _ik(self, targets: Array, fb: S.Feedback, now: float) -> bool:
        """Joint targets -> a motor goal through the transmission and the safety core's goal checks."""
        if self.state.mode in S.SAFE_MODES or self.state.mode == S.Mode.IDLE:
            return False
        try:
            motor_pos = self.tr.clipped_motor_pos(targets, self.cfg.ankle_margin)  # clip_feet, joint_to_motor
        except (ValueError, ArithmeticError) as e:  # NonFiniteState, UnreachableAnklePose
            self.counts.dropped_goals += 1
            self.reason = f"joint goal dropped: {e}"
            return False
        try:
            p, clipped = S.check_goal(motor_pos, fb.position, self.lower, self.upper, self.threshold, self.names)
        except GoalRejected as e:
            self.counts.rejected_goals += 1
            self.state = S.reject(self.state, f"goal refused: {e}")
            return False
        self.clips += clipped
        self.goal = S.Goal("position", p, self.zeros, self.kp, self.kd, self.zeros, now)
        self.state = S.accept_goal(self.state, self.goal, self.hold_pose)
        return True

    def _safety(self, fb: S.Feedback, now: float) -> S.Output:
        self.state, out = S.step(self.state, self.goal, fb, now, self.period, self.safety, self.kp, self.kd,
                                 self.names)
        if out.kind == "disable" or (out.kind == "none" and self.state.mode in S.SAFE_MODES
                                     and not self.disabled_sent):
            self.disabled_sent = True
            return S.DISABLE
        if out.kind == "command":
            self.disabled_sent = False
            return S.Output("command", out.p.clip(self.lower, self.upper), out.v, out.kp, out.kd, out.t)
        return out
