"""The one latency window: p50/p99/max of timing samples, with one rule for an empty window.

Every node, bench and runner that reports a latency or jitter uses these, so the numbers mean the same thing
everywhere: percentiles by linear interpolation (numpy's default), and an EMPTY window gives None for each
statistic (JSON null): no samples is not a latency of zero. Where a wire format needs a number (a DDS message),
the edge writes 0.0 beside a sample count of 0.
"""

from __future__ import annotations

import collections
from collections.abc import Iterable, Sequence

import numpy as np

QUANTILES = (50, 99)


def percentiles(samples: Iterable[float] | np.ndarray, qs: Sequence[float] = QUANTILES,
                scale: float = 1.0) -> tuple[float | None, ...]:
    """The ``qs`` percentiles of ``samples`` times ``scale`` (e.g. 1e6 for s -> us); None each when empty."""
    a = np.asarray(list(samples) if not isinstance(samples, np.ndarray) else samples, dtype=float).ravel()
    if a.size == 0:
        return tuple(None for _ in qs)
    return tuple(float(v) * scale for v in np.percentile(a, list(qs)))


Stats = dict[str, float | int | None]


def summary(samples: Iterable[float] | np.ndarray, prefix: str = "", scale: float = 1.0,
            digits: int | None = None) -> Stats:
    """``{prefix}p50``, ``{prefix}p99``, ``{prefix}max`` (None when empty) and ``{prefix}n``; the three statistics
    rounded to ``digits`` decimals when given (a report's figures)."""
    a = np.asarray(list(samples) if not isinstance(samples, np.ndarray) else samples, dtype=float).ravel()
    p50, p99 = percentiles(a, QUANTILES, scale)
    top = float(a.max()) * scale if a.size else None
    if digits is not None:
        p50, p99, top = (None if v is None else round(v, digits) for v in (p50, p99, top))
    return {f"{prefix}p50": p50, f"{prefix}p99": p99, f"{prefix}max": top, f"{prefix}n": int(a.size)}


class LatencyWindow:
    """The last ``size`` samples (a bounded window, O(1) to add) and their statistics."""

    def __init__(self, size: int = 10_000) -> None:
        if size < 1:
            raise ValueError(f"LatencyWindow size must be >= 1, got {size}")
        self._samples: collections.deque[float] = collections.deque(maxlen=size)

    def add(self, sample: float) -> None:
        """Add one sample."""
        self._samples.append(float(sample))

    def __len__(self) -> int:
        return len(self._samples)

    def percentiles(self, qs: Sequence[float] = QUANTILES, scale: float = 1.0) -> tuple[float | None, ...]:
        """See :func:`percentiles`."""
        return percentiles(np.fromiter(self._samples, float, len(self._samples)), qs, scale)

    def summary(self, prefix: str = "", scale: float = 1.0) -> Stats:
        """See :func:`summary`."""
        return summary(np.fromiter(self._samples, float, len(self._samples)), prefix, scale)


def fmt(value: float | None, spec: str = ".1f") -> str:
    """A statistic for a printed line: ``format(value, spec)``, or ``n/a`` for an empty window's None."""
    return "n/a" if value is None else format(value, spec)
