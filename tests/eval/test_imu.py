"""The IMU evaluation: the simulated data is self-consistent, errors are measured right, VQF halves the error."""

import numpy as np
import pytest

from slider_stack.eval import imu as E
from slider_stack.hardware.imu.filter import complementary_filter, quat_conj, quat_mul, quat_rotate


@pytest.fixture(scope="module")
def records() -> list[E.ImuRecord]:
    return E.simulate(seconds=6.0, settle_s=10.0)


def _R_apply(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return quat_rotate(q, v)


def test_simulated_signals_are_consistent(records: list[E.ImuRecord]) -> None:
    assert [r.name for r in records] == ["stand", "push", "walk"]
    for rec in records:
        assert rec.gyro.shape == rec.acc.shape == (len(rec.quat), 3)
        assert rec.dt == pytest.approx(1 / 208)
        # the gyro integrates to the true orientation (pure prediction from the true start)
        q = complementary_filter(rec.gyro[1:], rec.acc[1:], rec.dt, gain=1.0, q0=rec.quat[0])
        err = np.degrees(E.tilt_errors(q, rec.quat[1:])[0])
        assert err.max() < 0.2, rec.name
        # specific force in the world, averaged, is gravity (the torso does not fly off)
        a_world = _R_apply(rec.quat, rec.acc)
        np.testing.assert_allclose(a_world[rec.scored].mean(axis=0), [0, 0, 9.81], atol=0.15)
    walk = records[2]
    tilt = np.degrees(np.arccos(quat_rotate(quat_conj(walk.quat), [0, 0, 1])[:, 2]))
    assert tilt[walk.scored].max() > 4.0  # the walk really tilts the torso
    push = records[1]
    assert np.abs(push.gyro[push.scored]).max() > 3 * np.abs(records[0].gyro[records[0].scored]).max()


def test_tilt_errors_ignore_heading_and_split_roll_pitch() -> None:
    q_true = np.array([[1.0, 0, 0, 0]] * 2)
    yaw = np.array([np.cos(0.5), 0, 0, np.sin(0.5)])
    roll = np.array([np.cos(np.radians(1)), np.sin(np.radians(1)), 0, 0])  # 2 deg about x
    tilt, r, p = E.tilt_errors(np.stack([yaw, quat_mul(yaw, roll)]), q_true)
    np.testing.assert_allclose(np.degrees(tilt), [0, 2], atol=1e-9)
    np.testing.assert_allclose(np.degrees(r), [0, 2], atol=1e-9)
    np.testing.assert_allclose(p, [0, 0], atol=1e-9)


def test_noise_model_and_protocol_path(records: list[E.ImuRecord]) -> None:
    rec = records[0]
    noise = E.ImuNoise(gyro_bias_walk=0.0)
    rng = np.random.default_rng(0)
    bias = E.draw_bias(noise, rng)
    assert np.all(np.abs(bias.gyro) <= noise.gyro_bias_max)
    gyro, acc = E.add_noise(rec, noise, bias, rng)
    np.testing.assert_allclose((gyro - rec.gyro).mean(axis=0), bias.gyro, atol=3 * noise.gyro_noise / 50)
    assert (acc - rec.acc).std(axis=0) == pytest.approx([noise.acc_noise] * 3, rel=0.1)
    q, g, a = E.pico_to_host(gyro, acc)
    np.testing.assert_allclose(g, np.round(gyro, 3), atol=1e-12)  # three decimals on the wire
    np.testing.assert_allclose(a, np.round(acc, 3), atol=1e-12)
    with pytest.raises(ValueError, match="gyro_noise"):
        E.ImuNoise(gyro_noise=-1)
    with pytest.raises(ValueError, match="unknown scenarios"):
        E.simulate(scenarios=("dance",))


def test_noise_free_complementary_tracks_standing(records: list[E.ImuRecord]) -> None:
    rec = records[0]
    q = complementary_filter(rec.gyro, rec.acc, rec.dt)
    tilt = np.degrees(E.tilt_errors(q[rec.scored], rec.quat[rec.scored])[0])
    assert tilt.max() < 0.05


def test_better_filter_halves_the_complementary_tilt_error(records: list[E.ImuRecord]) -> None:
    for seed in (0, 1):
        scores = E.evaluate(records, E.ImuNoise(), seed=seed)
        comp, vqf = scores["complementary"], scores["vqf"]
        assert vqf.tilt_rms_deg <= 0.5 * comp.tilt_rms_deg, (seed, comp, vqf)
        assert set(comp.per_scenario_tilt_rms_deg) == {"stand", "push", "walk"}
        # without bias estimation VQF is no better: the bias handling is what wins
        assert scores["vqf_basic"].tilt_rms_deg > vqf.tilt_rms_deg
