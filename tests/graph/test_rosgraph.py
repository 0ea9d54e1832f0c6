"""ros_discovery_info: rmw_dds_common's ParticipantEntitiesInfo with the endpoints' DDS GUIDs, as rmw publishes it."""

from __future__ import annotations

import pytest

from slider_stack.graph import messages as M
from slider_stack.graph import rosgraph as G
from slider_stack.graph.transport import Context, QosProfile


def test_graph_info_lists_nodes_with_their_endpoint_guids(domain, spin):
    ctx = Context()
    ctx.declare_node("talker")
    pub = ctx.publisher("joint_states", M.JointState, node="talker")
    sub = ctx.subscription("cmd_vel", M.TwistStamped, node="talker")
    ctx.publisher("chatter", M.String)  # made without a node: a topic, but nobody's
    ctx.declare_node("loop", "/robot")  # a second node on the same participant (one process, several nodes)
    goals = ctx.publisher("joint_goals", M.JointCommand, node="loop")
    late = Context()  # a tool that starts later still gets the latest info (transient local, keep last 1)
    infos = []
    late.subscription(G.DISCOVERY_TOPIC, late.graph.ParticipantInfo, infos.append,
                      QosProfile(**G.DISCOVERY_QOS), dds_name=G.DISCOVERY_TOPIC)
    assert spin(late, lambda: any(len(i.node_entities_info_seq) == 2 for i in infos), 10)
    info = next(i for i in infos if len(i.node_entities_info_seq) == 2)
    assert bytes(info.gid.data) == ctx.guid and len(info.gid.data) == 16
    node, loop = info.node_entities_info_seq
    assert (loop.node_namespace, loop.node_name, [bytes(g.data) for g in loop.writer_gid_seq]) == (
        "/robot", "loop", [goals.guid])
    assert (node.node_namespace, node.node_name) == ("/", "talker")
    writers = {bytes(g.data) for g in node.writer_gid_seq}
    assert pub.guid in writers and len(writers) == 1
    assert [bytes(g.data) for g in node.reader_gid_seq] == [sub.guid]
    ctx.close()
    late.close()


def test_humble_gids_are_24_bytes_and_names_are_checked(monkeypatch):
    monkeypatch.setenv("SLIDER_ROS_DISTRO", "humble")
    assert G.ros_distro() == "humble"
    assert list(G.to_gid(bytes(range(16)), "humble").data) == list(range(16)) + [0] * 8
    assert list(G.to_gid(bytes(range(16)), "jazzy").data) == list(range(16))
    monkeypatch.setenv("SLIDER_ROS_DISTRO", "iron")
    with pytest.raises(ValueError, match="SLIDER_ROS_DISTRO"):
        G.ros_distro()
    for bad in ("2fast", "motor-controller", ""):
        with pytest.raises(ValueError, match="node name"):
            G.validate_node_name(bad)
    with pytest.raises(ValueError, match="namespace"):
        G.validate_node_name("ok", "robot")
