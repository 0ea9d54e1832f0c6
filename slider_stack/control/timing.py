"""Stage timers of the control loop: preallocated rings of integer nanoseconds, percentiles only when asked.

Recording is an index and a store into a numpy array (no allocation on the loop's thread); ``summary`` (off the
loop's thread, or at the end) gives p50/p99/max per stage in microseconds, by the one latency window's rule
(``slider_stack.latency``, as the graph's rate timers).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from slider_stack.latency import summary

WINDOW = 65536  # ticks kept per stage (11 min at 100 Hz)


def percentiles_us(samples_ns: np.ndarray) -> dict[str, float | None]:
    """{p50, p99, max} in us (0.1 us) of an array of nanoseconds; None each when empty (``latency.summary``)."""
    s = summary(np.asarray(samples_ns) / 1e3, digits=1)  # ns to us before the percentiles: the same figures
    return {k: s[k] for k in ("p50", "p99", "max")}


class StageTimes:
    """One ring per stage name; ``record(i, ns)`` stores a duration, ``summary()`` the percentiles."""

    def __init__(self, stages: Sequence[str], window: int = WINDOW) -> None:
        self.stages = tuple(stages)
        self.index = {s: i for i, s in enumerate(self.stages)}
        self._ring = np.zeros((len(self.stages), window), dtype=np.int64)
        self._rows = list(self._ring)  # one 1-D view per stage: a store into it is one plain index
        self._count = [0] * len(self.stages)  # Python ints: no numpy scalar on every record
        self.window = window

    def record(self, stage: int, ns: int) -> None:
        """Store one duration (ns) of stage number ``stage``."""
        c = self._count[stage]
        self._rows[stage][c % self.window] = ns
        self._count[stage] = c + 1

    def samples(self, stage: str) -> np.ndarray:
        """The kept durations (ns) of one stage, oldest first not guaranteed."""
        i = self.index[stage]
        return self._ring[i, :min(int(self._count[i]), self.window)].copy()

    def count(self, stage: str) -> int:
        """How many durations were recorded for ``stage`` (all, not only the kept window)."""
        return int(self._count[self.index[stage]])

    def summary(self) -> dict[str, dict[str, float]]:
        """{stage: {p50, p99, max, n}} in us, for the stages recorded at least once."""
        out = {}
        for s in self.stages:
            x = self.samples(s)
            if len(x):
                out[s] = {**percentiles_us(x), "n": self.count(s)}
        return out
