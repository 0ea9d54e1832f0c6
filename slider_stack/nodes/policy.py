"""Policy node: the exported ONNX walking policy closing the loop at 50 Hz (report sections 2.1 and 5).

In: `odom` (the estimator's base state; by default the step trigger), `joint_states`, `cmd_vel` (reference
velocity), `operator` (enable / e-stop). Out: `joint_goals` (slider_msgs/JointCommand), stamped with the stamp
of the measurement that triggered the step (so the loop latency is measurable end to end).
With ``estimator: kalman`` (or ``report``) the node runs the estimator itself (`EstimatorCore`, the estimator
node's own code) on `joint_states` and `imu`, steps on the joint states, and publishes `odom`/`pose` for the
rest of the graph after each goal: one process and one DDS hop fewer between a measurement and its goal.

Each step is one `PolicyCore.step` (`slider_stack.policy.core`, the env's own observation and decode) on the
file's `PolicySpec` (joint order, nominal pose, action scales, history, clock), so training and robot cannot
disagree; the spec's trained gains must be the controller's (the description's motor gains), or the node
refuses to configure. Targets are `nominal + action_scale * scale_j * clip(a, -1, 1)`, clipped to the joint
limits; `action_scale` defaults to 0.75, the factor the report needed on the hardware (1.0 reproduces the
simulation). Without an enabled, fresh operator command, with stale inputs, or on a non-finite output the node
sends nothing: the motor controller's watchdog then disables the motors. The gait clock starts when the operator
enables. A policy that chooses its step frequency integrates its clock in `PolicyCore`; one that sets its own
stiffness sends its joint-space kp/kd in each goal (the joint controller maps them onto the MIT commands).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage, FlatMessage
from slider_stack.graph.node import Node, Port
from slider_stack.hardware.imu.filter import quat_rotate
from slider_stack.latency import percentiles
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.nodes.estimator import EstimatorCore
from slider_stack.policy.core import NONFINITE, PolicyCore, PolicyInputs
from slider_stack.policy.spec import check_gains, check_robot, controller_gains
from slider_stack.robot import description as D


@dataclass(frozen=True)
class PolicyParams:
    """ONNX file, action scale, step trigger (odom|joint_states|timer) and decimation (0: motor/policy rates)."""

    policy: str = "policies/walk.onnx"
    action_scale: float = 0.75
    trigger: str = "odom"
    decimation: int = 0
    require_enable: bool = True
    max_state_age_s: float = 0.05
    max_operator_age_s: float = 0.5
    joint_states: str = TOP.JOINT_STATES
    odom: str = TOP.ODOM
    cmd_vel: str = TOP.CMD_VEL
    operator: str = TOP.OPERATOR
    joint_goals: str = TOP.JOINT_GOALS
    estimator: str = ""  # "": the estimator node's odom; kalman | report: that estimator in this process
    estimator_config: dict = field(default_factory=dict)  # EstimatorConfig keys (inline estimator)
    # inline estimator: a policy step acts on this joint state's joints with the torso state estimated from the
    # previous one (one motor tick, 10 ms, old), and estimates this one after its goal is out: the estimator's
    # step (0.3-0.6 ms here) leaves the control loop (`slider lockstep` with the one-tick-old estimate, randomised
    # seeds 1-40, IMU one line late: no fall, as with the fresh one)
    act_before_estimate: bool = False
    imu: str = TOP.IMU
    pose: str = TOP.POSE

    def __post_init__(self) -> None:
        if self.estimator not in ("", "kalman", "report"):
            raise ValueError(f"estimator must be '' (the odom topic), kalman or report, got {self.estimator!r}")
        if self.estimator and self.trigger == "timer":
            raise ValueError("an in-process estimator steps on the joint states: trigger cannot be timer")
        if self.trigger not in ("odom", "joint_states", "timer"):
            raise ValueError(f"trigger must be odom, joint_states or timer, got {self.trigger!r}")
        if not 0.0 < self.action_scale <= 1.5:
            raise ValueError(f"action_scale must be in (0, 1.5], got {self.action_scale}")
        if self.decimation < 0:
            raise ValueError("decimation must be >= 0 (0: motor rate / policy rate)")


class PolicyNode(Node):
    """Runs the ONNX policy on the estimator's state and publishes joint goals."""

    Params = PolicyParams
    kind = "policy"

    @classmethod
    def inputs(cls, p: PolicyParams) -> dict[str, Port]:
        state = ({"imu": Port(p.imu, M.Imu, "sensor_data", mode="flat")} if p.estimator
                 else {"odom": Port(p.odom, M.Odometry, "sensor_data", mode="flat")})
        return {**state, "joint_states": Port(p.joint_states, M.JointState, "sensor_data", mode="arrays"),
                "cmd_vel": Port(p.cmd_vel, M.TwistStamped, "default"),
                "operator": Port(p.operator, M.OperatorCommand, "default")}

    @classmethod
    def outputs(cls, p: PolicyParams) -> dict[str, Port]:
        out = {"goals": Port(p.joint_goals, M.JointCommand, "default")}
        if p.estimator:
            out.update(odom=Port(p.odom, M.Odometry, "sensor_data"), pose=Port(p.pose, M.PoseStamped, "sensor_data"))
        return out

    def on_configure(self) -> None:
        p = self.params
        self.desc = D.load(self.robot_path) if self.robot_path else D.default()
        self.policy = OnnxPolicy(p.policy)
        spec = self.policy.spec
        check_robot(spec, self.desc, p.policy)
        check_gains(spec, *controller_gains(self.desc), source=p.policy)  # the motor controller sends these
        self.joint_names = spec.joint_names
        self.policy_core = PolicyCore(spec, self.policy, p.action_scale)
        self.policy_state = self.policy_core.initial_state(1)
        rate = spec.policy_rate_hz
        self.decimation = p.decimation or max(1, round(self.desc.motor_rate_hz / rate))
        if p.trigger == "timer":
            self.create_timer(1.0 / rate, lambda: self.step(time.time_ns()), name="policy")
        self.core = None
        if p.estimator:
            self.core = EstimatorCore(p.estimator, p.estimator_config, self.desc)
        self._count = 0
        self._last_estimate: Any = None  # the inline estimator's estimate of the previous joint state
        self.steps = self.skipped_stale = self.skipped_disabled = self.skipped_nonfinite = 0
        self.compute_us: list[float] = []
        self.wait_us: list[float] = []

    # inputs: keep the latest; the trigger input also steps
    def handle_odom(self, msg: FlatMessage) -> None:
        """Latest base state; steps the policy every `decimation` messages when the trigger is odom."""
        if self.params.trigger == "odom":
            self._count += 1
            if self._count % self.decimation == 0:
                self.step(msg.stamp_ns)

    def handle_imu(self, msg: FlatMessage) -> None:
        """In-process estimator: keep the latest IMU sample."""
        self.core.imu(msg)

    def handle_joint_states(self, msg: ArrayMessage) -> None:
        """Latest joint state; steps every `decimation` messages when the trigger is joint_states (or, with the
        estimator in-process, estimates on every one, steps every `decimation`, then publishes the estimate)."""
        if self.core is not None:
            self._count += 1
            step = self._count % self.decimation == 0
            last = self._last_estimate
            early = step and self.params.act_before_estimate and last is not None and last.health.status == "ok"
            if early:
                self._step_on_estimate(msg, last)
            est = self.core.joints(msg)
            self._last_estimate = est
            if step and not early:
                self._step_on_estimate(msg, est)
            if est is not None:
                self.core.publish(est, msg.stamp_ns, self.out["odom"], self.out["pose"])
            return
        if self.params.trigger == "joint_states":
            self._count += 1
            if self._count % self.decimation == 0:
                self.step(msg.stamp_ns)

    def _enabled(self, now_ns: int) -> bool:
        if not self.params.require_enable:
            return True
        op = self.inp["operator"].last
        return bool(op is not None and op.enable and not op.estop
                    and (now_ns - op.header.stamp.to_ns()) / 1e9 < self.params.max_operator_age_s)

    def step(self, stamp_ns: int) -> None:
        """One control step for the measurement stamped `stamp_ns` (the estimator node's odom)."""
        t_start = time.perf_counter()
        now = time.time_ns()
        if not self._ready(now):
            return
        odom, js = self.inp["odom"].last, self.inp["joint_states"].last
        max_age = self.params.max_state_age_s * 1e9
        if odom is None or js is None or now - odom.stamp_ns > max_age or now - js.stamp_ns > max_age \
                or odom["pose.covariance"][0] < 0 or not np.all(np.isfinite(odom.values)):
            self.skipped_stale += 1
            return
        x, y, z, w = odom["pose.pose.orientation"]
        quat = np.array([w, x, y, z])
        quat = quat / np.linalg.norm(quat)
        linvel = quat_rotate(quat, odom["twist.twist.linear"])  # body -> world
        self._act(t_start, now, stamp_ns, quat, odom["twist.twist.angular"], linvel,
                  odom["pose.pose.position.z"][0], js)

    def _step_on_estimate(self, js: ArrayMessage, est: Any) -> None:
        """One control step on the in-process estimate of joint state `js`."""
        t_start = time.perf_counter()
        now = time.time_ns()
        if not self._ready(now):
            return
        if est is None or est.health.status != "ok" or not np.all(np.isfinite(est.position)) \
                or not np.all(np.isfinite(est.velocity_world)) or not np.all(np.isfinite(self.core.gyro)):
            self.skipped_stale += 1
            return
        self._act(t_start, now, js.stamp_ns, est.quat, self.core.gyro, est.velocity_world, est.position[2], js)

    def _ready(self, now_ns: int) -> bool:
        if not self.active:
            return False
        if not self._enabled(now_ns):
            self.skipped_disabled += 1
            self._restart()  # the next enable starts a fresh walk (history and clock)
            return False
        return True

    def _act(self, t_start: float, now: int, stamp_ns: int, quat: np.ndarray, angvel: np.ndarray,
             linvel: np.ndarray, z: float, js: ArrayMessage) -> None:
        """Observation -> policy -> joint goals, for a base state (world-frame velocity) and a joint state."""
        try:
            idx = [js.names.index(n) for n in self.joint_names]
        except ValueError:
            self.skipped_stale += 1
            return
        cmd = self.inp["cmd_vel"].last
        v_ref = np.array([cmd.twist.linear.x, cmd.twist.linear.y]) if cmd is not None else np.zeros(2)
        inputs = PolicyInputs(quat=np.asarray(quat)[None], gyro=np.asarray(angvel)[None],
                              linvel=np.asarray(linvel)[None], height=np.array([z], dtype=float),
                              joint_pos=js["position"][idx][None], joint_vel=js["velocity"][idx][None],
                              v_ref=v_ref[None], stamp=np.array([stamp_ns], np.int64), stamp_per_s=1e9)
        targets, self.policy_state = self.policy_core.step(inputs, self.policy_state)
        if self.policy_state.status[0] == NONFINITE:
            self.skipped_nonfinite += 1
            return
        if self.policy_core.factor_of_joint is None:
            self.out["goals"].publish_arrays(self.joint_names, stamp_ns=stamp_ns, position=targets[0])
        else:  # a policy that sets its own stiffness: its joint-space gains ride in the goal
            self.out["goals"].publish_arrays(self.joint_names, stamp_ns=stamp_ns, position=targets[0],
                                             kp=self.policy_state.kp[0], kd=self.policy_state.kd[0])
        self.steps += 1
        if len(self.compute_us) < 100_000:
            self.compute_us.append((time.perf_counter() - t_start) * 1e6)
            self.wait_us.append((now - stamp_ns) / 1e3)  # the measurement's stamp -> this step

    def _restart(self) -> None:
        if getattr(self, "policy_core", None) is not None:
            self.policy_state = self.policy_core.initial_state(1)

    def on_deactivate(self) -> None:
        self._restart()

    def extra_stats(self) -> dict[str, Any]:
        c50, c99 = percentiles(getattr(self, "compute_us", []))
        w50, w99 = percentiles(getattr(self, "wait_us", []))
        cmd = self.inp["cmd_vel"].last if hasattr(self, "inp") else None
        return {"steps": getattr(self, "steps", 0), "skipped_stale": getattr(self, "skipped_stale", 0),
                "v_ref": [cmd.twist.linear.x, cmd.twist.linear.y] if cmd is not None else [0.0, 0.0],
                "skipped_disabled": getattr(self, "skipped_disabled", 0),
                "skipped_nonfinite": getattr(self, "skipped_nonfinite", 0),
                "compute_us_p50": c50, "compute_us_p99": c99, "wait_us_p50": w50, "wait_us_p99": w99,
                **({"estimator_health": dict(self.core.health_counts),
                    "bad_joint_states": self.core.bad_joint_states} if getattr(self, "core", None) else {})}
