"""What the estimators see in the harness: joint encoders quantised like the AK replies, a noisy IMU, its filter.

Joints go through the transmission to the motors, are quantised as the MIT-protocol reply encodes them and come
back (`EncoderModel`). The IMU gets the one IMU noise model's errors (`hardware.imu.noise`: white noise, a per-run
bias, the gyro bias's random walk), runs through an orientation filter with the interface `OrientationFilter`
(default: the report's complementary filter, `hardware.imu.filter`), and is rounded to three decimals like the
Pico's serial lines.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import numpy.typing as npt

from slider_stack.hardware.can.protocol import float_to_uint, uint_to_float
from slider_stack.hardware.imu.filter import ComplementaryFilter
from slider_stack.hardware.imu.noise import ImuNoise, draw_bias
from slider_stack.kinematics.transmission import Transmission
from slider_stack.robot.description import RobotDescription

Array = npt.NDArray[np.float64]


class EncoderModel:
    """Joint q, qd, tau (10,) -> the same as decoded from the AK replies, description's joint order.

    Joint -> motor through `kinematics.transmission.Transmission`, each motor's reply fields quantised by the CAN
    codec (`hardware.can.protocol`: 16-bit position over +-p_max, 12-bit velocity over +-v_max, 12-bit torque
    over +-t_max, truncating like the motors' firmware, saturating at the range), and back to joint space
    (ankle through the linkage's Newton FK, warm-started at the true pose).
    """

    def __init__(self, desc: RobotDescription) -> None:
        self.transmission = Transmission.from_description(desc)
        models = [m.model for m in desc.motors]
        self._p = np.array([mm.p_max for mm in models])
        self._v = np.array([mm.v_max for mm in models])
        self._t = np.array([mm.t_max for mm in models])

    def __call__(self, q: Array, qd: Array, tau: Array) -> tuple[Array, Array, Array]:
        """Quantised copies of q (rad|m), qd (rad/s|m/s), tau (Nm|N)."""
        motor = self.transmission.joint_to_motor(q, qd, tau, check_motor_limits=False)
        p, v, t = self._p, self._v, self._t
        pos = uint_to_float(float_to_uint(motor.pos, -p, p, 16), -p, p, 16)
        vel = uint_to_float(float_to_uint(motor.vel, -v, v, 12), -v, v, 12)
        trq = uint_to_float(float_to_uint(motor.tau, -t, t, 12), -t, t, 12)
        joint = self.transmission.motor_to_joint(pos, vel, trq, guess=q)
        return np.asarray(joint.pos), np.asarray(joint.vel), np.asarray(joint.tau)


class OrientationFilter(Protocol):
    """The IMU's orientation filter: `update(gyro (3,) rad/s, acc (3,) m/s^2, dt s) -> quat (4,) w x y z`."""

    def update(self, gyro: Array, acc: Array, dt: float) -> Array:
        """Advance the filter by dt with one gyro/accelerometer sample; the orientation estimate, base to world."""


# The scripted-gait harness's IMU: a calibrated part (the gyro bias a residual after the start-up calibration,
# uniform with a 0.002 rad/s std; no bias walk over a 10 s walk), white noise above the sensor's for vibration.
HARNESS_IMU = ImuNoise(gyro_noise=0.005, acc_noise=0.05, gyro_bias_max=0.002 * math.sqrt(3.0), gyro_bias_walk=0.0,
                       acc_bias=0.05)


class ImuModel:
    """Noisy gyro and accelerometer (`hardware.imu.noise.ImuNoise`) into an orientation filter; outputs rounded
    like the serial lines (``decimals``: the Pico prints three, report section 3.1)."""

    def __init__(self, noise: ImuNoise, rng: np.random.Generator, orientation: OrientationFilter | None = None,
                 decimals: int = 3) -> None:
        self.noise = noise
        self.rng = rng
        self.decimals = decimals
        self.filter = orientation or ComplementaryFilter()
        bias = draw_bias(noise, rng)
        self.gyro_bias, self.acc_bias = bias.gyro, bias.acc

    def sample(self, gyro: Array, acc: Array, dt: float) -> tuple[Array, Array, Array]:
        """(quat, gyro, acc) as the line would carry them, from the true body rates and specific force; the gyro
        bias walks by ``gyro_bias_walk`` over dt (s) first (the order of `hardware.imu.noise.measure`)."""
        n = self.noise
        if n.gyro_bias_walk > 0:
            self.gyro_bias = self.gyro_bias + self.rng.normal(0.0, n.gyro_bias_walk * math.sqrt(dt), 3)
        g = gyro + self.gyro_bias + self.rng.normal(0.0, n.gyro_noise, 3)
        a = acc + self.acc_bias + self.rng.normal(0.0, n.acc_noise, 3)
        q = self.filter.update(g, a, dt)
        d = self.decimals
        return np.round(q, d), np.round(g, d), np.round(a, d)
