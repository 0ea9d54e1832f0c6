"""VQF host-side: online equals batch, gyro bias is estimated, the report's filter keeps a bias-sized error."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slider_stack.hardware.imu.better import BASIC, VqfConfig, VqfStream, vqf_filter
from slider_stack.hardware.imu.filter import PICO_RATE_HZ, complementary_filter, quat_conj, quat_rotate

DT = 1 / PICO_RATE_HZ


def _static(seconds: float, bias: np.ndarray, euler: tuple[float, float, float]) -> tuple[np.ndarray, ...]:
    n = int(seconds * PICO_RATE_HZ)
    q_true = np.roll(Rotation.from_euler("xyz", euler).as_quat(), 1)
    acc = quat_rotate(quat_conj(q_true), [0, 0, 9.81])
    rng = np.random.default_rng(0)
    return (np.tile(bias, (n, 1)) + rng.normal(0, 0.002, (n, 3)), np.tile(acc, (n, 1)) + rng.normal(0, 0.03, (n, 3)),
            q_true)


def _tilt_deg(q: np.ndarray, q_true: np.ndarray) -> float:
    up = quat_rotate(quat_conj(q), [0, 0, 1])
    return float(np.degrees(np.arccos(np.clip(up @ quat_rotate(quat_conj(q_true), [0, 0, 1]), -1, 1))))


def test_online_matches_batch() -> None:
    gyro, acc, _ = _static(3, np.array([0.01, 0, 0]), (0.1, 0.2, 0))
    q_batch, bias_batch = vqf_filter(gyro, acc, DT)
    s = VqfStream(DT)
    for g, a in zip(gyro, acc):
        q = s.update(g, a)
    np.testing.assert_allclose(q, q_batch[-1], atol=1e-9)
    np.testing.assert_allclose(s.bias, bias_batch[-1], atol=1e-9)


def test_gyro_bias_is_estimated_at_rest() -> None:
    bias = np.radians([0.8, -0.6, 0.9])  # LSM6DSOX zero-rate level: about +-1 deg/s
    gyro, acc, q_true = _static(30, bias, (0.15, -0.1, 0))
    q, b = vqf_filter(gyro, acc, DT)
    np.testing.assert_allclose(b[-1], bias, atol=2e-3)
    assert _tilt_deg(q[-1], q_true) < 0.1
    s = VqfStream(DT)
    for g, a in zip(gyro, acc):
        s.update(g, a)
    assert s.resting
    # the report's filter has no bias estimate: a steady tilt error of about |b_xy| * dt c / (1 - c)
    qc = complementary_filter(gyro, acc, DT)
    expected = np.degrees(np.linalg.norm(bias[:2]) * DT * 0.99 / 0.01)
    assert _tilt_deg(qc[-1], q_true) == pytest.approx(expected, rel=0.15)
    # and VQF without bias estimation drifts further (its accelerometer time constant is longer)
    qb, _ = vqf_filter(gyro, acc, DT, BASIC)
    assert _tilt_deg(qb[-1], q_true) > 2 * _tilt_deg(q[-1], q_true)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="tau_acc"):
        VqfConfig(tau_acc=0)
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        vqf_filter(np.zeros((4, 3)), np.zeros((4, 2)), DT)
    with pytest.raises(ValueError, match="dt"):
        VqfStream(0.0)
    with pytest.raises(ValueError, match="finite"):
        VqfStream().update([np.nan, 0, 0], [0, 0, 9.81])
