"""The loop's policy stage, in the shape of issue 19 part A's ``PolicyCore.step(inputs, state) -> (targets, state)``.

Until ``slider_stack.policy`` lands this is the ONE adapter onto what the policy node runs today: the ONNX file's
metadata (joint order, nominal pose, action scales, history, gait period), ``sim.observation``'s frame, history
and observation, and the node's decode (``nominal + action_scale * scale * clip(a, -1, 1)`` inside the joint
limits, slides only with ``lock_to_slides``). Replace this module by ``PolicyCore`` when part A is merged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PolicyInputs:
    """One step's inputs: measurement time (s), torso quat (w x y z), gyro (rad/s, body), world velocity (m/s),
    height (m), joints q, qd (10,) in the description's order, v_ref (2,) m/s, whether the operator enabled."""

    t: float
    quat: Array
    gyro: Array
    velocity_world: Array
    height: float
    q: Array
    qd: Array
    v_ref: Array
    enabled: bool


@dataclass(frozen=True)
class PolicyState:
    """The observation history (None: the next step starts a walk) and the gait clock's start (s)."""

    history: Array | None = None
    t0: float = math.nan
    skipped_nonfinite: int = 0


class PolicyStage:
    """Gating, observation, ONNX call and decode for one robot (what ``nodes/policy.py`` does per step)."""

    def __init__(self, path: str, desc: Any, action_scale: float = 0.75) -> None:
        from slider_stack.learn.runtime import OnnxPolicy
        from slider_stack.sim import observation as O

        self.O = O
        self.policy = OnnxPolicy(path)
        meta = self.policy.metadata
        names = tuple(meta.get("joint_names", desc.joint_names))
        if names != desc.joint_names:
            raise ValueError(f"{path} was trained for joints {list(names)}, the robot description has "
                             f"{list(desc.joint_names)}")
        if not 0.0 < action_scale <= 1.5:
            raise ValueError(f"action_scale must be in (0, 1.5], got {action_scale}")
        self.nominal = np.array(meta.get("nominal_pose", desc.nominal_pose), dtype=float)
        self.scales = np.array(meta["action_scale"], dtype=float) * action_scale
        self.history = int(meta.get("history", 3))
        self.gait_period = float(meta.get("gait_period_s", 0.8))
        self.rate_hz = float(meta.get("policy_rate_hz", desc.policy_rate_hz))
        self.slides_only = bool(meta.get("lock_to_slides", False))
        self.slide_mask = np.array([j.group == "slide" for j in desc.joints])
        self.lower, self.upper = np.array(desc.joint_lower), np.array(desc.joint_upper)
        if O.observation_size(self.history) != self.policy.obs_size:
            raise ValueError(f"{path}: observation size {self.policy.obs_size} does not match history "
                             f"{self.history} ({O.observation_size(self.history)})")

    def step(self, inputs: PolicyInputs, state: PolicyState) -> tuple[Array | None, PolicyState]:
        """Joint targets (10,) for these inputs (None: disabled or a non-finite step; the history restarts)."""
        O = self.O
        if not inputs.enabled:
            return None, PolicyState(None, math.nan, state.skipped_nonfinite)
        frame = O.state_frame(inputs.quat, inputs.gyro, inputs.velocity_world, inputs.height, inputs.q, inputs.qd,
                              self.nominal)
        if state.history is None:
            hist, t0 = O.initial_history(frame, self.history), inputs.t
        else:
            hist, t0 = O.push_history(state.history, frame), state.t0
        obs = O.observation(hist, inputs.v_ref, inputs.t - t0, self.gait_period)
        action = self.policy(obs)
        if not (np.all(np.isfinite(action)) and np.all(np.isfinite(obs))):
            return None, PolicyState(None, math.nan, state.skipped_nonfinite + 1)
        a = np.clip(action, -1.0, 1.0)
        if self.slides_only:
            a = np.where(self.slide_mask, a, 0.0)
        return np.clip(self.nominal + self.scales * a, self.lower, self.upper), PolicyState(hist, t0,
                                                                                            state.skipped_nonfinite)
