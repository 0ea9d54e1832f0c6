"""`slider walk`: the twin plus the robot's own node graph, walking the shipped policy; a summary at the end.

Sequence: start the twin node (ptys up), start the robot graph pointed at the twin's ports (the composed control
loop on both slcan buses and the IMU's pty, its DDS bridge and its watchdog; with ``nodes``, the motor controller
with the transmission in-process, the IMU node and the policy with the Kalman estimator in-process; optionally
recorder and telemetry; the twin and this process on the first CPU, the robot's nodes on the rest), hold
v_ref = 0 until the harness lets go and ``settle_s`` more, walk at ``vx`` for ``seconds``, stop the robot graph
(motors first), then the twin. Evaluation only reads the twin's ground-truth topic; the stack never sees it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from slider_stack import progress
from slider_stack.eval.plots import estimate_vs_truth
from slider_stack.graph import messages as M
from slider_stack.graph.launch import GraphSpec, Launcher, NodeSpec, load_graph
from slider_stack.graph.rosidl import ros_type
from slider_stack.graph.run import node_class
from slider_stack.host import cpu_shares, cpu_times
from slider_stack.kinematics.quaternion import quat_rotate
from slider_stack.latency import fmt, percentiles
from slider_stack.learn.config import load as load_train
from slider_stack.learn.export import PolicyWeights, to_onnx
from slider_stack.learn.runner import policy_metadata
from slider_stack.nodes.control_loop import HEARTBEAT
from slider_stack.robot import description as D
from slider_stack.robot.model import build_model
from slider_stack.robot.render import HEIGHT, WIDTH, Overlay, render_video
from slider_stack.sim.config import FALL_HEIGHT_M
from slider_stack.sim.observation import observation_size
from slider_stack.twin.monitor import Monitor
from slider_stack.twin.node import TRUTH_TOPIC, parse_drill
from slider_stack.twin.slow import CpuQuota

GRAPH_FILE = Path(__file__).with_name("graphs") / "twin.yaml"  # the composed control loop (the default)
NODES_GRAPH_FILE = Path(__file__).with_name("graphs") / "twin_nodes.yaml"  # the loop as separate node processes
VIDEO_MARGIN_S = 1.0  # the walk's video starts this long before the walk command and ends this long after
# drills the walk runs on the stack itself (the rest run inside the twin): SIGKILL that node's process
STACK_DRILLS = ("policy_killed", "loop_killed")
KILL_TARGET = {"policy_killed": "policy", "loop_killed": "control_loop"}
SUMMARY_KEYS = ("falls", "distance_m", "commanded_distance_m", "mean_vx_err_mps", "estimator_drift_pct",
                "loop_us_p99", "missed_deadlines", "estimator_vel_rmse_mps", "estimator_vx_rmse_mps",
                "estimator_height_rmse_m")


@dataclass(frozen=True)
class WalkConfig:
    """One walk: duration (s) and reference velocity (m/s), the policy file, twin randomisation and seed, outputs
    (MCAP recording, MP4 video, Foxglove live view), fault drills, operator source ('' = scripted)."""

    seconds: float = 20.0
    vx: float = 0.5
    policy: str = "policies/walk.onnx"
    randomise: bool = False
    seed: int = 0
    record: str = ""
    video: str = ""
    video_view: str = "track"  # robot.render's camera: track, fixed, top
    video_size: tuple[int, int] = (1280, 720)
    video_overlay: bool = False  # commanded and measured speed, foot contacts
    trajectory: bool = False  # keep the twin's qpos at 30 Hz (ports/qpos.npy) without a video of its own
    walk_bar: bool = True  # a progress bar of the walk's seconds on stderr (off under a bar of several walks)
    foxglove: bool = False
    drills: tuple[str, ...] = ()
    joystick: str = ""
    settle_s: float = 1.0
    window_s: float = 0.0  # velocity error over the last window_s of the walk (0: all but the first 2 s)
    release_timeout_s: float = 30.0
    run_dir: str = ""
    robot: str | None = None
    action_scale: float | None = None
    quiet: bool = False
    realtime: int | None = None  # SCHED_FIFO priority of the motor control thread (as on the robot); None: off
    pin: bool = True  # the twin (and this process) on the first CPU, the robot's nodes on the rest (>= 2 CPUs)
    policy_params: dict[str, Any] = field(default_factory=dict)
    nodes: bool = False  # the separate-process graph (twin_nodes.yaml) instead of the composed loop (twin.yaml)
    slow: float = 0.0  # > 1: the robot's side at normal priority under a CFS quota of 1/slow of its CPUs
    # the twin as a miswired build (twin/miswiring.py Miswiring keys as JSON), on ``twin_robot``'s description
    # (default the shipped one) while the robot's nodes run ``robot`` (e.g. slider bringup's calibrated one)
    miswire: str = ""
    twin_robot: str | None = None

    def __post_init__(self) -> None:
        if not self.seconds > 0:
            raise ValueError(f"--seconds must be > 0, got {self.seconds}")
        for d in self.drills:
            if d.startswith(STACK_DRILLS):
                _drill_time(d)
            else:
                parse_drill(d)
        if not math.isfinite(self.vx) or abs(self.vx) > 2.0:
            raise ValueError(f"--vx must be a speed in m/s within +-2, got {self.vx}")
        if self.joystick not in ("", "keyboard", "gamepad"):
            raise ValueError(f"--joystick must be keyboard or gamepad, got {self.joystick!r}")
        if self.slow and not (math.isfinite(self.slow) and self.slow >= 1.0):
            raise ValueError(f"--slow must be a factor >= 1 (2: half the CPU), got {self.slow}")
        for d in self.drills:
            if d.startswith("loop_killed") and self.nodes:
                raise ValueError("drill loop_killed kills the composed loop: not with --nodes (the separate "
                                 "nodes' drill is policy_killed)")
            if d.startswith("policy_killed") and not self.nodes:
                raise ValueError("drill policy_killed needs the separate policy process: add --nodes "
                                 "(the composed loop's drill is loop_killed)")


def _drill_time(text: str) -> float:
    """Start time (s after release) of a stack drill ``policy_killed@S`` / ``loop_killed@S``."""
    name, _, when = text.partition("@")
    try:
        return float(when)
    except ValueError:
        raise ValueError(f"drill {text!r}: write {name}@SECONDS, e.g. {name}@5") from None


def zero_policy(path: Path, robot: str | None = None) -> Path:
    """Write an ONNX policy whose action is always zero (the nominal pose), with the training metadata."""
    desc = D.load(robot) if robot else D.default()
    meta = policy_metadata(load_train(task="walk"), desc)
    d, n = observation_size(int(meta["history"])), len(desc.joint_names)
    w = PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 1e9, 0.0,
                      ((np.zeros((n, d), np.float32), np.zeros(n, np.float32)),), "tanh")
    return to_onnx(w, path, {**meta, "task": "zero-action stand-in"})


def _node_class(kind: str) -> type | None:
    """The node class of a kind, or None while that node is not in this checkout."""
    try:
        return node_class(kind)
    except (ModuleNotFoundError, ValueError, TypeError, AttributeError):
        return None


def _param_fields(kind: str) -> set[str]:
    cls = _node_class(kind)
    return {f.name for f in dataclasses.fields(cls.Params)} if cls is not None else set()


def build_graph(cfg: WalkConfig, link_dir: Path, notes: list[str]) -> tuple[GraphSpec, GraphSpec]:
    """The twin's graph and the robot's graph of one walk (nodes not in this checkout are left out, noted)."""
    spec = load_graph(NODES_GRAPH_FILE if cfg.nodes else GRAPH_FILE)
    if cfg.robot:
        spec = replace(spec, robot=str(Path(cfg.robot).resolve()))
    link = str(link_dir)
    twin_drills = [d for d in cfg.drills if not d.startswith(STACK_DRILLS)]
    spec = spec.override("twin", link_dir=link, randomise=cfg.randomise, seed=cfg.seed, drills=twin_drills,
                         qpos_log_hz=30.0 if cfg.video or cfg.trajectory else 0.0)
    if cfg.miswire:
        spec = spec.override("twin", miswiring=json.loads(cfg.miswire))
    composed = not cfg.nodes
    loop_node = "control_loop" if composed else "motor_controller"
    buses = {b: {**v, "channel": f"{link}/{b}"} for b, v in spec.node(loop_node).params["buses"].items()}
    spec = spec.override(loop_node, buses=buses)
    if composed:
        shm = f"{link}/loop"
        spec = spec.override("control_loop", imu_port=f"{link}/imu", shm=shm).override("loop_bridge", shm=shm)
        wd_buses = {b: {**v, "channel": f"{link}/{b}"} for b, v in spec.node("loop_watchdog").params["buses"].items()}
        spec = spec.override("loop_watchdog", buses=wd_buses, heartbeat=f"{shm}/{HEARTBEAT}")
    if cfg.realtime is not None:
        if composed:
            spec = _override_loop(spec, realtime_priority=cfg.realtime)
        else:
            ctl = {**spec.node("motor_controller").params.get("controller", {}), "realtime_priority": cfg.realtime}
            spec = spec.override("motor_controller", controller=ctl)
        notes.append(f"control thread at SCHED_FIFO {cfg.realtime} where the OS allows (root/CAP_SYS_NICE)")
    if cfg.slow:
        spec = at_normal_priority(spec)
        notes.append(f"--slow {cfg.slow:g}: the robot's nodes at normal priority (FIFO threads ignore a CFS quota)")
    if not composed:
        imu_fields = _param_fields("imu")
        if "port" in imu_fields:
            spec = spec.override("imu", port=f"{link}/imu")
        elif "serial" in imu_fields:
            spec = spec.override("imu", port=None).override("imu", serial={"port": f"{link}/imu"})
    policy = Path(cfg.policy)
    if not policy.is_file() and not policy.is_absolute():  # run from elsewhere: the checkout's policies/
        policy = Path(__file__).resolve().parents[2] / cfg.policy if (
            Path(__file__).resolve().parents[2] / cfg.policy).is_file() else policy
    if not policy.is_file():
        policy = zero_policy(link_dir.parent / "zero_policy.onnx", cfg.robot)
        notes.append(f"no policy file {cfg.policy}: a zero-action policy (nominal pose, the real policy node) "
                     "stands in: the robot stands, it does not walk")
    extra = dict(cfg.policy_params)
    if cfg.action_scale is not None:
        extra["action_scale"] = cfg.action_scale
    if composed:
        spec = _override_loop(spec, policy=str(policy.resolve()), **extra)
    else:
        spec = spec.override("policy", policy=str(policy.resolve()), **extra)
    killed = {KILL_TARGET[d.partition("@")[0]] for d in cfg.drills if d.startswith(STACK_DRILLS)}
    if killed:  # the graph must outlive the killed process: the watchdogs act
        spec = replace(spec, nodes=tuple(replace(n, required=False) if n.name in killed else n for n in spec.nodes))
    missing = [n.name for n in spec.nodes if _node_class(n.kind) is None]
    for name in missing:
        notes.append(f"node {name} ({spec.node(name).kind}) is not in this checkout: left out")
    spec = spec.without(*missing) if missing else spec
    extra_nodes = []
    if cfg.joystick:
        extra_nodes.append(NodeSpec("joystick", "joystick", {"source": cfg.joystick, "max_vx": max(abs(cfg.vx), 0.1)}))
    if cfg.record:
        from slider_stack.nodes.recorder import RecorderParams

        topics = {**RecorderParams().topics, TRUTH_TOPIC: ros_type(M.Odometry)}
        extra_nodes.append(NodeSpec("recorder", "recorder", {"path": str(Path(cfg.record).resolve()),
                                                             "topics": topics}, stop_order=90))
    if cfg.foxglove:
        extra_nodes.append(NodeSpec("telemetry", "telemetry", {}, stop_order=90, required=False))
    twin_side, robot_side = cpu_split() if cfg.pin else (None, None)
    if twin_side is not None:
        notes.append(f"CPUs: the twin and the walk's monitor on {sorted(twin_side)}, the robot's nodes on "
                     f"{sorted(robot_side)} (--no-pin to share them)")
    twin = replace(spec, name="twin", nodes=(replace(spec.node("twin"), cpus=twin_side),))
    if cfg.miswire:  # the build itself, not the stack's (calibrated) idea of it
        twin = replace(twin, robot=str(Path(cfg.twin_robot).resolve()) if cfg.twin_robot else None)
    robot = replace(spec, name="robot", nodes=tuple(replace(n, cpus=robot_side) for n in spec.nodes if n.name != "twin")
                    + tuple(replace(n, cpus=twin_side) for n in extra_nodes))
    return twin, robot


def _override_loop(spec: GraphSpec, **loop: Any) -> GraphSpec:
    """The composed loop node with some of its ``loop:`` (``LoopConfig``) settings replaced."""
    return spec.override("control_loop", loop={**spec.node("control_loop").params.get("loop", {}), **loop})


def at_normal_priority(spec: GraphSpec) -> GraphSpec:
    """Every robot node at normal priority: no process priority, no control or reader thread priority."""
    nodes = []
    for n in spec.nodes:
        if n.name == "twin":
            nodes.append(n)
            continue
        params = dict(n.params)
        if isinstance(params.get("loop"), dict):
            params["loop"] = {**params["loop"], "realtime_priority": None}
        if isinstance(params.get("controller"), dict):
            params["controller"] = {**params["controller"], "realtime_priority": None}
        nodes.append(replace(n, realtime_priority=None, params=params))
    return replace(spec, nodes=tuple(nodes))


def cpu_split() -> tuple[tuple[int, ...] | None, tuple[int, ...] | None]:
    """(twin's CPUs, robot's CPUs): the first usable CPU for the twin, the rest for the robot's nodes (the robot's
    computer runs no physics: the twin must not take the stack's CPU time); (None, None) with fewer than 2."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if len(cpus) < 2:
        return None, None
    return (cpus[0],), tuple(cpus[1:])


def _wait_links(link_dir: Path, names: tuple[str, ...], launcher: Launcher, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while not all((link_dir / n).exists() for n in names):
        if launcher.exited():
            raise RuntimeError(f"the twin exited before its ports came up; see {launcher.run_dir}/twin.log")
        if time.monotonic() > end:
            raise RuntimeError(f"the twin's ports did not appear in {link_dir} within {timeout_s:.0f} s")
        time.sleep(0.05)


def rmse_at_stamps(t_est: np.ndarray, est: np.ndarray, t_truth: np.ndarray, truth: np.ndarray) -> float:
    """RMSE of the estimate's rows (N, k) against the truth (M, k) linearly interpolated at each estimate's own
    stamp; the error of a row is its k-vector's norm. Estimates outside the truth's span or not finite are left
    out (nothing is extrapolated); NaN when none is left."""
    t_est, t_truth = np.asarray(t_est, float), np.asarray(t_truth, float)
    est = np.asarray(est, float).reshape(len(t_est), -1)
    truth = np.asarray(truth, float).reshape(len(t_truth), -1)
    if est.shape[1] != truth.shape[1]:
        raise ValueError(f"estimate has {est.shape[1]} columns, truth {truth.shape[1]}")
    if len(t_truth) < 2 or np.any(np.diff(t_truth) <= 0):
        if len(t_truth) >= 2:
            raise ValueError("truth stamps must increase strictly")
        return math.nan
    ok = (t_est >= t_truth[0]) & (t_est <= t_truth[-1]) & np.all(np.isfinite(est), axis=1)
    if not ok.any():
        return math.nan
    ref = np.column_stack([np.interp(t_est[ok], t_truth, truth[:, k]) for k in range(truth.shape[1])])
    return float(np.sqrt(np.mean(np.sum((est[ok] - ref) ** 2, axis=1))))


def estimate_errors(odom: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """The estimate's horizontal world velocity, vx and height RMSE against the twin's truth at each estimate's
    stamp: ``odom`` rows as Monitor.odom (body velocity turned to the world by the estimate's own orientation),
    ``truth`` rows as Monitor.truth. On the twin's flat floor world z is the height above the ground under the
    feet (the estimator's height contract, docs/estimation.md)."""
    keys = ("estimator_vel_rmse_mps", "estimator_vx_rmse_mps", "estimator_height_rmse_m")
    if len(odom) == 0 or len(truth) < 2:
        return dict.fromkeys(keys, math.nan)
    truth = truth[np.argsort(truth[:, 6], kind="stable")]
    truth = truth[np.concatenate([[True], np.diff(truth[:, 6]) > 0])]  # one row per stamp
    t_est, t_tr = odom[:, 11], truth[:, 6]
    v_world = quat_rotate(odom[:, 4:8], odom[:, 8:11])
    return {"estimator_vel_rmse_mps": rmse_at_stamps(t_est, v_world[:, :2], t_tr, truth[:, 4:6]),
            "estimator_vx_rmse_mps": rmse_at_stamps(t_est, v_world[:, 0], t_tr, truth[:, 4]),
            "estimator_height_rmse_m": rmse_at_stamps(t_est, odom[:, 3], t_tr, truth[:, 3])}


def summarise(cfg: WalkConfig, mon: Monitor, walk_t0: float, walk_t1: float, stats: dict[str, Any]) -> dict[str, Any]:
    """The walk's summary from the monitor's series and the nodes' stats files."""
    tr = np.array(mon.truth) if mon.truth else np.zeros((0, 7))
    walking = tr[(tr[:, 0] >= walk_t0) & (tr[:, 0] <= walk_t1)] if len(tr) else tr
    twin = stats.get("twin", {}).get("twin", {})
    on_own = tr[(tr[:, 0] >= mon.release_t) & (tr[:, 0] <= walk_t1)] if len(tr) else tr
    falls = int(bool(len(on_own) and on_own[:, 3].min() < FALL_HEIGHT_M))  # after walk_t1 the motors go off
    out: dict[str, Any] = {"falls": falls, "distance_m": math.nan, "commanded_distance_m": cfg.vx * (walk_t1 - walk_t0),
                           "mean_vx_err_mps": math.nan, "estimator_drift_pct": None, "loop_us_p99": None,
                           "missed_deadlines": None, **estimate_errors(np.zeros((0, 12)), tr)}
    if len(walking) >= 2:
        out["distance_m"] = float(walking[-1, 1] - walking[0, 1])
        first = walk_t1 - cfg.window_s if cfg.window_s > 0 else walk_t0 + min(2.0, 0.25 * (walk_t1 - walk_t0))
        late = walking[walking[:, 0] >= first]
        out["mean_vx_err_mps"] = float(abs(late[:, 4].mean() - cfg.vx)) if len(late) else math.nan
        od = np.array(mon.odom) if mon.odom else np.zeros((0, 12))
        od = od[(od[:, 0] >= walk_t0) & (od[:, 0] <= walk_t1)] if len(od) else od
        out.update(estimate_errors(od, tr))
        if len(od) >= 2:
            true_d = walking[-1, 1:3] - walking[0, 1:3]
            est_d = od[-1, 1:3] - od[0, 1:3]
            walked = float(np.linalg.norm(true_d))
            out["estimator_drift_m"] = float(np.linalg.norm(est_d - true_d))
            out["estimator_distance_m"] = float(est_d[0])  # along x, as the estimate saw the walk
            if walked >= 0.2:  # a percentage of a near-zero distance says nothing
                out["estimator_drift_pct"] = float(100.0 * out["estimator_drift_m"] / walked)
    mc = stats.get("motor_controller", {})
    if mc.get("loop_us_p99") is not None:  # state out -> estimate -> policy -> goal back, in the controller
        out["loop_us_p99"], out["loop_us_p50"] = float(mc["loop_us_p99"]), float(mc["loop_us_p50"])
        out["loop_samples"] = int(mc.get("loop_samples", 0))
    if mon.hops_us:
        out["loop_hops_us_p50_p99"] = {k: [round(x) for x in percentiles(v)] for k, v in mon.hops_us.items() if v}
    if mc:
        misses = sum(int(t.get("deadline_misses", 0)) for t in mc.get("timers", []) if t.get("name") == "states")
        out["missed_deadlines"] = int(mc.get("overruns", 0)) + misses
        out["controller_mode"] = mc.get("mode")
        out["controller_reason"] = mc.get("reason")
        out["controller_ticks"] = mc.get("controller_ticks")
        out["loop_stage_us"] = None  # the separate nodes: per-stage times live in each node's stats
        out["loop_sched_policy"] = ("SCHED_FIFO" if mc.get("realtime") else "SCHED_OTHER") + \
            " (the motor controller's thread; separate node processes)"
    cl = stats.get("control_loop", {})
    if cl:  # the composed loop: the same keys from its own counters, plus its stages and scheduling
        lat = cl.get("loop_latency_us") or {}
        out["loop_us_p99"], out["loop_us_p50"] = lat.get("p99"), lat.get("p50")
        out["loop_samples"] = int(lat.get("n", 0))
        out["missed_deadlines"] = cl.get("misses")
        out["max_consecutive_misses"] = cl.get("max_consecutive_misses")
        out["controller_mode"] = cl.get("mode")
        out["controller_reason"] = cl.get("reason")
        out["controller_ticks"] = cl.get("ticks")
        out["loop_stage_us"] = cl.get("loop_stage_us")
        out["loop_sched_policy"] = cl.get("sched_policy")
        out["loop_handoff_dropped"] = cl.get("handoff_dropped")
        out["estimator_rest_updates"] = cl.get("estimator_rest_updates")
        out["estimator_gyro_bias"] = cl.get("estimator_gyro_bias")
        out["dds_drain_us"] = stats.get("loop_bridge", {}).get("dds_drain_us")
    wd = stats.get("loop_watchdog", {})
    if wd:
        out["watchdog_trips"] = wd.get("trips")
    if twin:
        out["twin_timing"] = twin.get("timing")
    if mon.status is not None:
        out["controller_error"] = mon.status.error
    out["estimator_degraded_msgs"] = mon.degraded
    out["controller_events"] = mon.controller_events
    out["drills"] = stats.get("twin", {}).get("drills", []) + mon.drill_log
    return out


def walk(cfg: WalkConfig) -> dict[str, Any]:
    """Run one walk; the summary dict (SUMMARY_KEYS plus details, ``notes`` and ``run_dir``)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(cfg.run_dir) if cfg.run_dir else Path("runs") / "walk" / f"{stamp}-{os.getpid()}"
    link_dir = run_dir / "ports"
    notes: list[str] = []
    twin_spec, robot_spec = build_graph(cfg, link_dir.resolve(), notes)
    domain = random.SystemRandom().randint(100, 200)  # a private DDS domain: other graphs on this host stay out
    say = (lambda s: None) if cfg.quiet else (lambda s: print(f"[walk] {s}", flush=True))
    for n in notes:
        say(n)
    own_cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    twin_cpus = twin_spec.nodes[0].cpus
    if twin_cpus is not None:  # the monitor's DDS threads (started below) stay off the robot's CPUs
        os.sched_setaffinity(0, set(twin_cpus))
    quota = None
    if cfg.slow:
        quota = CpuQuota(cfg.slow, len(robot_spec.nodes[0].cpus or os.sched_getaffinity(0)))
        quota.create()  # SlowUnavailable (a clear message) where the cgroup cpu controller is not ours to use
        notes.append(quota.describe())
    host_t0 = cpu_times()
    twin = Launcher(twin_spec, run_dir=run_dir / "twin", domain_id=domain).start()
    robot: Launcher | None = None
    mon: Monitor | None = None
    reason = "done"
    walk_t0 = walk_t1 = time.monotonic()
    try:
        _wait_links(link_dir, ("can0", "can1", "imu"), twin, 60.0)

        desc = D.load(cfg.robot) if cfg.robot else D.default()
        mon = Monitor(domain, not cfg.joystick, desc.joint_names, np.array(desc.nominal_pose)).start()
        robot = Launcher(robot_spec, run_dir=run_dir / "robot", domain_id=domain)
        if quota is not None:
            robot.on_spawn = quota.add  # each node process into the quota's cgroup as it starts
        robot.start()
        say(f"twin and {len(robot_spec.nodes)} robot nodes up ({', '.join(n.name for n in robot_spec.nodes)}); "
            f"domain {domain}; logs in {run_dir}")
        reason = _phases(cfg, mon, robot, twin, say)
        walk_t0, walk_t1 = mon.walk_t0, mon.walk_t1
    finally:
        results = {}
        if robot is not None:
            results.update(robot.stop(reason).nodes)
        results.update(twin.stop(reason).nodes)
        if mon is not None:
            mon.close()
        if twin_cpus is not None and own_cpus is not None:
            os.sched_setaffinity(0, own_cpus)
        if quota is not None:
            quota.remove()
    host = cpu_shares(host_t0, cpu_times())  # steal: the hypervisor's share, which no priority escapes
    stats = {name: dict(r.stats) for name, r in results.items()}
    summary = summarise(cfg, mon, walk_t0, walk_t1, stats) if mon is not None else {k: None for k in SUMMARY_KEYS}
    summary.update(reason=reason, notes=notes, run_dir=str(run_dir),
                   exit_codes={n: r.exit_code for n, r in results.items()},
                   slow=quota.as_dict() if quota is not None else None, host_cpu=host)
    if (link_dir / "qpos.npy").exists():  # with its host clock times (qpos_t.npy) and the walk's window on it
        summary["trajectory"] = str(link_dir / "qpos.npy")
        summary["walk_window_monotonic_s"] = [walk_t0, walk_t1]
    figure = _estimate_figure(mon, walk_t0, walk_t1, run_dir, notes) if mon is not None else ""
    if figure:
        summary["figures"] = [figure]
    if cfg.video:
        summary["video"] = _render(cfg, link_dir, notes, (walk_t0 - VIDEO_MARGIN_S, walk_t1 + VIDEO_MARGIN_S))
    return summary


def _estimate_figure(mon: Monitor, walk_t0: float, walk_t1: float, run_dir: Path, notes: list[str]) -> str:
    """estimate.png in the run folder: the estimator's position against the twin's truth while walking."""
    if len(mon.truth) < 2 or len(mon.odom) < 2:
        return ""
    tr, od = np.array(mon.truth), np.array(mon.odom)
    tr, od = tr[(tr[:, 0] >= walk_t0) & (tr[:, 0] <= walk_t1)], od[(od[:, 0] >= walk_t0) & (od[:, 0] <= walk_t1)]
    if len(tr) < 2 or len(od) < 2:
        notes.append("too short a walk for estimate.png")
        return ""
    return str(estimate_vs_truth(tr, od, run_dir / "estimate.png", t0=walk_t0,
                                 title="Twin walk: the robot's estimate against the twin's truth"))


def _phases(cfg: WalkConfig, mon: Monitor, robot: Launcher, twin: Launcher, say: Any) -> str:
    """Harness -> stand -> walk; returns why it ended ('done', or a node that died)."""
    def dead() -> str | None:
        for launcher in (robot, twin):
            for p in launcher.procs.values():
                if p.poll() is not None and p.spec.required:
                    return f"node {p.spec.name} exited with {p.exit_code}"
        return None

    end = time.monotonic() + cfg.release_timeout_s
    while not (mon.truth and mon.truth[-1][3] > 0 and _released(mon)):
        if (why := dead()) or time.monotonic() > end:
            mon.walk_t0 = mon.walk_t1 = time.monotonic()
            return why or f"the harness did not let go within {cfg.release_timeout_s:.0f} s (stack not standing)"
        time.sleep(0.05)
    mon.release_t = time.monotonic()
    say("harness released: standing")
    time.sleep(cfg.settle_s)
    mon.standing_up = False  # hand over to the policy
    mon.enable = True
    mon.vx = cfg.vx
    mon.walk_t0 = time.monotonic()
    say(f"walking at {cfg.vx:+.2f} m/s for {cfg.seconds:.0f} s")
    end = mon.walk_t0 + cfg.seconds
    kills = sorted((_drill_time(d), d.partition("@")[0]) for d in cfg.drills if d.startswith(STACK_DRILLS))
    reason = "done"
    shown = progress.bar(round(cfg.seconds), f"walking at {cfg.vx:+.2f} m/s", unit="s") if cfg.walk_bar else None
    while time.monotonic() < end:
        if shown is not None and (t := int(time.monotonic() - mon.walk_t0)) > shown.n:
            shown.update(min(t, round(cfg.seconds)) - shown.n)
            if mon.truth:
                shown.set_postfix_str(f"x {mon.truth[-1][1]:+.2f} m", refresh=False)
        if why := dead():
            reason = why
            break
        if kills and time.monotonic() - mon.release_t >= kills[0][0]:
            _, fault = kills.pop(0)
            proc = robot.procs.get(KILL_TARGET[fault])
            if proc is not None and proc.poll() is None:
                proc.popen.kill()
                mon.drill_log.append({"fault": fault, "on_s": time.monotonic() - mon.release_t,
                                      "t_monotonic": time.monotonic()})
                say(f"drill: {KILL_TARGET[fault]} process killed (SIGKILL)")
        time.sleep(0.05)
    mon.walk_t1 = time.monotonic()
    mon.vx = 0.0
    if shown is not None:
        if reason == "done":
            shown.update(max(0, round(cfg.seconds) - shown.n))
        shown.close()
    return reason


def _released(mon: Monitor) -> bool:
    """The harness let go once the torso moves off its held pose (the ground truth shows any motion)."""
    if len(mon.truth) < 2:
        return False
    z0 = mon.truth[0][3]
    return any(abs(t[3] - z0) > 1e-4 for t in mon.truth[-20:])


def _render(cfg: WalkConfig, link_dir: Path, notes: list[str], window: tuple[float, float] | None = None) -> str:
    """Render the logged trajectory (within ``window``, host monotonic s, where the twin logged its times) in a
    fresh process (the GL backend is fixed when mujoco is first imported)."""
    path = link_dir / "qpos.npy"
    if not path.exists():
        notes.append("no trajectory logged: no video")
        return ""
    times = link_dir / "qpos_t.npy"
    if window is not None and times.exists():  # the walk, not the wait for the harness
        t, q = np.load(times), np.load(path)
        keep = (t >= window[0]) & (t <= window[1])
        if keep.sum() >= 2:
            path = link_dir / "qpos_video.npy"
            np.save(path, q[keep])
    if not cfg.quiet:
        print(f"[walk] rendering {cfg.video} ({len(np.load(path)) / 30:.1f} s of trajectory)", flush=True)
    code = "import sys; from slider_stack.twin.walk import render_replay; render_replay(*sys.argv[1:])"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    view = f"{cfg.video_view}:{cfg.video_size[0]}x{cfg.video_size[1]}" + (f":{cfg.vx}" if cfg.video_overlay else "")
    rc, last = progress.run_child([sys.executable, "-c", code, str(path), cfg.video, cfg.robot or "", view], env)
    if rc != 0:
        notes.append(f"video not written: {last or f'exit {rc}'}")
        return ""
    return cfg.video


def render_replay(qpos_file: str, video: str, robot: str = "", view: str = "track") -> None:
    """Write ``video`` (MP4, 30 fps) from a twin trajectory (T, nq) saved by the twin node; ``view`` is
    CAMERA[:WxH[:VX]] (VX: draw the overlay with that commanded speed)."""
    camera, size, vx = (view.split(":") + ["", ""])[:3]
    w, h = (int(v) for v in size.split("x")) if size else (WIDTH, HEIGHT)
    qpos = np.load(qpos_file)
    model = build_model(D.load(robot) if robot else D.default())
    data = mujoco.MjData(model)
    data.qpos[:] = qpos[0]
    frame = iter(qpos)

    def advance() -> None:
        data.qpos[:] = next(frame, data.qpos)
        mujoco.mj_forward(model, data)

    render_video(model, data, video, len(qpos) / 30.0, advance, fps=30, camera=camera or "track", width=w,
                 height=h, overlay=Overlay((float(vx), 0.0)) if vx else None,
                 shown=progress.bar(len(qpos), f"video {Path(video).name}", unit="frame"))


def format_summary(s: dict[str, Any]) -> str:
    """The human summary."""
    def f(x: Any, spec: str, unit: str = "") -> str:
        return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:{spec}}{unit}"

    lines = [
        f"walk: {s.get('reason')}",
        f"  falls                 {s.get('falls')}",
        (f"  distance              {f(s.get('distance_m'), '.2f', ' m')} of "
         f"{f(s.get('commanded_distance_m'), '.2f', ' m')} commanded"),
        f"  mean vx error         {f(s.get('mean_vx_err_mps'), '.3f', ' m/s')}",
        (f"  estimator drift       {f(s.get('estimator_drift_pct'), '.1f', ' %')} of the distance walked"
         f" ({f(s.get('estimator_drift_m'), '.3f', ' m')})"),
        (f"  estimate RMSE         velocity {f(s.get('estimator_vel_rmse_mps'), '.3f', ' m/s')} (horizontal), "
         f"height {f(s.get('estimator_height_rmse_m'), '.3f', ' m')} against the twin's truth"),
        (f"  control loop p99      {f(s.get('loop_us_p99'), '.0f', ' us')}"
         " (the newest reply a policy command used -> that command's write)"),
        f"  missed 10 ms deadlines {s.get('missed_deadlines')}",
        f"  loop scheduling       {s.get('loop_sched_policy') or 'n/a'}",
    ]
    stages = s.get("loop_stage_us") or {}
    if stages:
        lines.append("  loop stages p50/p99   " + ", ".join(f"{k} {v['p50']:.0f}/{v['p99']:.0f}"
                                                             for k, v in stages.items()) + " us")
    if s.get("slow"):
        sl = s["slow"]
        lines.append(f"  --slow {sl['factor']:g}: cgroup {sl['cgroup']} quota {sl['quota_us']} us per "
                     f"{sl['period_us']} us on {sl['cpus']} CPU(s), robot side at normal priority")
    tt = s.get("twin_timing") or {}
    if tt:
        lines.append(f"  twin real-time factor {tt.get('realtime_factor', 0):.3f}, lag p99 {fmt(tt.get('lag_ms_p99'))} ms,"
                     f" slipped {tt.get('slipped_s', 0):.2f} s")
    if s.get("controller_reason"):
        lines.append(f"  controller: {s.get('controller_mode')} ({s.get('controller_reason')})")
    for n in s.get("notes", []):
        lines.append(f"  note: {n}")
    lines.append(f"  logs: {s.get('run_dir')}")
    return "\n".join(lines)


def json_line(s: dict[str, Any]) -> str:
    """One JSON object (NaN as null) for --json."""
    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x

    return json.dumps(clean(s), default=str)
