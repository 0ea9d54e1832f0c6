"""Telemetry node: a Foxglove live WebSocket server (127.0.0.1 by default) showing the robot as it runs.

Topics are forwarded as they arrive on DDS, CDR bytes untouched (ROS 2 schemas, so Foxglove decodes them as it
would from a ROS 2 bridge). `/tf` carries the robot's transforms: each body of the generated MuJoCo model in its
parent, from the latest joint states (forward kinematics), with `odom -> base_link` from the estimator's pose.
Open Foxglove, "Open connection", ws://127.0.0.1:8765. Bind to 0.0.0.0 only on a trusted network.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage, FlatMessage
from slider_stack.graph.node import Node, Port
from slider_stack.graph.rosidl import ros_type, schema_text
from slider_stack.robot import description as D


def _default_topics() -> dict[str, str]:
    return {name: ros_type(TOP.TYPES[name]) for name in (
        TOP.JOINT_STATES, TOP.JOINT_GOALS, TOP.MOTOR_STATES, TOP.MOTOR_GOALS, TOP.IMU, TOP.IMU_POSE, TOP.ODOM,
        TOP.POSE, TOP.CMD_VEL, TOP.OPERATOR, TOP.CONTROLLER_STATUS, TOP.NODE_STATUS)}


@dataclass(frozen=True)
class TelemetryParams:
    """Telemetry: bind host and port (0: any free port), forwarded topics {name: ROS type}, /tf rate (Hz)."""

    host: str = "127.0.0.1"
    port: int = 8765
    topics: dict = field(default_factory=_default_topics)
    transforms: bool = True
    tf_rate_hz: float = 30.0
    dds_tf: bool = True  # also publish /tf (tf2_msgs/TFMessage) on DDS, for rviz2 and the recorder
    joint_states: str = TOP.JOINT_STATES
    odom: str = TOP.ODOM

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port must be 0..65535, got {self.port}")
        for typ in self.topics.values():
            TOP.message_type(typ)


class RobotTransforms:
    """Pose of every body of the robot model in its parent body, from joint positions (MuJoCo kinematics)."""

    def __init__(self, robot_path: str | None) -> None:
        import mujoco

        from slider_stack.robot.model import BASE_BODY, build_model, index

        self._mj = mujoco
        self.desc = D.load(robot_path) if robot_path else D.default()
        self.model = build_model(self.desc)
        self.data = mujoco.MjData(self.model)
        self.qpos_adr = index(self.model, self.desc).qpos
        names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(self.model.nbody)]
        self.names = ["odom" if i == 0 else n for i, n in enumerate(names)]
        self.base = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, BASE_BODY)
        self.joint_names = self.desc.joint_names

    def compute(self, q: np.ndarray, base_pos: np.ndarray, base_quat_wxyz: np.ndarray
                ) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """(parent, child, translation (3,), rotation quaternion wxyz (4,)) for every body but the world."""
        mj = self._mj
        self.data.qpos[:3] = base_pos
        self.data.qpos[3:7] = base_quat_wxyz
        self.data.qpos[self.qpos_adr] = q
        mj.mj_kinematics(self.model, self.data)
        out = []
        for b in range(1, self.model.nbody):
            p = self.model.body_parentid[b]
            rot_p = self.data.xmat[p].reshape(3, 3)
            t = rot_p.T @ (self.data.xpos[b] - self.data.xpos[p])
            q_inv = np.empty(4)
            mj.mju_negQuat(q_inv, self.data.xquat[p])
            rel = np.empty(4)
            mj.mju_mulQuat(rel, q_inv, self.data.xquat[b])
            out.append((self.names[p], self.names[b], t, rel))
        return out


class TelemetryNode(Node):
    """Forwards topics to a Foxglove WebSocket server and publishes the robot's transforms."""

    Params = TelemetryParams
    kind = "telemetry"

    @classmethod
    def outputs(cls, p: TelemetryParams) -> dict[str, Port]:
        return {"tf": Port(TOP.TF, M.TFMessage, "default")} if p.transforms and p.dds_tf else {}

    @classmethod
    def inputs(cls, p: TelemetryParams) -> dict[str, Port]:
        ports = {f"forward:{name}": Port(name, TOP.message_type(typ), "sensor_data", mode="raw")
                 for name, typ in p.topics.items()}
        if p.transforms:
            ports["tf_joints"] = Port(p.joint_states, M.JointState, "sensor_data", mode="arrays")
            ports["tf_odom"] = Port(p.odom, M.Odometry, "sensor_data", mode="flat")
        return ports

    def on_configure(self) -> None:
        import foxglove

        p = self.params
        self._fox_ctx = foxglove.Context()
        self.forwarded = 0
        for name, typ in p.topics.items():
            cls = TOP.message_type(typ)
            schema = foxglove.Schema(name=ros_type(cls), encoding="ros2msg", data=schema_text(cls).encode())
            channel = foxglove.Channel("/" + name.strip("/"), schema=schema, message_encoding="cdr",
                                       context=self._fox_ctx)
            self.inp[f"forward:{name}"].callback = self._forwarder(channel)
        self._q: np.ndarray | None = None
        self._base_pos = np.zeros(3)
        self._base_quat = np.array([1.0, 0, 0, 0])
        if p.transforms:
            from foxglove.channels import FrameTransformsChannel

            self.tf = RobotTransforms(self.robot_path)
            self._base_pos[2] = 0.0
            self._tf_channel = FrameTransformsChannel("/tf", context=self._fox_ctx)
            self.inp["tf_joints"].callback = self._on_joints
            self.inp["tf_odom"].callback = self._on_odom
            self.create_timer(1.0 / p.tf_rate_hz, self._publish_tf, name="tf")
        # every channel exists before the server starts: a client sees them all in its first advertisement
        self.server = foxglove.start_server(name=f"slider-stack {self.name}", host=p.host, port=p.port,
                                            context=self._fox_ctx)
        print(f"{self.name}: Foxglove WebSocket at ws://{p.host}:{self.server.port}", flush=True)

    def _forwarder(self, channel: Any) -> Any:
        def forward(data: bytes) -> None:
            channel.log(data, log_time=time.time_ns())
            self.forwarded += 1

        return forward

    def _on_joints(self, msg: ArrayMessage) -> None:
        index = {n: i for i, n in enumerate(msg.names)}
        if all(n in index for n in self.tf.joint_names):
            self._q = msg["position"][[index[n] for n in self.tf.joint_names]].copy()

    def _on_odom(self, msg: FlatMessage) -> None:
        x, y, z, w = msg["pose.pose.orientation"]
        if np.all(np.isfinite(msg["pose.pose.position"])):
            self._base_pos = msg["pose.pose.position"].copy()
            self._base_quat = np.array([w, x, y, z])

    def _publish_tf(self) -> None:
        if self._q is None:
            return
        from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3

        now = time.time_ns()
        stamp = Timestamp(now // 1_000_000_000, now % 1_000_000_000)
        rows = self.tf.compute(self._q, self._base_pos, self._base_quat)
        self._tf_channel.log(FrameTransforms(transforms=[
            FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                           translation=Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
                           rotation=Quaternion(x=float(r[1]), y=float(r[2]), z=float(r[3]), w=float(r[0])))
            for parent, child, t, r in rows]), log_time=now)
        if "tf" in self.out:
            hdr_t = M.Time.from_ns(now)
            self.out["tf"].publish(M.TFMessage([
                M.TransformStamped(M.Header(hdr_t, parent), child, M.Transform(
                    M.Vector3(*(float(v) for v in t)), M.Quaternion(float(r[1]), float(r[2]), float(r[3]),
                                                                    float(r[0]))))
                for parent, child, t, r in rows]))

    def on_shutdown(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()

    def extra_stats(self) -> dict[str, Any]:
        return {"port": getattr(getattr(self, "server", None), "port", None),
                "forwarded": getattr(self, "forwarded", 0)}
