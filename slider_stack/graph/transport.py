"""Cyclone DDS transport with ROS 2's conventions: `rt/<name>` topics, ROS 2 types, CDR, ROS 2 QoS profiles.

A `Context` is one DDS participant (one per process, like a ROS 2 context). It makes publishers and
subscriptions, and `spin_once(timeout)` waits on one WaitSet and runs the callbacks of whatever arrived, in the
caller's thread (one thread per node: callbacks never race). Hot-path types (`graph.cdr.ARRAY_TYPES`) can be
sent and received as numpy arrays through the fixed-layout codec, bypassing the generic Python serializer.

With no `CYCLONEDDS_URI` set, the shipped loopback configuration (unicast discovery on 127.0.0.1, no multicast) is
used; `SLIDER_DDS=network` leaves Cyclone's defaults (multicast discovery across machines, as ROS 2 does).
The domain is `ROS_DOMAIN_ID` (default 0), as in ROS 2.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from typing import Any, Generic, TypeVar

from cyclonedds._clayer import ddspy_take, ddspy_write
from cyclonedds.core import GuardCondition, InstanceState, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from slider_stack.graph import cdr

T = TypeVar("T")
_ANY_STATE = SampleState.Any | ViewState.Any | InstanceState.Any


# ---------------------------------------------------------------- names
def dds_topic(name: str) -> str:
    """The DDS topic of a ROS 2 topic name: "/joint_states" or "joint_states" -> "rt/joint_states"."""
    if not isinstance(name, str) or not name.strip("/"):
        raise ValueError(f"topic name must be a non-empty string like 'joint_states', got {name!r}")
    bare = name.strip("/")
    for part in bare.split("/"):
        if not part or not (part[0].isalpha() or part[0] == "_") or not all(c.isalnum() or c == "_" for c in part):
            raise ValueError(f"invalid ROS 2 topic name {name!r}: use letters, digits and _ between slashes")
    return "rt/" + bare


# ---------------------------------------------------------------- QoS
@dataclass(frozen=True)
class QosProfile:
    """A ROS 2 QoS profile: reliability, durability and keep-last depth."""

    reliable: bool = True
    transient_local: bool = False
    depth: int = 10

    def __post_init__(self) -> None:
        if not isinstance(self.depth, int) or self.depth < 1:
            raise ValueError(f"QoS depth must be a positive int, got {self.depth!r}")

    def to_dds(self) -> Qos:
        """The Cyclone Qos object (XCDR1 data representation, as ROS 2 Humble writes)."""
        return Qos(
            Policy.Reliability.Reliable(duration(milliseconds=100)) if self.reliable else Policy.Reliability.BestEffort,
            Policy.Durability.TransientLocal if self.transient_local else Policy.Durability.Volatile,
            Policy.History.KeepLast(self.depth),
            Policy.DataRepresentation(use_cdrv0_representation=True),
        )


# ROS 2 (rclcpp/rclpy) profiles of the same names; "latched" is the usual transient-local depth-1 pattern.
PROFILES: dict[str, QosProfile] = {
    "default": QosProfile(reliable=True, transient_local=False, depth=10),
    "sensor_data": QosProfile(reliable=False, transient_local=False, depth=5),
    "latched": QosProfile(reliable=True, transient_local=True, depth=1),
    "system_default": QosProfile(reliable=True, transient_local=False, depth=1),
}


def qos_profile(qos: str | QosProfile) -> QosProfile:
    """A QosProfile from a profile name or itself."""
    if isinstance(qos, QosProfile):
        return qos
    if qos not in PROFILES:
        raise ValueError(f"unknown QoS profile {qos!r}; choose one of {sorted(PROFILES)}")
    return PROFILES[qos]


# ---------------------------------------------------------------- configuration
def default_config_uri() -> str:
    """file:// URI of the shipped loopback Cyclone configuration."""
    path = resources.files("slider_stack.graph").joinpath("config/cyclonedds_loopback.xml")
    return "file://" + str(path)


def apply_default_config(env: dict[str, str] | None = None) -> dict[str, str]:
    """Set CYCLONEDDS_URI in `env` (default os.environ) to the loopback config unless set or SLIDER_DDS=network."""
    env = os.environ if env is None else env
    if env.get("SLIDER_DDS", "loopback") not in ("loopback", "network"):
        raise ValueError(f"SLIDER_DDS must be 'loopback' or 'network', got {env['SLIDER_DDS']!r}")
    if "CYCLONEDDS_URI" not in env and env.get("SLIDER_DDS", "loopback") == "loopback":
        env["CYCLONEDDS_URI"] = default_config_uri()
    return env


def domain_id_from_env() -> int:
    """ROS_DOMAIN_ID (default 0), validated (0..232)."""
    raw = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    try:
        d = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer 0..232, got {raw!r}") from None
    if not 0 <= d <= 232:
        raise ValueError(f"ROS_DOMAIN_ID must be 0..232, got {d}")
    return d


# ---------------------------------------------------------------- endpoints
class Publisher(Generic[T]):
    """Writes one topic; `publish(msg)` for any type, `publish_arrays(...)` for hot-path types."""

    def __init__(self, ctx: Context, topic: str, msg_type: type[T], qos: str | QosProfile = "default") -> None:
        self.topic = topic
        self.msg_type = msg_type
        self.qos = qos_profile(qos)
        self._writer = DataWriter(ctx.participant, ctx.topic(topic, msg_type), qos=self.qos.to_dds())
        self._codec = cdr.codec(msg_type) if msg_type in cdr.ARRAY_TYPES else None
        self._flat = cdr.FlatCodec(msg_type) if msg_type in cdr.FLAT_TYPES else None
        self.count = 0

    def publish(self, msg: T) -> None:
        """Send one message (generic Cyclone serializer)."""
        if not isinstance(msg, self.msg_type):
            raise TypeError(f"{self.topic} carries {self.msg_type.__name__}, got {type(msg).__name__}")
        self._writer.write(msg)
        self.count += 1

    def publish_raw(self, data: bytes) -> None:
        """Send CDR bytes (with encapsulation header) as they are."""
        if len(data) % 4:
            data = data + b"\x00" * (-len(data) % 4)
        ret = ddspy_write(self._writer._ref, data)
        if ret < 0:
            raise RuntimeError(f"DDS write on {self.topic} failed ({ret})")
        self.count += 1

    def publish_arrays(self, names: Any, stamp_ns: int | None = None, frame_id: str = "", **arrays: Any) -> None:
        """Send a hot-path message from numpy arrays (fixed-layout codec); stamp defaults to now (wall clock)."""
        if self._codec is None:
            raise TypeError(f"{self.msg_type.__name__} has no array codec; use publish()")
        self.publish_raw(self._codec.encode(time.time_ns() if stamp_ns is None else stamp_ns, names, frame_id,
                                            **arrays))

    def publish_flat(self, strings: Any, values: Any, stamp_ns: int | None = None) -> None:
        """Send a flat message (Imu, Odometry, PoseStamped, TwistStamped) from its strings and float64 values."""
        if self._flat is None:
            raise TypeError(f"{self.msg_type.__name__} has no flat codec; use publish()")
        self.publish_raw(self._flat.encode(time.time_ns() if stamp_ns is None else stamp_ns, strings, values))

    def matched(self) -> int:
        """Number of matched subscriptions."""
        return len(self._writer.get_matched_subscriptions())


class Subscription(Generic[T]):
    """Reads one topic and calls `callback` for each sample from `Context.spin_once`.

    mode "message": callback(msg_instance); "arrays": callback(cdr.ArrayMessage) (header + names + arrays
    types); "flat": callback(cdr.FlatMessage) (header + strings + float64 types); "raw": callback(cdr_bytes). `last` keeps the newest delivered value, `count` the number delivered.
    """

    def __init__(self, ctx: Context, topic: str, msg_type: type[T], callback: Callable[[Any], None] | None,
                 qos: str | QosProfile = "default", mode: str = "message") -> None:
        if mode not in ("message", "arrays", "flat", "raw"):
            raise ValueError(f"mode must be 'message', 'arrays', 'flat' or 'raw', got {mode!r}")
        self.topic = topic
        self.msg_type = msg_type
        self.qos = qos_profile(qos)
        self.mode = mode
        self.callback = callback
        self._reader = DataReader(ctx.participant, ctx.topic(topic, msg_type), qos=self.qos.to_dds())
        self.condition = ReadCondition(self._reader, _ANY_STATE)
        self._codec: Any = cdr.codec(msg_type) if mode == "arrays" else (
            cdr.FlatCodec(msg_type) if mode == "flat" else None)
        self.count = 0
        self.errors = 0
        self.last: Any = None

    def _decode(self, data: bytes) -> Any:
        if self.mode == "raw":
            return data
        if self._codec is not None:
            return self._codec.decode(data)
        return self.msg_type.deserialize(data)

    def take(self, limit: int = 64) -> list[Any]:
        """Take and decode what has arrived (no callbacks); undecodable samples are counted in `errors`."""
        ret = ddspy_take(self._reader._ref, _ANY_STATE, limit)
        if isinstance(ret, int):
            raise RuntimeError(f"DDS take on {self.topic} failed ({ret})")
        out = []
        for data, info in ret:
            if not info.valid_data:
                continue
            try:
                out.append(self._decode(data))
            except (ValueError, TypeError, IndexError, UnicodeDecodeError, Exception):  # noqa: BLE001
                self.errors += 1  # a malformed sample from a foreign writer must not kill the node
        return out

    def dispatch(self) -> int:
        """Take everything available and run the callback on each; returns how many."""
        items = self.take()
        for item in items:
            self.last = item
            self.count += 1
            if self.callback is not None:
                self.callback(item)
        return len(items)

    def matched(self) -> int:
        """Number of matched publications."""
        return len(self._reader.get_matched_publications())


class Context:
    """One DDS participant with its WaitSet: makes endpoints and dispatches their callbacks."""

    def __init__(self, domain_id: int | None = None) -> None:
        apply_default_config()
        self.domain_id = domain_id_from_env() if domain_id is None else int(domain_id)
        self.participant = DomainParticipant(self.domain_id)
        self._topics: dict[str, Topic] = {}
        self._waitset = WaitSet(self.participant)
        self._guard = GuardCondition(self.participant)
        self._waitset.attach(self._guard)
        self.subscriptions: list[Subscription] = []
        self.publishers: list[Publisher] = []

    def topic(self, name: str, msg_type: type) -> Topic:
        """The (cached) DDS topic `rt/<name>` of `msg_type`; a second type on one name is an error."""
        dds_name = dds_topic(name)
        t = self._topics.get(dds_name)
        if t is None:
            t = self._topics[dds_name] = Topic(self.participant, dds_name, msg_type)
        elif t.data_type is not msg_type:
            raise TypeError(f"topic {name} already carries {t.data_type.__name__}, not {msg_type.__name__}")
        return t

    def publisher(self, topic: str, msg_type: type[T], qos: str | QosProfile = "default") -> Publisher[T]:
        """A publisher on `topic`."""
        pub = Publisher(self, topic, msg_type, qos)
        self.publishers.append(pub)
        return pub

    def subscription(self, topic: str, msg_type: type[T], callback: Callable[[Any], None] | None = None,
                     qos: str | QosProfile = "default", mode: str = "message") -> Subscription[T]:
        """A subscription on `topic` whose callback runs in `spin_once`."""
        sub = Subscription(self, topic, msg_type, callback, qos, mode)
        self._waitset.attach(sub.condition)
        self.subscriptions.append(sub)
        return sub

    def wake(self) -> None:
        """Make a blocked `spin_once` return (thread- and signal-safe)."""
        self._guard.set(True)

    def spin_once(self, timeout_s: float) -> int:
        """Wait up to `timeout_s` for data (or `wake`), run callbacks; returns how many samples were handled."""
        self._waitset.wait(max(0, int(timeout_s * 1e9)))
        self._guard.set(False)
        return sum(sub.dispatch() for sub in self.subscriptions)

    def close(self) -> None:
        """Delete the participant and everything it made."""
        self.subscriptions.clear()
        self.publishers.clear()
        self._topics.clear()
        self.participant = None  # type: ignore[assignment]  # Cyclone deletes entities when they are collected
