"""An emulated AK motor: the motor model (no I/O), a bank of them, and two ways onto a bus.

- ``EmulatedMotor``: enable/disable/zero semantics, the MIT PD law on the last command, a firmware watchdog, a
  simple shaft model (inertia + viscous damping), replies quantised through the same codec. Its shaft can instead
  be driven from outside (``set_shaft``; the digital twin sets it from the simulator and reads ``torque()``).
- ``MotorBank``: motors by CAN id, with injectable faults (dropped or late replies, wrong-length frames, silence,
  a firmware error code); turns one received frame into the replies to send.
- ``EmulatorPeer``: a thread on any python-can bus (``virtual`` in tests, ``slcan`` on the twin's pty).
- ``EmulatedBus``: a python-can interface (``can.Bus(interface="ak_emulator", channel="can0")``) whose motors
  answer in-process: the real bus is swapped for emulated motors by configuration alone.
"""

from __future__ import annotations

import heapq
import math
import queue
import random
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Self

import can

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.manager import set_realtime
from slider_stack.hardware.can.models import Ranges, motor_ranges
from slider_stack.robot import description as D
from slider_stack.service import ServiceThread

MAX_SUBSTEP_S = 0.001


@dataclass(frozen=True)
class EmulatedMotorConfig:
    """Emulated motor: reply length (6/7/8), output inertia (kg m^2), damping (Nm s/rad), firmware watchdog (s,
    0 = off), arbitration id of its replies (the host's id), temperature (C)."""

    reply_length: int = 8
    inertia: float = 0.05
    damping: float = 0.05
    watchdog_s: float = 0.0
    reply_arbitration_id: int = 0
    temperature: float = 30.0

    def __post_init__(self) -> None:
        if self.reply_length not in P.REPLY_LENGTHS:
            raise ValueError(f"reply_length must be one of {P.REPLY_LENGTHS}, got {self.reply_length}")
        if not self.inertia > 0 or self.damping < 0 or self.watchdog_s < 0:
            raise ValueError("inertia must be > 0, damping and watchdog_s >= 0")


@dataclass(frozen=True)
class Faults:
    """Injectable faults: drop a fraction of replies, delay replies (s), send replies of the wrong length,
    stay silent, report a firmware error code; ``seed`` makes drops reproducible."""

    drop_rate: float = 0.0
    late_s: float = 0.0
    wrong_length: int | None = None
    silent: bool = False
    error_code: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.drop_rate <= 1.0:
            raise ValueError(f"Faults.drop_rate must be in [0, 1], got {self.drop_rate}")
        if self.late_s < 0:
            raise ValueError(f"Faults.late_s must be >= 0, got {self.late_s}")
        if self.wrong_length is not None and not 0 <= self.wrong_length <= 8:
            raise ValueError(f"Faults.wrong_length must be 0..8 bytes, got {self.wrong_length}")


NO_FAULTS = Faults()


class EmulatedMotor:
    """The motor model of one AK motor (thread-safe; no bus I/O). Positions are in the motor's zeroed frame."""

    def __init__(self, name: str, can_id: int, ranges: Ranges, config: EmulatedMotorConfig = EmulatedMotorConfig(),
                 position: float = 0.0) -> None:
        self.name = name
        self.can_id = can_id
        self.ranges = ranges
        self.config = config
        self._lock = threading.RLock()
        self._shaft = float(position)  # absolute shaft angle (rad); the reported position is shaft - zero_offset
        self._velocity = 0.0
        self._zero_offset = 0.0
        self._enabled = False
        self._command = P.Command()
        self._last_command_t = -math.inf
        self._t = time.monotonic()
        self.external = False
        # driven from outside (the twin), the reply reports the torque last applied to the shaft: a real AK's
        # reply carries its measured current, i.e. what it was doing, not the PD law of a command just received
        self._applied_torque: float | None = None
        self.watchdog_tripped = False
        self.error_code = 0
        self.frames_received = 0
        self.history: list[tuple[float, str]] = []  # (monotonic time, enable/disable/zero) for tests and drills

    # ---------------------------------------------------------------------------------------- the model
    @property
    def enabled(self) -> bool:
        """Whether the motor is enabled (its PD law drives the shaft)."""
        return self._enabled

    @property
    def last_command_t(self) -> float:
        """When (the emulator's clock, s) the last MIT command or enable frame was taken (-inf before any)."""
        return self._last_command_t

    @property
    def command(self) -> P.Command:
        """The last command received (decoded, i.e. quantised)."""
        return self._command

    def position(self) -> float:
        """Reported position (rad): shaft angle minus the zero offset."""
        with self._lock:
            return self._shaft - self._zero_offset

    def velocity(self) -> float:
        """Shaft velocity (rad/s)."""
        return self._velocity

    def set_shaft(self, position: float, velocity: float) -> None:
        """Drive the shaft from outside (reported-frame position rad, rad/s); stops the internal shaft model."""
        with self._lock:
            self.external = True
            self._shaft = float(position) + self._zero_offset
            self._velocity = float(velocity)

    def torque(self, now: float | None = None) -> float:
        """Motor torque (Nm) of the PD law at the present shaft state, clamped to the model's range; 0 if off."""
        with self._lock:
            self._check_watchdog(time.monotonic() if now is None else now)
            tau = self._torque_at(self._shaft - self._zero_offset, self._velocity)
            if self.external:
                self._applied_torque = tau
            return tau

    def _torque_at(self, p: float, v: float) -> float:
        if not self._enabled:
            return 0.0
        c = self._command
        tau = c.kp * (c.p - p) + c.kd * (c.v - v) + c.t
        return max(-self.ranges.t_max, min(self.ranges.t_max, tau))

    def _check_watchdog(self, now: float) -> None:
        wd = self.config.watchdog_s
        if self._enabled and wd > 0 and now - self._last_command_t > wd and self._command != P.Command():
            self._command = P.Command()  # the firmware's CAN timeout: zero torque, still enabled
            self.watchdog_tripped = True

    def step(self, now: float | None = None) -> None:
        """Advance the internal shaft model to ``now`` (monotonic s); a no-op while driven from outside."""
        now = time.monotonic() if now is None else now
        with self._lock:
            dt_total = now - self._t
            self._t = now
            if self.external or dt_total <= 0:
                return
            n = max(1, math.ceil(dt_total / MAX_SUBSTEP_S))
            dt = dt_total / n
            for _ in range(n):
                self._advance(dt)

    def _advance(self, dt: float) -> None:
        # backward Euler on J v' = kp (pd - p) + kd (vd - v) + t - b v: stable for any gain the protocol allows
        J, b = self.config.inertia, self.config.damping
        p = self._shaft - self._zero_offset
        v = self._velocity
        c = self._command if self._enabled else P.Command()
        v1 = (J * v / dt + c.kp * (c.p - p) + c.kd * c.v + c.t) / (J / dt + c.kp * dt + c.kd + b)
        tau = c.kp * (c.p - p - dt * v1) + c.kd * (c.v - v1) + c.t
        if abs(tau) > self.ranges.t_max:
            v1 = (J * v / dt + math.copysign(self.ranges.t_max, tau)) / (J / dt + b)
        self._velocity = v1
        self._shaft += dt * v1

    # ---------------------------------------------------------------------------------------- the protocol
    def receive(self, data: bytes, now: float | None = None) -> bytes | None:
        """Apply one frame addressed to this motor; the reply's data (None for a frame the motor ignores)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            self.step(now)
            self.frames_received += 1
            kind = P.special_kind(data)
            if kind == "enable":
                self._enabled = True
                self._command = P.Command(p=self._shaft - self._zero_offset)  # hold with zero gains
                self._last_command_t = now
                self.watchdog_tripped = False
            elif kind == "disable":
                self._enabled = False
            elif kind == "zero":
                self._zero_offset = self._shaft
            elif len(data) == 8:
                cmd = P.decode_command(data, self.ranges)
                if self._enabled:
                    self._command = cmd
                    self._last_command_t = now
                    self.watchdog_tripped = False
            else:
                return None  # a real motor drops frames it cannot parse
            if kind:
                self.history.append((now, kind))
            self._check_watchdog(now)
            p = self._shaft - self._zero_offset
            if self.external and self._applied_torque is not None:
                tau = self._applied_torque if self._enabled else 0.0
            else:
                tau = self._torque_at(p, self._velocity)
            reply = P.Reply(self.can_id, p, self._velocity, tau, self.config.temperature, self.error_code)
            return P.encode_reply(reply, self.ranges, self.config.reply_length)


class MotorBank:
    """Emulated motors by CAN id, with per-motor faults; turns received frames into (due time, reply) pairs."""

    def __init__(self, motors: Sequence[EmulatedMotor]) -> None:
        self.motors = {m.can_id: m for m in motors}
        if len(self.motors) != len(motors):
            raise ValueError("MotorBank: duplicate CAN ids")
        self._faults: dict[int, Faults] = {}
        self._rngs: dict[int, random.Random] = {}
        self.unaddressed = 0

    @classmethod
    def from_description(cls, desc: D.RobotDescription, bus_name: str, config: EmulatedMotorConfig | None = None,
                         firmware: str | None = None, positions: dict[str, float] | None = None) -> MotorBank:
        """The described motors of one bus, with their model inertia (armature) unless ``config`` is given."""
        motors = []
        for m in desc.motors:
            if m.bus != bus_name:
                continue
            cfg = config or EmulatedMotorConfig(inertia=max(m.model.armature, 1e-4))
            motors.append(EmulatedMotor(m.name, m.can_id, motor_ranges(m, firmware), cfg,
                                        (positions or {}).get(m.name, 0.0)))
        if not motors:
            raise ValueError(f"no motor on bus {bus_name!r}; buses: {sorted({m.bus for m in desc.motors})}")
        return cls(motors)

    @property
    def names(self) -> tuple[str, ...]:
        """Motor names in bank order (the description's order for ``from_description``)."""
        return tuple(m.name for m in self.motors.values())

    def set_shafts(self, positions: Sequence[float], velocities: Sequence[float]) -> None:
        """Drive every shaft from outside (rad, rad/s, bank order): the twin's per-tick input."""
        if len(positions) != len(self.motors) or len(velocities) != len(self.motors):
            raise ValueError(f"set_shafts: expected {len(self.motors)} positions and velocities")
        for m, p, v in zip(self.motors.values(), positions, velocities):
            m.set_shaft(p, v)

    def torques(self, now: float | None = None) -> list[float]:
        """Every motor's PD-law torque (Nm, bank order) at its present shaft state: the twin's per-tick output."""
        return [m.torque(now) for m in self.motors.values()]

    def motor(self, key: int | str) -> EmulatedMotor:
        """The motor with this CAN id or name."""
        for m in self.motors.values():
            if m.can_id == key or m.name == key:
                return m
        raise KeyError(f"no emulated motor {key!r}; have {[m.name for m in self.motors.values()]}")

    def set_faults(self, key: int | str, faults: Faults = NO_FAULTS) -> None:
        """Inject ``faults`` into one motor (``NO_FAULTS`` clears them)."""
        m = self.motor(key)
        self._faults[m.can_id] = faults
        self._rngs[m.can_id] = random.Random(faults.seed)

    def faults(self, key: int | str) -> Faults:
        """The faults of one motor."""
        return self._faults.get(self.motor(key).can_id, NO_FAULTS)

    def handle(self, msg: can.Message, now: float | None = None) -> list[tuple[float, can.Message]]:
        """The replies (due time, message) to one received frame; empty for frames no motor answers."""
        now = time.monotonic() if now is None else now
        if msg.is_error_frame or msg.is_remote_frame or msg.arbitration_id not in self.motors:
            self.unaddressed += 1
            return []
        m = self.motors[msg.arbitration_id]
        f = self._faults.get(m.can_id, NO_FAULTS)
        m.error_code = f.error_code
        data = m.receive(bytes(msg.data), now)
        if data is None or f.silent:
            return []
        if f.drop_rate and self._rngs[m.can_id].random() < f.drop_rate:
            return []
        if f.wrong_length is not None:
            data = (data + bytes(8))[: f.wrong_length]
        out = can.Message(arbitration_id=m.config.reply_arbitration_id, data=data, is_extended_id=False)
        return [(now + f.late_s, out)]

    def step(self, now: float | None = None) -> None:
        """Advance every internal shaft model to ``now``."""
        for m in self.motors.values():
            m.step(now)


class EmulatorPeer:
    """A thread that serves a MotorBank on a python-can bus (the motors' end of the wire); ``realtime_priority``
    gives it SCHED_FIFO priority where the OS allows."""

    def __init__(self, bus: can.BusABC, bank: MotorBank, poll_s: float = 0.05,
                 realtime_priority: int | None = None) -> None:
        self.realtime_priority = realtime_priority
        self.bus = bus
        self.bank = bank
        self._poll_s = poll_s
        self._pending: list[tuple[float, int, can.Message]] = []
        self._seq = 0
        self._stop = threading.Event()
        self._service = ServiceThread(self._loop, "ak-emulator", self._stop)
        self.errors = 0

    def start(self) -> Self:
        """Start serving (idempotent)."""
        self._service.start()
        return self

    def close(self) -> None:
        """Stop serving (the bus stays open)."""
        self._service.stop()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _loop(self) -> None:
        set_realtime(self.realtime_priority)
        while not self._stop.is_set():
            now = time.monotonic()
            while self._pending and self._pending[0][0] <= now:
                self._send(heapq.heappop(self._pending)[2])
            timeout = self._poll_s if not self._pending else max(0.0, min(self._poll_s, self._pending[0][0] - now))
            try:
                msg = self.bus.recv(timeout=timeout)
            except (can.CanError, OSError, ValueError):
                self.errors += 1
                time.sleep(self._poll_s)
                continue
            if msg is None:
                continue
            for due, reply in self.bank.handle(msg):
                if due <= time.monotonic():
                    self._send(reply)
                else:
                    self._seq += 1
                    heapq.heappush(self._pending, (due, self._seq, reply))

    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except (can.CanError, OSError):
            self.errors += 1


class EmulatedBus(can.BusABC):
    """python-can interface ``ak_emulator``: the described motors of bus ``channel`` answer in-process.

    ``can.Bus(interface="ak_emulator", channel="can0", robot=None, reply_length=8, firmware=None)``; the bank is
    ``bus.bank`` (faults, shaft state). Other keyword arguments python-can passes (bitrate, ...) are accepted.
    """

    def __init__(self, channel: Any = "can0", robot: str | None = None, reply_length: int = 8,
                 firmware: str | None = None, bank: MotorBank | None = None, **kwargs: Any) -> None:
        unknown = set(kwargs) - {"bitrate", "can_filters", "receive_own_messages", "fd", "data_bitrate"}
        if unknown:
            raise ValueError(f"ak_emulator: unknown option(s) {sorted(unknown)}")
        desc = D.load(robot) if robot else D.default()
        self.channel_info = f"ak_emulator {channel}"
        self.bank = bank or MotorBank.from_description(desc, str(channel),
                                                       EmulatedMotorConfig(reply_length=int(reply_length)), firmware)
        self._rx: queue.PriorityQueue[tuple[float, int, can.Message]] = queue.PriorityQueue()
        self._seq = 0
        self._seq_lock = threading.Lock()
        super().__init__(channel=channel, can_filters=kwargs.get("can_filters"))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver a frame to the emulated motors; their replies become receivable."""
        for due, reply in self.bank.handle(msg):
            with self._seq_lock:
                self._seq += 1
                seq = self._seq
            reply.timestamp = time.time()
            self._rx.put((due, seq, reply))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                left = None if deadline is None else max(0.0, deadline - time.monotonic())
                due, seq, msg = self._rx.get(timeout=left) if left != 0.0 else self._rx.get_nowait()
            except queue.Empty:
                return None, False
            wait = due - time.monotonic()
            if wait > 0:
                if deadline is not None and time.monotonic() + wait > deadline:
                    self._rx.put((due, seq, msg))  # not due before the caller's timeout
                    time.sleep(max(0.0, deadline - time.monotonic()))
                    return None, False
                time.sleep(wait)
            return msg, False

    def shutdown(self) -> None:
        """Close the interface."""
        super().shutdown()


def peers_for(desc: D.RobotDescription, buses: dict[str, can.BusABC], **kwargs: Any) -> dict[str, EmulatorPeer]:
    """One started EmulatorPeer per bus name (with ``MotorBank.from_description(desc, name, **kwargs)``)."""
    return {name: EmulatorPeer(bus, MotorBank.from_description(desc, name, **kwargs)).start()
            for name, bus in buses.items()}

