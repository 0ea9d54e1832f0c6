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
from slider_stack.estimation.attitude import integrate, tilted
from slider_stack.estimation.legs import N_JOINTS, LegKinematics, forces
from slider_stack.kinematics.quaternion import quat_to_rows
from slider_stack.robot.description import RobotDescription, default

Array = npt.NDArray[np.float64]
NAN3 = np.full(3, np.nan)
_F64 = np.dtype(np.float64)
_NO_TRUST = (0.0, 0.0)


def _as_array(v: npt.ArrayLike) -> Array:
    return v if isinstance(v, np.ndarray) else np.asarray(v)


def _vector3(v: npt.ArrayLike) -> bool:
    a = _as_array(v)
    return a.shape == (3,) and _finite(a)


def _finite(v: Array) -> bool:
    """No NaN or inf (either makes the sum non-finite; plain floats: a numpy reduction costs more here)."""
    try:
        return math.isfinite(sum(v.tolist()))
    except TypeError:  # not numbers
        return False


def _all_vectors(n: int, *vs: object) -> bool:
    """Every v a float64 numpy vector (n,) (the fast path's precondition)."""
    shape = (n,)
    for v in vs:
        if not (isinstance(v, np.ndarray) and v.shape == shape and v.dtype == _F64):
            return False
    return True


def _finite_sum(*parts: Array | float) -> bool:
    """No NaN or inf in any of the float64 vectors or the number (their sum is finite; a finite overflow only
    sends the caller to its field-by-field check)."""
    total = 0.0
    for p in parts:
        total += sum(p.tolist()) if isinstance(p, np.ndarray) else p
    return math.isfinite(total)


@dataclass(frozen=True)
class JointSample:
    """Joint states at time t (s): positions q (10,) rad|m, velocities qd (10,), torques tau (10,) Nm|N."""

    t: float
    q: Array
    qd: Array
    tau: Array

    def problem(self) -> str | None:
        """Why this sample cannot be used (shape or NaN), or None."""
        q, qd, tau = self.q, self.qd, self.tau
        if _all_vectors(N_JOINTS, q, qd, tau) and _finite_sum(q, qd, tau, self.t):
            return None  # the usual case in one pass; otherwise find the field below
        for name in ("q", "qd", "tau"):
            v = _as_array(getattr(self, name))
            if v.shape != (N_JOINTS,):
                return f"joint {name} has shape {v.shape}, expected ({N_JOINTS},) in the description's order"
            if not _finite(v):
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
        quat, gyro, acc = self.quat, self.gyro, self.acc
        if (_all_vectors(4, quat) and _all_vectors(3, gyro, acc) and _finite_sum(quat, gyro, acc, self.t)):
            w, x, y, z = quat.tolist()
            if w * w + x * x + y * y + z * z >= 0.25:
                return None  # the usual case in one pass; otherwise find the field below
        for name, n in (("quat", 4), ("gyro", 3), ("acc", 3)):
            v = _as_array(getattr(self, name))
            if v.shape != (n,):
                return f"imu {name} has shape {v.shape}, expected ({n},)"
            if not _finite(v):
                return f"imu {name} is not finite"
        if sum(c * c for c in _as_array(self.quat).tolist()) < 0.25:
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
    contact (2,) bool and contact trust (2,) in [0, 1] (right, left), health.

    The height contract: position x, y are horizontal odometry in the world frame; position z is the base's
    height above the ground under the stance feet (the loaded feet's level, held through a flight phase), not
    world z. On flat ground the two agree; on a slope or stairs it is what the policy observes in training (the
    torso's height above the ground beneath it) up to the slope between the feet and the torso."""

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
    contact_height_band: tuple[float, float] = (0.005, 0.015)
    # the foot point as the pivot of a rolling foot (legs.feet with the attitude): off, it moves during the
    # flat phase of heel-to-toe roll and leaks into position (harness walk drift 1.1 % -> 13 %)
    rolling_feet: bool = False
    # still (every joint slower than still_joint_speed rad/s|m/s, the gyro under still_gyro rad/s, standing or hung
    # in the harness: the feet need not be loaded): the gyro reads its bias and the filter learns it (0: never)
    still_joint_speed: float = 0.25
    still_gyro: float = 0.05
    # ... held for still_window_s, the gyro steady over it (each axis's std under still_gyro_std rad/s) and the
    # accelerometer's direction in the base frame turning slower than still_tilt_rate rad/s; the update reads the
    # window's mean. On the harness or in a slow stand-up the joints are still by the gates above while the torso
    # turns at a few hundredths of a rad/s, which a single-sample update learns as bias (docs/estimation.md)
    still_window_s: float = 0.5
    still_gyro_std: float = 0.01
    still_tilt_rate: float = 0.01
    kalman: kalman.KalmanConfig = field(default_factory=kalman.KalmanConfig)

    def __post_init__(self) -> None:
        if not 0 < self.max_joint_age_s < self.lost_after_s or not 0 < self.max_imu_age_s < self.lost_after_s:
            raise ValueError("EstimatorConfig: need 0 < max_joint_age_s, max_imu_age_s < lost_after_s")
        if not 0 <= self.contact_share_low < self.contact_share_high <= 1:
            raise ValueError("EstimatorConfig: need 0 <= contact_share_low < contact_share_high <= 1")
        if min(self.still_joint_speed, self.still_gyro, self.still_window_s) < 0 \
                or not (self.still_gyro_std > 0 and self.still_tilt_rate > 0):
            raise ValueError("EstimatorConfig: still_joint_speed, still_gyro, still_window_s must be >= 0 and "
                             "still_gyro_std, still_tilt_rate > 0")


def _rotate(r: list[list[float]], v: list[float]) -> list[float]:
    """r v for rows r (3 x 3) and v (3,), plain floats."""
    return [r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2], r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
            r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2]]


class _Inputs:
    """Freshness bookkeeping shared by both estimators."""

    def __init__(self, cfg: EstimatorConfig) -> None:
        self.cfg = cfg
        self.last_joints_t = -math.inf
        self.last_imu_t = -math.inf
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
        j_age = t - joints.t if joints is not None and math.isfinite(joints.t) else math.inf
        i_age = t - imu.t if imu is not None and math.isfinite(imu.t) else math.inf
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


class _GravityTurn:
    """How far (rad) the accelerometer's direction in the base frame has turned lately: the angle between a fast
    and a slow running mean of it. A base turning at w rad/s shows about w * LAG_S; a still one only noise (a
    0.05 m/s^2 accelerometer: ~1e-3 rad). NaN (never still) for the first SLOW_S."""

    FAST_S, SLOW_S = 0.05, 0.5
    LAG_S = SLOW_S - FAST_S

    def __init__(self) -> None:
        self.fast: list[float] | None = None
        self.slow: list[float] | None = None
        self.age = 0.0

    def step(self, acc: list[float] | None, dt: float) -> float:
        """Fold in this step's specific force (3,) m/s^2 (None: no IMU, forget); the turn angle, rad."""
        if acc is None or not all(math.isfinite(v) for v in acc):
            self.fast = self.slow = None
            self.age = 0.0
            return math.nan
        n = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2])
        if n < 1e-6:
            return math.nan
        u = [acc[0] / n, acc[1] / n, acc[2] / n]
        if self.fast is None or self.slow is None:
            self.fast, self.slow, self.age = u, list(u), 0.0
            return math.nan
        kf, ks = min(dt / self.FAST_S, 1.0), min(dt / self.SLOW_S, 1.0)
        self.fast = [f + (v - f) * kf for f, v in zip(self.fast, u)]
        self.slow = [s + (v - s) * ks for s, v in zip(self.slow, u)]
        self.age += dt
        if self.age < self.SLOW_S:  # both means start at the first sample: a turn shows from the start, growing
            return math.nan
        a, b = self.fast, self.slow
        cross = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
        return math.atan2(math.sqrt(cross[0] ** 2 + cross[1] ** 2 + cross[2] ** 2), dot)


class _RestWindow:
    """The gyro over an unbroken run of still steps: its mean (3,) once the run is ``window_s`` long and every
    axis's std is under ``max_std``, else None. A real rotation that slips through the per-step gates varies over
    half a second; a bias does not."""

    def __init__(self, window_s: float, max_std: float) -> None:
        self.window_s, self.max_std = window_s, max_std
        self.reset()

    def reset(self) -> None:
        self.n, self.span = 0, 0.0
        self.mean = [0.0, 0.0, 0.0]
        self.m2 = [0.0, 0.0, 0.0]

    def step(self, still: bool, gyro: list[float] | None, dt: float) -> list[float] | None:
        if not still or gyro is None:
            self.reset()
            return None
        self.n += 1
        if self.n > 1:
            self.span += dt
        for i in range(3):  # Welford's running mean and sum of squares
            d = gyro[i] - self.mean[i]
            self.mean[i] += d / self.n
            self.m2[i] += d * (gyro[i] - self.mean[i])
        if self.span < self.window_s or self.n < 2:
            return None
        if max(self.m2) / (self.n - 1) > self.max_std * self.max_std:
            return None
        return list(self.mean)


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
        self._imu_buffer: list[ImuSample] = []

    def imu(self, sample: ImuSample) -> None:
        """Offer an IMU sample as it arrives (optional): the next ``step`` integrates the mean gyro and specific
        force of the samples offered since the last step instead of holding its latest sample over the whole
        tick (one 208 Hz sample held for 10 ms aliases the touchdowns' accelerations into the velocity)."""
        self._imu_buffer.append(sample)

    def _take_imu(self, checked: ImuSample | None) -> tuple[list[float], list[float]] | None:
        """Mean gyro and acc (plain floats) of the usable samples offered since the last step, or None (checked:
        the step's own sample, already found usable)."""
        buf, self._imu_buffer = self._imu_buffer, []  # one swap: a producer thread may append meanwhile
        good = [s for s in buf if s is checked or (_vector3(s.gyro) and _vector3(s.acc) and math.isfinite(s.t))]
        if not good:
            return None
        if len(good) == 1:
            return _as_array(good[0].gyro).tolist(), _as_array(good[0].acc).tolist()
        g0 = g1 = g2 = a0 = a1 = a2 = 0.0
        for s in good:
            x, y, z = _as_array(s.gyro).tolist()
            g0, g1, g2 = g0 + x, g1 + y, g2 + z
            x, y, z = _as_array(s.acc).tolist()
            a0, a1, a2 = a0 + x, a1 + y, a2 + z
        n = float(len(good))
        return [g0 / n, g1 / n, g2 / n], [a0 / n, a1 / n, a2 / n]

    def contact_trust(self, foot_force_world: Array, prior: Array | None) -> Array:
        """Trust (2,) in [0, 1] from the vertical foot forces (2,) N, times the gait-phase prior if one is given.

        A foot's share of the two feet's load, not its absolute force: the joint torques see only the weight
        above the slides (the leg rods and feet hang below), and a standing robot splits it between both feet.
        """
        return np.array(self._contact_trust(foot_force_world, prior))

    def _contact_trust(self, foot_force_world: Array, prior: Array | None) -> list[float]:
        c = self.config
        force = [max(float(f), 0.0) for f in foot_force_world]
        total = force[0] + force[1]
        if total < c.contact_min_load * self.weight:
            return [0.0, 0.0]
        span = c.contact_share_high - c.contact_share_low
        w = [min(max((f / total - c.contact_share_low) / span, 0.0), 1.0) for f in force]
        if prior is not None:
            w = [wi * min(max(float(p), 0.0), 1.0) for wi, p in zip(w, prior)]
        return w

    def load_trust(self, specific_force_world: Array) -> float:
        """Trust factor in [0, 1] from the vertical specific force (m/s^2, world): 0 below ``contact_min_load`` g
        (a flight phase: the joint torques of swinging legs read as load), 1 from twice that."""
        lo = self.config.contact_min_load
        share = float(specific_force_world[2]) / -kalman.GRAVITY[2]
        return min(max((share - lo) / lo, 0.0), 1.0)

    def height_trust(self, foot_z: Array) -> Array:
        """Trust (2,) in [0, 1] from the feet's heights (2,) m relative to the torso in world axes: the higher foot
        loses trust over ``contact_height_band`` above the lower one (both trusted while level)."""
        return np.array(self._height_trust(float(foot_z[0]), float(foot_z[1])))

    def _height_trust(self, z0: float, z1: float) -> list[float]:
        lo, hi = self.config.contact_height_band
        if hi <= 0:
            return [1.0, 1.0]
        low, span = min(z0, z1), max(hi - lo, 1e-9)
        return [min(max((hi - (z - low)) / span, 0.0), 1.0) for z in (z0, z1)]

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
        self._imu_buffer = []  # the report's odometry reads no accelerometer
        joints, imu, health = self.inputs.check(t, joints, imu)
        dt = self._dt(t)
        if joints is None or imu is None:
            self.state = odometry.OdometryState(self.state.contact_point, self.state.contact_foot, None,
                                                self.state.switches)  # no difference across a gap
            return Estimate(t, NAN3, self.last_quat, NAN3, NAN3, np.zeros(2, bool), np.zeros(2), health)
        rot = np.array(quat_to_rows(imu.quat))  # the IMU's quaternion, normalised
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
        self._q: list[float] | None = None  # the orientation, plain floats (see quat)
        self.ground = 0.0  # world z of the ground under the feet (see _ground_level)
        self._gravity = _GravityTurn()
        self._rest = _RestWindow(self.config.still_window_s, self.config.still_gyro_std)
        self.rest_updates = 0  # zero-rate updates so far: the gyro bias is learned only from these and the tilt

    @property
    def gyro_bias(self) -> Array | None:
        """The gyro bias estimate (3,) rad/s, body frame (None before the first step)."""
        return None if self.state is None else self.state.x[15:18].copy()

    @property
    def quat(self) -> Array | None:
        """The orientation (4,) w x y z, base to world (None before the first IMU sample)."""
        return None if self._q is None else np.array(self._q)

    @quat.setter
    def quat(self, value: npt.ArrayLike | None) -> None:
        self._q = None if value is None else np.asarray(value, dtype=float).tolist()

    def _orientation(self, imu: ImuSample, dt: float, rate: list[float]) -> None:
        if self._q is None or not self.config.kalman.estimate_tilt:
            self._q = (np.asarray(imu.quat, dtype=float) / np.linalg.norm(imu.quat)).tolist()
        else:
            self._q = integrate(self._q, rate, dt)

    def step(self, t: float, joints: JointSample | None, imu: ImuSample | None,
             contact_prior: Array | None = None) -> Estimate:
        """One estimate at time t (s) from the latest samples and an optional gait-phase contact prior (2,).

        The per-foot three-vector algebra, the orientation and the filter's inputs are plain floats (``_rotate``,
        `attitude.integrate`): at this size numpy's per-call overhead, not arithmetic, is the cost of a step.
        """
        joints, imu, health = self.inputs.check(t, joints, imu)
        dt = self._dt(t)
        cfg = self.config.kalman
        window = self._take_imu(imu)  # the mean of the samples offered through imu() since the last step
        bias = None if self.state is None else self.state.x[15:18].tolist()  # the state before this step's
        # the tick's gyro: the offered lines' mean, else the step's own sample
        gyro = None if imu is None else (_as_array(imu.gyro).tolist() if window is None else window[0])
        if imu is not None:
            self._orientation(imu, dt, self._less(bias, gyro))
        # IMU stale: the orientation is held (reported as degraded)
        rows = quat_to_rows(self._q) if self._q is not None else [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        rel = fv = None
        acc = None if imu is None else (_as_array(imu.acc).tolist() if window is None else window[1])
        force_world = None if acc is None else _rotate(rows, acc)
        if joints is not None:
            q, qd, tau = (_as_array(v) for v in (joints.q, joints.qd, joints.tau))
            if self.config.rolling_feet:
                legs = self.legs.feet(q, qd, np.array(rows))
                pos_a, vel_a, jac = legs.pos, legs.vel, legs.jac
            else:
                pos_a, vel_a, jac = self.legs.soles(q, qd)
            up = rows[2]
            fz = [up[0] * f[0] + up[1] * f[1] + up[2] * f[2] for f in forces(jac, tau)]  # world z of the forces
            pos = pos_a.tolist()
            rel = [_rotate(rows, p) for p in pos]
            w = self._contact_trust(fz, contact_prior)
            h = self._height_trust(rel[0][2], rel[1][2])
            w = [w[0] * h[0], w[1] * h[1]]
            if imu is not None:
                # the accelerometer weighs the whole robot: near free fall no foot is loaded
                load = self.load_trust(force_world)
                w = [w[0] * load, w[1] * load]
                ox, oy, oz = self._less(bias, _as_array(imu.gyro).tolist())  # the latest rate: the joints' instant
                fv = []
                for (px, py, pz), (ux, uy, uz) in zip(pos, vel_a.tolist()):  # -R (omega x p + J qdot)
                    c = [oy * pz - oz * py + ux, oz * px - ox * pz + uy, ox * py - oy * px + uz]
                    r0, r1, r2 = _rotate(rows, c)
                    fv.append([-r0, -r1, -r2])
            self.last_trust = np.array(w)
        trust = self.last_trust
        if self.state is None:
            if rel is None or imu is None:
                self._q = None
                return Estimate(t, NAN3, self.last_quat, NAN3, NAN3, np.zeros(2, bool), np.zeros(2),
                                Health("init", health.imu_age_s, health.joints_age_s,
                                       health.reasons + ("waiting for the first joint and IMU samples",)))
            self.state = kalman.initialise(np.array(rel), cfg)
        state = kalman.predict(self.state, force_world, trust if joints is not None else _NO_TRUST, dt, cfg, rows)
        state = kalman.update(state, rel, fv, trust, cfg)
        turn = self._gravity.step(acc, dt)
        rest = self._rest.step(fv is not None and self._still(joints, gyro)
                               and turn <= self.config.still_tilt_rate * _GravityTurn.LAG_S, gyro, dt)
        if rest is not None:
            state = kalman.update_zero_rate(state, rest, cfg)
            self.rest_updates += 1
        x = state.x.tolist()
        if cfg.estimate_tilt:  # kalman.reset_tilt on the floats already taken out
            phi, x[12:15] = x[12:15], (0.0, 0.0, 0.0)
            state = kalman.KalmanState(x=np.array(x), cov=state.cov, gated=state.gated)
            self._q = tilted(self._q, phi)
            rows = quat_to_rows(self._q)
        self.state = state
        self.last_quat = np.array(self._q)
        contact = trust > 0.5
        if health.status == "lost":
            return Estimate(t, NAN3, self.last_quat, NAN3, NAN3, contact, trust, health)
        v0, v1, v2 = x[3:6]
        r0, r1, r2 = rows
        out = np.array([x[0], x[1], x[2] - self._ground_level(x, trust), v0, v1, v2,  # and R^T v:
                        r0[0] * v0 + r1[0] * v1 + r2[0] * v2, r0[1] * v0 + r1[1] * v1 + r2[1] * v2,
                        r0[2] * v0 + r1[2] * v1 + r2[2] * v2], dtype=float)
        return Estimate(t, out[0:3], self.last_quat, out[3:6], out[6:9], contact, trust, health)

    @staticmethod
    def _less(bias: list[float] | None, gyro: list[float]) -> list[float]:
        """The gyro (3,) less the bias estimate (None: none yet), rad/s, plain floats."""
        if bias is None:
            return [float(c) for c in gyro]
        return [gyro[0] - bias[0], gyro[1] - bias[1], gyro[2] - bias[2]]

    def _still(self, joints: JointSample, gyro: list[float]) -> bool:
        c = self.config
        if c.still_joint_speed <= 0 or not c.kalman.estimate_tilt:  # the bias states
            return False
        if max(abs(v) for v in gyro) > c.still_gyro:
            return False
        return max(abs(v) for v in _as_array(joints.qd).tolist()) < c.still_joint_speed

    def _ground_level(self, x: list[float], trust: Array) -> float:
        """World z of the ground under the feet: the feet states' z weighted by their contact trust, held while no
        foot is trusted (the height contract: the estimate's z is the base's height above it)."""
        w0, w1 = trust.tolist()
        if w0 + w1 > 0.1:
            self.ground = (w0 * x[8] + w1 * x[11]) / (w0 + w1)
        return self.ground
