"""The twin's slcan adapter: the pure codec, the adapter state machine, and python-can's slcan bus over the pty."""

from __future__ import annotations

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.emulator import MotorBank
from slider_stack.robot.description import default
from slider_stack.twin.slcan import ERROR, OK, SlcanAdapter, SlcanPty, encode_frame, parse_command


def test_parse_standard_frame_by_hand() -> None:
    cmd = parse_command(b"t0028FFFFFFFFFFFFFFFC")
    assert cmd.kind == "frame" and cmd.frame is not None
    assert cmd.frame.arbitration_id == 0x002 and not cmd.frame.is_extended_id
    assert bytes(cmd.frame.data) == P.ENABLE


def test_parse_extended_and_remote() -> None:
    ext = parse_command(b"T1234567820102")
    assert ext.kind == "frame" and ext.frame.is_extended_id and ext.frame.arbitration_id == 0x12345678
    assert bytes(ext.frame.data) == b"\x01\x02"
    rem = parse_command(b"r1233")
    assert rem.kind == "frame" and rem.frame.is_remote_frame and rem.frame.dlc == 3


@pytest.mark.parametrize("line", [b"t00", b"t0029FF", b"t0022FF", b"tXYZ0", b"t8001AA", b"Q", b"r1233AA",
                                  b"\xff\xfe", b"T123456789", b"t0012GG"])
def test_bad_commands_are_bad(line: bytes) -> None:
    assert parse_command(line).kind == "bad"


def test_encode_frame_matches_python_can_format() -> None:
    msg = can.Message(arbitration_id=0, data=bytes([2, 0x7F, 0xFF, 0x7F, 0xF7, 0xFF, 0x1E, 0]), is_extended_id=False)
    assert encode_frame(msg) == b"t0008027FFF7FF7FF1E00\r"
    assert encode_frame(can.Message(arbitration_id=0x1ABCDEF0, data=b"", is_extended_id=True)) == b"T1ABCDEF00\r"


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 0x7FF), st.binary(max_size=8))
def test_frame_round_trip(can_id: int, data: bytes) -> None:
    line = encode_frame(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    cmd = parse_command(line[:-1])
    assert cmd.kind == "frame" and cmd.frame.arbitration_id == can_id and bytes(cmd.frame.data) == data


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_adapter_never_raises_on_garbage(data: bytes) -> None:
    adapter = SlcanAdapter(lambda m: [])
    adapter.feed(b"O\r")
    out = adapter.feed(data)
    assert isinstance(out, bytes)


def test_adapter_state_machine() -> None:
    seen: list[can.Message] = []
    adapter = SlcanAdapter(lambda m: seen.append(m) or [can.Message(arbitration_id=0, data=b"\x01",
                                                                    is_extended_id=False)])
    assert adapter.feed(b"t0011AA\r") == ERROR  # closed: refused
    assert adapter.stats.refused == 1 and not seen
    assert adapter.feed(b"S8\r") == OK and adapter.bitrate == 1_000_000
    assert adapter.feed(b"O\r") == OK and adapter.is_open
    assert adapter.feed(b"S6\r") == ERROR  # no bitrate change while open
    assert adapter.feed(b"t0011AA\r") == OK + b"t000101\r"
    assert len(seen) == 1 and bytes(seen[0].data) == b"\xaa"
    assert adapter.feed(b"t00") == b""  # a partial command waits for its CR
    assert adapter.feed(b"11BB\r").startswith(OK)
    lawicel = SlcanAdapter(lambda m: [], frame_ack=b"z")
    lawicel.feed(b"O\r")
    assert lawicel.feed(b"t0011AA\r") == b"z\r" and lawicel.feed(b"T0000000110A\r") == b"Z\r"
    assert adapter.feed(b"V\r") == SlcanAdapter.VERSION
    assert adapter.feed(b"C\r") == OK and not adapter.is_open
    assert adapter.feed(b"x" * 100) == ERROR and adapter.stats.overlong == 1


@pytest.mark.parametrize("interface", ["slcan", "slcan_chunked"])
def test_python_can_slcan_bus_talks_to_emulated_motors_over_the_pty(interface: str) -> None:
    desc = default()
    bank = MotorBank.from_description(desc, "can0")
    with SlcanPty(lambda m: [r for _, r in bank.handle(m)]) as pty:
        bus = can.Bus(interface=interface, channel=pty.path, bitrate=1_000_000, sleep_after_open=0)
        try:
            motor = desc.motor("right_pitch")
            bus.send(can.Message(arbitration_id=motor.can_id, data=P.ENABLE, is_extended_id=False))
            reply = bus.recv(timeout=10.0)  # a hang guard
            assert reply is not None and reply.data[0] == motor.can_id
            assert bank.motor("right_pitch").enabled
            assert pty.adapter.bitrate == 1_000_000 and pty.adapter.stats.rx_frames == 1
            pty.silent = True  # the bus goes quiet: the frame is acked by the adapter, nothing answers
            bus.send(can.Message(arbitration_id=motor.can_id, data=P.DISABLE, is_extended_id=False))
            assert bus.recv(timeout=0.3) is None
        finally:
            bus.shutdown()
