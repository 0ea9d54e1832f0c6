"""The control loop on the twin: the composed loop against today's three-process graph, in the same run.

Two twin walks one after the other (``slider walk``'s own code, the same seconds and v_ref): the composed loop
(twin.yaml: ``control_loop`` + ``loop_bridge`` + ``loop_watchdog``) and the loop split into the motor controller,
IMU and policy-with-estimator processes (twin_nodes.yaml). For each: the loop latency, defined once for both
(on a tick whose policy step made a command: from the reader's stamp of the newest reply that command's joint
state used to the command's write; p50/p99/max), missed deadlines (ticks that ran into the next period) and the
longest run of consecutive misses, per-stage times per tick (the composed loop's stage timers; the separate
graph's policy and estimator compute times from its nodes), and whether the walk fell. The ratio is the three-
process p99 over the composed p99. ``--slow F`` runs both under ``slider walk --slow F``'s CPU quota. The CPU is
named in the JSON (``machine``). Target: the composed loop's p99 <= 1500 us.

``--stages-only``: no walk; the loop's CPU cost per stage (``control.stages``: the update core and the CAN write
in lockstep on an injected clock, ``--ticks`` of them), with a plain Python loop's ns per iteration from the same
run as the yardstick (each stage's p50 in loop iterations) and the p50 projected to the issue's slow Xeon.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import slider_stack
from slider_stack.latency import summary

TARGET_LOOP_US_P99 = 1500.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--seconds, --vx, --policy, --slow, --only."""
    p.add_argument("--seconds", type=float, default=10.0, help="walk time of each variant, s (default 10)")
    p.add_argument("--vx", type=float, default=0.5, help="reference velocity, m/s (default 0.5)")
    p.add_argument("--policy", default="policies/walk.onnx", help="ONNX policy (default policies/walk.onnx)")
    p.add_argument("--slow", type=float, metavar="F", help="both variants under slider walk --slow F's CPU quota")
    p.add_argument("--only", choices=("loop", "nodes"), help="run one variant only (no ratio)")
    p.add_argument("--stages-only", action="store_true", help="the per-stage CPU cost in lockstep, no walk")
    p.add_argument("--ticks", type=int, default=2000, help="--stages-only: lockstep ticks timed (default 2000)")
    p.add_argument("--baseline", metavar="REV", help="--stages-only: also measure git revision REV's code, "
                   "alternating with this tree's in the same run, and report the ratios")
    p.add_argument("--rounds", type=int, default=3, help="--baseline: alternations (default 3)")


def _pct(x: list[float]) -> dict[str, float | int | None]:
    return summary(x, digits=1)


def variant(nodes: bool, args: argparse.Namespace, run_dir: str) -> dict[str, Any]:
    """One walk; the loop's figures from its summary and stats files."""
    from slider_stack.twin.walk import WalkConfig, walk

    s = walk(WalkConfig(seconds=args.seconds, vx=args.vx, policy=args.policy, nodes=nodes, slow=args.slow or 0.0,
                        run_dir=run_dir, quiet=True))
    robot = Path(s["run_dir"]) / "robot"

    def stats(name: str) -> dict[str, Any]:
        try:
            return json.loads((robot / f"{name}.stats.json").read_text())
        except (OSError, ValueError):
            return {}

    out: dict[str, Any] = {"reason": s.get("reason"), "falls": s.get("falls"), "distance_m": s.get("distance_m"),
                           "commanded_distance_m": s.get("commanded_distance_m"),
                           "ticks": s.get("controller_ticks"), "misses": s.get("missed_deadlines")}
    if nodes:
        mc, pol = stats("motor_controller"), stats("policy")
        out["loop_latency_us"] = _pct(mc.get("latency_samples_us", []))
        out["loop_latency_us"].update({k: mc.get(k) for k in ("loop_us_p50", "loop_us_p99") if mc.get(k)})
        out["max_consecutive_misses"] = None  # the separate controller counts overruns, not runs of them
        out["stages_us"] = {"policy_compute": {"p50": pol.get("compute_us_p50"), "p99": pol.get("compute_us_p99")},
                            "policy_wait": {"p50": pol.get("wait_us_p50"), "p99": pol.get("wait_us_p99")},
                            "goal_arrival": {"p50": mc.get("goal_arrival_us_p50"),
                                             "p99": mc.get("goal_arrival_us_p99")}}
        out["scheduling"] = "separate node processes (motor controller thread SCHED_FIFO where permitted)"
    else:
        cl = stats("control_loop")
        out["loop_latency_us"] = cl.get("loop_latency_us", {})
        out["max_consecutive_misses"] = cl.get("max_consecutive_misses")
        out["stages_us"] = cl.get("loop_stage_us", {})
        out["scheduling"] = cl.get("sched_policy")
        out["dds_drain_us"] = stats("loop_bridge").get("dds_drain_us")
        out["handoff_dropped"] = cl.get("handoff_dropped")
    ticks, misses = out.get("ticks") or 0, out.get("misses") or 0
    out["misses_per_tick"] = misses / ticks if ticks else None
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Both variants (or ``--only`` one), or ``--stages-only``; the JSON-able result."""
    if args.stages_only:
        return stages_only(args)
    out: dict[str, Any] = {"load_avg_1min": os.getloadavg()[0], "seconds": args.seconds, "slow": args.slow,
                           "latency_definition": "newest CAN reply a policy command's state used -> that command's "
                                                 "write, on policy ticks"}
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as tmp:
        if args.only in (None, "loop"):
            out["composed"] = variant(False, args, f"{tmp}/composed")
        if args.only in (None, "nodes"):
            out["three_process"] = variant(True, args, f"{tmp}/nodes")
    c = out.get("composed", {}).get("loop_latency_us", {}).get("p99")
    t = out.get("three_process", {}).get("loop_latency_us", {}).get("p99")
    out["loop_us_p99"] = c
    out["three_process_loop_us_p99"] = t
    out["ratio_three_process_over_composed_p99"] = round(t / c, 2) if c and t else None
    out["target_loop_us_p99"] = TARGET_LOOP_US_P99
    out["loop_ok"] = c is not None and c <= TARGET_LOOP_US_P99
    out["load_avg_1min_end"] = os.getloadavg()[0]
    return json.loads(json.dumps(out, default=str))


def stages_only(args: argparse.Namespace) -> dict[str, Any]:
    """The per-stage CPU cost of the composed loop in lockstep (``control.stages``); with ``--baseline REV`` that
    revision's code too, each tree in its own process, alternating ``--rounds`` times: medians and ratios."""
    from slider_stack.control import stages as G

    if args.ticks < 10:
        raise SystemExit(f"--ticks: at least 10, got {args.ticks}")
    load0 = os.getloadavg()[0]
    pre = ("fk", "policy", "ik", "safety")
    if not args.baseline:
        m = G.measure(args.ticks, args.policy)
        st = m["stages_us"]
        return {"mode": "stages_only", "ticks": args.ticks, "policy_steps": m["policy_steps"],
                "load_avg_1min": load0, "python_loop_ns_per_iter": m["python_loop_ns_per_iter"],
                "slow_host_factor": G.SLOW_HOST_FACTOR, "stages_us": st,
                "pre_write_policy_tick_us_p50": round(sum(st[s]["p50"] for s in pre if s in st), 1),
                "load_avg_1min_end": os.getloadavg()[0]}
    runs: dict[str, list[dict[str, Any]]] = {"baseline": [], "current": []}
    with tempfile.TemporaryDirectory(prefix="bench-stages-") as tmp:
        trees = {"baseline": _baseline_tree(args.baseline, tmp), "current": _this_tree()}
        for _ in range(max(1, args.rounds)):
            for name, tree in trees.items():
                runs[name].append(_measure_in(tree, args.ticks, os.path.abspath(args.policy)))
    out: dict[str, Any] = {"mode": "stages_only", "baseline": args.baseline, "ticks": args.ticks,
                           "rounds": args.rounds, "load_avg_1min": load0,
                           "slow_host_factor": G.SLOW_HOST_FACTOR, "stages_us": {}}
    for s in (*G.TIMED, "pre_write_policy_tick"):
        row: dict[str, Any] = {}
        for name, rs in runs.items():
            if s == "pre_write_policy_tick":
                vals = [sum(r["stages_us"][x]["p50"] for x in pre) for r in rs]
                mins = [sum(r["stages_us"][x]["min"] for x in pre) for r in rs]
            else:
                vals = [r["stages_us"][s]["p50"] for r in rs if s in r["stages_us"]]
                mins = [r["stages_us"][s]["min"] for r in rs if s in r["stages_us"]]
            if vals:
                row[f"{name}_p50"] = round(float(np.median(vals)), 1)
                row[f"{name}_min"] = round(float(np.median(mins)), 1)
        if "baseline_p50" in row and row.get("current_p50"):
            row["ratio_p50"] = round(row["baseline_p50"] / row["current_p50"], 2)
            row["ratio_min"] = round(row["baseline_min"] / row["current_min"], 2)
            row["current_p50_us_on_slow_host"] = round(row["current_p50"] * G.SLOW_HOST_FACTOR, 1)
        out["stages_us"][s] = row
    out["load_avg_1min_end"] = os.getloadavg()[0]
    return out


def _this_tree() -> str:
    return str(Path(slider_stack.__file__).resolve().parents[1])


def _baseline_tree(rev: str, tmp: str) -> str:
    """``rev``'s files under ``tmp`` (git archive), with this tree's harness (older revisions lack it)."""
    root = _this_tree()
    dest = Path(tmp) / "baseline"
    dest.mkdir()
    try:
        data = subprocess.run(["git", "-C", root, "archive", rev], check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        raise SystemExit(f"--baseline {rev}: git archive failed ({e})") from e
    subprocess.run(["tar", "-x", "-C", str(dest)], input=data, check=True)
    shutil.copy(Path(root) / "slider_stack" / "control" / "stages.py", dest / "slider_stack" / "control")
    return str(dest)


def _measure_in(tree: str, ticks: int, policy: str) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": tree}
    res = subprocess.run([sys.executable, "-m", "slider_stack.control.stages", str(ticks), policy], cwd=tree, env=env,
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"stage measurement in {tree} failed: {res.stderr.strip()[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])
