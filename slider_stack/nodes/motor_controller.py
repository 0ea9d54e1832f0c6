"""Motor controller node: the CAN stack's `MotorController` (both buses, 100 Hz loop, safety) on the graph.

In: `motor_goals` (slider_msgs/MotorCommand, motor space, output shaft rad), `operator` (e-stop).
Out: `motor_states` (slider_msgs/MotorState at the motor rate), `controller_status` (slider_msgs/ControllerStatus).
With ``joint_space: true`` the transmission runs in this process (as ros2_control runs transmissions inside the
hardware interface): `joint_goals` in (instead of `motor_goals`), `joint_states` out, with the joint controller's
own mapping (`JointSpaceMap`), and no joint controller process with its two DDS hops in the loop. Either way the node
measures the loop it closes: from a state it published to the goal carrying that state's stamp
(`goal_arrival_us_p50/p99` in its stats) and the loop latency as the composed loop defines it, from the newest
reply that state used to the goal's first write (`loop_us_p50`/`loop_us_p99`).
All safety lives in the core (`slider_stack.hardware.can.controller` / `safety`): the 500 ms command watchdog
disables the motors when goals stop (a crashed policy or joint controller), a goal more than 1 rad from the
measured position latches the error state, goals are clipped to the motor limits. This shell adds: an operator
e-stop disables the motors and latches; deactivate/shutdown (SIGINT from the launcher, which stops this node
first) disables them. Buses come from the parameters: socketcan on the robot, slcan on the twin's ptys,
`ak_emulator` for emulated motors in-process.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage
from slider_stack.graph.node import Node, Port, stamp_header
from slider_stack.hardware.can.bus import BusConfig, emulated_motors_enabled, open_bus, shutdown_buses
from slider_stack.hardware.can.controller import ControllerConfig, MotorController
from slider_stack.hardware.can.errors import EStop, GoalRejected
from slider_stack.latency import percentiles
from slider_stack.nodes.joint_controller import JointSpaceMap
from slider_stack.robot import description as D

_MODE_TO_STATE = {"idle": 0, "stopped": 0, "hold": 1, "run": 1, "watchdog": 0, "error": 2}


def _default_buses() -> dict:
    return {"can0": {"interface": "socketcan", "channel": "can0"},
            "can1": {"interface": "socketcan", "channel": "can1"}}


@dataclass(frozen=True)
class MotorControllerParams:
    """Buses {name: BusConfig}, controller config (ControllerConfig keys, safety nested), topics, status rate Hz."""

    buses: dict = field(default_factory=_default_buses)
    controller: dict = field(default_factory=dict)
    status_rate_hz: float = 10.0
    # "replies": motor_states go out from the control thread right after each tick's replies (in phase with the
    # commands: a goal computed from them makes the next tick); "timer": on the node's own 100 Hz timer
    publish_states: str = "replies"
    joint_space: bool = False  # the transmission in-process: joint_goals in, joint_states out (motor_states too)
    ankle_margin: float = 0.0  # joint_space: the ankle clip margin (rad) kept inside the linkage's reach
    switch_interval_s: float = 0.0005  # GIL hand-over: the bus reader threads must not wait 5 ms (Python's default)
    motor_goals: str = TOP.MOTOR_GOALS
    motor_states: str = TOP.MOTOR_STATES
    status: str = TOP.CONTROLLER_STATUS
    operator: str = TOP.OPERATOR
    joint_goals: str = TOP.JOINT_GOALS
    joint_states: str = TOP.JOINT_STATES

    def __post_init__(self) -> None:
        if self.publish_states not in ("replies", "timer"):
            raise ValueError(f"publish_states must be 'replies' or 'timer', got {self.publish_states!r}")


class MotorControllerNode(Node):
    """Owns the buses and the MotorController; forwards goals, publishes states and status."""

    Params = MotorControllerParams
    kind = "motor_controller"

    @classmethod
    def inputs(cls, p: MotorControllerParams) -> dict[str, Port]:
        goals = ({"joint_goals": Port(p.joint_goals, M.JointCommand, "default", mode="arrays")} if p.joint_space
                 else {"goals": Port(p.motor_goals, M.MotorCommand, "default", mode="arrays")})  # one goal source
        return {**goals, "operator": Port(p.operator, M.OperatorCommand, "default")}

    @classmethod
    def outputs(cls, p: MotorControllerParams) -> dict[str, Port]:
        ports = {"states": Port(p.motor_states, M.MotorState, "sensor_data"),
                 "status": Port(p.status, M.ControllerStatus, "default")}
        if p.joint_space:
            ports["joint_states"] = Port(p.joint_states, M.JointState, "sensor_data")
        return ports

    def on_configure(self) -> None:
        p = self.params
        sys.setswitchinterval(p.switch_interval_s)
        self.desc = D.load(self.robot_path) if self.robot_path else D.default()
        self.buses = {}
        for name, raw in p.buses.items():
            cfg = BusConfig.from_dict(raw, f"node {self.name}", f"buses.{name}")
            if cfg.interface == "ak_emulator" and self.robot_path:
                cfg = BusConfig.from_dict({**raw, "options": {"robot": self.robot_path, **raw.get("options", {})}},
                                          f"node {self.name}", f"buses.{name}")
            self.buses[name] = open_bus(cfg)
        self.controller = MotorController.from_description(self.desc, self.buses,
                                                           ControllerConfig.from_dict(p.controller, f"node {self.name}",
                                                                                      "controller"))
        self.names = self.controller.names
        self._estop = False
        self._last_goal = -math.inf
        self.goals = self.rejected = self.bad_goals = 0
        self._error = ""
        self.map = None
        if p.joint_space:
            self.map = JointSpaceMap(self.desc, p.ankle_margin)
            if self.map.motor_names != self.names:
                raise ValueError(f"joint_space: the controller's motors {list(self.names)} are not the "
                                 f"description's {list(self.map.motor_names)}")
        self.dropped_states = self.dropped_goals = 0
        # stamps of recent states -> the newest reply's stamp (monotonic s) in each: a goal carrying one closes the loop
        self._sent_stamps: dict[int, float] = {}
        self.loop_us: list[float] = []
        if p.publish_states == "replies":
            self.controller.on_replies = self._publish_states
        else:
            self.create_timer(1.0 / self.desc.motor_rate_hz, self._publish_states, name="states")
        self.create_timer(1.0 / p.status_rate_hz, self._publish_status, name="status")

    def on_activate(self) -> None:
        self.controller.start()  # enable, wait for replies, hold the measured pose

    def handle_goals(self, msg: ArrayMessage) -> None:
        """Forward one MotorCommand to the controller (reordered by name; GoalRejected latches the core)."""
        if not self.active or self._estop:
            return
        try:
            order = [msg.names.index(n) for n in self.names]
        except ValueError:
            self.bad_goals += 1
            self._error = f"goal names {list(msg.names)} do not cover the motors {list(self.names)}"
            return
        pick = (lambda k, default: msg[k][order] if len(msg[k]) == len(msg.names) else default)
        try:
            goal = (pick("position", None), pick("velocity", 0.0), pick("kp", None), pick("kd", None),
                    pick("torque", 0.0))
        except (TypeError, ValueError) as e:
            self.bad_goals += 1
            self._error = f"bad goal: {e}"
            return
        self._apply(msg.stamp_ns, *goal)

    def handle_joint_goals(self, msg: ArrayMessage) -> None:
        """joint_space: one JointCommand through the transmission to the controller (the description's gains, or
        the goal's joint-space kp/kd mapped onto the motors)."""
        if not self.active or self._estop:
            return
        try:
            m = self.map.down(msg)
            kp, kd = self.map.gains(msg)
        except (ValueError, ArithmeticError) as e:  # NonFiniteState, UnreachableAnklePose, names, bad gains
            self.dropped_goals += 1
            self._error = f"joint goal dropped: {e}"
            return
        self._apply(msg.stamp_ns, m.pos, 0.0 if m.vel is None else m.vel, kp, kd, 0.0 if m.tau is None else m.tau)

    def _apply(self, stamp_ns: int, pos: Any, vel: Any, kp: Any, kd: Any, tau: Any) -> None:
        try:
            self.controller.set_position_goal(pos, vel, kp, kd, tau, ref_t=self._sent_stamps.get(stamp_ns))
            self.goals += 1
            self._last_goal = time.monotonic()
        except (GoalRejected, EStop) as e:
            self.rejected += 1
            self._error = str(e)
            return
        except (TypeError, ValueError) as e:  # a goal without positions, wrong lengths
            self.bad_goals += 1
            self._error = f"bad goal: {e}"
            return
        if stamp_ns in self._sent_stamps and len(self.loop_us) < 200_000:
            self.loop_us.append((time.time_ns() - stamp_ns) / 1e3)

    def handle_operator(self, msg: M.OperatorCommand) -> None:
        """An operator e-stop disables every motor at once and latches until this node restarts."""
        if msg.estop and not self._estop:
            self._estop = True
            self._error = "operator e-stop"
            self.controller.stop()
            self._publish_status()

    def _publish_states(self) -> None:
        if not self.active:
            return
        st = self.controller.status()
        stamp = time.time_ns()
        newest = max(s.stamp for mgr in self.controller.managers for s in mgr.states())
        self._sent_stamps[stamp] = newest  # before publishing: a fast goal back must find its stamp
        if len(self._sent_stamps) > 64:
            self._sent_stamps.pop(next(iter(self._sent_stamps)))
        pos, vel, tau = np.array(st.position), np.array(st.velocity), np.array(st.torque)
        if self.map is not None:  # the joint states first: they close the loop, the motor states are for logs
            try:
                js = self.map.up(pos, vel, tau)
            except (ValueError, ArithmeticError):  # no feedback yet (NaN), FK not converged: no joint state
                self.dropped_states += 1
                js = None
            if js is not None:
                self.out["joint_states"].publish_arrays(self.map.joint_names, stamp_ns=stamp, position=js.pos,
                                                        velocity=js.vel, effort=js.tau)
        states = [s for mgr in self.controller.managers for s in mgr.states()]
        self.out["states"].publish_arrays(
            self.names, stamp_ns=stamp, frame_id="", position=pos, velocity=vel, torque=tau,
            temperature=np.array([s.temperature if s.temperature is not None else math.nan for s in states]),
            error=np.array([s.error or 0 for s in states], dtype=np.uint8))

    def _publish_status(self) -> None:
        st = self.controller.status()
        mode = st.mode.value
        state = 3 if self._estop else _MODE_TO_STATE.get(mode, 2)
        states = [s for mgr in self.controller.managers for s in mgr.states()]
        self.out["status"].publish(M.ControllerStatus(
            header=stamp_header(), state=state, enabled=mode in ("hold", "run") and not self._estop,
            goal_age=time.monotonic() - self._last_goal, watchdog_tripped=mode == "watchdog",
            error=st.reason or self._error, motor_error=[int(s.error or 0) for s in states]))

    def on_deactivate(self) -> None:
        self.controller.stop()  # motors disabled first, before anything else in this process
        self._publish_status()

    def on_shutdown(self) -> None:
        ctrl = getattr(self, "controller", None)
        if ctrl is not None:
            ctrl.stop()
        shutdown_buses(getattr(self, "buses", {}))

    def extra_stats(self) -> dict[str, Any]:
        ctrl = getattr(self, "controller", None)
        if ctrl is None:
            return {}
        st = ctrl.status()
        banks = emulated_motors_enabled(self.buses)
        loop = np.array(ctrl.goal_latency) * 1e6 if ctrl.goal_latency else np.zeros(0)
        loop_p50, loop_p99 = percentiles(loop)
        arrival_p50, arrival_p99 = percentiles(self.loop_us)
        return {"mode": st.mode.value, "reason": st.reason, "goals": self.goals, "rejected": self.rejected,
                "realtime": ctrl.realtime,  # whether the control thread got its SCHED_FIFO priority
                # the loop latency as the composed loop defines it: newest reply used -> the goal's first write
                "loop_samples": len(loop), "loop_us_p50": loop_p50, "loop_us_p99": loop_p99,
                "latency_samples_us": [round(float(x), 1) for x in loop[-2000:]],
                # the state's publish -> its goal's arrival here (the DDS round trip alone)
                "goal_arrival_us_p50": arrival_p50, "goal_arrival_us_p99": arrival_p99,
                "dropped_joint_states": self.dropped_states, "dropped_joint_goals": self.dropped_goals,
                "state_publish_errors": ctrl.reply_callback_errors,
                "bad_goals": self.bad_goals, "estop": self._estop, "clip_counts": list(st.clip_counts),
                "controller_ticks": st.ticks, "goal_sends": ctrl.goal_sends, "overruns": st.overruns,
                "overrun_ticks": [[t, round(late, 4)] for t, late in ctrl.overrun_log],
                "emulated_motors_enabled": banks}
