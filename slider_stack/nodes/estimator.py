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

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage, FlatMessage
from slider_stack.graph.node import Node, Port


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
        from slider_stack.estimation import estimator as E
        from slider_stack.robot import description as D

        p = self.params
        self.E = E
        desc = D.load(self.robot_path) if self.robot_path else D.default()
        raw = dict(p.config)
        if isinstance(raw.get("kalman"), dict):
            from slider_stack.estimation.kalman import KalmanConfig

            raw["kalman"] = KalmanConfig(**raw["kalman"])
        cfg = E.EstimatorConfig(**raw)
        cls = E.KalmanEstimator if p.estimator == "kalman" else E.ReportEstimator
        self.est = cls(desc, cfg)
        self.joint_names = desc.joint_names
        self._imu: Any = None
        self.health_counts: dict[str, int] = {}
        self.bad_joint_states = 0
        self._wait_us: collections.deque[float] = collections.deque(maxlen=100_000)
        self._compute_us: collections.deque[float] = collections.deque(maxlen=100_000)

    def handle_imu(self, msg: FlatMessage) -> None:
        """Keep the latest IMU sample (estimator time base: wall-clock seconds of the stamps)."""
        x, y, z, w = msg["orientation"]
        self._imu = self.E.ImuSample(msg.stamp_ns / 1e9, np.array([w, x, y, z]), msg["angular_velocity"].copy(),
                                     msg["linear_acceleration"].copy())

    def handle_joint_states(self, msg: ArrayMessage) -> None:
        """One estimate per joint state."""
        try:
            idx = [msg.names.index(n) for n in self.joint_names]
            q, qd = msg["position"][idx], msg["velocity"][idx]
            tau = msg["effort"][idx] if len(msg["effort"]) == len(msg.names) else np.zeros(len(idx))
        except (ValueError, IndexError):
            self.bad_joint_states += 1
            return
        t_start = time.perf_counter()
        self._wait_us.append((time.time_ns() - msg.stamp_ns) / 1e3)  # the joint state's stamp -> this callback
        t = msg.stamp_ns / 1e9
        est = self.est.step(t, self.E.JointSample(t, q, qd, tau), self._imu)
        status = est.health.status
        self.health_counts[status] = self.health_counts.get(status, 0) + 1
        gyro = self._imu.gyro if self._imu is not None else np.full(3, np.nan)
        cov = np.zeros(36)
        if status != "ok":
            cov[0] = -1.0  # -1: not a trustworthy estimate
        pose = np.concatenate([est.position, est.quat[1:], est.quat[:1]])  # x y z, then quaternion x y z w
        p = self.params
        self.out["odom"].publish_flat((p.odom_frame, p.base_frame),
                                      np.concatenate([pose, cov, est.velocity_body, gyro, cov]), msg.stamp_ns)
        self.out["pose"].publish_flat((p.odom_frame,), pose, msg.stamp_ns)
        self._compute_us.append((time.perf_counter() - t_start) * 1e6)

    def extra_stats(self) -> dict[str, Any]:
        out = {"health": dict(getattr(self, "health_counts", {})),
               "bad_joint_states": getattr(self, "bad_joint_states", 0)}
        for name in ("wait", "compute"):  # per joint state: its stamp -> the callback; the callback's own time
            v = getattr(self, f"_{name}_us", None)
            if v:
                out[f"{name}_us_p50"], out[f"{name}_us_p99"] = (float(x) for x in np.percentile(v, [50, 99]))
        return out
