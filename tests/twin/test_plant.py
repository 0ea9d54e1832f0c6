"""The twin's plant: motors drive the joints through the transmission; the harness; the IMU; randomisation."""

from __future__ import annotations

import can
import numpy as np
import pytest

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.imu.protocol import LineDecoder
from slider_stack.kinematics.transmission import Transmission
from slider_stack.twin.plant import TwinConfig, TwinPlant


def command_nominal(plant: TwinPlant, scale: float = 1.0) -> None:
    """Enable every emulated motor and send it the nominal pose with the robot's gains, as frames."""
    desc = plant.desc
    theta = Transmission.from_description(desc).joint_to_motor(np.array(desc.nominal_pose)).pos
    for m, mot, th in zip(desc.motors, plant.motors, theta):
        bank = plant.banks[m.bus]
        bank.handle(can.Message(arbitration_id=m.can_id, data=P.ENABLE, is_extended_id=False))
        frame = P.encode_command(P.Command(float(th), 0.0, m.kp * scale, m.kd * scale, 0.0), mot.ranges)
        bank.handle(can.Message(arbitration_id=m.can_id, data=frame, is_extended_id=False))


def test_position_actuators_are_off_and_limp_motors_give_no_torque() -> None:
    plant = TwinPlant()
    assert np.all(plant.model.actuator_gainprm[plant.idx.actuator, 0] == 0)
    plant.step(now=0.0)
    assert np.all(plant.motor_torques() == 0) and np.all(plant.data.qfrc_applied[plant.idx.dof] == 0)


def test_applied_joint_force_is_the_transmission_of_the_motor_torques() -> None:
    plant = TwinPlant()
    command_nominal(plant)
    for _ in range(20):
        plant.step(now=0.0)
    q, qd = plant.joint_state()
    q_prev = plant.data.qpos[plant.idx.qpos]  # the torque was applied at the state before the last step
    tau = plant.motor_torques()
    assert np.any(np.abs(tau) > 1e-3)
    jac = plant._jac  # the plant's J at the current state; check it against the transmission's own Jacobian
    np.testing.assert_allclose(jac, Transmission.from_description(plant.desc).joint_jacobian(q_prev), atol=1e-9)
    # shafts follow the joints through the inverse transmission
    theta = Transmission.from_description(plant.desc).joint_to_motor(q, qd, check_motor_limits=False)
    np.testing.assert_allclose([m.position() for m in plant.motors], theta.pos, atol=1e-9)
    np.testing.assert_allclose([m.velocity() for m in plant.motors], theta.vel, atol=1e-9)


def test_stands_on_the_motors_after_the_harness_lets_go() -> None:
    plant = TwinPlant(config=TwinConfig(release_after_s=0.2))
    command_nominal(plant)
    for _ in range(int(2.5 / plant.dt)):
        plant.step(now=0.0)
    assert not plant.harnessed and plant.stats.released_at == pytest.approx(0.2, abs=0.01)
    assert plant.falls == 0 and plant.data.qpos[2] > 0.6
    assert abs(plant.data.qpos[0]) < 0.05


def test_without_gains_the_harness_holds_and_weak_gains_fall() -> None:
    plant = TwinPlant(config=TwinConfig(release_after_s=0.1))
    for _ in range(200):
        plant.step(now=0.0)
    assert plant.harnessed  # motors never enabled: the gantry keeps it up
    plant.release()
    command_nominal(plant, scale=0.02)
    for _ in range(int(2.0 / plant.dt)):
        plant.step(now=0.0)
    assert plant.falls == 1 and plant.stats.fell_at > 0


def test_imu_lines_at_the_pico_rate_parse_and_show_gravity() -> None:
    plant = TwinPlant(config=TwinConfig(imu_noise=False))
    lines = [line for _ in range(500) if (line := plant.step(now=0.0)) is not None]
    assert abs(len(lines) - 1.0 * plant.config.imu_rate_hz) <= 2  # 1 s of physics
    dec = LineDecoder(synced=True)
    samples = dec.feed(b"".join(lines))
    assert len(samples) == len(lines) and dec.stats.rejected == 0
    acc = np.mean([s.acc for s in samples], axis=0)
    assert acc[2] == pytest.approx(9.81, abs=0.1)


def _walking_imu(average: bool) -> tuple[list, list]:
    """A released, falling plant (the sensors move): its Pico samples and every physics step's true sensors."""
    plant = TwinPlant(config=TwinConfig(imu_noise=False, imu_average=average))
    plant.release()
    adr = {n: plant._sensor(n) for n in ("imu_gyro", "imu_acc")}
    steps, samples, dec = [], [], LineDecoder(synced=True)
    for _ in range(150):
        line = plant.step(now=0.0)
        steps.append(np.concatenate([plant.data.sensordata[adr["imu_gyro"]], plant.data.sensordata[adr["imu_acc"]]]))
        if line is not None:
            samples.append((len(steps), dec.feed(line)[0]))
    return steps, samples


def test_imu_samples_average_the_physics_steps_of_their_period() -> None:
    """The LSM6DSOX band-limits its samples: each line carries the mean of the steps since the last one (three
    decimals), not the instantaneous sensor, unless asked for."""
    steps, samples = _walking_imu(True)
    for (end, s), (prev, _) in zip(samples[1:], samples[:-1]):
        mean = np.mean(steps[prev:end], axis=0)
        assert np.allclose(s.gyro, mean[:3], atol=1e-3) and np.allclose(s.acc, mean[3:], atol=1e-3)
    steps, samples = _walking_imu(False)
    for end, s in samples:
        assert np.allclose(s.acc, steps[end - 1][3:], atol=1e-3)
    spread = np.ptp([s.acc[2] for _, s in samples])
    assert spread > 0.01  # the torso did move: the two checks above compared changing signals


def test_randomised_physics_is_reproducible_and_differs_by_seed() -> None:
    a, b, c = (TwinPlant(config=TwinConfig(randomise=True, seed=s)) for s in (1, 1, 2))
    np.testing.assert_array_equal(a.physics.body_mass, b.physics.body_mass)
    assert a.physics.friction != c.physics.friction and a.physics.slide_ratio != c.physics.slide_ratio
    nominal = TwinPlant()
    assert np.all(nominal.physics.strength == 1.0) and nominal.physics.slide_ratio == nominal.desc.slide_ratio
