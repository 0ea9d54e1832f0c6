"""Estimator node: joint states + IMU -> the robot's base state (`slider_stack.estimation`), report section 3.

In: `joint_states` (sensor_msgs/JointState, the step trigger), `imu` (sensor_msgs/Imu, latest kept).
Out: `odom` (nav_msgs/Odometry: base position and orientation in `odom`, twist in `base_link` as ROS does),
`pose` (geometry_msgs/PoseStamped). One estimate per joint state, stamped with that joint state's stamp, so the
policy downstream knows which measurement its goal answers. Health (ok/degraded/lost) rides in the covariance:
a lost estimate is published with NaN position (never passed off as fresh) and counted.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slider_stack.config import parse
from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage, FlatMessage
from slider_stack.graph.node import Node, Port
from slider_stack.latency import percentiles
from slider_stack.robot import description as D


@dataclass(frozen=True)
class EstimatorParams:
    """Estimator kind (kalman|report), its config (EstimatorConfig keys), frames and topics."""

    estimator: str = "kalman"
    config: dict = field(default_factory=dict)
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    joint_states: str = TOP.JOINT_STATES
    imu: str = TOP.IMU
    odom: str = TOP.ODOM
    pose: str = TOP.POSE

    def __post_init__(self) -> None:
        if self.estimator not in ("kalman", "report"):
            raise ValueError(f"estimator must be kalman or report, got {self.estimator!r}")


def estimator_config(raw: Mapping[str, Any], where: str = "estimator_config") -> Any:
    """The estimator's settings (``EstimatorConfig``) from a graph file's mapping, ``kalman`` nested, by the one
    config loader: unknown keys and wrong types raise, naming the key."""
    from slider_stack.estimation.estimator import EstimatorConfig

    return parse(EstimatorConfig, raw, where)


class EstimatorCore:
    """The node-side estimator: IMU and joint-state messages in, estimates and their odom/pose arrays out. The
    estimator node runs one; the policy node runs one in-process with ``estimator: kalman`` (a hop fewer)."""

    def __init__(self, kind: str, config: dict, desc: Any, odom_frame: str = "odom",
                 base_frame: str = "base_link") -> None:
        from slider_stack.estimation import estimator as E

        self.E = E
        cls = E.KalmanEstimator if kind == "kalman" else E.ReportEstimator
        self.est = cls(desc, estimator_config(config))
        self.joint_names = desc.joint_names
        self.frames = (odom_frame, base_frame)
        self.imu_sample: Any = None
        self.health_counts: dict[str, int] = {}
        self.bad_joint_states = 0

    def imu(self, msg: FlatMessage) -> None:
        """Keep the latest IMU sample (estimator time base: wall-clock seconds of the stamps)."""
        x, y, z, w = msg["orientation"]
        self.imu_sample = self.E.ImuSample(msg.stamp_ns / 1e9, np.array([w, x, y, z]),
                                           msg["angular_velocity"].copy(), msg["linear_acceleration"].copy())
        self.est.imu(self.imu_sample)  # the step integrates every line since the last one, not just the latest

    def joints(self, msg: ArrayMessage) -> Any:
        """One estimate for a joint state (None, counted, if its joints do not match the robot's)."""
        try:
            idx = [msg.names.index(n) for n in self.joint_names]
            q, qd = msg["position"][idx], msg["velocity"][idx]
            tau = msg["effort"][idx] if len(msg["effort"]) == len(msg.names) else np.zeros(len(idx))
        except (ValueError, IndexError):
            self.bad_joint_states += 1
            return None
        t = msg.stamp_ns / 1e9
        est = self.est.step(t, self.E.JointSample(t, q, qd, tau), self.imu_sample)
        status = est.health.status
        self.health_counts[status] = self.health_counts.get(status, 0) + 1
        return est

    @property
    def gyro(self) -> np.ndarray:
        return self.imu_sample.gyro if self.imu_sample is not None else np.full(3, np.nan)

    def odom_values(self, est: Any) -> tuple[np.ndarray, np.ndarray]:
        """(pose, odom) flat arrays of nav_msgs/Odometry and geometry_msgs/PoseStamped for an estimate."""
        cov = np.zeros(36)
        if est.health.status != "ok":
            cov[0] = -1.0  # -1: not a trustworthy estimate
        pose = np.concatenate([est.position, est.quat[1:], est.quat[:1]])  # x y z, then quaternion x y z w
        return pose, np.concatenate([pose, cov, est.velocity_body, self.gyro, cov])

    def publish(self, est: Any, stamp_ns: int, odom: Any, pose: Any) -> None:
        """Publish an estimate on the odom and pose outputs, stamped like the joint state it answers."""
        pose_v, odom_v = self.odom_values(est)
        odom.publish_flat(self.frames, odom_v, stamp_ns)
        pose.publish_flat(self.frames[:1], pose_v, stamp_ns)


class EstimatorNode(Node):
    """Steps the estimator on every joint state with the latest IMU sample."""

    Params = EstimatorParams
    kind = "estimator"

    @classmethod
    def inputs(cls, p: EstimatorParams) -> dict[str, Port]:
        return {"joint_states": Port(p.joint_states, M.JointState, "sensor_data", mode="arrays"),
                "imu": Port(p.imu, M.Imu, "sensor_data", mode="flat")}

    @classmethod
    def outputs(cls, p: EstimatorParams) -> dict[str, Port]:
        return {"odom": Port(p.odom, M.Odometry, "sensor_data"), "pose": Port(p.pose, M.PoseStamped, "sensor_data")}

    def on_configure(self) -> None:
        p = self.params
        desc = D.load(self.robot_path) if self.robot_path else D.default()
        self.core = EstimatorCore(p.estimator, p.config, desc, p.odom_frame, p.base_frame)
        self._wait_us: collections.deque[float] = collections.deque(maxlen=100_000)
        self._compute_us: collections.deque[float] = collections.deque(maxlen=100_000)

    def handle_imu(self, msg: FlatMessage) -> None:
        """Keep the latest IMU sample."""
        self.core.imu(msg)

    def handle_joint_states(self, msg: ArrayMessage) -> None:
        """One estimate per joint state."""
        t_start = time.perf_counter()
        self._wait_us.append((time.time_ns() - msg.stamp_ns) / 1e3)  # the joint state's stamp -> this callback
        est = self.core.joints(msg)
        if est is None:
            return
        self.core.publish(est, msg.stamp_ns, self.out["odom"], self.out["pose"])
        self._compute_us.append((time.perf_counter() - t_start) * 1e6)

    def extra_stats(self) -> dict[str, Any]:
        core = getattr(self, "core", None)
        out = {"health": dict(core.health_counts) if core else {},
               "bad_joint_states": core.bad_joint_states if core else 0}
        for name in ("wait", "compute"):  # per joint state: its stamp -> the callback; the callback's own time
            v = getattr(self, f"_{name}_us", None)
            if v:
                out[f"{name}_us_p50"], out[f"{name}_us_p99"] = percentiles(v)
        return out
