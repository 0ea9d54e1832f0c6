"""Env speed: batched env vs raw mujoco.batch physics vs one Gymnasium env per process (SB3 SubprocVecEnv).

Prints batch_steps_per_s (policy steps/s over all robots, randomisation on), raw_physics_steps_per_s (the same
model and substeps on mujoco.batch, no env logic), env_over_raw, baseline_steps_per_s (the report's style: one
gym env per process under SubprocVecEnv, one process per core) and batch_over_baseline, measured in one run.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

import slider_stack
from slider_stack import progress
from slider_stack.sim.config import task_preset


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--envs, --steps, --nthread, --baseline-procs."""
    p.add_argument("--envs", type=int, default=128, help="robots in the batch (default 128)")
    p.add_argument("--steps", type=int, default=100, help="policy steps per measurement (default 100)")
    p.add_argument("--nthread", type=int, default=0, help="batch threads (default 0: one per core)")
    p.add_argument("--baseline-procs", type=int, default=0, help="SubprocVecEnv processes (default: cores)")


def _rate(fn: Any, steps: int, per_step: int) -> float:
    fn()  # warm up
    t0 = time.perf_counter()
    for _ in range(steps):
        fn()
    return steps * per_step / (time.perf_counter() - t0)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure the three rates in one process run."""
    import mujoco
    import mujoco.batch

    from slider_stack.sim.core import BatchedEnv

    cores = os.cpu_count() or 1
    nthread = args.nthread or cores
    n, steps = args.envs, args.steps
    shown = progress.bar(3, "bench env", unit="phase")
    shown.set_postfix_str("batched env")
    env = BatchedEnv(task_preset("walk"), list(range(n)), nthread=nthread)
    env.reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.3, 0.3, (n, 10))
    batch_rate = _rate(lambda: env.step(acts), steps, n)

    shown.update()
    shown.set_postfix_str("raw mujoco.batch")
    raw = mujoco.batch.Batch(env.model, nsim=n, nthread=nthread)
    raw.reset(keyframe=env.key_stand)
    ctrl = raw.bind("ctrl")
    targets = env.targets(acts)

    def raw_step() -> None:
        ctrl[:] = targets
        raw.step(nstep=env.substeps)

    raw_rate = _rate(raw_step, steps, n)

    shown.update()
    shown.set_postfix_str("SubprocVecEnv")
    procs = args.baseline_procs or cores
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def make() -> Any:
        import gymnasium as gym

        return gym.make("slider_stack:Slider-Walk-v0")

    venv = SubprocVecEnv([make for _ in range(procs)])
    venv.reset()
    pacts = rng.uniform(-0.3, 0.3, (procs, 10)).astype(np.float32)
    base_steps = max(steps * 4, 50)
    base_rate = _rate(lambda: venv.step(pacts), base_steps, procs)
    venv.close()
    shown.update()
    shown.close()
    return {
        "envs": n, "nthread": nthread, "substeps": env.substeps,
        "batch_steps_per_s": round(batch_rate, 1),
        "raw_physics_steps_per_s": round(raw_rate, 1),
        "env_over_raw": round(batch_rate / raw_rate, 3),
        "baseline_procs": procs,
        "baseline_steps_per_s": round(base_rate, 1),
        "batch_over_baseline": round(batch_rate / base_rate, 2),
        "load_avg_1min": os.getloadavg()[0],
    }
