"""Validation sweep speed: a slope sweep as one batch (a model per robot) vs the same trials one robot at a time.

Runs ``--angles`` x ``--trials`` slope trials (short ramps, standing policy unless --policy) both ways in one run
and prints batch_s, sequential_s, batch_over_sequential (speed-up) and identical (robot i of the batch and a
one-robot run seeded alike give the same result).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from slider_stack.eval.common import policy_env_config
from slider_stack.learn.runtime import OnnxPolicy


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--angles, --trials, --policy."""
    p.add_argument("--angles", type=float, nargs="+", default=[5.0, 10.0, 15.0, 20.0], help="slope angles, deg")
    p.add_argument("--trials", type=int, default=4, help="trials per angle (default 4)")
    p.add_argument("--policy", metavar="FILE", help="ONNX policy (default: zero actions, the robot stands)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Time the sweep batched and sequentially, and compare their per-robot results."""
    from slider_stack.eval.course import CourseProtocol
    from slider_stack.eval.slope import slope_sweep

    if args.policy:
        policy: Any = OnnxPolicy(args.policy)
        cfg = policy_env_config(args.policy, policy.metadata)
    else:
        def policy(obs: np.ndarray) -> np.ndarray:
            return np.zeros((len(obs), 10))

        cfg = policy_env_config(None)
    pr = CourseProtocol(time_factor=1.0)
    kw: dict[str, Any] = {"ramp_length": 0.5, "protocol": pr, "cfg": cfg}
    seed = 40_000
    t0 = time.perf_counter()
    batch = slope_sweep(policy, args.angles, args.trials, seed, **kw)
    batch_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    progress = []
    for i, a in enumerate(sorted(args.angles)):
        for j in range(args.trials):
            one = slope_sweep(policy, (a,), 1, seed + i * args.trials + j, **kw)
            progress.append(one["mean_max_progress_m"][0])
    sequential_s = time.perf_counter() - t0
    per_angle = np.array(progress).reshape(len(args.angles), args.trials).mean(1)
    return {
        "robots": batch["robots"], "trial_s": batch["time_limit_s"],
        "batch_s": batch_s, "sequential_s": sequential_s, "batch_over_sequential": sequential_s / batch_s,
        "identical": bool(np.allclose(per_angle, batch["mean_max_progress_m"], rtol=0, atol=1e-12)),
    }
