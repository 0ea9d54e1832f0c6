"""Replaying a recorded walk through a fresh estimator reproduces the live run's estimates.

The recording is a short lockstep twin walk (deterministic: no wall clock, no DDS), its estimator's inputs and
estimates logged in the order the estimator consumed them into an MCAP by the project's writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slider_stack.estimation.estimator import ImuSample, JointSample, KalmanEstimator
from slider_stack.graph import messages as M
from slider_stack.graph.cdr import codec
from slider_stack.graph.mcap import read_recording
from slider_stack.nodes.estimator import estimator_config
from slider_stack.robot import description as D
from slider_stack.sysid.replay import DECISIONS, JOINTS, EstimatorLog, replay
from slider_stack.twin.lockstep import LockstepConfig, run, twin_policy_params


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "walk.mcap"
    with EstimatorLog(path, D.default().joint_names) as log:  # 2.4 s on the harness, 1.5 s walking: 390 steps
        s = run("policies/walk.onnx", LockstepConfig(seconds=1.5, imu="pico", replies="codec", imu_lag_lines=1),
                log)
    assert s["released"] and s["falls"] == 0 and log.steps == 390
    return path


def twin_estimator(**overrides) -> KalmanEstimator:
    cfg = dict(twin_policy_params().get("estimator_config", {}))
    cfg.update(overrides)
    return KalmanEstimator(D.default(), estimator_config(cfg))


def test_replay_reproduces_the_live_runs_estimates(recorded: Path) -> None:
    r = replay(recorded, twin_estimator())
    assert r.steps == 390 and r.decision_mismatches == 0 and r.first_mismatch == -1
    assert max(r.max_position_diff_m, r.max_quat_diff, r.max_velocity_diff_mps) <= 1e-9, r
    assert r.holds(1e-9)
    # the walk exercised the decisions compared: both feet switch contact, trust takes values between 0 and 1
    arr = codec(M.JointState)
    dec = [arr.decode(m.data) for m in read_recording(recorded) if m.topic.strip("/") == DECISIONS]
    contact = np.array([d["velocity"] for d in dec]) > 0.5
    assert (np.diff(contact.astype(int), axis=0) != 0).sum(axis=0).min() >= 4
    assert {d.frame_id.partition(":")[0] for d in dec} >= {"ok"}


def test_replay_tells_a_different_estimator_apart(recorded: Path) -> None:
    r = replay(recorded, twin_estimator(kalman={"accel_noise": 1.0}))
    assert not r.holds() and r.max_velocity_diff_mps > 1e-3 and r.first_mismatch >= 0


def test_offered_imu_samples_replay_in_their_order(tmp_path: Path) -> None:
    """The deployed stack offers every IMU line (``estimator.imu``) between steps: the log keeps that order."""
    desc, rng = D.default(), np.random.default_rng(0)
    live, path = KalmanEstimator(desc), tmp_path / "offered.mcap"
    q0 = np.array(desc.nominal_pose)
    with EstimatorLog(path, desc.joint_names) as log:
        for k in range(60):
            t = 0.01 * (k + 1)
            for j in (2, 1):  # two lines a tick, older first
                line = ImuSample(t - 0.0048 * j, np.array([1.0, 0, 0, 0]), rng.normal(0, 0.05, 3),
                                 np.array([0, 0, 9.81]) + rng.normal(0, 0.3, 3))
                live.imu(line)
                log.offered(line)
            joints = JointSample(t, q0 + rng.normal(0, 0.01, 10), rng.normal(0, 0.1, 10), rng.normal(0, 5, 10))
            est = live.step(t, joints, line)
            log.step(t, joints, line, est, live)
    assert replay(path, KalmanEstimator(desc)).holds(1e-9)
    # without the offered lines (only the step's own) the estimates differ: the order is what is reproduced
    stripped = tmp_path / "stripped.mcap"
    from slider_stack.graph.mcap import RecordingWriter
    with RecordingWriter(stripped) as w:
        ids = {}
        for m in read_recording(path):
            name = m.topic.strip("/")
            if name == "estimator/imu_offered":
                continue
            typ = M.Imu if m.ros_type.endswith("Imu") else M.Odometry if m.ros_type.endswith("Odometry") \
                else M.JointState
            ids.setdefault(name, w.channel(name, typ))
            w.write(ids[name], m.data, m.log_time_ns)
    assert not replay(stripped, KalmanEstimator(desc)).holds(1e-9)


def test_a_file_without_an_estimator_log_is_refused(tmp_path: Path) -> None:
    from slider_stack.graph.mcap import RecordingWriter
    path = tmp_path / "empty.mcap"
    with RecordingWriter(path) as w:
        w.write(w.channel(JOINTS + "_other", M.JointState), codec(M.JointState).encode(0, ()), 0)
    with pytest.raises(ValueError, match="no estimator log"):
        replay(path, KalmanEstimator())
