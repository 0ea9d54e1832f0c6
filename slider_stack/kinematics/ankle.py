"""Ankle parallel linkage: joint (roll, pitch) <-> two crank motor angles.

Minimal core used by the model builder (neutral Jacobian for gains and torque limits); the transmission issue
extends it (Newton FK, analytic Jacobian, batches, the report's baseline).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from slider_stack.robot.description import AnkleLinkage

Array = npt.NDArray[np.float64]


class UnreachableAnklePose(ValueError):
    """The requested foot roll/pitch cannot be reached by the linkage (or is not finite)."""


def _rot(roll: Array, pitch: Array) -> Array:
    """R = Rx(-roll) @ Ry(-pitch), shape (..., 3, 3)."""
    cr, sr = np.cos(-roll), np.sin(-roll)
    cp, sp = np.cos(-pitch), np.sin(-pitch)
    z, o = np.zeros_like(cr), np.ones_like(cr)
    rx = np.stack([np.stack([o, z, z], -1), np.stack([z, cr, -sr], -1), np.stack([z, sr, cr], -1)], -2)
    ry = np.stack([np.stack([cp, z, sp], -1), np.stack([z, o, z], -1), np.stack([-sp, z, cp], -1)], -2)
    return rx @ ry


def ankle_ik(link: AnkleLinkage, roll: npt.ArrayLike, pitch: npt.ArrayLike, y_sign: int) -> Array:
    """Crank angle (rad) of the motor whose pivot sits at y = y_sign * |A_y|, for foot roll/pitch (rad).

    Closed form psi = atan2(b, a) - acos(c / sqrt(a^2 + b^2)), the branch through the neutral pose.
    Raises UnreachableAnklePose where the rod cannot close the loop or an input is not finite.
    """
    roll = np.asarray(roll, dtype=float)
    pitch = np.asarray(pitch, dtype=float)
    if not (np.all(np.isfinite(roll)) and np.all(np.isfinite(pitch))):
        raise UnreachableAnklePose(f"ankle pose must be finite, got roll={roll}, pitch={pitch}")
    ax, ay, az = link.crank_pivot_mm
    cx, cy, cz = link.rod_foot_mm
    A = np.array([ax, y_sign * abs(ay), az])
    C0 = np.array([cx, y_sign * abs(cy), cz])
    C = _rot(roll, pitch) @ C0
    a = C[..., 0] - A[0]
    b = A[2] - C[..., 2]
    d2 = np.sum((C - A) ** 2, axis=-1)
    c = (d2 + link.crank_mm**2 - link.rod_mm**2) / (2.0 * link.crank_mm)
    ratio = c / np.hypot(a, b)
    if np.any(np.abs(ratio) > 1.0):
        raise UnreachableAnklePose(f"ankle pose roll={roll}, pitch={pitch} is outside the linkage's reach")
    return np.arctan2(b, a) - np.arccos(ratio)


def neutral_jacobian(link: AnkleLinkage, eps: float = 1e-6) -> Array:
    """d[m(y-), m(y+)] / d[roll, pitch] at the neutral pose, (2, 2), by central differences."""
    jac = np.zeros((2, 2))
    for row, sign in enumerate((-1, 1)):
        for col in range(2):
            dq = np.zeros(2)
            dq[col] = eps
            jac[row, col] = (ankle_ik(link, *dq, sign) - ankle_ik(link, *(-dq), sign)) / (2 * eps)
    return jac
