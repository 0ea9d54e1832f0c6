"""Diagnostic nodes (like ROS 2's demo_nodes): a JointState talker, a relay, and a node that fails on purpose.

They are the peers of the things under test (transport, launcher, benchmarks) and handy for checking a network:
`talker` on the laptop, `relay` on the robot, watch the round trip.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph.cdr import ArrayMessage
from slider_stack.graph.node import Node, Port


@dataclass(frozen=True)
class TalkerParams:
    """Talker: topic, rate (Hz), joint count, stop after `count` messages (0 = never), QoS profile."""

    topic: str = "joint_states"
    rate_hz: float = 100.0
    joints: int = 10
    count: int = 0
    qos: str = "sensor_data"


class TalkerNode(Node):
    """Publishes a JointState (stamped now, position = tick number) at a fixed rate."""

    Params = TalkerParams
    kind = "talker"

    @classmethod
    def outputs(cls, p: TalkerParams) -> dict[str, Port]:
        return {"states": Port(p.topic, M.JointState, p.qos)}

    def on_configure(self) -> None:
        p = self.params
        self.names = [f"joint_{i}" for i in range(p.joints)]
        self.tick = 0
        self.create_timer(1.0 / p.rate_hz, self._send)

    def _send(self) -> None:
        q = np.full(len(self.names), float(self.tick))
        self.out["states"].publish_arrays(self.names, position=q, velocity=q, effort=q)
        self.tick += 1
        if self.params.count and self.tick >= self.params.count:
            self.request_stop("count reached")


@dataclass(frozen=True)
class RelayParams:
    """Relay: JointState in, JointCommand out (the stamp is kept, so the sender can time the round trip)."""

    input: str = "joint_states"
    output: str = "joint_goals"
    input_qos: str = "sensor_data"
    output_qos: str = "default"


class RelayNode(Node):
    """Answers each JointState with a JointCommand carrying the same stamp and positions."""

    Params = RelayParams
    kind = "relay"

    @classmethod
    def inputs(cls, p: RelayParams) -> dict[str, Port]:
        return {"states": Port(p.input, M.JointState, p.input_qos, mode="arrays")}

    @classmethod
    def outputs(cls, p: RelayParams) -> dict[str, Port]:
        return {"goals": Port(p.output, M.JointCommand, p.output_qos)}

    def handle_states(self, msg: ArrayMessage) -> None:
        """Answer one JointState."""
        self.out["goals"].publish_arrays(msg.names, stamp_ns=msg.stamp_ns, position=msg["position"])


@dataclass(frozen=True)
class FaultParams:
    """Fault: after `after_s`, fail by "raise" (exit 1 through shutdown), "exit" (os._exit(3)), "kill" (SIGKILL),
    or "hang" (ignore SIGINT/SIGTERM and stop responding: the launcher must escalate to SIGKILL)."""

    after_s: float = 1.0
    how: str = "raise"

    def __post_init__(self) -> None:
        if self.how not in ("raise", "exit", "kill", "hang"):
            raise ValueError(f"how must be raise, exit, kill or hang, got {self.how!r}")


class FaultNode(Node):
    """Dies on purpose (to test that the launcher stops the graph and the watchdog disables the motors)."""

    Params = FaultParams
    kind = "fault"

    def on_configure(self) -> None:
        self.t0 = time.monotonic()
        self.create_timer(0.01, self._check)

    def _check(self) -> None:
        if time.monotonic() - self.t0 < self.params.after_s:
            return
        if self.params.how == "raise":
            raise RuntimeError("fault node: failing on purpose")
        if self.params.how == "exit":
            os._exit(3)
        if self.params.how == "hang":
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, signal.SIG_IGN)
            while True:
                time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGKILL)
