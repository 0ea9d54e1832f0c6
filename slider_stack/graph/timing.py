"""Rate timers that measure themselves: start jitter (how late each tick began) and deadline misses.

Pure bookkeeping on integer nanoseconds (the node's executor supplies the clock), so it is tested with
hand-made clocks. A tick that starts late is run once, not bursted: skipped periods count as misses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from slider_stack.latency import percentiles, summary

WINDOW = 2048  # ticks kept for the percentiles


@dataclass(frozen=True)
class TimerStats:
    """Summary of one timer: rate (Hz), ticks, deadline misses, start-jitter percentiles (us)."""

    name: str
    rate_hz: float
    ticks: int
    deadline_misses: int
    jitter_p50_us: float | None  # None before the first tick (slider_stack.latency's empty rule)
    jitter_p99_us: float | None
    jitter_max_us: float | None
    run_p99_us: float | None

    def as_dict(self) -> dict[str, float | int | str]:
        """Plain dict (JSON)."""
        return dict(self.__dict__)


class RateTimer:
    """Calls `callback()` every `period_s`; records lateness and misses.

    A deadline miss is a slot (period) that did not finish in time: a tick that ended after the next was due,
    or a slot skipped entirely. Jitter is how late a tick started against the slot it was meant for.
    """

    def __init__(self, name: str, period_s: float, callback: Callable[[], None], start_ns: int) -> None:
        if not (isinstance(period_s, (int, float)) and period_s > 0):
            raise ValueError(f"timer {name!r}: period must be > 0 s, got {period_s!r}")
        self.name = name
        self.period_ns = int(round(period_s * 1e9))
        self.callback = callback
        self.next_ns = start_ns + self.period_ns
        self.ticks = 0
        self.misses = 0
        self._late = np.zeros(WINDOW, dtype=np.int64)
        self._run = np.zeros(WINDOW, dtype=np.int64)

    def due(self, now_ns: int) -> bool:
        """Whether the next tick is due at `now_ns`."""
        return now_ns >= self.next_ns

    def fire(self, now_ns: int, clock: Callable[[], int]) -> None:
        """Run one tick that is due at or before `now_ns`; `clock()` reads the time after the callback."""
        scheduled = self.next_ns
        late = now_ns - scheduled
        skipped = late // self.period_ns
        self.misses += skipped
        scheduled += skipped * self.period_ns
        self.next_ns = scheduled + self.period_ns
        i = self.ticks % WINDOW
        self._late[i] = now_ns - scheduled if skipped == 0 else late
        self.callback()
        end = clock()
        self._run[i] = end - now_ns
        if end > self.next_ns:
            self.misses += 1
        self.ticks += 1

    def reset_phase(self, now_ns: int) -> None:
        """Restart the schedule from `now_ns` (after a pause such as deactivate/activate)."""
        self.next_ns = now_ns + self.period_ns

    def stats(self) -> TimerStats:
        """Current statistics over the last WINDOW ticks."""
        n = min(self.ticks, WINDOW)
        late = self._late[:n] / 1e3
        run = self._run[:n] / 1e3
        jit = summary(late)
        return TimerStats(self.name, 1e9 / self.period_ns, self.ticks, self.misses, jit["p50"], jit["p99"],
                          jit["max"], percentiles(run, (99,))[0])
