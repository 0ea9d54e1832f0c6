"""Node graph: one-way JointState latency between two processes, and the joint state -> policy -> goal loop.

One-way: a `talker` node process publishes 10-joint JointStates; this process receives them and times
(receive - stamp) on the shared wall clock. The loop: this process plays the plant at the motor rate (IMU, then
JointState stamped s), the `estimator` node answers with odom (stamp s), the `policy` node (ONNX, trigger odom,
50 Hz) with joint goals (stamp s); loop = goal arrival - s. Baselines in the same run: raw UDP between two
processes (the OS's floor for one hop), the loop through a bare `relay` node (the transport's floor for two
hops), and the generic vs the fixed-layout CDR codec. Headline numbers run the nodes at SCHED_FIFO priority as
deployed (where allowed); normal-priority numbers are reported too. Targets: one-way p99 <= 1000 us, loop p99
<= 3000 us (the control period is 10 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph.cdr import FlatCodec, codec
from slider_stack.graph.launch import Launcher, graph_from_dict
from slider_stack.graph.testing import isolated_domain, spin_until
from slider_stack.graph.transport import Context
from slider_stack.latency import summary
from slider_stack.learn.export import PolicyWeights, to_onnx
from slider_stack.robot import description as D
from slider_stack.sim.observation import observation_size

WARMUP = 50


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--samples, --loop-seconds, --policy, --realtime-priority."""
    p.add_argument("--samples", type=int, default=2000, help="one-way samples (at 200 Hz; default 2000)")
    p.add_argument("--loop-seconds", type=float, default=8.0, help="loop run time per variant, s (default 8)")
    p.add_argument("--policy", help="ONNX policy for the loop (default policies/walk.onnx if present, else a "
                   "random MLP of the trained size, 256x128)")
    p.add_argument("--realtime-priority", type=int, default=50,
                   help="SCHED_FIFO priority of the nodes for the headline numbers (0: normal priority only)")


def _pct(a: list[float] | np.ndarray) -> dict[str, float | int | None]:
    return summary(a)


_UDP_PEER = """
import os, socket, sys, time
if int(sys.argv[3]):
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[3])))
    except OSError:
        pass
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.connect(("127.0.0.1", int(sys.argv[1])))
for i in range(int(sys.argv[2])):
    s.send(str(time.time_ns()).encode()); time.sleep(0.005)
"""


def set_priority(priority: int | None) -> bool:
    """This process's main thread to SCHED_FIFO `priority` (None: normal); whether it took (needs privilege)."""
    try:
        if priority:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        else:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True
    except (OSError, AttributeError):
        return False


def udp_one_way(n: int, priority: int | None) -> list[float]:
    """One-way latencies (us) of n datagrams from another process at 200 Hz: the OS's floor for one hop."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(10)
    peer = subprocess.Popen([sys.executable, "-c", _UDP_PEER, str(rx.getsockname()[1]), str(n), str(priority or 0)])
    out = []
    try:
        for _ in range(n):
            data = rx.recv(64)
            out.append((time.time_ns() - int(data)) / 1e3)
    except TimeoutError:
        pass
    finally:
        peer.wait(timeout=30)
        rx.close()
    return out[WARMUP:]


def dds_one_way(n: int, priority: int | None) -> tuple[list[float], dict[str, Any]]:
    """One-way JointState latencies (us) from a talker node process to this process."""
    ctx = Context()
    lat: list[float] = []
    ctx.subscription("joint_states", M.JointState, lambda m: lat.append((time.time_ns() - m.stamp_ns) / 1e3),
                     "sensor_data", mode="arrays")
    spec = graph_from_dict({"name": "bench_one_way", "nodes": [
        {"kind": "talker", "params": {"rate_hz": 200.0, "joints": 10}, "realtime_priority": priority}]})
    with tempfile.TemporaryDirectory() as tmp, Launcher(spec, run_dir=tmp) as g:
        spin_until(ctx, lambda: len(lat) >= n + WARMUP, n / 200.0 + 30)
        g.stop("done")
    ctx.close()
    return lat[WARMUP:], {}


def make_policy_file(path: Path, desc: D.RobotDescription) -> Path:
    """A random MLP with the trained layout (history 3, 256x128 tanh), exported like a trained policy."""
    rng = np.random.default_rng(0)
    d = observation_size(3)
    sizes = [d, 256, 128, 10]
    layers = tuple((rng.normal(0, 1 / np.sqrt(i), (o, i)).astype(np.float32), np.zeros(o, np.float32))
                   for i, o in zip(sizes[:-1], sizes[1:]))
    w = PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 10.0, 1e-8, layers, "tanh")
    return to_onnx(w, path, {"joint_names": list(desc.joint_names), "nominal_pose": list(desc.nominal_pose),
                             "action_scale": [0.3, 0.6, 0.1, 0.3, 0.3] * 2, "history": 3, "gait_period_s": 0.8,
                             "policy_rate_hz": desc.policy_rate_hz})


def loop(seconds: float, policy: str | None, priority: int | None, relay_only: bool) -> tuple[list[float], dict]:
    """Loop latencies (us): plant (here) -> estimator -> policy -> goals (here), or through one relay node."""
    desc = D.default()
    ctx = Context()
    lat: list[float] = []
    if relay_only:
        nodes = [{"kind": "relay", "realtime_priority": priority}]
    else:
        nodes = [{"kind": "estimator", "realtime_priority": priority},
                 {"kind": "policy", "params": {"policy": policy}, "realtime_priority": priority}]
    ctx.subscription("joint_goals", M.JointCommand, lambda m: lat.append((time.time_ns() - m.stamp_ns) / 1e3),
                     "default", mode="arrays")
    js = ctx.publisher("joint_states", M.JointState, "sensor_data")
    imu = ctx.publisher("imu", M.Imu, "sensor_data")
    op = ctx.publisher("operator", M.OperatorCommand)
    q, z = np.array(desc.nominal_pose), np.zeros(10)
    flat = FlatCodec(M.Imu)
    imu_values = np.zeros(flat.size)  # level and still: identity orientation, gravity on z
    imu_values[flat.slices["orientation.w"]] = 1.0
    imu_values[flat.slices["linear_acceleration.z"]] = 9.81
    stats: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        g = Launcher(graph_from_dict({"name": "bench_loop", "nodes": nodes}), run_dir=tmp).start()
        try:
            spin_until(ctx, lambda: js.matched() > 0, 30)
            period = 1.0 / desc.motor_rate_hz
            start = time.monotonic()
            next_t = start
            warm = 0
            while time.monotonic() - start < seconds + 3.0:
                now = time.time_ns()
                hdr = M.Header(M.Time.from_ns(now), "imu")
                op.publish(M.OperatorCommand(hdr, enable=True))
                imu.publish_flat(("imu",), imu_values, now)
                now = time.time_ns()  # the loop starts at the joint state
                js.publish_arrays(desc.joint_names, stamp_ns=now, position=q, velocity=z, effort=z)
                if time.monotonic() - start < 3.0:  # discovery and estimator start-up, not timed
                    warm = len(lat)
                next_t += period
                while (left := next_t - time.monotonic()) > 0:  # receive goals while waiting for the next tick
                    ctx.spin_once(left)
        finally:
            res = g.stop("done")
        stats = {k: v.stats for k, v in res.nodes.items()}
    ctx.close()
    return lat[warm:], stats


def codec_baseline() -> dict[str, float]:
    """Encode + decode time (us) of a 10-joint JointState: generic Cyclone serializer vs the fixed-layout codec."""
    names = list(D.default().joint_names)
    q = np.linspace(0, 1, 10)
    msg = M.JointState(name=names, position=q.tolist(), velocity=q.tolist(), effort=q.tolist())
    data = msg.serialize()
    c = codec(M.JointState)
    n = 2000
    generic = timeit.timeit(lambda: M.JointState.deserialize(msg.serialize()), number=n) / n * 1e6
    fast = timeit.timeit(lambda: c.decode(c.encode(1, names, position=q, velocity=q, effort=q)), number=n) / n * 1e6
    assert c.encode(0, names, position=q, velocity=q, effort=q) == data
    return {"codec_generic_us": generic, "codec_fast_us": fast, "codec_speedup": generic / fast}


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run every measurement; headline with SCHED_FIFO nodes where allowed, normal priority alongside."""
    os.environ["ROS_DOMAIN_ID"] = str(isolated_domain())
    prio = args.realtime_priority or None
    out: dict[str, Any] = {"load_avg_1min": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        policy = args.policy or ("policies/walk.onnx" if Path("policies/walk.onnx").exists() else
                                 str(make_policy_file(Path(tmp) / "bench_policy.onnx", D.default())))
        out["policy"] = policy if args.policy or "bench_policy" not in policy else "random MLP 256x128 (no trained)"
        variants = [("", prio)] + ([("_normal", None)] if prio else [])
        for suffix, p in variants:
            # both ends at the variant's priority: this process (before its DDS threads start) and the nodes
            out[f"realtime{suffix}"] = bool(p) and set_priority(p)
            udp = _pct(udp_one_way(args.samples, p))
            out[f"udp_one_way_us_p50{suffix}"], out[f"udp_one_way_us_p99{suffix}"] = udp["p50"], udp["p99"]
            one, _ = dds_one_way(args.samples, p)
            o = _pct(one)
            out[f"one_way_us_p50{suffix}"], out[f"one_way_us_p99{suffix}"] = o["p50"], o["p99"]
            out[f"one_way_us_max{suffix}"] = o["max"]
            lp, st = loop(args.loop_seconds, policy, p, relay_only=False)
            lo = _pct(lp) if lp else {"p50": float("nan"), "p99": float("nan"), "n": 0}
            out[f"loop_us_p50{suffix}"], out[f"loop_us_p99{suffix}"] = lo["p50"], lo["p99"]
            out[f"loop_samples{suffix}"] = lo["n"]
            pol = st.get("policy", {})
            out[f"policy_compute_us_p99{suffix}"] = pol.get("compute_us_p99")
            rl, _ = loop(args.loop_seconds, policy, p, relay_only=True)
            r = _pct(rl) if rl else {"p50": float("nan"), "p99": float("nan")}
            out[f"relay_rtt_us_p50{suffix}"], out[f"relay_rtt_us_p99{suffix}"] = r["p50"], r["p99"]
        set_priority(None)
    out["one_way_over_udp_p99"] = out["one_way_us_p99"] / udp["p99"]
    out["loop_over_relay_p99"] = out["loop_us_p99"] / out["relay_rtt_us_p99"]
    out.update(codec_baseline())
    out["realtime_priority"] = prio
    out["target_one_way_us_p99"], out["target_loop_us_p99"] = 1000.0, 3000.0
    out["one_way_ok"] = out["one_way_us_p99"] <= 1000.0
    out["loop_ok"] = out["loop_us_p99"] <= 3000.0
    out["load_avg_1min_end"] = os.getloadavg()[0]
    return json.loads(json.dumps(out))
