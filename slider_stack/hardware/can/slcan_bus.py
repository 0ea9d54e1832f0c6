"""python-can's slcan interface with a reader that takes what the port holds in one call.

python-can 4.6's ``slcanBus._read`` reads the serial port one byte per call (a select and a read system call
per byte, ~200 us of CPU per 22-byte frame on this host: a fifth of a core at the robot's 1000 replies/s).
This subclass changes only that method: it reads every waiting byte at once and splits lines from its buffer;
framing, parsing, sending and the adapter commands stay python-can's. Interface name ``slcan_chunked``
(registered as a python-can plugin, so ``can.Bus(interface="slcan_chunked", channel=...)`` works).
"""

from __future__ import annotations

import serial
from can.interfaces.slcan import slcanBus

_TERMINATORS = (0x0D, 0x07)  # CR ends a frame or an OK, BELL an error


class ChunkedSlcanBus(slcanBus):
    """``slcanBus`` whose reader takes every waiting byte in one system call."""

    def _read(self, timeout: float | None) -> str | None:
        deadline = serial.Timeout(timeout)
        port = self.serialPortOrig
        while True:
            line = self._take_line()
            if line is not None:
                return line
            chunk = port.read(max(1, port.in_waiting))  # blocks up to the port's timeout for the first byte
            if chunk:
                self._buffer.extend(chunk)
            elif deadline.expired():
                return None

    def _take_line(self) -> str | None:
        """The first complete reply in the buffer (with its terminator), removed from it; None if none."""
        buf = self._buffer
        ends = [i for i in (buf.find(t) for t in _TERMINATORS) if i >= 0]
        if not ends:
            return None
        end = min(ends) + 1
        line = bytes(buf[:end]).decode(errors="replace")
        del buf[:end]
        return line
