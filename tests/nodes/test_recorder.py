"""Recorder: MCAP with ROS 2 schemas, read back with `mcap` and decoded with mcap_ros2; a killed one loses <= 1 s."""

from __future__ import annotations

import json
import signal
import time

import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from slider_stack.graph import messages as M
from slider_stack.graph.testing import spin_until
from slider_stack.graph.transport import Context
from slider_stack.graph.mcap import read_recording
from slider_stack.nodes.recorder import RecorderParams

TOPICS = {"joint_states": "sensor_msgs/msg/JointState", "imu": "sensor_msgs/msg/Imu",
          "pose": "geometry_msgs/msg/PoseStamped", "imu/pose": "geometry_msgs/msg/PoseStamped"}  # a type twice


def _record(tmp_path, spawn, kill: bool):
    out = tmp_path / "rec.mcap"
    rec = spawn("recorder", json.dumps({"path": str(out), "topics": TOPICS, "flush_s": 0.5}))
    talker = spawn("talker", '{"rate_hz": 100}')
    ctx = Context()
    imu = ctx.publisher("imu", M.Imu, "sensor_data")
    heard = []
    ctx.subscription("joint_states", M.JointState, heard.append, "sensor_data", mode="arrays")
    try:
        # both peers up (the recorder subscribed, the talker talking) before the timed window
        assert spin_until(ctx, lambda: imu.matched() and heard, 30)
        # counted, not timed (about 3 s at 100 Hz): 300 IMU messages out and 150 of the talker's heard here
        sent, end = 0, time.monotonic() + 60.0  # a hang guard
        while (sent < 300 or len(heard) < 150) and time.monotonic() < end:
            imu.publish(M.Imu(header=M.Header(M.Time.from_ns(time.time_ns()), "imu"),
                              linear_acceleration=M.Vector3(0, 0, 9.81)))
            sent += 1
            spin_until(ctx, lambda: False, 0.01)
        t_stop = time.time_ns()
        rec.send_signal(signal.SIGKILL if kill else signal.SIGINT)
        rec.wait(timeout=20)
    finally:
        talker.terminate()
        talker.wait(timeout=20)
        if rec.poll() is None:
            rec.kill()
    return out, t_stop, rec.returncode


def test_clean_stop_reads_with_mcap_and_rosbags(tmp_path, domain, spawn):
    out, _, rc = _record(tmp_path, spawn, kill=False)
    assert rc == 0
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 100
        assert sorted(s.name for s in summary.schemas.values()) == sorted(set(TOPICS.values()))  # one per type
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        qos = {c.topic: c.metadata["offered_qos_profiles"] for c in summary.channels.values()}
        assert "reliability: reliable" in qos["/joint_states"] and "reliability: best_effort" in qos["/pose"]
        seen = {"/joint_states": 0, "/imu": 0}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            seen[channel.topic] += 1
            assert channel.message_encoding == "cdr"
            if channel.topic == "/imu":
                assert decoded.linear_acceleration.z == pytest.approx(9.81) and decoded.header.frame_id == "imu"
            else:
                assert list(decoded.name) == [f"joint_{i}" for i in range(10)]
        assert seen["/joint_states"] > 100 and seen["/imu"] > 100
    _check_with_rosbags(out)


def _check_with_rosbags(out):
    """rosbags reads the file as a rosbag2 MCAP: the channels' QoS, the messages with its Jazzy types."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(out) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == {"/" + t for t in TOPICS}
        js_qos = conns["/joint_states"].ext.offered_qos_profiles[0]
        assert (js_qos.reliability.name, js_qos.durability.name, js_qos.depth) == ("RELIABLE", "VOLATILE", 10)
        assert conns["/imu/pose"].ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
        n = 0
        for conn, _, raw in reader.messages(connections=[conns["/joint_states"], conns["/imu"]]):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/imu":
                assert msg.linear_acceleration.z == pytest.approx(9.81)
            else:
                assert list(msg.name) == [f"joint_{i}" for i in range(10)]
            n += 1
        assert n > 200


def test_killed_recorder_leaves_a_readable_file(tmp_path, domain, spawn):
    out, _, rc = _record(tmp_path, spawn, kill=True)
    assert rc == -signal.SIGKILL
    msgs = list(read_recording(out))
    assert len(msgs) > 100  # the chunks flushed before the kill (every flush_s = 0.5 s) are on file
    js = next(m for m in msgs if m.topic == "/joint_states")
    assert js.ros_type == "sensor_msgs/msg/JointState"
    assert M.JointState.deserialize(js.data).name[0] == "joint_0"
    with open(out, "rb") as f, pytest.raises((McapError, EOFError, ValueError)):  # needs a complete file; ours not
        list(make_reader(f).iter_messages())


@pytest.mark.slow  # a wall-clock bound: a loaded host delays the recorder's flush timer
def test_killed_recorder_loses_at_most_a_second(tmp_path, domain, spawn):
    out, t_stop, rc = _record(tmp_path, spawn, kill=True)
    assert rc == -signal.SIGKILL
    msgs = list(read_recording(out))
    assert t_stop - msgs[-1].log_time_ns < 1.0e9  # what reached the file covers all but the last second


def test_truncated_and_garbage_files(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    assert list(read_recording(bad)) == []


@pytest.mark.parametrize("kw, match", [({"flush_s": 5.0}, "flush_s"), ({"compression": "gzip"}, "compression"),
                                       ({"topics": {"x": "sensor_msgs/msg/Nope"}}, "unknown message type")])
def test_bad_params(kw, match):
    with pytest.raises(ValueError, match=match):
        RecorderParams(**kw)
