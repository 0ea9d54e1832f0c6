"""The one quaternion module: unit quaternions as numpy arrays (..., 4) in (w, x, y, z) order, Hamilton product.

Batched: every function takes (..., 4) (and (..., 3) vectors) and broadcasts. The IMU filters, the twin, the env
and the policy's observation use these. Two scalar forms for one quaternion per call (`quat_mul_unit`,
`quat_to_rows`: plain floats, normalised) serve the per-tick estimator, where numpy's per-call overhead on a
four-vector costs more than the arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

Quat = np.ndarray  # (..., 4) [w, x, y, z], unit
Vec3 = np.ndarray  # (..., 3)

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def quat_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product a b, (..., 4) x (..., 4) -> (..., 4)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_conj(q: Quat) -> Quat:
    """Conjugate (the inverse of a unit quaternion), (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: Quat) -> Quat:
    """q / |q|, (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """q v q* for unit q: (..., 4), (..., 3) -> (..., 3)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q: Quat) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _floats(v: Quat | list[float]) -> list[float]:
    return v if isinstance(v, list) else v.tolist() if isinstance(v, np.ndarray) else [float(c) for c in v]


def quat_mul_unit(a: Quat | list[float], b: Quat | list[float]) -> list[float]:
    """The Hamilton product a b of two quaternions (4,), normalised, as plain floats."""
    aw, ax, ay, az = _floats(a)
    bw, bx, by, bz = _floats(b)
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return [w / n, x / n, y / n, z / n]


def quat_to_rows(q: Quat | list[float]) -> list[list[float]]:
    """`quat_to_matrix` of one quaternion (4,), normalised first (a sensor's quaternion need not be unit), as
    three rows of plain floats."""
    w, x, y, z = _floats(q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
