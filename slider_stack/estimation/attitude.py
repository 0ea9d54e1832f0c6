"""Orientation for the Kalman estimator: gyro integration, with the filter's tilt error folded back in.

The IMU's quaternion (the report's complementary filter) only initialises it: that filter corrects tilt towards
the raw accelerometer, so every step of the gait tilts its estimate towards the motion's acceleration. Here the
rotation is the gyro's integral, and the Kalman filter (`kalman.py`) estimates the tilt error from the mismatch
between accelerometer-integrated and leg velocity and hands it back after each update (`apply_tilt`). Yaw is the
gyro's integral alone (nothing observes it; the Pico's yaw is pulled to zero).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from slider_stack.kinematics.quaternion import quat_mul_unit

Array = npt.NDArray[np.float64]


def _floats(v: npt.ArrayLike) -> list[float]:
    return v.tolist() if isinstance(v, np.ndarray) else [float(c) for c in v]


def _rotation_quat(v: Array, scale: float) -> Array | None:
    """Quaternion of the rotation vector v * scale (rad), or None if it is negligible."""
    vx, vy, vz = (c * scale for c in _floats(v))
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    if angle < 1e-15:
        return None
    k = math.sin(angle / 2) / angle
    return np.array([math.cos(angle / 2), vx * k, vy * k, vz * k])


def integrate_gyro(quat: Array, gyro: Array, dt: float) -> Array:
    """Orientation quat (4,) w x y z (base to world) advanced by dt (s) at body rate gyro (3,) rad/s."""
    step = _rotation_quat(gyro, dt) if dt > 0 else None
    return np.asarray(quat, dtype=float) if step is None else np.array(quat_mul_unit(quat, step))


def apply_tilt(quat: Array, phi_world: Array) -> Array:
    """exp([phi]x) R: the orientation (4,) corrected by a world-frame rotation vector phi (3,) rad."""
    rot = _rotation_quat(phi_world, 1.0)
    return np.asarray(quat, dtype=float) if rot is None else np.array(quat_mul_unit(rot, quat))
