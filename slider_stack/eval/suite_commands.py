"""`slider eval impulse|slope|stairs|all`: the report's validation trials as commands (added to eval's TESTS)."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from typing import Any

from slider_stack.extras import require
from slider_stack.progress import add_quiet_argument
from slider_stack.robot.commands import description_from_args


def _common(p: argparse.ArgumentParser, seed: int, out: str) -> None:
    p.add_argument("--policy", required=True, metavar="FILE", help="ONNX policy (e.g. policies/walk.onnx)")
    p.add_argument("--seed", type=int, default=seed, help=f"base seed, robot i gets seed + i (default {seed})")
    p.add_argument("--no-randomise", action="store_true", help="switch domain randomisation off")
    p.add_argument("--nthread", type=int, default=1, help="physics threads of the batch (default 1)")
    p.add_argument("--out", metavar="DIR", default=out, help=f"folder for the JSON and PNG (default {out})")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    add_quiet_argument(p)


def emit(result: dict[str, Any], as_json: bool) -> None:
    """Print a result as a table or one JSON line (every `slider eval` test)."""
    if as_json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>28}: {v}")


def _emit(result: dict[str, Any], as_json: bool, keys: tuple[str, ...]) -> int:
    emit(result if as_json else {k: result[k] for k in keys if k in result}, as_json)
    return 0


def _impulse(args: argparse.Namespace) -> int:
    require("sim")
    from slider_stack.eval.impulse import force_axis
    from slider_stack.eval.report import run_impulse

    axis = force_axis(args.max_force, args.points)
    r = run_impulse(args.policy, args.out, axis, axis, args.duration, args.trials, args.seed, not args.no_randomise,
                    description_from_args(args), args.nthread)
    return _emit(r, args.json, ("success_fraction", "max_impulse_x_Ns", "max_impulse_y_Ns", "survived_impulse_Ns",
                                "fell_before_push_fraction", "robots", "wall_s", "figures"))


def _slope(args: argparse.Namespace) -> int:
    require("sim")
    from slider_stack.eval.report import run_slope

    r = run_slope(args.policy, args.out, args.angles, args.trials, args.seed, not args.no_randomise,
                  desc=description_from_args(args), nthread=args.nthread)
    return _emit(r, args.json, ("full_success_deg", "angles_deg", "success_rate", "crossed_rate", "robots",
                                "wall_s", "figures"))


def _stairs(args: argparse.Namespace) -> int:
    require("sim")
    from slider_stack.eval.report import run_stairs

    r = run_stairs(args.policy, args.out, args.heights, args.trials, args.seed, not args.no_randomise,
                   desc=description_from_args(args), nthread=args.nthread)
    return _emit(r, args.json, ("full_success_m", "heights_m", "success_rate", "crossed_rate", "robots", "wall_s",
                                "figures"))


def _all(args: argparse.Namespace) -> int:
    require("sim")
    from slider_stack.eval.report import SuiteSettings, run_all

    s = SuiteSettings()
    if args.quick:
        s = SuiteSettings(impulse_points=5, impulse_trials=1, angles_deg=(5.0, 12.5, 20.0),
                          heights_m=(0.03, 0.06), course_trials=2, track_episodes=8, track_seconds=6.0,
                          track_sweep_episodes=0)

    s = replace(s, randomise=not args.no_randomise, seed=args.seed, nthread=args.nthread)
    r = run_all(args.policy, args.climb_policy, args.out, s, description_from_args(args))
    return _emit(r, args.json, tuple(r))


def add_impulse(sub: argparse._SubParsersAction) -> None:
    """`slider eval impulse`: the report's impulse-rejection grid (Figs. 11, 12)."""
    p = sub.add_parser("impulse", help="impulse rejection over a grid of force vectors (report Figs. 11, 12)",
                       description="Walk at 0.5 m/s; a horizontal force on the torso (every (Fx, Fy) of a grid "
                       "from -MAX to +MAX N, --points per axis) is held --duration s from a random time in "
                       "[0.5, 2.5] s; then 4.5 s to fall or recover. All trials run as one batch. Writes "
                       "impulse.json, impulse_xy.png (pure x/y success vs impulse) and impulse_map.png (grid); "
                       "prints success_fraction and the largest impulse survived in x and y (N s).")
    _common(p, 30_000, "runs/eval")
    p.add_argument("--max-force", type=float, default=200.0, help="largest force magnitude per axis, N (default 200)")
    p.add_argument("--points", type=int, default=9, help="grid points per axis, odd (default 9)")
    p.add_argument("--duration", type=float, default=0.1, help="how long each force acts, s (default 0.1)")
    p.add_argument("--trials", type=int, default=4, help="trials per grid point (default 4)")
    p.set_defaults(func=_impulse)


def add_slope(sub: argparse._SubParsersAction) -> None:
    """`slider eval slope`: the report's slope peak sweep (Fig. 13)."""
    p = sub.add_parser("slope", help="slope peak (up then down) over a sweep of angles (report Fig. 13)",
                       description="Walk at 0.5 m/s over a peak (2 m up, 2 m down at one angle) for every angle; "
                       "success = crossed without a fall and back to walking (1 m of flat at 0.5 +- 0.25 m/s) in "
                       "time. One batch (a model per robot). Writes slope.json and slope.png; prints "
                       "full_success_deg (the largest angle up to which every trial succeeded).")
    _common(p, 40_000, "runs/eval")
    p.add_argument("--angles", type=float, nargs="+", default=[2.5, 5, 7.5, 10, 12.5, 15, 17.5, 20],
                   help="slope angles, deg (default 2.5 .. 20 in 2.5 steps)")
    p.add_argument("--trials", type=int, default=8, help="trials per angle (default 8)")
    p.set_defaults(func=_slope)


def add_stairs(sub: argparse._SubParsersAction) -> None:
    """`slider eval stairs`: the report's stair sweep (Fig. 14)."""
    p = sub.add_parser("stairs", help="stairs 0.5 m deep, up then down, over a sweep of heights (report Fig. 14)",
                       description="Walk at 0.5 m/s over 3 steps up and 3 down, each 0.5 m deep, for every step "
                       "height; success as for slope. One batch. Writes stairs.json and stairs.png; prints "
                       "full_success_m (the largest height up to which every trial succeeded).")
    _common(p, 50_000, "runs/eval")
    p.add_argument("--heights", type=float, nargs="+", default=[0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08],
                   help="step heights, m (default 0.01 .. 0.08)")
    p.add_argument("--trials", type=int, default=8, help="trials per height (default 8)")
    p.set_defaults(func=_stairs)


def add_all(sub: argparse._SubParsersAction) -> None:
    """`slider eval all`: every trial and a Markdown report."""
    p = sub.add_parser("all", help="every validation trial, figures and a Markdown report",
                       description="Run impulse (with --policy), slope and stairs (with --climb-policy, default "
                       "--policy) and velocity tracking, each as one batch; write their JSON and PNG and "
                       "report.md (a table beside the report's results: slope 12.5 deg, stairs 3 cm) into --out.")
    p.add_argument("--policy", required=True, metavar="FILE", help="walking policy (e.g. policies/walk.onnx)")
    p.add_argument("--climb-policy", metavar="FILE", help="climbing policy for slope/stairs (default --policy)")
    p.add_argument("--out", metavar="DIR", required=True, help="folder for the figures, JSON and report.md")
    p.add_argument("--seed", type=int, default=0, help="offset added to every trial's base seed (default 0)")
    p.add_argument("--no-randomise", action="store_true", help="switch domain randomisation off")
    p.add_argument("--nthread", type=int, default=1, help="physics threads of each batch (default 1)")
    p.add_argument("--quick", action="store_true", help="a short suite (small grids, few trials) for a smoke run")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    add_quiet_argument(p)
    p.set_defaults(func=_all)


SUITE = {"impulse": add_impulse, "slope": add_slope, "stairs": add_stairs, "all": add_all}
