"""What the estimators see in the harness: joint encoders quantised like the AK replies, a noisy IMU, its filter.

Joints go through each motor's transmission (direct, slide belt, ankle linkage), are quantised as the MIT-protocol
reply encodes them (16-bit position over +-p_max, 12-bit velocity over +-v_max, 12-bit torque over +-t_max, at the
motor), and come back to joint space. The ankle's position goes through the exact linkage IK
(`kinematics.ankle.ankle_ik`) and the quantisation error back through the neutral linkage Jacobian (first order;
swap in `kinematics.transmission` when it lands). The IMU gets white noise and a per-run bias, then runs through an
orientation filter with the interface `OrientationFilter` (default: the report's complementary filter,
`hardware.imu.filter.ComplementaryFilter`), and is rounded to three decimals like the Pico's lines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from slider_stack.hardware.imu.filter import ComplementaryFilter
from slider_stack.kinematics.ankle import ankle_ik, neutral_jacobian
from slider_stack.robot.description import RobotDescription

Array = npt.NDArray[np.float64]


def quantise(value: Array, span: float, bits: int) -> Array:
    """Round value to the uint code of a symmetric range +-span over `bits` bits and decode it (saturating)."""
    levels = (1 << bits) - 1
    code = np.round((np.clip(value, -span, span) + span) / (2.0 * span) * levels)
    return code / levels * 2.0 * span - span


class EncoderModel:
    """Joint q, qd, tau (10,) -> the same as decoded from quantised AK replies (description's joint order)."""

    def __init__(self, desc: RobotDescription) -> None:
        self.desc = desc
        names = desc.joint_names
        self._direct: list[tuple[int, int, float, float, float, float]] = []  # joint, dir, offset, P, V, T
        self._slide: list[tuple[int, float, float, float, float, float]] = []  # joint, dir*r, offset, P, V, T
        self._ankle: dict[str, list] = {}
        for m in desc.motors:
            mm = m.model
            if m.role == "direct":
                self._direct.append((names.index(m.joint), m.direction, m.zero_offset, mm.p_max, mm.v_max, mm.t_max))
            elif m.role == "slide":
                self._slide.append((names.index(m.joint), m.direction * desc.slide_ratio, m.zero_offset, mm.p_max,
                                    mm.v_max, mm.t_max))
            else:
                self._ankle.setdefault(m.side, []).append(m)
        self._jac = neutral_jacobian(desc.ankle)  # rows: motor y-, y+; cols: roll, pitch
        self._jac_inv = np.linalg.inv(self._jac)

    def __call__(self, q: Array, qd: Array, tau: Array) -> tuple[Array, Array, Array]:
        """Quantised copies of q (rad|m), qd (rad/s|m/s), tau (Nm|N)."""
        q, qd, tau = (np.array(a, dtype=float) for a in (q, qd, tau))
        qo, qdo, to = q.copy(), qd.copy(), tau.copy()
        for j, d, off, p, v, t in self._direct:
            qo[j] = d * (quantise(d * q[j] + off, p, 16) - off)
            qdo[j] = d * quantise(d * qd[j], v, 12)
            to[j] = d * quantise(d * tau[j], t, 12)
        for j, k, off, p, v, t in self._slide:  # q = k * theta, force F = tau_motor / |k|
            qo[j] = k * (quantise(q[j] / k + off, p, 16) - off)
            qdo[j] = k * quantise(qd[j] / k, v, 12)
            to[j] = quantise(tau[j] * k, t, 12) / k
        names = self.desc.joint_names
        for side, motors in self._ankle.items():
            jr, jp = names.index(f"{side}_foot_roll"), names.index(f"{side}_foot_pitch")
            motors = sorted(motors, key=lambda m: m.linkage_y_sign)  # rows of the neutral Jacobian: y-, y+
            mm = motors[0].model
            theta = np.array([ankle_ik(self.desc.ankle, q[jr], q[jp], m.linkage_y_sign) for m in motors])
            err = quantise(theta, mm.p_max, 16) - theta
            rp = np.array([q[jr], q[jp]]) + self._jac_inv @ err
            vel = self._jac_inv @ quantise(self._jac @ np.array([qd[jr], qd[jp]]), mm.v_max, 12)
            tq = self._jac.T @ quantise(self._jac_inv.T @ np.array([tau[jr], tau[jp]]), mm.t_max, 12)
            qo[[jr, jp]], qdo[[jr, jp]], to[[jr, jp]] = rp, vel, tq
        return qo, qdo, to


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
