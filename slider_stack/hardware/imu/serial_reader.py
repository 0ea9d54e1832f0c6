"""Serial reader for the Pico IMU (pyserial): a thread that decodes lines, stamps samples, and reconnects.

The shell around protocol.LineDecoder: it opens the configured device at the configured baud, stamps every
sample with the host's monotonic clock when its line arrives, keeps a sample-rate estimate, and survives the
device vanishing (USB unplugged, Pico reset): it logs one line when the port is lost, retries every
``reconnect_s``, and logs one line when it is back. It never opens the port at 1200 baud: on the Pico (as on
other RP2040/Arduino USB boards) opening and closing the port at 1200 baud reboots it into its bootloader.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import serial

from slider_stack import config as C
from slider_stack.hardware.imu.protocol import PICO_BAUD, DecodeStats, ImuSample, LineDecoder, StatusLine
from slider_stack.service import ServiceThread

BOOTLOADER_BAUD = 1200  # the "1200-baud touch" that reboots a Pico into its USB bootloader
DEFAULT_PORT = "/dev/ttyACM0"
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SerialConfig:
    """Where the Pico is and how to read it: device path, baud, retry period (s), read timeout (s), rate window (s)."""

    port: str = DEFAULT_PORT
    baud: int = PICO_BAUD
    reconnect_s: float = 0.5
    read_timeout_s: float = 0.05
    rate_window_s: float = 1.0
    stale_s: float = 0.5  # no sample for this long while connected: logged once, stats.stale
    # SCHED_FIFO priority of the reader thread (None: normal); in the composed control loop's process a reader at
    # normal priority could be preempted holding the GIL while the loop's FIFO thread waits for it
    realtime_priority: int | None = None

    def __post_init__(self) -> None:
        check_baud(self.baud)
        if not self.port:
            raise ValueError(f"SerialConfig.port must name the device, e.g. {DEFAULT_PORT} or /dev/serial/by-id/...")
        for name in ("reconnect_s", "read_timeout_s", "rate_window_s", "stale_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SerialConfig.{name} must be > 0 s, got {getattr(self, name)}")

    @classmethod
    def from_mapping(cls, raw: Mapping[str, Any], source: str = "SerialConfig", key: str = "") -> "SerialConfig":
        """From a config table by the config loader; an unknown key is an error naming the known ones."""
        return C.parse(cls, raw, source, key)


def check_baud(baud: int) -> None:
    """Raise ValueError for a baud that is not a positive int, or that is the Pico's bootloader trigger (1200)."""
    if isinstance(baud, bool) or not isinstance(baud, int) or baud <= 0:
        raise ValueError(f"baud must be a positive integer (the Pico uses {PICO_BAUD}); got {baud!r}")
    if baud == BOOTLOADER_BAUD:
        raise ValueError(
            f"baud {BOOTLOADER_BAUD} reboots the Pico into its bootloader (the 1200-baud touch) and is refused; "
            f"use {PICO_BAUD}"
        )


@dataclass(frozen=True)
class ReaderStats:
    """Reader state: connected now, connections made, disconnects seen, sample rate (Hz), stale, decoder counts."""

    connected: bool
    connects: int
    disconnects: int
    rate_hz: float
    stale: bool
    last_stamp: float
    decode: DecodeStats
    buffered_bytes: int  # of a line still waiting for its newline
    callback_errors: int  # exceptions raised by on_sample (the stream goes on)


class SerialImuReader:
    """Reads the Pico in a background thread; ``on_sample`` runs in that thread for every good sample, in order."""

    def __init__(
        self,
        config: SerialConfig,
        on_sample: Callable[[ImuSample], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        logger: logging.Logger = log,
    ) -> None:
        if not isinstance(config, SerialConfig):
            raise TypeError(f"config must be a SerialConfig, got {type(config).__name__}")
        check_baud(config.baud)  # again: a config built around __post_init__ must not reach serial.Serial
        self.config = config
        self._on_sample = on_sample
        self._clock = clock
        self._log = logger
        self._decoder = LineDecoder()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._service = ServiceThread(self._run, f"imu-reader {config.port}", self._stop)
        self._stamps: deque[float] = deque()
        self._connected = False
        self._connects = 0
        self._disconnects = 0
        self._stale = False
        self._last_stamp = float("nan")
        self._latest: ImuSample | None = None
        self._first_connect: float | None = None
        self._callback_errors = 0

    # -- public -----------------------------------------------------------------------------------------------
    def start(self) -> "SerialImuReader":
        """Start the reader thread (idempotent); returns self."""
        self._service.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and close the port."""
        self._service.stop(timeout)

    def __enter__(self) -> "SerialImuReader":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def latest(self) -> ImuSample | None:
        """The most recent good sample, or None before the first."""
        with self._lock:
            return self._latest

    def status(self, kind: str) -> StatusLine | None:
        """The last ``#kind ...`` line the firmware printed (boot, bias, sensor, perf, fifo), or None."""
        with self._lock:
            return self._decoder.last_status.get(kind)

    @property
    def status_lines(self) -> list[StatusLine]:
        """The firmware's recent status lines, oldest first."""
        with self._lock:
            return list(self._decoder.status_lines)

    @property
    def stats(self) -> ReaderStats:
        """A snapshot of the reader's state and counters."""
        with self._lock:
            return ReaderStats(
                connected=self._connected,
                connects=self._connects,
                disconnects=self._disconnects,
                rate_hz=self._rate_locked(),
                stale=self._stale,
                last_stamp=self._last_stamp,
                decode=self._decoder.stats,
                buffered_bytes=self._decoder.buffered,
                callback_errors=self._callback_errors,
            )

    # -- thread -----------------------------------------------------------------------------------------------
    def _run(self) -> None:
        if self.config.realtime_priority is not None:
            from slider_stack.hardware.can.manager import set_realtime

            set_realtime(self.config.realtime_priority)
        port: serial.Serial | None = None
        lost_at: float | None = None
        waiting_logged = False
        try:
            while not self._stop.is_set():
                if port is None:
                    try:
                        port = self._open()
                    except (serial.SerialException, OSError) as e:
                        if not waiting_logged:
                            self._log.warning("IMU %s: cannot open (%s); retrying every %.2f s",
                                              self.config.port, e, self.config.reconnect_s)
                            waiting_logged = True
                        self._stop.wait(self.config.reconnect_s)
                        continue
                    waiting_logged = False
                    with self._lock:
                        self._connected = True
                        self._connects += 1
                        n = self._connects
                        self._last_stamp = self._clock()  # staleness counts from the connection
                        if self._first_connect is None:
                            self._first_connect = self._last_stamp
                    if lost_at is None:
                        self._log.info("IMU %s: connected at %d baud", self.config.port, self.config.baud)
                    else:
                        self._log.warning("IMU %s: reconnected after %.2f s (connection %d)",
                                          self.config.port, self._clock() - lost_at, n)
                try:
                    data = port.read(max(1, port.in_waiting))
                except (serial.SerialException, OSError) as e:
                    lost_at = self._clock()
                    self._log.warning("IMU %s: device lost (%s); reconnecting every %.2f s",
                                      self.config.port, e, self.config.reconnect_s)
                    self._close(port)
                    port = None
                    continue
                self._handle(data)
        finally:
            if port is not None:  # a deliberate stop: not a disconnect, and an unfinished line is not counted
                try:
                    port.close()
                except (serial.SerialException, OSError):
                    pass
                with self._lock:
                    self._connected = False

    def _open(self) -> serial.Serial:
        check_baud(self.config.baud)
        return serial.Serial(self.config.port, self.config.baud, timeout=self.config.read_timeout_s, exclusive=True)

    def _close(self, port: serial.Serial) -> None:
        try:
            port.close()
        except (serial.SerialException, OSError):
            pass
        with self._lock:
            self._connected = False
            self._disconnects += 1
            self._decoder.reset()

    def _handle(self, data: bytes) -> None:
        now = self._clock()
        if data:
            with self._lock:
                samples = self._decoder.feed(data, now)
                for s in samples:
                    self._stamps.append(now)
                    self._latest = s
                if samples:
                    self._last_stamp = now
                    self._stale = False
            if self._on_sample is not None:
                for s in samples:
                    try:
                        self._on_sample(s)
                    except Exception:  # a consumer's bug must not stop the IMU stream
                        self._callback_errors += 1
                        if self._callback_errors == 1:
                            self._log.exception("IMU %s: on_sample raised (logged once, counted in stats)",
                                                self.config.port)
        with self._lock:
            while self._stamps and self._stamps[0] < now - self.config.rate_window_s:
                self._stamps.popleft()
            if not self._stale and now - self._last_stamp > self.config.stale_s:
                self._stale = True
                self._log.warning("IMU %s: connected but no sample for %.2f s", self.config.port, self.config.stale_s)

    def _rate_locked(self) -> float:
        """Good samples per second over the last rate window (or since the first connection, if shorter)."""
        now = self._clock()
        window = self.config.rate_window_s
        while self._stamps and self._stamps[0] < now - window:
            self._stamps.popleft()
        span = min(window, now - self._first_connect) if self._first_connect is not None else 0.0
        return len(self._stamps) / span if span > 1e-3 else 0.0
