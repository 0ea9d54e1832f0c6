"""Leg kinematics in the base frame from the one robot description (MuJoCo kinematics on a kinematics-only MjData).

The model is `slider_stack.robot.model.build_xml(desc)` with a site at each sole centre; its base is pinned at the
origin with the identity orientation, so MuJoCo's world frame *is* the base frame here. Per call: one
`mj_kinematics` + `mj_comPos` and one `mj_jacSite` per foot. The foot point is the sole centre (the ankle centre
moved `sole_below_ankle` down the foot's own z axis): the point the flat-floor assumption puts at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from slider_stack.robot.description import RobotDescription, default
from slider_stack.robot.model import build_xml, index

Array = npt.NDArray[np.float64]
N_JOINTS = 10  # guarded against the description in LegKinematics.__init__
SIDES = ("right", "left")
_SOLE_CENTRE = "_sole_centre"


def _with_sole_sites(desc: RobotDescription) -> mujoco.MjModel:
    """The robot's model with a site at each sole centre (kinematics only: MuJoCo then computes the foot points
    and their Jacobians itself, ``site_xpos`` and ``mj_jacSite``)."""
    spec = mujoco.MjSpec.from_string(build_xml(desc))
    for side in SIDES:
        spec.body(f"{side}_foot").add_site(name=f"{side}{_SOLE_CENTRE}", pos=[0.0, 0.0, -desc.foot.sole_below_ankle])
    return spec.compile()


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
        self.model = _with_sole_sites(self.desc)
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
        nv = self.model.nv
        self._jacp2 = np.zeros((2, 3, nv))  # mj_jac's output, one (3, nv) block per foot
        self._sites = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, f"{side}{_SOLE_CENTRE}")
                       for side in SIDES]
        s0, s1 = self._sites
        self._site_rows = slice(s0, s1 + 1, s1 - s0) if s1 > s0 else np.array(self._sites)  # a view, not a gather
        self._jacp_rows = [self._jacp2[0], self._jacp2[1]]
        # flat indices into _jacp2 of foot i's rows and its leg's joint columns: one gather for both Jacobians
        self._jac_take = np.array([[[leg * 3 * nv + row * nv + c for c in self._dof[leg]] for row in range(3)]
                                   for leg in range(2)])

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
        if rot is None:
            pos, vel, jac = self.soles(q, qd)
            return LegState(pos=pos, vel=vel, jac=jac)
        d, m = self.data, self.model
        d.qpos[self._qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        pos = np.empty((2, 3))
        up = np.asarray(rot, dtype=float)[2]  # world z in the base frame
        for leg, body in enumerate(self._foot_bodies):
            bottoms = d.xpos[body] + self._pads @ d.xmat[body].reshape(3, 3).T - up * self._pad_radius
            z = bottoms @ up
            w = np.exp(-np.maximum(z - z.min() - pivot_m, 0.0) / pivot_m)  # level within pivot_m: centre
            pos[leg] = (w / w.sum()) @ bottoms
            mujoco.mj_jac(m, d, self._jacp_rows[leg], None, pos[leg], int(body))
        jac = self._jacp2.ravel()[self._jac_take]
        return LegState(pos=pos, vel=(jac @ qd.reshape(2, 5, 1))[..., 0], jac=jac)

    def soles(self, q: Array, qd: Array) -> tuple[Array, Array, Array]:
        """(pos (2, 3), vel (2, 3), jac (2, 3, 5)) of the sole centres as in `feet`, for arrays q, qd (10,) already
        checked (the estimator's per-tick path: sites at the sole centres, one gather for both Jacobians)."""
        d, m = self.data, self.model
        d.qpos[self._qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        rows = self._jacp_rows
        mujoco.mj_jacSite(m, d, rows[0], None, self._sites[0])
        mujoco.mj_jacSite(m, d, rows[1], None, self._sites[1])
        jac = self._jacp2.ravel()[self._jac_take]  # (2, 3, 5): each foot's columns of its own leg's joints
        return d.site_xpos[self._site_rows].copy(), (jac @ qd.reshape(2, 5, 1))[..., 0], jac

    @staticmethod
    def foot_forces(legs: LegState, tau: npt.ArrayLike) -> Array:
        """Ground force on each foot (2, 3) N, base frame, from joint torques tau (10,) Nm|N (least squares).

        Quasi-static balance of the leg: the actuators hold the ground force, tau = -J^T f, so f = -pinv(J^T) tau
        (five joints, three force components; the leg's own weight and inertia are left in as error).
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (N_JOINTS,):
            raise ValueError(f"tau must have shape ({N_JOINTS},), got {tau.shape}")
        return np.array(forces(legs.jac, tau))


def forces(jac: Array, tau: Array) -> list[list[float]]:
    """`LegKinematics.foot_forces` for Jacobians (2, 3, 5) and torques (10,) already checked, as plain lists."""
    normal = (jac @ jac.transpose(0, 2, 1)).tolist()  # (2, 3, 3): J J^T, well conditioned away from singular legs
    rhs = (jac @ tau.reshape(2, 5, 1)).tolist()  # J tau (2, 3, 1); the force is minus its solve
    return [_solve3(a, [-b[0][0], -b[1][0], -b[2][0]]) for a, b in zip(normal, rhs)]


def _solve3(a: list[list[float]], b: list[float]) -> list[float]:
    """x with a x = b for one 3x3 system (Cramer's rule in plain floats: a batched LAPACK call costs ten times)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c0, c1, c2 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20
    det = a00 * c0 + a01 * c1 + a02 * c2
    b0, b1, b2 = b
    x0 = b0 * c0 + b1 * (a02 * a21 - a01 * a22) + b2 * (a01 * a12 - a02 * a11)
    x1 = b0 * c1 + b1 * (a00 * a22 - a02 * a20) + b2 * (a02 * a10 - a00 * a12)
    x2 = b0 * c2 + b1 * (a01 * a20 - a00 * a21) + b2 * (a00 * a11 - a01 * a10)
    return [x0 / det, x1 / det, x2 / det]
