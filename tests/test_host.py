"""The host's CPU shares from /proc/stat snapshots."""

from __future__ import annotations

import pytest

from slider_stack.host import cpu_shares, cpu_times, parse_cpu_line


def test_shares_between_two_snapshots() -> None:
    a = parse_cpu_line("cpu  100 50 20 800 0 0 0 30 0 0")
    b = parse_cpu_line("cpu  130 90 30 870 0 0 0 60 0 0")
    s = cpu_shares(a, b)
    assert s == {"user_pct": 16.7, "nice_pct": 22.2, "system_pct": 5.6, "idle_pct": 38.9, "iowait_pct": 0.0,
                 "irq_pct": 0.0, "softirq_pct": 0.0, "steal_pct": 16.7}  # of 180 jiffies
    assert cpu_shares(a, a) is None and cpu_shares(None, b) is None


def test_a_short_line_and_a_wrong_line() -> None:
    assert parse_cpu_line("cpu 1 2 3 4")["steal"] == 0
    with pytest.raises(ValueError, match="aggregate 'cpu' line"):
        parse_cpu_line("cpu0 1 2 3 4")


def test_this_host() -> None:
    t = cpu_times()
    assert t is None or set(t) >= {"user", "idle", "steal"}
