"""Node base: lifecycle order, parameters, rate timers (jitter and misses on a hand-made clock), failures."""

from __future__ import annotations

import os
import signal
import threading
from dataclasses import dataclass

import pytest

from slider_stack.graph import params as P
from slider_stack.graph.node import EXIT_FAILED, EXIT_OK, Node, State
from slider_stack.graph.timing import RateTimer


def test_timer_counts_jitter_and_misses_on_a_fake_clock():
    calls = []
    t = RateTimer("main", 0.01, lambda: calls.append(1), start_ns=0)
    clock = iter([10_000_100, 20_000_000 + 300_000, 30_000_000 + 12_000_000, 50_000_000 + 1000, 60_000_000 + 500])
    now = [10_000_000, 20_000_300, 30_000_000 + 2_000_000, 50_000_000, 60_000_000]
    for n in now:
        assert t.due(n)
        t.fire(n, lambda: next(clock))
    s = t.stats()
    assert s.ticks == 5 and len(calls) == 5
    # a miss is a slot that did not finish in time: slot 30 ms ended at 42 ms (overran), slot 40 ms never ran
    assert s.deadline_misses == 2
    assert s.jitter_max_us == pytest.approx(10_000.0)  # the tick meant for 40 ms started at 50 ms
    assert s.jitter_p50_us == pytest.approx(0.3)  # lateness 0, 0.3, 2000, 10000, 0 us
    assert s.rate_hz == pytest.approx(100.0)
    assert t.next_ns == 70_000_000
    assert not t.due(69_999_999)
    with pytest.raises(ValueError, match="period"):
        RateTimer("x", 0, lambda: None, 0)


@dataclass(frozen=True)
class _Params:
    rate_hz: float = 100.0
    name: str = "x"
    gains: tuple[float, ...] = ()
    on: bool = False


def test_params_types_and_unknown_keys(tmp_path):
    p = P.parse(_Params, {"rate_hz": 50, "gains": [1, 2.5], "on": True})
    assert p == _Params(50.0, "x", (1.0, 2.5), True)
    with pytest.raises(ValueError, match=r"rat: unknown key \(did you mean 'rate_hz'\?\)"):
        P.parse(_Params, {"rat": 1})
    for bad in ({"rate_hz": "fast"}, {"rate_hz": True}, {"on": 1}, {"name": 3}, {"gains": 1.0}):
        with pytest.raises(ValueError, match=f"{next(iter(bad))}: must be"):
            P.parse(_Params, bad)
    with pytest.raises(ValueError, match="rate_hz: must be finite"):
        P.parse(_Params, {"rate_hz": float("nan")})
    f = tmp_path / "p.yaml"
    f.write_text("rate_hz: 20\n")
    assert P.load_file(f) == {"rate_hz": 20}
    f.write_text("- 1\n")
    with pytest.raises(ValueError, match="mapping"):
        P.load_file(f)


class _Probe(Node):
    Params = _Params
    kind = "probe"
    fail_in: str = ""

    def on_configure(self):
        self.log = ["configure"]
        self.ticks = 0
        self.create_timer(1.0 / self.params.rate_hz, self._tick)

    def _tick(self):
        self.ticks += 1
        if self.fail_in == "tick" and self.ticks == 3:
            raise RuntimeError("boom")
        if self.ticks == 20:
            self.request_stop("done")

    def on_activate(self):
        self.log.append("activate")

    def on_deactivate(self):
        self.log.append("deactivate")

    def on_shutdown(self):
        self.log.append("shutdown")


def test_lifecycle_runs_in_order_and_timers_tick(domain):
    n = _Probe("probe", {"rate_hz": 200})
    assert n.run(install_signals=False) == EXIT_OK
    assert n.log == ["configure", "activate", "deactivate", "shutdown"]
    assert n.ticks == 20 and n.lifecycle == State.FINALIZED
    st = n.stats()
    assert st["stop_reason"] == "done" and st["timers"][0]["ticks"] == 20 and st["params"]["rate_hz"] == 200.0


def test_failure_still_deactivates_and_shuts_down(domain, capsys):
    n = _Probe("probe", {"rate_hz": 200})
    n.fail_in = "tick"
    assert n.run(install_signals=False) == EXIT_FAILED
    assert n.log[-2:] == ["deactivate", "shutdown"] and "RuntimeError: boom" in n.error


def test_sigterm_stops_cleanly(domain):
    n = _Probe("probe", {"rate_hz": 1.0})
    threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGTERM)).start()
    old = signal.getsignal(signal.SIGTERM)
    try:
        assert n.run() == EXIT_OK
    finally:
        signal.signal(signal.SIGTERM, old)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    assert n.stats()["stop_reason"] == "SIGTERM" and n.log[-1] == "shutdown"


def test_bad_params_and_lifecycle_misuse(domain):
    with pytest.raises(ValueError, match="speed: unknown key"):
        _Probe("p", {"speed": 1})
    n = _Probe("p", {})
    with pytest.raises(RuntimeError, match="activate from UNCONFIGURED"):
        n.activate()
