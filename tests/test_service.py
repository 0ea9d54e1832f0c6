"""The service-thread owner: idempotent start and stop, joined, a crashed loop surfaced."""

from __future__ import annotations

import threading

import pytest

from slider_stack.service import ServiceThread


def test_start_and_stop_are_idempotent_and_stop_joins() -> None:
    started = []
    stop = threading.Event()

    def loop() -> None:
        started.append(threading.current_thread().name)
        stop.wait()

    svc = ServiceThread(loop, "t-loop", stop)
    assert svc.start() is svc and svc.start() is svc  # a second start does not start a second loop
    assert svc.join(0.05) is False and svc.running
    svc.stop()
    assert not svc.running and started == ["t-loop"]
    svc.stop()  # again: nothing
    svc.start()  # a stopped service starts afresh (the stop event cleared)
    svc.stop()
    assert started == ["t-loop", "t-loop"]


def test_a_crashed_loop_is_surfaced() -> None:
    def loop() -> None:
        raise ZeroDivisionError("boom")

    svc = ServiceThread(loop, "t-crash").start()
    assert svc.join(5.0)
    with pytest.raises(RuntimeError, match="t-crash: the loop ended with ZeroDivisionError: boom"):
        svc.check()


def test_the_loop_may_stop_itself() -> None:
    svc: ServiceThread

    def loop() -> None:
        svc.stop()  # from its own thread: sets the event, does not join itself

    svc = ServiceThread(loop, "t-self")
    svc.start()
    assert svc.join(5.0) and svc.stop_event.is_set() and svc.error is None


def test_stop_waits_at_most_its_timeout() -> None:
    release = threading.Event()
    svc = ServiceThread(lambda: release.wait(30.0), "t-stuck", join_timeout_s=30.0).start()  # ignores the stop
    svc.stop(timeout=0.01)  # returns although the loop runs on
    stuck = [t for t in threading.enumerate() if t.name == "t-stuck"]
    assert svc.stop_event.is_set() and len(stuck) == 1 and stuck[0].is_alive()
    release.set()
    stuck[0].join(30.0)
    assert not stuck[0].is_alive()
