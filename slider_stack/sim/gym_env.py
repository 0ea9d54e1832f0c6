"""Gymnasium adapter: one SLIDER robot (the batched core with N = 1), registered as Slider-Walk/Jump/Climb-v0."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from slider_stack.robot.description import RobotDescription
from slider_stack.sim.config import EnvConfig, task_preset
from slider_stack.sim.core import BatchedEnv
from slider_stack.sim.vec_env import spaces


class SliderEnv(gym.Env):
    """One robot; ``reset(seed=s)`` makes it the twin of robot i of a batch seeded s - i (same transitions)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, task: str = "walk", cfg: EnvConfig | None = None, desc: RobotDescription | None = None,
                 render_mode: str | None = None) -> None:
        self.cfg = cfg or task_preset(task)
        self.desc = desc
        self.core = BatchedEnv(self.cfg, [0], desc)
        self.observation_space, self.action_space = spaces(self.core.obs_size, self.core.action_size)
        self.render_mode = render_mode
        self._pending: np.ndarray | None = None
        self._renderer: Any = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode (seed: re-seed the robot's generator)."""
        super().reset(seed=seed)
        if seed is not None:
            self.core.rngs = [np.random.default_rng(seed)]
            self._pending = None
            self.core.needs_reset = True
        if self._pending is not None:  # the core already reset this robot when its last episode ended
            obs, self._pending = self._pending, None
            return obs, {}
        return self.core.reset()[0], {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One policy step; info holds every scaled reward term."""
        r = self.core.step(np.asarray(action, dtype=np.float64).reshape(1, self.core.action_size))
        info = {k: float(v[0]) for k, v in r.info.items()}
        done = bool(r.terminated[0] or r.truncated[0])
        if done:
            self._pending = r.obs[0]
            return r.terminal_obs[0], float(r.reward[0]), bool(r.terminated[0]), bool(r.truncated[0]), info
        return r.obs[0], float(r.reward[0]), False, False, info

    def render(self) -> np.ndarray | None:
        """An RGB frame from the tracking camera (render_mode rgb_array)."""
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.core.model, 480, 640)
        data = self.core.batch.get_data(0)
        mujoco.mj_forward(self.core.model, data)
        self._renderer.update_scene(data, camera="track")
        return self._renderer.render()

    def close(self) -> None:
        """Free the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
