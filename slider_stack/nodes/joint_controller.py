"""Joint controller node: motor space <-> joint space through `kinematics.transmission` (report section 2.3).

In: `motor_states` (slider_msgs/MotorState) -> out: `joint_states` (sensor_msgs/JointState), on arrival, stamp
kept (warm-started ankle FK). In: `joint_goals` (slider_msgs/JointCommand) -> out: `motor_goals`
(slider_msgs/MotorCommand), on arrival, stamp kept, feet clipped into the ankle linkage's reach first. The
motor-side gains sent with each goal are the description's (the robot's kp/kd), or, for a goal with joint-space
kp/kd (a policy that sets its own stiffness), those gains mapped onto the motors (``kinematics.drives.motor_gains``;
the motor controller's safety bands and kp slew limit hold them). A state or goal the transmission
refuses (NaN, unreachable ankle pose, FK not converged) is dropped and counted: no goal is better than a wrong
one, and the motor controller's watchdog takes over if goals stop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage
from slider_stack.graph.node import Node, Port
from slider_stack.kinematics.drives import motor_gains
from slider_stack.kinematics.transmission import Transmission, WarmMotorToJoint
from slider_stack.robot import description as D


@dataclass(frozen=True)
class JointControllerParams:
    """Topics, and the ankle clip margin (rad) kept inside the linkage's reach."""

    motor_states: str = TOP.MOTOR_STATES
    joint_states: str = TOP.JOINT_STATES
    joint_goals: str = TOP.JOINT_GOALS
    motor_goals: str = TOP.MOTOR_GOALS
    ankle_margin: float = 0.0


def _reorder(msg: ArrayMessage, names: tuple[str, ...], field: str) -> np.ndarray | None:
    """msg[field] in `names` order, or None if the field is empty; ValueError if names do not match."""
    values = msg[field]
    if len(values) == 0:
        return None
    if len(values) != len(msg.names):
        raise ValueError(f"{field} has {len(values)} values for {len(msg.names)} names")
    if msg.names == names:
        return np.asarray(values, dtype=float)
    index = {n: i for i, n in enumerate(msg.names)}
    missing = [n for n in names if n not in index]
    if missing:
        raise ValueError(f"missing {missing}")
    return np.asarray(values, dtype=float)[[index[n] for n in names]]


class JointSpaceMap:
    """The transmission between motor-space arrays and joint-space messages (the joint controller's core; the
    motor controller runs it in-process with ``joint_space: true``)."""

    def __init__(self, desc: Any, ankle_margin: float = 0.0) -> None:
        self.tr = Transmission.from_description(desc)
        self.fk = WarmMotorToJoint(self.tr)
        self.joint_names = desc.joint_names
        self.motor_names = desc.motor_names
        self.kp = np.array([m.kp for m in desc.motors])
        self.kd = np.array([m.kd for m in desc.motors])
        self.ankle_margin = ankle_margin
        self.desc = desc

    def gains(self, msg: ArrayMessage) -> tuple[np.ndarray, np.ndarray]:
        """The motor-side (kp, kd) of a JointCommand: its joint-space kp and kd mapped onto the motors when it
        has both, else the description's; ValueError for gains of the wrong length or not finite."""
        kp, kd = _reorder(msg, self.joint_names, "kp"), _reorder(msg, self.joint_names, "kd")
        if kp is None and kd is None:
            return self.kp, self.kd
        if kp is None or kd is None:
            raise ValueError("a goal with kp needs kd too (and kd kp)")
        return motor_gains(self.desc, kp, kd)

    def up(self, pos: np.ndarray, vel: np.ndarray | None, tau: np.ndarray | None) -> Any:
        """Motor feedback (motor order) -> JointState; ValueError (and a cold FK restart) if it is refused."""
        try:
            return self.fk(pos, vel, tau)
        except (ValueError, ArithmeticError):  # NonFiniteState and FK failures
            self.fk.reset()
            raise

    def down(self, msg: ArrayMessage) -> Any:
        """A JointCommand message -> motor-space goal (motor order, feet clipped into the linkage's reach);
        ValueError/ArithmeticError for a goal the transmission refuses (NaN, unreachable ankle pose)."""
        q = _reorder(msg, self.joint_names, "position")
        if q is None:
            raise ValueError("no positions")
        q = self.tr.clip_feet(q, self.ankle_margin)
        return self.tr.joint_to_motor(q, _reorder(msg, self.joint_names, "velocity"),
                                      _reorder(msg, self.joint_names, "effort"))


class JointControllerNode(Node):
    """Maps states up (motor -> joint) and goals down (joint -> motor) as they arrive."""

    Params = JointControllerParams
    kind = "joint_controller"

    @classmethod
    def inputs(cls, p: JointControllerParams) -> dict[str, Port]:
        return {"motor_states": Port(p.motor_states, M.MotorState, "sensor_data", mode="arrays"),
                "joint_goals": Port(p.joint_goals, M.JointCommand, "default", mode="arrays")}

    @classmethod
    def outputs(cls, p: JointControllerParams) -> dict[str, Port]:
        return {"joint_states": Port(p.joint_states, M.JointState, "sensor_data"),
                "motor_goals": Port(p.motor_goals, M.MotorCommand, "default")}

    def on_configure(self) -> None:
        self.desc = D.load(self.robot_path) if self.robot_path else D.default()
        self.map = JointSpaceMap(self.desc, self.params.ankle_margin)
        self.joint_names, self.motor_names = self.map.joint_names, self.map.motor_names
        self.dropped_states = self.dropped_goals = 0
        self.last_problem = ""

    def handle_motor_states(self, msg: ArrayMessage) -> None:
        """Motor feedback -> joint states (same stamp)."""
        try:
            pos = _reorder(msg, self.motor_names, "position")
            if pos is None:
                raise ValueError("no positions")
            js = self.map.up(pos, _reorder(msg, self.motor_names, "velocity"),
                             _reorder(msg, self.motor_names, "torque"))
        except (ValueError, ArithmeticError) as e:  # NonFiniteState and FK failures are ValueErrors
            self.dropped_states += 1
            self.last_problem = f"motor state dropped: {e}"
            return
        self.out["joint_states"].publish_arrays(self.joint_names, stamp_ns=msg.stamp_ns, position=js.pos,
                                                velocity=js.vel, effort=js.tau)

    def handle_joint_goals(self, msg: ArrayMessage) -> None:
        """Joint goals -> motor goals (same stamp), with the description's motor gains."""
        try:
            m = self.map.down(msg)
            kp, kd = self.map.gains(msg)
        except (ValueError, ArithmeticError) as e:  # NonFiniteState, UnreachableAnklePose, bad gains
            self.dropped_goals += 1
            self.last_problem = f"joint goal dropped: {e}"
            return
        self.out["motor_goals"].publish_arrays(self.motor_names, stamp_ns=msg.stamp_ns, position=m.pos,
                                               velocity=m.vel, torque=m.tau, kp=kp, kd=kd)

    def extra_stats(self) -> dict[str, Any]:
        return {"dropped_states": getattr(self, "dropped_states", 0),
                "dropped_goals": getattr(self, "dropped_goals", 0), "last_problem": getattr(self, "last_problem", "")}
