"""The emulated Pico: fuse simulated gyro/acc samples with the report's filter and print its lines (on a pty).

``EmulatedPico`` is the pure-ish core the digital twin drives at the Pico rate (208 Hz): one sample in, one line
out, exactly what the firmware prints. ``PtyPico`` is the shell: a pseudo-terminal whose slave path (optionally
behind a stable symlink, like ``/dev/serial/by-id/...``) any serial reader opens as if it were the USB device.
"""

from __future__ import annotations

import math
import os
import select
import time
from typing import Iterable, Iterator

import numpy as np

from slider_stack.hardware.imu.filter import PICO_RATE_HZ, REPORT_GAIN, ComplementaryFilter, Vec3
from slider_stack.hardware.imu.protocol import encode_line
from slider_stack.hardware.pty import PtyDevice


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


class PtyPico(PtyDevice):
    """A pseudo-terminal standing in for the Pico's USB serial port; write lines to it, read them from ``path``."""

    # bytes held back when the pty is full: enough to finish a line cut by a short write, too little to hand a
    # late reader a backlog of stale samples (a Pico with no host reading drops its lines too)
    PENDING_MAX = 512

    def __init__(self, link: str | os.PathLike[str] | None = None) -> None:
        super().__init__(link)
        self.dropped_lines = 0

    def write(self, data: bytes) -> None:
        """Queue bytes for the reader's side, never blocking; when the reader lags too far, whole writes are dropped."""
        if not self._queue(data):
            self.dropped_lines += max(1, data.count(b"\n"))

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

    def __enter__(self) -> "PtyPico":
        return self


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
