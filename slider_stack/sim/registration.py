"""Register the Gymnasium ids (entry points are strings: registering imports no MuJoCo)."""

from __future__ import annotations

ENV_IDS = {"Slider-Walk-v0": "walk", "Slider-Jump-v0": "jump", "Slider-Climb-v0": "climb",
           "Slider-Adaptive-v0": "adaptive"}


def register_envs() -> None:
    """Register Slider-Walk-v0, Slider-Jump-v0, Slider-Climb-v0 and Slider-Adaptive-v0 (idempotent)."""
    import gymnasium as gym

    for env_id, task in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        # the core ends episodes itself (truncated at cfg.episode_s), so no TimeLimit wrapper is added
        gym.register(env_id, entry_point="slider_stack.sim.gym_env:SliderEnv", kwargs={"task": task})
