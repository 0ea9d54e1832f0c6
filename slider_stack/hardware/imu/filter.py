"""The report's quaternion complementary filter (section 3.1), as pure functions over samples.

The same code runs on the emulated Pico (twin), in the evaluation, and host-side when raw samples stream in; the
per-sample step is cfstep.py, the one source shared with the Pico firmware (firmware/pico_imu).

Convention (read this before using the output)
    Quaternions are Hamilton, scalar first ``[w, x, y, z]``. The filter's state and output ``q`` is the
    orientation of the IMU frame A in the world frame W: ``v_W = q v_A q*`` -- the same convention as MuJoCo's
    ``framequat`` and ROS ``sensor_msgs/Imu.orientation``. Gyro in rad/s, accelerometer in m/s^2 as specific force
    (reads +9.81 on z when level and still), both in frame A.

    The report's equations are written for the heading ``q_W = q*`` (world -> IMU, ``v_A = q_W v_W q_W*``):
    with it, ``w_W = q_W^-1 w_A q_W`` (report) is ``q w_A q*`` here, and its gravity quaternion, the shortest arc
    moving up = (0, 0, 1) onto a_A, ``[|up||a| + up.a, up x a]``, is the tilt part of q_W, so its conjugate is
    the correction target for q. The report's derivative ``q_dot = 0.5 w_W q`` is the derivative of this q
    (orientation of A in W); for q_W it would be ``-0.5 q_W w_W`` (sign and order differ), so taken literally the
    gyro and gravity pull the estimate apart (on the simulated walk: 6.3 deg tilt RMS against 2.1 deg, noise
    free). This module therefore keeps q (not q_W) as the state, which makes all the report's lines hold at once.

Steps per sample (report, section 3.1):
    1. ``w_W = q w_A q*``                          angular velocity in the world frame
    2. ``q_dot = 0.5 [0, w_W] q``                   quaternion derivative
    3. ``g = normalise([|a| + a_z, a x up])``        shortest arc a_A -> up (conjugate of the report's up -> a_A)
    4. ``q' = q + q_dot dt``                        predict by integration
    5. ``q'' = c q' + (1 - c) g`` with c = 0.99     correct by lerp
    6. ``q = q'' / |q''|``                          normalise

Yaw converges to zero: g has no z component (gravity carries no yaw), so every lerp pulls the heading toward
zero with time constant dt / (1 - c) (0.48 s at 208 Hz). Two guards the report does not mention, needed so that
no input produces NaN: g is flipped onto q's hemisphere before the lerp (q and -q are the same rotation), and the
correction is skipped when the accelerometer carries no direction (free fall, or exactly upside down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slider_stack.hardware.imu import cfstep
from slider_stack.kinematics.quaternion import (  # noqa: F401 - re-exported: the filter's callers use them
    IDENTITY,
    Quat,
    Vec3,
    quat_conj,
    quat_mul,
    quat_normalize,
    quat_rotate,
)


REPORT_GAIN = cfstep.GAIN  # the report's filter constant c, 0.99
PICO_RATE_HZ = 208.0  # LSM6DSOX output data rate the report chose (slowest above 100 Hz)
_MIN_ACC = cfstep.MIN_ACC  # m/s^2 below which the accelerometer gives no direction


def gravity_quat(acc: Vec3) -> tuple[Quat, np.ndarray]:
    """Tilt of A in W from the accelerometer: shortest arc a_A -> up (..., 4), and where it is defined (...)."""
    a = np.asarray(acc, dtype=float)
    norm = np.linalg.norm(a, axis=-1)
    # [|a||up| + a.up, a x up] with up = (0, 0, 1): a x up = (a_y, -a_x, 0)
    g = np.stack((norm + a[..., 2], a[..., 1], -a[..., 0], np.zeros_like(norm)), axis=-1)
    g_norm = np.linalg.norm(g, axis=-1)
    ok = (norm > _MIN_ACC) & (g_norm > 1e-9 * np.maximum(norm, 1.0))
    safe = np.where(ok[..., None], g / np.where(ok, g_norm, 1.0)[..., None], IDENTITY)
    return safe, ok


def complementary_step(q: Quat, gyro: Vec3, acc: Vec3, dt: float | np.ndarray, gain: float = REPORT_GAIN) -> Quat:
    """One update of the report's filter: q (..., 4), gyro rad/s (..., 3), acc m/s^2 (..., 3), dt s -> q (..., 4)."""
    q = np.asarray(q, dtype=float)
    w_world = quat_rotate(q, gyro)
    w_quat = np.concatenate((np.zeros(w_world.shape[:-1] + (1,)), w_world), axis=-1)
    q_dot = 0.5 * quat_mul(w_quat, q)
    dt = np.asarray(dt, dtype=float)
    q_pred = q + q_dot * dt[..., None]
    g, ok = gravity_quat(acc)
    g = np.where((np.sum(g * q_pred, axis=-1) < 0.0)[..., None], -g, g)
    q_corr = np.where(ok[..., None], gain * q_pred + (1.0 - gain) * g, q_pred)
    return quat_normalize(q_corr)


def complementary_filter(
    gyro: Vec3,
    acc: Vec3,
    dt: float | np.ndarray,
    gain: float = REPORT_GAIN,
    q0: Quat | None = None,
) -> Quat:
    """Run the filter over a series: gyro, acc (T, ..., 3), dt s scalar or (T,) -> q after each sample (T, ..., 4).

    The trailing ``...`` axes are independent streams (a batch of simulated robots), updated together.
    """
    gyro = np.asarray(gyro, dtype=float)
    acc = np.asarray(acc, dtype=float)
    if gyro.shape != acc.shape or gyro.shape[-1:] != (3,) or gyro.ndim < 2:
        raise ValueError(f"gyro and acc must both be (T, ..., 3); got {gyro.shape} and {acc.shape}")
    check_gain(gain)
    dts = np.broadcast_to(np.asarray(dt, dtype=float), gyro.shape[:1])
    if not np.all(dts > 0):
        raise ValueError("dt must be > 0 s for every sample (pass the sample period, e.g. 1/208)")
    q = np.broadcast_to(IDENTITY if q0 is None else quat_normalize(q0), gyro.shape[1:-1] + (4,)).copy()
    out = np.empty(gyro.shape[:-1] + (4,))
    for k in range(gyro.shape[0]):
        q = complementary_step(q, gyro[k], acc[k], dts[k], gain)
        out[k] = q
    return out


def check_gain(gain: float) -> None:
    """Raise ValueError unless 0 <= gain <= 1 (the lerp weight of the prediction)."""
    if not 0.0 <= float(gain) <= 1.0:
        raise ValueError(f"complementary gain c must be in [0, 1] (the report uses {REPORT_GAIN}); got {gain}")


@dataclass
class ComplementaryFilter:
    """Stateful shell over complementary_step for one IMU stream (what the Pico runs)."""

    gain: float = REPORT_GAIN
    q: Quat = None  # type: ignore[assignment]  # set to the identity in __post_init__

    def __post_init__(self) -> None:
        check_gain(self.gain)
        self.q = IDENTITY.copy() if self.q is None else quat_normalize(self.q)

    def update(self, gyro: Vec3, acc: Vec3, dt: float) -> Quat:
        """Fuse one sample (rad/s, m/s^2, s); returns the new orientation of A in W, (4,)."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        gx, gy, gz = (float(v) for v in gyro)
        ax, ay, az = (float(v) for v in acc)
        q = self.q.tolist()
        cfstep.step(q, gx, gy, gz, ax, ay, az, float(dt), self.gain)  # plain floats: ~10x faster than numpy here
        self.q = np.array(q)
        return self.q

    def reset(self) -> None:
        """Back to the identity, as at power-up."""
        self.q = IDENTITY.copy()
