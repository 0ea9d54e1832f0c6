"""ROS 2 messages as Cyclone DDS types: the standard ones the stack uses and our own `slider_msgs`.

Each class is an IdlStruct whose DDS type name is ROS 2's (`<pkg>::msg::dds_::<Name>_`), so the CDR bytes on the
wire are those of a ROS 2 node (tests compare them with the `rosbags` serializer) and ROS 2 tools see the topics.
The ROS `.msg` text of every type is derived from these classes (`graph.rosidl`), so there is one definition.
Units are ROS's (REP 103): m, rad, s, N, Nm; stamps are `builtin_interfaces/Time` (wall clock, as in ROS).
"""

# No `from __future__ import annotations`: cyclonedds resolves the field annotations at runtime.

from dataclasses import dataclass, field

import cyclonedds.idl.annotations as annotate
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint8, uint32, uint64


def _t(pkg: str, name: str) -> str:
    return f"{pkg}::msg::dds_::{name}_"


# ---------------------------------------------------------------- builtin_interfaces
@dataclass
@annotate.final
class Time(IdlStruct, typename=_t("builtin_interfaces", "Time")):
    """builtin_interfaces/Time: seconds and nanoseconds since the epoch."""

    sec: int32 = 0
    nanosec: uint32 = 0

    @classmethod
    def from_ns(cls, ns: int) -> "Time":
        """A Time from integer nanoseconds."""
        return cls(int(ns // 1_000_000_000), int(ns % 1_000_000_000))

    def to_ns(self) -> int:
        """Integer nanoseconds."""
        return self.sec * 1_000_000_000 + self.nanosec


@dataclass
@annotate.final
class Duration(IdlStruct, typename=_t("builtin_interfaces", "Duration")):
    """builtin_interfaces/Duration."""

    sec: int32 = 0
    nanosec: uint32 = 0


# ---------------------------------------------------------------- std_msgs
@dataclass
@annotate.final
class Header(IdlStruct, typename=_t("std_msgs", "Header")):
    """std_msgs/Header: stamp and coordinate frame."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
@annotate.final
class String(IdlStruct, typename=_t("std_msgs", "String")):
    """std_msgs/String."""

    data: str = ""


@dataclass
@annotate.final
class Bool(IdlStruct, typename=_t("std_msgs", "Bool")):
    """std_msgs/Bool."""

    data: bool = False


# ---------------------------------------------------------------- geometry_msgs
@dataclass
@annotate.final
class Vector3(IdlStruct, typename=_t("geometry_msgs", "Vector3")):
    """geometry_msgs/Vector3."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Point(IdlStruct, typename=_t("geometry_msgs", "Point")):
    """geometry_msgs/Point, m."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Quaternion(IdlStruct, typename=_t("geometry_msgs", "Quaternion")):
    """geometry_msgs/Quaternion (x, y, z, w; identity by default as in ROS)."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
@annotate.final
class Pose(IdlStruct, typename=_t("geometry_msgs", "Pose")):
    """geometry_msgs/Pose."""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
@annotate.final
class PoseStamped(IdlStruct, typename=_t("geometry_msgs", "PoseStamped")):
    """geometry_msgs/PoseStamped."""

    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
@annotate.final
class PoseWithCovariance(IdlStruct, typename=_t("geometry_msgs", "PoseWithCovariance")):
    """geometry_msgs/PoseWithCovariance (row-major 6x6 over x, y, z, rot x, rot y, rot z)."""

    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@annotate.final
class Twist(IdlStruct, typename=_t("geometry_msgs", "Twist")):
    """geometry_msgs/Twist: linear m/s, angular rad/s."""

    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
@annotate.final
class TwistStamped(IdlStruct, typename=_t("geometry_msgs", "TwistStamped")):
    """geometry_msgs/TwistStamped."""

    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
@annotate.final
class TwistWithCovariance(IdlStruct, typename=_t("geometry_msgs", "TwistWithCovariance")):
    """geometry_msgs/TwistWithCovariance."""

    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@annotate.final
class Transform(IdlStruct, typename=_t("geometry_msgs", "Transform")):
    """geometry_msgs/Transform."""

    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
@annotate.final
class TransformStamped(IdlStruct, typename=_t("geometry_msgs", "TransformStamped")):
    """geometry_msgs/TransformStamped: the pose of child_frame_id in header.frame_id."""

    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


# ---------------------------------------------------------------- tf2_msgs, nav_msgs
@dataclass
@annotate.final
class TFMessage(IdlStruct, typename=_t("tf2_msgs", "TFMessage")):
    """tf2_msgs/TFMessage (the /tf topic)."""

    transforms: sequence[TransformStamped] = field(default_factory=list)


@dataclass
@annotate.final
class Odometry(IdlStruct, typename=_t("nav_msgs", "Odometry")):
    """nav_msgs/Odometry: pose in header.frame_id, twist in child_frame_id (the estimator's robot state)."""

    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


# ---------------------------------------------------------------- sensor_msgs
@dataclass
@annotate.final
class JointState(IdlStruct, typename=_t("sensor_msgs", "JointState")):
    """sensor_msgs/JointState: position rad or m, velocity rad/s or m/s, effort Nm or N."""

    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
@annotate.final
class Imu(IdlStruct, typename=_t("sensor_msgs", "Imu")):
    """sensor_msgs/Imu: orientation, angular velocity rad/s, linear acceleration m/s^2 (covariance[0] = -1: none)."""

    header: Header = field(default_factory=Header)
    orientation: Quaternion = field(default_factory=Quaternion)
    orientation_covariance: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    angular_velocity: Vector3 = field(default_factory=Vector3)
    angular_velocity_covariance: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    linear_acceleration: Vector3 = field(default_factory=Vector3)
    linear_acceleration_covariance: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)


@dataclass
@annotate.final
class Joy(IdlStruct, typename=_t("sensor_msgs", "Joy")):
    """sensor_msgs/Joy: axes in [-1, 1], buttons 0/1."""

    header: Header = field(default_factory=Header)
    axes: sequence[float32] = field(default_factory=list)
    buttons: sequence[int32] = field(default_factory=list)


# ---------------------------------------------------------------- slider_msgs (our package)
@dataclass
@annotate.final
class MotorCommand(IdlStruct, typename=_t("slider_msgs", "MotorCommand")):
    """slider_msgs/MotorCommand: MIT-mode goals per motor (output side): rad, rad/s, Nm, Nm/rad, Nm s/rad."""

    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    torque: sequence[float64] = field(default_factory=list)
    kp: sequence[float64] = field(default_factory=list)
    kd: sequence[float64] = field(default_factory=list)


@dataclass
@annotate.final
class MotorState(IdlStruct, typename=_t("slider_msgs", "MotorState")):
    """slider_msgs/MotorState: feedback per motor: rad, rad/s, Nm, deg C, error code (0 = none)."""

    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    torque: sequence[float64] = field(default_factory=list)
    temperature: sequence[float32] = field(default_factory=list)
    error: sequence[uint8] = field(default_factory=list)


@dataclass
@annotate.final
class JointCommand(IdlStruct, typename=_t("slider_msgs", "JointCommand")):
    """slider_msgs/JointCommand: joint goals; empty kp/kd/velocity/effort mean the controller's defaults / zero."""

    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)
    kp: sequence[float64] = field(default_factory=list)
    kd: sequence[float64] = field(default_factory=list)


@dataclass
@annotate.final
class ControllerStatus(IdlStruct, typename=_t("slider_msgs", "ControllerStatus")):
    """slider_msgs/ControllerStatus: the motor controller's state, watchdog and faults."""

    __ros_constants__ = (("uint8", "DISABLED", 0), ("uint8", "ENABLED", 1), ("uint8", "ERROR", 2),
                         ("uint8", "ESTOP", 3))
    header: Header = field(default_factory=Header)
    state: uint8 = 0
    enabled: bool = False
    goal_age: float64 = 0.0  # s since the last goal; inf before the first
    watchdog_tripped: bool = False
    error: str = ""
    motor_error: sequence[uint8] = field(default_factory=list)


@dataclass
@annotate.final
class OperatorCommand(IdlStruct, typename=_t("slider_msgs", "OperatorCommand")):
    """slider_msgs/OperatorCommand: the operator's enable and e-stop (e-stop wins and latches)."""

    header: Header = field(default_factory=Header)
    enable: bool = False
    estop: bool = False
    source: str = ""


@dataclass
@annotate.final
class NodeStatus(IdlStruct, typename=_t("slider_msgs", "NodeStatus")):
    """slider_msgs/NodeStatus: a node's lifecycle state and its rate timer's statistics (us)."""

    __ros_constants__ = (("uint8", "UNCONFIGURED", 0), ("uint8", "INACTIVE", 1), ("uint8", "ACTIVE", 2),
                         ("uint8", "FINALIZED", 3), ("uint8", "ERROR", 4))
    header: Header = field(default_factory=Header)
    node: str = ""
    state: uint8 = 0
    rate_hz: float64 = 0.0
    ticks: uint64 = 0
    deadline_misses: uint64 = 0
    jitter_p50_us: float64 = 0.0
    jitter_p99_us: float64 = 0.0
    jitter_max_us: float64 = 0.0
    message: str = ""


STANDARD = (Time, Duration, Header, String, Bool, Vector3, Point, Quaternion, Pose, PoseStamped, PoseWithCovariance,
            Twist, TwistStamped, TwistWithCovariance, Transform, TransformStamped, TFMessage, Odometry, JointState,
            Imu, Joy)
SLIDER = (MotorCommand, MotorState, JointCommand, ControllerStatus, OperatorCommand, NodeStatus)
ALL = STANDARD + SLIDER
