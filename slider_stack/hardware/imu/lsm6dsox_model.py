"""A register-level LSM6DSOX on a fake I2C bus: the peer the Pico firmware is tested against on the host.

What it models: the registers the firmware touches (WHO_AM_I, CTRL1_XL/CTRL2_G rate and full scale, CTRL3_C
software reset, CTRL10_C timestamp enable, FIFO_CTRL3/4 batching and mode, STATUS_REG data-ready flags, the
output registers, TIMESTAMP0-3, FIFO_STATUS1/2 level and overrun, FIFO_DATA_OUT tag + 6 bytes), int16
quantisation at the configured sensitivity, a FIFO of tagged words (timestamp, gyro, accelerometer per event,
oldest overwritten when full in continuous mode), and the bus time of each transfer on the shared clock.
What it does not: the chip's analogue chain and its low-pass (samples are the motion's value at the event time),
interrupts, compression, the embedded functions. Register addresses and codes are the firmware's (its
lsm6dsox.py, from the datasheet); the model is written from the same table, so a wrong address in the driver
shows up as a sensor that never produces data here.

The motion is a profile with known truth (``SwayMotion``): still for a while (for the gyro bias), then a rotation
about a fixed axis, so the truth quaternion, body rate and specific force are closed-form.
"""

from __future__ import annotations

import errno
import math
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from slider_stack.hardware.imu.filter import quat_conj, quat_rotate

ADDRESSES = (0x6A, 0x6B)  # SA0/SDO low, high
WHO_AM_I_VALUE = 0x6C
ODR_HZ = {0b0101: 208.0}  # the one rate modelled; any other nonzero code is refused loudly (ValueError)
ACC_MG_PER_LSB = {0b00: 0.061, 0b10: 0.122, 0b11: 0.244, 0b01: 0.488}
GYRO_MDPS_PER_LSB = {0b00: 8.75, 0b01: 17.5, 0b10: 35.0, 0b11: 70.0}
TICK_S = 25e-6
G = 9.80665
_REG_DEFAULTS = {0x12: 0x04}  # CTRL3_C: IF_INC set at power-on
_TAG_GYRO, _TAG_ACC, _TAG_TS = 0x01, 0x02, 0x04


@dataclass(frozen=True)
class SwayMotion:
    """Still for ``still_s``, then angle(t) = amp (1 - cos(2 pi f (t - still_s))) / 2 about ``axis`` (in both frames)."""

    still_s: float = 1.5
    axis: tuple[float, float, float] = (0.6, -0.8, 0.0)
    amp_rad: float = 0.5
    freq_hz: float = 0.5
    gyro_bias: tuple[float, float, float] = (0.01, -0.02, 0.005)  # rad/s, added to every gyro sample
    gyro_noise: float = 0.0  # rad/s per sample (std)
    acc_noise: float = 0.0  # m/s^2 per sample (std)
    seed: int = 0

    def truth(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At time t s: orientation of the IMU in the world (4,), body rate rad/s (3,), specific force m/s^2 (3,)."""
        n = np.asarray(self.axis, dtype=float)
        n = n / np.linalg.norm(n)
        s = max(0.0, t - self.still_s)
        w = 2 * math.pi * self.freq_hz
        angle = self.amp_rad * (1 - math.cos(w * s)) / 2
        rate = self.amp_rad * w * math.sin(w * s) / 2 if t > self.still_s else 0.0
        q = np.concatenate(([math.cos(angle / 2)], n * math.sin(angle / 2)))
        f = quat_rotate(quat_conj(q), [0.0, 0.0, G])  # at rest in a rotating frame: gravity's reaction only
        return q, n * rate, f


class Lsm6dsoxModel:
    """The chip behind an I2C API (MicroPython's machine.I2C calls); ``now`` gives the model time in seconds."""

    def __init__(
        self,
        motion: SwayMotion,
        now: Callable[[], float],
        address: int = 0x6A,
        fifo_words: int = 1020,  # a parameter, not the chip's figure: 340 events of three words
        bus_hz: float = 400e3,
        advance: Callable[[float], None] | None = None,
        keep_truth: int = 100_000,
    ) -> None:
        if address not in ADDRESSES:
            raise ValueError(f"address must be 0x6A or 0x6B (SDO/SA0 low or high); got {address:#x}")
        self.motion = motion
        self.address = address
        self.fifo_words = fifo_words
        self.bus_hz = bus_hz
        self._now = now
        self._advance = advance  # the bus time of each transfer, given to the shared clock
        self._rng = np.random.default_rng(motion.seed)
        self.t_start = now()  # the motion's time zero
        self.answering = True  # False: every transfer fails (unplugged, or the bus stuck)
        self.events = 0  # data-ready events since the model was made
        # the newest keep_truth events: (event, t, true orientation, gyro and acc as sensed before quantisation)
        self.truth_log: deque[tuple[int, float, np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=keep_truth)
        self.fifo_overwritten = 0
        self.transfers = 0
        self._power_on()

    # -- faults ------------------------------------------------------------------------------------------------
    def power_cycle(self) -> None:
        """Brown-out: the chip answers again with power-on registers (no rate set: it produces nothing)."""
        self._power_on()

    def _power_on(self) -> None:
        self.regs = bytearray(128)
        for k, v in _REG_DEFAULTS.items():
            self.regs[k] = v
        self.fifo: deque[bytes] = deque()
        self.events_since_reset = 0  # since power-on or SW_RESET: what the firmware's sequence number must count
        self._ovr = False
        self._t0: float | None = None  # when both rates were set: the event clock starts here
        self._k = 0  # events produced since _t0
        self._ts0 = 0.0
        self._last_raw = (bytes(6), bytes(6))

    # -- I2C (machine.I2C's memory calls) ----------------------------------------------------------------------
    def writeto_mem(self, addr: int, memaddr: int, buf: bytes) -> None:
        """Write registers memaddr.. from buf."""
        self._transfer(addr, len(buf))
        for i, b in enumerate(bytes(buf)):
            self._write(memaddr + i, b)

    def readfrom_mem_into(self, addr: int, memaddr: int, buf: bytearray) -> None:
        """Read len(buf) bytes from memaddr.. into buf."""
        self._transfer(addr, len(buf))
        buf[:] = self._read(memaddr, len(buf))

    def readfrom_mem(self, addr: int, memaddr: int, nbytes: int) -> bytes:
        """Read nbytes from memaddr.."""
        self._transfer(addr, nbytes)
        return self._read(memaddr, nbytes)

    def _transfer(self, addr: int, nbytes: int) -> None:
        if self._advance is not None:  # start, address+W, register, restart, address+R, data, stop: 9 bits a byte
            self._advance((nbytes + 3) * 9 / self.bus_hz)
        if not self.answering or addr != self.address:
            raise OSError(errno.EIO, "I2C NACK")  # what MicroPython's rp2 I2C raises when nobody acknowledges
        self.transfers += 1
        self._update()

    # -- registers ---------------------------------------------------------------------------------------------
    def _write(self, reg: int, value: int) -> None:
        if reg == 0x12 and value & 0x01:  # SW_RESET: defaults back; the bit clears itself
            self._power_on()
            return
        if reg in (0x10, 0x11):
            code = value >> 4
            if code and code not in ODR_HZ:
                raise ValueError(f"the model runs 208 Hz only (ODR code 0b0101); register {reg:#04x} got {code:#06b}")
        self.regs[reg] = value
        if reg in (0x10, 0x11) and self._t0 is None and self.regs[0x10] >> 4 and self.regs[0x11] >> 4:
            self._t0 = self._now()
            self._k = 0
        if reg in (0x10, 0x11) and not (self.regs[0x10] >> 4 and self.regs[0x11] >> 4):
            self._t0 = None  # power-down
        if reg == 0x19 and value & 0x20:
            self._ts0 = self._now()

    def _read(self, reg: int, n: int) -> bytes:
        if reg == 0x78:  # FIFO_DATA_OUT: each 7 bytes read pop one word (tag + 6 data)
            out = bytearray()
            while len(out) < n:
                out += self.fifo.popleft() if self.fifo else bytes(7)
            return bytes(out[:n])
        out = bytearray()
        for i in range(n):
            r = reg + i if self.regs[0x12] & 0x04 else reg  # IF_INC
            out.append(self._reg(r))
        if 0x22 <= reg <= 0x27:
            self.regs[0x1E] &= ~0x02
        if 0x28 <= reg + n - 1 and reg <= 0x2D:
            self.regs[0x1E] &= ~0x01
        if reg <= 0x3B < reg + n:
            self._ovr = False
        return bytes(out)

    def _reg(self, r: int) -> int:
        if r == 0x0F:
            return WHO_AM_I_VALUE
        if 0x22 <= r <= 0x27:
            return self._last_raw[0][r - 0x22]
        if 0x28 <= r <= 0x2D:
            return self._last_raw[1][r - 0x28]
        if r == 0x3A:
            return len(self.fifo) & 0xFF
        if r == 0x3B:
            return (0x40 if self._ovr else 0) | ((len(self.fifo) >> 8) & 0x03)
        if 0x40 <= r <= 0x43:
            return (self._ticks(self._now()) >> (8 * (r - 0x40))) & 0xFF
        return self.regs[r]

    def _ticks(self, t: float) -> int:
        if not self.regs[0x19] & 0x20:
            return 0
        return int((t - self._ts0) / TICK_S) & 0xFFFFFFFF

    # -- sampling ----------------------------------------------------------------------------------------------
    def _update(self) -> None:
        if self._t0 is None:
            return
        odr = ODR_HZ[self.regs[0x10] >> 4]
        due = int((self._now() - self._t0) * odr)
        while self._k < due:
            self._k += 1
            self._event(self._t0 + self._k / odr)

    def _event(self, t: float) -> None:
        self.events += 1
        self.events_since_reset += 1
        q, rate, force = self.motion.truth(t - self.t_start)
        m = self.motion
        gyro = rate + np.asarray(m.gyro_bias) + (self._rng.normal(0, m.gyro_noise, 3) if m.gyro_noise else 0.0)
        acc = force + (self._rng.normal(0, m.acc_noise, 3) if m.acc_noise else 0.0)
        g_lsb = GYRO_MDPS_PER_LSB[(self.regs[0x11] >> 2) & 0x03] * 1e-3 * math.pi / 180
        a_lsb = ACC_MG_PER_LSB[(self.regs[0x10] >> 2) & 0x03] * 1e-3 * G
        raw_g = np.clip(np.round(gyro / g_lsb), -32768, 32767).astype("<i2").tobytes()
        raw_a = np.clip(np.round(acc / a_lsb), -32768, 32767).astype("<i2").tobytes()
        self._last_raw = (raw_g, raw_a)
        self.regs[0x1E] |= 0x03  # GDA | XLDA
        self.truth_log.append((self.events, t - self.t_start, q, gyro, acc))
        bdr = self.regs[0x09]
        if self.regs[0x0A] & 0x07 == 0b110 and bdr & 0x0F and bdr >> 4:  # continuous mode, both batched
            if (self.regs[0x0A] >> 6) and self.regs[0x19] & 0x20:
                self._push(bytes([_TAG_TS << 3]) + self._ticks(t).to_bytes(4, "little") + bytes(2))
            self._push(bytes([_TAG_GYRO << 3]) + raw_g)
            self._push(bytes([_TAG_ACC << 3]) + raw_a)

    def _push(self, word: bytes) -> None:
        if len(self.fifo) >= self.fifo_words:  # full: the oldest event's words go (all of them, so pairs stay whole)
            self.fifo.popleft()
            while self.fifo and self.fifo[0][0] >> 3 != _TAG_TS and word[0] >> 3 == _TAG_TS:
                self.fifo.popleft()
            self.fifo_overwritten += 1
            self._ovr = True
        self.fifo.append(word)
