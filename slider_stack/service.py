"""The one service-thread owner: start, stop, idempotent both ways, joined, and a loop's crash surfaced.

A component with a background loop (a bus reader, the motor emulator, the control loop, the twin's physics and
pty servers, the walk's monitor) holds a ``ServiceThread`` around its loop function; the loop runs until the
stop event is set. ``start`` on a running service and ``stop`` on a stopped one do nothing; ``stop`` sets the
event and joins (never from the loop's own thread, which may stop itself); an exception that ends the loop is
kept in ``error``, logged, and raised again by ``check``: a loop never dies silently.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

log = logging.getLogger(__name__)


class ServiceThread:
    """A daemon thread running ``target()`` until ``stop_event`` is set (the target checks it)."""

    def __init__(self, target: Callable[[], None], name: str, stop_event: threading.Event | None = None,
                 join_timeout_s: float = 2.0) -> None:
        self.target = target
        self.name = name
        self.stop_event = stop_event if stop_event is not None else threading.Event()
        self.join_timeout_s = join_timeout_s
        self.error: BaseException | None = None
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        """The loop's thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> "ServiceThread":
        """Start the loop (nothing if it runs already); a loop that had ended is started afresh."""
        if self.running:
            return self
        self.stop_event.clear()
        self.error = None
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self.target()
        except BaseException as e:  # noqa: BLE001 - kept and raised by check(): the loop must not die silently
            self.error = e
            log.exception("%s: the loop ended with an error", self.name)

    def stop(self, timeout: float | None = None) -> None:
        """Set the stop event and join the loop, at most ``timeout`` s (None: ``join_timeout_s``); idempotent;
        from the loop's own thread it only sets the event."""
        self.stop_event.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=self.join_timeout_s if timeout is None else timeout)
            self._thread = None

    def join(self, timeout: float | None = None) -> bool:
        """Wait for a loop that ends by itself (``timeout`` s, None: for ever); True once it has ended."""
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)
        return not self.running

    def check(self) -> None:
        """Raise the exception that ended the loop, if one did."""
        if self.error is not None:
            raise RuntimeError(f"{self.name}: the loop ended with {type(self.error).__name__}: {self.error}") \
                from self.error
