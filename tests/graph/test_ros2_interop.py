"""Against a real ROS 2: a Jazzy rclpy node (Fast DDS) in its own venv sees the running graph as ROS 2 tools do.

The ROS 2 venv is `.venv-ros` at the repository root (`.ci/run` makes it; by hand: `python3 -m venv .venv-ros &&
.venv-ros/bin/pip install -r .ci/ros2-requirements.txt`) or SLIDER_ROS_PYTHON. Without it the test skips, except
under CI=true, where a skip is a failure. The rclpy process gets only ROS_DOMAIN_ID: ROS 2's defaults otherwise.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from slider_stack.graph import launch as L
from slider_stack.graph import messages as M
from slider_stack.graph import sockets
from slider_stack.graph.transport import Context, QosProfile
from slider_stack.hardware.imu.emulator import EmulatedPico, PtyPico

ROOT = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).with_name("ros2_probe.py")
NODES = ("sim", "policy", "imu")


def ros_python() -> str:
    """The ROS 2 venv's python, or skip (fail under CI=true)."""
    exe = os.environ.get("SLIDER_ROS_PYTHON") or str(ROOT / ".venv-ros" / "bin" / "python")
    if Path(exe).exists():
        return exe
    why = f"no ROS 2 venv at {exe} (.ci/run makes it; see this file's docstring)"
    if os.environ.get("CI") == "true":
        pytest.fail(why + ": under CI=true the interop test must run")
    pytest.skip(why)


def _feed(port: PtyPico, stop: threading.Event) -> None:
    pico = EmulatedPico()
    gyro, acc = np.array([0.01, -0.02, 0.03]), np.array([0.0, 0.0, 9.81])
    while not stop.is_set():
        try:
            port.write(pico.step(gyro, acc))
        except OSError:
            return
        time.sleep(1 / 208)


def _ours(m: object) -> dict:
    """The stack's message as the probe writes the ROS 2 one."""
    st = [m.header.stamp.sec, m.header.stamp.nanosec]
    v3 = lambda v: [v.x, v.y, v.z]  # noqa: E731
    q = lambda v: [v.x, v.y, v.z, v.w]  # noqa: E731
    if isinstance(m, M.JointState):
        return {"stamp": st, "name": list(m.name), "position": list(m.position), "velocity": list(m.velocity),
                "effort": list(m.effort)}
    if isinstance(m, M.Imu):
        return {"stamp": st, "frame_id": m.header.frame_id, "orientation": q(m.orientation),
                "angular_velocity": v3(m.angular_velocity), "linear_acceleration": v3(m.linear_acceleration)}
    return {"stamp": st, "frame_id": m.header.frame_id, "child_frame_id": m.child_frame_id,
            "position": v3(m.pose.pose.position), "orientation": q(m.pose.pose.orientation),
            "linear": v3(m.twist.twist.linear), "angular": v3(m.twist.twist.angular)}


def test_a_real_rclpy_node_sees_the_graph_and_drives_the_policy(tmp_path, domain):
    exe = ros_python()
    port = PtyPico(tmp_path / "ttyPICO")
    stop = threading.Event()
    threading.Thread(target=_feed, args=(port, stop), daemon=True).start()
    graph = {"name": "interop", "nodes": [
        {"name": "sim", "kind": "sim_plant"},
        {"name": "policy", "kind": "policy",
         "params": {"policy": str(ROOT / "policies" / "walk.onnx"), "require_enable": False}},
        {"name": "imu", "kind": "imu", "params": {"port": port.path}}]}
    (tmp_path / "g.yaml").write_text(yaml.safe_dump(graph))
    ctx = Context()  # what the stack published, keyed by stamp (reliable: none missed on a busy machine)
    ours: dict[str, dict] = {"joint_states": {}, "imu": {}, "odom": {}}
    for topic, typ in (("joint_states", M.JointState), ("imu", M.Imu), ("odom", M.Odometry)):
        ctx.subscription(topic, typ, lambda m, t=topic: ours[t].__setitem__(
            (m.header.stamp.sec, m.header.stamp.nanosec), _ours(m)), QosProfile(reliable=True, depth=500))
    out = tmp_path / "probe.json"
    launcher = L.Launcher(L.load_graph(tmp_path / "g.yaml"), run_dir=tmp_path / "run")
    try:
        launcher.start()
        # the probe gets ROS 2's defaults: no ROS_* variable but the domain, no Cyclone or Fast DDS file
        env = {k: v for k, v in os.environ.items() if not k.startswith(("ROS_", "CYCLONEDDS", "FASTRTPS", "RMW_"))}
        probe = subprocess.Popen([exe, str(PROBE), str(out), "--nodes", ",".join(NODES), "--messages", "20",
                                  "--cmd-vx", "0.2", "--timeout", "40"],
                                 env={**env, "ROS_DOMAIN_ID": str(domain)}, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT)
        sockets_seen = {}
        while probe.poll() is None:
            ctx.spin_once(0.02)
            for name, p in launcher.procs.items():  # every node's DDS sockets, read from /proc during the run
                if p.poll() is None:
                    sockets_seen[name] = sockets.udp_sockets(p.popen.pid)
        log = probe.communicate()[0].decode(errors="replace")
        for _ in range(25):
            ctx.spin_once(0.02)  # the last samples the probe took
    finally:
        launcher.stop("test done")
        stop.set()
        port.close()
        ctx.close()
    res = launcher.result
    assert out.exists(), log
    seen = json.loads(out.read_text())
    assert probe.returncode == 0, (log, {k: len(v) for k, v in seen["messages"].items()},
                                   {n: L.tail(r.log) for n, r in res.nodes.items()})
    # (a) every node of the graph, with its endpoints, as `ros2 node list` / `ros2 node info` show them
    assert {n for n, ns in seen["nodes"] if ns == "/"} >= set(NODES)
    assert "/joint_states" in seen["endpoints"]["sim"]["publishers"]
    assert "/imu" in seen["endpoints"]["imu"]["publishers"]
    assert {"/cmd_vel", "/joint_states", "/odom"} <= set(seen["endpoints"]["policy"]["subscriptions"])
    assert "/joint_goals" in seen["endpoints"]["policy"]["publishers"]
    # (b) JointState, Imu and Odometry as the stack published them (reliable ROS 2 default subscriptions)
    for topic, msgs in seen["messages"].items():
        assert len(msgs) >= 20, topic
        for m in msgs:
            assert m == ours[topic].get(tuple(m["stamp"])), (topic, m["stamp"])
    assert seen["messages"]["joint_states"][-1]["name"][0] and seen["messages"]["imu"][-1]["frame_id"] == "imu"
    # (c) the policy obeys the ROS 2 node's cmd_vel
    stats = res.nodes["policy"].stats
    assert stats["received"]["cmd_vel"] > 0 and stats["v_ref"] == [0.2, 0.0], stats
    # with the defaults every DDS socket of every node is on loopback
    assert set(sockets_seen) == set(NODES)
    for name, socks in sockets_seen.items():
        assert len(socks) >= 3 and all(s.address == "127.0.0.1" for s in socks), (name, socks)
    print(f"rclpy saw the nodes after {seen['t_nodes_s']:.2f} s", file=sys.stderr)
