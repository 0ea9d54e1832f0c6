"""The composed loop's CPU cost per stage, deterministic: ``LoopCore`` and ``ControlLoop.tick`` in lockstep.

The loop runs against the lockstep rig (``control.lockstep``: emulated AK motors through the real MIT codec, Pico
lines through the real decoder) on an injected clock, so every run computes the same ticks; only the stage timers
read the wall clock (``time.perf_counter_ns``). The write stage is the robot's own path: ``ManagersIO.write``
(``MotorManager.send_commands``: encode, one ``can.Message`` per motor, ``bus.send``) on python-can virtual buses,
timed apart from the lockstep's emulator write that moves the rig on.

``record`` also returns every tick's outputs (joint state, policy targets, written command), the identity check
that a speed change keeps results equal (tests/control/test_stage_identity.py). ``calibrate_loop_ns`` times a
plain Python loop iteration in the same run: a stage's cost in loop iterations travels between hosts better than
its microseconds on a shared, loaded machine.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np

from slider_stack.control.core import Inputs, LoopConfig, LoopCore, load_policy
from slider_stack.control.lockstep import FakeClock, LockstepImu, LockstepIO
from slider_stack.control.loop import ControlLoop, Handoff, ManagersIO
from slider_stack.hardware.can import safety as S
from slider_stack.hardware.can.manager import MotorManager
from slider_stack.latency import percentiles
from slider_stack.robot import description as D

PERIOD = 0.01
ENABLE_AT_S = 0.3
V_REF = (0.5, 0.0)
TWIN_SAFETY = {"discontinuity_rad": [1.0, 1.0, 24.0, 1.5, 1.5, 1.0, 1.0, 24.0, 1.5, 1.5]}
TIMED = ("fk", "policy", "ik", "safety", "refresh", "write_can")  # the stages before the write, and the write
SLOW_HOST_FACTOR = 3.6  # the Intel Xeon @ 2.00 GHz: `slider bench train` 2,660 env steps/s, 9,641 here


class _TimedCanIO:
    """The lockstep rig's IO whose ``write`` also runs (and times) the robot's CAN write on virtual buses."""

    def __init__(self, rig: LockstepIO, managers: ManagersIO, times: list[int]) -> None:
        self.rig, self.managers, self.times = rig, managers, times
        self.names = rig.names

    def write(self, out: S.Output) -> float:
        t0 = time.perf_counter_ns()
        self.managers.write(out)
        self.times.append(time.perf_counter_ns() - t0)
        return self.rig.write(out)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.rig, name)


@dataclass
class Recording:
    """Per tick: joint state q/qd/tau (NaN: none), policy targets (NaN: no policy goal), the command written
    after the update (p, v, kp, kd, t; NaN: nothing written); stage samples (ns) and the counts."""

    joints: np.ndarray
    targets: np.ndarray
    command: np.ndarray
    stage_ns: dict[str, np.ndarray] = field(default_factory=dict)
    counts: dict[str, Any] = field(default_factory=dict)


def _virtual_managers(desc: Any) -> tuple[ManagersIO, list[Any]]:
    buses, managers = [], []
    for b in dict.fromkeys(m.bus for m in desc.motors):
        bus = can.Bus(interface="virtual", channel=f"stages-{id(desc)}-{b}", receive_own_messages=False)
        buses.append(bus)
        managers.append(MotorManager.from_description(bus, desc, b))
    return ManagersIO(managers), buses


def record(ticks: int, policy_path: str = "policies/walk.onnx", policy: Any = None, warm: int = 0) -> Recording:
    """Run ``warm + ticks`` lockstep ticks (enable at ENABLE_AT_S, v_ref V_REF); the last ``ticks`` recorded."""
    desc = D.default()
    policy = policy if policy is not None else load_policy(policy_path, desc, 1.0)
    clock = FakeClock()
    core = LoopCore(desc, LoopConfig.from_dict({"action_scale": 1.0, "safety": TWIN_SAFETY}), policy)
    rig = LockstepIO(desc, clock)
    managers, buses = _virtual_managers(desc)
    can_ns: list[int] = []
    io = _TimedCanIO(rig, managers, can_ns)
    loop = ControlLoop(core, io, LockstepImu(clock), handoff=Handoff(rows=8), clock=clock)
    loop.start(thread=False)
    t0 = clock()
    n = len(desc.motor_names)
    joints = np.full((ticks, 3 * n), np.nan)
    targets = np.full((ticks, n), np.nan)
    command = np.full((ticks, 5 * n), np.nan)
    written: list[S.Output] = []
    base_write = rig.write

    def write(out: S.Output) -> float:
        written.append(out)
        return base_write(out)

    rig.write = write  # type: ignore[method-assign]
    marks: dict[str, int] = {}
    try:
        for k in range(warm + ticks):
            now = clock()
            if k == warm:
                marks = {s: core.times.count(s) for s in core.times.stages}
                del can_ns[:]
            loop.inputs = Inputs(enable=now - t0 >= ENABLE_AT_S, operator_t=now, v_ref=V_REF)
            steps = core.counts.policy_steps
            written.clear()
            loop.tick(now)
            clock.t = now + PERIOD
            if k < warm:
                continue
            i = k - warm
            js = core.joints
            if js is not None:
                joints[i] = np.concatenate([js.q, js.qd, js.tau])
            if core.counts.policy_steps > steps and core.last_targets is not None:
                targets[i] = core.last_targets
            if len(written) == 2:  # the refresh's write, then the update's
                out = written[1]
                command[i] = np.concatenate([out.p, out.v, out.kp, out.kd, out.t])
    finally:
        for bus in buses:
            bus.shutdown()
    stage_ns = {}
    for s in core.times.stages:
        total = core.times.count(s) - marks.get(s, 0)
        if total > 0 and total <= core.times.window:
            stage_ns[s] = core.times.samples(s)[-total:]
    stage_ns["write_can"] = np.asarray(can_ns, dtype=np.int64)
    c = core.counts
    counts = {"ticks": ticks, "policy_steps": c.policy_steps, "mode": core.state.mode.value,
              "internal_errors": loop.internal_errors, "last_error": loop.last_error}
    return Recording(joints, targets, command, stage_ns, counts)


def calibrate_loop_ns(n: int = 2_000_000, repeats: int = 5) -> float:
    """The fastest of ``repeats`` timings of an empty ``for`` loop over ``n`` items, ns per iteration."""
    best = math.inf
    for _ in range(repeats):
        it = itertools.repeat(None, n)
        t0 = time.perf_counter_ns()
        for _ in it:
            pass
        best = min(best, (time.perf_counter_ns() - t0) / n)
    return best


def summary(rec: Recording, loop_ns: float) -> dict[str, Any]:
    """Per stage p50/p99/min (us), the p50 in plain-loop iterations and times SLOW_HOST_FACTOR (the slow Xeon)."""
    out: dict[str, Any] = {}
    for s in TIMED:
        x = rec.stage_ns.get(s)
        if x is None or not len(x):
            continue
        us = x / 1e3
        p50, p99 = percentiles(us)
        out[s] = {"p50": round(p50, 1), "p99": round(p99, 1),
                  "min": round(float(us.min()), 1), "n": len(x),
                  "p50_loop_iters": round(p50 * 1e3 / loop_ns),
                  "p50_us_on_slow_host": round(p50 * SLOW_HOST_FACTOR, 1)}
    return out


def measure(ticks: int, policy_path: str = "policies/walk.onnx") -> dict[str, Any]:
    """One measurement: the yardstick loop, ``ticks`` timed lockstep ticks (after 50 warm ones), the summary."""
    loop_ns = calibrate_loop_ns()
    rec = record(ticks, policy_path, warm=50)
    return {"python_loop_ns_per_iter": round(loop_ns, 2), "policy_steps": rec.counts["policy_steps"],
            "stages_us": summary(rec, loop_ns)}


if __name__ == "__main__":  # one measurement as a JSON line: how `slider bench loop --baseline` runs each tree
    import json
    import sys

    print(json.dumps(measure(int(sys.argv[1]), sys.argv[2])))
