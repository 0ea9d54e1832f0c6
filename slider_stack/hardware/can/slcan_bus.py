"""python-can's slcan interface with a reader that takes what the port holds in one call.

python-can 4.6's ``slcanBus._read`` reads the serial port one byte per call (a select and a read system call
per byte, ~200 us of CPU per 22-byte frame on this host: a fifth of a core at the robot's 1000 replies/s).
This subclass changes only that method: it reads every waiting byte at once and splits lines from its buffer;
framing, parsing, sending and the adapter commands stay python-can's. Interface name ``slcan_chunked``
(registered as a python-can plugin, so ``can.Bus(interface="slcan_chunked", channel=...)`` works).

It also adds ``send_burst``: a command per motor, back to back, in one write and one drain of the port (a
write on a pty or a USB ACM port costs 15-90 us here whatever its length; ten separate frames were most of the
control loop's write time). The bytes on the wire are exactly the frames' slcan lines, as ``send`` writes them.
"""

from __future__ import annotations

import select
from collections.abc import Sequence

import can
import serial
from can.interfaces.slcan import slcanBus
from can.exceptions import error_check

_TERMINATORS = (0x0D, 0x07)  # CR ends a frame or an OK, BELL an error


class ChunkedSlcanBus(slcanBus):
    """``slcanBus`` whose reader takes every waiting byte in one system call, with ``send_burst``."""

    def send_burst(self, msgs: Sequence[can.Message], timeout: float | None = None) -> None:
        """Send 11-bit data frames back to back in one write (others: one ``send`` each, in order)."""
        if not all(not (m.is_extended_id or m.is_remote_frame or m.is_fd) for m in msgs):
            for m in msgs:
                self.send(m, timeout)
            return
        port = self.serialPortOrig
        if timeout != port.write_timeout:
            port.write_timeout = timeout
        text = "".join(f"t{m.arbitration_id:03X}{m.dlc:d}{m.data.hex().upper()}\r" for m in msgs)
        with error_check("Could not write to serial device"):
            port.write(text.encode())
            port.flush()

    def _read(self, timeout: float | None) -> str | None:
        deadline = serial.Timeout(timeout)
        port = self.serialPortOrig
        fd = getattr(port, "fd", None)  # POSIX: wait in select for at most ``timeout`` (0: do not wait)
        while True:
            line = self._take_line()
            if line is not None:
                return line
            if fd is None:
                chunk = port.read(max(1, port.in_waiting))  # blocks up to the port's timeout for the first byte
            else:
                waiting = port.in_waiting
                if not waiting:
                    left = deadline.time_left()
                    if left is not None and left <= 0:
                        return None
                    if not select.select([fd], [], [], left)[0]:
                        return None
                    waiting = port.in_waiting
                chunk = port.read(max(1, waiting))
            if chunk:
                self._buffer.extend(chunk)
            elif deadline.expired():
                return None

    def _take_line(self) -> str | None:
        """The first complete reply in the buffer (with its terminator), removed from it; None if none. A bare
        CR (the adapter's OK for each frame sent) is dropped here: it carries nothing, and returned it would end a
        zero-timeout ``recv`` with None while frames still wait behind it."""
        buf = self._buffer
        while True:
            ends = [i for i in (buf.find(t) for t in _TERMINATORS) if i >= 0]
            if not ends:
                return None
            end = min(ends) + 1
            if end == 1 and buf[0] == 0x0D:
                del buf[:1]
                continue
            line = bytes(buf[:end]).decode(errors="replace")
            del buf[:end]
            return line
