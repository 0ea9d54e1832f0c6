"""Loop bridge node (kind ``loop_bridge``): the composed control loop's topics, in a process of their own.

The ``control_loop`` process holds no DDS endpoint; this process attaches to its shared memory (``shm``, the same
folder) and, on its own executor thread, drains the loop's ring at ``publish_rate_hz`` (at most
``max_rows_per_drain`` rows a drain) and publishes what the separate nodes publish today, with the same names and
types: ``joint_states``, ``motor_states``, ``odom``, ``pose``, ``imu`` (every IMU line), ``imu/pose`` (every 4th),
``joint_goals`` (the policy's, frame id ``control_loop``) and ``controller_status``. It takes ``cmd_vel``,
``operator`` and external ``joint_goals`` (a stand-up routine's; the loop uses them only while the policy is not
enabled) and writes them into the loop's inputs block. The loop never waits for this process: rows it cannot take
are dropped and counted on the loop's side; a bridge that dies or lags only delays the topics.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.control.shm import ShmBlock, ShmRing
from slider_stack.control.timing import StageTimes
from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage
from slider_stack.graph.node import Node, Port, stamp_header
from slider_stack.robot import description as D

GOAL_FRAME = "control_loop"  # frame id of the loop's goals this node publishes (its own input ignores them)
_MODE_TO_STATE = {"idle": 0, "stopped": 0, "hold": 1, "run": 1, "watchdog": 0, "error": 2}
NO_COVARIANCE = np.zeros(9)


@dataclass(frozen=True)
class LoopBridgeParams:
    """The loop's shared-memory folder, drain rate (Hz) and bound (rows), status rate (Hz), frames, topics."""

    shm: str = "/dev/shm/slider-loop"
    publish_rate_hz: float = 200.0
    max_rows_per_drain: int = 8
    status_rate_hz: float = 10.0
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    joint_states: str = TOP.JOINT_STATES
    motor_states: str = TOP.MOTOR_STATES
    odom: str = TOP.ODOM
    pose: str = TOP.POSE
    imu: str = TOP.IMU
    imu_pose: str = TOP.IMU_POSE
    imu_pose_every: int = 4  # the IMU node's decimation of imu/pose (orientation only, for viewing)
    joint_goals: str = TOP.JOINT_GOALS
    status: str = TOP.CONTROLLER_STATUS
    cmd_vel: str = TOP.CMD_VEL
    operator: str = TOP.OPERATOR

    def __post_init__(self) -> None:
        if not self.publish_rate_hz > 0 or self.max_rows_per_drain < 1 or self.imu_pose_every < 1:
            raise ValueError("publish_rate_hz > 0, max_rows_per_drain >= 1 and imu_pose_every >= 1 please")


class LoopBridgeNode(Node):
    """The composed loop's DDS side: shared memory in and out, topics out and in."""

    Params = LoopBridgeParams
    kind = "loop_bridge"

    @classmethod
    def inputs(cls, p: LoopBridgeParams) -> dict[str, Port]:
        return {"cmd_vel": Port(p.cmd_vel, M.TwistStamped, "default"),
                "operator": Port(p.operator, M.OperatorCommand, "default"),
                "joint_goals": Port(p.joint_goals, M.JointCommand, "default", mode="arrays")}

    @classmethod
    def outputs(cls, p: LoopBridgeParams) -> dict[str, Port]:
        return {"joint_states": Port(p.joint_states, M.JointState, "sensor_data"),
                "motor_states": Port(p.motor_states, M.MotorState, "sensor_data"),
                "odom": Port(p.odom, M.Odometry, "sensor_data"), "pose": Port(p.pose, M.PoseStamped, "sensor_data"),
                "imu": Port(p.imu, M.Imu, "sensor_data"), "imu_pose": Port(p.imu_pose, M.PoseStamped, "sensor_data"),
                "goals": Port(p.joint_goals, M.JointCommand, "default"),
                "status": Port(p.status, M.ControllerStatus, "default")}

    def on_configure(self) -> None:
        from slider_stack.control.loop import IMU_WIDTH, INPUTS_WIDTH, SNAP_WIDTH

        p = self.params
        self.desc = D.load(self.robot_path) if self.robot_path else D.default()
        self.shm = Path(p.shm)
        self.ring = self.imu_ring = self.block = None
        self._row, self._imu_row = np.zeros(SNAP_WIDTH), np.zeros(IMU_WIDTH)
        self._inputs_width = INPUTS_WIDTH
        self.drain_times = StageTimes(("dds_drain",))
        self.published_rows = self.attaches = self.imu_lines = 0
        self._op: tuple[bool, bool, float] = (False, False, -math.inf)  # enable, estop (latched), monotonic s
        self._v_ref = (0.0, 0.0)
        self._goal: tuple[np.ndarray | None, float] = (None, -math.inf)
        self.bad_goals = 0
        self._mode, self._goal_t, self._merr = "idle", -math.inf, np.zeros(len(self.desc.motor_names))
        self._reason = ""
        self._next_check = 0.0
        self.create_timer(1.0 / p.publish_rate_hz, self._drain, name="publish")
        self.create_timer(1.0 / p.status_rate_hz, self._publish_status, name="status")

    def _attach(self) -> bool:
        """Attach to the loop's shared memory (again, when the loop made it anew); whether attached."""
        from slider_stack.nodes.control_loop import IMU_RING, INPUTS_BLOCK, RING

        now = time.monotonic()
        if self.ring is not None and now < self._next_check:
            return True
        self._next_check = now + 0.5
        if self.ring is not None and not self.ring.replaced():
            return True
        try:
            ring, imu, block = (ShmRing.attach(self.shm / RING), ShmRing.attach(self.shm / IMU_RING),
                                ShmBlock(self.shm / INPUTS_BLOCK, self._inputs_width, create=False))
        except (OSError, ValueError):
            return self.ring is not None
        self.ring, self.imu_ring, self.block = ring, imu, block
        self.attaches += 1
        self._push_inputs()
        return True

    # ---------------------------------------------------------------- inputs (this thread, never the loop's)
    @staticmethod
    def _mono(stamp_ns: int) -> float:
        """A wall-clock stamp (ns) on this host's monotonic clock (s)."""
        return time.monotonic() - (time.time_ns() - stamp_ns) / 1e9

    def _push_inputs(self) -> None:
        from slider_stack.control.core import Inputs
        from slider_stack.control.loop import inputs_row

        if self.block is None:
            return
        enable, estop, op_t = self._op
        goal, goal_t = self._goal
        self.block.write(inputs_row(Inputs(enable, estop, op_t, self._v_ref, goal, goal_t)))

    def handle_operator(self, msg: M.OperatorCommand) -> None:
        """Enable (fresh) and e-stop (latched until this node restarts)."""
        estop = msg.estop or self._op[1]
        self._op = (bool(msg.enable), bool(estop), self._mono(msg.header.stamp.to_ns()))
        self._push_inputs()

    def handle_cmd_vel(self, msg: M.TwistStamped) -> None:
        self._v_ref = (float(msg.twist.linear.x), float(msg.twist.linear.y))
        self._push_inputs()

    def handle_joint_goals(self, msg: ArrayMessage) -> None:
        """An external joint goal (the stand-up routine's); the loop's own published goals are ignored."""
        if msg.frame_id == GOAL_FRAME:
            return
        try:
            idx = [msg.names.index(n) for n in self.desc.joint_names]
            q = np.asarray(msg["position"], dtype=float)[idx]
        except (ValueError, IndexError):
            self.bad_goals += 1
            return
        self._goal = (q, time.monotonic())
        self._push_inputs()

    # ---------------------------------------------------------------- outputs
    def _drain(self) -> None:
        """Publish at most ``max_rows_per_drain`` of the loop's rows (and the IMU lines); the time is measured."""
        from slider_stack.control.loop import MODES, SNAP

        if not self._attach():
            return
        t0 = time.perf_counter_ns()
        row, out, S_ = self._row, self.out, SNAP
        offset_ns = time.time_ns() - time.monotonic_ns()
        for _ in range(self.params.max_rows_per_drain):
            if not self.ring.take(row):
                break
            self.published_rows += 1
            self._mode, self._goal_t = MODES[int(row[S_["mode"]][0])], float(row[S_["goal_t"]][0])
            self._merr = row[S_["merr"]].copy()
            stamp = int(row[S_["t"]][0] * 1e9) + offset_ns
            if row[S_["joints_ok"]][0]:
                out["joint_states"].publish_arrays(self.desc.joint_names, stamp_ns=stamp, position=row[S_["q"]],
                                                   velocity=row[S_["qd"]], effort=row[S_["tau_j"]])
            out["motor_states"].publish_arrays(
                self.desc.motor_names, stamp_ns=stamp, position=row[S_["mp"]], velocity=row[S_["mv"]],
                torque=row[S_["mt"]], temperature=np.full(len(self.desc.motor_names), math.nan),
                error=row[S_["merr"]].astype(np.uint8))
            if row[S_["has_goal"]][0]:
                out["goals"].publish_arrays(self.desc.joint_names, stamp_ns=stamp, frame_id=GOAL_FRAME,
                                            position=row[S_["goal"]])
            health = row[S_["health"]][0]
            if health != 3.0:  # an estimate exists (not init)
                cov = np.zeros(36)
                if health != 0.0:
                    cov[0] = -1.0  # not a trustworthy estimate (the estimator node's convention)
                q = row[S_["quat"]]
                pose = np.concatenate([row[S_["pos"]], q[1:], q[:1]])
                frames = (self.params.odom_frame, self.params.base_frame)
                out["odom"].publish_flat(frames, np.concatenate([pose, cov, row[S_["vel_body"]], row[S_["gyro"]],
                                                                  cov]), stamp)
                out["pose"].publish_flat(frames[:1], pose, stamp)
        r = self._imu_row
        while self.imu_ring.take(r):
            xyzw = np.array([r[2], r[3], r[4], r[1]])
            ns = int(r[0] * 1e9) + offset_ns
            out["imu"].publish_flat(("imu",), np.concatenate([xyzw, NO_COVARIANCE, r[5:8], NO_COVARIANCE, r[8:11],
                                                              NO_COVARIANCE]), ns)
            self.imu_lines += 1
            if self.imu_lines % self.params.imu_pose_every == 0:
                out["imu_pose"].publish_flat(("imu",), np.concatenate([np.zeros(3), xyzw]), ns)
        self.drain_times.record(0, time.perf_counter_ns() - t0)

    def _publish_status(self) -> None:
        from slider_stack.nodes.control_loop import REASON

        if self.ring is None:
            return
        try:
            self._reason = (self.shm / REASON).read_text()
        except OSError:
            pass
        mode, estop = self._mode, self._op[1]
        self.out["status"].publish(M.ControllerStatus(
            header=stamp_header(), state=3 if estop else _MODE_TO_STATE.get(mode, 2),
            enabled=mode in ("hold", "run") and not estop, goal_age=time.monotonic() - self._goal_t,
            watchdog_tripped=mode == "watchdog", error=self._reason, motor_error=[int(e) for e in self._merr]))

    def extra_stats(self) -> dict[str, Any]:
        return {"published_rows": getattr(self, "published_rows", 0), "attaches": getattr(self, "attaches", 0),
                "bad_goals": getattr(self, "bad_goals", 0),
                "dds_drain_us": self.drain_times.summary().get("dds_drain", {}) if hasattr(self, "drain_times") else {}}
