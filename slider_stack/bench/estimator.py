"""State estimators: the report's leg odometry vs the Kalman filter on simulated walks with ground truth.

Runs the evaluation harness (`slider_stack.estimation.harness`): `--runs` walks of `--duration` s with the
scripted stepping gait (soft torso support, see `estimation/gait.py`), both estimators fed quantised AK encoder
replies and the IMU through the report's complementary filter, rounded like the Pico's lines. Prints the mean
final horizontal error as % of the distance walked (`*_drift_pct`), world-velocity RMSE (`*_vel_rmse_mps`),
height RMSE, and the wall time of one estimator step (`*_step_us`: a recorded walk replayed `--repeats` times,
each step's fastest pass, median over the steps; `*_step_us_in_loop` the median inside the evaluation runs;
`load_avg_1min` says how loaded the shared machine was). Targets: kf_drift_pct <= 3, kf_vel_rmse_mps <= 0.05,
step < 500 us; the report's own figure on the robot was 30 %.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from slider_stack.estimation import harness
from slider_stack.robot.commands import description_from_args

TARGET_DRIFT_PCT = 3.0
TARGET_VEL_RMSE = 0.05
TARGET_STEP_US = 500.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--runs, --duration, --seed, --repeats."""
    p.add_argument("--runs", type=int, default=20, help="simulated walks (default 20)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds per walk (default 10)")
    p.add_argument("--seed", type=int, default=0, help="first seed; run i uses seed + i (default 0)")
    p.add_argument("--repeats", type=int, default=5, help="passes per timed block for step_us (default 5)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate both estimators; metrics, step times, the drift ratio and whether each target is met."""
    desc = description_from_args(args)
    cfg = harness.HarnessConfig(duration=args.duration)
    out: dict[str, Any] = harness.evaluate(args.runs, args.seed, cfg, desc)
    ep = harness.run_episode(args.seed, cfg, desc)
    for name in harness.ESTIMATORS:
        out[f"{name}_step_us_in_loop"] = out.pop(f"{name}_step_us")
        out[f"{name}_step_us"] = harness.time_steps(ep, name, desc, cfg, repeats=args.repeats)
    out["load_avg_1min"] = os.getloadavg()[0]
    out["drift_ratio_report_over_kf"] = out["report_drift_pct"] / max(out["kf_drift_pct"], 1e-9)
    out["targets"] = {
        "kf_drift_pct<=3": out["kf_drift_pct"] <= TARGET_DRIFT_PCT,
        "kf_vel_rmse_mps<=0.05": out["kf_vel_rmse_mps"] <= TARGET_VEL_RMSE,
        "kf_step_us<500": out["kf_step_us"] < TARGET_STEP_US,
        "report_step_us<500": out["report_step_us"] < TARGET_STEP_US,
    }
    return out
