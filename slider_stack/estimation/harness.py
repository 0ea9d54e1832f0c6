"""Evaluation harness: simulated walks with ground truth, both estimators fed the sensors as the robot sees them.

Per episode: the MuJoCo model from the description, a controller (the scripted gait now; anything that satisfies
`gait.Controller`, e.g. an ONNX policy runner, later), physics at the description's dt, the IMU filter at
`imu_rate_hz`, both estimators at the motor rate on quantised encoders and the rounded IMU line. Ground truth (the
free joint's position and velocity: the base frame's origin, where the IMU sits) reaches only the metrics.

Metrics per estimator: final horizontal position error as % of the horizontal distance walked (both tracks start
where they start: displacements are compared), world-velocity RMSE (m/s, 3-D), height RMSE (m, absolute: both
assume the flat floor at z = 0), and the wall time of one estimator step (us).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
import numpy.typing as npt

from slider_stack.estimation.estimator import EstimatorConfig, ImuSample, JointSample, KalmanEstimator, ReportEstimator
from slider_stack.estimation.gait import Controller, ScriptedGait, Standing
from slider_stack.estimation.legs import LegKinematics
from slider_stack.estimation.sensors import HARNESS_IMU, EncoderModel, ImuModel
from slider_stack.hardware.imu.noise import ImuNoise
from slider_stack.latency import percentiles
from slider_stack.robot.description import RobotDescription, default
from slider_stack.robot.model import ModelIndex, build_model, index

Array = npt.NDArray[np.float64]
ESTIMATORS = ("report", "kf")


@dataclass(frozen=True)
class HarnessConfig:
    """Episode length (s), IMU filter rate (Hz), joint-encoder noise (std, joint units) and IMU noise."""

    duration: float = 10.0
    imu_rate_hz: float = 250.0  # the nearest physics multiple above the report's 208 Hz
    joint_pos_std: float = 0.0005  # rad|m before quantisation (encoder and backlash jitter)
    joint_vel_std: float = 0.01  # rad/s|m/s
    joint_tau_std: float = 0.2  # Nm|N
    use_contact_prior: bool = False  # feed the gait clock's contact prior to the Kalman filter
    imu: ImuNoise = HARNESS_IMU
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)

    def __post_init__(self) -> None:
        if self.duration <= 0 or self.imu_rate_hz <= 0:
            raise ValueError("HarnessConfig: duration and imu_rate_hz must be > 0")


@dataclass(frozen=True)
class Episode:
    """One run: stamps (n,), truth position/velocity (n, 3), per-estimator tracks (n, 3) and step times (n,) s."""

    t: Array
    truth_pos: Array
    truth_vel: Array
    position: dict[str, Array]
    velocity: dict[str, Array]
    step_s: dict[str, Array]
    contacts: dict[str, Array]
    trust: Array  # (n, 2) the Kalman filter's contact trust
    truth_feet: Array  # (n, 2, 3) sole centres, world (diagnostics)
    truth_quat: Array  # (n, 4) base orientation
    quat: dict[str, Array]  # (n, 4) each estimator's orientation
    support_force: float
    fell: bool
    inputs: list[tuple[float, JointSample, ImuSample | None, Array | None]]  # what the estimators were fed


def _sensor(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> Array:
    return data.sensor(name).data.copy()


ControllerFactory = Callable[[mujoco.MjModel, ModelIndex, RobotDescription], Controller]


def scripted_gait(model: mujoco.MjModel, ix: ModelIndex, desc: RobotDescription) -> Controller:
    """The default controller: the scripted stepping gait with its soft torso support."""
    return ScriptedGait(ix, desc)


def standing(model: mujoco.MjModel, ix: ModelIndex, desc: RobotDescription) -> Controller:
    """Stand still on the nominal pose (no support)."""
    return Standing(ix, desc)


def run_episode(seed: int, cfg: HarnessConfig | None = None, desc: RobotDescription | None = None,
                controller: ControllerFactory = scripted_gait, kinematics: LegKinematics | None = None) -> Episode:
    """Simulate one walk of cfg.duration s with both estimators attached; seed drives gait and noise."""
    cfg = cfg or HarnessConfig()
    desc = desc or default()
    rng = np.random.default_rng(seed)
    model = build_model(desc)
    data = mujoco.MjData(model)
    ix = index(model, desc)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    ctrl = controller(model, ix, desc)
    ctrl.reset(model, data, rng)
    legs = kinematics or LegKinematics(desc)
    estimators = {"report": ReportEstimator(desc, cfg.estimator, legs),
                  "kf": KalmanEstimator(desc, cfg.estimator, legs)}
    encoders = EncoderModel(desc)
    imu = ImuModel(cfg.imu, rng)
    dt = model.opt.timestep
    imu_every = max(1, round(1.0 / (cfg.imu_rate_hz * dt)))
    est_every = max(1, round(1.0 / (desc.motor_rate_hz * dt)))
    pos_names = [f"{n}_pos" for n in desc.joint_names]
    vel_names = [f"{n}_vel" for n in desc.joint_names]
    n_steps = round(cfg.duration / dt)
    ts, tp, tv = [], [], []
    pos = {k: [] for k in ESTIMATORS}
    vel = {k: [] for k in ESTIMATORS}
    times = {k: [] for k in ESTIMATORS}
    contacts = {k: [] for k in ESTIMATORS}
    imu_sample: ImuSample | None = None
    sole = np.array([0.0, 0.0, -desc.foot.sole_below_ankle])
    trust, feet, tq = [], [], []
    inputs: list[tuple[float, JointSample, ImuSample | None, Array | None]] = []
    quats: dict[str, list[Array]] = {k: [] for k in ESTIMATORS}
    fell = False
    for step in range(n_steps):
        ctrl.apply(model, data)
        # truth of the base frame origin (the free joint), taken before the step like the sensors below;
        # the model's truth_pos/truth_linvel sensors sit on the torso's centre of mass (objtype body)
        base_pos, base_vel, base_quat = data.qpos[:3].copy(), data.qvel[:3].copy(), data.qpos[3:7].copy()
        soles = np.array([data.xpos[b] + data.xmat[b].reshape(3, 3) @ sole for b in ix.foot_bodies])
        mujoco.mj_step(model, data)
        t = data.time - dt  # sensors describe the state the step started from
        if step % imu_every == 0:
            quat, gyro, acc = imu.sample(_sensor(model, data, "imu_gyro"), _sensor(model, data, "imu_acc"),
                                         imu_every * dt)
            imu_sample = ImuSample(t, quat, gyro, acc)
        if step % est_every:
            continue
        q = np.array([data.sensor(n).data[0] for n in pos_names]) + rng.normal(0, cfg.joint_pos_std, 10)
        qd = np.array([data.sensor(n).data[0] for n in vel_names]) + rng.normal(0, cfg.joint_vel_std, 10)
        tau = data.actuator_force[ix.actuator] + rng.normal(0, cfg.joint_tau_std, 10)
        joints = JointSample(t, *encoders(q, qd, tau))
        prior = ctrl.contact_prior(t) if cfg.use_contact_prior else None
        inputs.append((t, joints, imu_sample, prior))
        for name, est in estimators.items():
            t0 = time.perf_counter()
            out = est.step(t, joints, imu_sample, prior)
            times[name].append(time.perf_counter() - t0)
            pos[name].append(out.position)
            vel[name].append(out.velocity_world)
            contacts[name].append(out.contact)
            quats[name].append(out.quat)
            if name == "kf":
                trust.append(out.contact_trust)
        feet.append(soles)
        tq.append(base_quat)
        ts.append(t)
        tp.append(base_pos)
        tv.append(base_vel)
        fell = fell or tp[-1][2] < 0.4
    support = float(getattr(ctrl, "mean_support_force", 0.0))
    return Episode(np.array(ts), np.array(tp), np.array(tv), {k: np.array(v) for k, v in pos.items()},
                   {k: np.array(v) for k, v in vel.items()}, {k: np.array(v) for k, v in times.items()},
                   {k: np.array(v) for k, v in contacts.items()}, np.array(trust), np.array(feet), np.array(tq),
                   {k: np.array(v) for k, v in quats.items()}, support, fell, inputs)


def time_steps(ep: Episode, name: str, desc: RobotDescription | None = None, cfg: HarnessConfig | None = None,
               repeats: int = 5, clock: Callable[[], float] = time.perf_counter) -> float:
    """Time (us) of one estimator step: each step's fastest of `repeats` replays, median over the steps.

    The machine is shared: replaying the episode's recorded inputs into a fresh estimator `repeats` times and
    keeping, per step, the fastest pass removes the steps that the scheduler interrupted.
    clock: `time.perf_counter` (wall) or `time.process_time` (this process's CPU time, blind to waiting).
    """
    desc = desc or default()
    cfg = cfg or HarnessConfig()
    legs = LegKinematics(desc)
    kinds = {"report": ReportEstimator, "kf": KalmanEstimator}
    best = np.full(len(ep.inputs), np.inf)
    for _ in range(repeats):
        est = kinds[name](desc, cfg.estimator, legs)
        for k, (t, joints, imu, prior) in enumerate(ep.inputs):
            t0 = clock()
            est.step(t, joints, imu, prior)
            best[k] = min(best[k], clock() - t0)
    return float(np.median(best) * 1e6)


def episode_metrics(ep: Episode, name: str) -> dict[str, float]:
    """Drift (% of distance walked), velocity RMSE (m/s), height RMSE (m) and walked distance (m) of one track."""
    walked = ep.truth_pos[-1, :2] - ep.truth_pos[0, :2]
    est = ep.position[name][-1, :2] - ep.position[name][0, :2]
    distance = float(np.linalg.norm(walked))
    vel_err = ep.velocity[name] - ep.truth_vel
    return {
        "distance_m": distance,
        "drift_pct": 100.0 * float(np.linalg.norm(est - walked)) / max(distance, 1e-9),
        "vel_rmse_mps": float(np.sqrt(np.mean(np.sum(vel_err**2, axis=1)))),
        "height_rmse_m": float(np.sqrt(np.mean((ep.position[name][:, 2] - ep.truth_pos[:, 2]) ** 2))),
    }


def evaluate(n_runs: int = 20, seed: int = 0, cfg: HarnessConfig | None = None,
             desc: RobotDescription | None = None, controller: ControllerFactory = scripted_gait) -> dict[str, float]:
    """Mean metrics over n_runs episodes: `<name>_drift_pct`, `_vel_rmse_mps`, `_height_rmse_m`, `_step_us`."""
    if n_runs < 1:
        raise ValueError(f"n_runs must be >= 1, got {n_runs}")
    desc = desc or default()
    legs = LegKinematics(desc)
    per: dict[str, list[dict[str, float]]] = {k: [] for k in ESTIMATORS}
    step_s: dict[str, list[Array]] = {k: [] for k in ESTIMATORS}
    support, fell, distance = [], 0, []
    for run in range(n_runs):
        ep = run_episode(seed + run, cfg, desc, controller, legs)
        support.append(ep.support_force)
        fell += int(ep.fell)
        for name in ESTIMATORS:
            m = episode_metrics(ep, name)
            per[name].append(m)
            step_s[name].append(ep.step_s[name])
        distance.append(per["kf"][-1]["distance_m"])
    out: dict[str, float] = {"runs": n_runs, "duration_s": (cfg or HarnessConfig()).duration,
                             "mean_distance_m": float(np.mean(distance)), "falls": fell,
                             "mean_support_force_n": float(np.mean(support))}
    for name in ESTIMATORS:
        for key in ("drift_pct", "vel_rmse_mps", "height_rmse_m"):
            vals = np.array([m[key] for m in per[name]])
            out[f"{name}_{key}"] = float(vals.mean())
            if key == "drift_pct":
                out[f"{name}_drift_pct_max"] = float(vals.max())
        out[f"{name}_step_us"], out[f"{name}_step_us_p99"] = percentiles(np.concatenate(step_s[name]), scale=1e6)
    return out
