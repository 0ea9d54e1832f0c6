"""Control loop node (kind ``control_loop``): the composed read-update-write loop in a process without DDS traffic.

This process owns both CAN buses and the IMU's serial port; ``control.loop.ControlLoop`` runs the cycle on its
own thread (SCHED_FIFO ``loop.realtime_priority`` where permitted): CAN replies and the latest IMU line in, FK,
the Kalman estimator, the policy on every 2nd tick, IK and the safety core, MIT commands out. Its topics live in
another process, ``loop_bridge``, fed through shared memory under ``shm`` (``control.shm``): each tick's snapshot
goes into a ring (a full ring drops and counts), the IMU lines into another, and the bridge writes the operator,
cmd_vel and external goals into a seqlocked block the loop reads every tick. No thread of this process publishes
or subscribes (the node base's once-a-second NodeStatus aside), so no DDS thread holds the GIL the loop needs.
Safety when this process dies: its heartbeat (``<shm>/heartbeat``) is watched by the ``loop_watchdog`` node.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.control.shm import ShmBlock, ShmRing
from slider_stack.control.timing import WINDOW
from slider_stack.control.watchdog import Heartbeat
from slider_stack.graph.node import Node
from slider_stack.hardware.can.bus import BusConfig, emulated_motors_enabled, open_bus, shutdown_buses
from slider_stack.hardware.can.manager import MotorManager
from slider_stack.hardware.imu.serial_reader import SerialConfig, SerialImuReader
from slider_stack.robot import description as D

RING, IMU_RING, INPUTS_BLOCK, REASON, HEARTBEAT = "ring", "imu", "inputs", "reason", "heartbeat"


def _default_buses() -> dict:
    return {"can0": {"interface": "socketcan", "channel": "can0"},
            "can1": {"interface": "socketcan", "channel": "can1"}}


@dataclass(frozen=True)
class ControlLoopParams:
    """Buses {name: BusConfig}, the IMU's serial port and baud, the loop (``LoopConfig`` keys), the shared-memory
    folder (the bridge's and the watchdog's too), ring sizes (rows), GIL switch interval (s)."""

    buses: dict = field(default_factory=_default_buses)
    imu_port: str = "/dev/ttyACM0"
    imu_baud: int = 115200
    loop: dict = field(default_factory=dict)
    shm: str = "/dev/shm/slider-loop"
    ring_rows: int = 256
    switch_interval_s: float = 0.0005  # the buses' and IMU's reader threads hand the GIL back within 0.5 ms

    def __post_init__(self) -> None:
        if not self.shm:
            raise ValueError("shm: the shared-memory folder of the loop and its bridge is needed")
        if self.ring_rows < 2:
            raise ValueError("ring_rows must be >= 2")


class ControlLoopNode(Node):
    """The composed loop: its thread runs the cycle; shared memory carries its topics to ``loop_bridge``."""

    Params = ControlLoopParams
    kind = "control_loop"

    def on_configure(self) -> None:
        from slider_stack.control.core import LoopConfig, LoopCore, load_policy
        from slider_stack.control.loop import IMU_WIDTH, INPUTS_WIDTH, SNAP_WIDTH, ControlLoop, ManagersIO

        p = self.params
        sys.setswitchinterval(p.switch_interval_s)
        self.desc = D.load(self.robot_path) if self.robot_path else D.default()
        cfg = LoopConfig.from_dict(p.loop, f"node {self.name}", "loop")
        self.buses = {}
        for name, raw in p.buses.items():
            bc = BusConfig.from_dict(raw)
            if bc.interface == "ak_emulator" and self.robot_path:
                bc = BusConfig.from_dict({**raw, "options": {"robot": self.robot_path, **raw.get("options", {})}})
            self.buses[name] = open_bus(bc)
        order = list(dict.fromkeys(m.bus for m in self.desc.motors))
        missing = [b for b in order if b not in self.buses]
        if missing:
            raise ValueError(f"buses: no bus given for {missing}; the description uses {order}")
        managers = [MotorManager.from_description(self.buses[b], self.desc, b) for b in order]  # read by the loop
        shm = Path(p.shm)
        self.ring = ShmRing.create(shm / RING, p.ring_rows, SNAP_WIDTH)
        self.imu_ring = ShmRing.create(shm / IMU_RING, 64, IMU_WIDTH)
        self.inputs = ShmBlock(shm / INPUTS_BLOCK, INPUTS_WIDTH, create=True)
        self.reason_path = shm / REASON
        self.reason_path.write_text("")
        # the IMU reader at the loop's priority: it must not sit preempted on the GIL the loop needs
        self.reader = SerialImuReader(SerialConfig(port=p.imu_port, baud=p.imu_baud,
                                                   realtime_priority=cfg.realtime_priority), on_sample=self._imu_line)
        policy = load_policy(cfg.policy, self.desc, cfg.action_scale) if cfg.policy else None
        core = LoopCore(self.desc, cfg, policy)
        self.heartbeat = Heartbeat(shm / HEARTBEAT)
        self.loop = ControlLoop(core, ManagersIO(managers), lambda: self.reader.latest, self.heartbeat, self.ring,
                                inputs_block=self.inputs, on_reason=self._reason)

    def _imu_line(self, s: Any) -> None:
        """The IMU reader's thread: each good line into the IMU ring for the bridge's imu topic."""
        row = self.imu_ring.claim()
        if row is not None:
            row[0] = s.stamp
            row[1:5], row[5:8], row[8:11] = s.quat, s.gyro, s.acc
            self.imu_ring.commit()

    def _reason(self, reason: str) -> None:
        """The safety core's reason changed (a fault, a stop): for the bridge's controller_status."""
        tmp = self.reason_path.with_name(self.reason_path.name + ".new")
        tmp.write_text(reason)
        tmp.replace(self.reason_path)

    def on_activate(self) -> None:
        self.reader.start()
        self.loop.start()  # enable, wait for every reply, hold the measured pose, the loop's thread

    def on_deactivate(self) -> None:
        loop = getattr(self, "loop", None)
        if loop is not None:
            loop.stop("deactivated")  # motors disabled first, the watchdog disarmed
            self._reason("deactivated")
        reader = getattr(self, "reader", None)
        if reader is not None:
            reader.stop()

    def on_shutdown(self) -> None:
        loop = getattr(self, "loop", None)
        if loop is not None:
            loop.stop("shutdown")
        shutdown_buses(getattr(self, "buses", {}))

    def extra_stats(self) -> dict[str, Any]:
        loop = getattr(self, "loop", None)
        if loop is None:
            return {}
        st = loop.stats()
        lat = st["loop_latency_us"]
        banks = emulated_motors_enabled(self.buses)
        return {**st, "loop_us_p50": lat.get("p50"), "loop_us_p99": lat.get("p99"), "loop_samples": lat.get("n", 0),
                "handoff_dropped": self.ring.dropped, "handoff_pushed": self.ring.pushed,
                "imu_rejected_lines": self.reader.stats.decode.rejected, "imu_ring_dropped": self.imu_ring.dropped,
                "emulated_motors_enabled": banks, "latency_samples_us": _sample(loop)}


def _sample(loop: Any, n: int = 2000) -> list[float]:
    """The last ``n`` loop latencies (us), for a benchmark that pools them."""
    k = min(loop.latency_n, WINDOW)
    x = np.roll(loop.latency_ns[:k], -(loop.latency_n % WINDOW) if loop.latency_n > WINDOW else 0)
    return [round(v / 1e3, 1) for v in x[-n:]]
