"""`slider eval <test>`: evaluate a policy in simulation; one JSON object as the last stdout line with --json.

Each test is a subparser added by a function in ``TESTS``; another test (impulse, slope, stairs) adds its own
``add_<name>(sub)`` here and an entry in ``TESTS``, reusing ``common_arguments`` and ``emit``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable

from slider_stack.eval import plots
from slider_stack.eval.common import clean, policy_env_config, write_json
from slider_stack.eval.suite_commands import SUITE, emit  # impulse, slope, stairs, all
from slider_stack.extras import require
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.progress import add_quiet_argument
from slider_stack.robot.commands import description_from_args
from slider_stack.robot.video_options import add_video_arguments


def common_arguments(p: argparse.ArgumentParser, episodes: int = 100) -> None:
    """--policy, --episodes, --seed, --no-randomise, --json (shared by every eval test)."""
    p.add_argument("--policy", required=True, metavar="FILE", help="ONNX policy (e.g. policies/walk.onnx)")
    p.add_argument("--episodes", type=int, default=episodes, help=f"episodes, run as one batch (default {episodes})")
    p.add_argument("--seed", type=int, default=10_000, help="first episode seed (default 10000, held out)")
    p.add_argument("--no-randomise", action="store_true", help="switch domain randomisation off")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    add_quiet_argument(p)


def _track(args: argparse.Namespace) -> int:
    require("sim")
    if args.video and args.via != "twin":
        raise ValueError("--video shows the simulator beside the twin: add --via twin (or use `slider play --video`)")
    if getattr(args, "via", "sim") == "twin":  # the deployed stack on the digital twin, beside the sim
        from slider_stack.twin.evaluate import track_via_twin

        emit(track_via_twin(args), args.json)
        return 0
    from slider_stack.sim.track import speed_sweep, sweep, track, walking

    policy = OnnxPolicy(args.policy)
    desc = description_from_args(args)
    # a policy with outputs beyond the joints (its own step frequency, stiffness) runs in its training's env
    # config; the report's policies in the walk preset, as before
    extra = (policy.metadata.get("policy_spec") or {}).get("extra_outputs")
    cfg = policy_env_config(args.policy, policy.metadata) if extra else None
    result: dict[str, Any] = track(policy, args.vx, args.vy, args.episodes, args.seed, not args.no_randomise,
                                   args.seconds, args.window, cfg=cfg, desc=desc)
    result["walking"] = walking(result)
    if args.sweep:
        result["sweep"] = sweep(policy, episodes=args.sweep_episodes, randomise=not args.no_randomise, cfg=cfg,
                                desc=desc)
        result["speed_sweep"] = speed_sweep(policy, episodes=args.sweep_episodes, randomise=not args.no_randomise,
                                            cfg=cfg, desc=desc)
    result["policy"] = args.policy
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        if args.sweep:
            result["figures"] = [str(plots.track_grid(result, Path(args.out) / "track.png"))]
        write_json(Path(args.out) / "track.json", result)
        result = clean(result)
    emit(result, args.json)
    return 0


def add_track(sub: argparse._SubParsersAction) -> None:
    """`slider eval track`: the walking criterion at one v_ref (optionally a v_ref sweep)."""
    p = sub.add_parser("track", help="velocity tracking: fall rate, velocity error, success rate",
                       description="Run --episodes episodes (one batch, domain randomisation on) of --seconds at "
                       "v_ref = (--vx, --vy); print fall_rate, mean_vx_err_mps (error of the velocity averaged "
                       "over the last --window s, over episodes without a fall), success_rate (no fall and error "
                       "<= 0.1 m/s) and gait measures (touchdowns per gait cycle and foot, cost of transport, the step "
                       "frequency and stiffness the policy chose). --sweep adds a v_ref grid (vx 0..0.8, vy +-0.3) and a forward "
                       "speed sweep (vx 0-1.0 m/s: speed bias and the gait measures per speed).")
    common_arguments(p)
    p.add_argument("--vx", type=float, default=0.5, help="reference forward velocity m/s (default 0.5)")
    p.add_argument("--vy", type=float, default=0.0, help="reference lateral velocity m/s (default 0)")
    p.add_argument("--seconds", type=float, default=20.0, help="episode length s (default 20)")
    p.add_argument("--window", type=float, default=15.0, help="averaging window at the end, s (default 15)")
    p.add_argument("--sweep", action="store_true", help="also evaluate the v_ref grid")
    p.add_argument("--sweep-episodes", type=int, default=20, help="episodes per grid point (default 20)")
    p.add_argument("--out", metavar="DIR", help="also write track.json there (and track.png, the error over the "
                   "grid, with --sweep)")
    p.add_argument("--via", choices=("sim", "twin"), default="sim",
                   help="twin: also walk the policy through the deployed stack on the digital twin (real time) and "
                        "report both criteria and their gap")
    p.add_argument("--twin-episodes", type=int, default=3, help="twin walks with --via twin (default 3)")
    p.add_argument("--video", metavar="OUT.mp4", help="with --via twin: the simulator's walk and the first twin walk "
                   "side by side (MUJOCO_GL=egl or osmesa)")
    add_video_arguments(p)
    p.set_defaults(func=_track)


TESTS: dict[str, Callable[[argparse._SubParsersAction], None]] = {"track": add_track}
TESTS.update(SUITE)


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider eval` and its tests."""
    p = sub.add_parser("eval", help="evaluate a policy in simulation (tracking, pushes, slope, stairs)",
                       description="Evaluate an ONNX policy in the simulator with the report's validation trials, "
                       "each run as one batch with domain randomisation: `track` (velocity tracking, the walking "
                       "criterion), `impulse` (pushes over a force grid), `slope` and `stairs` (climbing sweeps) "
                       "and `all` (every trial and a Markdown report). Each writes its figures beside its JSON; "
                       "progress goes to stderr (--quiet: none), --json prints one JSON object on stdout. "
                       "Example: slider eval track --policy policies/walk.onnx --episodes 20")
    esub = p.add_subparsers(dest="eval_test", metavar="TEST")
    for add in TESTS.values():
        add(esub)
