"""The composed loop in lockstep: emulated AK motors (the real MIT codec) and a Pico line stream on an injected clock.

``LockstepIO`` stands where ``ManagersIO`` stands in ``ControlLoop``: every command frame goes to the emulated
motors of ``hardware.can.emulator`` at the injected time, their replies come back through ``protocol``'s decoder,
stamped when the reader would have seen them (``reply_delay_s`` later; waiting for them moves the clock on).
``LockstepImu`` feeds the Pico's lines (``imu.protocol.encode_line``) through the real ``LineDecoder``, with the
drills' faults: unplugged (no bytes), serial garbage (noise between lines). The fault drills run the whole
component, ``ControlLoop.tick`` included, this way in the default tests; no wall clock anywhere.
"""

from __future__ import annotations

import math
from typing import Any

import can
import numpy as np

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can import safety as S
from slider_stack.hardware.can.emulator import Faults, MotorBank
from slider_stack.hardware.can.errors import StaleFeedback
from slider_stack.hardware.imu.protocol import LineDecoder, encode_line


class FakeClock:
    """A monotonic clock that moves only when told (s)."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class LockstepIO:
    """The robot's two buses of emulated motors on an injected clock (the ``ManagersIO`` interface)."""

    def __init__(self, desc: Any, clock: FakeClock, reply_delay_s: float = 0.0008,
                 banks: dict[str, MotorBank] | None = None) -> None:
        """``banks``: the motors' banks by bus (default: emulated motors of the description; the twin's plant
        passes its own, whose motors move its physics)."""
        self.clock = clock
        self.reply_delay_s = reply_delay_s
        buses = list(dict.fromkeys(m.bus for m in desc.motors))
        self.banks = banks if banks is not None else {b: MotorBank.from_description(desc, b) for b in buses}
        self.names = tuple(desc.motor_names)
        self.bus_of = {m.name: m.bus for m in desc.motors}
        self.motors = [self.banks[m.bus].motor(m.name) for m in desc.motors]
        n = len(self.motors)
        self.pos, self.vel, self.tau = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
        self.stamp, self.err = np.full(n, -np.inf), np.zeros(n, np.int64)
        self.frames = 0
        self.disables = 0

    def _send(self, i: int, data: bytes) -> None:
        now = self.clock()
        mot = self.motors[i]
        msg = can.Message(arbitration_id=mot.can_id, data=data, is_extended_id=False)
        self.frames += 1
        for due, reply in self.banks[self.bus_of[mot.name]].handle(msg, now):
            r = P.decode_reply(bytes(reply.data), mot.ranges)
            self.pos[i], self.vel[i], self.tau[i] = r.position, r.velocity, r.torque
            self.err[i] = r.error or 0
            self.stamp[i] = due + self.reply_delay_s

    def start(self, timeout_s: float) -> None:
        since = self.clock()
        for i in range(len(self.motors)):
            self._send(i, P.ENABLE)
        self.clock.advance(self.reply_delay_s)
        late = [self.names[i] for i in range(len(self.motors)) if not self.stamp[i] >= since]
        if late:
            self.disable_all()
            raise StaleFeedback(late[0], timeout_s)

    def read(self, fb: S.Feedback, tau: np.ndarray) -> None:
        fb.position[:], fb.velocity[:], fb.stamp[:], fb.error[:] = self.pos, self.vel, self.stamp, self.err
        tau[:] = self.tau

    def write(self, out: S.Output) -> float:
        sent = self.clock()
        for i, mot in enumerate(self.motors):
            cmd = P.Command(float(out.p[i]), float(out.v[i]), float(out.kp[i]), float(out.kd[i]), float(out.t[i]))
            self._send(i, P.encode_command(cmd, mot.ranges))
        return sent

    def wait_replies(self, since: float, timeout_s: float) -> bool:
        self.clock.advance(min(self.reply_delay_s, timeout_s))
        return bool(np.all(self.stamp >= since))

    def drain(self) -> None:
        pass  # every reply is routed when it is made

    def disable_all(self) -> None:
        self.disables += 1
        for i in range(len(self.motors)):
            self._send(i, P.DISABLE)

    def close(self) -> None:
        pass

    # drills
    def silence(self, key: str, on: bool = True) -> None:
        """A motor (by name) or a whole bus (by bus name) stops replying (or answers again)."""
        names = [n for n in self.names if key in (n, self.bus_of[n])]
        if not names:
            raise ValueError(f"no motor or bus {key!r}")
        for n in names:
            self.banks[self.bus_of[n]].set_faults(n, Faults(silent=on))

    @property
    def enabled(self) -> list[bool]:
        """Each emulated motor's own state: enabled (its PD law acting) or not."""
        return [m.enabled for m in self.motors]


class LockstepImu:
    """The Pico's lines at its rate through the real decoder; level and still unless told otherwise."""

    def __init__(self, clock: FakeClock, rate_hz: float = 208.0) -> None:
        self.clock = clock
        self.dt = 1.0 / rate_hz
        self.decoder = LineDecoder(synced=True)
        self.next_t = clock()
        self.latest: Any = None
        self.unplugged = False
        self.garbage = False
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.gyro = np.zeros(3)
        self.acc = np.array([0.0, 0.0, 9.81])

    def __call__(self) -> Any:
        """The latest good sample at the clock's time (feeds the lines due since the last call)."""
        now = self.clock()
        while self.next_t <= now:
            if not self.unplugged:
                data = encode_line(self.quat, self.gyro, self.acc)
                if self.garbage:
                    data = b"\x00\xff#garbage,1,2\n" + data[: len(data) // 2] + b"\x07\n" + data
                for s in self.decoder.feed(data, self.next_t):
                    self.latest = s
            self.next_t += self.dt
        return self.latest


def first_time(times: list[float], values: list[Any], cond: Any) -> float:
    """The first time at which ``cond(value)`` holds (inf if never)."""
    return next((t for t, v in zip(times, values) if cond(v)), math.inf)
