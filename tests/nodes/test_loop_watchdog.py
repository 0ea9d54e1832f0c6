"""The loop watchdog node's own thread: a stopped armed heartbeat disables every motor; deactivate joins it."""

from __future__ import annotations

import threading
import time

import can

from slider_stack.control.watchdog import Heartbeat
from slider_stack.hardware.can import protocol as P
from slider_stack.nodes.loop_watchdog import LoopWatchdogNode
from slider_stack.robot import description as D


def _disabled_ids(peer: can.BusABC, want: set[int], wait_s: float = 10.0) -> set[int]:
    got: set[int] = set()
    end = time.monotonic() + wait_s  # a bound on the wait only: nothing here is timed
    while got != want and time.monotonic() < end:
        m = peer.recv(timeout=0.2)
        if m is not None and bytes(m.data) == P.DISABLE:
            got.add(m.arbitration_id)
    return got


def test_a_stopped_heartbeat_trips_the_thread_and_deactivate_joins_it(tmp_path) -> None:
    hb = Heartbeat(tmp_path / "hb")
    channel = f"wd-{id(hb)}"
    can0 = {m.can_id for m in D.default().motors if m.bus == "can0"}
    node = LoopWatchdogNode("wd", {"heartbeat": str(hb.path), "timeout_s": 0.05, "poll_s": 0.005,
                                   "buses": {"can0": {"interface": "virtual", "channel": channel},
                                             "can1": {"interface": "ak_emulator"}}})
    peer = can.Bus(interface="virtual", channel=channel)  # the motors' side of the bus
    try:
        node.configure()
        assert len(node.skipped) == 1 and node.skipped[0].startswith("can1: ")
        hb.arm(time.monotonic_ns() - 10**9)  # armed, and its last beat a second old: the loop is hung
        node.activate()
        assert _disabled_ids(peer, can0) == can0
        node.deactivate()  # the heartbeat is still armed: one more round of disables, after the thread stopped
        assert "loop-watchdog" not in [t.name for t in threading.enumerate()]  # joined
        reasons = [t["reason"] for t in node.trips]
        assert len(reasons) == 2 and reasons[0].startswith("no heartbeat for ")
        assert reasons[1] == "shutdown with the heartbeat armed"
        st = node.extra_stats()  # a round from the trip (its repeats may be cut by the stop), one at shutdown
        assert st["disable_rounds"][channel] >= 2 and st["send_errors"][channel] == 0
    finally:
        node.shutdown()
        peer.shutdown()
        hb.close()
