"""The Pico firmware (firmware/pico_imu) on the host: what gets flashed, and the firmware run under CPython.

``image()`` lists the files `slider imu flash` copies onto the board: every module of firmware/pico_imu plus
cfstep.py, the filter step the host itself runs (one source). ``FirmwarePico`` runs that same firmware code under
CPython against the register-level LSM6DSOX model, with MicroPython's time API over the model's clock
(``ModelClock``) and its USB serial as a pseudo-terminal (``PtyUsb``), which the project's serial reader opens as
if it were the board. The clock starts a few seconds before MicroPython's ticks wrap, so every interval the
firmware measures crosses the wrap once.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Callable, Protocol

from slider_stack.hardware.imu import cfstep
from slider_stack.hardware.imu.emulator import PtyPico
from slider_stack.hardware.imu.lsm6dsox_model import Lsm6dsoxModel, SwayMotion

FIRMWARE_DIR = Path(__file__).resolve().parents[3] / "firmware" / "pico_imu"
SHARED = {"cfstep.py": Path(cfstep.__file__)}  # board name -> host source
MODULES = ("lsm6dsox", "imu_app")  # loaded under CPython (main.py needs the board's machine module)
TICKS_PERIOD = 1 << 30  # MicroPython's ticks_ms/ticks_us wrap here on the RP2040


def image(src: Path = FIRMWARE_DIR) -> dict[str, Path]:
    """Board file name -> host path of every file that goes onto the Pico (main.py runs at power-up)."""
    if not (src / "main.py").is_file():
        raise FileNotFoundError(
            f"no firmware at {src} (expected main.py there): run from a checkout of slider-stack, or pass --src"
        )
    files = {p.name: p for p in sorted(src.glob("*.py")) if p.name != "main.py"}
    files.update(SHARED)
    files["main.py"] = src / "main.py"  # last: a board reset half-way never boots into a main without its modules
    return files


def load(src: Path = FIRMWARE_DIR) -> dict[str, ModuleType]:
    """Import the firmware modules under CPython (cfstep resolves to the host's own module): name -> module."""
    image(src)
    sys.modules.setdefault("cfstep", cfstep)
    mods: dict[str, ModuleType] = {}
    for name in MODULES:
        spec = importlib.util.spec_from_file_location(f"pico_imu_{name}", src / f"{name}.py")
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # the firmware imports its siblings by their board names
        spec.loader.exec_module(mod)
        mods[name] = mod
    return mods


class ModelClock:
    """MicroPython's time API (ticks_ms, ticks_us, ticks_diff, sleep_ms) over model time; optionally wall-paced.

    Model time starts at 0 s; both tick counters start 3 s before MicroPython's wrap (2**30), so the firmware's
    interval arithmetic is exercised across it in every run longer than 3 s.
    """

    WRAP_IN_S = 3.0
    MAX_LAG_S = 0.2  # realtime: a model further behind the wall than this is let off the debt (see sleep_ms)

    def __init__(self, realtime: bool = False, wall: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self._t = 0.0
        self._realtime = realtime
        self._wall = wall
        self._sleep = sleep
        self._wall0 = wall()
        self._us0 = TICKS_PERIOD - int(self.WRAP_IN_S * 1e6)
        self._ms0 = TICKS_PERIOD - int(self.WRAP_IN_S * 1e3)

    def seconds(self) -> float:
        """Model time, s (never wraps)."""
        return self._t

    def advance(self, seconds: float) -> None:
        """Time passes (a bus transfer, a sleep)."""
        self._t += seconds

    def ticks_us(self) -> int:
        return (int(self._t * 1e6) + self._us0) % TICKS_PERIOD

    def ticks_ms(self) -> int:
        return (int(self._t * 1e3) + self._ms0) % TICKS_PERIOD

    @staticmethod
    def ticks_diff(a: int, b: int) -> int:
        half = TICKS_PERIOD // 2
        return ((a - b + half) % TICKS_PERIOD) - half

    def sleep_ms(self, ms: int) -> None:
        self._t += ms / 1e3
        if self._realtime:  # keep model time at or behind the wall clock: 208 Hz in real time
            ahead = self._t - (self._wall() - self._wall0)
            if ahead > 0:
                self._sleep(ahead)
            elif ahead < -self.MAX_LAG_S:  # the machine or the reader fell behind: the model waits, it does not race
                self._wall0 = self._wall() - self._t


class TextOut(Protocol):
    def write(self, text: str) -> object: ...


class CaptureOut:
    """The firmware's output collected in memory (bytes)."""

    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, text: str) -> int:
        self.data += text.encode("ascii")
        return len(text)


class PtyUsb:
    """The Pico's USB serial as a pty: the firmware's text goes to ``port``; lines whose seq ``drop`` picks are lost.

    Writes wait for the reader (for ever, or up to ``block_s``) instead of dropping, so every loss is one chosen
    here and counted (``dropped_seqs``), or counted by the pty (``port.dropped_lines``) after block_s.
    ``lines`` counts the sample lines passed on (status and blank lines are not counted).
    """

    def __init__(self, port: PtyPico, drop: Callable[[int], bool] | None = None, block_s: float | None = None) -> None:
        self.port = port
        self.drop = drop
        self.block_s = block_s
        self.dropped_seqs: list[int] = []
        self.lines = 0
        self._pending = ""

    def write(self, text: str) -> int:
        self._pending += text
        *lines, self._pending = self._pending.split("\n")
        out = []
        for line in lines:
            sample = bool(line) and line[0] != "#"
            if sample and self.drop is not None and line.count(",") == 11:
                seq = int(line.rsplit(",", 2)[1])
                if self.drop(seq):
                    self.dropped_seqs.append(seq)
                    continue
            out.append(line + "\n")
            self.lines += sample
        if out:
            self.port.write_blocking("".join(out).encode("ascii"), self.block_s)
        return len(text)


class FirmwarePico:
    """The firmware under CPython against the LSM6DSOX model: ``run`` drives its main loop on the model clock."""

    def __init__(self, out: TextOut, motion: SwayMotion = SwayMotion(), extended: bool = True,
                 realtime: bool = False, address: int = 0x6A, bias_samples: int | None = None,
                 src: Path = FIRMWARE_DIR) -> None:
        self.mods = load(src)
        self.out = out
        self.clock = ModelClock(realtime=realtime)
        self.model = Lsm6dsoxModel(motion, now=self.clock.seconds, address=address, advance=self.clock.advance)
        self.sensor = self.mods["lsm6dsox"].Lsm6dsox(self.model, address)
        self.extended = extended
        self.bias_samples = bias_samples
        self.fw = self._firmware()
        self._started = False

    def _firmware(self):  # noqa: ANN202  (the firmware's own class)
        kw = {} if self.bias_samples is None else {"bias_samples": self.bias_samples}
        return self.mods["imu_app"].Firmware(self.sensor, self.out, self.clock, extended=self.extended, **kw)

    def reboot(self) -> None:
        """Soft reset of the board: a fresh firmware (sequence from zero, bias again); the sensor ran on."""
        self.fw = self._firmware()
        self.fw.start()
        self._started = True

    def run(self, seconds: float, until: Callable[[], bool] | None = None) -> None:
        """Run the firmware's loop for ``seconds`` of model time (or until ``until()``); start() first if new."""
        if not self._started:
            self._started = True
            self.fw.start()
        end = self.clock.seconds() + seconds
        while self.clock.seconds() < end and not (until is not None and until()):
            if self.fw.step() == 0:  # the firmware's own loop body (Firmware.run)
                self.clock.sleep_ms(1)
