"""Loop watchdog node (kind ``loop_watchdog``): disables every motor when the control loop's heartbeat stops.

A process of its own (``control.watchdog``): it opens the loop's buses at start (socketcan sockets share a bus;
an slcan adapter's tty is written raw), polls the heartbeat file every ``poll_s`` on its own thread, and when an
armed heartbeat is older than ``timeout_s`` or the loop's process is gone, sends the disable frame to every motor
on every bus (three rounds). On its own shutdown it does the same if the loop left its heartbeat armed (the
launcher stops it after the loop). It never commands anything but disable.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from slider_stack.control.watchdog import DisableSender, disable_all, read_beat, run_watchdog
from slider_stack.graph.node import Node
from slider_stack.robot import description as D
from slider_stack.service import ServiceThread


@dataclass(frozen=True)
class LoopWatchdogParams:
    """The loop's buses (the control loop node's mapping), its heartbeat file, timeout and poll period (s)."""

    buses: dict = field(default_factory=dict)
    heartbeat: str = ""
    timeout_s: float = 0.05
    poll_s: float = 0.005

    def __post_init__(self) -> None:
        if not self.heartbeat:
            raise ValueError("heartbeat: the control loop's heartbeat file is needed")
        if not 0.005 <= self.timeout_s <= 1.0 or not 0.0005 <= self.poll_s < self.timeout_s:
            raise ValueError("timeout_s in [0.005, 1] s and poll_s in [0.0005, timeout_s) please")


class LoopWatchdogNode(Node):
    """Watches the heartbeat on a thread; disables the motors on a trip."""

    Params = LoopWatchdogParams
    kind = "loop_watchdog"

    def on_configure(self) -> None:
        desc = D.load(self.robot_path) if self.robot_path else D.default()
        self.senders = []
        self.skipped: list[str] = []
        for name, raw in self.params.buses.items():
            ids = [m.can_id for m in desc.motors if m.bus == name]
            try:
                self.senders.append(DisableSender(raw, ids))
            except ValueError as e:  # ak_emulator: the motors die with the loop's process
                self.skipped.append(f"{name}: {e}")
        self.trips: list[dict[str, Any]] = []
        self._service = ServiceThread(self._watch, "loop-watchdog", join_timeout_s=1.0)

    def on_activate(self) -> None:
        self._service.start()

    def _watch(self) -> None:
        def trip(reason: str) -> None:
            self.trips.append({"t": time.monotonic(), "reason": reason})
            print(f"loop watchdog: {reason}: every motor disabled", flush=True)

        self.state = run_watchdog(self.params.heartbeat, self.senders, self.params.timeout_s, self.params.poll_s,
                                  self._service.stop_event.is_set, time.monotonic_ns, time.sleep, trip)

    def on_deactivate(self) -> None:
        self._service.stop()
        beat = read_beat(self.params.heartbeat)
        if beat is not None and beat.armed:  # the loop went away without disabling: do it now
            disable_all(self.senders)
            self.trips.append({"t": time.monotonic(), "reason": "shutdown with the heartbeat armed"})

    def on_shutdown(self) -> None:
        for s in getattr(self, "senders", []):
            s.close()

    def extra_stats(self) -> dict[str, Any]:
        return {"trips": getattr(self, "trips", []), "skipped_buses": getattr(self, "skipped", []),
                "disable_rounds": {s.channel: s.sent for s in getattr(self, "senders", [])},
                "send_errors": {s.channel: s.errors for s in getattr(self, "senders", [])}}
