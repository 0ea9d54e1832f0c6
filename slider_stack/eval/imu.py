"""Evaluate attitude filters on simulated SLIDER IMU data: roll/pitch error against the simulator's truth.

Data: the MuJoCo model's torso IMU site (sensors ``imu_gyro``, ``imu_acc``, ``imu_quat``) sampled at the Pico
rate (the physics step is set to an integer fraction of 1/208 s), in three scenarios that each start with a
settle period (10 s by default: the robot powered up and standing, filters running and converging, error not
scored; on the robot the IMU runs for longer than that before anything moves):

- ``stand``: the robot standing on its joint PD;
- ``push``: short horizontal pushes on the torso (``xfrc_applied``), as large as the PD-only robot survives;
- ``walk``: the torso driven along a walking-like trajectory (gait sway, bob, roll/pitch/yaw oscillation,
  foot-strike jolts) with the sensors from inverse dynamics (``mj_inverse``), so it cannot fall.

Measurements get LSM6DSOX-like errors (``hardware.imu.noise.ImuNoise``): white noise (sensor plus structural
vibration), a constant gyro bias of up to the datasheet's +-1 deg/s zero-rate level with a slow random walk, and a
small accelerometer bias.
Each filter sees what it would on the robot: the report's filter runs on the emulated Pico (full precision) and
its quaternion reaches the host through the line protocol (three decimals); host-side filters fuse the decoded
three-decimal gyro and accelerometer. Tilt error: angle between the true and estimated gravity direction in the
IMU frame (independent of heading, which no filter here observes); roll and pitch errors from the same vector.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from slider_stack.hardware.imu.better import BASIC, VqfConfig, VqfStream, vqf_filter
from slider_stack.hardware.imu.emulator import EmulatedPico
from slider_stack.hardware.imu.filter import PICO_RATE_HZ, ComplementaryFilter, quat_conj, quat_mul, quat_rotate
from slider_stack.hardware.imu.noise import ImuNoise, SensorBias, draw_bias, measure
from slider_stack.hardware.imu.protocol import LineDecoder
from slider_stack.robot.description import RobotDescription, default
from slider_stack.robot.model import build_model, index

SCENARIOS = ("stand", "push", "walk")
FILTERS = ("complementary", "vqf", "vqf_basic")


@dataclass(frozen=True)
class ImuRecord:
    """A simulated scenario at the IMU rate: gyro rad/s (T,3), acc m/s^2 (T,3), true quat (T,4), scored mask (T,)."""

    name: str
    dt: float
    gyro: np.ndarray
    acc: np.ndarray
    quat: np.ndarray
    scored: np.ndarray


@dataclass(frozen=True)
class FilterScore:
    """RMS errors (deg) of one filter over the scored samples: pooled tilt, roll, pitch, and tilt per scenario."""

    tilt_rms_deg: float
    roll_rms_deg: float
    pitch_rms_deg: float
    per_scenario_tilt_rms_deg: dict[str, float] = field(default_factory=dict)


# -- simulation ---------------------------------------------------------------------------------------------------
def _imu_model(desc: RobotDescription, rate_hz: float) -> tuple[mujoco.MjModel, int]:
    """The model with its physics step an integer fraction of the IMU period; returns (model, steps per sample)."""
    model = build_model(desc)
    period = 1.0 / rate_hz
    k = max(1, math.ceil(period / desc.physics_dt - 1e-9))
    model.opt.timestep = period / k
    return model, k


def _read(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    s = model.sensor(name)
    return data.sensordata[s.adr[0]: s.adr[0] + s.dim[0]].copy()


def _dynamic(desc: RobotDescription, name: str, settle_s: float, seconds: float, rate_hz: float,
             push: Callable[[float], np.ndarray] | None) -> ImuRecord:
    model, k = _imu_model(desc, rate_hz)
    base = index(model, desc).base_body
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    n = int(round((settle_s + seconds) * rate_hz))
    gyro, acc, quat = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 4))
    for i in range(n):
        t = i / rate_hz
        data.xfrc_applied[base, :3] = push(t - settle_s) if push is not None else 0.0
        for _ in range(k):
            mujoco.mj_step(model, data)
        # sensordata after mj_step belongs to the state at the step's start: quat, gyro and acc agree in time
        gyro[i], acc[i], quat[i] = (_read(model, data, s) for s in ("imu_gyro", "imu_acc", "imu_quat"))
    scored = np.arange(n) >= int(round(settle_s * rate_hz))
    return ImuRecord(name, 1.0 / rate_hz, gyro, acc, quat, scored)


def _pushes(t: float) -> np.ndarray:
    """Horizontal force on the torso (N) at time t after the settle: 0.1 s pulses every 2 s, rotating direction."""
    if t < 0.5:
        return np.zeros(3)
    k, phase = divmod(t - 0.5, 2.0)
    if phase > 0.1:
        return np.zeros(3)
    # the PD-only robot falls backwards past about 25 N x 0.1 s; sideways it takes more
    forces = ((18.0, 0, 0), (0, 50.0, 0), (-18.0, 0, 0), (0, -50.0, 0), (12.0, 35.0, 0), (-12.0, -35.0, 0))
    return np.array(forces[int(k) % len(forces)])


def _walk_pose(t: np.ndarray, h0: float) -> tuple[np.ndarray, np.ndarray]:
    """Walking-like torso trajectory from rest at t = 0 (s): positions (T,3) m and quaternions (T,4)."""
    t = np.asarray(t, dtype=float)
    tw = np.maximum(t, 0.0)
    ramp = np.where(tw < 1.0, 0.5 * (1 - np.cos(np.pi * np.minimum(tw, 1.0))), 1.0)
    dist = np.where(tw < 1.0, tw / 2 - np.sin(np.pi * np.minimum(tw, 1.0)) / (2 * np.pi), tw - 0.5)
    gait = 2 * np.pi / 0.8  # rad/s: a 0.8 s gait cycle, a foot strike every 0.4 s
    s = np.mod(tw, 0.4)  # time since the last foot strike
    jolt = ramp * np.exp(-s / 0.03) * (1 - np.cos(2 * np.pi * 18.0 * s))  # the strike rings the structure
    x = 0.35 * dist
    y = ramp * 0.035 * np.sin(gait * tw)
    z = h0 + ramp * (0.012 * np.cos(2 * gait * tw) - 0.0006 * jolt)
    roll = ramp * np.radians(4.0) * np.sin(gait * tw + 0.3)
    pitch = ramp * (np.radians(2.0) + np.radians(2.5) * np.sin(2 * gait * tw) + np.radians(0.3) * jolt)
    yaw = ramp * np.radians(8.0) * np.sin(gait * tw)
    quat = np.roll(Rotation.from_euler("ZYX", np.stack((yaw, pitch, roll), axis=-1)).as_quat(), 1, axis=-1)
    return np.stack((x, y, z), axis=-1), quat


def _walk(desc: RobotDescription, settle_s: float, seconds: float, rate_hz: float) -> ImuRecord:
    model, _ = _imu_model(desc, rate_hz)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    h0 = float(data.qpos[2])
    n = int(round((settle_s + seconds) * rate_hz))
    t = np.arange(n) / rate_hz - settle_s
    h = 1e-4  # s, central differences of the analytic trajectory
    p, q = _walk_pose(t, h0)
    p_minus, q_minus = _walk_pose(t - h, h0)
    p_plus, q_plus = _walk_pose(t + h, h0)
    vel = (p_plus - p_minus) / (2 * h)
    accel = (p_plus - 2 * p + p_minus) / h**2

    def body_rate(qa: np.ndarray, qb: np.ndarray, span: float) -> np.ndarray:
        dq = quat_mul(quat_conj(qa), qb)  # body-frame increment
        return 2.0 * dq[:, 1:] * np.sign(dq[:, :1]) / span

    w = body_rate(q_minus, q_plus, 2 * h)
    w_dot = (body_rate(q, q_plus, h) - body_rate(q_minus, q, h)) / h
    gyro, acc = np.empty((n, 3)), np.empty((n, 3))
    for i in range(n):
        data.qpos[:3], data.qpos[3:7] = p[i], q[i]
        data.qvel[:] = 0.0
        data.qacc[:] = 0.0
        data.qvel[:3], data.qvel[3:6] = vel[i], w[i]  # free joint: world linear, body angular
        data.qacc[:3], data.qacc[3:6] = accel[i], w_dot[i]
        mujoco.mj_inverse(model, data)
        gyro[i], acc[i] = _read(model, data, "imu_gyro"), _read(model, data, "imu_acc")
    return ImuRecord("walk", 1.0 / rate_hz, gyro, acc, q.copy(), t >= 0.0)


def simulate(desc: RobotDescription | None = None, seconds: float = 12.0, settle_s: float = 10.0,
             rate_hz: float = PICO_RATE_HZ, scenarios: tuple[str, ...] = SCENARIOS) -> list[ImuRecord]:
    """The named scenarios (default stand, push, walk), each settle_s unscored then seconds scored, true signals."""
    desc = desc or default()
    if not seconds > 0 or not settle_s >= 0:
        raise ValueError(f"seconds must be > 0 and settle_s >= 0, got {seconds} and {settle_s}")
    unknown = set(scenarios) - set(SCENARIOS)
    if unknown:
        raise ValueError(f"unknown scenarios {sorted(unknown)}; choose from {SCENARIOS}")
    make = {
        "stand": lambda: _dynamic(desc, "stand", settle_s, seconds, rate_hz, None),
        "push": lambda: _dynamic(desc, "push", settle_s, seconds, rate_hz, _pushes),
        "walk": lambda: _walk(desc, settle_s, seconds, rate_hz),
    }
    return [make[name]() for name in scenarios]


def add_noise(rec: ImuRecord, noise: ImuNoise, bias: SensorBias,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Measured gyro and acc (T, 3) of a record: truth plus constant bias, gyro bias random walk and white noise."""
    return measure(rec.gyro, rec.acc, rec.dt, noise, bias, rng)


# -- filters as deployed ------------------------------------------------------------------------------------------
def pico_to_host(gyro: np.ndarray, acc: np.ndarray, rate_hz: float = PICO_RATE_HZ) -> tuple[np.ndarray, ...]:
    """What the host receives from the emulated Pico: decoded (quat (T,4), gyro (T,3), acc (T,3)), three decimals."""
    pico = EmulatedPico(rate_hz)
    decoder = LineDecoder(synced=True)
    samples = decoder.feed(b"".join(pico.lines(gyro, acc)))
    if len(samples) != len(gyro):
        raise RuntimeError(f"the protocol lost samples: {decoder.stats}")
    return tuple(np.array([getattr(s, f) for s in samples]) for f in ("quat", "gyro", "acc"))


def run_filters(gyro: np.ndarray, acc: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """Every filter's orientation estimate (T, 4) from the same measured series, each as deployed."""
    q_pico, gyro_host, acc_host = pico_to_host(gyro, acc, 1.0 / dt)
    return {
        "complementary": q_pico,
        "vqf": vqf_filter(gyro_host, acc_host, dt, VqfConfig())[0],
        "vqf_basic": vqf_filter(gyro_host, acc_host, dt, BASIC)[0],
    }


def tilt_errors(q_est: np.ndarray, q_true: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tilt, roll and pitch errors (rad, (T,)) from the gravity direction in the IMU frame, heading-free."""
    up = np.array([0.0, 0.0, 1.0])
    u_est, u_true = quat_rotate(quat_conj(q_est), up), quat_rotate(quat_conj(q_true), up)
    tilt = np.arccos(np.clip(np.sum(u_est * u_true, axis=-1), -1.0, 1.0))

    def roll_pitch(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.arctan2(u[:, 1], u[:, 2]), np.arctan2(-u[:, 0], np.hypot(u[:, 1], u[:, 2]))

    (r_e, p_e), (r_t, p_t) = roll_pitch(u_est), roll_pitch(u_true)
    wrap = lambda a: (a + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    return tilt, wrap(r_e - r_t), wrap(p_e - p_t)


def _rms_deg(x: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(np.square(x))))) if x.size else float("nan")


def evaluate(records: list[ImuRecord], noise: ImuNoise = ImuNoise(), seed: int = 0) -> dict[str, FilterScore]:
    """Score every filter on the records (one IMU: same bias draw for all of them), pooled over scored samples."""
    rng = np.random.default_rng(seed)
    bias = draw_bias(noise, rng)
    errors: dict[str, list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]] = {f: [] for f in FILTERS}
    for rec in records:
        gyro, acc = add_noise(rec, noise, bias, rng)
        for name, q in run_filters(gyro, acc, rec.dt).items():
            tilt, roll, pitch = tilt_errors(q[rec.scored], rec.quat[rec.scored])
            errors[name].append((rec.name, tilt, roll, pitch))
    scores = {}
    for name, parts in errors.items():
        cat = [np.concatenate([p[i] for p in parts]) for i in (1, 2, 3)]
        scores[name] = FilterScore(_rms_deg(cat[0]), _rms_deg(cat[1]), _rms_deg(cat[2]),
                                   {scen: _rms_deg(t) for scen, t, _, _ in parts})
    return scores


def update_cost_us(n: int = 2000, seed: int = 0) -> dict[str, float]:
    """Host cost of one filter update (us), per sample: the Python shells as a node would call them."""
    rng = np.random.default_rng(seed)
    gyro = rng.normal(0, 0.2, (n, 3))
    acc = rng.normal(0, 0.5, (n, 3)) + [0, 0, 9.81]
    dt = 1.0 / PICO_RATE_HZ
    out: dict[str, float] = {}
    comp = ComplementaryFilter()
    t0 = time.perf_counter()
    for g, a in zip(gyro, acc):
        comp.update(g, a, dt)
    out["complementary"] = (time.perf_counter() - t0) / n * 1e6
    for name, cfg in (("vqf", VqfConfig()), ("vqf_basic", BASIC)):
        stream = VqfStream(dt, cfg)
        t0 = time.perf_counter()
        for g, a in zip(gyro, acc):
            stream.update(g, a)
        out[name] = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    vqf_filter(gyro, acc, dt)
    out["vqf_batch"] = (time.perf_counter() - t0) / n * 1e6
    return out
