"""Telemetry: a real Foxglove WebSocket client sees the forwarded ROS 2 topics and the robot's /tf."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import time

import numpy as np
import pytest
import websockets

from slider_stack.graph import messages as M
from slider_stack.graph.transport import Context
from slider_stack.nodes.telemetry import RobotTransforms
from slider_stack.robot import description as D


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening_on_loopback_only(port: int) -> bool:
    rows = open("/proc/net/tcp").read().splitlines()[1:] + open("/proc/net/tcp6").read().splitlines()[1:]
    local = [r.split()[1] for r in rows if r.split()[3] == "0A" and int(r.split()[1].split(":")[1], 16) == port]
    return bool(local) and all(a.startswith("0100007F") for a in local)


async def _client(port: int, ctx: Context, names: list[str]) -> dict:
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:
        channels, got = {}, {}
        end = time.monotonic() + 20
        subscribed = False
        pub = ctx.publisher("joint_states", M.JointState, "sensor_data")
        next_pub = 0.0
        while time.monotonic() < end and len(got) < 2:
            if time.monotonic() >= next_pub:  # 100 Hz, like the robot
                q = np.linspace(0, 0.1, len(names))
                pub.publish_arrays(names, position=q, velocity=q * 0, effort=q * 0)
                next_pub = time.monotonic() + 0.01
            try:
                raw = await asyncio.wait_for(ws.recv(), 0.05)
            except TimeoutError:
                continue
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
                if not subscribed and "/joint_states" in channels and "/tf" in channels:
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": 1, "channelId": channels["/joint_states"]["id"]},
                        {"id": 2, "channelId": channels["/tf"]["id"]}]}))
                    subscribed = True
            elif raw[0] == 1:  # message data: opcode, subscription id u32, log time u64, payload
                (sub_id,) = struct.unpack_from("<I", raw, 1)
                got.setdefault(sub_id, bytes(raw[13:]))
        return {"channels": channels, "got": got}


def test_foxglove_client_sees_joint_states_and_tf(domain, spawn, tmp_path, monkeypatch):
    port = _free_port()
    monkeypatch.setenv("SLIDER_NODE_STATS", str(tmp_path / "stats.json"))
    proc = spawn("telemetry", json.dumps({"port": port, "tf_rate_hz": 20}))
    try:
        for _ in range(200):
            if _listening_on_loopback_only(port):
                break
            time.sleep(0.05)
        assert _listening_on_loopback_only(port), "server must bind 127.0.0.1 by default"
        names = list(D.default().joint_names)
        res = asyncio.run(_client(port, Context(), names))
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0].decode()
    assert proc.returncode == 0, out
    js = res["channels"]["/joint_states"]
    assert js["encoding"] == "cdr" and js["schemaName"] == "sensor_msgs/msg/JointState"
    assert "float64[] position" in js["schema"]
    assert res["channels"]["/imu"]["schemaName"] == "sensor_msgs/msg/Imu"
    assert M.JointState.deserialize(res["got"][1]).name == names
    assert 2 in res["got"], (out, open(tmp_path / "stats.json").read(), res["got"].keys())
    assert len(res["got"][2]) > 100  # a FrameTransforms with every body


def test_robot_transforms_are_forward_kinematics():
    tf = RobotTransforms(None)
    q = np.array(D.default().nominal_pose)
    rows = tf.compute(q, np.array([0.0, 0.0, 0.8]), np.array([1.0, 0, 0, 0]))
    by_child = {c: (p, t, r) for p, c, t, r in rows}
    assert by_child["base_link"][0] == "odom"
    np.testing.assert_allclose(by_child["base_link"][1], [0, 0, 0.8])
    for p, c, t, r in rows:
        assert abs(np.linalg.norm(r) - 1) < 1e-9
    # the slide moves the right leg rod along the slide axis: FK must see it
    q2 = q.copy()
    q2[list(tf.joint_names).index("right_slide")] += 0.1
    moved = {c: t for _, c, t, _ in tf.compute(q2, np.zeros(3), np.array([1.0, 0, 0, 0]))}
    still = {c: t for _, c, t, _ in tf.compute(q, np.zeros(3), np.array([1.0, 0, 0, 0]))}
    diff = [c for c in moved if not np.allclose(moved[c], still[c])]
    assert len(diff) == 1 and "right" in diff[0]


@pytest.mark.slow
def test_tf_on_dds_for_ros_tools(domain, spawn, spin):
    proc = spawn("telemetry", json.dumps({"port": _free_port(), "tf_rate_hz": 20}))
    try:
        ctx = Context()
        tf = []
        ctx.subscription("tf", M.TFMessage, tf.append)
        pub = ctx.publisher("joint_states", M.JointState, "sensor_data")
        names = list(D.default().joint_names)

        def send():
            pub.publish_arrays(names, position=np.array(D.default().nominal_pose), velocity=np.zeros(10),
                               effort=np.zeros(10))
            return tf

        assert spin(ctx, send, 30)
    finally:
        proc.terminate()
        proc.communicate(timeout=20)
    frames = {t.child_frame_id: t.header.frame_id for t in tf[-1].transforms}
    assert frames["base_link"] == "odom" and len(frames) >= 10
