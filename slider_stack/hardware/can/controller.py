"""The motor controller: the managers of both buses plus a 100 Hz control thread with the report's safety.

It works in MOTOR space (rad at each motor output, the protocol's frame) and takes motor goals; joint goals are
mapped by the transmission before they get here. Start-up: (optionally zero,) enable, wait for every motor's
reply, hold the measured pose, and ramp from it to the first goal. Safety (``safety.SafetyConfig``): command
watchdog, discontinuity refusal, clipping to the motor limits (counted), NaN/inf refusal, stale-feedback and
motor-fault detection; ``install_signal_handlers`` disables the motors on SIGINT/SIGTERM.
"""

from __future__ import annotations

import collections
import math
import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Self

import can
import numpy as np
import numpy.typing as npt

from slider_stack import config as C
from slider_stack.hardware.can import safety as S
from slider_stack.hardware.can.errors import BusError, EStop, GoalRejected, StaleFeedback
from slider_stack.hardware.can.manager import BusStats, MotorManager, set_realtime
from slider_stack.kinematics.transmission import Transmission
from slider_stack.robot import description as D
from slider_stack.service import ServiceThread

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ControllerConfig:
    """Controller settings: loop rate (Hz, default the description's motor rate), safety, whether to zero the
    motors at start, how long to wait for the first replies (s), and the firmware variant of the ranges."""

    rate_hz: float | None = None
    safety: S.SafetyConfig = field(default_factory=S.SafetyConfig)
    zero_on_start: bool = False
    startup_timeout_s: float = 1.0
    firmware: str | None = None
    realtime_priority: int | None = None  # SCHED_FIFO priority (1..99) of the control thread; None: normal
    reply_wait_s: float = 0.004  # after each tick's commands, how long ``on_replies`` waits for every reply
    # send each new goal at once (the control thread wakes for it) besides every tick: a goal computed from a
    # tick's states then acts a few ms after them instead of waiting for the next tick (one period less delay)
    send_on_goal: bool = False


    def __post_init__(self) -> None:
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 2000.0):
            raise ValueError(f"ControllerConfig.rate_hz: in [1, 2000] Hz, got {self.rate_hz}")
        if not self.startup_timeout_s > 0:
            raise ValueError("ControllerConfig.startup_timeout_s must be > 0")
        if self.realtime_priority is not None and not 1 <= self.realtime_priority <= 99:
            raise ValueError(f"ControllerConfig.realtime_priority: 1..99 or None, got {self.realtime_priority}")

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], source: str = "ControllerConfig", key: str = "") -> ControllerConfig:
        """Build from a dict (e.g. YAML; ``safety`` a nested dict) by the config loader: unknown keys, wrong types
        refused, naming the key."""
        return C.parse(cls, raw, source, key)


@dataclass(frozen=True)
class ControllerStatus:
    """A snapshot: mode and reason, goal clip counts per motor, ticks, overruns, the latest feedback (rad, rad/s,
    Nm, C, error code per motor) and each bus's counters (error frames, bus-off, unknown ids, malformed, ...)."""

    mode: S.Mode
    reason: str
    clip_counts: tuple[int, ...]
    ticks: int
    overruns: int
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    torque: tuple[float, ...]
    temperature: tuple[float | None, ...] = ()
    error: tuple[int | None, ...] = ()
    buses: tuple[tuple[str, BusStats], ...] = ()


def motor_limits(desc: D.RobotDescription) -> tuple[Array, Array]:
    """Motor-space position limits (rad), (10,) each, in description order, within each model's protocol range.

    Direct and slide motors: the joint limits mapped through ``kinematics.transmission`` (direction, zero offset,
    slide ratio); ankle motors: the description's crank range ``ankle.motor_limits`` through the same
    crank convention (psi = direction * (theta - zero_offset)).
    """

    tr = Transmission.from_description(desc)
    jidx = {n: i for i, n in enumerate(desc.joint_names)}
    q_lo, q_hi = np.array(desc.nominal_pose), np.array(desc.nominal_pose)
    for m in desc.motors:
        if m.role != "ankle":
            q_lo[jidx[m.joint]], q_hi[jidx[m.joint]] = desc.joint(m.joint).limits
    a = np.asarray(tr.joint_to_motor(q_lo, check_motor_limits=False).pos, dtype=float)
    b = np.asarray(tr.joint_to_motor(q_hi, check_motor_limits=False).pos, dtype=float)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    for i, m in enumerate(desc.motors):
        if m.role == "ankle":
            ends = np.array(desc.ankle.motor_limits) * m.direction + m.zero_offset
            lo[i], hi[i] = ends.min(), ends.max()
        lo[i] = max(lo[i], -m.model.p_max)
        hi[i] = min(hi[i], m.model.p_max)
    return lo, hi


class MotorController:
    """Both buses' managers and the control thread. Arrays are (N,) in the controller's motor order."""

    def __init__(self, managers: Sequence[MotorManager], lower: npt.ArrayLike, upper: npt.ArrayLike,
                 hold_kp: npt.ArrayLike, hold_kd: npt.ArrayLike, config: ControllerConfig = ControllerConfig(),
                 rate_hz: float = 100.0) -> None:
        self.managers = tuple(managers)
        self.names = tuple(m.spec.name for mgr in self.managers for m in mgr.motors)
        n = len(self.names)
        self.lower, self.upper = (np.asarray(a, dtype=float).reshape(n) for a in (lower, upper))
        self.hold_kp, self.hold_kd = (np.broadcast_to(np.asarray(a, dtype=float), (n,)).copy()
                                      for a in (hold_kp, hold_kd))
        if np.any(self.lower >= self.upper):
            raise ValueError("MotorController: every lower limit must be below its upper limit")
        self.config = config
        self.period = 1.0 / (config.rate_hz or rate_hz)
        self._threshold = S.discontinuity_thresholds(config.safety.discontinuity_rad, self.names)
        self._slices = []
        start = 0
        for mgr in self.managers:
            self._slices.append(slice(start, start + len(mgr.motors)))
            start += len(mgr.motors)
        self._lock = threading.RLock()  # re-entrant: a signal handler may stop() while the main thread holds it
        self._core = S.CoreState()
        self._goal: S.Goal | None = None
        self._hold_pose = np.zeros(n)
        self._clips = np.zeros(n, dtype=np.int64)
        self._gain_clips = np.zeros(n, dtype=np.int64)  # goals whose kp/kd the safety bands clipped, per motor
        self._ticks = 0
        self._overruns = 0
        self.overrun_log: list[tuple[int, float]] = []  # (tick, s behind) of each overrun (the first 100)
        self._disabled_sent = True
        self.tick_lateness: collections.deque[float] = collections.deque(maxlen=100_000)  # s, for the benchmark
        self._stop = threading.Event()
        self._new_goal = threading.Event()  # set by a goal when send_on_goal; the control thread sends it
        self.goal_sends = 0  # commands sent for a new goal between ticks (send_on_goal)
        self._service = ServiceThread(self._loop, "motor-controller", self._stop, join_timeout_s=1.0)
        self.realtime = False  # whether the control thread got its SCHED_FIFO priority
        # called in the control thread once a tick's replies are in (or reply_wait_s passed): publishing the
        # states from here keeps them in phase with the commands, so a goal computed from them is sent at the
        # very next tick (one period of delay) instead of a timer's random phase (up to two)
        self.on_replies: Callable[[], None] | None = None
        self.reply_callback_errors = 0
        # the loop latency, defined as in the composed loop (control.loop): from the reader's stamp of the newest
        # reply a goal's state used (``goal_ref_t``, set with the goal) to the first write of that goal
        self.goal_latency: collections.deque[float] = collections.deque(maxlen=100_000)  # s
        self._goal_ref_t: float | None = None

    @classmethod
    def from_description(cls, desc: D.RobotDescription, buses: Mapping[str, can.BusABC],
                         config: ControllerConfig = ControllerConfig()) -> MotorController:
        """A controller for every described motor: one manager per bus name in ``buses`` (e.g. can0, can1);
        order, limits and hold gains (the robot's kp/kd) from the description."""
        names = list(dict.fromkeys(m.bus for m in desc.motors))
        missing = [b for b in names if b not in buses]
        if missing:
            raise ValueError(f"no bus given for {missing}; the description uses buses {names}")
        managers = [MotorManager.from_description(buses[b], desc, b, config.firmware) for b in names]
        for mgr in managers:
            mgr.realtime_priority = config.realtime_priority
        by_name = {m.name: (i, m) for i, m in enumerate(desc.motors)}
        order = [by_name[m.spec.name][0] for mgr in managers for m in mgr.motors]
        lo, hi = motor_limits(desc)
        kp = np.array([desc.motors[i].kp for i in order])
        kd = np.array([desc.motors[i].kd for i in order])
        return cls(managers, lo[order], hi[order], kp, kd, config, desc.motor_rate_hz)

    # ------------------------------------------------------------------------------------------- lifecycle
    def start(self) -> Self:
        """Start readers, (zero,) enable, wait for every reply, hold the measured pose, start the loop.

        Raises StaleFeedback (naming a motor; every motor is disabled again) if a motor does not answer within
        ``startup_timeout_s``, BusError if a send fails.
        """
        if self._service.running:
            raise RuntimeError("MotorController.start: already running; call stop() or reset()")
        for mgr in self.managers:
            mgr.start()
        try:
            since = time.monotonic()
            for mgr in self.managers:
                if self.config.zero_on_start:
                    mgr.zero()
                mgr.enable()
            for mgr in self.managers:
                if not mgr.wait_replies(since, self.config.startup_timeout_s):
                    late = next(m.spec.name for m in mgr.motors if m.state.stamp < since)
                    raise StaleFeedback(late, self.config.startup_timeout_s)
            # every bus has answered, but one may have answered long before another (a bus that is slow at
            # start-up): ask again on each bus whose replies are older than a period, so the first tick's
            # staleness check sees fresh replies from every bus. A slow bus asked again (a loaded host can delay
            # this thread past a period, so both may be) leaves the others' replies old in turn: ask those
            # again, once older than half the staleness limit, a few rounds at most
            def old_buses(margin: float) -> list[MotorManager]:
                now = time.monotonic()
                return [mgr for mgr in self.managers if min(m.state.stamp for m in mgr.motors) < now - margin]

            old = old_buses(self.period)
            for _ in range(3):
                if not old:
                    break
                since = time.monotonic()
                for mgr in old:
                    mgr.enable()
                for mgr in old:
                    if not mgr.wait_replies(since, self.config.startup_timeout_s):
                        late = next(m.spec.name for m in mgr.motors if m.state.stamp < since)
                        raise StaleFeedback(late, self.config.startup_timeout_s)
                old = old_buses(max(self.period, 0.5 * self.config.safety.stale_periods * self.period))
        except (StaleFeedback, BusError):
            self._disable_all()
            raise
        fb = self._feedback()
        with self._lock:
            self._hold_pose = np.clip(fb.position, self.lower, self.upper)
            self._goal = None
            self._core = S.CoreState(mode=S.Mode.HOLD, ramp_from=self._hold_pose.copy())
            self._disabled_sent = False
        self._service.start()
        return self

    def stop(self) -> None:
        """Stop the loop and disable every motor (idempotent; safe from a signal handler)."""
        self._stop.set()
        self._new_goal.set()  # wake a control thread waiting for a goal
        self._disable_all()  # first: motors off at once, even if the loop is mid-tick
        self._service.stop()
        self._disable_all()  # again: a tick that was already sending cannot leave a motor enabled
        with self._lock:
            if self._core.mode not in (S.Mode.ERROR, S.Mode.WATCHDOG):
                self._core = S.CoreState(mode=S.Mode.STOPPED, reason="stopped")
        for mgr in self.managers:
            mgr.close()

    def reset(self) -> Self:
        """Leave the error/watchdog state: stop, then start again (enable, hold, ramp to the next goal)."""
        self.stop()
        return self.start()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------------------------------- goals
    def set_position_goal(self, p: npt.ArrayLike, v: npt.ArrayLike = 0.0, kp: npt.ArrayLike | None = None,
                          kd: npt.ArrayLike | None = None, t: npt.ArrayLike = 0.0, ref_t: float | None = None) -> Array:
        """Position goal (rad, (N,)), with velocity, gains (default the hold gains) and feed-forward torque.

        Clips to the motor limits (counted), the gains into the safety config's kp/kd bands (counted,
        ``gain_clip_counts``; the control tick then slews kp), returns the clipped goal. Raises GoalRejected (and
        latches the error state: every motor is disabled on the next tick) for NaN/inf or a jump beyond the
        threshold; EStop if the controller is already latched.
        """
        n = len(self.names)
        with self._lock:
            self._check_running()
            try:
                vv = S.check_finite("velocity", v, n, self.names)
                kpp = S.check_finite("kp", self.hold_kp if kp is None else kp, n, self.names)
                kdd = S.check_finite("kd", self.hold_kd if kd is None else kd, n, self.names)
                tt = S.check_finite("torque", t, n, self.names)
                goal, clipped = S.check_goal(p, self._feedback().position, self.lower, self.upper,
                                             self._threshold, self.names)
            except GoalRejected as e:
                self._core = S.reject(self._core, f"goal refused: {e}")
                raise
            kpp, kdd, gains_clipped = S.check_gains(kpp, kdd, self.hold_kp, self.hold_kd, self.config.safety)
            self._clips += clipped
            self._gain_clips += gains_clipped
            self._goal_ref_t = ref_t
            self._accept(S.Goal("position", goal, vv, kpp, kdd, tt, time.monotonic()))
            return goal

    def set_torque_goal(self, t: npt.ArrayLike, kd: npt.ArrayLike = 0.0) -> None:
        """Torque goal (Nm, (N,)) with optional damping kd; GoalRejected/EStop as for position goals."""
        n = len(self.names)
        with self._lock:
            self._check_running()
            try:
                tt = S.check_finite("torque", t, n, self.names)
                kdd = S.check_finite("kd", kd, n, self.names)
            except GoalRejected as e:
                self._core = S.reject(self._core, f"goal refused: {e}")
                raise
            z = np.zeros(n)
            self._accept(S.Goal("torque", z, z, z, kdd, tt, time.monotonic()))

    def _check_running(self) -> None:
        if self._core.mode in (S.Mode.ERROR, S.Mode.WATCHDOG):
            raise EStop(self._core.reason)
        if self._core.mode in (S.Mode.IDLE, S.Mode.STOPPED):
            raise EStop("controller not started")

    def _accept(self, goal: S.Goal) -> None:
        self._goal = goal
        self._core = S.accept_goal(self._core, goal, self._hold_pose)
        if self.config.send_on_goal:
            self._new_goal.set()

    # ------------------------------------------------------------------------------------------- state
    def _feedback(self) -> S.Feedback:
        states = [s for mgr in self.managers for s in mgr.states()]
        return S.Feedback(np.array([s.position for s in states]), np.array([s.velocity for s in states]),
                          np.array([s.stamp for s in states]),
                          np.array([s.error or 0 for s in states], dtype=np.int64))

    @property
    def gain_clip_counts(self) -> tuple[int, ...]:
        """Per motor: position goals whose kp or kd the safety config's bands clipped."""
        with self._lock:
            return tuple(int(c) for c in self._gain_clips)

    def status(self) -> ControllerStatus:
        """A snapshot of mode, reason, clip counts, feedback and bus counters."""
        states = [s for mgr in self.managers for s in mgr.states()]
        buses = tuple((mgr.name, mgr.stats()) for mgr in self.managers)
        with self._lock:
            return ControllerStatus(self._core.mode, self._core.reason, tuple(int(c) for c in self._clips),
                                    self._ticks, self._overruns, tuple(s.position for s in states),
                                    tuple(s.velocity for s in states), tuple(s.torque for s in states),
                                    tuple(s.temperature for s in states), tuple(s.error for s in states), buses)

    # ------------------------------------------------------------------------------------------- the loop
    def _loop(self) -> None:
        # on the robot: run as root or with CAP_SYS_NICE; elsewhere the loop runs at normal priority
        self.realtime = set_realtime(self.config.realtime_priority)
        next_t = time.monotonic() + self.period
        while not self._stop.is_set():
            self._wait_until(next_t)
            if self._stop.is_set():
                break
            now = time.monotonic()
            self.tick_lateness.append(now - next_t)
            self._tick(now)
            if self.on_replies is not None:
                end = min(now + self.config.reply_wait_s, next_t + self.period * 0.8)
                for mgr in self.managers:
                    mgr.wait_replies(now, max(end - time.monotonic(), 0.0))
                try:
                    self.on_replies()
                except Exception:  # noqa: BLE001 - a publisher's failure must not stop the motors' loop
                    self.reply_callback_errors += 1
            next_t += self.period
            if time.monotonic() > next_t + self.period:  # fell behind by a whole period: skip, do not burst
                self._overruns += 1
                if len(self.overrun_log) < 100:
                    self.overrun_log.append((self._ticks, time.monotonic() - next_t))
                next_t = time.monotonic() + self.period

    def _wait_until(self, deadline: float) -> None:
        """Sleep to ``deadline`` (monotonic s); with send_on_goal, send each goal that arrives meanwhile."""
        while not self._stop.is_set():
            delay = deadline - time.monotonic()
            if delay <= 0:
                return
            if not self.config.send_on_goal:
                self._stop.wait(delay)
                continue
            if self._new_goal.wait(delay):
                self._new_goal.clear()
                if not self._stop.is_set():
                    self._tick(time.monotonic(), count=False)
                    self.goal_sends += 1

    def _tick(self, now: float, count: bool = True) -> None:
        try:
            fb = self._feedback()
            with self._lock:
                core, out = S.step(self._core, self._goal, fb, now, self.period, self.config.safety,
                                   self.hold_kp, self.hold_kd, self.names)
                self._core = core
                if count:
                    self._ticks += 1
                need_disable = out.kind == "disable" or (
                    out.kind == "none" and core.mode in S.SAFE_MODES and not self._disabled_sent)
            if self._stop.is_set():
                return  # stop() disables the motors; send nothing after it
            if need_disable:
                self._disable_all()
            elif out.kind == "command":
                p = np.clip(out.p, self.lower, self.upper)  # the ramp and damping stay inside the limits too
                with self._lock:
                    ref, self._goal_ref_t = self._goal_ref_t, None
                sent = min(mgr.send_commands(p[sl], out.v[sl], out.kp[sl], out.kd[sl], out.t[sl])
                           for mgr, sl in zip(self.managers, self._slices))
                if ref is not None:
                    self.goal_latency.append(sent - ref)
        except BusError as e:
            with self._lock:
                self._core = S.reject(self._core, f"bus error: {e}")
            self._disable_all()
        except Exception as e:  # noqa: BLE001 - the control thread must fail safe, never die silently
            with self._lock:
                self._core = S.reject(self._core, f"internal error: {type(e).__name__}: {e}")
            self._disable_all()

    def _disable_all(self) -> None:
        for mgr in self.managers:
            try:
                mgr.disable()
            except BusError:
                pass  # counted by the manager; try the other bus anyway
        self._disabled_sent = True


def install_signal_handlers(controller: MotorController) -> Callable[[], None]:
    """On SIGINT/SIGTERM: disable the motors, then raise KeyboardInterrupt / SystemExit(128 + signal).

    Call from the main thread; returns a function that restores the previous handlers.
    """
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def handler(signum: int, frame: object) -> None:
        controller.stop()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    for s in previous:
        signal.signal(s, handler)

    def restore() -> None:
        for s, h in previous.items():
            signal.signal(s, h)

    return restore
