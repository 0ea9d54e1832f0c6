"""The composed loop's own thread (``ControlLoop.start()``): it ticks, sets and reads its scheduling inside itself,
and ``stop`` joins it (idempotent). Lockstep rig on an injected clock that stands still: every tick waits one more
period of real time, so a few ticks come quickly and nothing is timed."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from slider_stack.control.core import LoopConfig, LoopCore, load_policy
from slider_stack.control.lockstep import FakeClock, LockstepImu, LockstepIO
from slider_stack.control.loop import ControlLoop, Handoff, sched_policy_name
from slider_stack.robot import description as D

POLICY = Path(__file__).resolve().parents[2] / "policies" / "walk.onnx"


def test_the_loop_thread_ticks_and_stop_joins_it() -> None:
    desc = D.default()
    clock = FakeClock()
    core = LoopCore(desc, LoopConfig.from_dict({"action_scale": 1.0, "realtime_priority": 1}),
                    load_policy(str(POLICY), desc, 1.0))
    loop = ControlLoop(core, LockstepIO(desc, clock), LockstepImu(clock), handoff=Handoff(rows=64), clock=clock)
    assert not loop.alive and loop.sched_policy == "not started"
    loop.start()
    try:
        assert loop.alive and "control-loop" in [t.name for t in threading.enumerate()]
        end = time.monotonic() + 30.0  # a bound on the wait only
        while core.counts.ticks < 3 and time.monotonic() < end:
            time.sleep(0.01)
        assert core.counts.ticks >= 3
    finally:
        loop.stop("test")
    assert not loop.alive and "control-loop" not in [t.name for t in threading.enumerate()]
    # SCHED_FIFO asked for and read by the loop's own thread (where permitted), never this one's
    assert loop.sched_policy == "SCHED_FIFO 1" if loop.realtime else loop.sched_policy.startswith("SCHED_OTHER")
    assert not sched_policy_name().startswith("SCHED_FIFO")
    ticks = core.counts.ticks
    loop.stop("again")  # idempotent: nothing more happens
    assert core.counts.ticks == ticks and loop.stats()["internal_errors"] == 0
