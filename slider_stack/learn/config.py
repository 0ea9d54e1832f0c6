"""Training configuration, loaded from a TOML file: [train] run settings, [ppo] hyper-parameters, [env] overrides.

``[env]`` holds overrides of the task preset (``slider_stack.sim.config.task_preset``): reward scales, action
scales and gains, randomisation ranges, curriculum stages. Unknown keys anywhere are errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from slider_stack import config as C
from slider_stack.sim.config import EnvConfig, TaskName, task_preset


@dataclass(frozen=True)
class PPOConfig:
    """Stable-Baselines3 PPO hyper-parameters and the MLP (same net for policy and value)."""

    n_steps: int = 64
    batch_size: int = 4096
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 1.0
    target_kl: float = 0.0  # 0: none
    log_std_init: float = -1.0
    # a fine-tune (--init) resets the loaded policy's action noise to this log std (None: keep the source's);
    # a converged run's noise is small, and a new skill needs exploration again
    reset_log_std: float | None = None
    # a new run's (or fine-tune's) action noise on the outputs after the joint actions (step frequency,
    # stiffness) as a log std (None: as the joints'); the clock integrates the frequency, so per-step noise of
    # the joints' size barely moves the phase and the policy never tries another frequency
    extra_log_std: float | None = None
    net_arch: tuple[int, ...] = (256, 128)
    activation: str = "elu"
    norm_reward: bool = True
    clip_obs: float = 10.0


@dataclass(frozen=True)
class RunConfig:
    """Run settings: envs, threads, seed, steps, checkpoint/eval cadence (env steps)."""

    task: TaskName = "walk"
    num_envs: int = 128
    nthread: int = 1
    seed: int = 0
    steps: int = 10_000_000
    checkpoint_every: int = 500_000
    eval_every: int = 500_000
    eval_episodes: int = 100
    eval_screen_episodes: int = 24  # a checkpoint gets the full eval_episodes only if it passes this screen
    eval_after: int = 0  # first env step count at which checkpoints are evaluated


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs."""

    train: RunConfig = field(default_factory=RunConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    env: EnvConfig = field(default_factory=EnvConfig)


def from_dict(raw: Mapping[str, Any], source: str = "train config") -> TrainConfig:
    """TrainConfig from the parsed TOML mapping (the one config loader: unknown keys and wrong types refused,
    naming ``source`` and the dotted key); ``[env]`` overrides the ``[train]`` task's preset."""
    if not isinstance(raw, Mapping):
        raise C.ConfigError(source, "", "must be a table/mapping")
    C.check_keys(raw, ("train", "ppo", "env"), source)
    run = C.parse(RunConfig, raw.get("train", {}), source, "train")
    env_raw = dict(raw.get("env", {})) if isinstance(raw.get("env", {}), Mapping) else raw["env"]
    if isinstance(env_raw, dict):
        env_raw.setdefault("task", run.task)
        if env_raw["task"] != run.task:
            raise C.ConfigError(source, "env.task", f"{env_raw['task']!r} differs from [train] task {run.task!r}")
    env = EnvConfig.from_dict(env_raw, task_preset(run.task), source, "env")
    return TrainConfig(run, C.parse(PPOConfig, raw.get("ppo", {}), source, "ppo"), env)


def load(path: str | Path | None = None, task: str = "walk") -> TrainConfig:
    """Load a config file (default: the shipped ``learn/configs/<task>.toml``); ``extends = "parent.toml"`` (relative
    to the file) takes the parent's values and states only what changes."""
    if path is None:
        p = Path(str(resources.files("slider_stack.learn").joinpath(f"configs/{task}.toml")))
    else:
        p = Path(path)
        if not p.is_file() and not p.is_dir():
            raise FileNotFoundError(f"no config file {p}")
    return from_dict(C.read(p), str(p))
