"""Leg kinematics in the base frame from the one robot description (MuJoCo kinematics on a kinematics-only MjData).

The model is `slider_stack.robot.model.build_model(desc)`; its base is pinned at the origin with the identity
orientation, so MuJoCo's world frame *is* the base frame here. Per call: one `mj_kinematics` + `mj_comPos` and one
`mj_jac` per foot. The foot point is the sole centre (the ankle centre moved `sole_below_ankle` down the foot's own
z axis): the point the flat-floor assumption puts at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from slider_stack.robot.description import RobotDescription, default
from slider_stack.robot.model import build_model, index

Array = npt.NDArray[np.float64]
N_JOINTS = 10  # guarded against the description in LegKinematics.__init__
SIDES = ("right", "left")


@dataclass(frozen=True)
class LegState:
    """Feet in the base frame: sole-centre positions (2, 3) m, velocities (2, 3) m/s, Jacobians (2, 3, 5) m/rad|m/m.

    Row 0 is the right foot, row 1 the left; Jacobian columns are that leg's joints in the description's order
    (hip_roll, hip_pitch, slide, foot_roll, foot_pitch). The velocity is relative to the base (J @ qdot).
    """

    pos: Array
    vel: Array
    jac: Array


class LegKinematics:
    """Foot positions, velocities (Jacobian times joint velocity) and foot forces from joint torques, base frame."""

    def __init__(self, desc: RobotDescription | None = None) -> None:
        self.desc = desc or default()
        if len(self.desc.joints) != N_JOINTS:
            raise ValueError(f"leg kinematics expects {N_JOINTS} joints (5 per leg), the description has "
                             f"{len(self.desc.joints)}")
        self.model = build_model(self.desc)
        self.data = mujoco.MjData(self.model)
        ix = index(self.model, self.desc)
        self._qadr = ix.qpos
        self._dof = ix.dof.reshape(2, 5)
        self._foot_bodies = ix.foot_bodies
        self._sole_z = -self.desc.foot.sole_below_ankle
        f = self.desc.foot
        # the four pad centres in the foot's frame (robot/model.py puts the collision spheres there)
        self._pads = np.array([[x, y, self._sole_z + f.pad_radius] for x in (f.length / 2, -f.length / 2)
                               for y in (f.width / 2, -f.width / 2)])
        self._pad_radius = f.pad_radius
        self._lower = np.array(self.desc.joint_lower)
        self._upper = np.array(self.desc.joint_upper)
        self.data.qpos[:] = 0.0
        self.data.qpos[3] = 1.0  # base at the origin, identity orientation: world frame == base frame
        self._jacp = np.zeros((3, self.model.nv))

    def feet(self, q: npt.ArrayLike, qd: npt.ArrayLike | None = None, rot: npt.ArrayLike | None = None,
             pivot_m: float = 0.004) -> LegState:
        """Foot points, their velocities relative to the base and the leg Jacobians, for joints q (10,), qd (10,).

        Without ``rot`` the point is the sole centre. With the base's attitude ``rot`` (3, 3, base -> world) it is
        where the foot meets a flat floor: the bottoms of the four pads weighted by a softmin of their world
        heights (scale ``pivot_m``): the sole centre while the foot is flat, the lower edge while it rolls heel
        to toe (the sole centre then moves, the pivot does not)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"q must have shape ({N_JOINTS},) in the description's joint order, got {q.shape}")
        qd = np.zeros(N_JOINTS) if qd is None else np.asarray(qd, dtype=float)
        if qd.shape != (N_JOINTS,):
            raise ValueError(f"qd must have shape ({N_JOINTS},), got {qd.shape}")
        d, m = self.data, self.model
        d.qpos[self._qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        pos = np.empty((2, 3))
        jac = np.empty((2, 3, 5))
        vel = np.empty((2, 3))
        up = None if rot is None else np.asarray(rot, dtype=float)[2]  # world z in the base frame
        for leg, body in enumerate(self._foot_bodies):
            if up is None:
                pos[leg] = d.xpos[body] + d.xmat[body][2::3] * self._sole_z  # sole along the foot's own z axis
            else:
                bottoms = d.xpos[body] + self._pads @ d.xmat[body].reshape(3, 3).T - up * self._pad_radius
                z = bottoms @ up
                w = np.exp(-np.maximum(z - z.min() - pivot_m, 0.0) / pivot_m)  # level within pivot_m: centre
                pos[leg] = (w / w.sum()) @ bottoms
            mujoco.mj_jac(m, d, self._jacp, None, pos[leg], int(body))
            jac[leg] = self._jacp[:, self._dof[leg]]
            vel[leg] = jac[leg] @ qd[5 * leg:5 * leg + 5]
        return LegState(pos=pos, vel=vel, jac=jac)

    @staticmethod
    def foot_forces(legs: LegState, tau: npt.ArrayLike) -> Array:
        """Ground force on each foot (2, 3) N, base frame, from joint torques tau (10,) Nm|N (least squares).

        Quasi-static balance of the leg: the actuators hold the ground force, tau = -J^T f, so f = -pinv(J^T) tau
        (five joints, three force components; the leg's own weight and inertia are left in as error).
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (N_JOINTS,):
            raise ValueError(f"tau must have shape ({N_JOINTS},), got {tau.shape}")
        jac = legs.jac  # (2, 3, 5)
        normal = jac @ jac.transpose(0, 2, 1)  # (2, 3, 3): J J^T, well conditioned away from singular legs
        rhs = -np.einsum("lij,lj->li", jac, tau.reshape(2, 5))
        return np.linalg.solve(normal, rhs[..., None])[..., 0]
