"""Sysid: recover hidden model parameters from a noisy synthetic recording, Algorithm 2 vs the best optimiser.

A hung-up SLIDER with hidden parameters (written as a description overlay, the way a fit's result is loaded)
is excited through hip roll and hip pitch chirps and steps; joint positions and velocities get Gaussian sensor
noise. The report's Algorithm 2 (random search, one rollout per iteration) and the chosen optimiser then fit
the same nine parameters (the report's stiffness, damping and inertia of both hips, plus Coulomb and viscous
friction and the leg-rod mass) from the description's values. Errors are the worst relative error over the
parameters; rollouts count simulated trajectories.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.robot import description as D
from slider_stack.sysid.estimators import METHODS
from slider_stack.sysid.excitation import ExcitationConfig
from slider_stack.sysid.fit import Fit, fit
from slider_stack.sysid.overlay import write_overlay
from slider_stack.sysid.plots import plot_cost, plot_trajectories
from slider_stack.sysid.rollout import Replay, nominal_values, parse_params
from slider_stack.sysid.sources import SimSource, record

# the hidden truth: each parameter's value as a multiple of the description's (all inside the default bounds)
HIDDEN = {
    "right_hip_roll.kp": 0.8, "right_hip_roll.kd": 1.24, "right_hip_roll.armature": 1.3,
    "right_hip_roll.frictionloss": 3.5, "right_hip_pitch.kp": 1.24, "right_hip_pitch.kd": 0.82,
    "right_hip_pitch.damping": 1.6, "right_hip_pitch.frictionloss": 3.0, "leg_rod.mass": 1.2,
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Benchmark options."""
    p.add_argument("--method", choices=sorted(set(METHODS) - {"random"}), default="mujoco",
                   help="the better optimiser (default mujoco: mujoco.minimize least squares)")
    p.add_argument("--budget", type=int, default=1000, help="Algorithm 2's rollouts (default 1000)")
    p.add_argument("--best-budget", type=int, default=600, help="the optimiser's rollout cap (default 600)")
    p.add_argument("--scale", type=float, default=0.02, help="Algorithm 2's noise scale (default 0.02)")
    p.add_argument("--noise", type=float, default=1e-3, help="position noise, rad (default 1e-3)")
    p.add_argument("--seed", type=int, default=0, help="noise and search seed (default 0)")
    p.add_argument("--all-methods", action="store_true", help="also run every other optimiser (the choice)")
    p.add_argument("--other-budget", type=int, default=1500, help="--all-methods: their rollout cap (1500)")
    p.add_argument("--plot", metavar="DIR", help="write Figure-8 style plots and the cost curves here")


def _rollouts_to(f: Fit, truth: np.ndarray, pct: float) -> int | None:
    """Rollouts after which the best-so-far values were all within pct % of the truth (None: never)."""
    for rollouts, _, x in f.result.trace:
        if np.max(np.abs(x / truth - 1.0)) * 100 < pct:
            return rollouts
    return None


def _summary(f: Fit, truth: np.ndarray, seconds: float) -> dict[str, Any]:
    return {
        "param_err_pct": float(np.max(np.abs(f.values / truth - 1.0)) * 100),
        "rollouts": f.result.rollouts,
        "rollouts_to_20pct": _rollouts_to(f, truth, 20.0),
        "rollouts_to_5pct": _rollouts_to(f, truth, 5.0),
        "seconds": round(seconds, 2),
        "cost": f.result.cost,
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Record, fit with Algorithm 2 and the optimiser, and compare."""
    desc = D.default()
    params = parse_params(list(HIDDEN), desc)
    truth = nominal_values(params) * np.array(list(HIDDEN.values()))
    with tempfile.TemporaryDirectory() as tmp:
        desc_true = D.load(overlay=write_overlay(Path(tmp) / "hidden.toml", desc, params, truth))
    cfg = ExcitationConfig(joints=("right_hip_roll", "right_hip_pitch"), chirp_s=4.0, n_steps=6)
    rec = record(SimSource(desc_true, noise_q=args.noise, noise_qd=20 * args.noise, seed=args.seed), desc, cfg)

    def timed(method: str, budget: int) -> tuple[Fit, float]:
        t0 = time.perf_counter()
        f = fit(rec, desc, params, method=method, max_rollouts=budget, seed=args.seed)
        return f, time.perf_counter() - t0

    best, best_s = timed(args.method, args.best_budget)
    t0 = time.perf_counter()
    base = fit(rec, desc, params, method="random", max_rollouts=args.budget, seed=args.seed, scale=args.scale)
    base_s = time.perf_counter() - t0
    b, s = _summary(base, truth, base_s), _summary(best, truth, best_s)
    # the fitted overlay loads into a model that reproduces the fitted trajectory
    with tempfile.TemporaryDirectory() as tmp:
        desc_fit = D.load(overlay=write_overlay(Path(tmp) / "fit.toml", desc, params, best.values))
    cols = [desc.joint_names.index(j) for j in rec.joints]
    rp = Replay(desc_fit, (), rec.dt, rec.cmd_q, rec.cmd_qd, rec.q[0], rec.qd[0], nsim=1)
    overlay_err = float(np.abs(rp.simulate(np.zeros((1, 0)))[0][:, cols] - best.q_fitted).max())
    baseline_needed = b["rollouts_to_20pct"]
    out: dict[str, Any] = {
        "params": list(HIDDEN),
        "ticks": rec.n,
        "noise_rad": args.noise,
        "baseline_scale": args.scale,
        "method": args.method,
        "baseline_param_err_pct": round(b["param_err_pct"], 3),
        "best_param_err_pct": round(s["param_err_pct"], 3),
        "baseline_rollouts": b["rollouts"],
        "baseline_rollouts_to_20pct": baseline_needed,
        "best_rollouts": s["rollouts"],
        "best_rollouts_to_5pct": s["rollouts_to_5pct"],
        "baseline_seconds": b["seconds"],
        "best_seconds": s["seconds"],
        "baseline_cost": b["cost"],
        "best_cost": s["cost"],
        "best_err_pct_by_param": {p.name: round(float(abs(v / t - 1) * 100), 3)
                                  for p, v, t in zip(params, best.values, truth)},
        "best_rel_std_pct": [round(float(x) * 100, 3) for x in best.rel_std],
        "overlay_roundtrip_err": overlay_err,
        "accept": bool(s["param_err_pct"] < 5.0
                       and s["rollouts"] < (baseline_needed if baseline_needed is not None else b["rollouts"] + 1)),
    }
    traces = {"Algorithm 2 (random search)": base.result.trace, args.method: best.result.trace}
    if args.all_methods:
        others = {}
        for m in sorted(set(METHODS) - {"random", args.method}):
            f, sec = timed(m, args.other_budget)
            others[m] = _summary(f, truth, sec)
            traces[m] = f.result.trace
        out["other_methods"] = others
    if args.plot:
        plot_trajectories(rec, best.q_initial, best.q_fitted, Path(args.plot) / "trajectories.png")
        plot_trajectories(rec, base.q_initial, base.q_fitted, Path(args.plot) / "trajectories_baseline.png")
        plot_cost(traces, Path(args.plot) / "cost.png")
    return out
