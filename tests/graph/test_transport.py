"""Publish/subscribe between real processes over loopback DDS, QoS semantics, bad input on the wire."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from slider_stack.graph import messages as M
from slider_stack.graph import transport as T


def test_topic_names_follow_ros2():
    assert T.dds_topic("joint_states") == "rt/joint_states"
    assert T.dds_topic("/slider/node_status") == "rt/slider/node_status"
    for bad in ("", "/", "2x", "a b", "a//b", None):
        with pytest.raises(ValueError):
            T.dds_topic(bad)


def test_qos_profiles_are_ros2_defaults():
    assert T.PROFILES["sensor_data"] == T.QosProfile(reliable=False, transient_local=False, depth=5)
    assert T.PROFILES["default"] == T.QosProfile(reliable=True, transient_local=False, depth=10)
    with pytest.raises(ValueError, match="choose one of"):
        T.qos_profile("fast")
    with pytest.raises(ValueError, match="positive"):
        T.QosProfile(depth=0)


def test_discovery_follows_ros2_variables():
    D = T.discovery_from_env
    assert D({}) == T.Discovery(0, "LOCALHOST", (), "")  # the safe default: this machine only
    assert D({}).loopback_only and D({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}).loopback_only
    sub = D({"ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": "10.0.0.2; robot"})
    assert sub == T.Discovery(7, "SUBNET", ("10.0.0.2", "robot"), "") and not sub.loopback_only
    assert D({"SLIDER_DDS": "network"}).range == "SUBNET"
    assert D({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_LOCALHOST_ONLY": "1",
              "ROS_STATIC_PEERS": "10.0.0.2"}) == T.Discovery(0, "LOCALHOST", (), "")  # the older switch wins
    assert not D({"ROS_STATIC_PEERS": "10.0.0.2"}).loopback_only  # a named remote peer must be reachable
    assert not D({"CYCLONEDDS_URI": "file:///mine.xml"}).loopback_only
    for env, field in (({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LAN"}, "ROS_AUTOMATIC_DISCOVERY_RANGE"),
                       ({"ROS_LOCALHOST_ONLY": "yes"}, "ROS_LOCALHOST_ONLY"),
                       ({"ROS_STATIC_PEERS": "a b"}, "ROS_STATIC_PEERS"), ({"SLIDER_DDS": "wifi"}, "SLIDER_DDS"),
                       ({"ROS_DOMAIN_ID": "999"}, "0..232")):
        with pytest.raises(ValueError, match=field):
            D(env)


def test_cyclone_config_per_range():
    local = T.cyclone_config(T.discovery_from_env({}))
    assert '<NetworkInterface address="127.0.0.1"/>' in local and "<AllowMulticast>false</AllowMulticast>" in local
    assert '<Peer Address="127.0.0.1" PruneDelay="inf"/>' in local
    off = T.cyclone_config(T.discovery_from_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}))
    assert 'AddLocalhost="false"' in off and "<Peer " not in off and "127.0.0.1" in off
    peers = T.cyclone_config(T.discovery_from_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                                   "ROS_STATIC_PEERS": "10.0.0.2"}))
    assert '<Peer Address="10.0.0.2"' in peers and "AllowMulticast" not in peers and "NetworkInterface" not in peers
    for env in ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"},
                {"CYCLONEDDS_URI": "file:///mine.xml"}):
        assert T.cyclone_config(T.discovery_from_env(env)) is None  # Cyclone's defaults / the user's file


def test_loopback_context_binds_every_socket_to_loopback(domain):
    from slider_stack.graph import sockets

    ctx = T.Context()
    mine = sockets.udp_sockets()
    assert mine and all(s.address == "127.0.0.1" for s in mine), mine
    # the redirection applies only while a loopback domain is made: a SUBNET one in the same process binds as
    # Cyclone does (0.0.0.0), or its multicast and remote peers could not reach it
    wide = T.Context(domain + 1, env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert any(s.address == "0.0.0.0" for s in sockets.udp_sockets()), sockets.udp_sockets()
    wide.close()
    ctx.close()


def test_joint_states_between_processes(domain, spawn, spin):
    ctx = T.Context()
    got = []
    ctx.subscription("joint_states", M.JointState, got.append, "sensor_data", mode="arrays")
    proc = spawn("talker", '{"rate_hz": 200, "joints": 10}', duration=20)
    try:
        assert spin(ctx, lambda: len(got) >= 50, 20), proc.stdout.read1().decode() if proc.poll() else ""
    finally:
        proc.terminate()
        out = proc.communicate(timeout=10)[0].decode()
    assert proc.returncode == 0, out  # SIGTERM is a clean stop
    ticks = [m["position"][0] for m in got]
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)
    assert got[-1].names == tuple(f"joint_{i}" for i in range(10))
    np.testing.assert_array_equal(got[-1]["velocity"], np.full(10, ticks[-1]))


_LATCHED_WRITER = textwrap.dedent("""
    import sys, time
    from slider_stack.graph import messages as M
    from slider_stack.graph.transport import Context
    ctx = Context()
    pub = ctx.publisher("slider/config", M.String, "latched")
    pub.publish(M.String("first"))
    pub.publish(M.String("latest"))
    imu = ctx.publisher("imu", M.Imu, "sensor_data")
    print("ready", flush=True)
    end = time.time() + float(sys.argv[1])
    while time.time() < end:
        imu.publish(M.Imu(header=M.Header(frame_id="imu"), angular_velocity=M.Vector3(0.1, 0.2, 0.3)))
        time.sleep(0.01)
""")


def test_qos_latched_and_incompatible(domain, spin):
    proc = subprocess.Popen([sys.executable, "-c", _LATCHED_WRITER, "15"], stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b"ready"
        ctx = T.Context()
        latched, imu_best, imu_reliable = [], [], []
        ctx.subscription("slider/config", M.String, latched.append, "latched")
        ctx.subscription("imu", M.Imu, imu_best.append, "sensor_data")
        # a reliable reader cannot match a best-effort writer (DDS/ROS 2 request-offered semantics)
        rel = ctx.subscription("imu", M.Imu, imu_reliable.append, "default")
        assert spin(ctx, lambda: latched and len(imu_best) > 20, 15)
        assert [m.data for m in latched] == ["latest"]  # late joiner gets the last latched sample only
        assert imu_best[-1].angular_velocity == M.Vector3(0.1, 0.2, 0.3) and imu_best[-1].header.frame_id == "imu"
        assert imu_reliable == [] and rel.matched() == 0
    finally:
        proc.kill()
        proc.wait()


def test_garbage_is_refused_and_bad_samples_are_counted(domain, spin):
    ctx = T.Context()
    got = []
    sub = ctx.subscription("joint_states", M.JointState, got.append, "default", mode="arrays")
    pub = ctx.publisher("joint_states", M.JointState, "default")
    with pytest.raises(RuntimeError, match="write on joint_states failed"):
        pub.publish_raw(b"\x00\x01\x00\x00" + b"\xff" * 16)  # Cyclone validates CDR against the type
    pub.publish_arrays(["a"], position=np.ones(1))
    assert spin(ctx, lambda: got, 5)
    assert sub.errors == 0 and got[0].names == ("a",)
    sub._codec = None  # a decoder that fails on this input is counted, the node keeps running
    sub.msg_type = M.Imu
    pub.publish_arrays(["a"], position=np.ones(1))
    assert spin(ctx, lambda: sub.errors == 1, 5) and len(got) == 1


def test_endpoint_argument_errors(domain):
    ctx = T.Context()
    pub = ctx.publisher("chatter", M.String)
    with pytest.raises(TypeError, match="carries String"):
        pub.publish(M.Bool(True))
    with pytest.raises(TypeError, match="no array codec"):
        pub.publish_arrays(["a"], position=[1.0])
    with pytest.raises(TypeError, match="already carries"):
        ctx.publisher("chatter", M.Bool)
    with pytest.raises(ValueError, match="mode"):
        ctx.subscription("chatter", M.String, mode="numpy")


def _multicast_interface() -> str | None:
    """A non-loopback interface that is up and multicast-capable (Linux /sys flags), or None."""
    up, loopback, multicast = 0x1, 0x8, 0x1000
    for flags in sorted(Path("/sys/class/net").glob("*/flags")):
        f = int(flags.read_text(), 16)
        if f & up and f & multicast and not f & loopback:
            return flags.parent.name
    return None


@pytest.mark.slow
@pytest.mark.skipif(_multicast_interface() is None, reason="no multicast-capable interface: plain DDS discovery "
                     "(multicast SPDP) cannot work here")
def test_plain_dds_discovery_with_subnet_range(domain, monkeypatch, spawn, spin):
    """ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: Cyclone's defaults (multicast SPDP, as across machines). Skipped only
    where no interface can carry multicast (decided before the run); where one can, no discovery is a failure."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    ctx = T.Context()
    got = []
    ctx.subscription("joint_states", M.JointState, got.append, "sensor_data", mode="arrays")
    proc = spawn("talker", "{}", duration=20)
    try:
        ok = spin(ctx, lambda: len(got) > 10, 15)
    finally:
        proc.kill()
        proc.wait()
    assert ok, f"no joint_states over plain DDS discovery although {_multicast_interface()} carries multicast"
    assert got[-1].names[0] == "joint_0"


def test_rosbag2_qos_yaml_reads_back_with_rosbags():
    from rosbags.rosbag2.metadata import parse_qos

    for distro in ("jazzy", "humble"):
        (q,) = parse_qos(T.rosbag2_qos("latched", distro))
        assert (q.reliability.name, q.durability.name, q.history.name, q.depth) == (
            "RELIABLE", "TRANSIENT_LOCAL", "KEEP_LAST", 1)
    assert "reliability: best_effort" in T.rosbag2_qos("sensor_data")
    assert "reliability: 2" in T.rosbag2_qos("sensor_data", "humble")
