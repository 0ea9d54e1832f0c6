"""What else the host's CPUs did during a run, from /proc/stat: a real-time figure means little without it.

On a virtual machine ``steal`` is time the hypervisor gave our virtual CPUs to someone else: a thread at
SCHED_FIFO still stops for it, so a walk's missed deadlines are read against it. ``nice`` is low-priority work
(a background training); ``user``/``system`` everything else that ran, the run itself included.
"""

from __future__ import annotations

from collections.abc import Mapping

FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")


def parse_cpu_line(line: str) -> dict[str, int]:
    """The aggregate ``cpu`` line of /proc/stat as jiffies per field (FIELDS; missing fields 0)."""
    parts = line.split()
    if not parts or parts[0] != "cpu":
        raise ValueError(f"/proc/stat: expected the aggregate 'cpu' line, got {line[:40]!r}")
    values = [int(v) for v in parts[1:1 + len(FIELDS)]]
    return dict(zip(FIELDS, values + [0] * (len(FIELDS) - len(values))))


def cpu_times(path: str = "/proc/stat") -> dict[str, int] | None:
    """The host's cumulative CPU times now (None where /proc/stat is not readable: not Linux)."""
    try:
        with open(path) as f:
            return parse_cpu_line(f.readline())
    except (OSError, ValueError):
        return None


def cpu_shares(before: Mapping[str, int] | None, after: Mapping[str, int] | None) -> dict[str, float] | None:
    """Each field's share (%) of all CPU time between two ``cpu_times`` snapshots (None if either is missing
    or no time passed)."""
    if before is None or after is None:
        return None
    delta = {k: after[k] - before[k] for k in FIELDS}
    total = sum(delta.values())
    if total <= 0:
        return None
    return {f"{k}_pct": round(100.0 * v / total, 1) for k, v in delta.items()}
