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


def motor_gains(desc: RobotDescription, kp: np.ndarray, kd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The MIT command's motor-side (kp, kd) (description motor order) for joint-space gains (joint order): each
    motor's description gains times its joint's factor on the derived joint gains (``joint_drives``); an ankle
    motor pair drives foot roll and pitch together and takes the smaller (softer) of their two factors. Joint
    gains at the derived values give the description's motor gains."""
    drives = joint_drives(desc)
    names = list(desc.joint_names)
    kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
    if kp.shape != (len(names),) or kd.shape != (len(names),):
        raise ValueError(f"joint gains: ({len(names)},) kp and kd expected, got {kp.shape} and {kd.shape}")
    if not (np.all(np.isfinite(kp)) and np.all(np.isfinite(kd))):
        raise ValueError("joint gains: not finite")
    f_kp = kp / np.array([drives[n].kp for n in names])
    f_kd = kd / np.array([max(drives[n].kd, 1e-12) for n in names])
    out_kp, out_kd = [], []
    for m in desc.motors:
        if m.role == "ankle":
            js = [names.index(f"{m.side}_foot_roll"), names.index(f"{m.side}_foot_pitch")]
        else:
            js = [names.index(m.joint)]
        out_kp.append(m.kp * float(np.min(f_kp[js])))
        out_kd.append(m.kd * float(np.min(f_kd[js])))
    return np.array(out_kp), np.array(out_kd)
