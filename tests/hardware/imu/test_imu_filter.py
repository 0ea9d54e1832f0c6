"""The report's complementary filter on analytic cases."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slider_stack.hardware.imu.filter import (
    IDENTITY,
    PICO_RATE_HZ,
    ComplementaryFilter,
    complementary_filter,
    complementary_step,
    gravity_quat,
    quat_conj,
    quat_mul,
    quat_rotate,
)

DT = 1.0 / PICO_RATE_HZ
G = 9.81


def _quat(euler_xyz: tuple[float, float, float]) -> np.ndarray:
    return np.roll(Rotation.from_euler("xyz", euler_xyz).as_quat(), 1)


def _up_in_body(q: np.ndarray) -> np.ndarray:
    return quat_rotate(quat_conj(q), [0.0, 0.0, 1.0])


def _yaw(q: np.ndarray) -> float:
    return float(Rotation.from_quat(np.roll(q, -1)).as_euler("ZYX")[0])


def test_quaternion_helpers_match_scipy() -> None:
    rng = np.random.default_rng(0)
    a, b = Rotation.random(2, random_state=1)
    qa, qb = np.roll(a.as_quat(), 1), np.roll(b.as_quat(), 1)
    prod = Rotation.from_quat(np.roll(quat_mul(qa, qb), -1))
    assert (prod * (a * b).inv()).magnitude() < 1e-12
    v = rng.normal(size=3)
    np.testing.assert_allclose(quat_rotate(qa, v), a.apply(v), atol=1e-12)


@pytest.mark.parametrize("roll,pitch", [(0.3, -0.2), (-0.5, 0.1), (0.0, 0.6), (1.2, 0.0)])
def test_static_tilt_converges_to_true_tilt(roll: float, pitch: float) -> None:
    q_true = _quat((roll, pitch, 0.0))
    acc = quat_rotate(quat_conj(q_true), [0.0, 0.0, G])  # specific force at rest, in the IMU frame
    n = int(10 * PICO_RATE_HZ)  # 10 s = 20 time constants
    q = complementary_filter(np.zeros((n, 3)), np.tile(acc, (n, 1)), DT)
    err = np.degrees(np.arccos(np.clip(_up_in_body(q[-1]) @ _up_in_body(q_true), -1, 1)))
    assert err < 1e-3
    # and it gets there at the lerp's rate: after one time constant dt/(1-c) about 63 % of the way
    tau = int(round(1.0 / (1.0 - 0.99)))
    first = np.degrees(np.arccos(np.clip(_up_in_body(q[tau]) @ _up_in_body(q_true), -1, 1)))
    total = np.degrees(np.arccos(np.clip(_up_in_body(IDENTITY) @ _up_in_body(q_true), -1, 1)))
    assert 0.25 * total < first < 0.5 * total


@pytest.mark.parametrize("axis", [(0, 0, 1), (1, 0, 0), (0.6, -0.8, 0.0)])
def test_constant_rotation_is_integrated(axis: tuple[float, float, float]) -> None:
    rate = 0.8  # rad/s
    omega = rate * np.asarray(axis, dtype=float)
    n = int(PICO_RATE_HZ)  # 1 s
    # gain 1: pure prediction (the gyro path alone), acc irrelevant
    q = complementary_filter(np.tile(omega, (n, 1)), np.tile([0, 0, G], (n, 1)), DT, gain=1.0)
    expected = Rotation.from_rotvec(omega * n * DT)
    got = Rotation.from_quat(np.roll(q[-1], -1))
    assert np.degrees((got * expected.inv()).magnitude()) < 0.05


def test_body_rate_is_rotated_to_world_frame() -> None:
    # tilted 90 deg about x: a body z rotation is a world -y rotation; gain 1 integrates it exactly
    q0 = _quat((np.pi / 2, 0, 0))
    n = 100
    q = complementary_filter(np.tile([0, 0, 0.5], (n, 1)), np.tile([0, 0, G], (n, 1)), DT, gain=1.0, q0=q0)
    expected = Rotation.from_quat(np.roll(q0, -1)) * Rotation.from_rotvec([0, 0, 0.5 * n * DT])
    assert (Rotation.from_quat(np.roll(q[-1], -1)) * expected.inv()).magnitude() < 1e-3


def test_yaw_decays_to_zero() -> None:
    q0 = _quat((0.2, -0.1, 1.0))  # 1 rad of heading, no yaw reference anywhere
    acc = quat_rotate(quat_conj(q0), [0, 0, G])
    n = int(5 * PICO_RATE_HZ)
    q = complementary_filter(np.zeros((n, 3)), np.tile(acc, (n, 1)), DT, q0=q0)
    g, _ = gravity_quat(acc)  # the zero-heading orientation with this tilt (no z component)
    # what is left is a pure heading: the rotation from g to q is about world z and shrinks every second
    off = [Rotation.from_quat(np.roll(quat_mul(x, quat_conj(g)), -1)) for x in q[:: int(PICO_RATE_HZ)]]
    angles = np.array([r.magnitude() for r in off])
    np.testing.assert_allclose([abs(r.as_rotvec()[2]) for r in off], angles, atol=1e-6)
    assert angles[0] > 0.9
    assert np.all(np.diff(angles) < 0)
    assert angles[-1] < 1e-3
    # geometric decay by c per sample: c^208 = 0.124 per second
    assert angles[2] / angles[1] == pytest.approx(0.99**PICO_RATE_HZ, rel=0.05)
    assert abs(_yaw(q[-1])) < 0.02  # the tilt's own ZYX yaw is small but not exactly zero
    np.testing.assert_allclose(_up_in_body(q[-1]), acc / G, atol=1e-6)  # tilt unaffected by the heading


def test_gravity_quat_is_shortest_arc_to_up() -> None:
    acc = np.array([1.0, -2.0, 9.0])
    g, ok = gravity_quat(acc)
    assert ok and g[3] == 0.0  # no yaw component
    np.testing.assert_allclose(quat_rotate(g, acc / np.linalg.norm(acc)), [0, 0, 1], atol=1e-12)


def test_degenerate_acceleration_keeps_prediction() -> None:
    for acc in ([0.0, 0.0, 0.0], [0.0, 0.0, -G]):  # free fall; exactly upside down
        q = complementary_step(IDENTITY, [0.1, 0.0, 0.0], acc, DT)
        assert np.all(np.isfinite(q))
        np.testing.assert_allclose(q, complementary_step(IDENTITY, [0.1, 0, 0], acc, DT, gain=1.0))


def test_batch_streams_match_single_stream() -> None:
    rng = np.random.default_rng(3)
    gyro = rng.normal(scale=0.5, size=(50, 4, 3))
    acc = rng.normal(scale=1.0, size=(50, 4, 3)) + [0, 0, G]
    qb = complementary_filter(gyro, acc, DT)
    f = ComplementaryFilter()
    for k in range(50):
        f.update(gyro[k, 2], acc[k, 2], DT)
    np.testing.assert_allclose(qb[-1, 2], f.q, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(qb, axis=-1), 1.0, atol=1e-12)


def test_bad_arguments_raise_with_the_fix() -> None:
    with pytest.raises(ValueError, match="gain"):
        ComplementaryFilter(gain=1.5)
    with pytest.raises(ValueError, match="dt"):
        complementary_filter(np.zeros((3, 3)), np.zeros((3, 3)), 0.0)
    with pytest.raises(ValueError, match=r"\(T, \.\.\., 3\)"):
        complementary_filter(np.zeros((3, 3)), np.zeros((3, 2)), DT)


def test_float_path_matches_vectorised_step() -> None:
    rng = np.random.default_rng(7)
    f = ComplementaryFilter()
    q = IDENTITY
    for acc in [*rng.normal(size=(200, 3)) * 3 + [0, 0, G], [0, 0, 0], [0, 0, -G], [0, 0, -G]]:
        gyro = rng.normal(size=3)
        q = complementary_step(q, gyro, acc, DT)
        np.testing.assert_allclose(f.update(gyro, acc, DT), q, atol=1e-12)
    f.reset()
    np.testing.assert_array_equal(f.q, IDENTITY)
