"""The one pty device base: a pseudo-terminal standing in for a USB serial device (the Pico, an slcan adapter).

The host opens the slave path (optionally behind a stable symlink, like ``/dev/serial/by-id/...``) exactly as it
would the real device. The device side writes through a bounded queue and never blocks: a host that stops
reading loses whole writes (counted by the subclass), as a real device with no reader drops its output.
"""

from __future__ import annotations

import os
import threading
import tty
from pathlib import Path


class PtyDevice:
    """A raw pty (no echo, no line editing: bytes pass as on a USB CDC port), its slave behind ``link`` if given."""

    PENDING_MAX = 4096  # bytes held for a host that is not reading; past this, whole writes are dropped
    WRITE_ERRORS: tuple[type[BaseException], ...] = (BlockingIOError,)  # what a write may meet and shrug off

    def __init__(self, link: str | os.PathLike[str] | None = None) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.device = os.ttyname(self._slave)
        self.link = Path(link) if link is not None else None
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(self.device)
            tmp.replace(self.link)  # atomic: a reader never sees the link missing or half-made
        os.set_blocking(self._master, False)  # a host that stops reading must never stall the device
        self._pending = bytearray()
        self._lock = threading.Lock()

    @property
    def path(self) -> str:
        """What a host opens: the link if one was made, else the pty device."""
        return str(self.link) if self.link is not None else self.device

    def _queue(self, data: bytes) -> bool:
        """Queue ``data`` for the host and write what the pty takes; False (nothing queued) when the host lags
        more than PENDING_MAX behind."""
        with self._lock:
            ok = len(self._pending) + len(data) <= self.PENDING_MAX
            if ok:
                self._pending += data
            self._write_pending()
            return ok

    def _flush(self) -> None:
        with self._lock:
            self._write_pending()

    def _write_pending(self) -> None:
        if not self._pending:
            return
        try:
            n = os.write(self._master, self._pending)
        except self.WRITE_ERRORS:
            n = 0
        del self._pending[:n]

    def _unplug(self) -> None:
        """Remove the link (if it is still ours) and close both ends: the host's next read or write fails."""
        with self._lock:
            if self.link is not None and self.link.is_symlink() and os.readlink(self.link) == self.device:
                self.link.unlink()
            for fd in (self._master, self._slave):
                try:
                    os.close(fd)
                except OSError:
                    pass

    def close(self) -> None:
        """Unplug, as when the USB device disappears."""
        self._unplug()

    def __enter__(self) -> "PtyDevice":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
