"""`slider doctor`: is this computer ready to run the robot? Each check says what is wrong and how to fix it.

``gather`` reads the system (sysfs, /proc, ``ip -json``, the IMU's serial port) into plain readings; the
``judge_*`` functions turn readings into checks (pure, so they are tested with any readings).
"""

from __future__ import annotations

import glob
import json
import os
import resource
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import serial

Status = Literal["ok", "warn", "fail"]
CAP_SYS_NICE = 23


@dataclass(frozen=True)
class Check:
    """One check: name, status, what was found, how to fix it (empty when ok)."""

    name: str
    status: Status
    detail: str
    fix: str = ""

    def as_dict(self) -> dict[str, str]:
        """JSON-able."""
        return asdict(self)


def judge_realtime(euid: int, cap_eff: int, rtprio_limit: int) -> Check:
    """SCHED_FIFO needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO above 0."""
    if euid == 0 or cap_eff >> CAP_SYS_NICE & 1 or rtprio_limit > 0:
        how = "root" if euid == 0 else "CAP_SYS_NICE" if cap_eff >> CAP_SYS_NICE & 1 else f"rtprio {rtprio_limit}"
        return Check("realtime", "ok", f"SCHED_FIFO allowed ({how})")
    return Check("realtime", "fail", "no real-time priority: the motor loop runs at normal priority and misses ticks "
                 "under load", "add '@realtime - rtprio 90' to /etc/security/limits.d/realtime.conf and put the user "
                 "in group realtime (log in again), or: sudo setcap cap_sys_nice+ep $(readlink -f $(which python))")


def judge_can(buses: Sequence[str], links: Mapping[str, Mapping[str, Any]], serial_adapters: Sequence[str]) -> Check:
    """Every bus a socketcan interface up at 1 Mbit/s, else slcan adapters present for them."""
    problems, fine = [], []
    for bus in buses:
        link = links.get(bus)
        if link is None:
            continue
        state = str(link.get("operstate", "?")).upper()
        rate = link.get("bitrate")
        if state not in ("UP", "UNKNOWN") or (link.get("kind") == "can" and rate != 1_000_000):
            problems.append(f"{bus}: {state}, bitrate {rate}")
        else:
            fine.append(f"{bus} up at {rate or 'n/a'} bit/s")
    missing = [b for b in buses if b not in links]
    fix_up = "sudo ip link set {b} down; sudo ip link set {b} type can bitrate 1000000; sudo ip link set {b} up"
    if problems:
        fixes = " && ".join(fix_up.format(b=p.split(":")[0]) for p in problems)
        return Check("can", "fail", "; ".join(problems), fixes)
    if missing and len(serial_adapters) >= len(missing):
        return Check("can", "ok", "; ".join(fine + [f"slcan adapters: {', '.join(serial_adapters)}"]))
    if missing:
        return Check("can", "fail", f"no socketcan interface {', '.join(missing)} and "
                     f"{len(serial_adapters)} slcan adapter(s) for them",
                     "plug the USB-CAN adapters in; for socketcan: " + fix_up.format(b=missing[0]) +
                     "; for slcan: slider bringup scan --bus can0=slcan:/dev/ttyACM0 ...")
    return Check("can", "ok", "; ".join(fine))


def judge_latency(timers: Mapping[str, int]) -> Check:
    """FTDI-style USB-serial adapters buffer 16 ms by default; 1 ms is what a 100 Hz loop needs."""
    slow = {dev: ms for dev, ms in timers.items() if ms > 1}
    if not timers:
        return Check("usb_latency", "ok", "no USB-serial adapter with a latency timer (CDC-ACM devices have none)")
    if slow:
        devs = ", ".join(f"{d} {ms} ms" for d, ms in slow.items())
        return Check("usb_latency", "fail", f"latency timer too long: {devs}",
                     " && ".join(f"echo 1 | sudo tee /sys/bus/usb-serial/devices/{d}/latency_timer" for d in slow) +
                     " (persist with a udev rule: ATTR{latency_timer}=\"1\")")
    return Check("usb_latency", "ok", ", ".join(f"{d} {ms} ms" for d, ms in timers.items()))


def judge_imu(port: str, rate_hz: float | None, expected_hz: float = 208.0) -> Check:
    """The Pico's line rate within 10 % of its 208 Hz."""
    if rate_hz is None:
        return Check("imu", "fail", f"IMU port {port} not found",
                     "plug the Pico in; find it with ls /dev/serial/by-id; give it with --imu PORT")
    if abs(rate_hz - expected_hz) > 0.1 * expected_hz:
        return Check("imu", "fail", f"{port}: {rate_hz:.0f} lines/s, expected {expected_hz:.0f}",
                     "check the Pico's firmware and the cable; slider imu monitor shows the stream")
    return Check("imu", "ok", f"{port}: {rate_hz:.0f} lines/s")


def judge_clock(source: str | None) -> Check:
    """tsc is the cheap, steady clock source; hpet/acpi_pm make every time read slow."""
    if source is None:
        return Check("clocksource", "warn", "clock source unknown (no sysfs entry)")
    if source in ("tsc", "arch_sys_counter"):
        return Check("clocksource", "ok", source)
    return Check("clocksource", "warn", f"clock source {source}: time reads are slow",
                 "boot with tsc=reliable clocksource=tsc (or: echo tsc | sudo tee "
                 "/sys/devices/system/clocksource/clocksource0/current_clocksource)")


def judge_governor(governors: Mapping[str, str]) -> Check:
    """A performance governor keeps the loop's latency steady."""
    if not governors:
        return Check("cpu_governor", "warn", "no cpufreq governor exposed (a VM, or cpufreq off)")
    slow = sorted({g for g in governors.values() if g != "performance"})
    if slow:
        return Check("cpu_governor", "warn", f"governor {', '.join(slow)} on {len(governors)} CPU(s)",
                     "sudo cpupower frequency-set -g performance")
    return Check("cpu_governor", "ok", f"performance on {len(governors)} CPU(s)")


# ------------------------------------------------------------------------------------------------ the system


def _cap_eff() -> int:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("CapEff:"):
                return int(line.split()[1], 16)
    except OSError:
        pass
    return 0


def _links(buses: Sequence[str]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for bus in buses:
        if not Path(f"/sys/class/net/{bus}").exists():
            continue
        info: dict[str, Any] = {"operstate": Path(f"/sys/class/net/{bus}/operstate").read_text().strip()}
        try:
            res = subprocess.run(["ip", "-details", "-json", "link", "show", bus], capture_output=True, text=True,
                                 timeout=2)
            link = json.loads(res.stdout)[0]
            li = link.get("linkinfo", {})
            info["kind"] = li.get("info_kind")
            info["bitrate"] = li.get("info_data", {}).get("bittiming", {}).get("bitrate")
        except (OSError, ValueError, IndexError, subprocess.SubprocessError):
            pass
        out[bus] = info
    return out


def _imu_rate(port: str, seconds: float) -> float | None:
    if not Path(port).exists():
        return None
    try:
        with serial.Serial(port, 115200, timeout=0.05) as s:
            s.reset_input_buffer()
            t0, n = time.monotonic(), 0
            while time.monotonic() - t0 < seconds:
                n += s.read(4096).count(b"\n")
            return n / seconds
    except (OSError, ValueError):
        return None


def gather(buses: Sequence[str], imu_port: str, imu_seconds: float = 1.0) -> list[Check]:
    """Every check on this computer."""
    timers = {}
    for f in glob.glob("/sys/bus/usb-serial/devices/*/latency_timer"):
        try:
            timers[Path(f).parent.name] = int(Path(f).read_text().strip())
        except (OSError, ValueError):
            pass
    adapters = sorted(glob.glob("/dev/serial/by-id/*") or glob.glob("/dev/ttyACM*") + glob.glob("/dev/ttyUSB*"))
    adapters = [a for a in adapters if os.path.realpath(a) != os.path.realpath(imu_port)]
    try:
        clock = Path("/sys/devices/system/clocksource/clocksource0/current_clocksource")
        source: str | None = clock.read_text().strip()
    except OSError:
        source = None
    governors = {}
    for f in glob.glob("/sys/devices/system/cpu/cpu*/cpufreq/scaling_governor"):
        try:
            governors[f.split("/")[5]] = Path(f).read_text().strip()
        except OSError:
            pass
    rtprio = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
    return [judge_realtime(os.geteuid(), _cap_eff(), 99 if rtprio == resource.RLIM_INFINITY else rtprio),
            judge_can(buses, _links(buses), adapters), judge_latency(timers),
            judge_imu(imu_port, _imu_rate(imu_port, imu_seconds)), judge_clock(source), judge_governor(governors)]
