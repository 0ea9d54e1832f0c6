"""Named model parameters and batched replay of joint commands on the hung-up (base-fixed) SLIDER model.

A parameter is ``<joint>.<field>`` (one joint), ``<group>.<field>`` (both sides, tied: e.g. ``hip_pitch.kp``)
with field one of kp, kd (joint-space PD gains of the actuator), armature, damping (viscous), frictionloss
(Coulomb); or ``<body>.mass`` for a leg body (both sides, inertia scaled with the mass, as the description does).
Each simulation of the batch gets its own values through ``Batch.expand``; ``set_const`` then refreshes the
constants MuJoCo derives from masses and armature, so a simulation equals a model compiled with those values.

The motor's MIT law ``kp (q_des - q) + kd (qd_des - qd)`` is a MuJoCo position actuator fed the shifted target
``q_des + (kd / kp) qd_des``; ctrl clamping is off in this model since the shift may leave the joint range.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco.batch import Batch, SimulationError

from slider_stack.robot.description import BODIES, JOINT_FIT_FIELDS, JOINT_GROUPS, RobotDescription
from slider_stack.robot.model import BASE_BODY, ModelIndex, build_xml, index

JOINT_FIELDS = JOINT_FIT_FIELDS
LEG_BODIES = tuple(b for b in BODIES if b != "torso")
HANG_HEIGHT = 2.0  # m: base height of the hung-up robot, so the feet never reach the ground

Values = np.ndarray  # (k, P) parameter values, one row per candidate


@dataclass(frozen=True)
class Param:
    """One fitted quantity: its name, field, the joints (or leg body) it sets, and its value in the model."""

    name: str
    field: str
    joints: tuple[str, ...]
    body: str | None
    nominal: float

    @property
    def unit(self) -> str:
        """SI unit of the value, for tables (hinge units; a slide reads N/m, N s/m, kg, N s/m, N)."""
        return {"kp": "N m/rad", "kd": "N m s/rad", "armature": "kg m^2", "damping": "N m s/rad",
                "frictionloss": "N m", "mass": "kg"}[self.field]


def hung_model(desc: RobotDescription) -> mujoco.MjModel:
    """The description's model with the base welded at HANG_HEIGHT (no free joint), ctrl unclamped, converged."""
    spec = mujoco.MjSpec.from_string(build_xml(desc))
    spec.delete(spec.joint("root"))
    for key in list(spec.keys):  # the stand keyframe holds the free joint's qpos
        spec.delete(key)
    spec.body(BASE_BODY).pos = [0.0, 0.0, HANG_HEIGHT]
    # solve the joint-friction constraints to convergence: the training model's 4-iteration cap makes the
    # trajectory a non-smooth function of the parameters (jumps of ~1e-4 rad), which defeats finite differences
    spec.option.iterations, spec.option.ls_iterations, spec.option.tolerance = 50, 20, 1e-10
    for act in spec.actuators:
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec.compile()


def parse_params(names: str | Sequence[str], desc: RobotDescription,
                 model: mujoco.MjModel | None = None) -> tuple[Param, ...]:
    """Params from ``"hip_pitch.kp,right_hip_roll.kd,leg_rod.mass"``; ValueError names the valid choices."""
    items = [s.strip() for s in (names.split(",") if isinstance(names, str) else names) if s.strip()]
    if not items:
        raise ValueError("sysid: name at least one parameter, e.g. --params right_hip_pitch.kp,leg_rod.mass")
    model = model or hung_model(desc)
    idx = index(model, desc)
    out: list[Param] = []
    for item in items:
        target, _, fld = item.partition(".")
        if fld == "mass":
            if target == "torso":
                raise ValueError("sysid: torso.mass cannot be fitted: the hung-up robot's base is fixed, so the "
                                 "torso's mass does not affect the recording")
            if target not in LEG_BODIES:
                raise ValueError(f"sysid: unknown body {target!r} in {item!r}; leg bodies are {LEG_BODIES}")
            body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"right_{target}")
            out.append(Param(item, "mass", (), target, float(model.body_mass[body_id])))
            continue
        if fld not in JOINT_FIELDS:
            raise ValueError(f"sysid: unknown field {fld!r} in {item!r}; joint fields are {JOINT_FIELDS}, "
                             f"body field is 'mass' (e.g. right_hip_pitch.kp, hip_roll.kd, leg_rod.mass)")
        if target in JOINT_GROUPS:
            joints = tuple(f"{s}_{target}" for s in ("right", "left"))
        elif target in desc.joint_names:
            joints = (target,)
        else:
            raise ValueError(f"sysid: unknown joint {target!r} in {item!r}; use a joint {desc.joint_names} or a "
                             f"group {JOINT_GROUPS} (both sides, tied)")
        cols = [desc.joint_names.index(j) for j in joints]
        out.append(Param(item, fld, joints, None, float(np.mean(_field_values(model, idx, fld)[cols]))))
    names_seen = [p.name for p in out]
    dup = {n for n in names_seen if names_seen.count(n) > 1}
    if dup:
        raise ValueError(f"sysid: parameter(s) named twice: {sorted(dup)}")
    overlap = [(a.name, b.name) for i, a in enumerate(out) for b in out[i + 1:]
               if a.field == b.field and set(a.joints) & set(b.joints)]
    if overlap:
        raise ValueError(f"sysid: {overlap[0][0]} and {overlap[0][1]} set the same joint: fit one of them")
    return tuple(out)


def _field_values(model: mujoco.MjModel, idx: ModelIndex, fld: str) -> np.ndarray:
    """(10,) current values of a joint field in the description's joint order."""
    if fld == "kp":
        return model.actuator_gainprm[idx.actuator, 0].copy()
    if fld == "kd":
        return -model.actuator_biasprm[idx.actuator, 2].copy()
    return getattr(model, f"dof_{fld}")[idx.dof].copy()


class Replay:
    """Replays joint commands from an initial state, ``nsim`` candidate parameter sets at a time, in parallel.

    ``cmd_q``/``cmd_qd`` are (T, 10) joint targets at ticks ``dt`` apart (held for ``dt / physics_dt``
    physics steps); ``simulate(values)`` returns the joint positions (k, T, 10) at the ticks, description order.
    """

    def __init__(self, desc: RobotDescription, params: Sequence[Param], dt: float, cmd_q: np.ndarray,
                 cmd_qd: np.ndarray, q0: np.ndarray, qd0: np.ndarray, nsim: int, nthread: int = 0) -> None:
        self.model = hung_model(desc)
        self.idx = index(self.model, desc)
        self.desc, self.params = desc, tuple(params)
        ratio = dt / self.model.opt.timestep
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"sysid: the recording's tick {dt * 1e3:.3f} ms is not a whole number of physics "
                             f"steps ({self.model.opt.timestep * 1e3:.3f} ms)")
        self.substeps = int(round(ratio))
        self.cmd_q, self.cmd_qd = np.asarray(cmd_q, float), np.asarray(cmd_qd, float)
        self.q0, self.qd0 = np.asarray(q0, float), np.asarray(qd0, float)
        self.nsim = int(nsim)
        self.batch = Batch(self.model, self.nsim, nthread)
        self.rollouts = 0  # how many simulations have been run: the cost measure of every estimator
        fields = {"kp": ("actuator_gainprm", "actuator_biasprm"), "kd": ("actuator_biasprm",),
                  "mass": ("body_mass", "body_inertia")}
        for p in self.params:
            for f in fields.get(p.field, (f"dof_{p.field}",)):
                self.batch.expand(f)
        self._kp0 = _field_values(self.model, self.idx, "kp")
        self._kd0 = _field_values(self.model, self.idx, "kd")

    def _apply(self, ids: np.ndarray, values: Values) -> tuple[np.ndarray, np.ndarray]:
        """Write candidate values into simulations ``ids``; return their per-joint (k, 10) kp and kd."""
        k = ids.size
        kp, kd = np.tile(self._kp0, (k, 1)), np.tile(self._kd0, (k, 1))
        names = self.desc.joint_names
        for col, p in enumerate(self.params):
            v = values[:, col]
            if p.field == "mass":
                for side in ("right", "left"):
                    b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{p.body}")
                    m0 = self.model.body_mass[b]
                    self.batch.expand("body_mass")[ids, b] = v
                    self.batch.expand("body_inertia")[ids, b] = self.model.body_inertia[b] * (v / m0)[:, None]
                continue
            for j in p.joints:
                c = names.index(j)
                a, d = self.idx.actuator[c], self.idx.dof[c]
                if p.field == "kp":
                    self.batch.expand("actuator_gainprm")[ids, a, 0] = v
                    self.batch.expand("actuator_biasprm")[ids, a, 1] = -v
                    kp[:, c] = v
                elif p.field == "kd":
                    self.batch.expand("actuator_biasprm")[ids, a, 2] = -v
                    kd[:, c] = v
                else:
                    self.batch.expand(f"dof_{p.field}")[ids, d] = v
        return kp, kd

    def simulate(self, values: Values, velocities: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Joint positions (k, T, 10) at the ticks for k <= nsim candidates (and velocities if asked)."""
        values = np.atleast_2d(np.asarray(values, float))
        k = values.shape[0]
        if values.shape[1] != len(self.params) or not 0 < k <= self.nsim:
            raise ValueError(f"sysid: values must be (k <= {self.nsim}, {len(self.params)}), got {values.shape}")
        ids = np.arange(k, dtype=np.int32)
        kp, kd = self._apply(ids, values)
        self.batch.set_const(ids)
        self.batch.reset(ids)
        self.batch.bind("qpos")[ids[:, None], self.idx.qpos[None, :]] = self.q0
        self.batch.bind("qvel")[ids[:, None], self.idx.dof[None, :]] = self.qd0
        target = self.cmd_q[None, :-1, :] + (kd / kp)[:, None, :] * self.cmd_qd[None, :-1, :]  # (k, T-1, 10)
        ctrl = np.zeros((k, target.shape[1], self.model.nu))
        ctrl[:, :, self.idx.actuator] = target
        ctrl = np.repeat(ctrl, self.substeps, axis=1)
        record = ("qpos", "qvel") if velocities else ("qpos",)
        out = {r: np.empty((k, ctrl.shape[1], self.model.nq)) for r in record}
        try:
            self.batch.rollout(ctrl.shape[1], ctrl, record=record, ids=ids, out=out)
        except SimulationError as e:  # those candidates blew up: their trajectories are unusable, not the fit
            for r in record:
                out[r][e.ids] = np.nan
        self.rollouts += k
        ticks = np.arange(1, self.cmd_q.shape[0]) * self.substeps - 1
        q = np.concatenate([np.tile(self.q0, (k, 1, 1)), out["qpos"][:, ticks][:, :, self.idx.qpos]], axis=1)
        if not velocities:
            return q
        qd = np.concatenate([np.tile(self.qd0, (k, 1, 1)), out["qvel"][:, ticks][:, :, self.idx.dof]], axis=1)
        return q, qd


def nominal_values(params: Sequence[Param]) -> np.ndarray:
    """(P,) the parameters' values in the description's model."""
    return np.array([p.nominal for p in params])
