"""Motor objects and the per-bus manager: enable/disable/zero, one reader thread routing replies by byte 0.

The reader thread never raises: error frames, bus-off, unknown ids, malformed frames and interface errors are
counted in ``BusStats`` (so feedback never stops silently). A motor's state is an immutable snapshot swapped under
the manager's lock, so a consumer never reads a half-updated state.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Self

import can
import numpy as np
import numpy.typing as npt
from can.interfaces.slcan import slcanBus

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.errors import BusError
from slider_stack.hardware.can.models import Ranges, motor_ranges
from slider_stack.robot import description as D
from slider_stack.service import ServiceThread

CAN_ERR_BUSOFF = 0x40  # error-class bit of a socketcan error frame's id: the controller went bus-off


@dataclass(frozen=True)
class MotorSpec:
    """A motor's constants: name, CAN id (also byte 0 of its replies) and protocol ranges."""

    name: str
    can_id: int
    ranges: Ranges

    def __post_init__(self) -> None:
        if not 0 < self.can_id <= 0xFF:
            raise ValueError(f"MotorSpec({self.name}).can_id: MIT replies carry the id in one byte, 1..255")

    @classmethod
    def from_description(cls, motor: D.Motor, firmware: str | None = None) -> MotorSpec:
        """The spec of a described motor (ranges from its model, or ``firmware``'s variant)."""
        return cls(motor.name, motor.can_id, motor_ranges(motor, firmware))


@dataclass(frozen=True)
class MotorState:
    """Latest feedback of one motor: position (rad), velocity (rad/s), torque (Nm), temperature (C), error code,
    ``stamp`` (time.monotonic() of the reply, -inf before the first) and the number of replies so far."""

    position: float = math.nan
    velocity: float = math.nan
    torque: float = math.nan
    temperature: float | None = None
    error: int | None = None
    stamp: float = -math.inf
    replies: int = 0


@dataclass(frozen=True)
class BusStats:
    """Counters of one bus since start (frames, replies and everything the reader ignored)."""

    rx_frames: int = 0
    replies: int = 0
    error_frames: int = 0
    bus_off: int = 0
    unknown_ids: int = 0
    malformed: int = 0
    foreign_commands: int = 0
    extended_ids: int = 0  # 29-bit frames: MIT replies are 11-bit, whatever their first byte says
    recv_errors: int = 0
    send_errors: int = 0
    internal_errors: int = 0
    last_problem: str = ""

    @property
    def ignored(self) -> int:
        """Frames received but not used as feedback."""
        return self.error_frames + self.unknown_ids + self.malformed + self.foreign_commands + self.extended_ids


class AKMotor:
    """One actuator: its constants (``spec``) and its latest ``state`` (replaced whole, never mutated)."""

    def __init__(self, spec: MotorSpec) -> None:
        self.spec = spec
        self.state = MotorState()

    def __repr__(self) -> str:
        return f"AKMotor({self.spec.name!r}, id={self.spec.can_id}, {self.spec.ranges.model})"


@dataclass
class _Counts:
    values: dict[str, int] = field(default_factory=lambda: {k: 0 for k in BusStats.__dataclass_fields__
                                                             if k != "last_problem"})
    last_problem: str = ""


def set_realtime(priority: int | None) -> bool:
    """Give the calling thread SCHED_FIFO ``priority`` (1..99); False where the OS refuses (no privilege)."""
    if priority is None:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


def send_timeout_for(bus: can.BusABC) -> float:
    """Send timeout (s) for a bus: 10 ms, but 0 (non-blocking) on serial slcan adapters, where pyserial's write
    timeout also waits for the tty to be writable again after a completed write and fires spuriously under load."""
    return 0.0 if isinstance(bus, slcanBus) else 0.01  # subclasses too (hardware/can/slcan_bus.py)


class MotorManager:
    """The motors of one bus: sends enable/disable/zero/commands, a reader thread routes replies into them (or,
    never started, the caller's own thread does with ``drain``/``poll_replies``, as the composed loop).

    ``bus`` is any python-can bus (the manager does not shut it down). Use as a context manager or call
    ``start()``/``close()``. ``realtime_priority`` gives the reader thread SCHED_FIFO priority where allowed.
    With ``ignore_commands`` (default), an 8-byte frame sent TO one of our motor ids whose byte 0 is not that id
    is another host's command (e.g. a running controller seen by ``slider motors status``), not a reply.
    """

    def __init__(self, bus: can.BusABC, motors: Sequence[MotorSpec], name: str = "can", poll_s: float = 0.05,
                 realtime_priority: int | None = None, ignore_commands: bool = True):
        ids = [m.can_id for m in motors]
        if len(set(ids)) != len(ids):
            raise ValueError(f"MotorManager({name}): duplicate CAN ids {ids}")
        if not motors:
            raise ValueError(f"MotorManager({name}): needs at least one motor")
        self.bus = bus
        self.name = name
        self.motors = tuple(AKMotor(s) for s in motors)
        self._by_id = {m.spec.can_id: m for m in self.motors}
        self._ranges = [m.spec.ranges for m in self.motors]
        self._packer = P.CommandPacker(self._ranges)
        self._ids = tuple(m.spec.can_id for m in self.motors)
        self._lock = threading.Lock()
        self._replied = threading.Condition(self._lock)
        self._counts = _Counts()
        self._poll_s = poll_s
        self._stop = threading.Event()
        self._service = ServiceThread(self._read_loop, f"can-reader-{name}", self._stop)
        self.realtime_priority = realtime_priority
        self.realtime = False
        self.ignore_commands = ignore_commands
        self.send_timeout_s = send_timeout_for(bus)

    @classmethod
    def from_description(cls, bus: can.BusABC, desc: D.RobotDescription, bus_name: str,
                         firmware: str | None = None) -> MotorManager:
        """The manager of every described motor on ``bus_name`` (e.g. ``can0``), in description order."""
        specs = [MotorSpec.from_description(m, firmware) for m in desc.motors if m.bus == bus_name]
        if not specs:
            raise ValueError(f"no motor on bus {bus_name!r}; buses: {sorted({m.bus for m in desc.motors})}")
        return cls(bus, specs, bus_name)

    # ------------------------------------------------------------------------------------------- lifecycle
    def start(self) -> Self:
        """Start the reader thread (idempotent)."""
        self._service.start()
        return self

    def close(self) -> None:
        """Stop the reader thread (the bus stays open: its owner shuts it down)."""
        self._service.stop()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def reader_alive(self) -> bool:
        """Whether the reader thread is running."""
        return self._service.running

    # ------------------------------------------------------------------------------------------- sending
    def _send(self, can_id: int, data: bytes | npt.NDArray[np.uint8]) -> None:
        msg = can.Message(arbitration_id=can_id, data=bytes(data), is_extended_id=False)
        try:
            self.bus.send(msg, timeout=self.send_timeout_s)
        except (can.CanError, OSError) as e:
            raise self._send_failed(f"id {can_id}", e) from e

    def _send_failed(self, to: str, e: Exception) -> BusError:
        """Count a failed send and the error to raise for it (``to``: which motor ids)."""
        with self._lock:
            self._counts.values["send_errors"] += 1
            self._counts.last_problem = f"send to {to}: {e}"
        return BusError(f"bus {self.name}: send to motor {to} failed: {e}")

    def _special(self, frame: bytes, names: Iterable[str] | None) -> None:
        chosen = self._select(names)
        for m in chosen:
            self._send(m.spec.can_id, frame)

    def _select(self, names: Iterable[str] | None) -> list[AKMotor]:
        if names is None:
            return list(self.motors)
        wanted = set(names)
        unknown = wanted - {m.spec.name for m in self.motors}
        if unknown:
            raise ValueError(f"bus {self.name}: unknown motor(s) {sorted(unknown)}")
        return [m for m in self.motors if m.spec.name in wanted]

    def enable(self, names: Iterable[str] | None = None) -> None:
        """Send the enable frame to every motor (or those named); raises BusError if a send fails."""
        self._special(P.ENABLE, names)

    def disable(self, names: Iterable[str] | None = None) -> None:
        """Send the disable frame to every motor (or those named); raises BusError if a send fails."""
        self._special(P.DISABLE, names)

    def zero(self, names: Iterable[str] | None = None) -> None:
        """Send the set-zero frame (the present position becomes 0); raises BusError if a send fails."""
        self._special(P.ZERO, names)

    def send_commands(self, p: npt.ArrayLike, v: npt.ArrayLike, kp: npt.ArrayLike, kd: npt.ArrayLike,
                      t: npt.ArrayLike) -> float:
        """Encode and send one MIT command per motor (arrays in motor order); returns the send time (monotonic).

        Values are clamped to each motor's protocol ranges. Raises BusError if a send fails, ValueError on NaN.
        """
        n = len(self.motors)
        cols = [self._floats(a, n) for a in (p, v, kp, kd, t)]
        frames = self._packer.pack(*cols)
        sent = time.monotonic()
        burst = getattr(self.bus, "send_burst", None)  # an slcan adapter: every frame in one write
        if burst is None:
            for can_id, data in zip(self._ids, frames):
                self._send(can_id, data)
            return sent
        msgs = [can.Message(arbitration_id=i, data=bytes(d), is_extended_id=False) for i, d in zip(self._ids, frames)]
        try:
            burst(msgs, timeout=self.send_timeout_s)
        except (can.CanError, OSError) as e:
            raise self._send_failed(f"ids {list(self._ids)}", e) from e
        return sent

    def _floats(self, a: npt.ArrayLike, n: int) -> list[float]:
        """One command field as ``n`` floats (a scalar broadcasts); ValueError naming the bus otherwise."""
        if isinstance(a, np.ndarray) and a.shape == (n,):
            return a.astype(float, copy=False).tolist()
        if type(a) is list and len(a) == n and all(type(x) is float for x in a):
            return a  # the loop's path: one tolist per field for both buses
        x = np.asarray(a, dtype=float)
        if x.ndim == 0:
            return [float(x)] * n
        if x.shape != (n,):
            raise ValueError(f"bus {self.name}: expected {n} commands, got {x.shape[0] if x.ndim == 1 else x.shape}")
        return x.tolist()

    # ------------------------------------------------------------------------------------------- feedback
    def states(self) -> tuple[MotorState, ...]:
        """A consistent snapshot of every motor's latest state, in motor order."""
        with self._lock:
            return tuple(m.state for m in self.motors)

    def stats(self) -> BusStats:
        """A snapshot of the bus counters."""
        with self._lock:
            return BusStats(**self._counts.values, last_problem=self._counts.last_problem)

    def wait_replies(self, since: float, timeout: float) -> bool:
        """Block until every motor has replied after ``since`` (monotonic s), or ``timeout`` s; True if all did."""
        deadline = time.monotonic() + timeout
        with self._replied:
            while True:
                if all(m.state.stamp >= since for m in self.motors):
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._replied.wait(left)

    def poll_replies(self, since: float, timeout: float) -> bool:
        """Without the reader thread, on the caller's thread (the composed loop's ``read``): route every frame
        that arrives until every motor has replied after ``since`` (monotonic s) or ``timeout`` s passed; True if
        all did. ``timeout`` 0 takes what is waiting and returns. A failing receive is counted and ends the wait
        (the safety core's staleness check acts on motors that stay silent)."""
        deadline = time.monotonic() + timeout
        motors = self.motors
        while not all(m.state.stamp >= since for m in motors):
            msg = self._recv_counted(deadline - time.monotonic())
            if msg is None:
                return all(m.state.stamp >= since for m in motors)
            self.handle(msg)
        return True

    def drain(self) -> int:
        """Without the reader thread: route every frame already waiting (replies to the last commands, anything
        else counted as the reader counts it); how many."""
        n = 0
        while (msg := self._recv_counted(0.0)) is not None:
            self.handle(msg)
            n += 1
        return n

    def _recv_counted(self, timeout: float) -> can.Message | None:
        """One frame within ``timeout`` s (0: only one already waiting); None on none, or on a failing receive,
        counted."""
        try:
            return self.bus.recv(timeout=max(timeout, 0.0))
        except (can.CanError, OSError, ValueError) as e:
            self._count("recv_errors", f"recv: {e}")
            return None

    def cycle(self, p: npt.ArrayLike, v: npt.ArrayLike, kp: npt.ArrayLike, kd: npt.ArrayLike, t: npt.ArrayLike,
              timeout: float = 0.005) -> tuple[tuple[MotorState, ...], bool]:
        """One command/reply cycle: send to every motor, wait for every reply; (states, all replied)."""
        sent = self.send_commands(p, v, kp, kd, t)
        ok = self.wait_replies(sent, timeout)
        return self.states(), ok

    # ------------------------------------------------------------------------------------------- reader
    def _count(self, key: str, problem: str = "") -> None:
        with self._lock:
            self._counts.values[key] += 1
            if problem:
                self._counts.last_problem = problem

    def _read_loop(self) -> None:
        self.realtime = set_realtime(self.realtime_priority)
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=self._poll_s)
            except (can.CanError, OSError, ValueError) as e:
                self._count("recv_errors", f"recv: {e}")
                time.sleep(self._poll_s)  # a failing interface must not spin the CPU
                continue
            except Exception as e:  # noqa: BLE001 - a reader that dies silently stops all feedback
                self._count("internal_errors", f"recv: {type(e).__name__}: {e}")
                time.sleep(self._poll_s)
                continue
            if msg is None:
                continue
            try:
                self.handle(msg)
            except Exception as e:  # noqa: BLE001 - see above
                self._count("internal_errors", f"handle: {type(e).__name__}: {e}")

    def handle(self, msg: can.Message) -> None:
        """Route one received frame (the reader calls this; public so tests and the twin can feed frames)."""
        now = time.monotonic()
        if msg.is_error_frame:
            with self._lock:
                self._counts.values["rx_frames"] += 1
                self._counts.values["error_frames"] += 1
                if msg.arbitration_id & CAN_ERR_BUSOFF:
                    self._counts.values["bus_off"] += 1
                    self._counts.last_problem = "bus-off"
            return
        if msg.is_extended_id:  # another device's 29-bit frame whose first byte may equal a motor id
            with self._lock:
                self._counts.values["rx_frames"] += 1
                self._counts.values["extended_ids"] += 1
                self._counts.last_problem = f"29-bit frame id 0x{msg.arbitration_id:x} (MIT replies are 11-bit)"
            return
        data = bytes(msg.data)
        if msg.is_remote_frame or len(data) not in P.REPLY_LENGTHS:
            with self._lock:
                self._counts.values["rx_frames"] += 1
                self._counts.values["malformed"] += 1
                self._counts.last_problem = f"malformed frame id 0x{msg.arbitration_id:x} len {len(data)}"
            return
        if (self.ignore_commands and len(data) == 8 and msg.arbitration_id in self._by_id
                and data[0] != msg.arbitration_id):
            with self._lock:
                self._counts.values["rx_frames"] += 1
                self._counts.values["foreign_commands"] += 1
                self._counts.last_problem = f"a command to motor id {msg.arbitration_id} from another host"
            return
        motor = self._by_id.get(data[0])
        if motor is None:
            with self._lock:
                self._counts.values["rx_frames"] += 1
                self._counts.values["unknown_ids"] += 1
                self._counts.last_problem = f"reply from unknown motor id {data[0]}"
            return
        r = P.decode_reply(data, motor.spec.ranges)
        with self._replied:
            old = motor.state
            motor.state = MotorState(r.position, r.velocity, r.torque,
                                     r.temperature if r.temperature is not None else old.temperature,
                                     r.error if r.error is not None else old.error, now, old.replies + 1)
            self._counts.values["rx_frames"] += 1
            self._counts.values["replies"] += 1
            self._replied.notify_all()

