"""Sim plant node: MuJoCo standing in for everything below joint goals, at topic level (the sim-only check).

The `policy_check` graph runs the real policy node against this plant: it publishes `joint_states` at the motor
rate and `odom` (the simulator's base state in the estimator's message and frames: no estimator, no protocols),
and applies the latest `joint_goals` to the model's joint-space PD actuators, the same generated model the
training environment uses. It checks the policy, its ONNX export, the observation and the node's timing in the
loop; the digital twin (`slider walk`) is the full check through CAN, serial and the estimator. Real-time
paced; `sim/truth` carries the base position for scripts. Until the first goal the actuators hold the nominal
pose; a harness holds the base for `release_after_s`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.cdr import ArrayMessage
from slider_stack.graph.node import Node, Port
from slider_stack.robot import description as D
from slider_stack.robot.terrain import Terrain
from slider_stack.sim.config import FALL_HEIGHT_M

TRUTH = "sim/truth"


@dataclass(frozen=True)
class SimPlantParams:
    """Harness release (s), terrain (flat|slope|stairs), fall height (m) that ends the run (0: never), topics."""

    release_after_s: float = 1.0
    terrain: str = "flat"
    fall_height: float = FALL_HEIGHT_M
    exit_on_fall: bool = False
    joint_states: str = TOP.JOINT_STATES
    odom: str = TOP.ODOM
    joint_goals: str = TOP.JOINT_GOALS


class SimPlantNode(Node):
    """Steps MuJoCo in real time; joint states and base state out, joint goals in."""

    Params = SimPlantParams
    kind = "sim_plant"

    @classmethod
    def inputs(cls, p: SimPlantParams) -> dict[str, Port]:
        return {"goals": Port(p.joint_goals, M.JointCommand, "default", mode="arrays")}

    @classmethod
    def outputs(cls, p: SimPlantParams) -> dict[str, Port]:
        return {"joint_states": Port(p.joint_states, M.JointState, "sensor_data"),
                "odom": Port(p.odom, M.Odometry, "sensor_data"), "truth": Port(TRUTH, M.PoseStamped, "sensor_data")}

    def on_configure(self) -> None:
        import mujoco

        from slider_stack.robot.model import build_model, index

        self.mj = mujoco
        self.desc = D.load(self.robot_path) if self.robot_path else D.default()
        self.model = build_model(self.desc, Terrain(kind=self.params.terrain))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, self.data, 0)
        mujoco.mj_forward(self.model, self.data)
        self.ix = index(self.model, self.desc)
        self.names = self.desc.joint_names
        self.data.ctrl[self.ix.actuator] = self.desc.nominal_pose
        self.harness = self.data.qpos[:7].copy()
        self.substeps = max(1, round(1.0 / (self.desc.motor_rate_hz * self.desc.physics_dt)))
        self.falls = 0
        self.goals = 0
        self.create_timer(1.0 / self.desc.motor_rate_hz, self._tick, name="physics")

    def on_activate(self) -> None:
        self._t0 = time.monotonic()

    def handle_goals(self, msg: ArrayMessage) -> None:
        """Latest joint position goals become the actuators' targets (matched by name)."""
        try:
            idx = [msg.names.index(n) for n in self.names]
        except ValueError:
            return
        q = msg["position"][idx]
        if np.all(np.isfinite(q)):
            self.data.ctrl[self.ix.actuator] = q
            self.goals += 1

    def _tick(self) -> None:
        mj, d = self.mj, self.data
        held = time.monotonic() - self._t0 < self.params.release_after_s
        for _ in range(self.substeps):
            if held:  # the harness: base pinned, legs free
                d.qpos[:7] = self.harness
                d.qvel[:6] = 0.0
            mj.mj_step(self.model, d)
        now = time.time_ns()
        q, qd = d.qpos[self.ix.qpos], d.qvel[self.ix.dof]
        tau = d.actuator_force[self.ix.actuator]
        self.out["joint_states"].publish_arrays(self.names, stamp_ns=now, position=q, velocity=qd, effort=tau)
        pos, quat = d.qpos[0:3], d.qpos[3:7]  # quat w x y z
        rot = d.xmat[self.ix.base_body].reshape(3, 3)
        v_body = rot.T @ d.qvel[0:3]  # ROS odom twist is in the child (base) frame
        pose = np.concatenate([pos, quat[1:], quat[:1]])
        self.out["odom"].publish_flat(("odom", "base_link"), np.concatenate(
            [pose, np.zeros(36), v_body, d.qvel[3:6], np.zeros(36)]), now)
        self.out["truth"].publish_flat(("world",), pose, now)
        if not held and self.params.fall_height > 0 and pos[2] < self.params.fall_height:
            self.falls += 1
            if self.params.exit_on_fall:
                self.request_stop("fell")

    def extra_stats(self) -> dict[str, Any]:
        d = getattr(self, "data", None)
        return {} if d is None else {"base_x": float(d.qpos[0]), "base_z": float(d.qpos[2]), "goals": self.goals,
                                     "sim_time_s": float(d.time), "fall_ticks": self.falls}
