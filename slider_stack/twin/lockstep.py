"""Lockstep check: the twin's plant and the deployed pipeline stepped in one process, no wall clock, no DDS.

What runs is the deployed chain minus its timing: the twin plant (emulated AK motors through the real
transmission, MIT PD on the motor side), goals through ``Transmission.clip_feet`` / ``joint_to_motor`` and the
MIT command codec, the report's IMU filter on the model's gyro/accelerometer, the Kalman estimator (the twin
graph's settings) on joint states and IMU at the motor rate, and the policy's own step (``policy.core.PolicyCore``,
as the policy node runs it) at the policy rate, with a fixed state-to-command delay. ``state="truth"`` feeds the
policy the true torso state instead of the estimate: the two runs side by side split a twin failure into "the
estimate" and "the real-time stack" (``slider walk`` adds the processes, DDS, slcan and the scheduler's jitter;
``imu_lag_lines`` models the part of that which matters most, the IMU's age against the joint state).
"""

from __future__ import annotations

import argparse
import json
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.imu.filter import ComplementaryFilter
from slider_stack.hardware.imu.protocol import Reject, parse_line
from slider_stack.kinematics.drives import motor_gains
from slider_stack.kinematics.transmission import Transmission, encoder_velocity_limits
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.policy.core import PolicyCore, PolicyInputs
from slider_stack.policy.spec import check_gains, check_robot, controller_gains
from slider_stack.robot import description as D
from slider_stack.twin.miswiring import Miswiring


@dataclass(frozen=True)
class LockstepConfig:
    """Walk ``seconds`` at ``vx`` after ``settle_s`` on the harness; ``delay_ms`` from state to command (a
    multiple of the 2 ms physics step, below one policy period); the policy's action scale; the state source."""

    seconds: float = 10.0
    vx: float = 0.5
    delay_ms: float = 10.0
    action_scale: float = 1.0
    state: Literal["estimate", "truth"] = "estimate"
    settle_s: float = 2.4
    # "ideal": the model's gyro and accelerometer through the report's filter at every physics step; "pico": the
    # twin's Pico lines as the IMU node reads them (noise, bias and its random walk, the Pico's rate, three
    # decimals), parsed by the line protocol
    imu: Literal["ideal", "pico"] = "ideal"
    # "ideal": the estimator reads the simulator's joints; "codec": the motor controller's path: every motor tick
    # the held command goes to each motor and the joint state is the forward transmission of the decoded replies
    # (the MIT reply's 16/12/12-bit position, velocity and torque)
    replies: Literal["ideal", "codec"] = "ideal"
    randomise: bool = False  # the twin's physics drawn from training's ranges (seeded)
    seed: int = 0
    # the estimator's settings (EstimatorConfig keys); None: the twin graph's own (its policy node's)
    estimator_config: Mapping[str, Any] | None = None
    # with imu="pico": the estimator and the policy read the Pico's line this many lines late (one is 4.8 ms); in
    # the twin the serial and DDS hops and the drifting phase of the 208 Hz lines against the 100 Hz motor ticks
    # make the IMU 2-7 ms older than the joint state it is fused with
    imu_lag_lines: int = 0
    # the policy node's act_before_estimate: the policy sees the torso estimate of the previous motor tick; None:
    # as the twin graph's policy node does
    act_before_estimate: bool | None = None
    # the twin as a miswired build (twin/miswiring.py Miswiring keys, hidden from the stack), and the overlay
    # (e.g. slider bringup's calibration) the stack's description loads: None, the shipped description
    miswiring: Mapping[str, Any] | None = None
    overlay: str | None = None

    def __post_init__(self) -> None:
        if self.state not in ("estimate", "truth"):
            raise ValueError(f"state must be 'estimate' or 'truth', got {self.state!r}")
        if self.replies not in ("ideal", "codec"):
            raise ValueError(f"replies must be 'ideal' or 'codec', got {self.replies!r}")
        if self.imu not in ("ideal", "pico"):
            raise ValueError(f"imu must be 'ideal' or 'pico', got {self.imu!r}")
        if not 0 <= self.imu_lag_lines <= 10:
            raise ValueError(f"imu_lag_lines must be in [0, 10], got {self.imu_lag_lines}")
        if self.imu_lag_lines and self.imu != "pico":
            raise ValueError("imu_lag_lines delays the Pico's lines: it needs imu='pico'")
        if not (self.seconds > 0 and 0 <= self.delay_ms < 20 and 0 < self.action_scale <= 1.5):
            raise ValueError("seconds > 0, delay_ms in [0, 20) and action_scale in (0, 1.5] please")


def run(policy_path: str, cfg: LockstepConfig = LockstepConfig(), log: Any = None) -> dict[str, Any]:
    """One lockstep walk; a summary (falls, distance, velocity and height errors of the estimate). ``log``: an
    observer of every estimator step (``sysid.replay.EstimatorLog``: the inputs and estimates into an MCAP)."""
    from slider_stack.estimation.estimator import ImuSample, JointSample, KalmanEstimator
    from slider_stack.nodes.estimator import estimator_config
    from slider_stack.twin.plant import FALL_HEIGHT_M, TwinConfig, TwinPlant

    policy = OnnxPolicy(policy_path)
    spec = policy.spec
    plant = TwinPlant(config=TwinConfig(randomise=cfg.randomise, seed=cfg.seed, imu_noise=cfg.imu == "pico"),
                      miswiring=Miswiring.from_dict(cfg.miswiring) if cfg.miswiring else None)
    desc, d, m, ix = plant.desc, plant.data, plant.model, plant.idx
    robot_desc = D.load(overlay=cfg.overlay) if cfg.overlay else desc  # what the deployed stack believes
    check_robot(spec, robot_desc, policy_path)
    check_gains(spec, *controller_gains(robot_desc), source=policy_path)  # send() commands the description's gains
    core = PolicyCore(spec, policy, cfg.action_scale)
    tr = Transmission.from_description(robot_desc)
    nominal = core.nominal
    speed_limit = encoder_velocity_limits(desc)
    adr = {n: slice(m.sensor_adr[m.sensor(n).id], m.sensor_adr[m.sensor(n).id] + 3) for n in ("imu_gyro", "imu_acc")}
    per_motor_tick = round(1.0 / desc.motor_rate_hz / plant.dt)
    per_policy = round(1.0 / spec.policy_rate_hz / plant.dt)
    delay_steps = round(cfg.delay_ms / 1e3 / plant.dt)
    for mot in plant.motors:
        mot.receive(P.ENABLE, 0.0)

    frames: list[bytes] = []

    motor_kp = np.array([mm.kp for mm in desc.motors])
    motor_kd = np.array([mm.kd for mm in desc.motors])

    def send(q: np.ndarray) -> None:
        motor = tr.joint_to_motor(tr.clip_feet(q, 0.0), check_motor_limits=False)
        frames.clear()
        for i, mot in enumerate(plant.motors):
            cmd = P.Command(p=float(motor.pos[i]), v=0.0, kp=float(motor_kp[i]), kd=float(motor_kd[i]), t=0.0)
            frames.append(P.encode_command(cmd, mot.ranges))
            mot.receive(frames[-1], plant.t)

    last_q = np.array(desc.nominal_pose)

    def joint_state() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nonlocal last_q
        if cfg.replies == "ideal":
            q = d.qpos[ix.qpos].copy()
            return q, np.clip(d.qvel[ix.dof], -speed_limit, speed_limit), tr.motor_torque_to_joint(
                plant.motor_torques(), q)
        replies = [P.decode_reply(mot.receive(f, plant.t), mot.ranges) for mot, f in zip(plant.motors, frames)]
        js = tr.motor_to_joint([r.position for r in replies], [r.velocity for r in replies],
                               [r.torque for r in replies], guess=last_q)
        last_q = js.pos
        return js.pos, js.vel, js.tau

    twin = twin_policy_params() if cfg.estimator_config is None or cfg.act_before_estimate is None else {}
    est_cfg = twin.get("estimator_config", {}) if cfg.estimator_config is None else cfg.estimator_config
    act_before = twin.get("act_before_estimate", False) if cfg.act_before_estimate is None \
        else cfg.act_before_estimate
    imu_filter, est = ComplementaryFilter(), KalmanEstimator(desc, estimator_config(est_cfg))
    lines = deque(maxlen=cfg.imu_lag_lines + 1)  # the parsed Pico samples, the one read oldest
    estimate = None
    gyro = acc = quat = None

    previous = None  # the estimate of the motor tick before (act_before_estimate)
    joints = None  # the last joint sample the estimator got (the policy reads it too, as in the deployed stack)

    def physics_step() -> None:
        nonlocal estimate, gyro, acc, quat, joints, previous
        line = plant.step(plant.t)
        if cfg.imu == "ideal":
            gyro, acc = d.sensordata[adr["imu_gyro"]].copy(), d.sensordata[adr["imu_acc"]].copy()
            quat = imu_filter.update(gyro, acc, plant.dt)
        elif line is not None:
            sample = parse_line(line.rstrip(b"\n"))
            if not isinstance(sample, Reject):
                lines.append(sample)
                quat, gyro, acc = lines[0].quat, lines[0].gyro, lines[0].acc
        if quat is not None and plant.stats.steps % per_motor_tick == 0:
            joints = JointSample(plant.t, *joint_state())
            previous = estimate
            imu_in = ImuSample(plant.t, quat.copy(), gyro, acc)
            estimate = est.step(plant.t, joints, imu_in)
            if log is not None:
                log.step(plant.t, joints, imu_in, estimate, est)

    send(nominal)
    for _ in range(round(cfg.settle_s / plant.dt)):
        physics_step()
    x0, t0, state = float(d.qpos[0]), plant.t, core.initial_state(1)
    v_err, z_err, vx_true = [], [], []
    fell_at = math.nan
    for _ in range(round(cfg.seconds / (per_policy * plant.dt))):
        q = d.qpos[ix.qpos]
        qd = np.clip(d.qvel[ix.dof], -speed_limit, speed_limit)
        if cfg.replies == "codec" and joints is not None:
            q, qd = joints.q, joints.qd
        if cfg.state == "truth" or estimate is None:
            base = d.qpos[3:7], d.qvel[3:6], d.qvel[0:3], d.qpos[2]
        else:
            usable = previous is not None and previous.health.status == "ok"  # as the policy node decides
            seen = previous if act_before and usable else estimate
            base = seen.quat, gyro, seen.velocity_world, seen.position[2]
        if estimate is not None:
            v_err.append(float(estimate.velocity_world[0] - d.qvel[0]))
            z_err.append(float(estimate.position[2] - d.qpos[2]))
        vx_true.append(float(d.qvel[0]))
        b_quat, b_gyro, b_linvel, b_height = base  # not quat/gyro: those are physics_step's IMU state
        inputs = PolicyInputs(quat=np.asarray(b_quat)[None], gyro=np.asarray(b_gyro)[None],
                              linvel=np.asarray(b_linvel)[None], height=np.array([b_height], dtype=float),
                              joint_pos=np.asarray(q)[None], joint_vel=np.asarray(qd)[None],
                              v_ref=np.array([[cfg.vx, 0.0]]), stamp=np.array([plant.t - t0]))
        targets, state = core.step(inputs, state)
        target = targets[0]
        if core.factor_of_joint is not None and np.all(np.isfinite(state.kp[0])):
            motor_kp, motor_kd = motor_gains(robot_desc, state.kp[0], state.kd[0])  # the policy's own stiffness
        for sub in range(per_policy):
            if sub == delay_steps:
                send(target)
            physics_step()
        if d.qpos[2] < FALL_HEIGHT_M:
            fell_at = plant.t - t0
            break
    late = np.array(vx_true[len(vx_true) // 4:])
    return {"policy": policy_path, "state": cfg.state, "delay_ms": cfg.delay_ms, "vx_ref": cfg.vx,
            "falls": int(math.isfinite(fell_at)), "fell_after_s": None if math.isnan(fell_at) else round(fell_at, 2),
            "released": bool(math.isfinite(plant.stats.released_at)),
            "distance_m": float(d.qpos[0] - x0), "mean_vx_mps": float(late.mean()) if len(late) else math.nan,
            "estimate_vx_bias_mps": float(np.mean(v_err)) if v_err else math.nan,
            "estimate_vx_rmse_mps": float(np.sqrt(np.mean(np.square(v_err)))) if v_err else math.nan,
            "estimate_height_bias_m": float(np.mean(z_err)) if z_err else math.nan}


def twin_policy_params() -> dict[str, Any]:
    """The twin graph's policy settings (what ``slider walk`` runs): its composed loop's ``loop:`` mapping, or the
    policy node's parameters in a graph of separate nodes (the same keys)."""
    from slider_stack.graph.launch import load_graph

    spec = load_graph("twin")
    if any(n.name == "control_loop" for n in spec.nodes):
        return dict(spec.node("control_loop").params.get("loop", {}))
    return dict(spec.node("policy").params)



def add_arguments(p: argparse.ArgumentParser) -> None:
    """The lockstep command's options."""
    p.add_argument("--policy", default="policies/walk.onnx", help="ONNX policy (default policies/walk.onnx)")
    p.add_argument("--seconds", type=float, default=10.0, help="walk duration, s (default 10)")
    p.add_argument("--vx", type=float, default=0.5, help="reference velocity, m/s (default 0.5)")
    p.add_argument("--delay-ms", type=float, default=10.0, help="state-to-command delay, ms (default 10)")
    p.add_argument("--action-scale", type=float, default=1.0, help="policy output scale (default 1.0)")
    p.add_argument("--state", choices=("estimate", "truth", "both"), default="both",
                   help="what the policy observes: the Kalman estimate, the true state, or both runs (default)")
    p.add_argument("--imu", choices=("ideal", "pico"), default="ideal",
                   help="the model's IMU through the report's filter (ideal, default) or the twin's noisy Pico lines")
    p.add_argument("--replies", choices=("ideal", "codec"), default="ideal",
                   help="joint states from the simulator (ideal, default) or decoded from the motors' MIT replies")
    p.add_argument("--randomise", action="store_true", help="randomise the twin's physics (training's ranges)")
    p.add_argument("--seed", type=int, default=0, help="seed of the twin's physics and IMU noise (default 0)")
    p.add_argument("--imu-lag-lines", type=int, default=0,
                   help="with --imu pico: the estimator and policy read the Pico's line this many lines (4.8 ms "
                        "each) late, as the twin's serial and DDS hops make it (default 0)")
    p.add_argument("--act-before-estimate", action=argparse.BooleanOptionalAction, default=None,
                   help="the policy sees the previous motor tick's torso estimate (default: as the twin graph's "
                        "policy node does, which is on)")
    p.add_argument("--estimator-config", type=json.loads, default=None, metavar="JSON",
                   help="the estimator's settings as JSON, e.g. '{\"kalman\": {\"accel_noise\": 0.2}}' (default: "
                        "the twin graph's, what slider walk runs)")
    p.add_argument("--loop", action="store_true",
                   help="run the deployed control loop component itself (control.loop.ControlLoop with the twin "
                        "graph's loop settings, safety core included) on the plant, ticked on the plant's clock; "
                        "--seconds, --vx, --randomise, --seed and --policy apply")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
