"""The reward of report section 4.3 as named pure cost terms over batched arrays: R = alive - sum(scale * term).

Each term is a module-level function ``term(s: RewardInputs, c: RewardScales) -> (N,)``; ``COST_TERMS`` names
them, ``reward`` returns the total and every scaled term (for the logs). Scales live in ``RewardScales``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from slider_stack.sim.config import RewardScales

GRAVITY = 9.81


@dataclass(frozen=True)
class RewardInputs:
    """Ground-truth quantities of N robots (SI units, world frame unless said)."""

    v_ref: np.ndarray  # (N, 2) reference velocity x, y
    linvel: np.ndarray  # (N, 3) torso linear velocity
    angvel: np.ndarray  # (N, 3) torso angular velocity (torso frame)
    rotation: np.ndarray  # (N, 3, 3) torso rotation matrix, columns = torso axes in world
    specific_force: np.ndarray  # (N, 3) accelerometer reading a - g_vec rotated to world (at rest: (0, 0, 9.81))
    height: np.ndarray  # (N,) torso z
    joint_force: np.ndarray  # (N, 10) generalised actuator force, description joint order
    joint_vel: np.ndarray  # (N, 10) joint velocity, description joint order
    foot_vel: np.ndarray  # (N, 2, 3) foot linear velocity (right, left)
    foot_force: np.ndarray  # (N, 2) foot normal contact force (right, left)
    extra_touchdowns: np.ndarray | None = None  # (N,) touchdowns this step after each foot's first in its cycle
    phase: np.ndarray | None = None  # (N,) the gait clock's phase (rad) at the end of the step


def vel(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_vel = wx (v_ref_x - v_x)^2 + wy (v_ref_y - v_y)^2."""
    err = s.v_ref - s.linvel[:, :2]
    return c.vel_x_weight * err[:, 0] ** 2 + c.vel_y_weight * err[:, 1] ** 2


def power_factors(c: RewardScales) -> np.ndarray:
    """C_jointfactors (10,) in joint order: hip, hip, slide, ankle, ankle per leg."""
    leg = [c.power_hip, c.power_hip, c.power_slide, c.power_ankle, c.power_ankle]
    return np.array(leg + leg)


def power(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_power = P^T diag(factors) P with P = F_joint * qdot per joint (W)."""
    p = s.joint_force * s.joint_vel
    weighted = p * p * power_factors(c)
    out = weighted[:, 0].copy()
    for j in range(1, weighted.shape[1]):  # column by column: the same rounding for any batch size
        out += weighted[:, j]
    return out


def slip(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_slip = sum over feet of |foot planar velocity| * foot normal force."""
    return np.sum(np.linalg.norm(s.foot_vel[:, :, :2], axis=-1) * s.foot_force, axis=-1)


def body_up(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_body_up = |(u_x, u_y)| of the torso's up axis in world."""
    return np.linalg.norm(s.rotation[:, :2, 2], axis=-1)


def body_forward(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_body_forward = |(f_y, f_z)| of the torso's forward axis in world."""
    return np.linalg.norm(s.rotation[:, 1:, 0], axis=-1)


def body_angular_velocity(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_body_angular_velocity = |omega| (rad/s)."""
    return np.linalg.norm(s.angvel, axis=-1)


def body_acceleration(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_body_acceleration = |a_body - g|: the accelerometer's reading less its at-rest value (m/s^2)."""
    return np.linalg.norm(s.specific_force - np.array([0.0, 0.0, GRAVITY]), axis=-1)


def fall(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_fall = 1 where the torso is below fall_height (the episode then ends), else 0."""
    return (s.height < c.fall_height).astype(np.float64)


def extra_touchdowns(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_extra_touchdowns = touchdowns this step of a foot that already touched down in this gait cycle (the env
    counts them: ``sim.core.BatchedEnv``; a tapping gait pays for every tap after the first)."""
    if s.extra_touchdowns is None:
        return np.zeros(s.height.shape)
    return np.asarray(s.extra_touchdowns, dtype=np.float64)


def swing_windows(phase: np.ndarray, fraction: float) -> np.ndarray:
    """(N, 2) whether each foot (right, left) is inside its swing window at clock phases (N,) rad: the right
    foot over the first ``fraction`` of a cycle, the left over the same share from half a cycle on."""
    u = np.mod(np.asarray(phase, dtype=np.float64) / (2.0 * np.pi), 1.0)
    return np.stack([u < fraction, np.mod(u - 0.5, 1.0) < fraction], axis=-1)


def swing_contact(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_swing_contact = number of feet in contact (normal force above touchdown_force) inside their swing
    window of the gait clock: a gait that ignores the clock (or steps faster than it) pays for it."""
    if s.phase is None:
        return np.zeros(s.height.shape)
    contact = s.foot_force > c.touchdown_force
    return (contact & swing_windows(s.phase, c.swing_fraction)).sum(axis=-1).astype(np.float64)


def stance_air(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """C_stance_air = number of feet out of contact while the other foot is inside its swing window (a tap or a
    flight where this foot should carry the robot); the windows' ends are free (touchdown, lift-off)."""
    if s.phase is None:
        return np.zeros(s.height.shape)
    air = s.foot_force <= c.touchdown_force
    return (air & swing_windows(s.phase, c.swing_fraction)[:, ::-1]).sum(axis=-1).astype(np.float64)


def height(s: RewardInputs, c: RewardScales) -> np.ndarray:
    """Jump task reward torso z^2 (m^2); enters the total with a + sign."""
    return s.height**2


COST_TERMS: dict[str, Callable[[RewardInputs, RewardScales], np.ndarray]] = {
    "vel": vel,
    "slip": slip,
    "power": power,
    "body_up": body_up,
    "body_forward": body_forward,
    "body_angular_velocity": body_angular_velocity,
    "body_acceleration": body_acceleration,
    "fall": fall,
    "extra_touchdowns": extra_touchdowns,
    "swing_contact": swing_contact,
    "stance_air": stance_air,
}
GAIN_TERMS: dict[str, Callable[[RewardInputs, RewardScales], np.ndarray]] = {"height": height}


def reward(s: RewardInputs, c: RewardScales) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Total reward (N,) = alive - sum(scale * cost) + sum(scale * gain) and each scaled term (N,) by name."""
    terms: dict[str, np.ndarray] = {}
    total = np.full(s.height.shape, c.alive, dtype=np.float64)
    for name, fn in COST_TERMS.items():
        scale = getattr(c, name)
        value = scale * fn(s, c) if scale else np.zeros_like(total)
        terms[name] = value
        total -= value
    for name, fn in GAIN_TERMS.items():
        scale = getattr(c, name)
        value = scale * fn(s, c) if scale else np.zeros_like(total)
        terms[name] = value
        total += value
    return total, terms
