"""A library of real walks: the shipped policies in the simulator, the estimator's inputs logged as it reads them.

Each walk is one scenario (policy, command, terrain, physics) and one seed: the MuJoCo model from the description
(the training simulator's position actuators, its randomisation ranges when asked for, the actuation latency), the
shipped ONNX policy stepped at the policy rate on the *true* state (as in training: the gait is the policy's own,
and the estimator under test never steers it), and the estimator's inputs made as the robot makes them:

- joints every motor tick, quantised like the AK replies (`sensors.EncoderModel`) with encoder noise;
- the IMU as the twin's Pico: each sample the mean of the physics steps since the last one (the sensor's own
  low-pass), white noise, constant bias and gyro-bias random walk (`hardware.imu.noise.ImuNoise`), the
  report's filter and the three-decimal line (`hardware.imu.emulator.EmulatedPico`), parsed by the line protocol;
  the line reaches the estimator ``imu_lag_s`` after it was sampled and is stamped on arrival, as a host stamps
  it (the estimator cannot see the age).

Truth (base position, velocity, orientation, the ground under the torso and under each foot, foot forces and
sole velocities) is kept beside the inputs at each joint sample's own stamp, never in them. Walks are cached
under ``runs/walks`` (a content hash of scenario, seed, config, policy file and `LIBRARY_VERSION`), so the
estimator can be replayed against them cheaply. Seeds: `TUNING_SEEDS` to tune on, `HELD_OUT_SEEDS` to report.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from slider_stack.estimation.estimator import ImuSample, JointSample, KalmanEstimator, ReportEstimator
from slider_stack.estimation.sensors import EncoderModel
from slider_stack.hardware.imu.emulator import EmulatedPico
from slider_stack.hardware.imu.noise import ImuNoise, draw_bias
from slider_stack.hardware.imu.filter import PICO_RATE_HZ
from slider_stack.hardware.imu.protocol import Reject, parse_line
from slider_stack.learn.runtime import OnnxPolicy  # onnxruntime only: no torch
from slider_stack.robot.description import RobotDescription, default
from slider_stack.robot.model import build_model, index
from slider_stack.robot.terrain import Terrain
from slider_stack.sim.config import FALL_HEIGHT_M
from slider_stack.sim import observation as O
from slider_stack.sim.config import RandomisationConfig
from slider_stack.sim.randomise import nominal_params, randomise

Array = npt.NDArray[np.float64]
LIBRARY_VERSION = 3  # bump when generation changes what a seed produces (invalidates the cache)
POLICY_DIR = Path(__file__).resolve().parents[2] / "policies"
CACHE_DIR = Path("runs") / "walks"
TUNING_SEEDS = (0, 1, 2, 3)
HELD_OUT_SEEDS = (100, 101)


@dataclass(frozen=True)
class Scenario:
    """A walk: the shipped policy (``walk`` or ``climb``), its command (m/s), the terrain, physics changes."""

    name: str
    policy: str = "walk"
    vx: float = 0.5
    vy: float = 0.0
    terrain: Terrain = field(default_factory=Terrain)
    randomise: bool = False  # training's randomisation ranges (masses, friction, gains, strength, latency)
    torso_mass_scale: float = 1.0  # the torso heavier than the description says (the estimator is not told)

    def __post_init__(self) -> None:
        if self.policy not in ("walk", "climb"):
            raise ValueError(f"Scenario.policy must be walk or climb, got {self.policy!r}")
        if not 0.5 <= self.torso_mass_scale <= 2.0:
            raise ValueError(f"Scenario.torso_mass_scale must be in [0.5, 2], got {self.torso_mass_scale}")


SCENARIOS: tuple[Scenario, ...] = (
    Scenario("flat_0.3", vx=0.3),
    Scenario("flat_0.5", vx=0.5),
    Scenario("flat_0.8", vx=0.8),
    Scenario("sideways", vx=0.1, vy=0.25),
    Scenario("randomised", vx=0.5, randomise=True),
    Scenario("heavy_torso", vx=0.5, torso_mass_scale=1.2),
    Scenario("slope", policy="climb", vx=0.5, terrain=Terrain(kind="slope", angle_deg=10.0, start_x=1.0)),
    Scenario("stairs", policy="climb", vx=0.5, terrain=Terrain(kind="stairs", step_height=0.04, start_x=1.0)),
)


def scenario(name: str) -> Scenario:
    """The library's scenario of that name."""
    for s in SCENARIOS:
        if s.name == name:
            return s
    raise ValueError(f"unknown scenario {name!r}; known: {[s.name for s in SCENARIOS]}")


@dataclass(frozen=True)
class WalkConfig:
    """Generation settings: duration (s), IMU rate (Hz), lag (s) and noise, actuation latency (physics steps, the
    randomised scenarios draw theirs), encoder noise (std, joint units before quantisation)."""

    duration_s: float = 8.0  # of walking, after the stand
    stand_s: float = 1.0  # standing on the nominal pose first, as the robot does after the gantry lets go
    imu_rate_hz: float = PICO_RATE_HZ
    imu_lag_s: float = 0.004  # sampling to the estimator: the twin measured 2-7 ms (serial, DDS, phase)
    imu_noise: bool = True
    imu_average: bool = True
    latency_steps: int = 4  # 8 ms from the policy's state to the targets acting (training drew 0-16 ms)
    joint_pos_std: float = 0.0005
    joint_vel_std: float = 0.01
    joint_tau_std: float = 0.2

    def __post_init__(self) -> None:
        if not (self.duration_s > 0 and self.imu_rate_hz > 0 and self.imu_lag_s >= 0 and self.latency_steps >= 0
                and self.stand_s >= 0):
            raise ValueError("WalkConfig: duration_s, imu_rate_hz > 0 and imu_lag_s, latency_steps, stand_s >= 0 "
                             "please")


@dataclass(frozen=True)
class Walk:
    """One recorded walk: per motor tick n, the estimator's inputs and the truth at the joint sample's stamp.

    Inputs: t (n,), q, qd, tau (n, 10); the IMU sample the estimator has at that tick: imu_t (n,) its arrival
    stamp (NaN: none yet), imu_quat (n, 4), imu_gyro, imu_acc (n, 3), imu_age (n,) s since it was sampled; every
    line in arrival order: line_t (m,) arrival stamps, line_quat (m, 4), line_gyro, line_acc (m, 3), and
    lines_by (n,) how many had arrived by each tick.
    Truth: pos, vel (n, 3) of the base origin (world), quat (n, 4), ground (n,) under the torso, ground_feet (n, 2)
    under each sole centre, foot_z (n, 2) sole-centre heights (world), foot_force (n, 2) N, foot_vel (n, 2, 3)
    m/s of the soles. start: the first tick of the walking (before it the robot stands). fell: the torso came
    down (the walk stops there).
    """

    scenario: str
    seed: int
    policy_sha256: str
    t: Array
    q: Array
    qd: Array
    tau: Array
    imu_t: Array
    imu_quat: Array
    imu_gyro: Array
    imu_acc: Array
    imu_age: Array
    line_t: Array
    line_quat: Array
    line_gyro: Array
    line_acc: Array
    lines_by: Array
    pos: Array
    vel: Array
    quat: Array
    ground: Array
    ground_feet: Array
    foot_z: Array
    foot_force: Array
    foot_vel: Array
    start: int
    fell: bool
    fell_at: float

    def inputs(self) -> list[tuple[float, JointSample, ImuSample | None, list[ImuSample]]]:
        """(t, joints, latest imu or None, the IMU lines that arrived since the last tick) per motor tick, in the
        order the estimator consumes them."""
        lines = [ImuSample(float(t), q, g, a) for t, q, g, a in zip(self.line_t, self.line_quat, self.line_gyro,
                                                                    self.line_acc)]
        out: list[tuple[float, JointSample, ImuSample | None, list[ImuSample]]] = []
        done = 0
        for k, t in enumerate(self.t.tolist()):
            upto = int(self.lines_by[k])
            out.append((t, JointSample(t, self.q[k], self.qd[k], self.tau[k]), lines[upto - 1] if upto else None,
                        lines[done:upto]))
            done = upto
        return out

    @property
    def height(self) -> Array:
        """True height (n,) m of the base origin above the ground under it (what the policy observes)."""
        return self.pos[:, 2] - self.ground


def policy_path(name: str) -> Path:
    """The shipped policy file (policies/<name>.onnx)."""
    return POLICY_DIR / f"{name}.onnx"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _key(sc: Scenario, seed: int, cfg: WalkConfig, sha: str, desc: RobotDescription) -> str:
    raw = json.dumps([LIBRARY_VERSION, repr(sc), seed, dataclasses.asdict(cfg), sha, repr(desc)], sort_keys=True)
    return hashlib.sha256(raw.encode()).hexdigest()[:16]


def load_or_generate(sc: Scenario, seed: int, cfg: WalkConfig = WalkConfig(), desc: RobotDescription | None = None,
                     cache_dir: Path | None = CACHE_DIR) -> Walk:
    """The walk from the cache, or generated (and cached) if it is not there; ``cache_dir=None``: no cache."""
    desc = desc or default()
    path = policy_path(sc.policy)
    sha = _sha256(path)
    file = None if cache_dir is None else Path(cache_dir) / f"{sc.name}_s{seed}_{_key(sc, seed, cfg, sha, desc)}.npz"
    if file is not None and file.is_file():
        with np.load(file) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays.pop("meta")))
        meta["start"] = int(meta["start"])
        return Walk(**meta, **arrays)
    walk = generate(sc, seed, cfg, desc)
    if file is not None:
        file.parent.mkdir(parents=True, exist_ok=True)
        arrays = {f.name: getattr(walk, f.name) for f in dataclasses.fields(Walk)
                  if isinstance(getattr(walk, f.name), np.ndarray)}
        meta = {k: getattr(walk, k) for k in ("scenario", "seed", "policy_sha256", "start", "fell", "fell_at")}
        tmp = file.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, meta=json.dumps(meta), **arrays)
        tmp.replace(file)
    return walk


def _apply_physics(model: mujoco.MjModel, sc: Scenario, seed: int, desc: RobotDescription, cfg: WalkConfig) -> int:
    """Scenario physics written into the model; the actuation latency (physics steps) to use."""
    ix = index(model, desc)
    latency = cfg.latency_steps
    if sc.randomise:
        rc = RandomisationConfig(latency_substeps=8)  # the shipped walk policy's training range (0-16 ms)
        slide = np.array([j.group == "slide" for j in desc.joints])
        p = randomise(nominal_params(model, ix.actuator), np.random.default_rng(10_000 + seed), rc, slide)
        a = ix.actuator
        model.body_mass[:] = p.body_mass
        model.geom_friction[ix.pad_geoms.ravel(), 0] = p.friction
        model.actuator_gainprm[a, 0] = p.kp
        model.actuator_biasprm[a, 1] = -p.kp
        model.actuator_biasprm[a, 2] = -p.kd
        model.actuator_forcerange[a, 0] = -p.force_limit
        model.actuator_forcerange[a, 1] = p.force_limit
        latency = p.latency_substeps
    model.body_mass[ix.base_body] *= sc.torso_mass_scale
    return latency


def generate(sc: Scenario, seed: int, cfg: WalkConfig = WalkConfig(), desc: RobotDescription | None = None) -> Walk:
    """Simulate one walk (see the module docstring); seed drives the IMU and encoder noise and the physics draw."""
    desc = desc or default()
    path = policy_path(sc.policy)
    policy = OnnxPolicy(path)
    meta = policy.metadata
    model = build_model(desc, sc.terrain)
    latency = _apply_physics(model, sc, seed, desc, cfg)
    data = mujoco.MjData(model)
    ix = index(model, desc)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(seed)
    dt = float(model.opt.timestep)
    per_policy = round(1.0 / (float(meta.get("policy_rate_hz", desc.policy_rate_hz)) * dt))
    per_motor = round(1.0 / (desc.motor_rate_hz * dt))
    nominal, scales = np.array(meta["nominal_pose"]), np.array(meta["action_scale"])
    lower, upper = np.array(desc.joint_lower), np.array(desc.joint_upper)
    history, period = int(meta["history"]), float(meta["gait_period_s"])
    v_ref = np.array([sc.vx, sc.vy])
    encoders = EncoderModel(desc)
    pico = EmulatedPico(cfg.imu_rate_hz)
    noise = ImuNoise() if cfg.imu_noise else ImuNoise(0.0, 0.0, 0.0, 0.0, 0.0)
    bias = draw_bias(noise, rng)
    gyro_walk = np.zeros(3)

    def adr(name: str) -> slice:
        s = model.sensor(name)
        return slice(int(s.adr[0]), int(s.adr[0]) + int(s.dim[0]))

    gyro_adr, acc_adr = adr("imu_gyro"), adr("imu_acc")
    jpos = np.array([int(model.sensor(f"{n}_pos").adr[0]) for n in desc.joint_names])
    jvel = np.array([int(model.sensor(f"{n}_vel").adr[0]) for n in desc.joint_names])
    touch = np.array([int(model.sensor(f"{s}_foot_touch").adr[0]) for s in ("right", "left")])
    sole = np.array([0.0, 0.0, -desc.foot.sole_below_ankle])
    vel6 = np.zeros(6)
    imu_sum, imu_steps, next_imu_t = np.zeros(6), 0, 0.0
    lines: deque[tuple[float, float, object]] = deque()  # (sampled at, arrives at, parsed sample)
    have: tuple[float, float, object] | None = None
    pending: deque[tuple[int, Array]] = deque()  # (physics step it acts from, targets)
    hist = None
    rec: dict[str, list] = {k: [] for k in ("t", "q", "qd", "tau", "imu_t", "imu_quat", "imu_gyro", "imu_acc",
                                            "imu_age", "line_t", "line_quat", "line_gyro", "line_acc",
                                            "lines_by", "pos", "vel", "quat", "ground", "ground_feet", "foot_z",
                                            "foot_force", "foot_vel")}
    nan3, nan4 = np.full(3, np.nan), np.full(4, np.nan)
    fell_at = math.nan
    terrain = sc.terrain
    stand = round(cfg.stand_s / dt)
    n_steps = stand + round(cfg.duration_s / dt)
    data.ctrl[ix.actuator] = nominal
    start = -1
    for step in range(n_steps):
        t = float(data.time)
        if step >= stand and (step - stand) % per_policy == 0:  # the policy on the true state, as in training
            ground = terrain.height_at(float(data.qpos[0]))
            qd_j = data.qvel[ix.dof]
            frame = O.state_frame(data.qpos[3:7], data.qvel[3:6], data.qvel[0:3], data.qpos[2] - ground,
                                  data.qpos[ix.qpos], qd_j, nominal)
            hist = O.initial_history(frame, history) if hist is None else O.push_history(hist, frame)
            obs = O.observation(hist, v_ref, t - stand * dt, period)  # the gait clock starts with the walk
            target = np.clip(nominal + scales * np.clip(policy(obs), -1.0, 1.0), lower, upper)
            pending.append((step + latency, target))
        while pending and pending[0][0] <= step:
            data.ctrl[ix.actuator] = pending.popleft()[1]
        base_pos, base_vel, base_quat = data.qpos[:3].copy(), data.qvel[:3].copy(), data.qpos[3:7].copy()
        soles = np.array([data.xpos[b] + data.xmat[b].reshape(3, 3) @ sole for b in ix.foot_bodies])
        sole_vel = []
        for b, p in zip(ix.foot_bodies, soles):
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, int(b), vel6, 0)  # world, at the body
            sole_vel.append(vel6[3:] + np.cross(vel6[:3], p - data.xpos[b]))
        mujoco.mj_step(model, data)  # sensors: the state the step started from
        if cfg.imu_average:
            imu_sum[:3] += data.sensordata[gyro_adr]
            imu_sum[3:] += data.sensordata[acc_adr]
            imu_steps += 1
        if t + 1e-9 >= next_imu_t:
            next_imu_t += pico.dt
            if cfg.imu_average:
                g, a = imu_sum[:3] / imu_steps, imu_sum[3:] / imu_steps
                imu_sum[:], imu_steps = 0.0, 0
            else:
                g, a = data.sensordata[gyro_adr].copy(), data.sensordata[acc_adr].copy()
            gyro_walk += rng.normal(0.0, noise.gyro_bias_walk * math.sqrt(pico.dt), 3)
            g = g + bias.gyro + gyro_walk + rng.normal(0.0, noise.gyro_noise, 3)
            a = a + bias.acc + rng.normal(0.0, noise.acc_noise, 3)
            sample = parse_line(pico.step(g, a).rstrip(b"\n"))
            if not isinstance(sample, Reject):
                lines.append((t, t + cfg.imu_lag_s, sample))
        while lines and lines[0][1] <= t + 1e-9:
            have = lines.popleft()
            rec["line_t"].append(have[1])
            for k, v in (("line_quat", have[2].quat), ("line_gyro", have[2].gyro), ("line_acc", have[2].acc)):
                rec[k].append(np.asarray(v, dtype=float))
        if step % per_motor == 0:
            q = data.sensordata[jpos] + rng.normal(0.0, cfg.joint_pos_std, 10)
            qd = data.sensordata[jvel] + rng.normal(0.0, cfg.joint_vel_std, 10)
            tau = data.actuator_force[ix.actuator] + rng.normal(0.0, cfg.joint_tau_std, 10)
            q, qd, tau = encoders(q, qd, tau)
            if start < 0 and step >= stand:
                start = len(rec["t"])
            for k, v in (("t", t), ("q", q), ("qd", qd), ("tau", tau), ("lines_by", len(rec["line_t"]))):
                rec[k].append(v)
            if have is None:
                rec["imu_t"].append(math.nan)
                for k, v in (("imu_quat", nan4), ("imu_gyro", nan3), ("imu_acc", nan3)):
                    rec[k].append(v)
                rec["imu_age"].append(math.nan)
            else:
                sampled, arrived, s = have
                rec["imu_t"].append(arrived)
                for k, v in (("imu_quat", s.quat), ("imu_gyro", s.gyro), ("imu_acc", s.acc)):
                    rec[k].append(np.asarray(v, dtype=float))
                rec["imu_age"].append(t - sampled)
            rec["pos"].append(base_pos)
            rec["vel"].append(base_vel)
            rec["quat"].append(base_quat)
            rec["ground"].append(terrain.height_at(float(base_pos[0])))
            rec["ground_feet"].append([terrain.height_at(float(p[0])) for p in soles])
            rec["foot_z"].append(soles[:, 2])
            rec["foot_force"].append(data.sensordata[touch].copy())
            rec["foot_vel"].append(np.array(sole_vel))
        if data.qpos[2] - terrain.height_at(float(data.qpos[0])) < FALL_HEIGHT_M:
            fell_at = float(data.time)
            break
    arrays = {k: np.array(v, dtype=float) for k, v in rec.items()}
    arrays["lines_by"] = arrays["lines_by"].astype(np.int64)
    return Walk(scenario=sc.name, seed=seed, policy_sha256=_sha256(path), start=max(start, 0),
                fell=math.isfinite(fell_at), fell_at=fell_at, **arrays)


def library(seeds: tuple[int, ...] = HELD_OUT_SEEDS, scenarios: tuple[Scenario, ...] = SCENARIOS,
            cfg: WalkConfig = WalkConfig(), cache_dir: Path | None = CACHE_DIR) -> list[Walk]:
    """Every scenario at every seed (cached)."""
    return [load_or_generate(sc, seed, cfg, cache_dir=cache_dir) for sc in scenarios for seed in seeds]


@dataclass(frozen=True)
class Track:
    """One estimator's outputs over a walk (n ticks): position, velocity (n, 3), quat (n, 4), contact (n, 2),
    status (n,) str, the degraded and lost causes counted (a cause: a health reason without its numbers)."""

    position: Array
    velocity: Array
    quat: Array
    contact: Array
    status: tuple[str, ...]
    causes: dict[str, int]


def _cause(reason: str) -> str:
    return reason.split(",")[0].split(" (")[0].strip()


def replay(walk: Walk, estimator, every_line: bool = True) -> Track:
    """Feed a walk's inputs to an estimator (anything with the estimators' ``step``) in order; every_line: offer
    each IMU line as it arrives (``imu``), as the deployed node does, besides the latest one at each step."""
    pos, vel, quat, contact, status = [], [], [], [], []
    causes: dict[str, int] = {}
    for t, joints, imu, new in walk.inputs():
        if every_line:
            for s in new:
                estimator.imu(s)
        e = estimator.step(t, joints, imu)
        pos.append(e.position)
        vel.append(e.velocity_world)
        quat.append(e.quat)
        contact.append(e.contact)
        status.append(e.health.status)
        if e.health.status in ("degraded", "lost"):
            for r in e.health.reasons:
                causes[_cause(r)] = causes.get(_cause(r), 0) + 1
    return Track(np.array(pos), np.array(vel), np.array(quat), np.array(contact), tuple(status), causes)


def metrics(walk: Walk, track: Track) -> dict[str, float]:
    """Drift (% of the horizontal distance walked), world-velocity RMSE (m/s, 3-D), height RMSE (m: the estimate's
    z against the base's height above the ground under it, the policy's observation), over the walking ticks
    with a finite estimate; the first such tick is where both tracks start."""
    ok = np.isfinite(track.position).all(1) & np.isfinite(track.velocity).all(1)
    ok[:walk.start] = False
    if not ok.any():
        return {"distance_m": 0.0, "drift_pct": math.nan, "vel_rmse_mps": math.nan, "height_rmse_m": math.nan,
                "valid_fraction": 0.0}
    i0, i1 = int(np.argmax(ok)), int(len(ok) - 1 - np.argmax(ok[::-1]))
    walked = walk.pos[i1, :2] - walk.pos[i0, :2]
    est = track.position[i1, :2] - track.position[i0, :2]
    distance = float(np.linalg.norm(walked))
    verr = track.velocity[ok] - walk.vel[ok]
    return {
        "distance_m": distance,
        "drift_pct": 100.0 * float(np.linalg.norm(est - walked)) / max(distance, 1e-9),
        "vel_rmse_mps": float(np.sqrt(np.mean(np.sum(verr**2, axis=1)))),
        "height_rmse_m": float(np.sqrt(np.mean((track.position[ok, 2] - walk.height[ok]) ** 2))),
        "valid_fraction": float(ok.mean()),
    }


def height_above_feet(walk: Walk) -> Array:
    """True height (n,) m of the base above the ground under its loaded feet (the estimators' height contract):
    the ground under each sole weighted by its share of the two feet's force, held while neither is loaded."""
    force = np.maximum(walk.foot_force, 0.0)
    total = force.sum(1)
    level = np.empty(len(total))
    last = float(walk.ground_feet[0].mean()) if len(total) else 0.0
    for k in range(len(total)):
        if total[k] > 1.0:
            last = float(force[k] @ walk.ground_feet[k] / total[k])
        level[k] = last
    return walk.pos[:, 2] - level


ESTIMATOR_KINDS = ("kf", "report")


def evaluate(walks: Sequence[Walk], config=None, kinds: Sequence[str] = ESTIMATOR_KINDS) -> dict[str, Any]:
    """Per estimator: mean and worst (over seeds) of each metric per scenario, the means over all walks, the worst
    scenario's mean drift, falls (walks whose robot fell: their metrics are over the part walked, and counted
    here), and the degraded / lost causes counted over every tick."""
    make = {"kf": lambda: KalmanEstimator(config=config), "report": lambda: ReportEstimator(config=config)}
    out: dict[str, Any] = {"walks": len(walks), "falls": int(sum(w.fell for w in walks)),
                           "fell": sorted(f"{w.scenario}/s{w.seed}" for w in walks if w.fell)}
    for kind in kinds:
        per: dict[str, list[dict[str, float]]] = {}
        causes: dict[str, int] = {}
        for w in walks:
            track = replay(w, make[kind]())
            m = metrics(w, track)
            ok = np.isfinite(track.position).all(1)
            ok[:w.start] = False
            m["height_above_feet_rmse_m"] = float(np.sqrt(np.mean((track.position[ok, 2]
                                                                   - height_above_feet(w)[ok]) ** 2)))
            per.setdefault(w.scenario, []).append(m)
            for c, n in track.causes.items():
                causes[c] = causes.get(c, 0) + n
        keys = ("drift_pct", "vel_rmse_mps", "height_rmse_m", "height_above_feet_rmse_m")
        scen = {name: {**{k: float(np.mean([m[k] for m in ms])) for k in keys},
                       **{f"{k}_worst": float(np.max([m[k] for m in ms])) for k in keys}} for name, ms in per.items()}
        every = [m for ms in per.values() for m in ms]
        out[kind] = {"scenarios": scen, **{k: float(np.mean([m[k] for m in every])) for k in keys},
                     "drift_pct_worst_scenario": float(max(s["drift_pct"] for s in scen.values())),
                     "causes": causes}
    return out
