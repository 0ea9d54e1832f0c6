"""What the estimators see in the harness: joint encoders quantised like the AK replies, a noisy IMU, its filter.

Joints go through the transmission to the motors, are quantised as the MIT-protocol reply encodes them and come
back (`EncoderModel`). The IMU gets white noise and a per-run bias, runs through an orientation filter with the
interface `OrientationFilter` (default: the report's complementary filter, `hardware.imu.filter`), and is
rounded to three decimals like the Pico's serial lines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from slider_stack.hardware.can.protocol import float_to_uint, uint_to_float
from slider_stack.hardware.imu.filter import ComplementaryFilter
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


@dataclass(frozen=True)
class ImuNoise:
    """IMU noise per sample (white std) and per-run bias std: gyro rad/s, accelerometer m/s^2; line rounding."""

    gyro_std: float = 0.005
    gyro_bias_std: float = 0.002  # residual after the start-up calibration
    acc_std: float = 0.05
    acc_bias_std: float = 0.05
    decimals: int = 3  # the Pico prints three decimals (report, section 3.1)


class ImuModel:
    """Noisy gyro and accelerometer into an orientation filter; outputs rounded like the serial lines."""

    def __init__(self, noise: ImuNoise, rng: np.random.Generator, orientation: OrientationFilter | None = None) -> None:
        self.noise = noise
        self.rng = rng
        self.filter = orientation or ComplementaryFilter()
        self.gyro_bias = rng.normal(0.0, noise.gyro_bias_std, 3)
        self.acc_bias = rng.normal(0.0, noise.acc_bias_std, 3)

    def sample(self, gyro: Array, acc: Array, dt: float) -> tuple[Array, Array, Array]:
        """(quat, gyro, acc) as the line would carry them, from the true body rates and specific force."""
        n = self.noise
        g = gyro + self.gyro_bias + self.rng.normal(0.0, n.gyro_std, 3)
        a = acc + self.acc_bias + self.rng.normal(0.0, n.acc_std, 3)
        q = self.filter.update(g, a, dt)
        return np.round(q, n.decimals), np.round(g, n.decimals), np.round(a, n.decimals)
