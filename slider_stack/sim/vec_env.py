"""Stable-Baselines3 ``VecEnv`` over the batched core (no subprocesses: one ``mujoco.batch`` steps every robot).

Contract (SB3's): ``step_wait`` returns (obs, rewards, dones, infos); a robot whose episode ended is reset at
once, its returned obs is the new episode's first, and its info holds ``terminal_observation`` (the obs it ended
with) and ``TimeLimit.truncated`` (True when the 20 s limit ended it, not a fall). Each info also carries every
scaled reward term (``reward/<name>``), the curriculum ``stage``, and at episode end ``episode`` = {r, l}.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from slider_stack.robot.description import RobotDescription
from slider_stack.sim.config import EnvConfig
from slider_stack.sim.core import BatchedEnv


def spaces(obs_size: int, action_size: int = 10) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """Observation and action spaces of the env (actions are normalised joint targets in [-1, 1], then the
    policy spec's extra outputs, also in [-1, 1])."""
    obs = gym.spaces.Box(-np.inf, np.inf, (obs_size,), np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (action_size,), np.float32)
    return obs, act


class SliderVecEnv(VecEnv):
    """N SLIDER robots as one SB3 VecEnv; robot i is seeded ``seed + i``."""

    def __init__(self, cfg: EnvConfig, num_envs: int, seed: int = 0, desc: RobotDescription | None = None,
                 nthread: int = 1) -> None:
        self.core = BatchedEnv(cfg, [seed + i for i in range(num_envs)], desc, nthread)
        obs_space, act_space = spaces(self.core.obs_size, self.core.action_size)
        self.render_mode = None
        super().__init__(num_envs, obs_space, act_space)
        self._actions: np.ndarray | None = None
        self.total_steps = 0
        self.last_info: dict[str, np.ndarray] = {}

    def reset(self) -> np.ndarray:
        """Reset every robot; obs (N, D)."""
        return self.core.reset()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions for step_wait."""
        self._actions = np.asarray(actions).reshape(self.num_envs, self.core.action_size)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Step every robot (see the module docstring for the info contract)."""
        if self._actions is None:
            raise RuntimeError("step_async must come before step_wait")
        r = self.core.step(self._actions)
        self.last_info = r.info
        self._actions = None
        self.total_steps += self.num_envs
        dones = r.terminated | r.truncated
        keys = list(r.info)
        infos: list[dict[str, Any]] = [{k: float(r.info[k][i]) for k in keys} for i in range(self.num_envs)]
        for i in np.where(dones)[0]:
            infos[i]["terminal_observation"] = r.terminal_obs[i]
            infos[i]["TimeLimit.truncated"] = bool(r.truncated[i])
            infos[i]["episode"] = {"r": float(r.info["episode_return"][i]), "l": int(r.info["episode_length"][i])}
        return r.obs, r.reward.astype(np.float32), dones, infos

    def set_stage(self, stage: int) -> None:
        """Switch the curriculum stage (a terrain change resets every robot)."""
        rebuild = self.core.terrain
        self.core.set_stage(stage)
        if self.core.terrain is not rebuild:
            self.core.reset()

    def close(self) -> None:
        """Nothing to release (the batch is freed with the object)."""

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        """Re-seed robot i with seed + i (takes effect at each robot's next reset)."""
        if seed is None:
            return [None] * self.num_envs
        self.core.rngs = [np.random.default_rng(seed + i) for i in range(self.num_envs)]
        return [seed + i for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The core's attribute, once per selected robot."""
        return [getattr(self.core, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute of the core (shared by every robot)."""
        setattr(self.core, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list:
        """Call a core method once, returned once per selected robot."""
        out = getattr(self.core, method_name)(*method_args, **method_kwargs)
        return [out] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        """No robot is wrapped by a gymnasium wrapper."""
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices: Any) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
