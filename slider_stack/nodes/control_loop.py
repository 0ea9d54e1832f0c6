"""Control loop node (kind ``control_loop``): the composed read-update-write loop, with DDS outside its thread.

One process owns both CAN buses and the IMU's serial port; ``control.loop.ControlLoop`` runs the cycle on its own
thread (SCHED_FIFO ``loop.realtime_priority`` where permitted): CAN replies and the latest IMU line in, FK,
the Kalman estimator, the policy on every 2nd tick, IK and the safety core, MIT commands out. This node's own
thread (the node base's executor) is the DDS side: it drains the loop's handoff ring at ``publish_rate_hz`` and
publishes what the separate nodes publish today, with the same names and types (``joint_states``,
``motor_states``, ``odom``, ``pose``, ``imu``, ``joint_goals`` (the policy's, frame id ``control_loop``),
``controller_status``), and takes ``cmd_vel``, ``operator`` and external ``joint_goals`` (a stand-up routine's;
used only while the policy is not enabled) into the loop by swapping one ``Inputs`` object. The loop never
waits for this side: a full ring drops rows and counts them; each drain publishes at most
``max_rows_per_drain`` rows and its time (the GIL this side holds) is measured (``dds_drain_us``).
Safety when this process dies: the loop's heartbeat (``heartbeat``) is watched by the ``loop_watchdog`` node.
"""

from __future__ import annotations

import collections
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage, FlatMessage
from slider_stack.graph.node import Node, Port, stamp_header

GOAL_FRAME = "control_loop"  # frame id of the goals this node publishes (its own input ignores them)
_MODE_TO_STATE = {"idle": 0, "stopped": 0, "hold": 1, "run": 1, "watchdog": 0, "error": 2}
NO_COVARIANCE = np.zeros(9)


def _default_buses() -> dict:
    return {"can0": {"interface": "socketcan", "channel": "can0"},
            "can1": {"interface": "socketcan", "channel": "can1"}}


@dataclass(frozen=True)
class ControlLoopParams:
    """Buses {name: BusConfig}, the IMU's serial port, the loop (``LoopConfig`` keys), the heartbeat file the
    watchdog reads ('' none), the DDS side's drain rate (Hz) and bound, status rate (Hz), topics."""

    buses: dict = field(default_factory=_default_buses)
    imu_port: str = "/dev/ttyACM0"
    imu_baud: int = 115200
    loop: dict = field(default_factory=dict)
    heartbeat: str = ""
    publish_rate_hz: float = 200.0
    max_rows_per_drain: int = 4
    handoff_rows: int = 64
    status_rate_hz: float = 10.0
    switch_interval_s: float = 0.0005  # GIL hand-over: the loop thread must not wait Python's default 5 ms
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    joint_states: str = TOP.JOINT_STATES
    motor_states: str = TOP.MOTOR_STATES
    odom: str = TOP.ODOM
    pose: str = TOP.POSE
    imu: str = TOP.IMU
    joint_goals: str = TOP.JOINT_GOALS
    status: str = TOP.CONTROLLER_STATUS
    cmd_vel: str = TOP.CMD_VEL
    operator: str = TOP.OPERATOR

    def __post_init__(self) -> None:
        if not self.publish_rate_hz > 0 or self.max_rows_per_drain < 1 or self.handoff_rows < 2:
            raise ValueError("publish_rate_hz > 0, max_rows_per_drain >= 1 and handoff_rows >= 2 please")


class ControlLoopNode(Node):
    """The composed loop on the graph: its thread runs the cycle, this node's thread the topics."""

    Params = ControlLoopParams
    kind = "control_loop"

    @classmethod
    def inputs(cls, p: ControlLoopParams) -> dict[str, Port]:
        return {"cmd_vel": Port(p.cmd_vel, M.TwistStamped, "default"),
                "operator": Port(p.operator, M.OperatorCommand, "default"),
                "joint_goals": Port(p.joint_goals, M.JointCommand, "default", mode="arrays")}

    @classmethod
    def outputs(cls, p: ControlLoopParams) -> dict[str, Port]:
        return {"joint_states": Port(p.joint_states, M.JointState, "sensor_data"),
                "motor_states": Port(p.motor_states, M.MotorState, "sensor_data"),
                "odom": Port(p.odom, M.Odometry, "sensor_data"), "pose": Port(p.pose, M.PoseStamped, "sensor_data"),
                "imu": Port(p.imu, M.Imu, "sensor_data"), "goals": Port(p.joint_goals, M.JointCommand, "default"),
                "status": Port(p.status, M.ControllerStatus, "default")}

    def on_configure(self) -> None:
        from slider_stack.control.core import LoopConfig, LoopCore
        from slider_stack.control.loop import SNAP_WIDTH, ControlLoop, Handoff, ManagersIO
        from slider_stack.control.policy_stage import PolicyStage
        from slider_stack.control.timing import StageTimes
        from slider_stack.control.watchdog import Heartbeat
        from slider_stack.hardware.can.bus import BusConfig, open_bus
        from slider_stack.hardware.can.manager import MotorManager
        from slider_stack.hardware.imu.serial_reader import SerialConfig, SerialImuReader
        from slider_stack.nodes.estimator import estimator_config
        from slider_stack.robot import description as D

        p = self.params
        sys.setswitchinterval(p.switch_interval_s)
        self.desc = D.load(self.robot_path) if self.robot_path else D.default()
        cfg = LoopConfig.from_dict(p.loop)
        self.buses = {}
        for name, raw in p.buses.items():
            bc = BusConfig.from_dict(raw)
            if bc.interface == "ak_emulator" and self.robot_path:
                bc = BusConfig.from_dict({**raw, "options": {"robot": self.robot_path, **raw.get("options", {})}})
            self.buses[name] = open_bus(bc)
        order = list(dict.fromkeys(m.bus for m in self.desc.motors))
        missing = [b for b in order if b not in self.buses]
        if missing:
            raise ValueError(f"buses: no bus given for {missing}; the description uses {order}")
        managers = [MotorManager.from_description(self.buses[b], self.desc, b) for b in order]
        for mgr in managers:
            mgr.realtime_priority = cfg.realtime_priority
        self._imu_samples: collections.deque = collections.deque(maxlen=8)  # for the imu topic (drops oldest)
        self.reader = SerialImuReader(SerialConfig(port=p.imu_port, baud=p.imu_baud),
                                      on_sample=self._imu_samples.append)
        policy = PolicyStage(cfg.policy, self.desc, cfg.action_scale) if cfg.policy else None
        core = LoopCore(self.desc, cfg, policy, estimator_config(cfg.estimator_config))
        self.heartbeat = Heartbeat(p.heartbeat) if p.heartbeat else None
        self.loop = ControlLoop(core, ManagersIO(managers), lambda: self.reader.latest, self.heartbeat,
                                Handoff(p.handoff_rows, SNAP_WIDTH))
        self._row = np.zeros(SNAP_WIDTH)
        self.drain_times = StageTimes(("dds_drain",))
        self.published_rows = 0
        self._op: tuple[bool, bool, float] = (False, False, -math.inf)  # enable, estop (latched), monotonic s
        self._v_ref = (0.0, 0.0)
        self._goal: tuple[np.ndarray | None, float] = (None, -math.inf)
        self.bad_goals = 0
        self.create_timer(1.0 / p.publish_rate_hz, self._drain, name="publish")
        self.create_timer(1.0 / p.status_rate_hz, self._publish_status, name="status")

    def on_activate(self) -> None:
        self.reader.start()
        self.loop.start()  # enable, wait for every reply, hold the measured pose, the loop's thread

    # ---------------------------------------------------------------- inputs (this thread, never the loop's)
    @staticmethod
    def _mono(stamp_ns: int) -> float:
        """A wall-clock stamp (ns) on this host's monotonic clock (s)."""
        return time.monotonic() - (time.time_ns() - stamp_ns) / 1e9

    def _push_inputs(self) -> None:
        from slider_stack.control.core import Inputs

        enable, estop, op_t = self._op
        goal, goal_t = self._goal
        self.loop.inputs = Inputs(enable, estop, op_t, self._v_ref, goal, goal_t)  # one attribute swap

    def handle_operator(self, msg: M.OperatorCommand) -> None:
        """Enable (fresh) and e-stop (latched until this node restarts)."""
        estop = msg.estop or self._op[1]
        self._op = (bool(msg.enable), bool(estop), self._mono(msg.header.stamp.to_ns()))
        self._push_inputs()

    def handle_cmd_vel(self, msg: M.TwistStamped) -> None:
        self._v_ref = (float(msg.twist.linear.x), float(msg.twist.linear.y))
        self._push_inputs()

    def handle_joint_goals(self, msg: ArrayMessage) -> None:
        """An external joint goal (the stand-up routine's); the loop's own published goals are ignored."""
        if msg.frame_id == GOAL_FRAME:
            return
        try:
            idx = [msg.names.index(n) for n in self.desc.joint_names]
            q = np.asarray(msg["position"], dtype=float)[idx]
        except (ValueError, IndexError):
            self.bad_goals += 1
            return
        self._goal = (q, time.monotonic())
        self._push_inputs()

    # ---------------------------------------------------------------- outputs
    def _drain(self) -> None:
        """Publish at most ``max_rows_per_drain`` of the loop's rows (and the IMU lines); the time is measured."""
        from slider_stack.control.loop import SNAP

        t0 = time.perf_counter_ns()
        row, out, S_ = self._row, self.out, SNAP
        offset_ns = time.time_ns() - time.monotonic_ns()
        for _ in range(self.params.max_rows_per_drain):
            if not self.loop.handoff.take(row):
                break
            self.published_rows += 1
            stamp = int(row[S_["t"]][0] * 1e9) + offset_ns
            if row[S_["joints_ok"]][0]:
                out["joint_states"].publish_arrays(self.desc.joint_names, stamp_ns=stamp, position=row[S_["q"]],
                                                   velocity=row[S_["qd"]], effort=row[S_["tau_j"]])
            out["motor_states"].publish_arrays(
                self.desc.motor_names, stamp_ns=stamp, position=row[S_["mp"]], velocity=row[S_["mv"]],
                torque=row[S_["mt"]], temperature=np.full(len(self.desc.motor_names), math.nan),
                error=row[S_["merr"]].astype(np.uint8))
            if row[S_["has_goal"]][0]:
                out["goals"].publish_arrays(self.desc.joint_names, stamp_ns=stamp, frame_id=GOAL_FRAME,
                                            position=row[S_["goal"]])
            health = row[S_["health"]][0]
            if health != 3.0:  # an estimate exists (not init)
                cov = np.zeros(36)
                if health != 0.0:
                    cov[0] = -1.0  # not a trustworthy estimate (the estimator node's convention)
                q = row[S_["quat"]]
                pose = np.concatenate([row[S_["pos"]], q[1:], q[:1]])
                frames = (self.params.odom_frame, self.params.base_frame)
                out["odom"].publish_flat(frames, np.concatenate([pose, cov, row[S_["vel_body"]], row[S_["gyro"]],
                                                                  cov]), stamp)
                out["pose"].publish_flat(frames[:1], pose, stamp)
        while self._imu_samples:
            s = self._imu_samples.popleft()
            ns = int(s.stamp * 1e9) + offset_ns
            xyzw = np.array([s.quat[1], s.quat[2], s.quat[3], s.quat[0]])
            out["imu"].publish_flat(("imu",), np.concatenate([xyzw, NO_COVARIANCE, s.gyro, NO_COVARIANCE, s.acc,
                                                              NO_COVARIANCE]), ns)
        self.drain_times.record(0, time.perf_counter_ns() - t0)

    def _publish_status(self) -> None:
        loop = getattr(self, "loop", None)
        if loop is None:
            return
        core = loop.core
        mode = core.state.mode.value
        estop = self._op[1]
        goal_t = core.goal.stamp if core.goal is not None else -math.inf
        self.out["status"].publish(M.ControllerStatus(
            header=stamp_header(), state=3 if estop else _MODE_TO_STATE.get(mode, 2),
            enabled=mode in ("hold", "run") and not estop, goal_age=time.monotonic() - goal_t,
            watchdog_tripped=mode == "watchdog", error=core.state.reason or core.reason,
            motor_error=[int(e) for e in loop.fb.error]))

    def on_deactivate(self) -> None:
        loop = getattr(self, "loop", None)
        if loop is not None:
            loop.stop("deactivated")  # motors disabled first, the watchdog disarmed
            self._publish_status()
        reader = getattr(self, "reader", None)
        if reader is not None:
            reader.stop()

    def on_shutdown(self) -> None:
        loop = getattr(self, "loop", None)
        if loop is not None:
            loop.stop("shutdown")
        for bus in getattr(self, "buses", {}).values():
            try:
                bus.shutdown()
            except Exception:  # noqa: BLE001  # closing a bus that already failed must not hide the shutdown
                pass

    def extra_stats(self) -> dict[str, Any]:
        loop = getattr(self, "loop", None)
        if loop is None:
            return {}
        st = loop.stats()
        lat = st["loop_latency_us"]
        banks = {name: [m.enabled for m in bus.bank.motors.values()] if hasattr(bus, "bank") else None
                 for name, bus in self.buses.items()}
        return {**st, "loop_us_p50": lat.get("p50"), "loop_us_p99": lat.get("p99"), "loop_samples": lat.get("n", 0),
                "dds_drain_us": self.drain_times.summary().get("dds_drain", {}),
                "published_rows": self.published_rows, "bad_goals": self.bad_goals,
                "imu_rejected_lines": self.reader.stats.decode.rejected, "emulated_motors_enabled": banks}
