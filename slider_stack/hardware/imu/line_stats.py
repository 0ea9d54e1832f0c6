"""What `slider imu listen --stats` reports: rate, lost samples, line age and delay, the firmware's bias and cost.

Pure bookkeeping over decoded samples and status lines (the serial reader feeds it from its thread). The delay of
a line is its host arrival stamp against the sensor's timestamp; the two clocks differ by an unknown offset and a
small rate error, so a straight line is fitted to (sensor time, host stamp) and each line's delay is reported as
its distance above that line, less the smallest such distance: the delay beyond the fastest line (USB polling,
host scheduling, the firmware's batching), not the absolute latency.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import asdict
from typing import Any

import numpy as np

from slider_stack.hardware.imu.protocol import TICK_MOD, TICK_S, ImuSample, StatusLine
from slider_stack.hardware.imu.serial_reader import ReaderStats
from slider_stack.latency import percentiles

BUDGET_US = 1e6 / 208  # one sample period at 208 Hz: everything the Pico does per sample must fit in it (4.8 ms)
MIN_FIT = 20  # samples needed before the delay is reported


class LineStats:
    """Accumulates extended samples' (sensor time, host stamp) pairs; thread-safe ``add`` for the reader callback."""

    def __init__(self, keep: int = 20_000) -> None:
        self._lock = threading.Lock()
        self._sensor_t: deque[float] = deque(maxlen=keep)
        self._stamp: deque[float] = deque(maxlen=keep)
        self._last_ticks: int | None = None
        self._wraps = 0
        self.first_seq: int | None = None
        self.last_seq: int | None = None

    def add(self, s: ImuSample) -> None:
        """One decoded sample (the report's line carries no seq or ticks and is only counted by the reader)."""
        if s.seq is None or s.ticks is None:
            return
        with self._lock:
            if self.first_seq is None:
                self.first_seq = s.seq
            self.last_seq = s.seq
            if self._last_ticks is not None and s.ticks < self._last_ticks:
                if self._last_ticks - s.ticks > TICK_MOD // 2:
                    self._wraps += 1
                else:  # the counter restarted (sensor re-initialised): a new clock, a new fit
                    self._sensor_t.clear()
                    self._stamp.clear()
                    self._wraps = 0
            self._last_ticks = s.ticks
            self._sensor_t.append((s.ticks + self._wraps * TICK_MOD) * TICK_S)
            self._stamp.append(s.stamp)

    def delay_excess_ms(self) -> dict[str, float] | None:
        """p50, p99 and max of each line's delay beyond the fastest line, ms; None before MIN_FIT samples."""
        with self._lock:
            t = np.array(self._sensor_t)
            h = np.array(self._stamp)
        ok = np.isfinite(h)
        t, h = t[ok], h[ok]
        if len(t) < MIN_FIT:
            return None
        t0 = t[0]
        slope, icpt = np.polyfit(t - t0, h - h[0], 1)
        r = (h - h[0]) - (slope * (t - t0) + icpt)
        r -= r.min()
        p50, p99 = percentiles(r, scale=1e3)
        return {"p50": p50, "p99": p99, "max": float(r.max() * 1e3), "clock_ratio": float(slope)}


def _num(v: str | None) -> float | str | None:
    if v is None:
        return None
    try:
        return float(v)
    except ValueError:
        return v


def summary(stats: ReaderStats, lines: LineStats, status: dict[str, StatusLine | None], now: float) -> dict[str, Any]:
    """One flat-ish dict for printing or JSON: reader counts, sequence, line age, delay, bias, the firmware's cost."""
    d = stats.decode
    extended = d.extended > 0
    out: dict[str, Any] = {
        "connected": stats.connected,
        "rate_hz": stats.rate_hz,
        **asdict(d),
        "rejected": d.rejected,
        "lost": d.lost if extended else None,  # the report's line carries no sequence: loss is unknown
        "first_seq": lines.first_seq,
        "last_seq": lines.last_seq,
        "line_age_ms": (now - stats.last_stamp) * 1e3 if d.accepted else None,
        "delay_excess_ms": lines.delay_excess_ms(),
        "budget_us": BUDGET_US,
        "connects": stats.connects,
        "disconnects": stats.disconnects,
    }
    boot, bias, perf, sensor = (status.get(k) for k in ("boot", "bias", "perf", "sensor"))
    out["boot"] = dict(boot.values) if boot else None
    out["bias_rad_s"] = ({k: _num(bias.values.get(k)) for k in ("gx", "gy", "gz", "still")} if bias else None)
    out["pico_us_per_sample"] = _num(perf.values.get("us_per_sample")) if perf else None
    out["pico_max_us"] = _num(perf.values.get("max_us")) if perf else None
    out["sensor"] = sensor.text if sensor else None
    return out


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a few human lines."""
    lost = "n/a (report line)" if s["lost"] is None else str(s["lost"])
    age = "-" if s["line_age_ms"] is None else f"{s['line_age_ms']:.1f} ms"
    dl = s["delay_excess_ms"]
    delay = "-" if dl is None else f"p50 {dl['p50']:.2f} p99 {dl['p99']:.2f} max {dl['max']:.2f} ms"
    b = s["bias_rad_s"]
    bias = "-" if b is None else f"gx {b['gx']} gy {b['gy']} gz {b['gz']} rad/s (still={b['still']})"
    perf = "-" if s["pico_us_per_sample"] is None else (
        f"{s['pico_us_per_sample']:.0f} us/sample (max {s['pico_max_us']:.0f}) of {s['budget_us']:.0f} us")
    rows = [
        f"rate {s['rate_hz']:.1f} Hz  accepted {s['accepted']}  lost {lost}  rejected {s['rejected']}  "
        f"status lines {s['status']}  restarts {s['restarts']}",
        f"line age {age}  delay beyond the fastest line {delay}",
        f"bias {bias}",
        f"pico cost {perf}",
    ]
    if s["sensor"]:
        rows.append(f"sensor {s['sensor']}")
    return "\n".join(rows)
