"""The validation suite: run each trial, write its JSON and PNG, and a Markdown report beside the report's numbers.

``run_impulse``/``run_slope``/``run_stairs`` run one trial on a policy file and write ``<test>.json`` plus its
figures into a folder; ``run_all`` runs every trial (impulse with the walking policy, slope and stairs with the
climbing one, as in the report, plus velocity tracking) and writes ``report.md``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slider_stack.eval import plots
from slider_stack.eval.common import clean, policy_env_config, write_json
from slider_stack.eval.course import CourseProtocol
from slider_stack.eval.impulse import ImpulseProtocol, force_axis, impulse_grid
from slider_stack.eval.slope import DEFAULT_ANGLES_DEG, REPORT_FULL_SUCCESS_DEG, slope_sweep
from slider_stack.eval.stairs import DEFAULT_HEIGHTS_M, REPORT_FULL_SUCCESS_M, stairs_sweep
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.robot.description import RobotDescription
from slider_stack.sim.track import sweep, track, walking

GOAL_SLOPE_DEG = 15.0
GOAL_STAIRS_M = 0.05


@dataclass(frozen=True)
class SuiteSettings:
    """Sizes of every trial of ``run_all`` (defaults: the full suite; the tests use a short one)."""

    impulse_max_force: float = 200.0  # N
    impulse_points: int = 9  # per axis (odd)
    impulse_duration_s: float = 0.1
    impulse_trials: int = 4
    angles_deg: tuple[float, ...] = DEFAULT_ANGLES_DEG
    heights_m: tuple[float, ...] = DEFAULT_HEIGHTS_M
    course_trials: int = 8
    track_episodes: int = 50
    track_seconds: float = 20.0
    track_sweep_episodes: int = 10  # per v_ref of the tracking grid (vx 0..0.8 x vy +-0.3); 0: no grid
    randomise: bool = True
    seed: int = 0  # added to each trial's own base seed
    nthread: int = 1


def _load(policy_path: str | Path) -> tuple[Any, Any]:
    policy = OnnxPolicy(policy_path)
    return policy, policy_env_config(policy_path, policy.metadata)


def run_impulse(policy_path: str | Path, out: str | Path, forces_x: Sequence[float], forces_y: Sequence[float],
                duration_s: float = 0.1, trials: int = 4, seed: int = 30_000, randomise: bool = True,
                desc: RobotDescription | None = None, nthread: int = 1) -> dict[str, Any]:
    """Impulse grid of a policy file; writes impulse.json, impulse_xy.png (Fig. 11), impulse_map.png (Fig. 12)."""
    policy, cfg = _load(policy_path)
    r = impulse_grid(policy, forces_x, forces_y, trials, seed, ImpulseProtocol(duration_s=duration_s), randomise,
                     cfg, desc, nthread)
    out = Path(out)
    r["policy"] = str(policy_path)
    r["figures"] = [str(plots.impulse_curves(r, out / "impulse_xy.png")),
                    str(plots.impulse_map(r, out / "impulse_map.png"))]
    write_json(out / "impulse.json", r)
    return clean(r)


def run_slope(policy_path: str | Path, out: str | Path, angles_deg: Sequence[float] = DEFAULT_ANGLES_DEG,
              trials: int = 8, seed: int = 40_000, randomise: bool = True, protocol: CourseProtocol | None = None,
              desc: RobotDescription | None = None, nthread: int = 1) -> dict[str, Any]:
    """Slope sweep of a policy file; writes slope.json and slope.png (Fig. 13)."""
    policy, cfg = _load(policy_path)
    r = slope_sweep(policy, angles_deg, trials, seed, protocol=protocol, randomise=randomise, cfg=cfg, desc=desc,
                    nthread=nthread)
    r["policy"] = str(policy_path)
    r["figures"] = [str(plots.sweep_plot(r, Path(out) / "slope.png"))]
    write_json(Path(out) / "slope.json", r)
    return clean(r)


def run_stairs(policy_path: str | Path, out: str | Path, heights_m: Sequence[float] = DEFAULT_HEIGHTS_M,
               trials: int = 8, seed: int = 50_000, randomise: bool = True, protocol: CourseProtocol | None = None,
               desc: RobotDescription | None = None, nthread: int = 1) -> dict[str, Any]:
    """Stairs sweep of a policy file; writes stairs.json and stairs.png (Fig. 14)."""
    policy, cfg = _load(policy_path)
    r = stairs_sweep(policy, heights_m, trials, seed, protocol=protocol, randomise=randomise, cfg=cfg, desc=desc,
                     nthread=nthread)
    r["policy"] = str(policy_path)
    r["figures"] = [str(plots.sweep_plot(r, Path(out) / "stairs.png"))]
    write_json(Path(out) / "stairs.json", r)
    return clean(r)


def run_track(policy_path: str | Path, out: str | Path, episodes: int, seconds: float, seed: int = 10_000,
              randomise: bool = True, desc: RobotDescription | None = None, nthread: int = 1,
              sweep_episodes: int = 0) -> dict[str, Any]:
    """The walking criterion at 0.5 m/s and optionally the v_ref grid (``slider_stack.sim.track``); track.json."""

    policy, cfg = _load(policy_path)
    window = min(15.0, 0.75 * seconds)
    r: dict[str, Any] = track(policy, 0.5, 0.0, episodes, seed, randomise, seconds, window, cfg=cfg, desc=desc,
                              nthread=nthread)
    r |= {"test": "track", "walking": walking(r), "policy": str(policy_path), "episode_s": seconds}
    if sweep_episodes > 0:
        r["sweep"] = sweep(policy, episodes=sweep_episodes, seed=seed + 10_000, randomise=randomise,
                           episode_s=seconds, window_s=window, cfg=cfg, desc=desc, nthread=nthread)
        r["wall_s"] += sum(p["wall_s"] for p in r["sweep"]["points"])
        r["figures"] = [str(plots.track_grid(r, Path(out) / "track.png"))]
    write_json(Path(out) / "track.json", r)
    return clean(r)


def run_all(walk_policy: str | Path, climb_policy: str | Path | None, out: str | Path,
            s: SuiteSettings = SuiteSettings(), desc: RobotDescription | None = None) -> dict[str, Any]:
    """Every trial (each one batch) and ``report.md``; slope/stairs use ``climb_policy`` (or the walking one)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    climb = climb_policy or walk_policy
    axis = force_axis(s.impulse_max_force, s.impulse_points)
    results = {
        "impulse": run_impulse(walk_policy, out, axis, axis, s.impulse_duration_s, s.impulse_trials,
                               30_000 + s.seed, s.randomise, desc, s.nthread),
        "slope": run_slope(climb, out, s.angles_deg, s.course_trials, 40_000 + s.seed, s.randomise, desc=desc,
                           nthread=s.nthread),
        "stairs": run_stairs(climb, out, s.heights_m, s.course_trials, 50_000 + s.seed, s.randomise, desc=desc,
                             nthread=s.nthread),
        "track": run_track(walk_policy, out, s.track_episodes, s.track_seconds, 10_000 + s.seed, s.randomise,
                           desc, s.nthread, s.track_sweep_episodes),
    }
    summary = {
        "test": "all", "out": str(out), "report": str(out / "report.md"),
        "slope_full_success_deg": results["slope"]["full_success_deg"],
        "stairs_full_success_m": results["stairs"]["full_success_m"],
        "impulse_success_fraction": results["impulse"]["success_fraction"],
        "impulse_max_x_Ns": results["impulse"]["max_impulse_x_Ns"],
        "impulse_max_y_Ns": results["impulse"]["max_impulse_y_Ns"],
        "track_success_rate": results["track"]["success_rate"],
        "walking": results["track"]["walking"],
        "meets_report": bool(results["slope"]["full_success_deg"] >= REPORT_FULL_SUCCESS_DEG
                             and results["stairs"]["full_success_m"] >= REPORT_FULL_SUCCESS_M - 1e-9),
        "meets_goal": bool(results["slope"]["full_success_deg"] >= GOAL_SLOPE_DEG
                           and results["stairs"]["full_success_m"] >= GOAL_STAIRS_M - 1e-9),
        "wall_s": sum(float(r.get("wall_s") or 0.0) for r in results.values()),
    }
    write_json(out / "summary.json", summary)
    (out / "report.md").write_text(markdown(results))
    return summary


def write_report(out: str | Path) -> Path:
    """(Re)write ``report.md`` in ``out`` from the impulse, slope, stairs and track JSON files there."""
    out = Path(out)
    results = {}
    for name in ("impulse", "slope", "stairs", "track"):
        path = out / f"{name}.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: run `slider eval all --out {out}` first")
        results[name] = json.loads(path.read_text())
    (out / "report.md").write_text(markdown(results))
    return out / "report.md"


def _num(x: float | None, fmt: str) -> str:
    """A number formatted, or n/a where it is undefined (None/NaN: e.g. no episode without a fall)."""
    return "n/a" if x is None or not math.isfinite(x) else format(x, fmt)


def _verdict(ok: bool) -> str:
    return "meets" if ok else "below"


def markdown(results: dict[str, dict[str, Any]]) -> str:
    """The Markdown report: a table beside the report's results, the figures, and each trial's settings."""
    imp, slope, stairs, tr = results["impulse"], results["slope"], results["stairs"], results["track"]
    sl, st = slope["full_success_deg"], stairs["full_success_m"]
    lines = [
        "# Validation (report section 5)", "",
        (f"Walking policy: `{imp['policy']}`; climbing policy: `{slope['policy']}`. Domain randomisation "
        f"{'on' if slope['randomised'] else 'off'} (pushes off), seeds fixed: rerunning gives the same numbers."), "",
        "| trial | this policy | report | goal beyond | |",
        "|---|---|---|---|---|",
        (f"| slope, full success | {sl:g} deg | {REPORT_FULL_SUCCESS_DEG:g} deg | {GOAL_SLOPE_DEG:g} deg | "
        f"{_verdict(sl >= REPORT_FULL_SUCCESS_DEG)} |"),
        (f"| stairs (0.5 m deep), full success | {100 * st:g} cm | {100 * REPORT_FULL_SUCCESS_M:g} cm | "
        f"{100 * GOAL_STAIRS_M:g} cm | {_verdict(st >= REPORT_FULL_SUCCESS_M - 1e-9)} |"),
        f"| impulse grid, success fraction | {imp['success_fraction']:.2f} | map (Fig. 12) | | |",
        (f"| largest impulse survived, x / y | {imp['max_impulse_x_Ns']} / {imp['max_impulse_y_Ns']} N s | "
        "Fig. 11 | | |"),
        (f"| walking at 0.5 m/s: success / fall rate | {tr['success_rate']:.2f} / {tr['fall_rate']:.2f} | "
        f"27 hardware trials, 1 fall | | {'walks' if tr['walking'] else 'does not meet the walking criterion'} |"),
        "",
        "## Impulse rejection (Figs. 11, 12)", "",
        (f"Walk at {imp['vx_ref']} m/s; a force held {imp['duration_s']:.2f} s starts at a random time in "
        f"{imp['push_window_s']} s; {imp['recover_s']} s to fall or recover; {imp['trials']} trials per grid point "
        f"({imp['robots']} robots in one batch). Fell before the push: {imp['fell_before_push_fraction']:.2f}. "
        f"Survived per half-axis (N s): {imp['survived_impulse_Ns']}."), "",
        "![pure x and y impulses](impulse_xy.png)", "", "![impulse grid](impulse_map.png)", "",
        "## Slope peak (Fig. 13)", "",
        _sweep_table(slope, "angle (deg)", slope["angles_deg"], 1.0), "",
        "![slope sweep](slope.png)", "",
        "## Stairs (Fig. 14)", "",
        _sweep_table(stairs, "step height (cm)", stairs["heights_m"], 100.0), "",
        "![stairs sweep](stairs.png)", "",
        "## Velocity tracking", "",
        (f"{tr['episodes']} episodes of {tr.get('episode_s', 'the set')} at v_ref 0.5 m/s: mean |vx error| "
        f"{_num(tr['mean_vx_err_mps'], '.3f')} m/s, fall rate {tr['fall_rate']}, success rate {tr['success_rate']}."), "",
        *_track_grid(tr),
        (f"Success in slope/stairs: crossed without a fall, then {slope['after_m']} m of flat at a mean speed within "
        f"{slope['speed_tol_mps']} m/s of {slope['vx_ref']} m/s, within the time limit "
        f"({slope['time_limit_s']:.1f} s for the slope sweep). Wall time: impulse {imp['wall_s']:.0f} s, slope "
        f"{slope['wall_s']:.0f} s, stairs {stairs['wall_s']:.0f} s, track {tr['wall_s']:.0f} s."), "",
    ]
    return "\n".join(lines)


def _track_grid(tr: dict[str, Any]) -> list[str]:
    if "sweep" not in tr:
        return []
    sw = tr["sweep"]
    rows = ["| vx ref | vy ref | fall rate | mean velocity error (m/s) |", "|---|---|---|---|"]
    rows += [f"| {p['vx_ref']:g} | {p['vy_ref']:g} | {p['fall_rate']:.2f} | {_num(p['mean_v_err_mps'], '.3f')} |"
             for p in sw["points"]]
    return [(f"Tracking grid ({sw['points'][0]['episodes']} episodes each): worst mean error "
            f"{_num(sw['worst_mean_v_err_mps'], '.3f')} m/s, worst fall rate {sw['worst_fall_rate']:.2f}, "
            f"tracks: {sw['tracks']}."), "", *rows, "", "![tracking over the v_ref grid](track.png)", ""]


def _sweep_table(r: dict[str, Any], label: str, values: list[float], scale: float) -> str:
    head = f"| {label} | success | reached top | crossed | fell | mean progress (m) |\n|---|---|---|---|---|---|"
    rows = [f"| {scale * v:g} | {s:.2f} | {t:.2f} | {c:.2f} | {f:.2f} | {p:.2f} |" for v, s, t, c, f, p in
            zip(values, r["success_rate"], r["reached_top_rate"], r["crossed_rate"], r["fall_rate"],
                r["mean_max_progress_m"])]
    return "\n".join([head, *rows])
