"""The emulated Pico: fuse simulated gyro/acc samples with the report's filter and print its lines (on a pty).

``EmulatedPico`` is the pure-ish core the digital twin drives at the Pico rate (208 Hz): one sample in, one line
out, exactly what the firmware prints. ``PtyPico`` is the shell: a pseudo-terminal whose slave path (optionally
behind a stable symlink, like ``/dev/serial/by-id/...``) any serial reader opens as if it were the USB device.
"""

from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from slider_stack.hardware.imu.filter import PICO_RATE_HZ, REPORT_GAIN, ComplementaryFilter, Vec3
from slider_stack.hardware.imu.protocol import encode_line


class EmulatedPico:
    """The firmware's loop body: fuse (gyro rad/s, acc m/s^2) at 1/rate_hz with the report's filter, print a line."""

    def __init__(self, rate_hz: float = PICO_RATE_HZ, gain: float = REPORT_GAIN) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0 (the Pico runs at {PICO_RATE_HZ}); got {rate_hz}")
        self.dt = 1.0 / rate_hz
        self.filter = ComplementaryFilter(gain=gain)

    def step(self, gyro: Vec3, acc: Vec3) -> bytes:
        """One IMU sample in, the line the Pico prints out (b'w,x,y,z,gx,gy,gz,ax,ay,az\\n')."""
        q = self.filter.update(gyro, acc, self.dt)
        return encode_line(q, gyro, acc)

    def lines(self, gyro: np.ndarray, acc: np.ndarray) -> Iterator[bytes]:
        """A series (T, 3), (T, 3) -> its T lines, in order."""
        for g, a in zip(np.asarray(gyro, dtype=float), np.asarray(acc, dtype=float)):
            yield self.step(g, a)


class PtyPico:
    """A pseudo-terminal standing in for the Pico's USB serial port; write lines to it, read them from ``path``."""

    def __init__(self, link: str | os.PathLike[str] | None = None) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: bytes pass as on a USB CDC port
        self.device = os.ttyname(self._slave)
        self.link = Path(link) if link is not None else None
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(self.device)
            tmp.replace(self.link)  # atomic: a reader never sees the link missing or half-made
        os.set_blocking(self._master, False)  # a reader that stops reading must never stall the simulation
        self._pending = bytearray()  # written to us but not yet taken by the pty (bounded by PENDING_MAX)
        self.dropped_lines = 0
        self._lock = threading.Lock()

    # bytes held back when the pty is full: enough to finish a line cut by a short write, too little to hand a
    # late reader a backlog of stale samples (a Pico with no host reading drops its lines too)
    PENDING_MAX = 512

    @property
    def path(self) -> str:
        """What a reader opens: the link if one was made, else the pty device."""
        return str(self.link) if self.link is not None else self.device

    def write(self, data: bytes) -> None:
        """Queue bytes for the reader's side, never blocking; when the reader lags too far, whole writes are dropped."""
        with self._lock:
            if len(self._pending) + len(data) > self.PENDING_MAX:
                self.dropped_lines += max(1, data.count(b"\n"))
            else:
                self._pending += data
            try:
                n = os.write(self._master, self._pending) if self._pending else 0
            except BlockingIOError:
                n = 0
            del self._pending[:n]

    def write_blocking(self, data: bytes, timeout_s: float | None = 2.0) -> None:
        """Write all of data, waiting for the reader to drain the pty; what is left after timeout_s is dropped
        (None: wait for ever, for a reader to come)."""
        with self._lock:
            data = bytes(self._pending) + data
            self._pending.clear()
            end = math.inf if timeout_s is None else time.monotonic() + timeout_s
            while data:
                try:
                    data = data[os.write(self._master, data):]
                    continue
                except BlockingIOError:
                    pass
                left = end - time.monotonic()
                if left <= 0:
                    self.dropped_lines += max(1, data.count(b"\n"))
                    return
                select.select([], [self._master], [], min(left, 0.05))

    def close(self) -> None:
        """Unplug: the reader's next read fails and the link goes, as when the USB device disappears."""
        with self._lock:
            if self.link is not None and self.link.is_symlink() and os.readlink(self.link) == self.device:
                self.link.unlink()
            for fd in (self._master, self._slave):
                try:
                    os.close(fd)
                except OSError:
                    pass

    def __enter__(self) -> "PtyPico":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def stream(pico: EmulatedPico, port: PtyPico, samples: Iterable[tuple[Vec3, Vec3]], realtime: bool = True) -> int:
    """Fuse and write samples to the pty, paced at the Pico rate when realtime; returns the number of lines."""
    n = 0
    t0 = time.monotonic()
    for gyro, acc in samples:
        port.write(pico.step(gyro, acc))
        n += 1
        if realtime:
            delay = t0 + n * pico.dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    return n
