"""ROS 2 graph information: `ros_discovery_info`, so `ros2 node list` / `get_node_names()` see our nodes.

DDS only knows participants and endpoints; ROS 2's node names come from the `ros_discovery_info` topic (no `rt/`
prefix), on which every participant publishes one rmw_dds_common/msg/ParticipantEntitiesInfo: its own GID and,
for each of its nodes, the namespace, the name and the GIDs of the node's readers and writers. A GID is the DDS
GUID (16 bytes) in Jazzy and later, the GUID padded with zeros to 24 bytes in Humble and earlier; the two layouts
do not interoperate, so one is chosen per process: SLIDER_ROS_DISTRO=humble (default jazzy). The writer's QoS is
rmw's: reliable, transient local, keep last 1 (a tool that starts later gets the latest sample).
"""

# No `from __future__ import annotations`: cyclonedds resolves the field annotations of the types made below.

import os
from dataclasses import dataclass, field
from typing import Any

import cyclonedds.idl.annotations as annotate
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, sequence, uint8

DISCOVERY_TOPIC = "ros_discovery_info"
DISCOVERY_QOS = {"reliable": True, "transient_local": True, "depth": 1}  # rmw's for ros_discovery_info
GID_SIZES = {"jazzy": 16, "humble": 24}


def _name_ok(part: str) -> bool:
    return bool(part) and (part[0].isalpha() or part[0] == "_") and all(c.isalnum() or c == "_" for c in part)


def validate_node_name(name: str, namespace: str = "/") -> None:
    """ROS 2's rules: a name of letters, digits and _ not starting with a digit; an absolute namespace."""
    if not isinstance(name, str) or not _name_ok(name):
        raise ValueError(f"invalid ROS 2 node name {name!r}: letters, digits and _, not starting with a digit")
    if not namespace.startswith("/") or (namespace != "/" and not all(_name_ok(p) for p in namespace[1:].split("/"))):
        raise ValueError(f"invalid ROS 2 namespace {namespace!r}: absolute, like '/' or '/robot'")


def ros_distro(env: Any = None) -> str:
    """SLIDER_ROS_DISTRO (jazzy or humble, default jazzy): which GID layout `ros_discovery_info` uses."""
    env = os.environ if env is None else env
    distro = (env.get("SLIDER_ROS_DISTRO", "") or "jazzy").lower()
    if distro not in GID_SIZES:
        raise ValueError(f"SLIDER_ROS_DISTRO must be one of {sorted(GID_SIZES)}, got {distro!r}")
    return distro


def _types(size: int) -> tuple[type, type, type]:
    """Gid, NodeEntitiesInfo and ParticipantEntitiesInfo with a `size`-byte GID (rmw_dds_common's DDS names)."""

    @dataclass
    @annotate.final
    class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
        data: array[uint8, size] = field(default_factory=lambda: [0] * size)

    @dataclass
    @annotate.final
    class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
        node_namespace: str = "/"
        node_name: str = ""
        reader_gid_seq: sequence[Gid] = field(default_factory=list)
        writer_gid_seq: sequence[Gid] = field(default_factory=list)

    @dataclass
    @annotate.final
    class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
        gid: Gid = field(default_factory=Gid)
        node_entities_info_seq: sequence[NodeEntitiesInfo] = field(default_factory=list)

    return Gid, NodeEntitiesInfo, ParticipantEntitiesInfo


_TYPES: dict[int, tuple[type, type, type]] = {}


def types_for(distro: str) -> tuple[type, type, type]:
    """The (Gid, NodeEntitiesInfo, ParticipantEntitiesInfo) classes of a distribution (made once)."""
    size = GID_SIZES[distro]
    if size not in _TYPES:
        _TYPES[size] = _types(size)
    return _TYPES[size]


def to_gid(guid: bytes, distro: str) -> Any:
    """rmw's GID of a 16-byte DDS GUID: the GUID, zero-padded to the distribution's GID size."""
    size = GID_SIZES[distro]
    return types_for(distro)[0](list(guid[:16].ljust(size, b"\0")))


@dataclass
class NodeEntry:
    """One node's announced endpoints (DDS GUIDs)."""

    namespace: str
    readers: list[bytes] = field(default_factory=list)
    writers: list[bytes] = field(default_factory=list)


class GraphInfo:
    """The nodes of one participant and their endpoints, and the ParticipantEntitiesInfo that describes them
    (the transport's Context publishes it on every change)."""

    def __init__(self, participant_guid: bytes, distro: str | None = None) -> None:
        self.distro = distro or ros_distro()
        self.Gid, self.NodeInfo, self.ParticipantInfo = types_for(self.distro)
        self.participant_guid = participant_guid
        self.nodes: dict[str, NodeEntry] = {}

    def gid(self, guid: bytes) -> Any:
        """The rmw GID of a DDS GUID for this distribution."""
        return to_gid(guid, self.distro)

    def add_node(self, name: str, namespace: str = "/") -> None:
        """Add a node (a second one of the same name on this participant is an error)."""
        validate_node_name(name, namespace)
        if name in self.nodes:
            raise ValueError(f"node {name!r} is already declared on this participant")
        self.nodes[name] = NodeEntry(namespace)

    def add_endpoint(self, node: str, reader: bytes | None = None, writer: bytes | None = None) -> None:
        """List a reader or writer GUID under a declared node."""
        if node not in self.nodes:
            raise ValueError(f"node {node!r} is not declared on this participant (declare_node first)")
        if reader is not None:
            self.nodes[node].readers.append(reader)
        if writer is not None:
            self.nodes[node].writers.append(writer)

    def message(self) -> Any:
        """The ParticipantEntitiesInfo of this participant now."""
        return self.ParticipantInfo(self.gid(self.participant_guid), [
            self.NodeInfo(e.namespace, name, [self.gid(g) for g in e.readers], [self.gid(g) for g in e.writers])
            for name, e in self.nodes.items()])
