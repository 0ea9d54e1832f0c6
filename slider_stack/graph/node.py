"""Node base: lifecycle (configure, activate, deactivate, shutdown), parameters, rate timers, clean signals.

A node is a thin shell: a subclass declares `Params` (a frozen dataclass), creates its publishers,
subscriptions and timers in `on_configure`, and wires them to a core owned elsewhere. `run()` drives the
lifecycle in one thread (callbacks and timers never race), publishes `node_status` once a second, stops on
SIGINT/SIGTERM or `request_stop`, and always runs `on_deactivate` and `on_shutdown` (the motor controller
disables its motors there). Exit codes: 0 clean stop, 1 the node failed, 2 bad parameters.
"""

from __future__ import annotations

import gc
import json
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from enum import IntEnum
from typing import Any, ClassVar

from slider_stack.graph import messages as M
from slider_stack.graph import params as P
from slider_stack.graph import topics as TOP
from slider_stack.graph.timing import RateTimer, TimerStats
from slider_stack.graph.transport import Context, Publisher, QosProfile, Subscription

STATUS_TOPIC = "slider/node_status"
EXIT_OK, EXIT_FAILED, EXIT_BAD_PARAMS = 0, 1, 2


class State(IntEnum):
    """Lifecycle states (ROS 2 managed-node primary states)."""

    UNCONFIGURED = 0
    INACTIVE = 1
    ACTIVE = 2
    FINALIZED = 3
    ERROR = 4


@dataclass(frozen=True)
class NoParams:
    """A node without parameters."""


@dataclass(frozen=True)
class Port:
    """A node's named, typed input or output: topic (ROS name), message type, QoS profile, receive mode."""

    topic: str
    msg_type: type
    qos: str = "default"
    mode: str = "message"  # inputs: "message" (IdlStruct), "arrays" (cdr.ArrayMessage) or "raw" (bytes)


def now_ns() -> int:
    """Wall clock, ns (ROS stamps)."""
    return time.time_ns()


def stamp_header(frame_id: str = "", ns: int | None = None) -> M.Header:
    """A Header stamped now (or at `ns`)."""
    return M.Header(M.Time.from_ns(now_ns() if ns is None else ns), frame_id)


class NodeError(RuntimeError):
    """A node's core reported a fault it cannot continue from."""


class Node:
    """Base of every node; subclasses override the `on_*` hooks and set `Params`."""

    Params: ClassVar[type] = NoParams
    kind: ClassVar[str] = "node"

    def __init__(self, name: str, params: Mapping[str, Any] | Any = None, ctx: Context | None = None,
                 robot: str | None = None) -> None:
        self.name = name
        self.params = params if isinstance(params, self.Params) else P.parse(self.Params, params, f"node {name}")
        self.robot_path = robot
        self._owns_ctx = ctx is None
        self.ctx = ctx if ctx is not None else Context()
        self.lifecycle = State.UNCONFIGURED
        self.timers: list[RateTimer] = []
        self._stop_reason: str | None = None
        self.error: str = ""
        self._status_pub: Publisher | None = None
        self._status_next = 0

    # ---------------------------------------------------------------- declared ports
    @classmethod
    def inputs(cls, params: Any) -> dict[str, Port]:
        """Named inputs for these parameters; `configure` subscribes them, calling `handle_<name>` if defined."""
        return {}

    @classmethod
    def outputs(cls, params: Any) -> dict[str, Port]:
        """Named outputs for these parameters; `configure` creates their publishers in `self.out`."""
        return {}

    # ---------------------------------------------------------------- hooks
    def on_configure(self) -> None:
        """Create endpoints and timers, open devices."""

    def on_activate(self) -> None:
        """Start acting (enable motors, start streaming)."""

    def on_deactivate(self) -> None:
        """Stop acting (stop sending goals; the motor controller disables motors)."""

    def on_shutdown(self) -> None:
        """Release devices and files."""

    def extra_stats(self) -> dict[str, Any]:
        """Node-specific numbers for the stats file."""
        return {}

    # ---------------------------------------------------------------- API for subclasses
    def publisher(self, topic: str, msg_type: type, qos: str | QosProfile = "default") -> Publisher:
        """A publisher on `topic` (ROS name, without rt/), listed under this node for ROS 2 tools.

        The topics ROS 2 tools read (`topics.TOOL_QOS`) are written with that QoS whatever `qos` says.
        """
        return self.ctx.publisher(topic, msg_type, TOP.published_qos(topic, qos), node=self.name)

    def subscription(self, topic: str, msg_type: type, callback: Callable[[Any], None] | None = None,
                     qos: str | QosProfile = "default", mode: str = "message") -> Subscription:
        """A subscription whose callback runs in this node's thread."""
        return self.ctx.subscription(topic, msg_type, callback, qos, mode, node=self.name)

    def create_timer(self, period_s: float, callback: Callable[[], None], name: str = "main") -> RateTimer:
        """A rate timer (runs only while ACTIVE)."""
        t = RateTimer(name, period_s, callback, time.monotonic_ns())
        self.timers.append(t)
        return t

    def request_stop(self, reason: str = "requested") -> None:
        """Leave `run()` at the next wake-up (safe from signal handlers and other threads)."""
        if self._stop_reason is None:
            self._stop_reason = reason
        self.ctx.wake()

    def fail(self, message: str) -> None:
        """Stop with an error: the node exits 1 after deactivating and shutting down."""
        self.error = message
        self.request_stop("error: " + message)

    @property
    def active(self) -> bool:
        """Whether the node is ACTIVE."""
        return self.lifecycle == State.ACTIVE

    # ---------------------------------------------------------------- lifecycle
    def configure(self) -> None:
        """UNCONFIGURED -> INACTIVE."""
        if self.lifecycle != State.UNCONFIGURED:
            raise RuntimeError(f"configure from {self.lifecycle.name}")
        self.ctx.declare_node(self.name)  # ROS 2 tools list the node and the endpoints made below
        self._status_pub = self.publisher(STATUS_TOPIC, M.NodeStatus, "default")
        self.out: dict[str, Publisher] = {k: self.publisher(p.topic, p.msg_type, p.qos)
                                          for k, p in self.outputs(self.params).items()}
        self.inp: dict[str, Subscription] = {
            k: self.subscription(p.topic, p.msg_type, getattr(self, f"handle_{k}", None), p.qos, p.mode)
            for k, p in self.inputs(self.params).items()}
        self.on_configure()
        self.lifecycle = State.INACTIVE

    def activate(self) -> None:
        """INACTIVE -> ACTIVE."""
        if self.lifecycle != State.INACTIVE:
            raise RuntimeError(f"activate from {self.lifecycle.name}")
        # before on_activate, which may start real-time threads (the motor controller's loop): a full collection
        # holds the GIL for ~15 ms, and run after it, it made the loop's first tick miss its deadline
        gc.collect()
        gc.freeze()  # everything built so far is permanent: later collections skip it (shorter GC pauses)
        self.on_activate()
        now = time.monotonic_ns()
        for t in self.timers:
            t.reset_phase(now)
        self.lifecycle = State.ACTIVE

    def deactivate(self) -> None:
        """ACTIVE -> INACTIVE."""
        if self.lifecycle == State.ACTIVE:
            self.lifecycle = State.INACTIVE
            self.on_deactivate()

    def shutdown(self) -> None:
        """Any -> FINALIZED (deactivates first)."""
        if self.lifecycle == State.FINALIZED:
            return
        try:
            self.deactivate()
        finally:
            try:
                self.on_shutdown()
            finally:
                self.lifecycle = State.FINALIZED

    def spin_once(self, max_wait_s: float = 0.1) -> None:
        """Wait for data or the next timer (at most `max_wait_s`), then run what is due."""
        wait_ns = int(max_wait_s * 1e9)
        if self.active and self.timers:
            wait_ns = min(max(min(t.next_ns for t in self.timers) - time.monotonic_ns(), 0), wait_ns)
        self.ctx.spin_once(wait_ns / 1e9)
        if self.active:
            for t in self.timers:
                now = time.monotonic_ns()
                if t.due(now):
                    t.fire(now, time.monotonic_ns)
        if time.monotonic_ns() >= self._status_next:
            self._status_next = time.monotonic_ns() + 1_000_000_000
            self.publish_status()

    def publish_status(self, message: str = "") -> None:
        """Send this node's NodeStatus (state and its main timer's statistics)."""
        if self._status_pub is None:
            return
        s = self.timers[0].stats() if self.timers else None
        self._status_pub.publish(M.NodeStatus(
            header=stamp_header(), node=self.name, state=int(self.lifecycle), rate_hz=s.rate_hz if s else 0.0,
            ticks=s.ticks if s else 0, deadline_misses=s.deadline_misses if s else 0,
            # the message carries numbers: 0.0 where the window is empty (its tick count says so)
            jitter_p50_us=(s and s.jitter_p50_us) or 0.0, jitter_p99_us=(s and s.jitter_p99_us) or 0.0,
            jitter_max_us=(s and s.jitter_max_us) or 0.0, message=message or self.error))

    def timer_stats(self) -> list[TimerStats]:
        """Statistics of every timer."""
        return [t.stats() for t in self.timers]

    def stats(self) -> dict[str, Any]:
        """Everything worth keeping after the node exits (JSON-able)."""
        return {"node": self.name, "kind": self.kind, "state": self.lifecycle.name, "stop_reason": self._stop_reason,
                "error": self.error, "timers": [s.as_dict() for s in self.timer_stats()],
                "published": {p.topic: p.count for p in self.ctx.publishers},
                "received": {s.topic: s.count for s in self.ctx.subscriptions},
                "params": _jsonable(asdict(self.params)),
                "cpus": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
                **self.extra_stats()}

    def run(self, duration_s: float | None = None, install_signals: bool = True) -> int:
        """The whole lifecycle: configure, activate, spin until stopped, deactivate, shutdown; the exit code."""
        if install_signals:
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda s, f: self.request_stop(signal.Signals(s).name))
        code = EXIT_OK
        try:
            self.configure()
            if self._stop_reason is None:  # a stop during configure: never enable anything
                self.activate()
            self.publish_status("active")
            end = None if duration_s is None else time.monotonic() + duration_s
            while self._stop_reason is None and (end is None or time.monotonic() < end):
                self.spin_once()
        except Exception as e:  # noqa: BLE001  # any failure must still reach shutdown (motors off)
            self.error = f"{type(e).__name__}: {e}"
            traceback.print_exc()
            code = EXIT_FAILED
        finally:
            try:
                self.shutdown()
            except Exception as e:  # noqa: BLE001
                self.error = self.error or f"shutdown: {type(e).__name__}: {e}"
                traceback.print_exc()
                code = EXIT_FAILED
            if self.error:
                code = EXIT_FAILED
            self.publish_status("finalized")
            self._write_stats(code)
            if self._owns_ctx:
                self.ctx.close()
        return code

    def _write_stats(self, code: int) -> None:
        path = os.environ.get("SLIDER_NODE_STATS")
        if path:
            try:
                with open(path, "w") as f:
                    json.dump({**self.stats(), "exit_code": code}, f, indent=1, default=str)
            except OSError as e:
                print(f"{self.name}: cannot write stats to {path}: {e}", file=sys.stderr)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x if isinstance(x, (int, float, str, bool, type(None))) else str(x)
