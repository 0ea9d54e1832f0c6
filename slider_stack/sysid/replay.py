"""The estimator's inputs and outputs in an MCAP recording, and replaying them through a fresh estimator.

A run that logs through ``EstimatorLog`` writes, per estimator call and in the order the estimator consumed them:
``estimator/imu_offered`` (sensor_msgs/Imu: a sample given to ``estimator.imu``), ``estimator/imu`` (the sample
the step itself got) then ``estimator/joints`` (sensor_msgs/JointState: the step's joint sample; its frame id
says whether the step had an IMU sample), then what the step returned: ``odom`` (nav_msgs/Odometry as the stack
publishes it: position, orientation x y z w, body velocity; covariance[0] = -1 when not ok) and
``estimator/decisions`` (sensor_msgs/JointState, one entry per foot, right then left: position = contact trust,
velocity = contact 0/1, effort = the Kalman slip gate 0/1; frame id = health status and its reasons). Times are
the stamps in ns, the stack's own time base (the estimator node reads ``stamp_ns / 1e9``): a live run on float
seconds is replayed on its times rounded to the ns, far below the comparison's tolerance in effect.

``replay`` steps a fresh estimator on the recorded inputs in file order and compares each estimate with the
recorded one: the same decisions (contact, gate, health) and the values within ``atol``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph.cdr import FlatCodec, codec
from slider_stack.graph.mcap import RecordingWriter, read_recording

IMU_OFFERED = "estimator/imu_offered"
IMU = "estimator/imu"
JOINTS = "estimator/joints"
ODOM = "odom"
DECISIONS = "estimator/decisions"
FEET = ("right", "left")


def stamp_ns(t: float) -> int:
    """A time (s) as the stamp it is recorded with (ns)."""
    return round(t * 1e9)


def _gated(estimator: Any) -> tuple[bool, bool]:
    state = getattr(estimator, "state", None)
    gated = getattr(state, "gated", None)
    return (False, False) if gated is None else (bool(gated[0]), bool(gated[1]))


def _health_text(est: Any) -> str:
    return ":".join((est.health.status, ",".join(est.health.reasons)))


class EstimatorLog:
    """Writes an estimator's inputs and estimates into an MCAP file (see the module doc); a context manager."""

    def __init__(self, path: str | Path, joint_names: tuple[str, ...]) -> None:
        self.writer = RecordingWriter(path)
        self.joint_names = tuple(joint_names)
        self._ch = {name: self.writer.channel(name, typ) for name, typ in (
            (IMU_OFFERED, M.Imu), (IMU, M.Imu), (JOINTS, M.JointState), (ODOM, M.Odometry),
            (DECISIONS, M.JointState))}
        self._imu, self._odom = FlatCodec(M.Imu), FlatCodec(M.Odometry)
        self._joints, self._decisions = codec(M.JointState), codec(M.JointState)
        self.steps = 0

    def _imu_bytes(self, sample: Any) -> bytes:
        v = np.zeros(self._imu.size)
        s = self._imu.slices
        w, x, y, z = np.asarray(sample.quat, dtype=float)
        v[s["orientation"]] = (x, y, z, w)
        v[s["angular_velocity"]] = sample.gyro
        v[s["linear_acceleration"]] = sample.acc
        return self._imu.encode(stamp_ns(sample.t), ("imu",), v)

    def offered(self, sample: Any) -> None:
        """A sample given to ``estimator.imu``."""
        self.writer.write(self._ch[IMU_OFFERED], self._imu_bytes(sample), stamp_ns(sample.t))

    def step(self, t: float, joints: Any, imu: Any, est: Any, estimator: Any) -> None:
        """One ``estimator.step(t, joints, imu)`` and the estimate it returned (``estimator``: for its gate)."""
        ns = stamp_ns(t)
        if imu is not None:
            self.writer.write(self._ch[IMU], self._imu_bytes(imu), ns)
        if joints is not None and stamp_ns(joints.t) != ns:
            raise ValueError(f"joint sample at {joints.t} s logged for a step at {t} s: the log keeps one time")
        self.writer.write(self._ch[JOINTS], self._joints.encode(
            ns, self.joint_names if joints is not None else (), "imu" if imu is not None else "no_imu",
            **({} if joints is None else {"position": joints.q, "velocity": joints.qd, "effort": joints.tau})), ns)
        v = np.zeros(self._odom.size)
        s = self._odom.slices
        v[s["pose.pose.position"]] = est.position
        v[s["pose.pose.orientation"]] = np.concatenate([est.quat[1:], est.quat[:1]])
        v[s["twist.twist.linear"]] = est.velocity_body
        if est.health.status != "ok":
            v[s["pose.covariance"].start] = -1.0
        self.writer.write(self._ch[ODOM], self._odom.encode(ns, ("odom", "base_link"), v), ns)
        self.writer.write(self._ch[DECISIONS], self._decisions.encode(
            ns, FEET, _health_text(est), position=est.contact_trust, velocity=np.asarray(est.contact, dtype=float),
            effort=np.asarray(_gated(estimator), dtype=float)), ns)
        self.steps += 1

    def close(self) -> None:
        self.writer.close()

    def __enter__(self) -> EstimatorLog:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


@dataclass(frozen=True)
class ReplayResult:
    """Steps replayed, how many decided differently (contact, gate or health), the largest difference of the
    position (m), orientation and body velocity (m/s), and the first step that disagreed (-1: none)."""

    steps: int
    decision_mismatches: int
    max_position_diff_m: float
    max_quat_diff: float
    max_velocity_diff_mps: float
    first_mismatch: int

    def holds(self, atol: float = 1e-9) -> bool:
        """The replay reproduced the recorded run: every decision the same, every value within atol."""
        return self.steps > 0 and self.decision_mismatches == 0 and max(
            self.max_position_diff_m, self.max_quat_diff, self.max_velocity_diff_mps) <= atol


def _imu_sample(msg: Any) -> Any:
    from slider_stack.estimation.estimator import ImuSample

    x, y, z, w = msg["orientation"]
    return ImuSample(msg.stamp_ns / 1e9, np.array([w, x, y, z]), msg["angular_velocity"].copy(),
                     msg["linear_acceleration"].copy())


def replay(path: str | Path, estimator: Any, atol: float = 1e-9) -> ReplayResult:
    """Feed the recorded inputs to ``estimator`` (fresh, built with the live run's settings) in file order and
    compare every estimate with the recorded one. ValueError if the file holds no estimator log or its
    channels are out of order (an estimate without its step)."""
    from slider_stack.estimation.estimator import JointSample

    imu_c, odom_c, arr = FlatCodec(M.Imu), FlatCodec(M.Odometry), codec(M.JointState)
    step_imu: Any = None
    pending: Any = None  # the estimate of the last step, until its recorded odom and decisions are read
    recorded_odom: Any = None
    steps = mismatches = 0
    first = -1
    dp = dq = dv = 0.0
    for rm in read_recording(path):
        topic = rm.topic.strip("/")
        if topic == IMU_OFFERED:
            estimator.imu(_imu_sample(imu_c.decode(rm.data)))
        elif topic == IMU:
            step_imu = _imu_sample(imu_c.decode(rm.data))
        elif topic == JOINTS:
            if pending is not None:
                raise ValueError(f"{path}: step {steps} has no recorded estimate")
            msg = arr.decode(rm.data)
            t = msg.stamp_ns / 1e9
            joints = JointSample(t, msg["position"].copy(), msg["velocity"].copy(), msg["effort"].copy()) \
                if msg.names else None
            pending = estimator.step(t, joints, step_imu if msg.frame_id == "imu" else None)
            step_imu = None
        elif topic == ODOM and pending is not None:
            recorded_odom = odom_c.decode(rm.data)
        elif topic == DECISIONS:
            if pending is None or recorded_odom is None:
                raise ValueError(f"{path}: decisions without a step and its odom (step {steps})")
            dec, est, o = arr.decode(rm.data), pending, recorded_odom
            x, y, z, w = o["pose.pose.orientation"]
            dp = max(dp, _max_diff(est.position, o["pose.pose.position"]))
            dq = max(dq, _max_diff(est.quat, np.array([w, x, y, z])))
            dv = max(dv, _max_diff(est.velocity_body, o["twist.twist.linear"]))
            same = (dec.frame_id == _health_text(est)
                    and np.array_equal(dec["velocity"] > 0.5, np.asarray(est.contact, dtype=bool))
                    and np.array_equal(dec["effort"] > 0.5, np.array(_gated(estimator)))
                    and np.allclose(dec["position"], est.contact_trust, rtol=0, atol=atol))
            if not same:
                mismatches += 1
                first = steps if first < 0 else first
            elif first < 0 and max(dp, dq, dv) > atol:
                first = steps
            steps += 1
            pending = recorded_odom = None
    if steps == 0:
        raise ValueError(f"{path}: no estimator log in it ({JOINTS}, {ODOM}, {DECISIONS})")
    return ReplayResult(steps, mismatches, dp, dq, dv, first)


def _max_diff(a: Any, b: Any) -> float:
    """Largest |a - b|; NaN in both (a lost estimate) is the same, NaN in one only is infinitely far."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    na, nb = np.isnan(a), np.isnan(b)
    if (na != nb).any():
        return math.inf
    return float(np.abs(a[~na] - b[~na]).max()) if (~na).any() else 0.0
