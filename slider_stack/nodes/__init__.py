"""The stack's nodes: thin shells that wire the cores (hardware, kinematics, estimation, learn) to topics.

`NODES` maps a graph file's `kind:` to "module:Class"; importing this package registers them (and their stop
order) with `slider_stack.graph.registry`. A graph file may also name any importable "package.module:Class"
that subclasses `slider_stack.graph.node.Node`.
"""

from __future__ import annotations

from slider_stack.graph import registry

NODES: dict[str, str] = {
    "motor_controller": "slider_stack.nodes.motor_controller:MotorControllerNode",
    "control_loop": "slider_stack.nodes.control_loop:ControlLoopNode",
    "loop_bridge": "slider_stack.nodes.loop_bridge:LoopBridgeNode",
    "loop_watchdog": "slider_stack.nodes.loop_watchdog:LoopWatchdogNode",
    "joint_controller": "slider_stack.nodes.joint_controller:JointControllerNode",
    "imu": "slider_stack.nodes.imu:ImuNode",
    "estimator": "slider_stack.nodes.estimator:EstimatorNode",
    "policy": "slider_stack.nodes.policy:PolicyNode",
    "joystick": "slider_stack.nodes.joystick:JoystickNode",
    "recorder": "slider_stack.nodes.recorder:RecorderNode",
    "telemetry": "slider_stack.nodes.telemetry:TelemetryNode",
    "sim_plant": "slider_stack.nodes.sim_plant:SimPlantNode",
    "talker": "slider_stack.nodes.demo:TalkerNode",
    "relay": "slider_stack.nodes.demo:RelayNode",
    "fault": "slider_stack.nodes.demo:FaultNode",
}

# Stop order when a graph shuts down (lower first): motors off before anything that could command them goes
# away, recorder and telemetry last so they capture the shutdown.
STOP_ORDER: dict[str, int] = {"motor_controller": 0, "control_loop": 0, "loop_watchdog": 5, "joint_controller": 10,
                              "recorder": 90, "telemetry": 90}
DEFAULT_STOP_ORDER = registry.DEFAULT_STOP_ORDER

for _kind, _target in NODES.items():
    registry.register(_kind, _target, STOP_ORDER.get(_kind))
