"""The AK emulator: protocol semantics, PD law, firmware watchdog, faults, external shaft, python-can interface."""

from __future__ import annotations

import time

import can
import pytest

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.emulator import EmulatedMotor, EmulatedMotorConfig, EmulatorPeer, Faults, MotorBank
from slider_stack.hardware.can.manager import MotorManager
from slider_stack.hardware.can.models import ranges

R = ranges("AK60-6")


def motor(**cfg) -> EmulatedMotor:
    return EmulatedMotor("m", 3, R, EmulatedMotorConfig(**cfg))


def cmd(p: float = 0.0, v: float = 0.0, kp: float = 0.0, kd: float = 0.0, t: float = 0.0) -> bytes:
    return P.encode_command(P.Command(p, v, kp, kd, t), R)


def test_commands_are_ignored_until_enabled_and_replies_use_the_codec() -> None:
    m = motor()
    rep = P.decode_reply(m.receive(cmd(1.0, kp=10), now=0.0), R)
    assert not m.enabled and m.command == P.Command() and rep.motor_id == 3 and rep.torque == pytest.approx(0, abs=0.01)
    m.receive(P.ENABLE, now=0.0)
    data = m.receive(cmd(1.0, kp=5), now=0.0)
    assert len(data) == 8
    rep = P.decode_reply(data, R)
    c = m.command
    assert rep.torque == pytest.approx(c.kp * c.p + c.kd * c.v + c.t, abs=P.lsb(-9, 9, 12))  # PD at p = v = 0


def test_pd_law_and_clamp() -> None:
    m = motor()
    m.receive(P.ENABLE, now=0.0)
    m.set_shaft(0.2, -1.0)
    m.receive(cmd(0.5, 2.0, 4.0, 0.5, 0.3), now=0.0)
    c = m.command
    assert m.torque(now=0.0) == pytest.approx(c.kp * (c.p - 0.2) + c.kd * (c.v + 1.0) + c.t)
    m.receive(cmd(12.0, kp=500.0), now=0.0)
    assert m.torque(now=0.0) == R.t_max
    m.receive(P.DISABLE, now=0.0)
    assert m.torque(now=0.0) == 0.0


def test_zero_sets_the_present_position_to_zero() -> None:
    m = EmulatedMotor("m", 3, R, position=2.0)
    assert m.position() == 2.0
    rep = P.decode_reply(m.receive(P.ZERO, now=0.0), R)
    assert abs(rep.position) <= P.lsb(-12.5, 12.5, 16) and m.position() == 0.0
    assert [k for _, k in m.history] == ["zero"]


def test_internal_shaft_model_tracks_the_goal() -> None:
    m = EmulatedMotor("m", 3, R, EmulatedMotorConfig(inertia=5.4e-4, damping=0.01))
    m.receive(P.ENABLE, now=0.0)
    m.receive(cmd(1.0, kp=20.0, kd=1.0), now=0.0)
    m.step(1.0)
    assert m.position() == pytest.approx(1.0, abs=0.01) and abs(m.velocity()) < 0.05


def test_external_shaft_is_not_integrated() -> None:
    m = motor()
    m.receive(P.ENABLE, now=0.0)
    m.set_shaft(0.3, 0.0)
    m.receive(cmd(1.0, kp=5.0), now=0.0)
    m.step(10.0)
    assert m.position() == 0.3 and m.external


def test_a_shaft_driven_from_outside_replies_with_the_torque_it_applied() -> None:
    # the twin: the simulator asks torque() every physics step; a reply (a real AK's measured current) reports that
    # torque, not the PD law of the command the reply answers, which has not acted on the shaft yet
    m = motor()
    m.receive(P.ENABLE, now=0.0)
    m.set_shaft(0.2, 0.0)
    m.receive(cmd(0.5, kp=10.0), now=0.0)
    applied = m.torque(now=0.0)  # one physics step with the goal 0.5
    c = m.command
    assert applied == pytest.approx(c.kp * (c.p - 0.2) + c.kd * c.v + c.t)
    rep = P.decode_reply(m.receive(cmd(-0.5, kp=10.0), now=0.0), R)  # a new goal: -7 Nm once it acts
    assert rep.torque == pytest.approx(applied, abs=P.lsb(-R.t_max, R.t_max, 12))
    c = m.command
    assert m.torque(now=0.0) == pytest.approx(c.kp * (c.p - 0.2) + c.kd * c.v + c.t)  # the next step applies the new goal
    m.receive(P.DISABLE, now=0.0)
    assert P.decode_reply(m.receive(cmd(), now=0.0), R).torque == pytest.approx(0.0, abs=0.01)
    free = motor()  # the internal shaft model: the PD law at the reply, as before
    free.receive(P.ENABLE, now=0.0)
    rep = P.decode_reply(free.receive(cmd(1.0, kp=5.0), now=0.0), R)
    c = free.command
    assert rep.torque == pytest.approx(c.kp * c.p + c.kd * c.v + c.t, abs=P.lsb(-R.t_max, R.t_max, 12))


def test_firmware_watchdog_drops_torque() -> None:
    m = motor(watchdog_s=0.1)
    m.receive(P.ENABLE, now=0.0)
    m.set_shaft(0.0, 0.0)
    m.receive(cmd(1.0, kp=5.0), now=0.0)
    assert m.torque(now=0.05) > 0 and not m.watchdog_tripped
    assert m.torque(now=0.2) == 0.0 and m.watchdog_tripped and m.enabled
    m.receive(cmd(1.0, kp=5.0), now=0.3)
    assert m.torque(now=0.3) > 0 and not m.watchdog_tripped


def test_frames_of_odd_length_are_dropped_like_a_motor_does() -> None:
    m = motor()
    assert m.receive(bytes(3), now=0.0) is None and m.frames_received == 1


@pytest.mark.parametrize("length", P.REPLY_LENGTHS)
def test_reply_length_is_configurable(length: int) -> None:
    m = motor(reply_length=length)
    assert len(m.receive(P.ENABLE, now=0.0)) == length


def msg(aid: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=aid, data=data, is_extended_id=False)


def test_bank_faults(desc) -> None:
    bank = MotorBank.from_description(desc, "can0")
    assert len(bank.handle(msg(2, P.ENABLE), 0.0)) == 1
    assert bank.handle(msg(99, P.ENABLE), 0.0) == [] and bank.unaddressed == 1
    bank.set_faults("right_pitch", Faults(silent=True))
    assert bank.handle(msg(2, P.DISABLE), 0.0) == [] and not bank.motor(2).enabled  # still obeys
    bank.set_faults(2, Faults(wrong_length=3))
    assert len(bank.handle(msg(2, P.ENABLE), 0.0)[0][1].data) == 3
    bank.set_faults(2, Faults(late_s=0.02))
    assert bank.handle(msg(2, P.ENABLE), 1.0)[0][0] == pytest.approx(1.02)
    bank.set_faults(2, Faults(error_code=5))
    assert P.decode_reply(bank.handle(msg(2, P.ENABLE), 0.0)[0][1].data, R).error == 5
    bank.set_faults(2, Faults(drop_rate=0.5, seed=1))
    answered = sum(bool(bank.handle(msg(2, P.ENABLE), 0.0)) for _ in range(400))
    assert 150 < answered < 250
    with pytest.raises(ValueError, match="drop_rate"):
        Faults(drop_rate=2.0)


def test_late_replies_arrive_late_through_the_peer(desc, bus_pair) -> None:
    host, peer_bus = bus_pair()
    bank = MotorBank.from_description(desc, "can0")
    bank.set_faults("right_roll", Faults(late_s=0.05))
    with EmulatorPeer(peer_bus, bank):
        t0 = time.monotonic()
        host.send(msg(1, P.ENABLE))
        host.send(msg(2, P.ENABLE))
        first = host.recv(10.0)  # hang guards
        second = host.recv(10.0)
        t2 = time.monotonic()
    assert first.data[0] == 2 and second.data[0] == 1 and t2 - t0 >= 0.05


def test_python_can_interface_entry_point(desc) -> None:
    bus = can.Bus(interface="ak_emulator", channel="can1")
    try:
        with MotorManager.from_description(bus, desc, "can1") as mgr:
            t0 = time.monotonic()
            mgr.enable()
            assert mgr.wait_replies(t0, 10.0)  # a hang guard: the emulator answers in about 1 ms when it runs
            assert all(m.enabled for m in bus.bank.motors.values())
            assert [m.spec.can_id for m in mgr.motors] == [11, 10, 13, 40, 41]
    finally:
        bus.shutdown()
    with pytest.raises(ValueError, match="unknown option"):
        can.Bus(interface="ak_emulator", channel="can0", colour="red")


def test_bank_shafts_from_outside(desc) -> None:
    bank = MotorBank.from_description(desc, "can1")
    assert bank.names == ("left_roll", "left_pitch", "left_slide", "left_foot_inner", "left_foot_outer")
    bank.handle(msg(10, P.ENABLE), 0.0)
    bank.handle(msg(10, P.encode_command(P.Command(0.5, 0.0, 40.0, 1.0, 0.0), ranges("AK10-9"))), 0.0)
    bank.set_shafts([0.0, 0.1, 0.0, 0.0, 0.0], [0.0, 0.2, 0.0, 0.0, 0.0])
    tau = bank.torques(0.0)
    c = bank.motor("left_pitch").command
    assert tau[1] == pytest.approx(c.kp * (c.p - 0.1) + c.kd * (c.v - 0.2) + c.t)
    assert tau[0] == 0.0 and all(bank.motor(n).external for n in bank.names)
    with pytest.raises(ValueError, match="expected 5"):
        bank.set_shafts([0.0], [0.0])
