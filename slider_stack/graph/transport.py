"""Cyclone DDS transport with ROS 2's conventions: `rt/<name>` topics, ROS 2 types, CDR, ROS 2 QoS profiles.

A `Context` is one DDS participant (one per process, like a ROS 2 context). It makes publishers and
subscriptions, and `spin_once(timeout)` waits on one WaitSet and runs the callbacks of whatever arrived, in the
caller's thread (one thread per node: callbacks never race). Hot-path types (`graph.cdr.ARRAY_TYPES`) can be
sent and received as numpy arrays through the fixed-layout codec, bypassing the generic Python serializer.

Discovery follows ROS 2's variables (`discovery_from_env`): ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE
(LOCALHOST by default here: unicast discovery on 127.0.0.1, every socket bound to loopback), ROS_STATIC_PEERS,
ROS_LOCALHOST_ONLY; a CYCLONEDDS_URI the user sets is used as it is. Each Context also publishes
`ros_discovery_info` (`graph.rosgraph`) so ROS 2 tools see its nodes with their publishers and subscriptions.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from cyclonedds._clayer import ddspy_take, ddspy_write
from cyclonedds.core import GuardCondition, InstanceState, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from slider_stack.graph import cdr, sockets
from slider_stack.graph.rosgraph import DISCOVERY_QOS, DISCOVERY_TOPIC, GraphInfo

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


_INFINITE = "{sec: 9223372036, nsec: 854775807}"  # RMW_DURATION_INFINITE as rosbag2 writes it


def rosbag2_qos(qos: str | QosProfile, distro: str = "jazzy") -> str:
    """`offered_qos_profiles` as rosbag2 writes it in a channel's metadata (YAML list; Humble writes the enums as
    numbers, Jazzy as names)."""
    q = qos_profile(qos)
    rel = ("reliable", 1) if q.reliable else ("best_effort", 2)
    dur = ("transient_local", 1) if q.transient_local else ("volatile", 2)

    def pick(pair: tuple[str, int]) -> str | int:
        return pair[1] if distro == "humble" else pair[0]

    return (f"- history: {pick(('keep_last', 1))}\n  depth: {q.depth}\n  reliability: {pick(rel)}\n"
            f"  durability: {pick(dur)}\n  deadline: {_INFINITE}\n  lifespan: {_INFINITE}\n"
            f"  liveliness: {pick(('automatic', 1))}\n  liveliness_lease_duration: {_INFINITE}\n"
            "  avoid_ros_namespace_conventions: false")


def qos_profile(qos: str | QosProfile) -> QosProfile:
    """A QosProfile from a profile name or itself."""
    if isinstance(qos, QosProfile):
        return qos
    if qos not in PROFILES:
        raise ValueError(f"unknown QoS profile {qos!r}; choose one of {sorted(PROFILES)}")
    return PROFILES[qos]


# ---------------------------------------------------------------- discovery (ROS 2's environment variables)
RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
LOOPBACK_PEER_INDICES = 32  # participant indices pinged on 127.0.0.1: graph nodes + ROS 2 tools of one domain
SPDP_INTERVAL = "1s"  # how soon a ROS 2 node started later (multicast only, SUBNET) hears us over loopback


@dataclass(frozen=True)
class Discovery:
    """Where this process looks for other participants, from ROS 2's variables (see `discovery_from_env`).

    range LOCALHOST: this machine only, every socket bound to 127.0.0.1, unicast discovery on loopback (no
    multicast); SUBNET: Cyclone's multicast discovery on the machine's network (what ROS 2 does by default);
    OFF: nothing is discovered, not even on this machine; SYSTEM_DEFAULT: Cyclone's own defaults.
    `static_peers` are pinged in LOCALHOST and SUBNET as in ROS 2; `user_config` (CYCLONEDDS_URI) wins over all.
    """

    domain_id: int = 0
    range: str = "LOCALHOST"
    static_peers: tuple[str, ...] = ()
    user_config: str = ""

    @property
    def loopback_only(self) -> bool:
        """Whether every socket must be bound to 127.0.0.1 (checked after the participant is made)."""
        return (not self.user_config and self.range in ("LOCALHOST", "OFF")
                and all(_is_loopback(p) for p in self.static_peers))


def _is_loopback(host: str) -> bool:
    return host == "localhost" or host.startswith("127.")


def domain_id_from_env(env: Mapping[str, str] | None = None) -> int:
    """ROS_DOMAIN_ID (default 0), validated (0..232)."""
    env = os.environ if env is None else env
    raw = env.get("ROS_DOMAIN_ID", "0") or "0"
    try:
        d = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer 0..232, got {raw!r}") from None
    if not 0 <= d <= 232:
        raise ValueError(f"ROS_DOMAIN_ID must be 0..232, got {d}")
    return d


def discovery_from_env(env: Mapping[str, str] | None = None) -> Discovery:
    """The Discovery ROS 2 users ask for: ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS,
    ROS_LOCALHOST_ONLY (the older switch: 1 means LOCALHOST and wins), CYCLONEDDS_URI.

    Unlike ROS 2 (SUBNET), an unset range means LOCALHOST: the control graph is not reachable from other hosts
    unless asked. SLIDER_DDS=network (this stack's older switch) means SUBNET when no range is set.
    """
    env = os.environ if env is None else env
    slider = env.get("SLIDER_DDS", "") or "loopback"
    if slider not in ("loopback", "network"):
        raise ValueError(f"SLIDER_DDS must be 'loopback' or 'network', got {slider!r}")
    rng = (env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "") or ("SUBNET" if slider == "network" else "LOCALHOST"))
    if rng not in RANGES:
        raise ValueError(f"ROS_AUTOMATIC_DISCOVERY_RANGE must be one of {list(RANGES)}, got {rng!r}")
    only = env.get("ROS_LOCALHOST_ONLY", "") or "0"
    if only not in ("0", "1"):
        raise ValueError(f"ROS_LOCALHOST_ONLY must be 0 or 1, got {only!r}")
    peers = tuple(p.strip() for p in env.get("ROS_STATIC_PEERS", "").split(";") if p.strip())
    for p in peers:
        if not all(c.isalnum() or c in ".-_:" for c in p):
            raise ValueError(f"ROS_STATIC_PEERS: {p!r} is not a host name or address (separate peers with ';')")
    if only == "1":
        rng, peers = "LOCALHOST", ()
    return Discovery(domain_id_from_env(env), rng, peers, env.get("CYCLONEDDS_URI", ""))


def cyclone_config(d: Discovery) -> str | None:
    """The Cyclone XML for `d`, or None where Cyclone must read CYCLONEDDS_URI or use its own defaults."""
    if d.user_config or d.range == "SYSTEM_DEFAULT" or (d.range == "SUBNET" and not d.static_peers):
        return None
    general, discovery = [], []
    if d.loopback_only:
        general.append('<Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>')
    peers = list(d.static_peers)
    if d.range != "SUBNET":
        general.append("<AllowMulticast>false</AllowMulticast>")
    if d.range == "OFF":
        discovery.append("<ParticipantIndex>none</ParticipantIndex>")
        discovery.append('<Peers AddLocalhost="false"></Peers>')
    else:
        if d.range == "LOCALHOST":
            peers = list(dict.fromkeys(["127.0.0.1", *peers]))
        # fixed ports (7400 + 250 domain + 10 + 2 index) so that unicast pings find us, and never pruning the
        # pinged addresses: a ROS 2 tool may start at any time
        discovery += ["<ParticipantIndex>auto</ParticipantIndex>",
                      f"<MaxAutoParticipantIndex>{LOOPBACK_PEER_INDICES}</MaxAutoParticipantIndex>",
                      f"<SPDPInterval>{SPDP_INTERVAL}</SPDPInterval>",
                      "<Peers>" + "".join(f'<Peer Address="{p}" PruneDelay="inf"/>' for p in peers) + "</Peers>"]
    return ('<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any">'
            f"<General>{''.join(general)}</General><Discovery>{''.join(discovery)}</Discovery></Domain></CycloneDDS>")


def apply_default_config(env: dict[str, str] | None = None) -> dict[str, str]:
    """Validate the discovery variables of `env` (default os.environ) and return it; each Context configures
    Cyclone from them itself (nothing is written into the environment)."""
    env = os.environ if env is None else env  # type: ignore[assignment]
    discovery_from_env(env)
    return env  # type: ignore[return-value]


# ---------------------------------------------------------------- endpoints
class Publisher(Generic[T]):
    """Writes one topic; `publish(msg)` for any type, `publish_arrays(...)` for hot-path types."""

    def __init__(self, ctx: Context, topic: str, msg_type: type[T], qos: str | QosProfile = "default",
                 dds_name: str | None = None) -> None:
        self.topic = topic
        self.msg_type = msg_type
        self.qos = qos_profile(qos)
        self._writer = DataWriter(ctx.participant, ctx.topic(topic, msg_type, dds_name), qos=self.qos.to_dds())
        self.guid: bytes = self._writer.guid.bytes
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
    types); "flat": callback(cdr.FlatMessage) (header + strings + float64 types); "raw": callback(cdr_bytes).
    `last` keeps the newest delivered value, `count` the number delivered.
    """

    def __init__(self, ctx: Context, topic: str, msg_type: type[T], callback: Callable[[Any], None] | None,
                 qos: str | QosProfile = "default", mode: str = "message", dds_name: str | None = None) -> None:
        if mode not in ("message", "arrays", "flat", "raw"):
            raise ValueError(f"mode must be 'message', 'arrays', 'flat' or 'raw', got {mode!r}")
        self.topic = topic
        self.msg_type = msg_type
        self.qos = qos_profile(qos)
        self.mode = mode
        self.callback = callback
        self._reader = DataReader(ctx.participant, ctx.topic(topic, msg_type, dds_name), qos=self.qos.to_dds())
        self.guid: bytes = self._reader.guid.bytes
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


_DOMAINS: dict[int, list[Any]] = {}  # domain id -> [Domain, number of Contexts using it]: one config per domain


def _open_domain(d: Discovery) -> None:
    """Create the process's Cyclone domain `d.domain_id` with the configuration for `d` (once per domain)."""
    entry = _DOMAINS.get(d.domain_id)
    if entry is not None:
        entry[1] += 1
        return
    config = cyclone_config(d)
    if config is None:
        _DOMAINS[d.domain_id] = [None, 1]  # Cyclone reads CYCLONEDDS_URI or uses its defaults
        return
    before = {s.inode for s in sockets.udp_sockets()}
    if d.loopback_only:
        try:
            with sockets.loopback_binds():
                dom = Domain(d.domain_id, config)
        except sockets.PinError as e:
            raise RuntimeError(f"cannot keep Cyclone's sockets on loopback ({e}); point CYCLONEDDS_URI at a Cyclone "
                               "file of your own to run with Cyclone's binding (0.0.0.0)") from None
        wild = [s for s in sockets.udp_sockets() if s.inode not in before and not s.address.startswith("127.")]
        if wild:
            raise RuntimeError(f"DDS sockets not bound to loopback although discovery is {d.range}: {wild}; "
                               "point CYCLONEDDS_URI at a Cyclone file of your own to run without this check")
    else:
        dom = Domain(d.domain_id, config)
    _DOMAINS[d.domain_id] = [dom, 1]


def _close_domain(domain_id: int) -> None:
    entry = _DOMAINS.get(domain_id)
    if entry is not None:
        entry[1] -= 1
        if entry[1] <= 0:
            del _DOMAINS[domain_id]  # Cyclone deletes the domain (and what is left in it) when it is collected


class Context:
    """One DDS participant with its WaitSet: makes endpoints and dispatches their callbacks.

    `graph` (a `rosgraph.GraphInfo`, published on `ros_discovery_info` at every change) holds the ROS 2 nodes
    made on this participant and their endpoints (`declare_node`; endpoints made with `node=`): one participant
    may carry several nodes, as in ROS 2.
    """

    def __init__(self, domain_id: int | None = None, env: Mapping[str, str] | None = None) -> None:
        disc = discovery_from_env(env)
        if domain_id is not None:
            disc = Discovery(int(domain_id), disc.range, disc.static_peers, disc.user_config)
        self.discovery = disc
        self.domain_id = disc.domain_id
        _open_domain(disc)
        self._domain_open = True
        # the enclave in USER_DATA as rmw writes it: ROS 2's graph cache reads it for each participant
        self.participant = DomainParticipant(self.domain_id, qos=Qos(Policy.Userdata(b"enclave=/;")))
        self.guid: bytes = self.participant.guid.bytes
        self._topics: dict[str, Topic] = {}
        self._waitset = WaitSet(self.participant)
        self._guard = GuardCondition(self.participant)
        self._waitset.attach(self._guard)
        self.subscriptions: list[Subscription] = []
        self.publishers: list[Publisher] = []
        self.graph = GraphInfo(self.guid)
        self._graph_pub: Publisher | None = None

    def topic(self, name: str, msg_type: type, dds_name: str | None = None) -> Topic:
        """The (cached) DDS topic `rt/<name>` (or `dds_name` as it is) of `msg_type`; one type per name."""
        dds_name = dds_name or dds_topic(name)
        t = self._topics.get(dds_name)
        if t is None:
            t = self._topics[dds_name] = Topic(self.participant, dds_name, msg_type)
        elif t.data_type is not msg_type:
            raise TypeError(f"topic {name} already carries {t.data_type.__name__}, not {msg_type.__name__}")
        return t

    def declare_node(self, name: str, namespace: str = "/") -> None:
        """Announce a ROS 2 node on this participant (`ros2 node list` shows it)."""
        self.graph.add_node(name, namespace)
        self._announce()

    def _announce(self) -> None:
        """Publish the graph info as it is now (the writer is made with the first node)."""
        if self._graph_pub is None:
            self._graph_pub = Publisher(self, DISCOVERY_TOPIC, self.graph.ParticipantInfo, QosProfile(**DISCOVERY_QOS),
                                        dds_name=DISCOVERY_TOPIC)
        self._graph_pub.publish(self.graph.message())

    def publisher(self, topic: str, msg_type: type[T], qos: str | QosProfile = "default",
                  node: str | None = None) -> Publisher[T]:
        """A publisher on `topic`; with `node`, listed as that declared node's publisher."""
        pub = Publisher(self, topic, msg_type, qos)
        self.publishers.append(pub)
        if node is not None:
            self.graph.add_endpoint(node, writer=pub.guid)
            self._announce()
        return pub

    def subscription(self, topic: str, msg_type: type[T], callback: Callable[[Any], None] | None = None,
                     qos: str | QosProfile = "default", mode: str = "message",
                     node: str | None = None, dds_name: str | None = None) -> Subscription[T]:
        """A subscription on `topic` whose callback runs in `spin_once`; with `node`, listed under that node;
        `dds_name`: a DDS topic outside ROS 2's `rt/` names (as `ros_discovery_info`)."""
        sub = Subscription(self, topic, msg_type, callback, qos, mode, dds_name)
        self._waitset.attach(sub.condition)
        self.subscriptions.append(sub)
        if node is not None:
            self.graph.add_endpoint(node, reader=sub.guid)
            self._announce()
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
        """Delete the participant and everything it made (and the domain when no other Context uses it)."""
        self.subscriptions.clear()
        self.publishers.clear()
        self._topics.clear()
        if self._graph_pub is not None and self.graph.nodes:
            self.graph.nodes.clear()  # the nodes are gone, as rmw announces when a node is destroyed
            try:
                self._graph_pub.publish(self.graph.message())
            except Exception:  # noqa: BLE001  # the participant may already be going away
                pass
        self._graph_pub = None
        self.participant = None  # type: ignore[assignment]  # Cyclone deletes entities when they are collected
        if self._domain_open:
            self._domain_open = False
            _close_domain(self.domain_id)
