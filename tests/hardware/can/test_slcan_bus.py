"""The chunked slcan reader: the same frames as python-can's own slcan interface, whatever the byte boundaries."""

from __future__ import annotations

import os
import pty
import tty

import can
import pytest

from slider_stack.hardware.can.slcan_bus import ChunkedSlcanBus


@pytest.fixture
def port():
    master, slave = pty.openpty()
    tty.setraw(slave)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def test_frames_split_and_joined_across_reads_and_error_bells(port) -> None:
    master, path = port
    bus = can.Bus(interface="slcan_chunked", channel=path, sleep_after_open=0, timeout=0.02)
    try:
        assert isinstance(bus, ChunkedSlcanBus)
        os.read(master, 64)  # the open sequence python-can sent (close, bitrate-less open)
        # two frames in one write, the first split over two writes, a BELL (error reply) in between, and a frame
        # whose bytes arrive one by one
        os.write(master, b"t12320102\r\at7FF1")
        first = bus.recv(5.0)  # hang guards: the bytes are already on the line
        assert first.arbitration_id == 0x123 and bytes(first.data) == b"\x01\x02"
        os.write(master, b"AA\rT1ABCDEF00\r")
        second, third = bus.recv(5.0), bus.recv(5.0)
        assert second.arbitration_id == 0x7FF and bytes(second.data) == b"\xaa"
        assert third.is_extended_id and third.arbitration_id == 0x1ABCDEF0 and third.dlc == 0
        for b in b"t0018" + b"00112233445566FF" + b"\r":
            os.write(master, bytes([b]))
        fourth = bus.recv(5.0)
        assert bytes(fourth.data) == bytes.fromhex("00112233445566FF")
        assert bus.recv(0.05) is None  # nothing left: the read times out, no phantom frame
        bus.send(can.Message(arbitration_id=0x12, data=b"\x05", is_extended_id=False))
        assert os.read(master, 64) == b"t012105\r"  # sending is python-can's own
    finally:
        bus.shutdown()


def test_slcan_buses_send_without_a_write_timeout(port) -> None:
    """pyserial's write timeout fires spuriously on a loaded pty: every slcan bus, the chunked one included,
    sends non-blocking (a sender that found the tty full latched the controller's error state in the twin)."""
    from slider_stack.hardware.can.manager import send_timeout_for

    _, path = port
    for interface in ("slcan", "slcan_chunked"):
        bus = can.Bus(interface=interface, channel=path, sleep_after_open=0)
        try:
            assert send_timeout_for(bus) == 0.0
        finally:
            bus.shutdown()
    virtual = can.Bus(interface="virtual", channel="t")
    try:
        assert send_timeout_for(virtual) == 0.01
    finally:
        virtual.shutdown()


def test_garbage_on_the_line_is_skipped_not_fatal(port) -> None:
    """Non-ASCII bytes and an unknown reply are read past (no exception, no phantom frame); the frame after them
    arrives intact."""
    master, path = port
    bus = can.Bus(interface="slcan_chunked", channel=path, sleep_after_open=0, timeout=0.02)
    try:
        os.read(master, 64)
        os.write(master, b"\xff\xfe\x00junk\r" + b"t0012BEEF\r")
        frames = [m for m in (bus.recv(0.3), bus.recv(0.3)) if m is not None]
        assert [(m.arbitration_id, bytes(m.data)) for m in frames] == [(0x001, b"\xbe\xef")]
    finally:
        bus.shutdown()


def test_a_burst_is_the_same_bytes_as_its_frames_sent_one_by_one(port) -> None:
    master, path = port
    bus = can.Bus(interface="slcan_chunked", channel=path, sleep_after_open=0, timeout=0.02)
    try:
        os.read(master, 64)
        frames = [can.Message(arbitration_id=i, data=bytes([i & 0xFF, 0x7F, 0xFF, 0, 0x10, 0x20, 0x30, 0xFF]),
                              is_extended_id=False) for i in (1, 2, 0x7FF)]
        for m in frames:
            bus.send(m)
        one_by_one = os.read(master, 256)
        bus.send_burst(frames)
        assert os.read(master, 256) == one_by_one == b"".join(
            b"t%03X8%s\r" % (m.arbitration_id, m.data.hex().upper().encode()) for m in frames)
        mixed = [frames[0], can.Message(arbitration_id=0x1ABCDEF0, data=b"\x01", is_extended_id=True)]
        bus.send_burst(mixed)  # a 29-bit frame in the burst: each frame by python-can's own send, in order
        assert os.read(master, 256) == b"t0018017FFF00102030FF\rT1ABCDEF0101\r"
    finally:
        bus.shutdown()


def test_a_zero_timeout_read_does_not_wait(port) -> None:
    """recv(0) returns at once when nothing waits (the composed loop drains the bus every tick), whatever the
    port's own read timeout; a frame already waiting is returned."""
    master, path = port
    bus = can.Bus(interface="slcan_chunked", channel=path, sleep_after_open=0, timeout=30.0)
    try:
        os.read(master, 64)
        assert bus.recv(0.0) is None  # would hang the test for 30 s if the port's timeout applied
        os.write(master, b"t0011AB\r")
        _arrived(bus, 8)
        msg = bus.recv(0.0)
        assert msg is not None and bytes(msg.data) == b"\xab"
        os.write(master, b"\rt0011AC\r\rt0011AD\r")  # the adapter's OK before each frame: skipped, not a None
        _arrived(bus, 18)
        assert [bytes(bus.recv(0.0).data) for _ in range(2)] == [b"\xac", b"\xad"]
        os.write(master, b"t001")  # half a frame: not a frame yet
        assert bus.recv(0.0) is None
        os.write(master, b"1CD\r")
        _arrived(bus, 4)
        assert bytes(bus.recv(0.0).data) == b"\xcd"
    finally:
        bus.shutdown()


def _arrived(bus: can.BusABC, n: int) -> None:
    """Until the pty has passed ``n`` bytes to the slave (the kernel pushes them asynchronously; a hang guard)."""
    import time

    end = time.monotonic() + 10.0
    while bus.serialPortOrig.in_waiting < n and time.monotonic() < end:
        time.sleep(0.001)
