"""The report's proprioceptive leg odometry (section 3.2), exactly, as a pure step function.

- The contact foot is the foot whose sole is lowest in the world frame (feet rotated by the IMU orientation).
- The contact point ``p_C`` (world) is locked; the base is ``p_X = p_C - R p_foot`` (R: IMU orientation, base to
  world; p_foot: the contact foot in the base frame, from the leg kinematics).
- When the lowest foot changes, the contact point moves by the foot-to-foot vector,
  ``p_C' = p_C + R (p_new - p_old)``, and its height is reset to the flat floor, ``p_C'_z = 0``.
- The contact point starts at the origin; the first lowest foot is the first contact foot.
- The base velocity is the first-order difference of the base position over the step's dt.

No filtering, no IMU acceleration, no contact force: the assumptions are those the report lists (orientation and
joints known, one foot always down, no slip, flat floor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class OdometryState:
    """Locked contact point (3,) m world, contact foot (0 right, 1 left, -1 before the first step), last base."""

    contact_point: Array
    contact_foot: int = -1
    base: Array | None = None
    switches: int = 0


@dataclass(frozen=True)
class OdometryOutput:
    """Base position (3,) m and velocity (3,) m/s in the world frame, the contact foot, whether it just switched."""

    position: Array
    velocity: Array
    contact_foot: int
    switched: bool


def initial_state() -> OdometryState:
    """The report's start: contact point at the world origin, no contact foot yet."""
    return OdometryState(contact_point=np.zeros(3))


def odometry_step(state: OdometryState, feet_base: Array, rotation: Array, dt: float) -> tuple[OdometryState,
                                                                                             OdometryOutput]:
    """One step: feet (2, 3) m base frame (right, left), R (3, 3) base to world, dt (s) -> (state, output)."""
    feet_base = np.asarray(feet_base, dtype=float)
    rotation = np.asarray(rotation, dtype=float)
    if feet_base.shape != (2, 3) or rotation.shape != (3, 3):
        raise ValueError(f"feet_base must be (2, 3) and rotation (3, 3), got {feet_base.shape}, {rotation.shape}")
    if not (np.all(np.isfinite(feet_base)) and np.all(np.isfinite(rotation))):
        raise ValueError("odometry_step needs finite feet and orientation (check the joint and IMU inputs)")
    feet_world = feet_base @ rotation.T  # (2, 3): R p for each foot
    lowest = int(np.argmin(feet_world[:, 2]))
    contact = state.contact_point
    switched = False
    if state.contact_foot < 0:
        pass  # first step: the lowest foot is the contact foot, locked at the origin
    elif lowest != state.contact_foot:
        contact = contact + feet_world[lowest] - feet_world[state.contact_foot]
        contact = np.array([contact[0], contact[1], 0.0])  # flat floor: the new contact is at z = 0
        switched = True
    base = contact - feet_world[lowest]
    if state.base is None or dt <= 0:
        velocity = np.zeros(3)
    else:
        velocity = (base - state.base) / dt
    new_state = OdometryState(contact_point=contact, contact_foot=lowest, base=base,
                              switches=state.switches + int(switched))
    return new_state, OdometryOutput(position=base, velocity=velocity, contact_foot=lowest, switched=switched)
