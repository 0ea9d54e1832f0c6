"""Motor controller node: the CAN stack's `MotorController` (both buses, 100 Hz loop, safety) on the graph.

In: `motor_goals` (slider_msgs/MotorCommand, motor space, output shaft rad), `operator` (e-stop).
Out: `motor_states` (slider_msgs/MotorState at the motor rate), `controller_status` (slider_msgs/ControllerStatus).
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
    switch_interval_s: float = 0.0005  # GIL hand-over: the bus reader threads must not wait 5 ms (Python's default)
    motor_goals: str = TOP.MOTOR_GOALS
    motor_states: str = TOP.MOTOR_STATES
    status: str = TOP.CONTROLLER_STATUS
    operator: str = TOP.OPERATOR

    def __post_init__(self) -> None:
        if self.publish_states not in ("replies", "timer"):
            raise ValueError(f"publish_states must be 'replies' or 'timer', got {self.publish_states!r}")


class MotorControllerNode(Node):
    """Owns the buses and the MotorController; forwards goals, publishes states and status."""

    Params = MotorControllerParams
    kind = "motor_controller"

    @classmethod
    def inputs(cls, p: MotorControllerParams) -> dict[str, Port]:
        return {"goals": Port(p.motor_goals, M.MotorCommand, "default", mode="arrays"),
                "operator": Port(p.operator, M.OperatorCommand, "default")}

    @classmethod
    def outputs(cls, p: MotorControllerParams) -> dict[str, Port]:
        return {"states": Port(p.motor_states, M.MotorState, "sensor_data"),
                "status": Port(p.status, M.ControllerStatus, "default")}

    def on_configure(self) -> None:
        from slider_stack.hardware.can.bus import BusConfig, open_bus
        from slider_stack.hardware.can.controller import ControllerConfig, MotorController
        from slider_stack.robot import description as D

        p = self.params
        sys.setswitchinterval(p.switch_interval_s)
        self.desc = D.load(self.robot_path) if self.robot_path else D.default()
        self.buses = {}
        for name, raw in p.buses.items():
            cfg = BusConfig.from_dict(raw)
            if cfg.interface == "ak_emulator" and self.robot_path:
                cfg = BusConfig.from_dict({**raw, "options": {"robot": self.robot_path, **raw.get("options", {})}})
            self.buses[name] = open_bus(cfg)
        self.controller = MotorController.from_description(self.desc, self.buses,
                                                           ControllerConfig.from_dict(p.controller))
        self.names = self.controller.names
        self._estop = False
        self._last_goal = -math.inf
        self.goals = self.rejected = self.bad_goals = 0
        self._error = ""
        if p.publish_states == "replies":
            self.controller.on_replies = self._publish_states
        else:
            self.create_timer(1.0 / self.desc.motor_rate_hz, self._publish_states, name="states")
        self.create_timer(1.0 / p.status_rate_hz, self._publish_status, name="status")

    def on_activate(self) -> None:
        self.controller.start()  # enable, wait for replies, hold the measured pose

    def handle_goals(self, msg: ArrayMessage) -> None:
        """Forward one MotorCommand to the controller (reordered by name; GoalRejected latches the core)."""
        from slider_stack.hardware.can.errors import EStop, GoalRejected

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
            self.controller.set_position_goal(pick("position", None), pick("velocity", 0.0), pick("kp", None),
                                              pick("kd", None), pick("torque", 0.0))
            self.goals += 1
            self._last_goal = time.monotonic()
        except (GoalRejected, EStop) as e:
            self.rejected += 1
            self._error = str(e)
        except (TypeError, ValueError) as e:  # a goal without positions, wrong lengths
            self.bad_goals += 1
            self._error = f"bad goal: {e}"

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
        states = [s for mgr in self.controller.managers for s in mgr.states()]
        self.out["states"].publish_arrays(
            self.names, frame_id="", position=np.array(st.position), velocity=np.array(st.velocity),
            torque=np.array(st.torque),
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
        for bus in getattr(self, "buses", {}).values():
            try:
                bus.shutdown()
            except Exception:  # noqa: BLE001  # closing a bus that already failed must not hide the shutdown
                pass

    def extra_stats(self) -> dict[str, Any]:
        ctrl = getattr(self, "controller", None)
        if ctrl is None:
            return {}
        st = ctrl.status()
        banks = {name: [m.enabled for m in bus.bank.motors.values()] if hasattr(bus, "bank") else None
                 for name, bus in self.buses.items()}
        return {"mode": st.mode.value, "reason": st.reason, "goals": self.goals, "rejected": self.rejected,
                "state_publish_errors": ctrl.reply_callback_errors,
                "bad_goals": self.bad_goals, "estop": self._estop, "clip_counts": list(st.clip_counts),
                "controller_ticks": st.ticks, "overruns": st.overruns, "emulated_motors_enabled": banks}
