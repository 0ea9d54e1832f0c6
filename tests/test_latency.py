"""The latency window: numpy's linear percentiles, None for an empty window, rounding only when asked."""

from __future__ import annotations

import numpy as np

from slider_stack.latency import LatencyWindow, percentiles, summary


def test_percentiles_are_numpys_and_an_empty_window_gives_none() -> None:
    x = [5.0, 1.0, 3.0, 2.0, 4.0]
    assert percentiles(x) == (3.0, float(np.percentile(x, 99)))
    assert percentiles(x, scale=1e3) == (3000.0, float(np.percentile(x, 99)) * 1e3)
    assert percentiles([]) == (None, None)
    assert summary([]) == {"p50": None, "p99": None, "max": None, "n": 0}


def test_summary_rounds_its_statistics_to_digits_and_keeps_the_count() -> None:
    x = [1.04, 2.26, 9.87]
    assert summary(x, digits=1) == {"p50": 2.3, "p99": 9.7, "max": 9.9, "n": 3}
    assert summary(x)["p50"] == 2.26  # unrounded by default
    assert summary([], digits=1) == summary([])


def test_the_window_keeps_the_last_samples() -> None:
    w = LatencyWindow(size=3)
    for v in (100.0, 1.0, 2.0, 3.0):
        w.add(v)
    assert len(w) == 3 and w.summary(prefix="x_") == {"x_p50": 2.0, "x_p99": 2.98, "x_max": 3.0, "x_n": 3}
