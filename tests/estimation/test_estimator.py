"""Both estimators behind the per-step API: a known base displacement over fixed feet, tilt, degraded inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slider_stack.estimation.estimator import (
    EstimatorConfig,
    ImuSample,
    JointSample,
    KalmanEstimator,
    ReportEstimator,
)
from slider_stack.estimation.legs import LegKinematics
from slider_stack.kinematics.quaternion import quat_to_matrix
from slider_stack.robot.description import default

DESC = default()
LEGS = LegKinematics(DESC)
UP = np.array([0.0, 0.0, 9.81])
IDENT = np.array([1.0, 0.0, 0.0, 0.0])


def _flat_pose(roll: float, pitch: float, slide: float) -> np.ndarray:
    """Both legs with level soles: foot roll follows hip roll, foot pitch undoes hip pitch."""
    q = np.zeros(10)
    for leg, sign in ((0, 1.0), (1, -1.0)):
        q[5 * leg:5 * leg + 5] = [roll, sign * pitch, slide, roll, -sign * pitch]
    return q


def _ik(targets: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Joint angles putting both soles at targets (2, 3) in the base frame, soles level (Gauss-Newton)."""
    q = q0.copy()
    for _ in range(20):
        legs = LEGS.feet(q)
        for leg in range(2):
            j = legs.jac[leg]
            cols = np.stack([j[:, 0] + j[:, 3], j[:, 1] - j[:, 4], j[:, 2]], axis=1)
            dq = np.linalg.solve(cols, targets[leg] - legs.pos[leg])
            i = 5 * leg
            q[i] += dq[0]
            q[i + 3] += dq[0]
            q[i + 1] += dq[1]
            q[i + 4] -= dq[1]
            q[i + 2] += dq[2]
    np.testing.assert_allclose(LEGS.feet(q).pos, targets, atol=1e-9)
    return q


def _holding_torques(q: np.ndarray, force_body: np.ndarray) -> np.ndarray:
    """Joint torques that hold the ground force (2, 3) N on each foot, base frame: tau = -J^T f."""
    legs = LEGS.feet(q)
    return np.concatenate([-(legs.jac[i].T @ force_body[i]) for i in range(2)])


def _displacement_inputs(delta: np.ndarray, move_s: float = 1.0, hold_s: float = 0.5, dt: float = 0.01):
    """Base moves by delta (cosine profile) over feet fixed on the floor; yields (t, joints, imu, p, v)."""
    q0 = _flat_pose(0.0, -0.045, 0.05)
    feet0 = LEGS.feet(q0).pos  # base at the origin of its own frame: world feet = feet0 (+ base height)
    load = np.array([[0.0, 0.0, DESC.total_mass() * 9.81 / 2]] * 2)
    q_prev = None
    n = round((move_s + hold_s) / dt)
    for k in range(n + 1):
        t = k * dt
        s = min(t / move_s, 1.0)
        shape = 0.5 - 0.5 * math.cos(math.pi * s)
        rate = 0.5 * math.pi / move_s * math.sin(math.pi * s) if t < move_s else 0.0
        accel = 0.5 * (math.pi / move_s) ** 2 * math.cos(math.pi * s) if t < move_s else 0.0
        p = delta * shape
        q = _ik(feet0 - p, q0 if q_prev is None else q_prev)
        qd = np.zeros(10) if q_prev is None else (q - q_prev) / dt
        q_prev = q
        joints = JointSample(t, q, qd, _holding_torques(q, load))
        imu = ImuSample(t, IDENT, np.zeros(3), UP + delta * accel)
        yield t, joints, imu, p, delta * rate


@pytest.mark.parametrize("kind", [ReportEstimator, KalmanEstimator])
def test_known_base_displacement_with_fixed_feet_is_recovered(kind: type) -> None:
    delta = np.array([0.06, 0.02, -0.03])
    est = kind(DESC, kinematics=LEGS)
    start = None
    for t, joints, imu, p, v in _displacement_inputs(delta):
        out = est.step(t, joints, imu)
        assert out.health.ok
        start = out.position if start is None else start
    np.testing.assert_allclose(out.position - start, delta, atol=1.5e-3)
    np.testing.assert_allclose(out.velocity_world, 0.0, atol=0.02)
    # the report's estimator has one contact foot at a time; the filter trusts both loaded feet
    assert out.contact.sum() == (1 if kind is ReportEstimator else 2)


def test_kalman_velocity_follows_the_motion() -> None:
    delta = np.array([0.06, 0.02, -0.03])
    est = KalmanEstimator(DESC, kinematics=LEGS)
    errs = []
    for t, joints, imu, p, v in _displacement_inputs(delta):
        out = est.step(t, joints, imu)
        errs.append(out.velocity_world - v)
        np.testing.assert_allclose(out.velocity_body, quat_to_matrix(out.quat).T @ out.velocity_world)
    # the joint velocities are backward differences: half a step of lag, about 1 mm/s here
    assert np.sqrt(np.mean(np.sum(np.array(errs) ** 2, axis=1))) < 0.01


def test_kalman_finds_a_tilt_the_imu_quaternion_misses() -> None:
    # the robot stands pitched 30 mrad, the IMU quaternion says level; gravity in the accelerometer says otherwise
    pitch = 0.03
    rot = np.array([[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0], [-math.sin(pitch), 0, math.cos(pitch)]])
    q = _flat_pose(0.0, -0.045, 0.05)
    tau = _holding_torques(q, np.array([rot.T @ [0, 0, DESC.total_mass() * 9.81 / 2]] * 2))
    est = KalmanEstimator(DESC, kinematics=LEGS)
    for k in range(600):
        t = k * 0.01
        out = est.step(t, JointSample(t, q, np.zeros(10), tau), ImuSample(t, IDENT, np.zeros(3), rot.T @ UP))
        if k == 0:
            start = out.position
    pitch_est = 2.0 * math.asin(out.quat[2])
    assert abs(pitch_est - pitch) < 0.003
    assert np.linalg.norm(out.position - start) < 0.003  # the feet moved with the tilt: the base stayed put


def _standing_samples(t: float) -> tuple[JointSample, ImuSample]:
    q = _flat_pose(0.0, -0.045, 0.05)
    tau = _holding_torques(q, np.array([[0.0, 0.0, DESC.total_mass() * 9.81 / 2]] * 2))
    return JointSample(t, q, np.zeros(10), tau), ImuSample(t, IDENT, np.zeros(3), UP)


@pytest.mark.parametrize("kind", [ReportEstimator, KalmanEstimator])
def test_stale_imu_degrades_and_recovers(kind: type) -> None:
    est = kind(DESC, kinematics=LEGS)
    for k in range(20):
        j, i = _standing_samples(k * 0.01)
        assert est.step(k * 0.01, j, i).health.status == "ok"
    last_imu = i
    for k in range(20, 40):  # joints keep coming, the IMU stopped at t = 0.19 s
        t = k * 0.01
        j, _ = _standing_samples(t)
        out = est.step(t, j, last_imu)
        if t - last_imu.t > est.config.max_imu_age_s + 1e-9:
            assert out.health.status == "degraded" and not out.health.ok
            assert any("imu" in r and "stale" in r for r in out.health.reasons)
            assert out.health.imu_age_s == pytest.approx(t - last_imu.t)
            if kind is ReportEstimator:
                assert np.isnan(out.position).all() and np.isnan(out.velocity_world).all()
            else:
                assert np.isfinite(out.position).all()  # dead-reckons on the legs, flagged
    j, i = _standing_samples(0.40)
    assert est.step(0.40, j, i).health.status == "ok"


@pytest.mark.parametrize("kind", [ReportEstimator, KalmanEstimator])
def test_stale_joints_then_lost(kind: type) -> None:
    cfg = EstimatorConfig(lost_after_s=0.2)
    est = kind(DESC, cfg, LEGS)
    for k in range(10):
        j, i = _standing_samples(k * 0.01)
        est.step(k * 0.01, j, i)
    last_j = j
    statuses = []
    for k in range(10, 40):
        t = k * 0.01
        _, i = _standing_samples(t)
        out = est.step(t, last_j, i)
        statuses.append(out.health.status)
        assert out.health.joints_age_s == pytest.approx(t - last_j.t)
    assert statuses[0] == "ok" and "degraded" in statuses and statuses[-1] == "lost"
    assert np.isnan(out.position).all() and np.isnan(out.velocity_world).all()
    assert any("lost_after_s" in r for r in out.health.reasons)


@pytest.mark.parametrize("kind", [ReportEstimator, KalmanEstimator])
def test_bad_samples_are_never_used(kind: type) -> None:
    est = kind(DESC, kinematics=LEGS)
    for k in range(5):
        j, i = _standing_samples(k * 0.01)
        est.step(k * 0.01, j, i)
    t = 0.05
    j, i = _standing_samples(t)
    bad_q = JointSample(t, np.full(10, np.nan), j.qd, j.tau)
    out = est.step(t, bad_q, i)
    assert out.health.status == "degraded" and any("not finite" in r for r in out.health.reasons)
    short = JointSample(t, np.zeros(9), j.qd, j.tau)
    assert any("shape" in r for r in est.step(t + 0.01, short, i).health.reasons)
    zero_quat = ImuSample(t, np.zeros(4), i.gyro, i.acc)
    assert any("quaternion" in r for r in est.step(t + 0.02, j, zero_quat).health.reasons)
    older = ImuSample(t - 0.04, IDENT, i.gyro, i.acc)  # stamp before the last one used
    assert any("back in time" in r for r in est.step(t + 0.03, j, older).health.reasons)


@pytest.mark.parametrize("kind", [ReportEstimator, KalmanEstimator])
def test_before_any_sample(kind: type) -> None:
    out = kind(DESC, kinematics=LEGS).step(0.0, None, None)
    assert out.health.status in ("lost", "init") and np.isnan(out.position).all()
    assert out.health.imu_age_s == math.inf and out.health.joints_age_s == math.inf


def test_config_rejects_nonsense() -> None:
    with pytest.raises(ValueError, match="lost_after_s"):
        EstimatorConfig(max_joint_age_s=1.0, lost_after_s=0.5)
    with pytest.raises(ValueError, match="contact_share"):
        EstimatorConfig(contact_share_low=0.5, contact_share_high=0.4)


def test_contact_cues_drop_a_raised_foot_and_a_flight_phase() -> None:
    est = KalmanEstimator(DESC, kinematics=LEGS)
    np.testing.assert_allclose(est.height_trust(np.array([-0.69, -0.69])), [1.0, 1.0])
    np.testing.assert_allclose(est.height_trust(np.array([-0.69, -0.66])), [1.0, 0.0])  # 3 cm up: swinging
    np.testing.assert_allclose(est.height_trust(np.array([-0.68, -0.69])), [0.5, 1.0])  # half way in the band
    assert est.load_trust(np.array([0.0, 0.0, 9.81])) == 1.0
    assert est.load_trust(np.array([0.0, 0.0, 0.5])) == 0.0  # near free fall: a flight phase, no foot loaded
    # a foot lifted 3 cm while the joint torques still read load on it is not trusted by the filter
    q = _flat_pose(0.0, -0.045, 0.05)
    q[2] += 0.03  # right slide drawn up: right sole 3 cm above the left
    load = np.array([[0.0, 0.0, DESC.total_mass() * 9.81 / 2]] * 2)
    est.step(0.0, JointSample(0.0, q, np.zeros(10), _holding_torques(q, load)), ImuSample(0.0, IDENT, np.zeros(3), UP))
    assert est.last_trust[0] == 0.0 and est.last_trust[1] == 1.0


def test_rolling_feet_put_the_foot_point_on_the_lower_edge() -> None:
    q = _flat_pose(0.0, -0.045, 0.05)
    flat = LEGS.feet(q).pos
    np.testing.assert_allclose(LEGS.feet(q, rot=np.eye(3)).pos, flat, atol=1e-12)  # level: the sole centre
    c, s = math.cos(0.2), math.sin(0.2)
    pitched = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # base pitched nose down 0.2 rad
    toe = LEGS.feet(q, rot=pitched).pos
    assert np.all(toe[:, 0] > flat[:, 0] + 0.07)  # the point moved to the front pads (x +0.082)


def test_offered_imu_lines_are_integrated_as_their_mean() -> None:
    """imu() samples between two steps: the step integrates their mean specific force, not the latest one (the
    foot velocities keep the latest rate, so both lines here carry one rate)."""
    q = _flat_pose(0.0, 0.0, 0.0)
    weight = DESC.total_mass() * 9.81 / 2
    tau = _holding_torques(q, np.array([[0.0, 0.0, weight], [0.0, 0.0, weight]]))
    accs = [np.array([0.4, 0.0, 9.81]), np.array([-0.2, 0.1, 10.5])]
    gyros = [np.array([0.02, -0.01, 0.01])] * 2
    window, held = KalmanEstimator(DESC), KalmanEstimator(DESC)
    for k in range(30):
        t = 0.01 * k
        joints = JointSample(t, q, np.zeros(10), tau)
        lines = [ImuSample(t - 0.005 + 0.0025 * i, IDENT, g, a) for i, (g, a) in enumerate(zip(gyros, accs))]
        for s in lines:
            window.imu(s)
        mean = ImuSample(lines[-1].t, IDENT, (gyros[0] + gyros[1]) / 2, (accs[0] + accs[1]) / 2)
        a = window.step(t, joints, lines[-1])
        b = held.step(t, joints, mean)
    np.testing.assert_allclose(a.velocity_world, b.velocity_world, atol=1e-12)
    np.testing.assert_allclose(a.quat, b.quat, atol=1e-12)
    assert a.health.ok
    last = KalmanEstimator(DESC)
    for k in range(30):
        t = 0.01 * k
        last.step(t, JointSample(t, q, np.zeros(10), tau), ImuSample(t, IDENT, gyros[1], accs[1]))
    assert np.abs(last.state.velocity - window.state.velocity).max() > 1e-3  # the mean is not the latest


def test_an_offered_line_that_is_not_finite_is_left_out() -> None:
    q = _flat_pose(0.0, 0.0, 0.0)
    weight = DESC.total_mass() * 9.81 / 2
    tau = _holding_torques(q, np.array([[0.0, 0.0, weight], [0.0, 0.0, weight]]))
    clean, offered = KalmanEstimator(DESC), KalmanEstimator(DESC)
    for k in range(10):
        t = 0.01 * k
        joints, line = JointSample(t, q, np.zeros(10), tau), ImuSample(t, IDENT, np.zeros(3), UP)
        offered.imu(ImuSample(t - 0.004, IDENT, np.zeros(3), np.array([0.0, np.nan, 9.81])))
        offered.imu(line)
        a, b = offered.step(t, joints, line), clean.step(t, joints, line)
    np.testing.assert_allclose(a.velocity_world, b.velocity_world, atol=1e-12)
    assert np.isfinite(a.position).all()


def _still_run(gyro_of_t, acc_of_t, seconds: float = 3.0, dt: float = 0.01) -> KalmanEstimator:
    """A robot standing with still joints; the IMU reads gyro_of_t(t) and acc_of_t(t) (body frame)."""
    q = _flat_pose(0.0, -0.045, 0.05)
    tau = _holding_torques(q, np.array([[0.0, 0.0, DESC.total_mass() * 9.81 / 2]] * 2))
    est = KalmanEstimator(DESC, kinematics=LEGS)
    for k in range(round(seconds / dt)):
        t = k * dt
        est.step(t, JointSample(t, q, np.zeros(10), tau), ImuSample(t, IDENT, gyro_of_t(t), acc_of_t(t)))
    return est


def test_a_still_robot_learns_its_gyro_bias_from_the_rest_window() -> None:
    bias = np.array([0.0155, 0.0004, 0.0166])  # the twin's seed 3: up to the LSM6DSOX's 1 deg/s per axis
    est = _still_run(lambda t: bias, lambda t: UP)
    assert est.rest_updates > 100  # from half a second after the first step on
    np.testing.assert_allclose(est.gyro_bias, bias, atol=1e-3)


def test_a_slowly_turning_base_is_not_learned_as_gyro_bias() -> None:
    # joints still, gyro steady and small: the old single-sample gates took the turn for a bias. The gravity
    # direction in the base frame turns with it, which the rest gates see
    rate = 0.03  # rad/s of pitch: what the twin's torso showed on its harness
    est = _still_run(lambda t: np.array([0.0, rate, 0.0]),
                     lambda t: 9.81 * np.array([-math.sin(rate * t), 0.0, math.cos(rate * t)]))
    assert est.rest_updates == 0
    assert abs(est.gyro_bias[1]) < 0.01


def test_a_gyro_that_varies_over_the_window_is_not_learned_as_bias() -> None:
    # a rocking base whose accelerometer barely moves (a fast small oscillation): the gyro's spread rules it out
    est = _still_run(lambda t: np.array([0.0, 0.04 * math.sin(2 * math.pi * 2.0 * t), 0.0]), lambda t: UP)
    assert est.rest_updates == 0


def test_a_bad_imu_sample_breaks_the_rest_window_and_is_never_learned() -> None:
    bias = np.array([0.01, -0.005, 0.008])
    clean = _still_run(lambda t: bias, lambda t: UP)
    # one non-finite accelerometer sample at 1.2 s: rejected (the step holds the orientation), and the rest window
    # and the gravity means start over after it
    broken = _still_run(lambda t: bias, lambda t: np.array([np.nan, 0.0, 9.81]) if abs(t - 1.2) < 1e-9 else UP)
    assert 0 < broken.rest_updates < clean.rest_updates
    np.testing.assert_allclose(broken.gyro_bias, bias, atol=1e-3)
    assert np.all(np.isfinite(broken.state.x))


def test_rest_gates_refuse_nonsense_settings() -> None:
    with pytest.raises(ValueError, match="still_gyro_std"):
        EstimatorConfig(still_gyro_std=0.0)
    with pytest.raises(ValueError, match="still_window_s"):
        EstimatorConfig(still_window_s=-1.0)
