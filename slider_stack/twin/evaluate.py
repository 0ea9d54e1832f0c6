"""`slider eval track --via twin`: the walking criterion through the deployed stack on the twin, beside the sim.

The training simulator's ``eval.track`` (batched, joint-space PD, true state) and the same criterion measured on
twin walks (estimated state, quantised CAN, real latency, the policy node's action scale) at the same v_ref: the
difference is the sim-to-twin gap. Twin walks run in real time, one after another (20 s each by default).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack import progress
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.robot import description as D
from slider_stack.robot.commands import description_from_args
from slider_stack.robot.model import build_model
from slider_stack.robot.render import HEIGHT, WIDTH, Overlay, side_by_side
from slider_stack.sim.core import BatchedEnv
from slider_stack.sim.track import WALK_TOL_MPS, eval_config, track, walking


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
    from slider_stack.twin.walk import WalkConfig, walk

    randomise = not args.no_randomise
    sim = track(OnnxPolicy(args.policy), args.vx, args.vy, args.episodes, args.seed, randomise, args.seconds,
                args.window, desc=description_from_args(args))
    sim["walking"] = walking(sim)
    video = getattr(args, "video", None)
    runs = []
    say = progress.note if args.json else progress.say  # --json: stdout holds the one JSON line only
    for i in progress.track(range(args.twin_episodes), "twin walks (real time)", unit="walk"):
        s = walk(WalkConfig(seconds=args.seconds, vx=args.vx, policy=args.policy, randomise=randomise,
                            seed=args.seed + i, robot=getattr(args, "robot", None), window_s=args.window, quiet=True,
                            trajectory=bool(video) and i == 0, walk_bar=False))
        runs.append(s)
        say(f"twin walk {i + 1}/{args.twin_episodes}: falls {s['falls']}, distance {s['distance_m']:.2f} of "
            f"{s['commanded_distance_m']:.2f} m, vx err {s['mean_vx_err_mps']:.3f} m/s")
    notes = []
    if video:
        notes.append(side_by_side_video(args, runs[0], video) or "no side-by-side video: the twin logged no walk")
    twin = twin_criterion(runs)
    gap = {k: twin[k] - sim[k] for k in ("fall_rate", "mean_vx_err_mps", "success_rate")
           if isinstance(sim.get(k), (int, float))}
    return {"policy": args.policy, "vx": args.vx, "sim": sim, "twin": twin, "gap_twin_minus_sim": gap,
            "twin_runs": [{k: r.get(k) for k in ("falls", "distance_m", "commanded_distance_m", "mean_vx_err_mps",
                                                  "estimator_drift_pct", "estimator_vel_rmse_mps",
                                                  "estimator_height_rmse_m", "loop_us_p99", "missed_deadlines",
                                                  "reason", "run_dir")} for r in runs],
            **({"video": video, "video_notes": notes} if video else {})}


FPS = 30  # the twin node logs its trajectory at this rate


def sim_trajectory(policy_path: str, vx: float, vy: float, seconds: float, seed: int, randomise: bool,
                   desc: Any = None) -> np.ndarray:
    """(T, nq) qpos of one simulator walk at FPS frames/s (the pose it fell in held, if it fell)."""
    policy = OnnxPolicy(policy_path)
    env = BatchedEnv(eval_config(None, vx, vy, randomise, seconds), [seed], desc)
    obs = env.reset()
    qs = [env.qpos[0].copy()]
    for _ in range(env.max_steps):
        r = env.step(policy(obs))
        obs = r.obs
        if r.terminated[0] or r.truncated[0]:
            break  # (the env has reset the robot)
        qs.append(env.qpos[0].copy())
    q = np.array(qs)
    n = int(seconds * FPS)
    idx = np.minimum(np.round(np.arange(n) / FPS / env.dt).astype(int), len(q) - 1)
    return q[idx]


def side_by_side_video(args: argparse.Namespace, twin_run: dict[str, Any], path: str) -> str:
    """Render the simulator's walk and the first twin walk (from its walk command on) side by side into ``path``,
    in a fresh process (the GL backend is fixed when MuJoCo is first imported); '' where the twin logged none."""
    window = twin_run.get("walk_window_monotonic_s")
    times = Path(twin_run.get("trajectory") or "none").with_name("qpos_t.npy")
    if not window or not times.exists():
        return ""
    sim = sim_trajectory(args.policy, args.vx, args.vy, args.seconds, args.seed, not args.no_randomise,
                         description_from_args(args))
    t, twin = np.load(times), np.load(twin_run["trajectory"])
    twin = twin[(t >= window[0]) & (t <= window[1])][: len(sim)]  # from the walk command on
    if len(twin) < 2:
        return ""
    pair = Path(twin_run["run_dir"]) / "side_by_side.npz"
    np.savez(pair, sim=sim, twin=twin)
    view = f"{args.camera}:{args.size[0]}x{args.size[1]}" + (f":{args.vx}" if args.overlay else "")
    code = "import sys; from slider_stack.twin.evaluate import render_pair; render_pair(*sys.argv[1:])"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    rc, last = progress.run_child([sys.executable, "-c", code, str(pair), path, getattr(args, "robot", None) or "",
                                   view], env)
    if rc != 0:
        return f"side-by-side video not written: {last or f'exit {rc}'}"
    return f"wrote {path}: the simulator (left) and the twin (right), {len(twin) / FPS:.1f} s"


def render_pair(pair: str, path: str, robot: str = "", view: str = "track") -> None:
    """Render a side_by_side.npz (sim, twin qpos at FPS) to ``path``; ``view`` is CAMERA[:WxH[:VX]]."""
    camera, size, vx = (view.split(":") + ["", ""])[:3]
    w, h = (int(v) for v in size.split("x")) if size else (WIDTH, HEIGHT)
    data = np.load(pair)
    model = build_model(D.load(robot) if robot else D.default())
    n = max(len(data["sim"]), len(data["twin"]))
    side_by_side(model, data["sim"], data["twin"], path, FPS, ("simulator (training physics, true state)",
                 "digital twin (deployed stack)"), camera or "track", w, h,
                 Overlay((float(vx), 0.0)) if vx else None, progress.bar(n, f"video {Path(path).name}", unit="frame"))
