"""The stack's topic names and their message types: the one place the wiring's names live.

Nodes take their topic names as parameters defaulting to these; recorder and telemetry subscribe to them.

QoS (writer / readers), transport.PROFILES names: "default" = reliable, volatile, keep last 10 (ROS 2's default);
"sensor_data" = best effort, volatile, keep last 5. A reliable writer matches reliable and best-effort readers,
so the topics tools read (`TOOL_QOS`) are written reliable and the stack's own readers stay best effort (no
acknowledgements, no retransmissions on the loop): a ROS 2 default subscriber matches them.

    joint_states, imu, odom, tf                     default / sensor_data (tf: default)
    joint_goals, motor_goals, cmd_vel, operator,    default / default
    controller_status, slider/node_status
    motor_states, imu/pose, pose, joy, twin/truth   sensor_data / sensor_data
    ros_discovery_info (rosgraph)                   reliable, transient local, keep last 1 (as rmw)
"""

from __future__ import annotations

from typing import Any

from slider_stack.graph import messages as M
from slider_stack.graph.rosidl import ros_type

JOINT_STATES = "joint_states"          # sensor_msgs/JointState, joint space, description order
JOINT_GOALS = "joint_goals"            # slider_msgs/JointCommand, joint space (the policy's output)
MOTOR_STATES = "motor_states"          # slider_msgs/MotorState, motor space (output side of the gear)
MOTOR_GOALS = "motor_goals"            # slider_msgs/MotorCommand, motor space
CONTROLLER_STATUS = "controller_status"  # slider_msgs/ControllerStatus
IMU = "imu"                            # sensor_msgs/Imu (filtered orientation, gyro, accel)
IMU_POSE = "imu/pose"                  # geometry_msgs/PoseStamped (orientation only, for visualisation)
ODOM = "odom"                          # nav_msgs/Odometry: the estimator's robot state (base pose and twist)
POSE = "pose"                          # geometry_msgs/PoseStamped: the estimated base pose
CMD_VEL = "cmd_vel"                    # geometry_msgs/TwistStamped: the operator's reference velocity
OPERATOR = "operator"                  # slider_msgs/OperatorCommand: enable / e-stop
JOY = "joy"                            # sensor_msgs/Joy: the raw gamepad
TF = "tf"                              # tf2_msgs/TFMessage
NODE_STATUS = "slider/node_status"     # slider_msgs/NodeStatus

TYPES: dict[str, type] = {
    JOINT_STATES: M.JointState, JOINT_GOALS: M.JointCommand, MOTOR_STATES: M.MotorState,
    MOTOR_GOALS: M.MotorCommand, CONTROLLER_STATUS: M.ControllerStatus, IMU: M.Imu, IMU_POSE: M.PoseStamped,
    ODOM: M.Odometry, POSE: M.PoseStamped, CMD_VEL: M.TwistStamped, OPERATOR: M.OperatorCommand, JOY: M.Joy,
    TF: M.TFMessage, NODE_STATUS: M.NodeStatus,
}

# the QoS every writer of these topics uses, whatever its node asks for (node.Node.publisher applies it; code that
# publishes without a Node, as a single-process loop may, takes it from published_qos too)
TOOL_QOS: dict[str, str] = {JOINT_STATES: "default", IMU: "default", ODOM: "default", TF: "default"}
# each topic's writer QoS (the table above; the recorder stores it as rosbag2's offered_qos_profiles)
WRITER_QOS: dict[str, str] = {
    **{t: "default" for t in (JOINT_GOALS, MOTOR_GOALS, CONTROLLER_STATUS, CMD_VEL, OPERATOR, NODE_STATUS)},
    **{t: "sensor_data" for t in (MOTOR_STATES, IMU_POSE, POSE, JOY)}, **TOOL_QOS}


def published_qos(topic: str, qos: Any) -> Any:
    """The QoS a node's writer on `topic` uses: TOOL_QOS's for the topics tools read, else `qos`."""
    return TOOL_QOS.get(topic.strip("/") if isinstance(topic, str) else topic, qos)


BY_ROS_TYPE: dict[str, type] = {ros_type(c): c for c in M.ALL}


def message_type(name: str) -> type:
    """The message class of a ROS type name ("sensor_msgs/msg/JointState" or "sensor_msgs/JointState")."""
    if "/" in name and "/msg/" not in name:
        pkg, _, n = name.partition("/")
        name = f"{pkg}/msg/{n}"
    if name not in BY_ROS_TYPE:
        raise ValueError(f"unknown message type {name!r}; known: {sorted(BY_ROS_TYPE)}")
    return BY_ROS_TYPE[name]
