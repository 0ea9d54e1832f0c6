"""The twin's shell: the plant stepped in real time behind two slcan ptys (one per CAN bus) and the Pico's pty.

``Twin`` owns the pseudo-terminals (with stable links in ``link_dir``: ``can0``, ``can1``, ``imu``), a physics
thread paced to the wall clock at the model's 2 ms step, and the fault drills. Lag is measured, never hidden:
``lag_ms`` is how far the simulation clock is behind the wall clock at each step; when it falls more than
``max_lag_s`` behind, the clock is re-based (``slipped_s`` grows) rather than bursting steps.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np

from slider_stack.hardware.can.emulator import EmulatorPeer
from slider_stack.hardware.can.emulator import NO_FAULTS, Faults
from slider_stack.hardware.imu.emulator import PtyPico
from slider_stack.latency import summary
from slider_stack.robot import description as D
from slider_stack.service import ServiceThread
from slider_stack.twin.miswiring import Miswiring
from slider_stack.twin.plant import Truth, TwinConfig, TwinPlant
from slider_stack.twin.slcan import SlcanPty

FAULTS = ("motor_silent", "bus_silent", "imu_unplugged", "serial_garbage")
GARBAGE = b"\x00\xff#!garbage,,nan,1,2\n0.5,0.5,0.5,0.5,0,0,0,0,0,9.8\nw,x,y\n\xde\xad\xbe\xef\n"


@dataclass(frozen=True)
class TwinTiming:
    """Real-time pacing of a run: steps, wall time (s), real-time factor, lag percentiles (ms), slipped time (s)."""

    steps: int
    wall_s: float
    realtime_factor: float
    lag_ms_p50: float | None  # None before the first step (slider_stack.latency's empty rule)
    lag_ms_p99: float | None
    lag_ms_max: float | None
    slipped_s: float

    def as_dict(self) -> dict[str, float]:
        """JSON-able."""
        return {k: float(v) for k, v in self.__dict__.items()}


class Twin:
    """The digital twin: plant + CAN ptys + IMU pty + real-time thread. Use as a context manager."""

    def __init__(self, desc: D.RobotDescription | None = None, config: TwinConfig | None = None,
                 link_dir: str | os.PathLike[str] | None = None, realtime: bool = True, max_lag_s: float = 0.05,
                 on_step: Callable[[Twin], None] | None = None,
                 socketcan: dict[str, str] | None = None, miswiring: Miswiring | None = None) -> None:
        self.plant = TwinPlant(desc, config or TwinConfig(), miswiring)
        self.realtime = realtime
        self.max_lag_s = max_lag_s
        self.on_step = on_step
        self.link_dir = Path(link_dir) if link_dir is not None else None
        if self.link_dir is not None:
            self.link_dir.mkdir(parents=True, exist_ok=True)
        # slcan adapters on ptys (no kernel support needed), or, where the kernel has vcan, the motors straight on
        # socketcan interfaces ({"can0": "vcan0", ...}): the host then opens can.Bus(interface="socketcan")
        self.socketcan = dict(socketcan or {})
        self.buses: dict[str, SlcanPty] = {
            name: SlcanPty(self._handler(name), self._link(name), name) for name in self.plant.banks
            if name not in self.socketcan}
        self.peers = {}
        for name, channel in self.socketcan.items():
            if name not in self.plant.banks:
                raise ValueError(f"socketcan: no bus {name!r}; buses: {sorted(self.plant.banks)}")
            self.peers[name] = EmulatorPeer(can.Bus(interface="socketcan", channel=channel), self.plant.banks[name])
        self.imu = PtyPico(self._link("imu"))
        self.imu_unplugged = False
        self._garbage_every = 0
        self._lock = threading.Lock()  # guards the plant between the physics thread and the bus threads
        self._stop = threading.Event()
        self._service = ServiceThread(self._loop, "twin-physics", self._stop)
        self._lags: list[float] = []
        self._slipped = 0.0
        self._wall0 = math.nan
        self._wall1 = math.nan
        self._truth = self.plant.truth()
        self.error = ""

    def _link(self, name: str) -> Path | None:
        return None if self.link_dir is None else self.link_dir / name

    def _handler(self, bus: str) -> Callable[[can.Message], list[can.Message]]:
        bank = self.plant.banks[bus]

        def handle(msg: can.Message) -> list[can.Message]:
            with self._lock:
                return [r for _, r in bank.handle(msg)]

        return handle

    # ------------------------------------------------------------------------------------------ paths
    def paths(self) -> dict[str, str]:
        """What the stack opens: each bus's slcan channel and the IMU's serial device."""
        return {**{name: pty.path for name, pty in self.buses.items()}, **self.socketcan, "imu": self.imu.path}

    # ------------------------------------------------------------------------------------------ lifecycle
    def start(self) -> Twin:
        """Start serving the buses and the physics thread."""
        for pty in self.buses.values():
            pty.start()
        for peer in self.peers.values():
            peer.start()
        self._service.start()
        return self

    def close(self) -> None:
        """Stop the physics and unplug every port."""
        self._service.stop()
        for pty in self.buses.values():
            pty.close()
        for peer in self.peers.values():
            peer.close()
            peer.bus.shutdown()
        if not self.imu_unplugged:
            self.imu.close()

    def __enter__(self) -> Twin:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _loop(self) -> None:
        plant = self.plant
        dt = plant.dt
        self._wall0 = time.monotonic()
        t_sim0 = plant.t
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                target = self._wall0 + self._slipped + (plant.t - t_sim0) + dt
                if self.realtime and target > now:
                    time.sleep(target - now)
                    now = time.monotonic()
                lag = now - target
                if self.realtime and lag > self.max_lag_s:
                    self._slipped += lag
                self._lags.append(max(0.0, lag))
                with self._lock:
                    line = plant.step(now)
                    self._truth = plant.truth()
                if line is not None:
                    self._write_imu(line)
                if self.on_step is not None:
                    self.on_step(self)
        except Exception as e:
            self.error = f"{type(e).__name__}: {e}"
            raise
        finally:
            self._wall1 = time.monotonic()

    def _write_imu(self, line: bytes) -> None:
        if self.imu_unplugged:
            return
        if self._garbage_every and self.plant.stats.imu_lines % self._garbage_every == 0:
            line = GARBAGE + line
        self.imu.write(line)

    # ------------------------------------------------------------------------------------------ readings
    def truth(self) -> Truth:
        """The latest ground truth (evaluation only)."""
        return self._truth

    def qpos(self) -> np.ndarray:
        """A copy of the simulator's qpos (for replay and video; evaluation only)."""
        with self._lock:
            return self.plant.data.qpos.copy()

    @property
    def alive(self) -> bool:
        """Whether the physics thread runs."""
        return self._service.running

    def timing(self) -> TwinTiming:
        """Real-time pacing so far."""
        lag = summary(self._lags, scale=1e3)
        end = self._wall1 if not math.isnan(self._wall1) else time.monotonic()
        wall = max(end - self._wall0, 1e-9) if not math.isnan(self._wall0) else 0.0
        steps = self.plant.stats.steps
        return TwinTiming(steps, wall, steps * self.plant.dt / wall if wall else 0.0,
                          lag["p50"], lag["p99"], lag["max"],
                          self._slipped)

    def wait_sim_time(self, t: float, timeout_s: float = 60.0) -> bool:
        """Block until the simulation reaches ``t`` s (False on timeout or a dead physics thread)."""
        end = time.monotonic() + timeout_s
        while self.plant.t < t:
            if time.monotonic() > end or not self.alive:
                return False
            time.sleep(0.005)
        return True

    # ------------------------------------------------------------------------------------------ fault drills
    def inject(self, fault: str, target: str | None = None, on: bool = True) -> None:
        """Start (or, ``on=False``, end) a fault drill: ``motor_silent`` (target: motor name), ``bus_silent``
        (target: bus name), ``imu_unplugged`` (the USB cable pulled: the port disappears), ``serial_garbage``
        (garbage bytes mixed into the IMU stream)."""
        if fault not in FAULTS:
            raise ValueError(f"unknown fault {fault!r}; choose from {FAULTS}")
        if fault == "motor_silent":
            if target is None:
                raise ValueError("motor_silent needs a motor name, e.g. right_pitch")
            bank = next((b for b in self.plant.banks.values() if target in {m.name for m in b.motors.values()}),
                        None)
            if bank is None:
                raise ValueError(f"no motor {target!r}; motors: {list(self.plant.desc.motor_names)}")
            with self._lock:
                bank.set_faults(target, Faults(silent=True) if on else NO_FAULTS)
        elif fault == "bus_silent":
            if target in self.peers:
                bank = self.plant.banks[target]
                with self._lock:
                    for m in bank.motors.values():
                        bank.set_faults(m.name, Faults(silent=True) if on else NO_FAULTS)
                return
            if target not in self.buses:
                raise ValueError(f"bus_silent needs a bus name from {sorted(self.buses)}, got {target!r}")
            self.buses[target].silent = on
        elif fault == "imu_unplugged":
            if on and not self.imu_unplugged:
                self.imu_unplugged = True
                self.imu.close()
            elif not on and self.imu_unplugged:
                self.imu = PtyPico(self._link("imu"))
                self.imu_unplugged = False
        else:
            self._garbage_every = 5 if on else 0

    def stats(self) -> dict[str, Any]:
        """Everything worth reporting about the run (JSON-able)."""
        p = self.plant
        return {"timing": self.timing().as_dict(), "steps": p.stats.steps, "imu_lines": p.stats.imu_lines,
                "imu_dropped_lines": self.imu.dropped_lines, "falls": p.falls, "fell_at": p.stats.fell_at,
                "released_at": p.stats.released_at, "ankle_unreachable": p.stats.ankle_unreachable,
                "error": self.error, "motors_enabled": {m.name: m.enabled for m in p.motors},
                "motors_watchdog_tripped": {m.name: m.watchdog_tripped for m in p.motors},
                # on the emulator's own clock: each motor's last command and its disable frames (the loop-killed drill)
                "motor_events": {m.name: {"last_command_t": m.last_command_t,
                                          "disabled_t": [t for t, k in m.history if k == "disable"][-5:]}
                                 for m in p.motors},
                "buses": {n: vars(b.adapter.stats) for n, b in self.buses.items()}}
