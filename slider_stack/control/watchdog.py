"""Safety when the loop's process dies: its heartbeat in shared memory, and a watchdog in another process.

AK motors in MIT mode keep executing their last command when the host goes silent (their own CAN timeout is off by
default; it is set with the vendor's tool, and the emulator models it as zero torque with the motor still enabled),
so a SIGKILLed or hung loop would leave the robot stiff on a stale pose. The loop writes a heartbeat every tick into
a small memory-mapped file (``Heartbeat``: sequence, monotonic ns, pid, armed while its motors are enabled, and a
flag the watchdog sets when it acted, which a loop that was only late reads and latches as a fault); the watchdog
process (``nodes/loop_watchdog.py``, a node of the robot and twin graphs) polls it and, when an armed heartbeat is
older than ``timeout_s`` or its process is gone, sends the disable frame to every motor on every bus, ``repeats``
times. It opens the buses itself at start: socketcan (any number of sockets may share a bus), or an slcan adapter's
tty written raw (the loop's adapter stays open; the watchdog only writes once the loop is gone). ``watchdog_step``
is the decision, pure, on injected times.
"""

from __future__ import annotations

import mmap
import os
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slider_stack.hardware.can import protocol as P

_FMT = struct.Struct("<QqqQ")  # sequence, monotonic ns of the last beat, pid, armed
_TRIP = struct.Struct("<Q")  # after them: set by the watchdog when it disabled the motors
SIZE = _FMT.size + _TRIP.size


@dataclass(frozen=True)
class Beat:
    """One read of the heartbeat: sequence number, monotonic ns of the beat, the loop's pid, armed."""

    seq: int
    t_ns: int
    pid: int
    armed: bool


class Heartbeat:
    """The loop's side: ``beat(t_ns)`` every tick, ``arm``/``disarm`` around the motors being enabled."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            os.ftruncate(fd, SIZE)
            self._map = mmap.mmap(fd, SIZE)
        finally:
            os.close(fd)
        self._seq = 0
        self._armed = 0
        self._pid = os.getpid()

    def beat(self, t_ns: int) -> None:
        """One tick: the sequence and the time move on (no allocation beyond the ints)."""
        self._seq += 1
        _FMT.pack_into(self._map, 0, self._seq, t_ns, self._pid, self._armed)

    def arm(self, t_ns: int) -> None:
        """The motors are enabled: from now on a stopped heartbeat disables them (a previous trip is cleared)."""
        self._armed = 1
        _TRIP.pack_into(self._map, _FMT.size, 0)
        self.beat(t_ns)

    def tripped(self) -> bool:
        """Whether the watchdog disabled the motors since ``arm`` (the loop was late, not dead)."""
        return _TRIP.unpack_from(self._map, _FMT.size)[0] != 0

    def disarm(self, t_ns: int) -> None:
        """The loop disabled the motors itself (stop, shutdown): the watchdog stands down."""
        self._armed = 0
        self.beat(t_ns)

    def close(self) -> None:
        self._map.close()


def read_beat(path: str | os.PathLike[str]) -> Beat | None:
    """The heartbeat file's content (None while it does not exist or is short)."""
    try:
        with open(path, "rb") as f:
            raw = f.read(SIZE)
    except OSError:
        return None
    if len(raw) < SIZE:
        return None
    seq, t_ns, pid, armed = _FMT.unpack_from(raw)
    return Beat(seq, t_ns, pid, bool(armed))


def mark_tripped(path: str | os.PathLike[str]) -> None:
    """The watchdog's side: tell a loop that is still alive that its motors were disabled."""
    try:
        with open(path, "r+b") as f:
            f.seek(_FMT.size)
            f.write(_TRIP.pack(1))
    except OSError:
        pass


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists and is not a zombie (killed, not yet reaped by its parent)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True  # no /proc: the signal test is all there is
    return stat[stat.rfind(")") + 2:][:1] not in ("Z", "X")


@dataclass(frozen=True)
class WatchdogState:
    """Tripped (and on which beat), how many disable rounds are still to send, why it tripped."""

    tripped_seq: int = -1
    rounds_left: int = 0
    reason: str = ""


def watchdog_step(state: WatchdogState, beat: Beat | None, now_ns: int, alive: bool, timeout_s: float,
                  repeats: int = 3, gap_s: float = 0.0) -> tuple[WatchdogState, bool]:
    """(new state, send the disable frames now). Trips once per armed heartbeat that stopped: older than
    ``timeout_s`` or its process gone; a later armed beat (the loop restarted) re-arms it.

    ``gap_s`` is how long since the watchdog's own previous look. When that alone exceeds half the timeout the
    watchdog itself was not running (the machine stalled: a hypervisor's steal, a real-time throttle), so the
    loop could not have beaten either: the age is not judged on this look, the next one (a poll period later)
    does. A dead process is judged at once."""
    if state.rounds_left > 0:
        return WatchdogState(state.tripped_seq, state.rounds_left - 1, state.reason), True
    if beat is None or not beat.armed or beat.seq == state.tripped_seq:
        return state, False
    age = (now_ns - beat.t_ns) / 1e9
    if alive and gap_s > timeout_s / 2:
        return state, False
    if not alive or age > timeout_s:
        why = "the loop's process is gone" if not alive else f"no heartbeat for {age * 1e3:.0f} ms"
        return WatchdogState(beat.seq, max(repeats - 1, 0), why), True
    return state, False


# ------------------------------------------------------------------------------------------- bus writers
def _slcan_line(can_id: int, data: bytes) -> bytes:
    return f"t{can_id:03X}{len(data):d}{data.hex().upper()}\r".encode()


class DisableSender:
    """Sends the disable frame to every motor of one bus, opened at start (so a trip needs no set-up)."""

    def __init__(self, bus: Mapping[str, Any], motor_ids: Sequence[int]) -> None:
        from slider_stack.hardware.can.bus import BusConfig, open_bus

        cfg = BusConfig.from_dict(bus)  # the loop's own bus mapping: a bad key is refused here too
        self.interface, self.channel = cfg.interface, str(cfg.channel)
        self.ids = tuple(motor_ids)
        self.errors = 0
        self.sent = 0
        self._fd: int | None = None
        self._bus: Any = None
        if self.interface in ("slcan", "slcan_chunked"):
            # the adapter is already open (the loop opened it); write its frame lines straight to the tty
            self._fd = os.open(self.channel, os.O_WRONLY | os.O_NOCTTY | os.O_NONBLOCK)
        elif self.interface == "ak_emulator":
            raise ValueError("loop watchdog: ak_emulator motors live inside the loop's process (they stop with it);"
                             " nothing to watch on that bus")
        else:
            import can

            self._bus = open_bus(cfg)
            self._msgs = [can.Message(arbitration_id=i, data=P.DISABLE, is_extended_id=False) for i in self.ids]
        self._lines = b"".join(_slcan_line(i, P.DISABLE) for i in self.ids)

    def send(self) -> None:
        """Disable every motor on this bus (errors counted, never raised: the other bus must still go)."""
        try:
            if self._fd is not None:
                os.write(self._fd, self._lines)
            else:
                for m in self._msgs:
                    self._bus.send(m, timeout=0.005)
            self.sent += 1
        except Exception:  # noqa: BLE001 - a failing bus must not stop the disable of the other
            self.errors += 1

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None


def disable_all(senders: Sequence[DisableSender]) -> None:
    """One disable round on every bus."""
    for s in senders:
        s.send()


def run_watchdog(path: str, senders: Sequence[DisableSender], timeout_s: float, poll_s: float,
                 stop: Callable[[], bool], clock_ns: Callable[[], int], sleep: Callable[[float], Any],
                 on_trip: Callable[[str], None] | None = None) -> WatchdogState:
    """The watchdog's loop until ``stop()``: poll the heartbeat every ``poll_s``, disable on a trip."""
    state = WatchdogState()
    last_ns = clock_ns()
    while not stop():
        beat = read_beat(path)
        alive = beat is None or pid_alive(beat.pid)
        now_ns = clock_ns()
        new, fire = watchdog_step(state, beat, now_ns, alive, timeout_s, gap_s=(now_ns - last_ns) / 1e9)
        last_ns = now_ns
        if fire:
            disable_all(senders)
            if new.tripped_seq != state.tripped_seq:
                mark_tripped(path)
                if on_trip is not None:
                    on_trip(new.reason)
        state = new
        sleep(poll_s)
    return state
