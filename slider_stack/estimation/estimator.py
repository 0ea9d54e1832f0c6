"""The per-step estimator API: timestamped joint and IMU samples in, base state, contact and health out.

Two estimators share it: `ReportEstimator` (the report's leg odometry, `odometry.py`) and `KalmanEstimator`
(the Kalman filter, `kalman.py`). Both are thin stateful shells over pure cores; the only state besides the
core's is a kinematics scratch `MjData`. Call `step(t, joints, imu)` once per control tick with the latest samples
(or None if none arrived yet); samples older than the config's age limits, non-finite or going back in time are
stale and put the output in a degraded state (`health.status`), never passed off as fresh:

- ``ok``: both inputs fresh.
- ``degraded``: one input stale. The Kalman filter keeps going on the other (IMU only: dead reckoning; legs only:
  constant-velocity model on the held orientation); the report's estimator cannot, and returns NaN.
- ``init``: the Kalman filter has not had its first joint and IMU samples yet (NaN).
- ``lost``: both stale, or one stale for longer than ``lost_after_s``: position and velocity are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from slider_stack.estimation import kalman, odometry
from slider_stack.estimation.attitude import apply_tilt, integrate_gyro
from slider_stack.estimation.legs import N_JOINTS, LegKinematics
from slider_stack.robot.description import RobotDescription, default

Array = npt.NDArray[np.float64]
NAN3 = np.full(3, np.nan)


@dataclass(frozen=True)
class JointSample:
    """Joint states at time t (s): positions q (10,) rad|m, velocities qd (10,), torques tau (10,) Nm|N."""

    t: float
    q: Array
    qd: Array
    tau: Array

    def problem(self) -> str | None:
        """Why this sample cannot be used (shape or NaN), or None."""
        for name in ("q", "qd", "tau"):
            v = np.asarray(getattr(self, name))
            if v.shape != (N_JOINTS,):
                return f"joint {name} has shape {v.shape}, expected ({N_JOINTS},) in the description's order"
            if not math.isfinite(v.sum()):  # NaN or inf anywhere makes the sum non-finite
                return f"joint {name} is not finite"
        return None if math.isfinite(self.t) else "joint stamp is not finite"


@dataclass(frozen=True)
class ImuSample:
    """IMU at time t (s): orientation quat (4,) w, x, y, z (base to world), gyro (3,) rad/s, acc (3,) m/s^2 body."""

    t: float
    quat: Array
    gyro: Array
    acc: Array

    def problem(self) -> str | None:
        """Why this sample cannot be used (shape, NaN, zero quaternion), or None."""
        for name, n in (("quat", 4), ("gyro", 3), ("acc", 3)):
            v = np.asarray(getattr(self, name))
            if v.shape != (n,):
                return f"imu {name} has shape {v.shape}, expected ({n},)"
            if not math.isfinite(v.sum()):
                return f"imu {name} is not finite"
        if float(np.dot(self.quat, self.quat)) < 0.25:
            return "imu quaternion is not a rotation (norm < 0.5)"
        return None if math.isfinite(self.t) else "imu stamp is not finite"


@dataclass(frozen=True)
class Health:
    """``ok`` | ``degraded`` | ``lost`` | ``init``, input ages (s, inf if never), and why."""

    status: str
    imu_age_s: float
    joints_age_s: float
    reasons: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True when both inputs are fresh."""
        return self.status == "ok"


@dataclass(frozen=True)
class Estimate:
    """Base state at time t (s): position (3,) m, quat (4,) w x y z, velocity (3,) m/s in world and body frames,
    contact (2,) bool and contact trust (2,) in [0, 1] (right, left), health."""

    t: float
    position: Array
    quat: Array
    velocity_world: Array
    velocity_body: Array
    contact: Array
    contact_trust: Array
    health: Health


@dataclass(frozen=True)
class EstimatorConfig:
    """Staleness limits (s), contact-trust force band (fraction of body weight) and the Kalman filter's noises."""

    max_joint_age_s: float = 0.03  # three motor ticks at 100 Hz
    max_imu_age_s: float = 0.03
    lost_after_s: float = 0.5
    contact_share_low: float = 0.15  # trust 0 below this share of the two feet's vertical force
    contact_share_high: float = 0.4  # trust 1 above it
    contact_min_load: float = 0.15  # both feet together carry less than this fraction of m g: no foot is trusted
    # kinematic contact cue: a foot this much (m) higher than the lower one (world z from the encoders and the
    # attitude) starts to lose trust, and has none at the second value; (0, 0) switches the cue off. The joint
    # torques alone trust a fast-swinging foot (its PD torques read as load): the twin showed it
    contact_height_band: tuple[float, float] = (0.01, 0.025)
    # the foot point as the pivot of a rolling foot (legs.feet with the attitude): off, it moves during the
    # flat phase of heel-to-toe roll and leaks into position (harness walk drift 1.1 % -> 13 %)
    rolling_feet: bool = False
    kalman: kalman.KalmanConfig = field(default_factory=kalman.KalmanConfig)

    def __post_init__(self) -> None:
        if not 0 < self.max_joint_age_s < self.lost_after_s or not 0 < self.max_imu_age_s < self.lost_after_s:
            raise ValueError("EstimatorConfig: need 0 < max_joint_age_s, max_imu_age_s < lost_after_s")
        if not 0 <= self.contact_share_low < self.contact_share_high <= 1:
            raise ValueError("EstimatorConfig: need 0 <= contact_share_low < contact_share_high <= 1")


def _cross(w: Array, p: Array) -> Array:
    """w x p for w (3,) and each row of p (n, 3) (numpy's cross is slow on tiny arrays)."""
    return np.stack([w[1] * p[:, 2] - w[2] * p[:, 1], w[2] * p[:, 0] - w[0] * p[:, 2],
                     w[0] * p[:, 1] - w[1] * p[:, 0]], axis=1)


def quat_to_matrix(q: Array) -> Array:
    """Rotation matrix (3, 3) of a quaternion (4,) w, x, y, z (normalised here)."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


class _Inputs:
    """Freshness bookkeeping shared by both estimators."""

    def __init__(self, cfg: EstimatorConfig) -> None:
        self.cfg = cfg
        self.last_joints_t = -np.inf
        self.last_imu_t = -np.inf
        self.stale_since: float | None = None

    def check(self, t: float, joints: JointSample | None, imu: ImuSample | None
              ) -> tuple[JointSample | None, ImuSample | None, Health]:
        """The usable samples (None where stale) and the health they give at time t (s)."""
        reasons: list[str] = []
        j_ok = self._fresh("joints", t, joints, self.cfg.max_joint_age_s, self.last_joints_t, reasons)
        i_ok = self._fresh("imu", t, imu, self.cfg.max_imu_age_s, self.last_imu_t, reasons)
        if j_ok and joints is not None:
            self.last_joints_t = joints.t
        if i_ok and imu is not None:
            self.last_imu_t = imu.t
        j_age = t - joints.t if joints is not None and np.isfinite(joints.t) else np.inf
        i_age = t - imu.t if imu is not None and np.isfinite(imu.t) else np.inf
        if j_ok and i_ok:
            self.stale_since = None
            status = "ok"
        else:
            self.stale_since = t if self.stale_since is None else self.stale_since
            long = t - self.stale_since > self.cfg.lost_after_s
            status = "lost" if (not j_ok and not i_ok) or long else "degraded"
            if long:
                reasons.append(f"stale for {t - self.stale_since:.3f} s > lost_after_s")
        health = Health(status, float(i_age), float(j_age), tuple(reasons))
        return (joints if j_ok else None), (imu if i_ok else None), health

    @staticmethod
    def _fresh(name: str, t: float, sample: JointSample | ImuSample | None, max_age: float, last_t: float,
               reasons: list[str]) -> bool:
        if sample is None:
            reasons.append(f"{name}: no sample")
            return False
        problem = sample.problem()
        if problem:
            reasons.append(f"{name}: {problem}")
            return False
        if sample.t < last_t:
            reasons.append(f"{name}: stamp went back in time ({sample.t:.4f} < {last_t:.4f})")
            return False
        if t - sample.t > max_age:
            reasons.append(f"{name}: stale, {t - sample.t:.3f} s old > {max_age} s")
            return False
        return True


class _Base:
    def __init__(self, desc: RobotDescription | None, config: EstimatorConfig | None,
                 kinematics: LegKinematics | None) -> None:
        self.desc = desc or default()
        self.config = config or EstimatorConfig()
        self.legs = kinematics or LegKinematics(self.desc)
        self.inputs = _Inputs(self.config)
        self.weight = self.desc.total_mass() * -kalman.GRAVITY[2]
        self.last_t: float | None = None
        self.last_quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.last_trust = np.ones(2)

    def contact_trust(self, foot_force_world: Array, prior: Array | None) -> Array:
        """Trust (2,) in [0, 1] from the vertical foot forces (2,) N, times the gait-phase prior if one is given.

        A foot's share of the two feet's load, not its absolute force: the joint torques see only the weight
        above the slides (the leg rods and feet hang below), and a standing robot splits it between both feet.
        """
        c = self.config
        force = [max(float(f), 0.0) for f in foot_force_world]
        total = force[0] + force[1]
        if total < c.contact_min_load * self.weight:
            return np.zeros(2)
        span = c.contact_share_high - c.contact_share_low
        w = [min(max((f / total - c.contact_share_low) / span, 0.0), 1.0) for f in force]
        if prior is not None:
            w = [wi * min(max(float(p), 0.0), 1.0) for wi, p in zip(w, prior)]
        return np.array(w)

    def load_trust(self, specific_force_world: Array) -> float:
        """Trust factor in [0, 1] from the vertical specific force (m/s^2, world): 0 below ``contact_min_load`` g
        (a flight phase: the joint torques of swinging legs read as load), 1 from twice that."""
        lo = self.config.contact_min_load
        share = float(specific_force_world[2]) / -kalman.GRAVITY[2]
        return min(max((share - lo) / lo, 0.0), 1.0)

    def height_trust(self, foot_z: Array) -> Array:
        """Trust (2,) in [0, 1] from the feet's heights (2,) m relative to the torso in world axes: the higher foot
        loses trust over ``contact_height_band`` above the lower one (both trusted while level)."""
        lo, hi = self.config.contact_height_band
        if hi <= 0:
            return np.ones(2)
        z0, z1 = float(foot_z[0]), float(foot_z[1])  # two feet: plain floats (this runs every tick)
        low, span = min(z0, z1), max(hi - lo, 1e-9)
        return np.array([min(max((hi - (z - low)) / span, 0.0), 1.0) for z in (z0, z1)])

    def _dt(self, t: float) -> float:
        dt = 0.0 if self.last_t is None else t - self.last_t
        self.last_t = t
        return max(dt, 0.0)


class ReportEstimator(_Base):
    """The report's leg odometry behind the common API (velocity by first-order difference)."""

    def __init__(self, desc: RobotDescription | None = None, config: EstimatorConfig | None = None,
                 kinematics: LegKinematics | None = None) -> None:
        super().__init__(desc, config, kinematics)
        self.state = odometry.initial_state()

    def step(self, t: float, joints: JointSample | None, imu: ImuSample | None,
             contact_prior: Array | None = None) -> Estimate:
        """One estimate at time t (s) from the latest samples; contact_prior is ignored (the report had none)."""
        joints, imu, health = self.inputs.check(t, joints, imu)
        dt = self._dt(t)
        if joints is None or imu is None:
            self.state = odometry.OdometryState(self.state.contact_point, self.state.contact_foot, None,
                                                self.state.switches)  # no difference across a gap
            return Estimate(t, NAN3, self.last_quat, NAN3, NAN3, np.zeros(2, bool), np.zeros(2), health)
        rot = quat_to_matrix(imu.quat)
        feet = self.legs.feet(joints.q)
        self.state, out = odometry.odometry_step(self.state, feet.pos, rot, dt)
        self.last_quat = np.asarray(imu.quat, dtype=float)
        contact = np.array([out.contact_foot == 0, out.contact_foot == 1])
        return Estimate(t, out.position, self.last_quat, out.velocity, rot.T @ out.velocity, contact,
                        contact.astype(float), health)


class KalmanEstimator(_Base):
    """The Kalman filter behind the common API (see `kalman.py` for the model and the choice).

    Orientation: the first IMU quaternion initialises it, the gyro integrates it (`attitude.py`) and the filter's
    tilt estimate corrects it after every update; with ``kalman.estimate_tilt = False`` the IMU quaternion is used
    as it comes.
    """

    def __init__(self, desc: RobotDescription | None = None, config: EstimatorConfig | None = None,
                 kinematics: LegKinematics | None = None) -> None:
        super().__init__(desc, config, kinematics)
        self.state: kalman.KalmanState | None = None
        self.quat: Array | None = None

    def _orientation(self, imu: ImuSample, dt: float) -> Array:
        if self.quat is None or not self.config.kalman.estimate_tilt:
            self.quat = np.asarray(imu.quat, dtype=float) / np.linalg.norm(imu.quat)
        else:
            self.quat = integrate_gyro(self.quat, np.asarray(imu.gyro, dtype=float) - self._bias(), dt)
        return self.quat

    def _bias(self) -> Array:
        return np.zeros(3) if self.state is None else self.state.gyro_bias

    def step(self, t: float, joints: JointSample | None, imu: ImuSample | None,
             contact_prior: Array | None = None) -> Estimate:
        """One estimate at time t (s) from the latest samples and an optional gait-phase contact prior (2,)."""
        joints, imu, health = self.inputs.check(t, joints, imu)
        dt = self._dt(t)
        cfg = self.config.kalman
        if imu is not None:
            self._orientation(imu, dt)
        elif self.quat is not None and self.state is not None:
            pass  # IMU stale: hold the orientation (reported as degraded)
        rot = quat_to_matrix(self.quat) if self.quat is not None else np.eye(3)
        feet_rel = feet_vel = None
        if joints is not None:
            legs = self.legs.feet(joints.q, joints.qd, rot if self.config.rolling_feet else None)
            force = self.legs.foot_forces(legs, joints.tau) @ rot.T
            feet_rel = legs.pos @ rot.T
            self.last_trust = self.contact_trust(force[:, 2], contact_prior) * self.height_trust(feet_rel[:, 2])
            if imu is not None:
                # the accelerometer weighs the whole robot: near free fall no foot is loaded
                self.last_trust = self.last_trust * self.load_trust(rot @ np.asarray(imu.acc, dtype=float))
                omega = np.asarray(imu.gyro, dtype=float) - self._bias()
                feet_vel = -(_cross(omega, legs.pos) + legs.vel) @ rot.T
        trust = self.last_trust
        if self.state is None:
            if feet_rel is None or imu is None:
                self.quat = None
                return Estimate(t, NAN3, self.last_quat, NAN3, NAN3, np.zeros(2, bool), np.zeros(2),
                                Health("init", health.imu_age_s, health.joints_age_s,
                                       health.reasons + ("waiting for the first joint and IMU samples",)))
            self.state = kalman.initialise(feet_rel, cfg)
        force_world = None if imu is None else rot @ np.asarray(imu.acc, dtype=float)
        self.state = kalman.predict(self.state, force_world, trust if joints is not None else np.zeros(2), dt, cfg,
                                    rot)
        self.state = kalman.update(self.state, feet_rel, feet_vel, trust, cfg)
        if cfg.estimate_tilt:
            self.state, phi = kalman.reset_tilt(self.state)
            self.quat = apply_tilt(self.quat, phi)
            rot = quat_to_matrix(self.quat)
        self.last_quat = self.quat.copy()
        contact = trust > 0.5
        if health.status == "lost":
            return Estimate(t, NAN3, self.last_quat, NAN3, NAN3, contact, trust, health)
        v = self.state.velocity.copy()
        return Estimate(t, self.state.position.copy(), self.last_quat, v, rot.T @ v, contact, trust, health)
