"""The shipped graph files: they load, every node's ports resolve, inputs have producers, and policy_check runs."""

from __future__ import annotations

import pytest

from slider_stack.bench.graph import make_policy_file
from slider_stack.graph import launch as L
from slider_stack.graph.commands import dot, wiring
from slider_stack.robot import description as D

LISTENERS = {"recorder", "telemetry"}  # they listen to every topic, published or not


def test_shipped_graphs_are_listed():
    assert {"robot", "robot_nodes", "twin", "twin_nodes", "policy_check"} <= set(L.shipped_graphs())


@pytest.mark.parametrize("name", ["robot", "robot_nodes", "policy_check"])
def test_every_input_has_a_producer(name):
    spec = L.load_graph(name)
    rows = wiring(spec)
    produced = {(t, typ) for _, d, t, typ in rows if d == "out"}
    kinds = {n.name: n.kind for n in spec.nodes}
    missing = [(node, t) for node, d, t, typ in rows
               if d == "in" and kinds[node] not in LISTENERS and (t, typ) not in produced]
    assert missing == []
    assert dot(spec).count("->") == len(rows)


def test_robot_graph_stops_motors_first_and_scales_actions():
    spec = L.load_graph("robot_nodes")
    first = min(spec.nodes, key=lambda n: n.stop_order)
    assert first.kind == "motor_controller"
    assert spec.node("policy").params["action_scale"] == 0.75
    assert spec.node("telemetry").params["host"] == "127.0.0.1"


@pytest.mark.parametrize("name", ["robot", "twin"])
def test_robot_and_twin_graphs_run_the_composed_loop_with_its_bridge_and_watchdog(name):
    from slider_stack.control.core import LoopConfig
    from slider_stack.graph.run import node_class

    spec = L.load_graph(name)
    first = min(spec.nodes, key=lambda n: n.stop_order)
    assert first.kind == "control_loop"  # the loop stops (motors off) first, its watchdog right after
    assert spec.node("loop_watchdog").stop_order < min(n.stop_order for n in spec.nodes
                                                      if n.kind not in ("control_loop", "loop_watchdog"))
    loop = spec.node("control_loop").params
    cfg = LoopConfig.from_dict(loop["loop"])  # every key known
    assert cfg.action_scale == (0.75 if name == "robot" else 1.0)
    assert spec.node("loop_bridge").params["shm"] == loop["shm"]
    assert spec.node("loop_watchdog").params["heartbeat"].startswith(loop["shm"])
    assert set(spec.node("loop_watchdog").params["buses"]) == set(loop["buses"])
    assert (spec.node("loop_watchdog").realtime_priority or 0) > cfg.realtime_priority  # never starved by it
    from slider_stack.graph.params import parse
    from slider_stack.nodes import NODES

    for n in spec.nodes:  # every node's parameters parse
        if n.kind in NODES:
            parse(node_class(n.kind).Params, n.params, n.name)
