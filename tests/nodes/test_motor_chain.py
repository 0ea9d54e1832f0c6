"""Motor controller and joint controller nodes as processes, on emulated AK motors (python-can ak_emulator)."""

from __future__ import annotations

import json
import signal

import numpy as np

from slider_stack.graph import launch as L
from slider_stack.graph import messages as M
from slider_stack.graph.transport import Context
from slider_stack.kinematics.transmission import Transmission
from slider_stack.robot import description as D

# the test is niced on a shared machine: stale-feedback detection (10 periods by default) is relaxed so a starved
# reader thread cannot latch the error state before the watchdog under test acts
EMULATED = {"buses": {"can0": {"interface": "ak_emulator", "channel": "can0"},
                      "can1": {"interface": "ak_emulator", "channel": "can1"}},
            "controller": {"safety": {"stale_periods": 100}}}


def _controller_io(ctx: Context) -> tuple[list, list, object]:
    """The motor controller's states and status as they arrive, and a publisher of its goals."""
    states, status = [], []
    ctx.subscription("motor_states", M.MotorState, states.append, "sensor_data", mode="arrays")
    ctx.subscription("controller_status", M.ControllerStatus, status.append)
    return states, status, ctx.publisher("motor_goals", M.MotorCommand)


def _stop(proc) -> str:
    """SIGINT the controller and wait for it; its output."""
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=20)[0].decode()


def _stats_after_clean_exit(proc, out: str, tmp_path) -> dict:
    """Its stats, after checking it exited cleanly with every emulated motor disabled."""
    assert proc.returncode == 0, out
    stats = json.loads((tmp_path / "mc.json").read_text())
    assert stats["emulated_motors_enabled"] == {"can0": [False] * 5, "can1": [False] * 5}
    return stats


def test_watchdog_disables_the_motors_when_goals_stop(domain, spawn, spin, tmp_path, monkeypatch):
    monkeypatch.setenv("SLIDER_NODE_STATS", str(tmp_path / "mc.json"))
    proc = spawn("motor_controller", json.dumps(EMULATED))
    try:
        ctx = Context()
        states, status, goals = _controller_io(ctx)
        assert spin(ctx, lambda: len(states) > 5 and status, 30), proc.stdout.read1().decode()
        hold = states[-1]["position"].copy()
        names = states[-1].names
        assert names == D.default().motor_names and np.all(np.isfinite(hold))
        for _ in range(100):  # a healthy goal source: counted in goals, not seconds (about 1 s at 100 Hz)
            goals.publish_arrays(names, position=hold)
            spin(ctx, lambda: False, 0.01)
        assert status[-1].enabled and status[-1].state == M.ControllerStatus.__ros_constants__[1][2]
        n = len(status)  # the goal source "crashes"
        assert spin(ctx, lambda: any(s.watchdog_tripped for s in status[n:]), 30)  # a hang guard
        tripped = next(s for s in status[n:] if s.watchdog_tripped)
        # the 500 ms watchdog, on the node's own clock: not before the last goal is 0.5 s old (less the few us
        # between the controller's stamp of it and the node's); the one-period bound is in test_can_safety
        assert tripped.goal_age > 0.45, tripped.goal_age
        assert not status[-1].enabled and "watchdog" in status[-1].error
    finally:
        out = _stop(proc)
    stats = _stats_after_clean_exit(proc, out, tmp_path)
    assert stats["mode"] in ("watchdog", "stopped") and stats["goals"] >= 50


def test_a_dead_node_stops_the_graph_motors_first(tmp_path, domain):
    spec = L.graph_from_dict({"name": "chain", "nodes": [
        {"kind": "joint_controller"},
        {"kind": "fault", "params": {"after_s": 3.0, "how": "kill"}},
        {"kind": "motor_controller", "params": EMULATED},
    ]})
    with L.Launcher(spec, run_dir=tmp_path / "run") as g:
        reason = g.wait(timeout_s=60)
    res = g.result
    assert reason.startswith("node fault exited")
    assert res.stop_sequence == ("motor_controller", "joint_controller")
    mc = res.nodes["motor_controller"]
    assert mc.exit_code == 0, L.tail(mc.log)
    assert mc.stats["emulated_motors_enabled"] == {"can0": [False] * 5, "can1": [False] * 5}
    jc = res.nodes["joint_controller"].stats
    assert jc["received"]["motor_states"] > 50 and jc["published"]["joint_states"] > 50
    assert jc["dropped_states"] == 0


def test_joint_controller_maps_both_ways(domain, spawn, spin):
    desc = D.default()
    tr = Transmission.from_description(desc)
    proc = spawn("joint_controller")
    try:
        ctx = Context()
        mgoals, jstates = [], []
        ctx.subscription("motor_goals", M.MotorCommand, mgoals.append, mode="arrays")
        ctx.subscription("joint_states", M.JointState, jstates.append, "sensor_data", mode="arrays")
        jgoal = ctx.publisher("joint_goals", M.JointCommand)
        mstate = ctx.publisher("motor_states", M.MotorState, "sensor_data")
        q = np.array(desc.nominal_pose) + 0.02
        names = list(reversed(desc.joint_names))  # any order: matched by name
        def send():
            jgoal.publish_arrays(names, stamp_ns=123, position=q[::-1])
            jgoal.publish_arrays(names, stamp_ns=124, position=np.full(10, np.nan))
            m = tr.joint_to_motor(q, np.zeros(10), np.zeros(10))
            mstate.publish_arrays(desc.motor_names, stamp_ns=456, position=m.pos, velocity=m.vel, torque=m.tau)
            return True

        assert spin(ctx, lambda: send() and mgoals and jstates, 20)  # resend until discovery matched
        want = tr.joint_to_motor(q)
        g = mgoals[0]
        assert g.stamp_ns == 123 and g.names == desc.motor_names
        np.testing.assert_allclose(g["position"], want.pos, atol=1e-9)
        np.testing.assert_allclose(g["kp"], [m.kp for m in desc.motors])
        js = jstates[0]
        assert js.stamp_ns == 456 and js.names == desc.joint_names
        np.testing.assert_allclose(js["position"], q, atol=1e-7)
        spin(ctx, lambda: False, 0.3)
        assert {m.stamp_ns for m in mgoals} == {123}  # every NaN goal (stamp 124) was dropped
    finally:
        out = _stop(proc)
    assert proc.returncode == 0, out


def test_operator_estop_disables_at_once_and_latches(domain, spawn, spin, tmp_path, monkeypatch):
    monkeypatch.setenv("SLIDER_NODE_STATS", str(tmp_path / "mc.json"))
    proc = spawn("motor_controller", json.dumps(EMULATED))
    try:
        ctx = Context()
        states, status, goals = _controller_io(ctx)
        op = ctx.publisher("operator", M.OperatorCommand)
        assert spin(ctx, lambda: states and status and status[-1].enabled, 30)
        hold, names = states[-1]["position"].copy(), states[-1].names
        n0 = len(status)
        op.publish(M.OperatorCommand(estop=True, source="test"))
        assert spin(ctx, lambda: status[-1].state == 3, 5)
        # published on the spot (counted, not timed): the 10 Hz status timer gets at most one status in before
        # it, or two when the node's thread stalled past a tick meanwhile
        first = next(i for i in range(n0, len(status)) if status[i].state == 3)
        assert first - n0 <= 2 and not status[-1].enabled
        for _ in range(30):  # goals after an e-stop are ignored: it latches
            goals.publish_arrays(names, position=hold)
            spin(ctx, lambda: False, 0.01)
        assert status[-1].state == 3 and not status[-1].enabled
    finally:
        out = _stop(proc)
    stats = _stats_after_clean_exit(proc, out, tmp_path)
    assert stats["estop"] and stats["goals"] == 0


def test_publish_states_mode_is_checked() -> None:
    import pytest

    from slider_stack.nodes.motor_controller import MotorControllerParams

    assert MotorControllerParams().publish_states == "replies"
    MotorControllerParams(publish_states="timer")
    with pytest.raises(ValueError, match="publish_states"):
        MotorControllerParams(publish_states="sometimes")


def test_joint_space_controller_closes_the_loop_in_process(domain, spawn, spin, tmp_path, monkeypatch):
    """joint_space: joint states out at the motor rate (the transmission's FK of the motor replies), joint goals
    in through the transmission; a goal carrying a state's stamp is counted in the loop latency; a NaN goal is
    dropped and counted, never sent."""
    desc = D.default()
    tr = Transmission.from_description(desc)
    monkeypatch.setenv("SLIDER_NODE_STATS", str(tmp_path / "mc.json"))
    proc = spawn("motor_controller", json.dumps({**EMULATED, "joint_space": True}))
    try:
        ctx = Context()
        jstates, mstates = [], []
        ctx.subscription("joint_states", M.JointState, jstates.append, "sensor_data", mode="arrays")
        ctx.subscription("motor_states", M.MotorState, mstates.append, "sensor_data", mode="arrays")
        jgoal = ctx.publisher("joint_goals", M.JointCommand)
        assert spin(ctx, lambda: len(jstates) > 5 and mstates, 30), proc.stdout.read1().decode()
        js = jstates[-3]  # the joint states go out first (they close the loop), the tick's motor states after
        assert js.names == desc.joint_names
        assert spin(ctx, lambda: any(m.stamp_ns == js.stamp_ns for m in mstates), 10)  # one stamp per tick for both
        match = [m for m in mstates if m.stamp_ns == js.stamp_ns]
        np.testing.assert_allclose(js["position"], tr.motor_to_joint(match[0]["position"]).pos, atol=1e-6)
        q = np.array(js["position"]).copy()
        for _ in range(60):  # answer each state with a hold goal stamped like it (counted, not timed)
            n = len(jstates)
            spin(ctx, lambda n=n: len(jstates) > n, 0.05)
            jgoal.publish_arrays(desc.joint_names, stamp_ns=jstates[-1].stamp_ns, position=q)
        jgoal.publish_arrays(desc.joint_names, position=np.full(10, np.nan))
        spin(ctx, lambda: False, 0.2)
    finally:
        out = _stop(proc)
    stats = _stats_after_clean_exit(proc, out, tmp_path)
    assert stats["goals"] >= 20, json.dumps(stats)
    assert stats["dropped_joint_goals"] == 1 and stats["rejected"] == 0
    # under a second: the stamps matched the states the goals answered (not a timing claim: load stretches it)
    assert stats["loop_samples"] >= 20 and 0 < stats["loop_us_p50"] < 1_000_000
