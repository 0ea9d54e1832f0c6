"""`slider eval track --via twin`: the walking criterion through the deployed stack on the twin, beside the sim.

The training simulator's ``eval.track`` (batched, joint-space PD, true state) and the same criterion measured on
twin walks (estimated state, quantised CAN, real latency, the policy node's action scale) at the same v_ref: the
difference is the sim-to-twin gap. Twin walks run in real time, one after another (20 s each by default).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from slider_stack.eval.track import WALK_TOL_MPS


def twin_criterion(summaries: Sequence[dict[str, Any]], tol: float = WALK_TOL_MPS) -> dict[str, Any]:
    """The walking criterion over twin walk summaries: fall rate, mean velocity error of the runs without a fall,
    success rate (no fall and error <= tol), covered fraction of the commanded distance, worst loop p99."""
    n = len(summaries)
    if n == 0:
        raise ValueError("twin_criterion needs at least one walk summary")
    fell = np.array([s.get("falls", 0) > 0 for s in summaries])
    err = np.array([s.get("mean_vx_err_mps", math.nan) for s in summaries], dtype=float)
    ok_err = err[~fell & np.isfinite(err)]
    ratio = [s["distance_m"] / s["commanded_distance_m"] for s in summaries
             if s.get("commanded_distance_m") and math.isfinite(s.get("distance_m", math.nan))]
    loops = [s["loop_us_p99"] for s in summaries if s.get("loop_us_p99") is not None]
    misses = [s["missed_deadlines"] for s in summaries if s.get("missed_deadlines") is not None]
    return {
        "episodes": n,
        "fall_rate": float(fell.mean()),
        "mean_vx_err_mps": float(ok_err.mean()) if len(ok_err) else math.nan,
        "success_rate": float(np.mean(~fell & (np.nan_to_num(err, nan=np.inf) <= tol))),
        "distance_ratio": float(np.mean(ratio)) if ratio else math.nan,
        "loop_us_p99_max": float(max(loops)) if loops else None,
        "missed_deadlines": int(sum(misses)) if misses else None,
    }


def track_via_twin(args: argparse.Namespace) -> dict[str, Any]:
    """Both criteria for `slider eval track` arguments (plus --twin-episodes); the JSON-able result."""
    from slider_stack import progress
    from slider_stack.eval.track import track, walking
    from slider_stack.learn.runtime import OnnxPolicy
    from slider_stack.robot.commands import description_from_args
    from slider_stack.twin.walk import WalkConfig, walk

    randomise = not args.no_randomise
    sim = track(OnnxPolicy(args.policy), args.vx, args.vy, args.episodes, args.seed, randomise, args.seconds,
                args.window, desc=description_from_args(args))
    sim["walking"] = walking(sim)
    runs = []
    say = progress.note if args.json else progress.say  # --json: stdout holds the one JSON line only
    for i in progress.track(range(args.twin_episodes), "twin walks (real time)", unit="walk"):
        s = walk(WalkConfig(seconds=args.seconds, vx=args.vx, policy=args.policy, randomise=randomise,
                            seed=args.seed + i, robot=getattr(args, "robot", None), window_s=args.window, quiet=True))
        runs.append(s)
        say(f"twin walk {i + 1}/{args.twin_episodes}: falls {s['falls']}, distance {s['distance_m']:.2f} of "
            f"{s['commanded_distance_m']:.2f} m, vx err {s['mean_vx_err_mps']:.3f} m/s")
    twin = twin_criterion(runs)
    gap = {k: twin[k] - sim[k] for k in ("fall_rate", "mean_vx_err_mps", "success_rate")
           if isinstance(sim.get(k), (int, float))}
    return {"policy": args.policy, "vx": args.vx, "sim": sim, "twin": twin, "gap_twin_minus_sim": gap,
            "twin_runs": [{k: r.get(k) for k in ("falls", "distance_m", "commanded_distance_m", "mean_vx_err_mps",
                                                  "estimator_drift_pct", "loop_us_p99", "missed_deadlines",
                                                  "reason", "run_dir")} for r in runs]}
