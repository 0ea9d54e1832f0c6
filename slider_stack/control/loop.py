"""The composed control loop's shell: one thread, read -> update -> write every motor period, nothing else.

Per tick (10 ms): the safety core's output on the held goal goes to both buses (``refresh``: the motors answer
every command, so this is also what makes them reply), the thread waits at most ``reply_wait_s`` for every reply
(the managers' reader threads keep the latest per motor), reads them and the IMU reader's latest line, runs
``LoopCore.update`` (FK, policy on its ticks, IK, safety) and writes the new command at once; then the estimator
(when the policy acts on the previous estimate), the heartbeat, and the tick's snapshot into the handoff ring
(``Handoff`` in-process, ``control.shm.ShmRing`` to the DDS bridge's process; a full ring drops and counts, the
DDS side never blocks this thread). No DDS and no serialisation here; the feedback arrays and the snapshot rows
are preallocated (the cores' own small arrays remain); ``gc`` is frozen after start-up, so a collection only
walks what was made since. The thread asks for SCHED_FIFO ``realtime_priority`` and
reports whether it got it (``sched_policy``).

The loop latency, defined once for this loop and for the three-process graph: on a tick whose policy step made a
command, from the reader's stamp of the last reply that command's joint state used to the command's write.
"""

from __future__ import annotations

import gc
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from slider_stack.control.core import STAGES, Inputs, LoopCore
from slider_stack.control.timing import WINDOW, percentiles_us
from slider_stack.control.watchdog import Heartbeat
from slider_stack.estimation import estimator as E
from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can import safety as S
from slider_stack.hardware.can.errors import BusError, StaleFeedback
from slider_stack.hardware.can.manager import MotorManager, set_realtime
from slider_stack.service import ServiceThread

# the tick's snapshot, one float64 row: what the DDS side publishes (joint_states, motor states, odom, goals)
SNAP = {"t": slice(0, 1), "q": slice(1, 11), "qd": slice(11, 21), "tau_j": slice(21, 31),
        "mp": slice(31, 41), "mv": slice(41, 51), "mt": slice(51, 61), "merr": slice(61, 71),
        "pos": slice(71, 74), "quat": slice(74, 78), "vel_body": slice(78, 81), "gyro": slice(81, 84),
        "health": slice(84, 85), "goal": slice(85, 95), "has_goal": slice(95, 96), "joints_ok": slice(96, 97),
        "est_t": slice(97, 98), "mode": slice(98, 99), "goal_t": slice(99, 100)}
SNAP_WIDTH = 100
HEALTH_CODE = {"ok": 0.0, "degraded": 1.0, "lost": 2.0, "init": 3.0}
MODES = tuple(m.value for m in S.Mode)  # the row's mode code is the index here
# the inputs block the DDS side writes: enable, estop, operator stamp (monotonic s), v_ref x y, goal stamp, goal
INPUTS = {"enable": 0, "estop": 1, "operator_t": 2, "vx": 3, "vy": 4, "goal_t": 5, "goal": slice(6, 16)}
INPUTS_WIDTH = 16
# the IMU ring: the reader's stamp (monotonic s), quaternion w x y z, gyro, acc
IMU_WIDTH = 11


def inputs_row(inputs: Inputs) -> np.ndarray:
    """An ``Inputs`` as the inputs block's row (the DDS side's write)."""
    row = np.full(INPUTS_WIDTH, np.nan)
    row[INPUTS["enable"]], row[INPUTS["estop"]] = float(inputs.enable), float(inputs.estop)
    row[INPUTS["operator_t"]], row[INPUTS["vx"]], row[INPUTS["vy"]] = inputs.operator_t, *inputs.v_ref
    row[INPUTS["goal_t"]] = inputs.goal_t
    if inputs.goal is not None:
        row[INPUTS["goal"]] = inputs.goal
    return row


def inputs_from_row(row: np.ndarray) -> Inputs:
    """The inputs block's row as ``Inputs`` (built on the loop's thread only when the block changed)."""
    goal = row[INPUTS["goal"]]
    return Inputs(bool(row[INPUTS["enable"]]), bool(row[INPUTS["estop"]]), float(row[INPUTS["operator_t"]]),
                  (float(row[INPUTS["vx"]]), float(row[INPUTS["vy"]])),
                  goal.copy() if np.all(np.isfinite(goal)) else None, float(row[INPUTS["goal_t"]]))


class Handoff:
    """A single-producer, single-consumer ring of float64 rows; ``claim`` None when full (then ``dropped``)."""

    def __init__(self, rows: int = 64, width: int = SNAP_WIDTH) -> None:
        self.buf = np.zeros((rows, width))
        self.rows = rows
        self.head = 0  # next row to write (producer only)
        self.tail = 0  # next row to read (consumer only)
        self.dropped = 0
        self.pushed = 0

    def claim(self) -> np.ndarray | None:
        """The next free row to fill (None, counted, when the consumer is a full ring behind)."""
        if self.head - self.tail >= self.rows:
            self.dropped += 1
            return None
        return self.buf[self.head % self.rows]

    def commit(self) -> None:
        """Publish the claimed row."""
        self.head += 1
        self.pushed += 1

    def take(self, out: np.ndarray) -> bool:
        """Copy the oldest row into ``out`` (False when empty)."""
        if self.tail >= self.head:
            return False
        out[:] = self.buf[self.tail % self.rows]
        self.tail += 1
        return True


def imu_from_reader(sample: Any) -> E.ImuSample | None:
    """The serial reader's latest line as the estimator's sample (its stamp is the reader's monotonic clock)."""
    if sample is None:
        return None
    return E.ImuSample(float(sample.stamp), sample.quat, sample.gyro, sample.acc)


def _bias_stats(est: Any) -> dict[str, Any]:
    """The estimator's zero-rate updates and gyro bias estimate (rad/s), where it has them (the Kalman filter)."""
    bias = getattr(est, "gyro_bias", None)
    return {"estimator_rest_updates": getattr(est, "rest_updates", None),
            "estimator_gyro_bias": None if bias is None else [round(float(b), 5) for b in bias]}


def sched_policy_name() -> str:
    """The calling thread's scheduling policy, e.g. 'SCHED_FIFO 80' or 'SCHED_OTHER nice 0'."""
    try:
        pol = os.sched_getscheduler(0)
        prio = os.sched_getparam(0).sched_priority
    except (OSError, AttributeError):
        return "unknown"
    if pol == os.SCHED_FIFO:
        return f"SCHED_FIFO {prio}"
    if pol == getattr(os, "SCHED_RR", -1):
        return f"SCHED_RR {prio}"
    return f"SCHED_OTHER nice {os.nice(0)}"


class ManagersIO:
    """The loop's buses: one ``MotorManager`` per bus, read on the loop's own thread (as ros2_control's
    ``read()``): no reader thread, so no frame handed between threads and no GIL passed back and forth per reply.

    ``drain`` routes what arrived since the last tick (the replies to its commands: stamped before this tick's
    writes, so they never count as replies to them); ``wait_replies`` reads each bus in turn until every motor
    answered this tick's refresh (a bus read second has kept its frames in the kernel meanwhile)."""

    def __init__(self, managers: Sequence[MotorManager], clock: Callable[[], float] = time.monotonic) -> None:
        self.managers = tuple(managers)
        self.names = tuple(m.spec.name for mgr in self.managers for m in mgr.motors)
        self.clock = clock
        self._slices = []
        start = 0
        for mgr in self.managers:
            self._slices.append(slice(start, start + len(mgr.motors)))
            start += len(mgr.motors)

    def start(self, timeout_s: float) -> None:
        """Enable, wait for every reply; StaleFeedback naming a silent motor (all disabled again)."""
        try:
            self.drain()
            since = self.clock()
            for mgr in self.managers:
                mgr.enable()
            for mgr in self.managers:
                if not mgr.poll_replies(since, max(since + timeout_s - self.clock(), 0.0)):
                    late = next(m.spec.name for m in mgr.motors if m.state.stamp < since)
                    raise StaleFeedback(late, timeout_s)
        except (StaleFeedback, BusError):
            self.disable_all()
            raise

    def read(self, fb: S.Feedback, tau: np.ndarray) -> None:
        """The latest reply of every motor into the preallocated arrays."""
        states = [s for mgr in self.managers for s in mgr.states()]
        # one slice store per field (not one numpy item store per motor and field)
        fb.position[:] = [s.position for s in states]
        fb.velocity[:] = [s.velocity for s in states]
        tau[:] = [s.torque for s in states]
        fb.stamp[:] = [s.stamp for s in states]
        fb.error[:] = [s.error or 0 for s in states]

    def write(self, out: S.Output) -> float:
        """One MIT command per motor on every bus; the first send's time (monotonic s)."""
        sent = math.inf
        cols = (out.p.tolist(), out.v.tolist(), out.kp.tolist(), out.kd.tolist(), out.t.tolist())  # once, not per bus
        for mgr, sl in zip(self.managers, self._slices):
            sent = min(sent, mgr.send_commands(*(c[sl] for c in cols)))
        return sent

    def warm_up(self) -> None:
        """The command codec's first call (nothing is sent)."""
        for mgr in self.managers:
            n = len(mgr.motors)
            P.encode_commands(np.zeros(n), 0.0, 0.0, 0.0, 0.0, [m.spec.ranges for m in mgr.motors])

    def drain(self) -> None:
        """Route every frame waiting on every bus."""
        for mgr in self.managers:
            mgr.drain()

    def wait_replies(self, since: float, timeout_s: float) -> bool:
        """Read until every motor replied after ``since`` or ``timeout_s`` passed; whether all did."""
        deadline = since + timeout_s
        ok = True
        for mgr in self.managers:
            ok &= mgr.poll_replies(since, max(deadline - self.clock(), 0.0))
        return ok

    def disable_all(self) -> None:
        for mgr in self.managers:
            try:
                mgr.disable()
            except BusError:
                pass  # counted by the manager; the other bus still goes

    def close(self) -> None:
        self.drain()  # what the last commands' replies said is counted, not left in the port


class ControlLoop:
    """The thread around a ``LoopCore``: the buses (``ManagersIO``, or a lockstep test's), the IMU reader's
    latest, the heartbeat, the ring.

    ``inputs`` holds the latest ``Inputs`` (operator, cmd_vel, external goal), set by the DDS side with a plain
    attribute swap; ``imu()`` returns the latest IMU sample (``SerialImuReader.latest``, or a test's).
    """

    def __init__(self, core: LoopCore, io: Any, imu: Callable[[], Any], heartbeat: Heartbeat | None = None,
                 handoff: Any = None, clock: Callable[[], float] = time.monotonic, inputs_block: Any = None,
                 on_reason: Callable[[str], None] | None = None) -> None:
        self.core = core
        self.io = io
        names = tuple(io.names)
        if names != core.names:
            raise ValueError(f"the buses give motors {list(names)}, the description's order is {list(core.names)}")
        self.imu = imu
        self.heartbeat = heartbeat
        self.handoff = handoff or Handoff()
        self.clock = clock
        self.inputs = Inputs()
        self.inputs_block = inputs_block  # a ShmBlock the DDS bridge writes (None: ``inputs`` is set directly)
        self._inputs_row = np.zeros(INPUTS_WIDTH)
        self.on_reason = on_reason  # called when the safety core's reason changes (rare: the bridge's status)
        self._reason = ""
        self.period = core.period
        n = len(names)
        self.fb = S.Feedback(np.full(n, np.nan), np.full(n, np.nan), np.full(n, -np.inf), np.zeros(n, np.int64))
        self.torque = np.zeros(n)
        self.latency_ns = np.zeros(WINDOW, dtype=np.int64)
        self.latency_n = 0
        self.misses = 0
        self.max_consecutive_misses = 0
        self._consecutive = 0
        self.reply_timeouts = 0
        self.bus_errors = 0
        self.internal_errors = 0
        self.last_error = ""
        self.realtime = False
        self.sched_policy = "not started"
        self.gc_frozen = 0
        self._stop = threading.Event()
        self._service = ServiceThread(self._run, "control-loop", self._stop, join_timeout_s=1.0)
        self._times = core.times
        self._st = {s: i for i, s in enumerate(STAGES)}

    # ------------------------------------------------------------------------------------------- lifecycle
    def start(self, thread: bool = True) -> ControlLoop:
        """Readers up, enable, wait for every reply, hold the measured pose, freeze gc, start the thread (a
        lockstep test passes ``thread=False`` and calls ``tick`` itself).

        Raises StaleFeedback naming a motor that did not answer (every motor disabled again), BusError."""
        self.io.start(self.core.cfg.startup_timeout_s)
        self._read()
        self.core.warm_up(self.fb, self.torque)
        if hasattr(self.io, "warm_up"):
            self.io.warm_up()
        self._read()
        self.core.start(self.fb, self.clock())
        gc.collect()
        gc.freeze()  # everything built so far is permanent: the loop's collections skip it
        self.gc_frozen = gc.get_freeze_count()
        self._stop.clear()
        if not thread:
            self._arm()
            return self
        self._service.start()  # the loop asks for SCHED_FIFO from inside its own thread (``_run``)
        return self

    def stop(self, reason: str = "stopped") -> None:
        """Disable every motor, stop the thread, disable again, disarm the watchdog (idempotent)."""
        self._stop.set()
        self._disable_all()
        self._service.stop()  # joined, except from the loop's own thread
        self._disable_all()
        self.core.stop(reason)
        if self.heartbeat is not None:
            self.heartbeat.disarm(int(self.clock() * 1e9))
        self.io.close()

    @property
    def alive(self) -> bool:
        return self._service.running

    # ------------------------------------------------------------------------------------------- the thread
    def _arm(self) -> None:
        if self.heartbeat is not None:  # armed by the loop's own thread, right before its first tick
            self.heartbeat.arm(int(self.clock() * 1e9))

    def _run(self) -> None:
        self.realtime = set_realtime(self.core.cfg.realtime_priority)
        self.sched_policy = sched_policy_name()
        self._arm()
        next_t = self.clock()
        while not self._stop.is_set():
            delay = next_t - self.clock()
            if delay > 0 and self._stop.wait(delay):
                break
            self.tick(self.clock())
            next_t += self.period
            now = self.clock()
            if now > next_t:  # the tick ran into the next period: a miss; a whole period behind: skip, no burst
                self.misses += 1
                self._consecutive += 1
                self.max_consecutive_misses = max(self.max_consecutive_misses, self._consecutive)
                if now > next_t + self.period:
                    next_t = now + self.period
            else:
                self._consecutive = 0

    def tick(self, now: float) -> None:
        """One read -> update -> write cycle at ``now`` (public: a lockstep test calls it with its own clock)."""
        perf, rec, st, core = time.perf_counter_ns, self._times.record, self._st, self.core
        t_tick = perf()
        try:
            self.io.drain()
            self._read()
            out = core.refresh(self.fb, now)
            t0 = perf()
            sent_t = self._write(out)
            t1 = perf()
            rec(st["refresh_write"], t1 - t0)
            if sent_t is not None and self.core.cfg.reply_wait_s > 0 \
                    and not self.io.wait_replies(sent_t, self.core.cfg.reply_wait_s):
                self.reply_timeouts += 1
            t2 = perf()
            rec(st["reply_wait"], t2 - t1)
            self._read()
            imu = imu_from_reader(self.imu())
            if self.inputs_block is not None and self.inputs_block.read_new(self._inputs_row):
                self.inputs = inputs_from_row(self._inputs_row)
            t3 = perf()
            rec(st["read"], t3 - t2)
            out = core.update(self.fb, self.torque, imu, self.inputs, self.clock())
            t4 = perf()
            if out.kind != "none":
                goal_t = self._write(out)
                rec(st["write"], perf() - t4)
                if goal_t is not None and out.kind == "command" and core.goal_source == "policy":
                    self._latency(goal_t)
            core.estimate_now()
            t5 = perf()
            self._handoff(now)
            rec(st["handoff"], perf() - t5)
            if self.heartbeat is not None:
                self.heartbeat.beat(int(self.clock() * 1e9))
                if self.heartbeat.tripped() and core.state.mode not in S.SAFE_MODES:
                    core.fault("the loop watchdog disabled every motor: this loop was late past its timeout")
            reason = core.state.reason or core.reason
            if reason != self._reason and self.on_reason is not None:
                self._reason = reason
                self.on_reason(reason)
        except BusError as e:
            self.bus_errors += 1
            self.last_error = str(e)
            core.fault(f"bus error: {e}")
            self._disable_all()
        except Exception as e:  # noqa: BLE001 - the loop must fail safe, never die silently
            self.internal_errors += 1
            self.last_error = f"{type(e).__name__}: {e}"
            core.fault(f"internal error: {self.last_error}")
            self._disable_all()
        rec(st["tick"], perf() - t_tick)

    # ------------------------------------------------------------------------------------------- I/O
    def _read(self) -> None:
        self.io.read(self.fb, self.torque)

    def _write(self, out: S.Output) -> float | None:
        """Put an output on the buses; the send time (monotonic s) of a command, None otherwise."""
        if self._stop.is_set():
            return None
        if out.kind == "disable":
            self._disable_all()
            return None
        if out.kind != "command":
            return None
        return self.io.write(out)

    def _disable_all(self) -> None:
        self.io.disable_all()
        self.core.disabled_sent = True

    def _latency(self, write_t: float) -> None:
        """The command written at ``write_t`` acts on the replies read this tick: the newest reply's stamp."""
        newest = float(np.max(self.fb.stamp))
        if math.isfinite(newest):
            self.latency_ns[self.latency_n % WINDOW] = int((write_t - newest) * 1e9)
            self.latency_n += 1

    def _handoff(self, now: float) -> None:
        row = self.handoff.claim()
        if row is None:
            return
        core, fb = self.core, self.fb
        row[SNAP["t"]] = core.joint_t
        js = core.joints
        row[SNAP["joints_ok"]] = 0.0 if js is None else 1.0
        if js is not None:
            row[SNAP["q"]], row[SNAP["qd"]], row[SNAP["tau_j"]] = js.q, js.qd, js.tau
        row[SNAP["mp"]], row[SNAP["mv"]], row[SNAP["mt"]], row[SNAP["merr"]] = (fb.position, fb.velocity,
                                                                                self.torque, fb.error)
        est = core.estimate
        if est is not None:
            row[SNAP["pos"]], row[SNAP["quat"]], row[SNAP["vel_body"]] = est.position, est.quat, est.velocity_body
            row[SNAP["health"]] = HEALTH_CODE.get(est.health.status, 2.0)
            row[SNAP["est_t"]] = est.t
        else:
            row[SNAP["health"]] = 3.0
        imu = core.imu
        row[SNAP["gyro"]] = imu.gyro if imu is not None else np.nan
        row[SNAP["mode"]] = MODES.index(core.state.mode.value)
        row[SNAP["goal_t"]] = core.goal.stamp if core.goal is not None else -np.inf
        fresh = core.goal_source == "policy" and core.last_targets is not None
        row[SNAP["has_goal"]] = 1.0 if fresh else 0.0
        if fresh:
            row[SNAP["goal"]] = core.last_targets
        self.handoff.commit()

    # ------------------------------------------------------------------------------------------- results
    def stats(self) -> dict[str, Any]:
        """Stage times, loop latency, misses, counts, scheduling (JSON-able)."""
        c = self.core.counts
        lat = self.latency_ns[:min(self.latency_n, WINDOW)]
        return {"loop_stage_us": self._times.summary(), "loop_latency_us": {**percentiles_us(lat),
                                                                            "n": self.latency_n},
                "ticks": c.ticks, "misses": self.misses, "max_consecutive_misses": self.max_consecutive_misses,
                "sched_policy": self.sched_policy, "realtime": self.realtime, "gc_frozen_objects": self.gc_frozen,
                "policy_steps": c.policy_steps, "skipped_stale": c.skipped_stale,
                "skipped_disabled": c.skipped_disabled, "skipped_nonfinite": c.skipped_nonfinite,
                "external_goals": c.external_goals, "rejected_goals": c.rejected_goals,
                "dropped_joint_states": c.dropped_joint_states, "dropped_goals": c.dropped_goals,
                "estimator_health": dict(c.health), "reply_timeouts": self.reply_timeouts,
                **_bias_stats(self.core.est),
                "handoff_dropped": self.handoff.dropped, "handoff_pushed": self.handoff.pushed,
                "bus_errors": self.bus_errors, "internal_errors": self.internal_errors, "last_error": self.last_error,
                "mode": self.core.state.mode.value, "reason": self.core.state.reason or self.core.reason,
                "clip_counts": [int(x) for x in self.core.clips]}
