"""Motor space <-> joint space for the whole robot (the report's joint_control, sections 2.3-2.4).

Orders (both from the robot description, never restated here):

- **motor order** = ``desc.motor_names``: right leg then left, each roll, pitch, slide, foot_inner, foot_outer
  (``right_roll, right_pitch, right_slide, right_foot_inner, right_foot_outer, left_roll, ...``);
- **joint order** = ``desc.joint_names``: right leg then left, each hip_roll, hip_pitch, slide, foot_roll,
  foot_pitch (``right_hip_roll, right_hip_pitch, right_slide, right_foot_roll, right_foot_pitch, left_hip_roll, ...``).

Per motor, from its description entry (theta: the motor's reported angle, rad):

- ``direct``: q = direction * (theta - zero_offset); qdot = direction * thetadot; tau_joint = direction * tau_motor.
- ``slide``: q = direction * r * (theta - zero_offset) (m, r = ``slide_ratio`` m/rad); qdot likewise;
  force F = tau_motor / (direction * r) (N), so that F qdot = tau theta_dot.
- ``ankle``: crank angle psi = direction * (theta - zero_offset) feeds the parallel linkage of
  `slider_stack.kinematics.ankle` (exact IK, Newton FK); psi_dot = J qdot and tau_joint = J^T tau_psi with
  J = d psi / d (foot_roll, foot_pitch). The joint signs come from the joint axes: the linkage's roll turns the
  foot about -x and its pitch about -y (R = Rx(-roll) Ry(-pitch)), so a joint whose axis is +x / +y sees the
  opposite sign. (The model's serial ankle is pitch-then-roll, the linkage's formula roll-then-pitch: they agree
  to first order, and this map is exact for the linkage.)

Every map takes one state, shape (10,), or a batch, shape (N, 10), and returns the same shape. One state runs a
plain-float path (the 100 Hz loop); a batch runs vectorised numpy (the environment, the twin).

Who calls what: the joint controller turns joint goals into motor goals with ``joint_to_motor`` (``clip_feet``
first if goals may leave the ankle workspace) and motor states into joint states with a ``WarmMotorToJoint``; the
twin maps simulated joint states to motor states with ``joint_to_motor(..., check_motor_limits=False)`` and motor
torques back with ``motor_torque_to_joint`` (the joint state is known there: no FK); motor-side gains act on the
joints as J^T K J with ``joint_jacobian``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from slider_stack.kinematics import ankle
from slider_stack.kinematics.ankle import AnkleFKNotConverged, UnreachableAnklePose
from slider_stack.robot.description import AnkleLinkage, RobotDescription

Array = npt.NDArray[np.float64]
# Vec10: shape (10,) or (N, 10), in motor order or joint order as the argument's name says.

__all__ = [
    "AnkleFKNotConverged",
    "JointState",
    "MotorState",
    "NonFiniteState",
    "Transmission",
    "UnreachableAnklePose",
    "WarmMotorToJoint",
]

_LINKAGE_ROLL_AXIS = (-1.0, 0.0, 0.0)  # R = Rx(-roll) Ry(-pitch): the foot turns about -x by roll ...
_LINKAGE_PITCH_AXIS = (0.0, -1.0, 0.0)  # ... and about -y by pitch


class NonFiniteState(ValueError):
    """A position, velocity or torque given to the transmission holds NaN or inf; the message names the entries."""


class JointState(NamedTuple):
    """Joint positions (rad, m), velocities (rad/s, m/s), torques/forces (Nm, N); joint order; None if not asked."""

    pos: Array
    vel: Array | None
    tau: Array | None


class MotorState(NamedTuple):
    """Motor angles (rad), velocities (rad/s), torques (Nm) at the output shaft; motor order; None if not asked."""

    pos: Array
    vel: Array | None
    tau: Array | None


@dataclass(frozen=True)
class _Foot:
    """One foot's wiring: joint columns, motor columns (minus, plus crank), joint signs, motor mounting."""

    side: str
    j_roll: int
    j_pitch: int
    m_minus: int
    m_plus: int
    s_roll: float
    s_pitch: float
    dir_minus: float
    dir_plus: float
    off_minus: float
    off_plus: float


def _axis_sign(axis: tuple[float, float, float], linkage_axis: tuple[float, float, float], name: str) -> float:
    dot = float(np.dot(axis, linkage_axis))
    if abs(abs(dot) - 1.0) > 1e-9:
        raise ValueError(f"joint {name}: axis {axis} must be +-{tuple(abs(x) for x in linkage_axis)} for the linkage")
    return 1.0 if dot > 0 else -1.0


class Transmission:
    """The motor <-> joint map of one robot description. Build with ``Transmission.from_description(desc)``."""

    def __init__(self, desc: RobotDescription) -> None:
        """Resolve every motor and joint of ``desc`` to columns (prefer ``from_description``)."""
        self.joint_names: tuple[str, ...] = desc.joint_names
        self.motor_names: tuple[str, ...] = desc.motor_names
        self.linkage: AnkleLinkage = desc.ankle
        jidx = {n: i for i, n in enumerate(self.joint_names)}
        lin_m, lin_j, scale, offset = [], [], [], []
        for i, m in enumerate(desc.motors):
            if m.role in ("direct", "slide"):
                lin_m.append(i)
                lin_j.append(jidx[m.joint])
                scale.append(m.direction * (desc.slide_ratio if m.role == "slide" else 1.0))
                offset.append(m.zero_offset)
        self._lin_m = np.array(lin_m)
        self._lin_j = np.array(lin_j)
        self._scale = np.array(scale)  # joint units per motor rad
        self._offset = np.array(offset)
        self._lin = tuple(zip(lin_m, lin_j, scale, offset))  # the same, as floats for the one-state path
        self._solver = ankle.solver(desc.ankle)
        self._shape1 = (len(self.joint_names),)
        self._limited: dict[float, AnkleLinkage] = {}  # _limits per margin (the loop asks every tick)
        feet = []
        for side in ("right", "left"):
            pair = {m.linkage_y_sign: (i, m) for i, m in enumerate(desc.motors) if m.role == "ankle" and m.side == side}
            (im, mm), (ip, mp) = pair[-1], pair[1]
            roll, pitch = desc.joint(f"{side}_foot_roll"), desc.joint(f"{side}_foot_pitch")
            feet.append(
                _Foot(
                    side,
                    jidx[roll.name],
                    jidx[pitch.name],
                    im,
                    ip,
                    _axis_sign(roll.axis, _LINKAGE_ROLL_AXIS, roll.name),
                    _axis_sign(pitch.axis, _LINKAGE_PITCH_AXIS, pitch.name),
                    float(mm.direction),
                    float(mp.direction),
                    mm.zero_offset,
                    mp.zero_offset,
                )
            )
        self._feet: tuple[_Foot, ...] = tuple(feet)
        if sorted([*lin_m, *(i for f in feet for i in (f.m_minus, f.m_plus))]) != list(range(len(self.motor_names))):
            raise ValueError("every motor must be direct, slide or one of an ankle pair")

    @classmethod
    def from_description(cls, desc: RobotDescription) -> Transmission:
        """The transmission of ``desc`` (e.g. ``slider_stack.robot.description.default()``)."""
        return cls(desc)

    # ------------------------------------------------------------------------------------------- positions etc.

    def joint_to_motor(
        self,
        pos: npt.ArrayLike,
        vel: npt.ArrayLike | None = None,
        tau: npt.ArrayLike | None = None,
        check_motor_limits: bool = True,
    ) -> MotorState:
        """Joint pos/vel/tau (joint order, (10,) or (N, 10)) -> motor angles/velocities/torques (motor order).

        Raises NonFiniteState for NaN/inf, UnreachableAnklePose where a foot pose is outside the linkage's reach
        or (``check_motor_limits``) needs a crank beyond ``ankle.motor_limits``: no such pose becomes a command.
        """
        if np.ndim(pos) == 1:
            return self._j2m_one(pos, vel, tau, check_motor_limits)
        q, single = self._rows(pos, "joint pos")
        qd = None if vel is None else self._rows(vel, "joint vel", q.shape)[0]
        tj = None if tau is None else self._rows(tau, "joint tau", q.shape)[0]
        th = np.empty_like(q)
        thd = None if qd is None else np.empty_like(q)
        tm = None if tj is None else np.empty_like(q)
        th[:, self._lin_m] = q[:, self._lin_j] / self._scale + self._offset
        if thd is not None and qd is not None:
            thd[:, self._lin_m] = qd[:, self._lin_j] / self._scale
        if tm is not None and tj is not None:
            tm[:, self._lin_m] = tj[:, self._lin_j] * self._scale
        lo, hi = self.linkage.motor_limits
        for f in self._feet:
            roll, pitch = f.s_roll * q[:, f.j_roll], f.s_pitch * q[:, f.j_pitch]
            ok = ankle.reachable(self.linkage, roll, pitch, motor_limits=False)
            if not ok.all():
                bad = int(np.argmin(ok))
                raise UnreachableAnklePose(
                    f"{f.side} foot: joint foot_roll={q[bad, f.j_roll]:.6g}, foot_pitch={q[bad, f.j_pitch]:.6g} rad "
                    f"(row {bad}, {int(np.sum(~ok))} row(s) in all) is outside the ankle linkage's reach"
                )
            psi, jac = ankle.ankle_ik_jacobian(self.linkage, roll, pitch)
            if check_motor_limits and (np.any(psi < lo) or np.any(psi > hi)):
                bad = int(np.argmax(np.any((psi < lo) | (psi > hi), -1)))
                raise UnreachableAnklePose(
                    f"{f.side} foot: roll={q[bad, f.j_roll]:.4f} pitch={q[bad, f.j_pitch]:.4f} (joint) needs cranks "
                    f"{psi[bad].round(4).tolist()} rad, outside ankle.motor_limits {list(self.linkage.motor_limits)}"
                )
            th[:, f.m_minus] = f.dir_minus * psi[:, 0] + f.off_minus
            th[:, f.m_plus] = f.dir_plus * psi[:, 1] + f.off_plus
            if thd is not None and qd is not None:  # psi_dot = J_l S qdot
                wr, wp = f.s_roll * qd[:, f.j_roll], f.s_pitch * qd[:, f.j_pitch]
                thd[:, f.m_minus] = f.dir_minus * (jac[:, 0, 0] * wr + jac[:, 0, 1] * wp)
                thd[:, f.m_plus] = f.dir_plus * (jac[:, 1, 0] * wr + jac[:, 1, 1] * wp)
            if tm is not None and tj is not None:  # tau_psi = J_l^-T S tau_joint
                tr, tp = f.s_roll * tj[:, f.j_roll], f.s_pitch * tj[:, f.j_pitch]
                t_m, t_p = _solve_t(jac, tr, tp)
                tm[:, f.m_minus] = f.dir_minus * t_m
                tm[:, f.m_plus] = f.dir_plus * t_p
        return MotorState(*(self._out(x, single) for x in (th, thd, tm)))  # type: ignore[arg-type]

    def motor_to_joint(
        self,
        pos: npt.ArrayLike,
        vel: npt.ArrayLike | None = None,
        tau: npt.ArrayLike | None = None,
        guess: npt.ArrayLike | None = None,
    ) -> JointState:
        """Motor angles/velocities/torques (motor order, (10,) or (N, 10)) -> joint pos/vel/tau (joint order).

        ``guess``: joint positions (joint order, same shape) to warm-start the ankle FK, e.g. the last solution;
        a warm start that fails is retried cold. Raises NonFiniteState for NaN/inf, AnkleFKNotConverged where
        the cranks admit no foot pose.
        """
        if np.ndim(pos) == 1:
            return self._m2j_one(pos, vel, tau, guess)
        th, single = self._rows(pos, "motor pos")
        thd = None if vel is None else self._rows(vel, "motor vel", th.shape)[0]
        tm = None if tau is None else self._rows(tau, "motor tau", th.shape)[0]
        g = None if guess is None else self._rows(guess, "guess", th.shape)[0]
        q = np.empty_like(th)
        qd = None if thd is None else np.empty_like(th)
        tj = None if tm is None else np.empty_like(th)
        q[:, self._lin_j] = (th[:, self._lin_m] - self._offset) * self._scale
        if qd is not None and thd is not None:
            qd[:, self._lin_j] = thd[:, self._lin_m] * self._scale
        if tj is not None and tm is not None:
            tj[:, self._lin_j] = tm[:, self._lin_m] / self._scale
        for f in self._feet:
            psi = np.stack(
                [f.dir_minus * (th[:, f.m_minus] - f.off_minus), f.dir_plus * (th[:, f.m_plus] - f.off_plus)], -1
            )
            g_l = None if g is None else np.stack([f.s_roll * g[:, f.j_roll], f.s_pitch * g[:, f.j_pitch]], -1)
            q_l = self._fk(psi, g_l, f.side, single)
            q[:, f.j_roll], q[:, f.j_pitch] = f.s_roll * q_l[:, 0], f.s_pitch * q_l[:, 1]
            if qd is None and tj is None:
                continue
            jac = self._jac(q_l, single)
            if qd is not None and thd is not None:  # qdot = S J_l^-1 psi_dot
                w_r, w_p = _solve(jac, f.dir_minus * thd[:, f.m_minus], f.dir_plus * thd[:, f.m_plus])
                qd[:, f.j_roll], qd[:, f.j_pitch] = f.s_roll * w_r, f.s_pitch * w_p
            if tj is not None and tm is not None:  # tau = S J_l^T tau_psi
                t_m, t_p = f.dir_minus * tm[:, f.m_minus], f.dir_plus * tm[:, f.m_plus]
                tj[:, f.j_roll] = f.s_roll * (jac[:, 0, 0] * t_m + jac[:, 1, 0] * t_p)
                tj[:, f.j_pitch] = f.s_pitch * (jac[:, 0, 1] * t_m + jac[:, 1, 1] * t_p)
        return JointState(*(self._out(x, single) for x in (q, qd, tj)))  # type: ignore[arg-type]

    def motor_torque_to_joint(self, tau: npt.ArrayLike, joint_pos: npt.ArrayLike) -> Array:
        """Motor torques (Nm, motor order) -> joint torques/forces (joint order) at known joint positions (no FK).

        tau_joint = J^T tau_motor, (10,) or (N, 10). The twin's path: the simulator knows the joint state, so the
        Jacobian is evaluated there directly. Raises NonFiniteState, UnreachableAnklePose.
        """
        q, single = self._rows(joint_pos, "joint pos")
        tm = self._rows(tau, "motor tau", q.shape)[0]
        tj = np.empty_like(q)
        tj[:, self._lin_j] = tm[:, self._lin_m] / self._scale
        for f in self._feet:
            _, j_l = self._ankle_jac(f, q)
            t_m, t_p = f.dir_minus * tm[:, f.m_minus], f.dir_plus * tm[:, f.m_plus]
            tj[:, f.j_roll] = f.s_roll * (j_l[:, 0, 0] * t_m + j_l[:, 1, 0] * t_p)
            tj[:, f.j_pitch] = f.s_pitch * (j_l[:, 0, 1] * t_m + j_l[:, 1, 1] * t_p)
        return tj[0] if single else tj

    def joint_jacobian(self, joint_pos: npt.ArrayLike) -> Array:
        """d theta_motor / d q_joint, (10, 10) or (N, 10, 10): rows in motor order, columns in joint order.

        Motor-side gains act on the joints as K_joint = J^T K_motor J; motor velocities are J qdot, joint torques
        J^T tau_motor. Raises NonFiniteState, UnreachableAnklePose (a foot outside the linkage's reach).
        """
        if np.ndim(joint_pos) == 1:
            return self._jacobian_one(joint_pos)
        q, single = self._rows(joint_pos, "joint pos")
        jac = np.zeros((q.shape[0], len(self.motor_names), len(self.joint_names)))
        jac[:, self._lin_m, self._lin_j] = 1.0 / self._scale
        for f in self._feet:
            _, j_l = self._ankle_jac(f, q)
            for r, (mi, d) in enumerate(((f.m_minus, f.dir_minus), (f.m_plus, f.dir_plus))):
                jac[:, mi, f.j_roll] = d * j_l[:, r, 0] * f.s_roll
                jac[:, mi, f.j_pitch] = d * j_l[:, r, 1] * f.s_pitch
        return jac[0] if single else jac

    # ------------------------------------------------------------------------------------------------ workspace

    def reachable(self, joint_pos: npt.ArrayLike, motor_limits: bool = True) -> Array:
        """Bool, () or (N,): both feet close the linkage and (``motor_limits``) keep their cranks within range."""
        q, single = self._rows(joint_pos, "joint pos")
        ok = np.ones(len(q), dtype=bool)
        for f in self._feet:
            link = self._limits(0.0) if motor_limits else self.linkage
            ok &= ankle.reachable(link, f.s_roll * q[:, f.j_roll], f.s_pitch * q[:, f.j_pitch], motor_limits)
        return ok[0] if single else ok

    def clip_feet(self, joint_pos: npt.ArrayLike, margin: float = 0.0) -> Array:
        """Joint positions (joint order) with each unreachable foot pulled straight toward neutral into the workspace.

        A foot already inside is untouched; one outside moves along the ray to roll = pitch = 0 to the last point
        (1e-9 of the ray) whose cranks stay ``margin`` rad inside ``ankle.motor_limits``. For goals from a policy or
        a joystick: the controller can clip instead of refusing. A batch searches the ray at 1024 points per round,
        three rounds (one vectorised IK call each); one joint vector (the 100 Hz loop) is bisected with the scalar
        IK instead (30 steps of a few microseconds, no arrays).
        """
        if isinstance(joint_pos, np.ndarray) and joint_pos.dtype == np.float64 and joint_pos.shape == self._shape1:
            # the 100 Hz loop's case: scalar IK solves, a bisection only for a foot outside
            vals = self._one(joint_pos, "joint pos")
            return self._clip_one(joint_pos, vals, self._limits(margin).motor_limits)
        q, single = self._rows(joint_pos, "joint pos")
        link = self._limits(margin)
        if single:
            return self._clip_one(q[0], q[0].tolist(), link.motor_limits)
        out = q.copy()
        grid = np.linspace(0.0, 1.0, 1025)  # lo + grid * (hi - lo); grid[0] is known inside, grid[-1] outside
        for f in self._feet:
            roll, pitch = f.s_roll * q[:, f.j_roll], f.s_pitch * q[:, f.j_pitch]
            bad = ~ankle.reachable(link, roll, pitch)
            if not bad.any():
                continue
            lo, hi = np.zeros(int(bad.sum())), np.ones(int(bad.sum()))  # lo: reachable (neutral), hi: not
            r, p = roll[bad][:, None], pitch[bad][:, None]
            rows, end = np.arange(len(lo)), len(grid) - 1
            for _ in range(3):
                t = lo[:, None] + grid[None, :] * (hi - lo)[:, None]
                inside = ankle.reachable(link, t * r, t * p)
                inside[:, 0] = True  # the last round's inside point (neutral at first)
                k = np.where(inside.all(1), end, np.argmin(inside, 1) - 1)  # last inside before the first outside
                lo, hi = t[rows, k], np.where(k < end, t[rows, np.minimum(k + 1, end)], hi)
            out[bad, f.j_roll], out[bad, f.j_pitch] = f.s_roll * lo * r[:, 0], f.s_pitch * lo * p[:, 0]
        return out[0] if single else out

    def clipped_motor_pos(self, joint_pos: npt.ArrayLike, margin: float = 0.0) -> Array:
        """``joint_to_motor(clip_feet(joint_pos, margin)).pos`` of one joint vector (the 100 Hz loop's goals),
        the same numbers: a foot inside the workspace has its cranks from the one IK solve that tested it."""
        if not (isinstance(joint_pos, np.ndarray) and joint_pos.dtype == np.float64
                and joint_pos.shape == self._shape1):
            return self.joint_to_motor(self.clip_feet(joint_pos, margin)).pos
        q = self._one(joint_pos, "joint pos")
        limits = self._limits(margin).motor_limits
        th = [0.0] * len(q)
        for f in self._feet:
            psi = self._solver.within_ik(f.s_roll * q[f.j_roll], f.s_pitch * q[f.j_pitch], limits)
            if psi is None:  # outside (margin-shrunk) reach: the clip's bisection, then the general map
                return self.joint_to_motor(self.clip_feet(joint_pos, margin)).pos
            th[f.m_minus] = f.dir_minus * psi[0] + f.off_minus
            th[f.m_plus] = f.dir_plus * psi[1] + f.off_plus
        for m, j, sc, off in self._lin:
            th[m] = q[j] / sc + off
        return np.array(th)

    def _clip_one(self, q: Array, vals: list[float], limits: tuple[float, float]) -> Array:
        """clip_feet for one joint vector (``vals``: its floats): each foot outside bisected along its ray to 1e-9
        (scalar IK, 30 steps)."""
        out = np.array(q, dtype=float)
        for f in self._feet:
            roll, pitch = f.s_roll * vals[f.j_roll], f.s_pitch * vals[f.j_pitch]
            if self._solver.within(roll, pitch, limits):
                continue
            lo, hi = 0.0, 1.0  # lo: reachable (neutral), hi: not
            while hi - lo > 1e-9:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if self._solver.within(mid * roll, mid * pitch, limits) else (lo, mid)
            out[f.j_roll], out[f.j_pitch] = f.s_roll * lo * roll, f.s_pitch * lo * pitch
        return out

    def _limits(self, margin: float) -> AnkleLinkage:
        link = self._limited.get(margin)
        if link is not None:
            return link
        lo, hi = self.linkage.motor_limits
        if not 0.0 <= margin < 0.5 * (hi - lo):
            raise ValueError(f"margin must be in [0, {0.5 * (hi - lo):.3f}) rad, got {margin}")
        link = dataclasses.replace(self.linkage, motor_limits=(lo + margin, hi - margin))
        if len(self._limited) < 16:
            self._limited[margin] = link
        return link

    # ------------------------------------------------------------------------------------------- one foot (CLI)

    def foot_motors(self, side: str) -> tuple[str, str]:
        """Names of ``side``'s two ankle motors in motor order."""
        f = self._foot(side)
        lo, hi = sorted((f.m_minus, f.m_plus))
        return self.motor_names[lo], self.motor_names[hi]

    def foot_ik(self, side: str, roll: float, pitch: float, check_motor_limits: bool = True) -> tuple[float, float]:
        """Motor angles (rad) of ``side``'s ankle motors, in motor order, for its joint foot_roll/foot_pitch (rad)."""
        f = self._foot(side)
        q = np.zeros(len(self.joint_names))
        q[f.j_roll], q[f.j_pitch] = roll, pitch
        th = self.joint_to_motor(q, check_motor_limits=check_motor_limits).pos
        lo, hi = sorted((f.m_minus, f.m_plus))
        return float(th[lo]), float(th[hi])

    def foot_fk(self, side: str, motor_a: float, motor_b: float) -> tuple[float, float]:
        """Joint (foot_roll, foot_pitch) (rad) of ``side`` from its two ankle motor angles (rad) in motor order."""
        f = self._foot(side)
        lo, hi = sorted((f.m_minus, f.m_plus))
        th = self.joint_to_motor(np.zeros(len(self.joint_names))).pos  # neutral elsewhere: any valid filler
        th[lo], th[hi] = motor_a, motor_b
        q = self.motor_to_joint(th).pos
        return float(q[f.j_roll]), float(q[f.j_pitch])

    # ------------------------------------------------------------------------ one state: plain floats, no numpy

    def _one(self, x: npt.ArrayLike, what: str) -> list[float]:
        if isinstance(x, np.ndarray) and x.dtype == np.float64 and x.shape == self._shape1:
            vals = x.tolist()
            if math.isfinite(sum(vals)):  # a NaN or inf anywhere makes the sum non-finite: the checks below
                return vals
        vals = x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]  # type: ignore[union-attr]
        if len(vals) != len(self.joint_names) or not all(isinstance(v, float) for v in vals):
            raise ValueError(f"{what}: expected {len(self.joint_names)} numbers, got {np.shape(x)}")
        if not all(math.isfinite(v) for v in vals):
            names = self.motor_names if what.startswith("motor") else self.joint_names
            bad = [n for n, v in zip(names, vals) if not math.isfinite(v)]
            raise NonFiniteState(f"{what}: NaN/inf in {bad}; it never reaches a motor")
        return vals

    def _j2m_one(
        self, pos: npt.ArrayLike, vel: npt.ArrayLike | None, tau: npt.ArrayLike | None, check: bool
    ) -> MotorState:
        q = self._one(pos, "joint pos")
        qd = None if vel is None else self._one(vel, "joint vel")
        tj = None if tau is None else self._one(tau, "joint tau")
        n = len(q)
        th, thd, tm = [0.0] * n, [0.0] * n, [0.0] * n
        for m, j, sc, off in self._lin:
            th[m] = q[j] / sc + off
            if qd is not None:
                thd[m] = qd[j] / sc
            if tj is not None:
                tm[m] = tj[j] * sc
        lo, hi = self.linkage.motor_limits
        need_jac = qd is not None or tj is not None
        for f in self._feet:
            try:
                ev = self._solver.ik_jacobian(f.s_roll * q[f.j_roll], f.s_pitch * q[f.j_pitch], need_jac)
            except UnreachableAnklePose:
                raise UnreachableAnklePose(
                    f"{f.side} foot: joint foot_roll={q[f.j_roll]:.6g}, foot_pitch={q[f.j_pitch]:.6g} rad is outside "
                    "the ankle linkage's reach (the rod cannot close the loop)"
                ) from None
            p_m, p_p = ev[0], ev[1]
            if check and not (lo <= p_m <= hi and lo <= p_p <= hi):
                raise UnreachableAnklePose(
                    f"{f.side} foot: roll={q[f.j_roll]:.4f} pitch={q[f.j_pitch]:.4f} (joint) needs cranks "
                    f"[{p_m:.4f}, {p_p:.4f}] rad, outside ankle.motor_limits {list(self.linkage.motor_limits)}"
                )
            th[f.m_minus] = f.dir_minus * p_m + f.off_minus
            th[f.m_plus] = f.dir_plus * p_p + f.off_plus
            if not need_jac:
                continue
            j00, j01, j10, j11 = ev[2:]
            if qd is not None:
                wr, wp = f.s_roll * qd[f.j_roll], f.s_pitch * qd[f.j_pitch]
                thd[f.m_minus] = f.dir_minus * (j00 * wr + j01 * wp)
                thd[f.m_plus] = f.dir_plus * (j10 * wr + j11 * wp)
            if tj is not None:  # tau_psi = J^-T S tau
                tr, tp = f.s_roll * tj[f.j_roll], f.s_pitch * tj[f.j_pitch]
                det = j00 * j11 - j01 * j10
                tm[f.m_minus] = f.dir_minus * (j11 * tr - j10 * tp) / det
                tm[f.m_plus] = f.dir_plus * (j00 * tp - j01 * tr) / det
        return MotorState(np.array(th), None if qd is None else np.array(thd), None if tj is None else np.array(tm))

    def _m2j_one(
        self, pos: npt.ArrayLike, vel: npt.ArrayLike | None, tau: npt.ArrayLike | None, guess: npt.ArrayLike | None
    ) -> JointState:
        th = self._one(pos, "motor pos")
        thd = None if vel is None else self._one(vel, "motor vel")
        tm = None if tau is None else self._one(tau, "motor tau")
        g = None if guess is None else self._one(guess, "guess")
        n = len(th)
        q, qd, tj = [0.0] * n, [0.0] * n, [0.0] * n
        for m, j, sc, off in self._lin:
            q[j] = (th[m] - off) * sc
            if thd is not None:
                qd[j] = thd[m] * sc
            if tm is not None:
                tj[j] = tm[m] / sc
        for f in self._feet:
            p_m = f.dir_minus * (th[f.m_minus] - f.off_minus)
            p_p = f.dir_plus * (th[f.m_plus] - f.off_plus)
            gs = None if g is None else (f.s_roll * g[f.j_roll], f.s_pitch * g[f.j_pitch])
            try:
                try:
                    r, p = self._solver.fk(p_m, p_p, gs)
                except AnkleFKNotConverged:
                    if gs is None:
                        raise
                    r, p = self._solver.fk(p_m, p_p)
            except AnkleFKNotConverged as e:
                raise AnkleFKNotConverged(f"{f.side} foot: {e}") from None
            q[f.j_roll], q[f.j_pitch] = f.s_roll * r, f.s_pitch * p
            if thd is None and tm is None:
                continue
            _, _, j00, j01, j10, j11 = self._solver.ik_jacobian(r, p)
            if thd is not None:  # qdot = S J^-1 psi_dot
                w_m, w_p = f.dir_minus * thd[f.m_minus], f.dir_plus * thd[f.m_plus]
                det = j00 * j11 - j01 * j10
                qd[f.j_roll] = f.s_roll * (j11 * w_m - j01 * w_p) / det
                qd[f.j_pitch] = f.s_pitch * (j00 * w_p - j10 * w_m) / det
            if tm is not None:  # tau = S J^T tau_psi
                t_m, t_p = f.dir_minus * tm[f.m_minus], f.dir_plus * tm[f.m_plus]
                tj[f.j_roll] = f.s_roll * (j00 * t_m + j10 * t_p)
                tj[f.j_pitch] = f.s_pitch * (j01 * t_m + j11 * t_p)
        return JointState(np.array(q), None if thd is None else np.array(qd), None if tm is None else np.array(tj))

    def _jacobian_one(self, joint_pos: npt.ArrayLike) -> Array:
        q = self._one(joint_pos, "joint pos")
        jac = np.zeros((len(self.motor_names), len(self.joint_names)))
        for m, j, sc, _ in self._lin:
            jac[m, j] = 1.0 / sc
        for f in self._feet:
            try:
                _, _, j00, j01, j10, j11 = self._solver.ik_jacobian(f.s_roll * q[f.j_roll], f.s_pitch * q[f.j_pitch])
            except UnreachableAnklePose:
                raise UnreachableAnklePose(
                    f"{f.side} foot: joint foot_roll={q[f.j_roll]:.6g}, foot_pitch={q[f.j_pitch]:.6g} rad is outside "
                    "the ankle linkage's reach"
                ) from None
            jac[f.m_minus, f.j_roll], jac[f.m_minus, f.j_pitch] = (
                f.dir_minus * j00 * f.s_roll,
                f.dir_minus * j01 * f.s_pitch,
            )
            jac[f.m_plus, f.j_roll], jac[f.m_plus, f.j_pitch] = (
                f.dir_plus * j10 * f.s_roll,
                f.dir_plus * j11 * f.s_pitch,
            )
        return jac

    # ------------------------------------------------------------------------------------------------ helpers

    def _foot(self, side: str) -> _Foot:
        for f in self._feet:
            if f.side == side:
                return f
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")

    def _rows(self, x: npt.ArrayLike, what: str, shape: tuple[int, ...] | None = None) -> tuple[Array, bool]:
        """x as (N, 10) float rows and whether it was one (10,) state; checks the shape and finiteness."""
        a = np.asarray(x, dtype=float)
        n = len(self.joint_names)
        if a.shape == (n,):
            a, single = a.reshape(1, n), True
        elif a.ndim == 2 and a.shape[1] == n:
            single = False
        else:
            raise ValueError(f"{what}: expected shape ({n},) or (N, {n}), got {a.shape}")
        if shape is not None and a.shape != shape:
            raise ValueError(f"{what}: shape {a.shape} does not match the positions' {shape}")
        if not np.isfinite(a).all():
            cols = sorted(set(np.nonzero(~np.isfinite(a))[1].tolist()))
            names = self.motor_names if what.startswith("motor") else self.joint_names
            raise NonFiniteState(f"{what}: NaN/inf in {[names[c] for c in cols]}; it never reaches a motor")
        return a, single

    @staticmethod
    def _out(x: Array | None, single: bool) -> Array | None:
        return None if x is None else (x[0] if single else x)

    def _fk(self, psi: Array, guess: Array | None, side: str, single: bool) -> Array:
        try:
            if single:
                gs = None if guess is None else (float(guess[0, 0]), float(guess[0, 1]))
                try:
                    return np.array([ankle.fk_scalar(self.linkage, float(psi[0, 0]), float(psi[0, 1]), gs)])
                except AnkleFKNotConverged:
                    if gs is None:
                        raise
                    return np.array([ankle.fk_scalar(self.linkage, float(psi[0, 0]), float(psi[0, 1]))])
            try:
                return ankle.ankle_fk(self.linkage, psi, guess)
            except AnkleFKNotConverged:
                if guess is None:
                    raise
                return ankle.ankle_fk(self.linkage, psi)
        except AnkleFKNotConverged as e:
            raise AnkleFKNotConverged(f"{side} foot: {e}") from None

    def _jac(self, q_l: Array, single: bool) -> Array:
        if single:
            _, _, j00, j01, j10, j11 = ankle.ik_jacobian_scalar(self.linkage, float(q_l[0, 0]), float(q_l[0, 1]))
            return np.array([[[j00, j01], [j10, j11]]])
        return ankle.ankle_ik_jacobian(self.linkage, q_l[:, 0], q_l[:, 1])[1]

    def _ankle_jac(self, f: _Foot, q: Array) -> tuple[Array, Array]:
        try:
            return ankle.ankle_ik_jacobian(self.linkage, f.s_roll * q[:, f.j_roll], f.s_pitch * q[:, f.j_pitch])
        except UnreachableAnklePose as e:
            raise UnreachableAnklePose(f"{f.side} foot: {e}") from None


def _solve(jac: Array, y0: Array, y1: Array) -> tuple[Array, Array]:
    """x = J^-1 y for stacked 2x2 J (n, 2, 2)."""
    j00, j01, j10, j11 = jac[:, 0, 0], jac[:, 0, 1], jac[:, 1, 0], jac[:, 1, 1]
    det = j00 * j11 - j01 * j10
    return (j11 * y0 - j01 * y1) / det, (j00 * y1 - j10 * y0) / det


def _solve_t(jac: Array, y0: Array, y1: Array) -> tuple[Array, Array]:
    """x = J^-T y for stacked 2x2 J (n, 2, 2)."""
    return _solve(np.swapaxes(jac, -1, -2), y0, y1)


class WarmMotorToJoint:
    """``motor_to_joint`` for a stream of states, warm-started from the previous solution (the 100 Hz loop)."""

    def __init__(self, transmission: Transmission) -> None:
        """Wrap ``transmission``; the first call starts cold."""
        self.transmission = transmission
        self._last: Array | None = None

    def __call__(
        self, pos: npt.ArrayLike, vel: npt.ArrayLike | None = None, tau: npt.ArrayLike | None = None
    ) -> JointState:
        """As ``Transmission.motor_to_joint``; remembers the joint positions for the next call."""
        last = self._last
        if last is not None and last.shape != np.shape(pos):
            last = None
        out = self.transmission.motor_to_joint(pos, vel, tau, guess=last)
        self._last = out.pos
        return out

    def reset(self) -> None:
        """Forget the last solution (next call starts cold), e.g. after the motors were disabled."""
        self._last = None


def encoder_velocity_limits(desc: RobotDescription) -> Array:
    """Largest joint speed (10,) the motors' replies can report (rad/s, m/s; joint order); inf at the ankles.

    An AK reply encodes velocity over its model's +-V range, so a faster joint reads as the range's end: +-V for a
    direct motor, +-V * slide_ratio at a slide (AK60-6: 0.36 m/s). The ankle joints mix two motors through the
    linkage, so no single per-joint bound is exact there: they are left unbounded.
    """
    limits = np.full(len(desc.joints), np.inf)
    names = desc.joint_names
    for m in desc.motors:
        if m.role == "direct":
            limits[names.index(m.joint)] = m.model.v_max
        elif m.role == "slide":
            limits[names.index(m.joint)] = m.model.v_max * desc.slide_ratio
    return limits
