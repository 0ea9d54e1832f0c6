"""Bring-up's shells onto a robot: CAN frames out, CAN frames and IMU samples in, and a clock.

- ``CanIO``: the real buses (socketcan, slcan; the twin's slcan ptys too) through python-can, the Pico through
  ``SerialImuReader``, the wall clock.
- ``LockstepIO``: the twin's plant in this process, its emulated motors answering the same frames at once and
  its physics stepped by ``wait``: an injected clock, no wall time (tests, rehearsals).

Both carry only what a real robot offers: the frames the motors send and the IMU's samples.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import can

from slider_stack.hardware.can.manager import send_timeout_for
from slider_stack.hardware.imu.protocol import ImuSample, Reject, parse_line


class FrameIO(Protocol):
    """What bring-up needs of a robot."""

    buses: tuple[str, ...]

    def send(self, bus: str, can_id: int, data: bytes) -> None:
        """Put one standard frame on a bus (raises can.CanError/OSError if the bus refuses it)."""

    def receive(self) -> list[tuple[str, bytes, float]]:
        """The frames received since the last call: (bus, data, time)."""

    def wait(self, dt: float) -> None:
        """Let ``dt`` seconds pass (the next tick)."""

    def now(self) -> float:
        """The clock (s)."""

    def imu(self) -> ImuSample | None:
        """The latest IMU sample (None before the first)."""

    def close(self) -> None:
        """Release the buses and the serial port."""


class CanIO:
    """Real buses (``{"can0": can.BusABC, ...}``, owned: closed by ``close``) and an optional IMU reader."""

    def __init__(self, buses: Mapping[str, can.BusABC], imu_reader: Any = None) -> None:
        self._buses = dict(buses)
        self.buses = tuple(self._buses)
        self._timeouts = {n: send_timeout_for(b) for n, b in self._buses.items()}
        self._imu = imu_reader
        self._next = time.monotonic()

    def send(self, bus: str, can_id: int, data: bytes) -> None:
        self._buses[bus].send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False),
                              timeout=self._timeouts[bus])

    def receive(self) -> list[tuple[str, bytes, float]]:
        out = []
        for name, b in self._buses.items():
            while True:
                msg = b.recv(timeout=0.0)
                if msg is None:
                    break
                if not (msg.is_error_frame or msg.is_remote_frame):
                    out.append((name, bytes(msg.data), time.monotonic()))
        return out

    def wait(self, dt: float) -> None:
        # a fixed schedule, not sleep(dt) after the work: the tick rate holds under load, a late tick does not burst
        self._next = max(self._next + dt, time.monotonic())
        time.sleep(max(0.0, self._next - time.monotonic()))

    def now(self) -> float:
        return time.monotonic()

    def imu(self) -> ImuSample | None:
        return None if self._imu is None else self._imu.latest

    def close(self) -> None:
        if self._imu is not None:
            self._imu.stop()
        for b in self._buses.values():
            b.shutdown()


class LockstepIO:
    """The twin's plant stepped by the clock bring-up advances (``wait``); ``on_step(plant)`` runs after every
    physics step (a test's monitor of the truth: bring-up itself never sees it)."""

    def __init__(self, plant: Any, on_step: Callable[[Any], None] | None = None) -> None:
        self.plant = plant
        self.buses = tuple(plant.banks)
        self._pending: list[tuple[str, bytes, float]] = []
        self._imu: ImuSample | None = None
        self.on_step = on_step

    def send(self, bus: str, can_id: int, data: bytes) -> None:
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
        for _, reply in self.plant.banks[bus].handle(msg, self.plant.t):
            self._pending.append((bus, bytes(reply.data), self.plant.t))

    def receive(self) -> list[tuple[str, bytes, float]]:
        out, self._pending = self._pending, []
        return out

    def wait(self, dt: float) -> None:
        for _ in range(max(1, round(dt / self.plant.dt))):
            line = self.plant.step(self.plant.t)
            if line is not None:
                s = parse_line(line.rstrip(b"\n"))
                if not isinstance(s, Reject):
                    self._imu = ImuSample(s.quat, s.gyro, s.acc, self.plant.t)
            if self.on_step is not None:
                self.on_step(self.plant)

    def now(self) -> float:
        return self.plant.t

    def imu(self) -> ImuSample | None:
        return self._imu

    def close(self) -> None:
        pass


def parse_bus_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``can0=socketcan:can0`` or ``can1=slcan:/dev/ttyACM0`` -> (bus name, can.Bus keyword arguments)."""
    name, sep, rest = spec.partition("=")
    iface, sep2, channel = rest.partition(":")
    if not (sep and sep2 and name and iface and channel):
        raise ValueError(f"--bus {spec!r}: expected NAME=INTERFACE:CHANNEL, e.g. can0=socketcan:can0 or "
                         "can1=slcan:/dev/ttyACM1")
    kw: dict[str, Any] = {"interface": iface, "channel": channel}
    if iface != "virtual":
        kw["bitrate"] = 1_000_000
    return name, kw

