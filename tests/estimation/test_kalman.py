"""The Kalman filter's pure predict/update/reset, with the arithmetic written out."""

import numpy as np
import pytest

from slider_stack.estimation import kalman as K

CFG = K.KalmanConfig()
FEET = np.array([[0.02, -0.18, -0.695], [-0.01, 0.18, -0.695]])


def _state() -> K.KalmanState:
    return K.initialise(FEET, CFG)


def test_initial_state_stands_on_the_floor() -> None:
    s = K.initialise(FEET + np.array([[0, 0, 0.005], [0, 0, -0.005]]), CFG)
    assert s.position[2] == pytest.approx(0.695)
    np.testing.assert_allclose(s.feet[:, 2], [0.005, -0.005])
    s = _state()
    np.testing.assert_allclose(s.feet - s.position, FEET)
    np.testing.assert_allclose(s.cov, s.cov.T)
    assert np.all(np.linalg.eigvalsh(s.cov) > 0)


def test_predict_integrates_the_acceleration() -> None:
    s = _state()
    s = K.KalmanState(s.x + np.r_[np.zeros(3), [0.3, 0.0, -0.1], np.zeros(12)], s.cov)
    dt = 0.01
    force = np.array([0.5, -0.2, 9.81 + 1.0])  # specific force, world: a = f + g = (0.5, -0.2, 1.0)
    out = K.predict(s, force, np.ones(2), dt, CFG)
    a = np.array([0.5, -0.2, 1.0])
    np.testing.assert_allclose(out.position, s.position + s.velocity * dt + 0.5 * a * dt**2)
    np.testing.assert_allclose(out.velocity, s.velocity + a * dt)
    np.testing.assert_allclose(out.feet, s.feet)
    assert np.all(np.diag(out.cov) > np.diag(s.cov))
    assert K.predict(s, force, np.ones(2), 0.0, CFG) is s


def test_a_swing_foot_is_free_and_a_loaded_one_is_not() -> None:
    s = _state()
    out = K.predict(s, np.array([0, 0, 9.81]), np.array([1.0, 0.0]), 0.01, CFG)
    grow = np.diag(out.cov - s.cov)
    assert grow[9] > 100 * grow[6]  # left foot (trust 0) gets the swing noise


def test_stale_imu_predicts_constant_velocity_with_more_noise() -> None:
    s = _state()
    out = K.predict(s, None, np.ones(2), 0.01, CFG)
    np.testing.assert_allclose(out.velocity, s.velocity)
    fresh = K.predict(s, np.array([0, 0, 9.81]), np.ones(2), 0.01, CFG)
    assert out.cov[3, 3] > fresh.cov[3, 3]


def test_consistent_measurements_leave_the_mean() -> None:
    s = _state()
    out = K.update(s, FEET, np.zeros((2, 3)), np.ones(2), CFG)
    np.testing.assert_allclose(out.x, s.x, atol=1e-12)
    assert np.trace(out.cov) < np.trace(s.cov)


def test_velocity_measurement_pulls_the_velocity() -> None:
    s = _state()
    out = K.update(s, FEET, np.tile([0.05, 0.0, 0.0], (2, 1)), np.ones(2), CFG)
    prior, meas = s.cov[3, 3], CFG.foot_velocity_noise**2 / 2  # two feet, each with the full noise
    assert out.velocity[0] == pytest.approx(0.05 * prior / (prior + meas), rel=0.05)


def test_an_untrusted_foot_velocity_counts_for_nothing() -> None:
    s = _state()
    vel = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    out = K.update(s, FEET, vel, np.array([1.0, 0.0]), CFG)
    assert abs(out.velocity[0]) < 1e-4


def test_a_slipping_foot_is_gated_out() -> None:
    s = _state()
    slipping = np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]])  # the left foot says the base moves at 1.5 m/s
    out = K.update(s, FEET, slipping, np.ones(2), CFG)
    assert out.gated == (False, True) and abs(out.velocity[0]) < 1e-3
    ungated = K.update(s, FEET, slipping, np.ones(2), K.KalmanConfig(velocity_gate=1e9))
    assert ungated.velocity[0] > 0.005  # the prior's share of 1.5 m/s through one foot's measurement


def test_tilt_is_found_from_the_accelerometer_and_the_still_feet() -> None:
    # R_est is off by phi_y: the rotated specific force of a robot at rest leans 10 mrad towards +x
    force = np.array([9.81 * 0.01, 0.0, 9.81])
    feet = FEET.copy()
    s = _state()
    total = np.zeros(3)
    for _ in range(600):
        s = K.predict(s, force, np.ones(2), 0.01, CFG, np.eye(3))
        s = K.update(s, feet, np.zeros((2, 3)), np.ones(2), CFG)
        s, phi = K.reset_tilt(s)
        np.testing.assert_allclose(s.tilt, 0.0)
        total += phi
        force = force + np.cross(phi, force)  # what the estimator does: rotate its orientation by phi
        feet = feet + np.cross(phi, feet)
    assert total[1] == pytest.approx(-0.01, abs=1e-3)
    assert abs(force[0]) < 0.01 and abs(s.velocity[0]) < 0.005


def test_skew_is_the_cross_product() -> None:
    v, u = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -4.0])
    np.testing.assert_allclose(K.skew(v) @ u, np.cross(v, u))


def test_legs_missing_skips_the_update() -> None:
    s = _state()
    assert K.update(s, None, None, np.ones(2), CFG) is s
    out = K.update(s, FEET, None, np.ones(2), CFG)  # no gyro: positions only
    np.testing.assert_allclose(out.x, s.x, atol=1e-12)


def test_config_rejects_non_positive_noise() -> None:
    with pytest.raises(ValueError, match="accel_noise"):
        K.KalmanConfig(accel_noise=0.0)
