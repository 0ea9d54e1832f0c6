"""The per-bus manager: routing by byte 0, consistent snapshots, and a reader thread that never dies."""

from __future__ import annotations

import time

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.bus import BusConfig, open_bus
from slider_stack.hardware.can.emulator import EmulatorPeer, MotorBank
from slider_stack.hardware.can.errors import BusError
from slider_stack.hardware.can.manager import CAN_ERR_BUSOFF, MotorManager, MotorSpec
from slider_stack.hardware.can.models import ranges


def wait_for(cond, timeout: float = 10.0) -> bool:  # a hang guard, never the assertion
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.002)
    return cond()


def test_enable_zero_disable_with_emulated_motors(desc, bus_pair) -> None:
    host, peer_bus = bus_pair()
    bank = MotorBank.from_description(desc, "can0", positions={"right_pitch": 0.7})
    with EmulatorPeer(peer_bus, bank), MotorManager.from_description(host, desc, "can0") as mgr:
        t0 = time.monotonic()
        mgr.enable()
        assert mgr.wait_replies(t0, 10.0)
        names = [m.spec.name for m in mgr.motors]
        assert abs(mgr.states()[names.index("right_pitch")].position - 0.7) < 1e-3
        assert all(m.enabled for m in bank.motors.values())
        t1 = time.monotonic()
        mgr.zero(["right_pitch"])
        assert wait_for(lambda: mgr.states()[names.index("right_pitch")].stamp >= t1)
        assert abs(mgr.states()[names.index("right_pitch")].position) < 1e-3
        t2 = time.monotonic()
        mgr.disable()
        assert mgr.wait_replies(t2, 10.0)
        assert not any(m.enabled for m in bank.motors.values())
        assert mgr.stats().replies == 11 and mgr.stats().ignored == 0


def test_cycle_moves_motors_to_the_goal(desc, bus_pair) -> None:
    host, peer_bus = bus_pair()
    with EmulatorPeer(peer_bus, MotorBank.from_description(desc, "can0")), \
            MotorManager.from_description(host, desc, "can0") as mgr:
        mgr.enable()
        mgr.wait_replies(0.0, 1.0)
        goal = np.array([0.2, -0.3, 1.0, 0.1, -0.1])
        deadline = time.monotonic() + 5.0  # the emulated shafts move in wall-clock time: slower on a loaded host
        while True:
            # every reply, waited for up to 1 s (a hang guard: the emulator answers in about 1 ms when it runs)
            states, ok = mgr.cycle(goal, 0.0, [300, 50, 3.7, 20, 20], [5, 5, 0.5, 1, 1], 0.0, timeout=1.0)
            assert ok
            if np.allclose([s.position for s in states], goal, atol=0.02) or time.monotonic() > deadline:
                break
            time.sleep(0.005)
        assert np.allclose([s.position for s in states], goal, atol=0.02)


def test_replies_route_by_byte0_not_arbitration_id(bus_pair) -> None:
    host, peer = bus_pair()
    r = ranges("AK60-6")
    with MotorManager(host, [MotorSpec("a", 5, r), MotorSpec("b", 6, r)], "t") as mgr:
        peer.send(can.Message(arbitration_id=5, data=P.encode_reply(P.Reply(6, 1.25, 0, 0), r, 6),
                              is_extended_id=False))
        assert wait_for(lambda: mgr.stats().replies == 1)
        a, b = mgr.states()
        assert a.replies == 0 and b.replies == 1 and abs(b.position - 1.25) < 1e-3


def test_error_frames_bus_off_unknown_ids_and_malformed_are_counted(bus_pair) -> None:
    host, peer = bus_pair()
    r = ranges("AK60-6")
    with MotorManager(host, [MotorSpec("a", 5, r)], "t") as mgr:
        peer.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, data=bytes(8)))
        peer.send(can.Message(arbitration_id=0x4, is_error_frame=True, data=bytes(8)))
        peer.send(can.Message(arbitration_id=0, data=P.encode_reply(P.Reply(99, 0, 0, 0), r, 8), is_extended_id=False))
        peer.send(can.Message(arbitration_id=0, data=bytes([5, 1, 2]), is_extended_id=False))
        peer.send(can.Message(arbitration_id=5, is_remote_frame=True, dlc=6, is_extended_id=False))
        assert wait_for(lambda: mgr.stats().rx_frames == 5)
        s = mgr.stats()
        assert (s.error_frames, s.bus_off, s.unknown_ids, s.malformed, s.replies) == (2, 1, 1, 2, 0)
        assert mgr.reader_alive


def test_a_29_bit_frame_is_not_a_reply(bus_pair) -> None:
    host, peer = bus_pair()
    r = ranges("AK60-6")
    with MotorManager(host, [MotorSpec("a", 5, r)], "t") as mgr:
        # another device's extended frame whose first byte is motor 5's id, a valid reply length
        peer.send(can.Message(arbitration_id=0x18FF0005, data=P.encode_reply(P.Reply(5, 1.0, 0, 0), r, 8),
                              is_extended_id=True))
        assert wait_for(lambda: mgr.stats().rx_frames == 1)
        s = mgr.stats()
        assert (s.replies, s.extended_ids, s.ignored) == (0, 1, 1) and mgr.states()[0].replies == 0


frames = st.builds(
    lambda aid, data, err, rtr, ext: can.Message(arbitration_id=aid if ext else aid & 0x7FF, data=data,
                                                 is_error_frame=err, is_remote_frame=rtr and not err,
                                                 is_extended_id=ext),
    st.integers(0, 0x1FFFFFFF), st.binary(min_size=0, max_size=8), st.booleans(), st.booleans(), st.booleans())


@settings(max_examples=500, deadline=None)
@given(msg=frames)
def test_fuzzed_frames_never_raise_from_handle(msg: can.Message) -> None:
    r = ranges("AK60-6")
    mgr = MotorManager(can.Bus(interface="virtual", channel="fuzz-direct"), [MotorSpec("a", 5, r)], "t")
    mgr.handle(msg)
    s = mgr.stats()
    assert s.rx_frames == 1 and s.replies + s.ignored == 1 and s.internal_errors == 0
    mgr.bus.shutdown()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(batch=st.lists(frames, min_size=1, max_size=40))
def test_fuzzed_frames_through_the_reader_thread_are_counted(bus_pair, batch: list[can.Message]) -> None:
    host, peer = bus_pair()
    r = ranges("AK10-9")
    with MotorManager(host, [MotorSpec("a", 1, r), MotorSpec("b", 2, r)], "t") as mgr:
        for m in batch:
            peer.send(m)
        assert wait_for(lambda: mgr.stats().rx_frames == len(batch))
        s = mgr.stats()
        assert s.replies + s.ignored == len(batch) and s.internal_errors == 0 and mgr.reader_alive
        # still routing after the garbage
        peer.send(can.Message(arbitration_id=0, data=P.encode_reply(P.Reply(2, -1.0, 0, 0), r, 8),
                              is_extended_id=False))
        assert wait_for(lambda: abs(mgr.states()[1].position + 1.0) < 1e-3)


def test_reader_survives_a_failing_interface(bus_pair) -> None:
    host, _ = bus_pair()
    mgr = MotorManager(host, [MotorSpec("a", 1, ranges("AK60-6"))], "t", poll_s=0.01).start()
    host.shutdown()  # recv now raises CanOperationError inside the reader
    assert wait_for(lambda: mgr.stats().recv_errors >= 2)
    assert mgr.reader_alive
    with pytest.raises(BusError, match="send to motor id 1"):
        mgr.enable()
    assert mgr.stats().send_errors == 1
    mgr.close()
    assert not mgr.reader_alive


def test_snapshots_are_immutable_and_whole(desc, bus_pair) -> None:
    host, peer_bus = bus_pair()
    with EmulatorPeer(peer_bus, MotorBank.from_description(desc, "can0")), \
            MotorManager.from_description(host, desc, "can0") as mgr:
        mgr.enable()
        mgr.wait_replies(0.0, 1.0)
        snap = mgr.states()
        with pytest.raises(AttributeError):
            snap[0].position = 1.0  # type: ignore[misc]
        before = snap[0].replies
        mgr.enable()
        assert wait_for(lambda: mgr.states()[0].replies > before)
        assert snap[0].replies == before


def test_manager_argument_errors(bus_pair) -> None:
    host, _ = bus_pair()
    r = ranges("AK60-6")
    with pytest.raises(ValueError, match="duplicate"):
        MotorManager(host, [MotorSpec("a", 1, r), MotorSpec("b", 1, r)])
    with pytest.raises(ValueError, match="one byte"):
        MotorSpec("a", 300, r)
    with pytest.raises(ValueError, match="unknown motor"):
        MotorManager(host, [MotorSpec("a", 1, r)]).enable(["zz"])


def test_bus_config(bus_pair) -> None:
    cfg = BusConfig.from_dict({"interface": "virtual", "channel": "cfg-test", "options": {"rx_queue_size": 0}})
    bus = open_bus(cfg)
    assert isinstance(bus, can.BusABC)
    bus.shutdown()
    with pytest.raises(ValueError, match="unknown key"):
        BusConfig.from_dict({"interface": "virtual", "chanel": "x"})
    with pytest.raises(BusError, match="cannot open"):
        open_bus(BusConfig("no-such-interface", "x"))


def test_another_hosts_commands_are_not_taken_for_replies(bus_pair) -> None:
    host, other = bus_pair()
    r = ranges("AK60-6")
    with MotorManager(host, [MotorSpec("a", 5, r), MotorSpec("b", 6, r)], "t") as mgr:
        cmd = bytearray(P.encode_command(P.Command(p=0.0), r))
        cmd[0] = 6  # a command to motor 5 whose position byte happens to be motor 6's id
        other.send(can.Message(arbitration_id=5, data=bytes(cmd), is_extended_id=False))
        other.send(can.Message(arbitration_id=5, data=P.encode_reply(P.Reply(5, 0.5, 0, 0), r, 8),
                               is_extended_id=False))  # a reply carrying its own id as arbitration id
        assert wait_for(lambda: mgr.stats().rx_frames == 2)
        s = mgr.stats()
        assert s.foreign_commands == 1 and s.replies == 1 and mgr.states()[1].replies == 0
        assert abs(mgr.states()[0].position - 0.5) < 1e-3


def test_polled_on_the_callers_thread_replies_route_without_a_reader(desc, bus_pair) -> None:
    """The composed loop's way: no reader thread; drain() routes what waits, poll_replies() reads until every
    motor answered the commands sent after ``since``."""
    host, peer_bus = bus_pair()
    bank = MotorBank.from_description(desc, "can0", positions={"right_pitch": 0.4})
    with EmulatorPeer(peer_bus, bank):
        mgr = MotorManager.from_description(host, desc, "can0")  # never started: no reader thread
        assert not mgr.reader_alive
        t0 = time.monotonic()
        mgr.enable()
        assert mgr.poll_replies(t0, 10.0)  # hang guard; the emulator answers in about a millisecond
        names = [m.spec.name for m in mgr.motors]
        assert abs(mgr.states()[names.index("right_pitch")].position - 0.4) < 1e-3
        sent = mgr.send_commands(np.zeros(5), 0.0, 0.0, 1.0, 0.0)
        assert wait_for(lambda: mgr.drain() > 0 or all(s.stamp >= sent for s in mgr.states()))
        while not all(s.stamp >= sent for s in mgr.states()):
            assert mgr.poll_replies(sent, 10.0)
        later = time.monotonic()
        assert mgr.poll_replies(later, 0.0) is False  # nothing was sent after `later`: no reply counts for it
        assert mgr.stats().replies == 10 and mgr.stats().ignored == 0
