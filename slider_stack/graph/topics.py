"""The stack's topic names and their message types: the one place the wiring's names live.

Nodes take their topic names as parameters defaulting to these; recorder and telemetry subscribe to them.
"""

from __future__ import annotations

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

BY_ROS_TYPE: dict[str, type] = {ros_type(c): c for c in M.ALL}


def message_type(name: str) -> type:
    """The message class of a ROS type name ("sensor_msgs/msg/JointState" or "sensor_msgs/JointState")."""
    if "/" in name and "/msg/" not in name:
        pkg, _, n = name.partition("/")
        name = f"{pkg}/msg/{n}"
    if name not in BY_ROS_TYPE:
        raise ValueError(f"unknown message type {name!r}; known: {sorted(BY_ROS_TYPE)}")
    return BY_ROS_TYPE[name]
