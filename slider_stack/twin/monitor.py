"""The walk's evaluator and scripted operator on DDS (ground truth, the estimate, the loop's latency, stand-up)."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.node import stamp_header
from slider_stack.graph.transport import Context, apply_default_config
from slider_stack.service import ServiceThread
from slider_stack.twin.node import TRUTH_TOPIC


class Monitor:
    """The walk's evaluator and scripted operator on DDS: ground truth, the estimate, the loop's latency."""

    def __init__(self, domain_id: int, scripted: bool, joint_names: tuple[str, ...], nominal: np.ndarray,
                 stand_ramp_s: float = 2.0) -> None:
        apply_default_config()
        self.ctx = Context(domain_id)
        self.scripted = scripted
        # arrival (monotonic s), x, y, z, vx, vy (world), then the message's own stamp (wall s)
        self.truth: list[tuple[float, ...]] = []
        # arrival (monotonic s), x, y, z, quaternion w x y z, body velocity x y z, then the stamp (wall s: the
        # joint state's it answers, so truth is compared at the estimate's own time)
        self.odom: list[tuple[float, ...]] = []
        self.hops_us: dict[str, list[float]] = {}  # joint state stamp -> arrival here, per topic along the loop
        self.degraded = 0
        self.drill_log: list[dict[str, Any]] = []
        self.controller_events: list[str] = []  # every distinct error/watchdog reason the controller reported
        self.status: M.ControllerStatus | None = None
        self._state_stamps: dict[int, None] = {}
        self.vx = 0.0
        self.enable = False  # the policy waits until the robot stands on its own
        self.standing_up = True  # until then the walk ramps the joints to the nominal pose (the stand-up routine)
        self.joint_names, self.nominal, self.stand_ramp_s = joint_names, nominal, stand_ramp_s
        self._stand_from: np.ndarray | None = None
        self._stand_t0 = math.nan
        self.walk_t0 = self.walk_t1 = math.nan  # monotonic s: when v_ref went to vx, and back to 0
        self.release_t = math.nan  # monotonic s: when the harness let go
        self.ctx.subscription(TRUTH_TOPIC, M.Odometry, self._on_truth, "sensor_data")
        self.ctx.subscription(TOP.ODOM, M.Odometry, self._on_odom, "sensor_data")
        self.ctx.subscription(TOP.CONTROLLER_STATUS, M.ControllerStatus, self._on_status, "default")
        self.ctx.subscription(TOP.JOINT_STATES, M.JointState, self._on_joints, "sensor_data", mode="arrays")
        self.goals = self.ctx.publisher(TOP.JOINT_GOALS, M.JointCommand, "default")
        self.ctx.subscription(TOP.JOINT_GOALS, M.JointCommand, lambda m: self._hop(TOP.JOINT_GOALS, m.stamp_ns),
                              "default", mode="arrays")
        self.cmd = self.ctx.publisher(TOP.CMD_VEL, M.TwistStamped, "default") if scripted else None
        self.op = self.ctx.publisher(TOP.OPERATOR, M.OperatorCommand, "default") if scripted else None
        self._stop = threading.Event()
        self._service = ServiceThread(self._loop, "walk-monitor", self._stop)

    def _on_truth(self, m: M.Odometry) -> None:
        p, v = m.pose.pose.position, m.twist.twist.linear
        self.truth.append((time.monotonic(), p.x, p.y, p.z, v.x, v.y, m.header.stamp.to_ns() / 1e9))

    def _on_odom(self, m: M.Odometry) -> None:
        self._hop(TOP.ODOM, m.header.stamp.to_ns())
        p, q, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist.linear
        if m.pose.covariance[0] < 0:  # the estimator flags a degraded estimate this way (the policy skips it)
            self.degraded += 1
        self.odom.append((time.monotonic(), p.x, p.y, p.z, q.w, q.x, q.y, q.z, v.x, v.y, v.z,
                          m.header.stamp.to_ns() / 1e9))

    def _hop(self, topic: str, stamp_ns: int) -> None:
        if stamp_ns in self._state_stamps:
            self.hops_us.setdefault(topic, []).append((time.time_ns() - stamp_ns) / 1e3)

    def _on_joints(self, m: Any) -> None:
        # the motor controller stamps each tick's joint states; the estimate and the goal made from them carry
        # that stamp (the loop's own latency is measured where it closes, in the motor controller)
        self._state_stamps[m.stamp_ns] = None
        if len(self._state_stamps) > 400:
            self._state_stamps.pop(next(iter(self._state_stamps)))
        self._hop(TOP.JOINT_STATES, m.stamp_ns)
        if self._stand_from is None and tuple(m.names) == self.joint_names and len(m["position"]):
            self._stand_from = np.asarray(m["position"], dtype=float).copy()
            self._stand_t0 = time.monotonic()

    def _stand_up(self) -> None:
        """Joint goals from the first measured pose to the nominal one over stand_ramp_s (never a jump)."""
        if self._stand_from is None:
            return
        a = min(1.0, (time.monotonic() - self._stand_t0) / self.stand_ramp_s)
        goal = self._stand_from + a * (self.nominal - self._stand_from)
        self.goals.publish_arrays(self.joint_names, position=goal)

    def _on_status(self, m: M.ControllerStatus) -> None:
        self.status = m
        if m.error and m.error not in self.controller_events:
            self.controller_events.append(m.error)

    def _loop(self) -> None:
        next_cmd = next_goal = 0.0
        while not self._stop.is_set():
            self.ctx.spin_once(0.005)
            if self.standing_up and time.monotonic() >= next_goal:
                next_goal = time.monotonic() + 0.02
                self._stand_up()
            if self.scripted and time.monotonic() >= next_cmd:
                next_cmd = time.monotonic() + 0.05
                self.cmd.publish(M.TwistStamped(stamp_header("base_link"), M.Twist(M.Vector3(self.vx, 0.0, 0.0))))
                self.op.publish(M.OperatorCommand(stamp_header(), enable=self.enable, estop=False, source="walk"))

    def start(self) -> Monitor:
        """Start listening (and commanding, when scripted)."""
        self._service.start()
        return self

    def close(self) -> None:
        """Stop and leave the DDS domain."""
        self._service.stop()
        self.ctx.close()
