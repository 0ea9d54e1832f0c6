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
    return v if isinstance(v, list) else v.tolist() if isinstance(v, np.ndarray) else [float(c) for c in v]


def _rotation_quat(v: npt.ArrayLike, scale: float) -> list[float] | None:
    """Quaternion of the rotation vector v * scale (rad), or None if it is negligible."""
    vx, vy, vz = (c * scale for c in _floats(v))
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    if angle < 1e-15:
        return None
    k = math.sin(angle / 2) / angle
    return [math.cos(angle / 2), vx * k, vy * k, vz * k]


def integrate(quat: list[float], gyro: list[float], dt: float) -> list[float]:
    """`integrate_gyro` on plain floats (the estimator's per-tick form)."""
    step = _rotation_quat(gyro, dt) if dt > 0 else None
    return quat if step is None else quat_mul_unit(quat, step)


def tilted(quat: list[float], phi_world: list[float]) -> list[float]:
    """`apply_tilt` on plain floats."""
    rot = _rotation_quat(phi_world, 1.0)
    return quat if rot is None else quat_mul_unit(rot, quat)


def integrate_gyro(quat: Array, gyro: Array, dt: float) -> Array:
    """Orientation quat (4,) w x y z (base to world) advanced by dt (s) at body rate gyro (3,) rad/s."""
    return np.array(integrate(_floats(quat), _floats(gyro), dt), dtype=float)


def apply_tilt(quat: Array, phi_world: Array) -> Array:
    """exp([phi]x) R: the orientation (4,) corrected by a world-frame rotation vector phi (3,) rad."""
    return np.array(tilted(_floats(quat), _floats(phi_world)), dtype=float)
