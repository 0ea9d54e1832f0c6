"""`slider walk --slow F`: rehearse a slower robot computer with a CFS CPU quota on the robot's side.

A cgroup of its own gets ``cpu.max = quota period`` with a short period (2 ms: a 100 ms period would let the
loop run at full speed for tens of milliseconds and then stall, which is not a slower CPU) and a quota of
``cpus * period / F``: F times less CPU time per period on the robot's CPUs. The robot's node processes go into
it as they start, at normal priority (SCHED_FIFO threads are not throttled by a CFS quota). cgroup v2 first (the
``cpu`` controller must be available in this process's cgroup, and its parent's ``subtree_control`` must allow
enabling it); the v1 ``cpu`` hierarchy where that is what the host mounts. Anything else: ``SlowUnavailable``
with what is missing. The kernel refuses a quota below 1 ms, so one CPU at a 2 ms period allows F <= 2.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

PERIOD_US = 2000
MIN_QUOTA_US = 1000  # the kernel's minimum CFS quota (and period)


class SlowUnavailable(RuntimeError):
    """The cgroup cpu controller cannot be used here (the message says why and what would fix it)."""


def _mounts() -> list[tuple[str, str, str]]:
    try:
        lines = Path("/proc/mounts").read_text().splitlines()
    except OSError:
        return []
    return [(p[1], p[2], p[3]) for p in (ln.split() for ln in lines) if len(p) >= 4]


def _own_cgroup(v2: bool) -> str:
    """This process's cgroup path (v2: the ``0::`` line; v1: the line naming the cpu controller)."""
    for line in Path("/proc/self/cgroup").read_text().splitlines():
        hid, ctrls, path = line.split(":", 2)
        if v2 and hid == "0":
            return path
        if not v2 and "cpu" in ctrls.split(","):
            return path
    return "/"


class CpuQuota:
    """A cgroup with a CFS quota for the robot's processes; ``create``, ``add(pid)``, ``remove``."""

    def __init__(self, factor: float, cpus: int = 1, period_us: int = PERIOD_US) -> None:
        if not factor >= 1.0:
            raise ValueError(f"--slow: a factor >= 1, got {factor}")
        if not MIN_QUOTA_US <= period_us <= 2000:
            raise ValueError(f"the quota period must be 1..2 ms, got {period_us} us")
        self.factor, self.cpus, self.period_us = factor, max(1, cpus), period_us
        self.quota_us = int(round(self.cpus * period_us / factor))
        if self.quota_us < MIN_QUOTA_US:
            raise ValueError(f"--slow {factor:g} on {self.cpus} CPU(s): a quota of {self.quota_us} us per "
                             f"{period_us} us period is below the kernel's 1 ms minimum (at most "
                             f"{self.cpus * period_us / MIN_QUOTA_US:g} here)")
        self.path: Path | None = None
        self.version = ""
        self.pids: list[int] = []

    def create(self) -> CpuQuota:
        """Make the cgroup and set its quota; SlowUnavailable with the reason if this host does not allow it."""
        name = f"slider-slow-{os.getpid()}"
        problems = []
        for mnt, fstype, _ in _mounts():
            if fstype == "cgroup2":
                base = Path(mnt) / _own_cgroup(True).lstrip("/")
                ctrls = (base / "cgroup.controllers").read_text().split() if (base / "cgroup.controllers").exists() \
                    else []
                if "cpu" not in ctrls:
                    problems.append(f"cgroup v2 at {mnt}: the cpu controller is not available in {base} "
                                    "(enable it in the parent's cgroup.subtree_control, or delegate it)")
                    continue
                try:
                    self._make(base / name, "cpu.max", f"{self.quota_us} {self.period_us}")
                    self.version = "v2"
                    return self
                except OSError as e:
                    problems.append(f"cgroup v2 at {mnt}: cannot create {base / name} ({e})")
            elif fstype == "cgroup" and "cpu" in _.split(","):
                base = Path(mnt) / _own_cgroup(False).lstrip("/")
                try:
                    self._make(base / name, "cpu.cfs_period_us", str(self.period_us))
                    (self.path / "cpu.cfs_quota_us").write_text(str(self.quota_us))
                    self.version = "v1"
                    return self
                except OSError as e:
                    self.remove()
                    problems.append(f"cgroup v1 cpu at {mnt}: cannot create {base / name} ({e})")
        raise SlowUnavailable("--slow needs the cgroup cpu controller (CFS bandwidth) and the right to make a cgroup "
                              "(root, or a delegated cgroup v2 subtree): "
                              + ("; ".join(problems) if problems else "no cgroup cpu hierarchy is mounted"))

    def _make(self, path: Path, knob: str, value: str) -> None:
        path.mkdir()
        self.path = path
        (path / knob).write_text(value)

    def add(self, pid: int) -> None:
        """Move a process (all its threads) into the cgroup."""
        if self.path is None:
            raise RuntimeError("CpuQuota.add before create")
        (self.path / "cgroup.procs").write_text(str(pid))
        self.pids.append(pid)

    def remove(self) -> None:
        """Remove the cgroup (its processes have exited: the robot graph was stopped)."""
        if self.path is not None:
            try:
                self.path.rmdir()
            except OSError:
                pass  # a process still inside; the kernel keeps the empty-on-exit group until then
            self.path = None

    def describe(self) -> str:
        return (f"--slow {self.factor:g}: the robot's nodes in cgroup {self.version} with a CFS quota of "
                f"{self.quota_us} us per {self.period_us} us on {self.cpus} CPU(s), at normal priority")

    def as_dict(self) -> dict[str, Any]:
        return {"factor": self.factor, "cgroup": self.version, "quota_us": self.quota_us,
                "period_us": self.period_us, "cpus": self.cpus, "pids": len(self.pids)}
