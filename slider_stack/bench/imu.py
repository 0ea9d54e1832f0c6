"""IMU attitude filters: tilt RMS (deg) of the report's complementary filter vs VQF on simulated SLIDER data.

Simulates the torso IMU in MuJoCo (stand, pushes, walking-like motion; LSM6DSOX-like noise and bias), runs each
filter as deployed (the report's on the emulated Pico through the line protocol; VQF host-side on the decoded
samples), and scores roll/pitch against the simulator's orientation. Baseline: the report's filter, same data.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from slider_stack.eval.imu import ImuNoise, evaluate, simulate, update_cost_us
from slider_stack.robot.commands import description_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Scenario length, seeds, and the accelerometer bias (calibrated residual by default)."""
    p.add_argument("--seconds", type=float, default=12.0, help="scored seconds per scenario (default 12)")
    p.add_argument("--settle", type=float, default=10.0,
                   help="unscored seconds standing first, filters converging (default 10)")
    p.add_argument("--seeds", type=int, default=3, help="sensor draws (noise and bias) to average (default 3)")
    p.add_argument("--acc-bias", type=float, default=ImuNoise().acc_bias,
                   help=f"accelerometer bias std, m/s^2 (default {ImuNoise().acc_bias}; uncalibrated about 0.1)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate every filter; the best is the lowest pooled tilt RMS (mean over seeds)."""
    t0 = time.perf_counter()
    records = simulate(description_from_args(args), seconds=args.seconds, settle_s=args.settle)
    sim_s = time.perf_counter() - t0
    noise = ImuNoise(acc_bias=args.acc_bias)
    runs = [evaluate(records, noise, seed) for seed in range(args.seeds)]
    names = list(runs[0])
    mean = {n: sum(r[n].tilt_rms_deg for r in runs) / len(runs) for n in names}
    per_scenario = {n: {s: round(sum(r[n].per_scenario_tilt_rms_deg[s] for r in runs) / len(runs), 4)
                        for s in runs[0][n].per_scenario_tilt_rms_deg} for n in names}
    roll = {n: round(sum(r[n].roll_rms_deg for r in runs) / len(runs), 4) for n in names}
    pitch = {n: round(sum(r[n].pitch_rms_deg for r in runs) / len(runs), 4) for n in names}
    best = min(mean, key=mean.get)
    return {
        "complementary_tilt_rms_deg": round(mean["complementary"], 4),
        "best_tilt_rms_deg": round(mean[best], 4),
        "best_filter": best,
        "best_vs_complementary": round(mean[best] / mean["complementary"], 4),
        "worst_seed_ratio": round(max(r[best].tilt_rms_deg / r["complementary"].tilt_rms_deg for r in runs), 4),
        "tilt_rms_deg": {n: round(v, 4) for n, v in mean.items()},
        "roll_rms_deg": roll,
        "pitch_rms_deg": pitch,
        "per_scenario_tilt_rms_deg": per_scenario,
        "update_us": {k: round(v, 2) for k, v in update_cost_us().items()},
        "scored_seconds": args.seconds * len(records),
        "seeds": args.seeds,
        "acc_bias": args.acc_bias,
        "sim_s": round(sim_s, 2),
    }
