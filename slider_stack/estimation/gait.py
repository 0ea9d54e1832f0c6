"""A scripted stepping gait for the estimator harness, until the trained walking policy exists.

Joint-space sinusoids: the slides lift alternate feet, the hip pitches swing the lifted leg forward and the stance
leg back, the hip rolls sway the hips over the stance foot, and the ankles keep the soles parallel to the torso.
Open loop, SLIDER falls within a few steps (it has no passive balance), so the gait comes with a soft torso
support applied as an external wrench (`xfrc_applied`): an attitude spring-damper (roll, pitch, yaw to zero) and a
weak horizontal spring-damper that pulls the hips over the midpoint between the feet. The support carries no
weight and does not drag the robot: it moves forward only because its feet step forward. The harness reports the
mean support force so a reader can judge how much help it gave.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np
import numpy.typing as npt

from slider_stack.robot.description import RobotDescription, default
from slider_stack.robot.model import ModelIndex

Array = npt.NDArray[np.float64]


class Controller(Protocol):
    """Anything that drives the simulated robot: the scripted gait now, an ONNX policy runner later."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Prepare an episode (randomise its own parameters from rng)."""

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write data.ctrl (description's joint order via the actuator index) and any support before mj_step."""

    def contact_prior(self, t: float) -> Array | None:
        """Expected contact (2,) in [0, 1] (right, left) from the gait clock at time t (s), or None."""


@dataclass(frozen=True)
class GaitConfig:
    """Stepping gait: period (s), hip-pitch swing (rad), slide lift (m), hip-roll sway (rad), ramp-in (s)."""

    period: float = 0.8
    swing: float = 0.1
    lift: float = 0.04
    sway: float = 0.05
    ramp: float = 1.0
    attitude_kp: float = 100.0  # Nm/rad on torso roll, pitch, yaw
    attitude_kd: float = 10.0  # Nm s/rad
    hip_kp: float = 200.0  # N/m pulling the hips over the feet midpoint, horizontal only
    hip_kd: float = 40.0  # N s/m on the rate of that offset
    hip_offset: float = -0.04  # m: hips this far behind the feet midpoint at rest (the COM sits behind the hips)
    randomise: float = 0.15  # relative spread of period, swing, lift and sway per episode

    def __post_init__(self) -> None:
        if self.period <= 0 or self.ramp < 0:
            raise ValueError("GaitConfig: period must be > 0 s and ramp >= 0 s")
        if not 0 <= self.randomise < 1:
            raise ValueError("GaitConfig: randomise must lie in [0, 1)")


@dataclass
class ScriptedGait:
    """The scripted stepping gait with its soft torso support (see the module docstring)."""

    index: ModelIndex
    desc: RobotDescription = field(default_factory=default)
    config: GaitConfig = field(default_factory=GaitConfig)

    def __post_init__(self) -> None:
        self._nominal = np.array(self.desc.nominal_pose)
        self._lower = np.array(self.desc.joint_lower)
        self._upper = np.array(self.desc.joint_upper)
        self._cfg = self.config
        self._prev_offset: Array | None = None
        self.support_force_sum = 0.0
        self.support_steps = 0

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Draw this episode's period, swing, lift and sway around the configured ones."""
        c = self.config
        k = 1.0 + c.randomise * rng.uniform(-1.0, 1.0, size=4)
        self._cfg = GaitConfig(**{**c.__dict__, "period": c.period * k[0], "swing": c.swing * k[1],
                                  "lift": c.lift * k[2], "sway": c.sway * k[3], "randomise": 0.0})
        self._prev_offset = None
        self.support_force_sum = 0.0
        self.support_steps = 0

    def targets(self, t: float) -> Array:
        """Joint position targets (10,) in the description's order at time t (s)."""
        c = self._cfg
        ramp = 1.0 if c.ramp == 0 else min(1.0, t / c.ramp)
        phase = 2.0 * math.pi * t / c.period
        s, co = math.sin(phase), math.cos(phase)
        q = self._nominal.copy()
        # right leg swings (lifted) while sin > 0, left while sin < 0; swing moves the lifted foot forward
        forward_r, forward_l = -c.swing * co * ramp, c.swing * co * ramp
        q[1] = self._nominal[1] - forward_r  # right pitch axis +y: positive moves the foot back
        q[6] = self._nominal[6] + forward_l  # left pitch axis -y: positive moves the foot forward
        q[2] += c.lift * max(0.0, s) * ramp
        q[7] += c.lift * max(0.0, -s) * ramp
        q[0] = q[5] = c.sway * s * ramp
        q[3], q[8] = q[0], q[5]  # foot roll undoes hip roll (opposite axes): soles stay level
        q[4], q[9] = -q[1], -q[6]  # foot pitch undoes hip pitch (same axes)
        return np.clip(q, self._lower, self._upper)

    def contact_prior(self, t: float) -> Array:
        """Expected contact (right, left) in [0, 1]: 0 at the top of that foot's lift, 1 when it is down."""
        c = self._cfg
        s = math.sin(2.0 * math.pi * t / c.period)
        if t < c.ramp * 0.5:
            return np.ones(2)
        return np.array([1.0 - max(0.0, s) ** 0.5, 1.0 - max(0.0, -s) ** 0.5])

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Set the joint targets and the soft torso support wrench for the next physics step."""
        c = self._cfg
        data.ctrl[self.index.actuator] = self.targets(float(data.time))
        base = self.index.base_body
        rot = data.xmat[base].reshape(3, 3)
        tilt = 0.5 * np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
        omega = data.cvel[base][:3]  # world-frame angular velocity
        feet = data.xpos[self.index.foot_bodies]
        offset = feet[:, :2].mean(axis=0) + np.array([c.hip_offset, 0.0]) - data.xpos[base][:2]
        rate = np.zeros(2) if self._prev_offset is None else (offset - self._prev_offset) / model.opt.timestep
        self._prev_offset = offset
        force = c.hip_kp * offset + c.hip_kd * rate
        data.xfrc_applied[base, :2] = force
        data.xfrc_applied[base, 2] = 0.0
        data.xfrc_applied[base, 3:6] = -c.attitude_kp * tilt - c.attitude_kd * omega
        self.support_force_sum += float(np.hypot(*force))
        self.support_steps += 1

    @property
    def mean_support_force(self) -> float:
        """Mean horizontal support force (N) over the episode so far."""
        return self.support_force_sum / max(1, self.support_steps)


@dataclass
class Standing:
    """Holds the nominal pose, no support: the robot stands on its joint PD (for the standing-still checks)."""

    index: ModelIndex
    desc: RobotDescription = field(default_factory=default)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Nothing to randomise."""

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Nominal joint targets."""
        data.ctrl[self.index.actuator] = self.desc.nominal_pose

    def contact_prior(self, t: float) -> Array:
        """Both feet down."""
        return np.ones(2)
