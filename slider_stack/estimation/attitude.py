"""Orientation for the Kalman estimator: gyro integration, with the filter's tilt error folded back in.

The IMU's quaternion (the report's complementary filter) only initialises it: that filter corrects tilt towards
the raw accelerometer, so every step of the gait tilts its estimate towards the motion's acceleration. Here the
rotation is the gyro's integral, and the Kalman filter (`kalman.py`) estimates the tilt error from the mismatch
between accelerometer-integrated and leg velocity and hands it back after each update (`apply_tilt`). Yaw is the
gyro's integral alone (nothing observes it; the Pico's yaw is pulled to zero).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from slider_stack.hardware.imu.filter import quat_mul, quat_normalize

Array = npt.NDArray[np.float64]


def integrate_gyro(quat: Array, gyro: Array, dt: float) -> Array:
    """Orientation quat (4,) w x y z (base to world) advanced by dt (s) at body rate gyro (3,) rad/s."""
    if dt <= 0:
        return np.asarray(quat, dtype=float)
    omega = np.asarray(gyro, dtype=float)
    angle = float(np.linalg.norm(omega)) * dt
    if angle < 1e-12:
        return np.asarray(quat, dtype=float)
    axis = omega / np.linalg.norm(omega)
    step = np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) * axis))
    return quat_normalize(quat_mul(quat, step))


def apply_tilt(quat: Array, phi_world: Array) -> Array:
    """exp([phi]x) R: the orientation (4,) corrected by a world-frame rotation vector phi (3,) rad."""
    phi = np.asarray(phi_world, dtype=float)
    angle = float(np.linalg.norm(phi))
    if angle < 1e-15:
        return np.asarray(quat, dtype=float)
    rot = np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) * phi / angle))
    return quat_normalize(quat_mul(rot, quat))
