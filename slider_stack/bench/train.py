"""Training speed: PPO collection + update vs env stepping alone, same config (the walk config by default).

Prints train_steps_per_s (SB3 PPO learn(), collection and update together), env_steps_per_s (the same
normalised VecEnv stepped with the untrained policy's actions, no update) and their ratio (target >= 0.6).
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from slider_stack import progress
from slider_stack.learn import config as C
from slider_stack.learn.runner import make_env, make_ppo


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--config, --task, --rollouts."""
    p.add_argument("--task", choices=("walk", "jump", "climb", "adaptive"), default="walk", help="task (default walk)")
    p.add_argument("--config", metavar="FILE", help="training config TOML (default the task's shipped one)")
    p.add_argument("--rollouts", type=int, default=10, help="PPO iterations to time (default 10: with 3 the ratio "
                   "varied 0.58-0.67 between runs on an idle 2-core machine, with 10 0.66-0.67)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Time PPO learn() and plain env stepping in one run."""
    import torch

    torch.set_num_threads(1)
    cfg = C.load(args.config, args.task)
    venv = make_env(cfg)
    model = make_ppo(cfg, venv, None)
    per_rollout = cfg.ppo.n_steps * cfg.train.num_envs
    shown = progress.bar(3, "bench train", unit="phase")
    shown.set_postfix_str("warm-up rollout")
    model.learn(per_rollout)  # warm up: first rollout and update
    shown.update()
    shown.set_postfix_str(f"PPO, {args.rollouts} rollouts")
    t0 = time.perf_counter()
    model.learn(per_rollout * args.rollouts, reset_num_timesteps=False)
    train_rate = per_rollout * args.rollouts / (time.perf_counter() - t0)
    shown.update()
    shown.set_postfix_str("env stepping")

    obs = venv.reset()
    steps = cfg.ppo.n_steps * args.rollouts
    t0 = time.perf_counter()
    for _ in range(steps):
        with torch.no_grad():
            act, _ = model.predict(obs, deterministic=False)
        obs, _, _, _ = venv.step(np.asarray(act))
    env_rate = steps * cfg.train.num_envs / (time.perf_counter() - t0)
    shown.update()
    shown.close()
    return {
        "task": cfg.train.task, "envs": cfg.train.num_envs, "n_steps": cfg.ppo.n_steps,
        "train_steps_per_s": round(train_rate, 1), "env_steps_per_s": round(env_rate, 1),
        "train_over_env": round(train_rate / env_rate, 3), "torch_threads": torch.get_num_threads(),
        "load_avg_1min": os.getloadavg()[0],
    }
