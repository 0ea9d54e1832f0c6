"""State estimators: the report's leg odometry vs the Kalman filter, on the scripted gait and on the walk library.

Scripted gait (`slider_stack.estimation.harness`): `--runs` walks of `--duration` s with the scripted stepping
gait (soft torso support, see `estimation/gait.py`), both estimators fed quantised AK encoder replies and the IMU
through the report's complementary filter, rounded like the Pico's lines: mean final horizontal error as % of
the distance walked (`*_drift_pct`), world-velocity RMSE (`*_vel_rmse_mps`), height RMSE, and the time of one
estimator step (`*_step_us`: a recorded walk replayed `--repeats` times, each step's fastest pass, median over the
steps; `*_step_us_in_loop` the median inside the evaluation runs; `load_avg_1min` says how loaded the machine
was).

Walk library (`slider_stack.estimation.walks`, `library`): the shipped policies' own walks on the held-out seeds
(`--library-seeds`), per scenario and estimator the mean and worst drift, velocity RMSE and height RMSE (the
height contract: above the ground under the loaded feet; `height_rmse_m` against the ground under the torso,
the training observation), falls counted, the degraded causes counted; `kf_step_us` and `report_step_us` in
it the step on a policy walk. Walks are generated once and cached under runs/walks. `--breakdown` adds the
error breakdown (`estimation/breakdown.py`) on the tuning seeds. Targets: library kf drift <= 3 % mean,
<= 6 % worst scenario, velocity RMSE <= 0.05 m/s, height RMSE <= 1 cm; step <= 150 us on an Intel Xeon @ 2.00 GHz
class host.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from slider_stack import progress
from slider_stack.estimation import harness, walks
from slider_stack.estimation.breakdown import breakdown
from slider_stack.estimation.estimator import KalmanEstimator, ReportEstimator
from slider_stack.robot.commands import description_from_args

TARGET_DRIFT_PCT = 3.0
TARGET_WORST_DRIFT_PCT = 6.0
TARGET_VEL_RMSE = 0.05
TARGET_HEIGHT_RMSE = 0.01
TARGET_STEP_US = 150.0  # on the slow host class; scale by the CPU's speed


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--runs, --duration, --seed, --repeats; --library/--no-library, --library-seeds, --scenarios, --breakdown."""
    p.add_argument("--runs", type=int, default=20, help="simulated scripted-gait walks (default 20; 0: none)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds per scripted walk (default 10)")
    p.add_argument("--seed", type=int, default=0, help="first seed; run i uses seed + i (default 0)")
    p.add_argument("--repeats", type=int, default=5, help="passes per timed block for step_us (default 5)")
    p.add_argument("--library", action=argparse.BooleanOptionalAction, default=True,
                   help="evaluate on the walk library too (default on)")
    p.add_argument("--library-seeds", type=lambda s: tuple(int(v) for v in s.split(",")),
                   default=walks.HELD_OUT_SEEDS, help="library seeds, comma separated (default: the held-out ones)")
    p.add_argument("--scenarios", type=lambda s: tuple(s.split(",")), default=None,
                   help="library scenarios, comma separated (default: all)")
    p.add_argument("--breakdown", action="store_true", help="add the error breakdown on the tuning seeds")


def _step_us(walk: walks.Walk, make: Any, repeats: int) -> float:
    """Median over a walk's ticks of each tick's fastest step over `repeats` replays (us)."""
    inputs = walk.inputs()
    best = np.full(len(inputs), np.inf)
    for _ in range(repeats):
        est = make()
        for k, (t, joints, imu, new) in enumerate(inputs):
            t0 = time.perf_counter()
            for s in new:
                est.imu(s)
            est.step(t, joints, imu)
            best[k] = min(best[k], time.perf_counter() - t0)
    return float(np.median(best) * 1e6)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate both estimators; metrics, step times and whether each target is met."""
    desc = description_from_args(args)
    out: dict[str, Any] = {}
    targets: dict[str, bool] = {}
    if args.runs > 0:
        cfg = harness.HarnessConfig(duration=args.duration)
        out.update(harness.evaluate(args.runs, args.seed, cfg, desc))
        ep = harness.run_episode(args.seed, cfg, desc)
        for name in harness.ESTIMATORS:
            out[f"{name}_step_us_in_loop"] = out.pop(f"{name}_step_us")
            out[f"{name}_step_us"] = harness.time_steps(ep, name, desc, cfg, repeats=args.repeats)
        out["drift_ratio_report_over_kf"] = out["report_drift_pct"] / max(out["kf_drift_pct"], 1e-9)
    if args.library:
        chosen = walks.SCENARIOS if args.scenarios is None else tuple(walks.scenario(n) for n in args.scenarios)
        pairs = [(sc, seed) for sc in chosen for seed in args.library_seeds]  # the library's order
        lib = []
        with progress.bar(len(pairs), "walk library", unit="walk") as b:  # generating a walk takes seconds
            for sc, seed in pairs:
                lib.append(walks.load_or_generate(sc, seed, walks.WalkConfig(), cache_dir=walks.CACHE_DIR))
                b.update()
        res = walks.evaluate(lib)
        res["seeds"] = list(args.library_seeds)
        res["policies"] = {sc.policy: walks._sha256(walks.policy_path(sc.policy)) for sc in chosen}
        probe = next((w for w in lib if not w.fell), lib[0])
        res["kf_step_us"] = _step_us(probe, lambda: KalmanEstimator(desc), args.repeats)
        res["report_step_us"] = _step_us(probe, lambda: ReportEstimator(desc), args.repeats)
        out["library"] = res
        kf = res["kf"]
        targets.update({
            "library_kf_drift_pct<=3": kf["drift_pct"] <= TARGET_DRIFT_PCT,
            "library_kf_worst_scenario_drift_pct<=6": kf["drift_pct_worst_scenario"] <= TARGET_WORST_DRIFT_PCT,
            "library_kf_vel_rmse_mps<=0.05": kf["vel_rmse_mps"] <= TARGET_VEL_RMSE,
            "library_kf_height_rmse_m<=0.01": kf["height_above_feet_rmse_m"] <= TARGET_HEIGHT_RMSE,
            "library_no_falls": res["falls"] == 0,
        })
    if args.breakdown:
        out["breakdown"] = breakdown()
    out["load_avg_1min"] = os.getloadavg()[0]
    if "kf_step_us" in out:
        targets["kf_step_us<=150 (slow host class)"] = out["kf_step_us"] <= TARGET_STEP_US
    out["targets"] = targets
    return out
