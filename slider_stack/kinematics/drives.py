"""Joint-space PD gains, force limits and armature implied by the motors and transmission (numpy only: the robot
side checks a policy's trained gains against its controller's with it, without MuJoCo)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slider_stack.kinematics.ankle import neutral_jacobian
from slider_stack.robot.description import RobotDescription


@dataclass(frozen=True)
class JointDrive:
    """Joint-space view of a joint's actuation: PD gains, force limit and reflected armature (SI units)."""

    kp: float
    kd: float
    force_limit: float
    armature: float


def joint_drives(desc: RobotDescription) -> dict[str, JointDrive]:
    """Joint-space gains, force limits and armature implied by each joint's motor(s) and transmission."""
    out: dict[str, JointDrive] = {}
    r = desc.slide_ratio
    for m in desc.motors:
        arm_out = m.model.armature
        if m.role == "direct":
            out[m.joint] = JointDrive(m.kp, m.kd, m.model.t_max, arm_out)
        elif m.role == "slide":
            out[m.joint] = JointDrive(m.kp / r**2, m.kd / r**2, m.model.t_max / r, arm_out / r**2)
    jac = neutral_jacobian(desc.ankle)  # rows: motor at y-, y+; cols: roll, pitch
    for side in ("right", "left"):
        pair = sorted((m for m in desc.motors if m.role == "ankle" and m.side == side), key=lambda m: m.linkage_y_sign)
        kp = np.diag([m.kp for m in pair])
        kd = np.diag([m.kd for m in pair])
        arm = np.diag([m.model.armature for m in pair])
        tmax = np.array([m.model.t_max for m in pair])
        k_j, d_j, a_j = jac.T @ kp @ jac, jac.T @ kd @ jac, jac.T @ arm @ jac
        f_j = np.abs(jac.T) @ tmax
        for col, group in enumerate(("foot_roll", "foot_pitch")):
            out[f"{side}_{group}"] = JointDrive(k_j[col, col], d_j[col, col], f_j[col], a_j[col, col])
    for jt in desc.joints:  # values fitted by `slider sysid fit` replace the derived ones
        fit, d = jt.fitted, out[jt.name]
        out[jt.name] = JointDrive(d.kp if fit.kp is None else fit.kp, d.kd if fit.kd is None else fit.kd,
                                  d.force_limit, d.armature if fit.armature is None else fit.armature)
    return out
