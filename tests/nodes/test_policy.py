"""Policy node as a process: observation built by the env's functions, action scale, enable/e-stop, stale inputs."""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest

from slider_stack.graph import messages as M
from slider_stack.graph.transport import Context
from slider_stack.hardware.imu.filter import quat_rotate
from slider_stack.learn.export import PolicyWeights, to_onnx
from slider_stack.learn.runtime import NumpyPolicy
from slider_stack.nodes.policy import PolicyParams
from slider_stack.robot import description as D
from slider_stack.sim import observation as O

HISTORY = 3


def make_policy(path, seed: int = 0) -> NumpyPolicy:
    """A random small MLP exported like a trained one (same metadata keys as learn.runner.policy_metadata)."""
    desc = D.default()
    rng = np.random.default_rng(seed)
    d = O.observation_size(HISTORY)
    w = PolicyWeights(obs_mean=rng.normal(0, 0.1, d).astype(np.float32), obs_var=np.ones(d, np.float32),
                      obs_clip=5.0, obs_eps=1e-8,
                      layers=((rng.normal(0, 0.3, (32, d)).astype(np.float32), np.zeros(32, np.float32)),
                              (rng.normal(0, 0.3, (10, 32)).astype(np.float32), np.zeros(10, np.float32))),
                      activation="tanh")
    to_onnx(w, path, {"joint_names": list(desc.joint_names), "nominal_pose": list(desc.nominal_pose),
                      "action_scale": [0.3, 0.6, 0.1, 0.3, 0.3] * 2, "history": HISTORY, "gait_period_s": 0.8,
                      "policy_rate_hz": 50.0, "lock_to_slides": False})
    return NumpyPolicy(w)


class Plant:
    """The test's stand-in for the estimator and joint controller: publishes a constant standing state."""

    def __init__(self, ctx: Context) -> None:
        self.desc = D.default()
        self.js = ctx.publisher("joint_states", M.JointState, "sensor_data")
        self.odom = ctx.publisher("odom", M.Odometry, "sensor_data")
        self.op = ctx.publisher("operator", M.OperatorCommand)
        self.cmd = ctx.publisher("cmd_vel", M.TwistStamped)
        self.q = np.array(self.desc.nominal_pose) + 0.01
        self.qd = np.linspace(-0.1, 0.1, 10)
        self.quat = np.array([0.99, 0.05, -0.08, 0.02]) / np.linalg.norm([0.99, 0.05, -0.08, 0.02])
        self.v_body = np.array([0.2, 0.05, -0.01])
        self.gyro = np.array([0.1, -0.2, 0.05])

    def send(self, enable: bool = True, estop: bool = False, stamp: int | None = None, odom: bool = True) -> int:
        now = time.time_ns() if stamp is None else stamp
        hdr = M.Header(M.Time.from_ns(now), "base_link")
        self.op.publish(M.OperatorCommand(hdr, enable=enable, estop=estop))
        self.cmd.publish(M.TwistStamped(hdr, M.Twist(M.Vector3(0.4, -0.1, 0), M.Vector3(0, 0, 0.2))))
        self.js.publish_arrays(self.desc.joint_names, stamp_ns=now, position=self.q, velocity=self.qd,
                               effort=np.zeros(10))
        if not odom:
            return now
        pose = M.Pose(M.Point(0.0, 0.0, 0.75), M.Quaternion(*self.quat[1:], self.quat[0]))
        twist = M.Twist(M.Vector3(*self.v_body), M.Vector3(*self.gyro))
        self.odom.publish(M.Odometry(M.Header(M.Time.from_ns(now), "odom"), "base_link",
                                     M.PoseWithCovariance(pose), M.TwistWithCovariance(twist)))
        return now

    def expected_first_goal(self, policy: NumpyPolicy, action_scale: float) -> np.ndarray:
        frame = O.state_frame(self.quat, self.gyro, quat_rotate(self.quat, self.v_body), 0.75, self.q, self.qd,
                              np.array(self.desc.nominal_pose))
        obs = O.observation(O.initial_history(frame, HISTORY), np.array([0.4, -0.1]), 0.0, 0.8)
        a = np.clip(policy(obs), -1, 1)
        scale = np.array([0.3, 0.6, 0.1, 0.3, 0.3] * 2)
        return np.clip(np.array(self.desc.nominal_pose) + action_scale * scale * a, self.desc.joint_lower,
                       self.desc.joint_upper)


@pytest.mark.parametrize("action_scale", [0.75, pytest.param(1.0, marks=pytest.mark.slow)])
def test_policy_node_goals_match_the_env_observation(domain, spawn, spin, tmp_path, action_scale):
    ref = make_policy(tmp_path / "p.onnx")
    proc = spawn("policy", json.dumps({"policy": str(tmp_path / "p.onnx"), "action_scale": action_scale}))
    try:
        ctx = Context()
        goals = []
        ctx.subscription("joint_goals", M.JointCommand, goals.append, mode="arrays")
        plant = Plant(ctx)
        stamps = []
        assert spin(ctx, lambda: plant.js.matched() and plant.odom.matched() and plant.op.matched(), 30)
        for _ in range(50):  # 100 Hz, operator not enabling
            stamps.append(plant.send(enable=False))
            spin(ctx, lambda: False, 0.01)
        assert not goals  # disabled: nothing sent
        end = time.monotonic() + 20
        while len(goals) < 10 and time.monotonic() < end:
            stamps.append(plant.send(enable=True))
            spin(ctx, lambda: False, 0.01)
        assert len(goals) >= 10, proc.stdout.read1().decode()
        first = goals[0]
        assert first.stamp_ns in stamps and first.names == D.default().joint_names
        np.testing.assert_allclose(first["position"], plant.expected_first_goal(ref, action_scale), atol=2e-5)
        gaps = np.diff([stamps.index(g.stamp_ns) for g in goals])
        assert np.all(gaps % 2 == 0)  # 50 Hz on a 100 Hz stream: every other measurement
        n = len(goals)
        for _ in range(20):
            plant.send(enable=True, estop=True)
            spin(ctx, lambda: False, 0.01)
        spin(ctx, lambda: False, 0.2)
        assert len(goals) <= n + 1  # e-stop: goals stop at once
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=20)[0].decode()
    assert proc.returncode == 0, out


def test_policy_node_refuses_stale_and_mismatched(domain, spawn, spin, tmp_path):
    make_policy(tmp_path / "p.onnx")
    proc = spawn("policy", json.dumps({"policy": str(tmp_path / "p.onnx")}))
    try:
        ctx = Context()
        goals = []
        ctx.subscription("joint_goals", M.JointCommand, goals.append, mode="arrays")
        plant = Plant(ctx)
        assert spin(ctx, lambda: plant.js.matched() and plant.odom.matched() and plant.op.matched(), 30)
        for _ in range(100):
            plant.send(enable=True, stamp=time.time_ns() - 200_000_000)  # 200 ms old measurements
            spin(ctx, lambda: False, 0.01)
        assert goals == []
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)
    assert proc.returncode == 0


def test_bad_policy_file_and_params(tmp_path, domain, spawn):
    (tmp_path / "bad.onnx").write_bytes(b"not onnx")
    proc = spawn("policy", json.dumps({"policy": str(tmp_path / "bad.onnx")}))
    out = proc.communicate(timeout=60)[0].decode()
    assert proc.returncode == 1 and "not a valid ONNX policy" in out
    with pytest.raises(ValueError, match="trigger"):
        PolicyParams(trigger="clock")
    with pytest.raises(ValueError, match="action_scale"):
        PolicyParams(action_scale=0.0)


@pytest.mark.parametrize("act_before_estimate", [False, True])
def test_policy_node_with_its_own_estimator_steps_on_joint_states(domain, spawn, spin, tmp_path,
                                                                   act_before_estimate):
    """estimator: kalman: joint states + IMU in, the estimate published as odom with each joint state's stamp,
    and each goal (every other joint state) is the policy of the estimate the node published for that stamp (with
    act_before_estimate: for the joint state before it, the goal going out before this one is estimated)."""
    ref = make_policy(tmp_path / "p.onnx")
    proc = spawn("policy", json.dumps({"policy": str(tmp_path / "p.onnx"), "estimator": "kalman",
                                       "action_scale": 1.0, "act_before_estimate": act_before_estimate}))
    try:
        ctx = Context()
        goals, odoms = [], []
        ctx.subscription("joint_goals", M.JointCommand, goals.append, mode="arrays")
        ctx.subscription("odom", M.Odometry, odoms.append, "sensor_data", mode="flat")
        plant = Plant(ctx)
        imu = ctx.publisher("imu", M.Imu, "sensor_data")
        assert spin(ctx, lambda: plant.js.matched() and imu.matched() and plant.op.matched(), 30)
        stamps = []
        end = time.monotonic() + 20
        while len(goals) < 10 and time.monotonic() < end:
            now = time.time_ns()
            q = plant.quat
            imu.publish(M.Imu(M.Header(M.Time.from_ns(now), "imu"), M.Quaternion(*q[1:], q[0]),
                              angular_velocity=M.Vector3(*plant.gyro), linear_acceleration=M.Vector3(0, 0, 9.81)))
            spin(ctx, lambda: False, 0.002)
            stamps.append(plant.send(enable=True, odom=False))  # the odom is the node's own
            spin(ctx, lambda: False, 0.008)
        assert len(goals) >= 10, proc.stdout.read1().decode()
        spin(ctx, lambda: False, 0.2)
        by_stamp = {o.stamp_ns: o for o in odoms}
        assert {g.stamp_ns for g in goals} <= set(by_stamp) <= set(stamps)  # one estimate per joint state
        first = goals[0]

        def goal_of(o):
            x, y, z, w = o["pose.pose.orientation"]
            quat = np.array([w, x, y, z])
            frame = O.state_frame(quat, o["twist.twist.angular"], quat_rotate(quat, o["twist.twist.linear"]),
                                  o["pose.pose.position.z"][0], plant.q, plant.qd,
                                  np.array(plant.desc.nominal_pose))
            obs = O.observation(O.initial_history(frame, HISTORY), np.array([0.4, -0.1]), 0.0, 0.8)
            return np.clip(np.array(plant.desc.nominal_pose) + np.array([0.3, 0.6, 0.1, 0.3, 0.3] * 2)
                           * np.clip(ref(obs), -1, 1), plant.desc.joint_lower, plant.desc.joint_upper)

        now_o = by_stamp[first.stamp_ns]
        before = [t for t in sorted(by_stamp) if t < first.stamp_ns]
        prev_o = by_stamp[before[-1]] if before else None
        prev_ok = prev_o is not None and prev_o["pose.covariance"][0] >= 0
        assert prev_ok or not act_before_estimate  # the IMU comes first: the first estimate is already usable
        used = prev_o if act_before_estimate else now_o
        np.testing.assert_allclose(first["position"], goal_of(used), atol=1e-4)
        if act_before_estimate:  # and not the estimate of its own joint state (they differ here)
            assert not np.allclose(goal_of(now_o), goal_of(prev_o), atol=1e-4)
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=20)[0].decode()
    assert proc.returncode == 0, out
    with pytest.raises(ValueError, match="estimator"):
        PolicyParams(estimator="ekf")
    with pytest.raises(ValueError, match="timer"):
        PolicyParams(estimator="kalman", trigger="timer")
