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
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from typing import Any

from slider_stack.latency import summary

TARGET_LOOP_US_P99 = 1500.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--seconds, --vx, --policy, --slow, --only."""
    p.add_argument("--seconds", type=float, default=10.0, help="walk time of each variant, s (default 10)")
    p.add_argument("--vx", type=float, default=0.5, help="reference velocity, m/s (default 0.5)")
    p.add_argument("--policy", default="policies/walk.onnx", help="ONNX policy (default policies/walk.onnx)")
    p.add_argument("--slow", type=float, metavar="F", help="both variants under slider walk --slow F's CPU quota")
    p.add_argument("--only", choices=("loop", "nodes"), help="run one variant only (no ratio)")


def _pct(x: list[float]) -> dict[str, float | int | None]:
    return summary(x, digits=1)


def variant(nodes: bool, args: argparse.Namespace, run_dir: str) -> dict[str, Any]:
    """One walk; the loop's figures from its summary and stats files."""
    from pathlib import Path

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
    """Both variants (or ``--only`` one); the JSON-able result."""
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
