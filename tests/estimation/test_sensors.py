"""The harness's sensor models: AK-reply quantisation through the transmission, the IMU line."""

import numpy as np
import pytest

from slider_stack.estimation.sensors import HARNESS_IMU, EncoderModel, ImuModel
from slider_stack.hardware.imu.noise import ImuNoise
from slider_stack.hardware.can.protocol import lsb
from slider_stack.robot.description import default

DESC = default()


def test_encoders_quantise_within_one_reply_step() -> None:
    enc = EncoderModel(DESC)
    rng = np.random.default_rng(0)
    q = np.array(DESC.nominal_pose) + rng.uniform(-0.05, 0.05, 10)
    qd = rng.normal(0, 0.2, 10) * np.array([1, 1, 0.3, 1, 1] * 2)  # inside every range (slide: 0.36 m/s)
    tau = rng.normal(0, 5, 10)
    qq, qdq, tq = enc(q, qd, tau)
    names = DESC.joint_names
    for m in DESC.motors:
        if m.role == "direct":
            j = names.index(m.joint)
            p_step = lsb(-m.model.p_max, m.model.p_max, 16)
            assert -p_step - 1e-12 <= qq[j] - q[j] <= 1e-12  # truncation: never above, at most one step below
            assert abs(qdq[j] - qd[j]) <= lsb(-m.model.v_max, m.model.v_max, 12) + 1e-12
        if m.role == "slide":
            j = names.index(m.joint)
            assert abs(qq[j] - q[j]) <= DESC.slide_ratio * lsb(-m.model.p_max, m.model.p_max, 16) + 1e-12
    assert not np.array_equal(qq, q) and np.abs(qq - q).max() < 1e-3
    assert np.abs(qdq - qd).max() < 0.02 and np.abs(tq - tau).max() < 1.0


def test_encoders_saturate_at_the_protocol_range() -> None:
    enc = EncoderModel(DESC)
    qd = np.zeros(10)
    qd[0] = 10.0  # hip roll AK80-80 reports at most +-2.93 rad/s
    _, out, _ = enc(np.array(DESC.nominal_pose), qd, np.zeros(10))
    assert out[0] == pytest.approx(DESC.motor("right_roll").model.v_max, abs=1e-9)


def test_imu_line_is_rounded_and_filtered() -> None:
    imu = ImuModel(ImuNoise(0.0, 0.0, 0.0, 0.0, 0.0), np.random.default_rng(0))
    for _ in range(400):  # level and still: the report's filter stays at the identity
        quat, _, acc = imu.sample(np.zeros(3), np.array([0.0, 0.0, 9.81]), 1 / 208)
    np.testing.assert_allclose(quat, [1, 0, 0, 0])
    np.testing.assert_allclose(acc, [0, 0, 9.81])
    tilted = np.array([0.0, 9.81 * np.sin(0.1), 9.81 * np.cos(0.1)])  # rolled +0.1 rad about x
    for _ in range(1000):
        quat, _, acc = imu.sample(np.zeros(3), tilted, 1 / 208)
    assert 2 * np.arcsin(quat[1]) == pytest.approx(0.1, abs=2e-3)
    assert all(abs(v * 1000 - round(v * 1000)) < 1e-6 for v in (*quat, *acc))  # three decimals


def test_imu_bias_is_drawn_per_run() -> None:
    a = ImuModel(HARNESS_IMU, np.random.default_rng(1))
    b = ImuModel(HARNESS_IMU, np.random.default_rng(2))
    assert not np.allclose(a.gyro_bias, b.gyro_bias)


def test_imu_bias_is_the_noise_models_and_walks_only_when_asked() -> None:
    still = ImuModel(HARNESS_IMU, np.random.default_rng(3))
    assert np.all(np.abs(still.gyro_bias) <= HARNESS_IMU.gyro_bias_max)  # the model's uniform bound
    first = still.gyro_bias.copy()
    for _ in range(100):
        still.sample(np.zeros(3), np.array([0.0, 0.0, 9.81]), 1 / 208)
    np.testing.assert_array_equal(still.gyro_bias, first)  # no walk in the harness's calibrated part
    walking = ImuModel(ImuNoise(gyro_bias_walk=0.01), np.random.default_rng(3))
    start = walking.gyro_bias.copy()
    for _ in range(100):
        walking.sample(np.zeros(3), np.array([0.0, 0.0, 9.81]), 1 / 208)
    assert 0 < np.abs(walking.gyro_bias - start).max() < 0.05  # std 0.01 * sqrt(0.48 s) = 0.007 per axis
