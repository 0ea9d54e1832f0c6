"""`slider walk` (the deployed stack walking the digital twin), `slider twin` (the twin alone) and `slider lockstep`
(the twin's plant and the deployed pipeline in one process)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

from slider_stack import progress
from slider_stack.extras import require
from slider_stack.latency import fmt
from slider_stack.progress import add_quiet_argument
from slider_stack.robot.commands import description_from_args
from slider_stack.robot.video_options import add_video_arguments
from slider_stack.twin.lockstep import LockstepConfig, add_arguments, run
from slider_stack.twin.miswiring import from_options
from slider_stack.twin.slow import SlowUnavailable


def _walk(args: argparse.Namespace) -> int:
    require("sim")
    from slider_stack.twin.walk import WalkConfig, format_summary, json_line, walk

    cfg = WalkConfig(seconds=args.seconds, vx=args.vx, policy=args.policy, randomise=args.randomise, seed=args.seed,
                     record=args.record or "", video=args.video or "", video_view=args.camera,
                     video_size=args.size, video_overlay=args.overlay, foxglove=args.foxglove,
                     drills=tuple(args.drill or ()), joystick=args.joystick or "", run_dir=args.run_dir or "",
                     robot=getattr(args, "robot", None), action_scale=args.action_scale, quiet=args.json,
                     realtime=args.realtime, pin=not args.no_pin, miswire=args.miswire or "",
                     twin_robot=args.twin_robot, nodes=args.nodes, slow=args.slow or 0.0)

    try:
        if args.runs > 1:
            return _walk_runs(cfg, args.runs, args.json)
        summary = walk(cfg)
    except SlowUnavailable as e:
        print(f"slider walk: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json_line(summary))
    else:
        print(format_summary(summary))
    return 0 if summary.get("reason") == "done" else 1


def _walk_runs(cfg: WalkConfig, runs: int, as_json: bool) -> int:  # noqa: F821
    """Several walks with consecutive seeds; one line each, then the walking criterion over them."""
    from slider_stack.twin.evaluate import twin_criterion
    from slider_stack.twin.walk import json_line, walk

    summaries = []
    say = progress.note if as_json else progress.say  # --json: stdout holds the one JSON line only
    for i in progress.track(range(runs), f"walk --runs {runs}", unit="walk"):
        s = walk(replace(cfg, seed=cfg.seed + i, run_dir=f"{cfg.run_dir}/run{i:02d}" if cfg.run_dir else "", quiet=True,
                         walk_bar=False))
        summaries.append(s)
        say(f"run {i + 1:2d}/{runs} seed {cfg.seed + i}: falls {s['falls']}  distance {s['distance_m']:.2f} of "
            f"{s['commanded_distance_m']:.2f} m  vx err {s['mean_vx_err_mps']:.3f}  loop p99 "
            f"{s['loop_us_p99'] or float('nan'):.0f} us  missed {s['missed_deadlines']}  ({s['reason']})")
    crit = twin_criterion(summaries)
    crit["runs_without_fall"] = sum(1 for s in summaries if s["falls"] == 0)
    crit["runs_at_80pct_distance"] = sum(1 for s in summaries if s.get("commanded_distance_m") and (
        s.get("distance_m") or 0.0) >= 0.8 * s["commanded_distance_m"])
    ticks = sum(int(s.get("controller_ticks") or 0) for s in summaries)
    crit["misses_per_tick"] = (crit["missed_deadlines"] or 0) / ticks if ticks else None
    crit["max_consecutive_misses"] = max((s.get("max_consecutive_misses") or 0 for s in summaries), default=None)
    crit["loop_sched_policy"] = sorted({str(s.get("loop_sched_policy")) for s in summaries})
    crit["slow"] = summaries[0].get("slow")
    crit["runs"] = [{"seed": cfg.seed + i, "falls": s["falls"], "distance_m": s["distance_m"],
                     "loop_us_p99": s.get("loop_us_p99"), "missed_deadlines": s.get("missed_deadlines"),
                     "max_consecutive_misses": s.get("max_consecutive_misses"),
                     "estimator_drift_pct": s.get("estimator_drift_pct"),
                     "estimator_vx_rmse_mps": s.get("estimator_vx_rmse_mps"),
                     "estimator_rest_updates": s.get("estimator_rest_updates"),
                     "host_steal_pct": (s.get("host_cpu") or {}).get("steal_pct"), "reason": s.get("reason"),
                     "controller_reason": s.get("controller_reason")} for i, s in enumerate(summaries)]
    print(json_line(crit) if as_json else "\n".join(f"{k:>20}: {v}" for k, v in crit.items()))
    return 0


def _twin(args: argparse.Namespace) -> int:
    require("sim")
    from slider_stack.twin.plant import TwinConfig
    from slider_stack.twin.runner import Twin

    sys.setswitchinterval(0.0005)

    desc = description_from_args(args)
    cfg = TwinConfig(randomise=args.randomise, seed=args.seed, release_after_s=args.release_after,
                     firmware_watchdog_s=args.firmware_watchdog)
    mw = from_options(desc, args.miswire, args.miswire_seed, tuple(args.power_cycle or ()))
    with Twin(desc, cfg, link_dir=args.link_dir, miswiring=mw) as twin:
        for name, path in twin.paths().items():
            print(f"{name:5s} {path}")
        print("open the CAN buses with can.Bus(interface='slcan', channel=PATH, bitrate=1000000) and the IMU with "
              "`slider imu listen --port PATH`; Ctrl-C stops", flush=True)
        end = None if args.seconds is None else time.monotonic() + args.seconds
        try:
            while end is None or time.monotonic() < end:
                time.sleep(1.0)
                tr = twin.truth()
                tm = twin.timing()
                print(f"t={tr.t:7.2f} s  x={tr.pos[0]:+.3f} z={tr.pos[2]:.3f} m  harness={'on' if tr.harnessed else 'off'}"
                      f"  falls={tr.falls}  rt={tm.realtime_factor:.2f} lag p99={fmt(tm.lag_ms_p99)} ms", flush=True)
                if not twin.alive:
                    print(f"twin physics stopped: {twin.error}", file=sys.stderr)
                    return 1
        except KeyboardInterrupt:
            pass
        stats = twin.stats()
    print(json.dumps(stats, default=str) if args.json else f"twin: {stats['steps']} steps, timing {stats['timing']}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider walk` and `slider twin`."""
    p = sub.add_parser(
        "walk", help="walk the shipped policy on the digital twin (the main job)",
        description="Start the digital twin (MuJoCo SLIDER behind emulated slcan CAN adapters and the Pico's serial "
                    "port) and the robot's own node graph (the composed control loop with its DDS bridge and "
                    "watchdog; --nodes: motor controller, IMU, policy with the estimator), walk the policy at a "
                    "reference velocity, and print distance, velocity error, falls, estimator drift, control-loop "
                    "latency, per-stage times, the loop's scheduling and missed deadlines.")
    p.add_argument("--seconds", type=float, default=20.0, help="how long to walk (default 20 s)")
    p.add_argument("--vx", type=float, default=0.5, help="reference forward velocity, m/s (default 0.5)")
    p.add_argument("--policy", default="policies/walk.onnx", help="ONNX policy (default policies/walk.onnx)")
    p.add_argument("--randomise", action="store_true", help="randomise the twin's physics (training's ranges)")
    p.add_argument("--seed", type=int, default=0, help="seed of the randomised physics and IMU noise")
    p.add_argument("--record", metavar="FILE.mcap", help="record every topic to an MCAP file")
    p.add_argument("--video", metavar="FILE.mp4", help="render the walk to a video afterwards")
    p.add_argument("--foxglove", action="store_true", help="live view: Foxglove WebSocket on 127.0.0.1:8765")
    p.add_argument("--drill", action="append", metavar="FAULT[:TARGET]@S[~E]",
                   help="fault drill after release, e.g. motor_silent:right_pitch@5, bus_silent:can1@5, "
                        "imu_unplugged@5~8, serial_garbage@3, loop_killed@5 (SIGKILL the control loop), "
                        "policy_killed@5 (with --nodes) (repeatable)")
    p.add_argument("--joystick", choices=("keyboard", "gamepad"), help="drive with the keyboard or a gamepad "
                                                                        "instead of the scripted command")
    p.add_argument("--miswire", metavar="JSON", help="the twin as a miswired build (twin/miswiring.py Miswiring "
                   "keys, e.g. hidden offsets), with --robot the stack's calibrated description (slider bringup)")
    p.add_argument("--twin-robot", metavar="FILE", help="with --miswire: the build's own description (default: "
                   "the shipped one)")
    p.add_argument("--action-scale", type=float,
                   help="the policy's action scale (default: the twin graph's 1.0, the simulator's; the robot "
                        "graph uses the report's 0.75)")
    p.add_argument("--realtime", type=int, metavar="PRIO", nargs="?", const=10,
                   help="run the motor controller's 100 Hz thread at SCHED_FIFO priority PRIO (default 10), as on the "
                        "robot; needs root or CAP_SYS_NICE (otherwise normal priority)")
    p.add_argument("--no-pin", action="store_true",
                   help="let the twin and the robot's nodes share every CPU (default: the twin and this process on "
                        "the first CPU, the robot's nodes on the others, as the robot's computer would not run "
                        "the physics; needs 2 CPUs or more)")
    graph = p.add_mutually_exclusive_group()
    graph.add_argument("--nodes", action="store_true",
                       help="run the robot's loop as separate node processes (twin_nodes.yaml: motor controller, "
                            "IMU, policy with the estimator), for debugging and swapping in other implementations")
    graph.add_argument("--loop", action="store_true",
                       help="run the composed control loop (twin.yaml: one process reads, updates and writes, its "
                            "DDS bridge and watchdog beside it): the default")
    p.add_argument("--slow", type=float, metavar="F",
                   help="rehearse an F times slower robot computer: the robot's nodes at normal priority in a cgroup "
                        "with a CFS CPU quota of 1/F per 2 ms period (needs the cgroup cpu controller; F <= 2 on "
                        "one robot CPU, the kernel's 1 ms minimum quota)")
    p.add_argument("--runs", type=int, default=1, help="walk this many times with seeds SEED, SEED+1, ... and "
                                                       "report the criterion over them (e.g. --runs 20 --randomise)")
    p.add_argument("--run-dir", help="where logs and ports go (default runs/walk/<time>)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on the last line")
    add_quiet_argument(p)
    add_video_arguments(p)
    p.set_defaults(func=_walk)

    t = sub.add_parser(
        "twin", help="run the digital twin alone (CAN and IMU ports on ptys)",
        description="Run the real-time MuJoCo SLIDER behind two slcan CAN adapters (five emulated AK motors each) "
                    "and the Pico's serial line on pseudo-terminals, for any host stack to connect to.")
    t.add_argument("--link-dir", default="runs/twin", help="folder for the stable port links can0, can1, imu")
    t.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    t.add_argument("--randomise", action="store_true", help="randomise the physics (training's ranges)")
    t.add_argument("--seed", type=int, default=0, help="seed of the randomised physics and IMU noise")
    t.add_argument("--release-after", type=float, default=0.5,
                   help="s the motors must hold the nominal pose before the harness lets go (negative: never)")
    t.add_argument("--json", action="store_true", help="print the final stats as JSON")
    t.add_argument("--miswire", metavar="JSON", help="a miswired build, hidden from the stack (twin/miswiring.py "
                   "Miswiring keys, e.g. '{\"reversed\": [\"right_pitch\"]}'): rehearse slider bringup on it")
    t.add_argument("--miswire-seed", type=int, help="a random build: hidden zero offsets and stop errors, hung in "
                   "the calibration jig")
    t.add_argument("--power-cycle", action="append", metavar="MOTOR[=TURNS]",
                   help="the motor came up TURNS rotor turns away from its calibration")
    t.add_argument("--firmware-watchdog", type=float, default=0.0,
                   help="the motors' CAN timeout, s (zero torque without commands; default 0: off)")
    t.set_defaults(func=_twin)

    lk = sub.add_parser(
        "lockstep", help="the twin's plant and the deployed pipeline in one process, no wall clock (a fast check)",
        description="Step the twin's plant, the transmission and MIT codec, the report's IMU filter, the Kalman "
                    "estimator and the policy's observation in lockstep with a fixed state-to-command delay: "
                    "the deployed chain without its timing. Run on the estimate and on the true state, it tells "
                    "whether a twin fall comes from the estimate or from the real-time stack.")

    add_arguments(lk)
    lk.set_defaults(func=_lockstep)


def _lockstep(args: argparse.Namespace) -> int:
    require("sim")

    if args.loop:
        from slider_stack.twin import loop_lockstep

        r = loop_lockstep.run(args.policy, loop_lockstep.LoopWalkConfig(args.seconds, args.vx, args.randomise,
                                                                        args.seed))
        print(f"loop    : falls {r['falls']} (after {r['fell_after_s']} s), {r['distance_m']:.2f} m of "
              f"{r['commanded_distance_m']:.2f}; controller {r['mode']} {r['reason']!r}", flush=True)
        if args.json:
            print(json.dumps(r))
        return 0
    states = ("estimate", "truth") if args.state == "both" else (args.state,)
    out = {}
    for state in states:
        cfg = LockstepConfig(args.seconds, args.vx, args.delay_ms, args.action_scale, state, imu=args.imu,
                             replies=args.replies, randomise=args.randomise, seed=args.seed,
                             estimator_config=args.estimator_config, imu_lag_lines=args.imu_lag_lines,
                             act_before_estimate=args.act_before_estimate)
        r = run(args.policy, cfg)
        out[state] = r
        print(f"{state:8s}: falls {r['falls']} (after {r['fell_after_s']} s), {r['distance_m']:.2f} m, mean vx "
              f"{r['mean_vx_mps']:.2f} m/s; estimate vx bias {r['estimate_vx_bias_mps']:+.3f} m/s, height bias "
              f"{r['estimate_height_bias_m']:+.3f} m", flush=True)
    if args.json:
        print(json.dumps(out))
    return 0
