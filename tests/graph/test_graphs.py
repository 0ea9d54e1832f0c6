"""The shipped graph files: they load, every node's ports resolve, inputs have producers, and policy_check runs."""

from __future__ import annotations

import pytest

from slider_stack.bench.graph import make_policy_file
from slider_stack.graph import launch as L
from slider_stack.graph.commands import dot, wiring
from slider_stack.robot import description as D

LISTENERS = {"recorder", "telemetry"}  # they listen to every topic, published or not


def test_shipped_graphs_are_listed():
    assert {"robot", "twin", "policy_check"} <= set(L.shipped_graphs())


@pytest.mark.parametrize("name", ["robot", "policy_check"])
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
    spec = L.load_graph("robot")
    first = min(spec.nodes, key=lambda n: n.stop_order)
    assert first.kind == "motor_controller"
    assert spec.node("policy").params["action_scale"] == 0.75
    assert spec.node("telemetry").params["host"] == "127.0.0.1"


def test_policy_check_closes_the_loop(tmp_path, domain):
    policy = make_policy_file(tmp_path / "p.onnx", D.default())
    spec = L.load_graph("policy_check").override("policy", policy=str(policy)).override(
        "joystick", script=[{"t": 0.0, "enable": True, "vx": 0.2}, {"t": 3.0, "vx": 0.0}]).override(
        "recorder", path=str(tmp_path / "run.mcap")).override("telemetry", port=0)
    res = L.run_graph(spec, 60, run_dir=tmp_path / "run")
    assert res.reason == "node joystick exited with 0"  # the script's end stops the graph
    for name, r in res.nodes.items():
        assert r.exit_code == 0, (name, L.tail(r.log))
    pol, sim = res.nodes["policy"].stats, res.nodes["sim"].stats
    assert pol["steps"] > 50 and pol["skipped_nonfinite"] == 0
    assert sim["goals"] > 50 and sim["sim_time_s"] > 1.0  # real-time paced, slower on a loaded machine
    assert res.nodes["recorder"].stats["messages"] > 500
