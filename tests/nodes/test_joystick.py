"""Joystick: key/gamepad/script mappings (pure), the e-stop latch, and the scripted node over DDS."""

from __future__ import annotations

import json

import pytest

from slider_stack.graph import messages as M
from slider_stack.graph.transport import Context
from slider_stack.nodes import joystick as J
from slider_stack.nodes.gamepad import NoGamepad, open_gamepad

LIM = J.Limits(vx=0.5, vy=0.3, yaw=0.5, step=0.1)


def test_keys_step_clip_and_latch_estop():
    s = J.OperatorState()
    for _ in range(8):
        s = J.apply_key(s, "w", LIM)
    assert s.vx == pytest.approx(0.5)  # clipped at the limit
    s = J.apply_key(J.apply_key(s, "a", LIM), "e", LIM)
    assert (s.vy, s.yaw) == (pytest.approx(0.1), pytest.approx(-0.1))
    s = J.apply_key(s, "\n", LIM)
    assert s.enable
    s = J.apply_key(s, "x", LIM)
    assert s.estop and not s.enable and s.vx == 0.0
    assert not J.apply_key(s, "\n", LIM).enable  # enable refused while e-stopped
    s = J.apply_key(s, "r", LIM)
    assert not s.estop and not s.enable  # reset leaves the robot disabled
    assert J.apply_key(s, "?", LIM) == s
    assert J.apply_key(J.apply_key(s, "w", LIM), " ", LIM).vx == 0.0


def test_gamepad_mapping_deadzone_and_buttons():
    s = J.from_gamepad(J.OperatorState(), [0.05, -1.0, 0.5], set(), LIM)
    assert s.vx == pytest.approx(0.5) and s.vy == 0.0 and s.yaw == pytest.approx(-0.25)
    s = J.from_gamepad(s, [0, 0, 0], {"enable"}, LIM)
    assert s.enable
    s = J.from_gamepad(s, [0, -1, 0], {"estop"}, LIM)
    assert s.estop and not s.enable and s.vx == 0.0
    s = J.from_gamepad(s, [0, 0, 0], {"reset"}, LIM)
    assert not s.estop and not s.enable


def test_script_parse_and_lookup():
    script = J.parse_script([{"t": 0, "enable": True}, {"t": 1.0, "vx": 0.3}, {"t": 2.0, "estop": True}])
    assert J.script_state(script, -1) == J.OperatorState()
    assert J.script_state(script, 0.5) == J.OperatorState(enable=True)
    assert J.script_state(script, 1.5) == J.OperatorState(vx=0.3, enable=True)
    assert J.limit(J.script_state(script, 9), LIM) == J.OperatorState(estop=True)
    assert J.limit(J.OperatorState(vx=3.0, yaw=-9.0), LIM) == J.OperatorState(vx=0.5, yaw=-0.5)
    for bad, match in (([{"vx": 1}], "with t"), ([{"t": 1}, {"t": 1}], "increase"), ([{"t": 0, "v": 1}], "unknown")):
        with pytest.raises(ValueError, match=match):
            J.parse_script(bad)
    with pytest.raises(ValueError, match="needs script"):
        J.JoystickParams(source="script")


def test_no_gamepad_names_the_fix():
    with pytest.raises(NoGamepad, match="evdev.*pygame|keyboard"):
        open_gamepad()


def test_scripted_joystick_over_dds(domain, spawn, spin):
    ctx = Context()
    ops, vels = [], []
    ctx.subscription("operator", M.OperatorCommand, ops.append)
    ctx.subscription("cmd_vel", M.TwistStamped, vels.append)
    script = [{"t": 0, "enable": False}, {"t": 0.5, "enable": True, "vx": 0.2}, {"t": 1.0, "estop": True}]
    proc = spawn("joystick", json.dumps({"source": "script", "script": script, "script_end": "exit"}))
    assert spin(ctx, lambda: proc.poll() is not None, 30)
    spin(ctx, lambda: False, 0.3)
    assert proc.returncode == 0, proc.stdout.read().decode()
    assert any(o.enable for o in ops) and ops[0].source == "script"
    enabled = [v for v, o in zip(vels, ops) if o.enable]
    assert enabled and all(v.twist.linear.x == pytest.approx(0.2) for v in enabled)
    assert any(o.estop for o in ops)
    assert not ops[-1].enable and vels[-1].twist.linear.x == 0.0  # last word on exit: disabled, zero


def test_keyboard_joystick_on_a_terminal(domain, spin):
    import os
    import subprocess

    from slider_stack.graph.run import command

    master, slave = os.openpty()
    proc = subprocess.Popen(command("joystick", "--params", json.dumps({"source": "keyboard", "key_step": 0.1})),
                            stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    os.close(slave)
    try:
        ctx = Context()
        ops, vels = [], []
        ctx.subscription("operator", M.OperatorCommand, ops.append)
        ctx.subscription("cmd_vel", M.TwistStamped, vels.append)
        assert spin(ctx, lambda: ops, 30), proc.stdout.read1().decode()
        assert not ops[-1].enable and ops[-1].source == "keyboard"
        os.write(master, b"\nwww")
        assert spin(ctx, lambda: ops[-1].enable and vels[-1].twist.linear.x == pytest.approx(0.3), 10)
        os.write(master, b"x")
        assert spin(ctx, lambda: ops[-1].estop and not ops[-1].enable and vels[-1].twist.linear.x == 0.0, 10)
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0].decode()
        os.close(master)
    assert proc.returncode == 0, out
