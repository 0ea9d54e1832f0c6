"""Kalman filter fusing IMU acceleration and angular rate with leg kinematics (MIT Cheetah 3 style, error-state).

Choice. The two published references are the MIT Cheetah 3 linear filter (Bledt et al., IROS 2018: orientation
from a separate attitude filter, then a *linear* KF over base position, velocity and feet) and the contact-aided
invariant EKF (Hartley et al., IJRR 2020: orientation, velocity, position and feet on the group SE_K(3), with
log-linear error dynamics). We take the linear filter and add orientation-error and gyro-bias states:

1. SLIDER's only orientation input is the Pico's complementary filter, which tilts towards the gait's own
   accelerations (on the scripted gait: 1.5 deg mean pitch error, 3 deg roll swing, phase-locked to the steps).
   Through the 0.7 m legs a phase-locked tilt error becomes centimetres of base error *per step*: the plain
   linear filter on that quaternion drifted 8.7 % on the harness (8 walks), worse than the report's odometry.
   So the filter corrects the orientation itself, from the mismatch between accelerometer-integrated and leg
   velocity (tilt) and between the two locked feet and their kinematics (heading, in double support), and learns
   the gyro bias that would otherwise ramp the orientation away.
2. With the rotation integrated from the gyro outside the filter and its error reset into it after every update
   (an error-state filter), every Jacobian depends only on measured quantities (the rotated specific force, the
   foot vectors and velocities), never on the state: the filter stays a time-varying *linear* KF, which is what
   the InEKF's state-independent error dynamics buy on a full SE_K(3) state, at a fraction of the algebra and
   with each line testable by hand.
3. 18 states and a fixed 14-row update: about 0.2 ms a step in numpy on the shared 2-core machine.

State x = [p (3), v (3), p_right (3), p_left (3), phi (3), b (3)], world frame (m, m/s, rad) except the gyro bias
b (rad/s, body); p is the base (IMU) origin; the true orientation is exp([phi]x) R_est, R_est the gyro integral of
(omega - b). Process: p += v dt + a dt^2 / 2, v += a dt with a = R_est f + g - [R_est f]x phi (f: specific
force); feet constant with a process noise that grows as the foot's contact trust w in [0, 1] falls (a swing foot
is free); phi a random walk driven by -R_est (b - b_est); b a slow random walk. Measurements per foot:
kinematics R_est p_foot_body = p_foot - p + [R_est p_foot_body]x phi (always valid); zero foot velocity,
-R_est (omega x p_foot_body + J qdot) = v + [that]x phi (variance / w^2, rejected beyond a chi-square gate: slip);
flat floor p_foot_z = 0 (variance / w^2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
GRAVITY = np.array([0.0, 0.0, -9.81])
N_STATE = 18
_P, _V, _TILT, _BIAS = slice(0, 3), slice(3, 6), slice(12, 15), slice(15, 18)


def _foot(i: int) -> slice:
    return slice(6 + 3 * i, 9 + 3 * i)


def skew(v: Array) -> Array:
    """[v]x (3, 3): skew(v) @ u == cross(v, u)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass(frozen=True)
class KalmanConfig:
    """Noise densities and weights of the filter (SI units; densities per sqrt(s), std per sample)."""

    accel_noise: float = 0.05  # m/s^2/sqrt(s): accelerometer noise and vibration (bias goes to the tilt states)
    position_noise: float = 0.001  # m/sqrt(s): base position random walk
    tilt_noise: float = 0.01  # rad/sqrt(s): gyro noise and residual bias on roll and pitch
    foot_stance_noise: float = 0.002  # m/sqrt(s): a loaded foot creeping (micro-slip, rolling on the sole)
    foot_swing_noise: float = 2.0  # m/sqrt(s): an unloaded foot moves freely
    kinematics_noise: float = 0.005  # m: foot position from encoders
    foot_velocity_noise: float = 0.05  # m/s: zero-velocity of a loaded foot, from J qdot and the gyro
    floor_height_noise: float = 0.01  # m: a loaded foot is on the flat floor (z = 0)
    initial_tilt_std: float = 0.05  # rad: the first IMU quaternion's tilt error (the Pico starts at identity)
    initial_yaw_std: float = 1e-3  # rad: the first heading defines the world frame's x axis
    gyro_bias_std: float = 0.005  # rad/s: initial roll/pitch gyro bias uncertainty (after start-up calibration)
    gyro_bias_noise: float = 1e-4  # rad/s/sqrt(s): bias random walk
    flat_floor: bool = True  # use the floor-height measurement
    estimate_tilt: bool = True  # False: trust the orientation input as it comes (phi stays 0)
    min_trust: float = 1e-3  # trust floor: an untrusted measurement's variance is divided by this
    trust_power: float = 2.0  # contact measurements' variance is divided by trust ** trust_power
    velocity_gate: float = 16.27  # chi-square (3 dof, 99.9 %) above which a foot's zero-velocity is rejected (slip)
    degraded_accel_noise: float = 3.0  # m/s^2/sqrt(s) used while the IMU is stale (constant-velocity model)

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if isinstance(value, float) and not value > 0:
                raise ValueError(f"KalmanConfig.{name} must be > 0, got {value}")


@dataclass(frozen=True)
class KalmanState:
    """Mean x (18,) and covariance P (18, 18) of the filter."""

    x: Array
    cov: Array

    @property
    def position(self) -> Array:
        """Base position (3,) m, world."""
        return self.x[_P]

    @property
    def velocity(self) -> Array:
        """Base velocity (3,) m/s, world."""
        return self.x[_V]

    @property
    def feet(self) -> Array:
        """Feet (2, 3) m, world (right, left)."""
        return self.x[6:12].reshape(2, 3)

    @property
    def tilt(self) -> Array:
        """Orientation error (3,) rad, world frame, still to be applied to the orientation."""
        return self.x[_TILT]

    @property
    def gyro_bias(self) -> Array:
        """Gyro bias (3,) rad/s, body frame."""
        return self.x[_BIAS]


def initialise(feet_world_rel: Array, cfg: KalmanConfig, position_std: float = 0.01) -> KalmanState:
    """Filter standing on the flat floor: base above the origin, feet (2, 3) = R_est p_foot_body placed at z = 0.

    The feet inherit the tilt's uncertainty (p_foot = p + y - [y]x phi), so correcting the tilt later moves the
    feet with it instead of dragging the base.
    """
    y = np.asarray(feet_world_rel, dtype=float)
    base = np.array([0.0, 0.0, -y[:, 2].mean()])
    x = np.concatenate([base, np.zeros(3), (y + base).ravel(), np.zeros(6)])
    off = 0.0 if cfg.estimate_tilt else 1.0
    tilt_var = np.array([cfg.initial_tilt_std**2, cfg.initial_tilt_std**2, cfg.initial_yaw_std**2]) * (1 - off) + 1e-12
    bias_var = np.full(3, cfg.gyro_bias_std**2) * (1 - off) + 1e-12
    # independent sources: base position, velocity, each foot's kinematics, tilt, bias
    g = np.zeros((N_STATE, N_STATE))
    src = np.concatenate([np.full(3, position_std**2), np.full(3, 0.01**2), np.full(6, cfg.kinematics_noise**2),
                          tilt_var, bias_var])
    g[_P, _P] = np.eye(3)
    g[_V, _V] = np.eye(3)
    for i in range(2):
        g[_foot(i), _P] = np.eye(3)
        g[_foot(i), _foot(i)] = np.eye(3)
        g[_foot(i), _TILT] = -skew(y[i])
    g[_TILT, _TILT] = np.eye(3)
    g[_BIAS, _BIAS] = np.eye(3)
    return KalmanState(x=x, cov=(g * src) @ g.T)


_EYE = np.eye(N_STATE)


def predict(state: KalmanState, force_world: Array | None, trust: Array, dt: float, cfg: KalmanConfig,
            rotation: Array | None = None) -> KalmanState:
    """Propagate dt (s) with the rotated specific force R_est f (3,) m/s^2 (None: IMU stale, constant velocity).

    rotation: R_est (3, 3), base to world, which turns a body gyro-bias error into a tilt rate (None: identity).
    """
    if dt <= 0:
        return state
    x = state.x.copy()
    jac = _EYE.copy()
    jac[0, 3] = jac[1, 4] = jac[2, 5] = dt
    if cfg.estimate_tilt:  # the gyro is integrated with the bias estimate: tilt error grows as -R (b - b_hat)
        rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        jac[_TILT, _BIAS] = -rot * dt
    if force_world is None:
        a, acc_noise = np.zeros(3), cfg.degraded_accel_noise
    else:
        fw = np.asarray(force_world, dtype=float)
        a, acc_noise = fw + GRAVITY, cfg.accel_noise
        if cfg.estimate_tilt:
            da = -skew(fw)  # d a / d phi
            jac[_V, _TILT] = da * dt
            jac[_P, _TILT] = 0.5 * da * dt * dt
    x[_P] += x[_V] * dt + 0.5 * a * dt * dt + jac[_P, _TILT] @ x[_TILT]
    x[_V] += a * dt + jac[_V, _TILT] @ x[_TILT]
    cov = jac @ state.cov @ jac.T
    q = np.empty(N_STATE)
    q[_P] = cfg.position_noise**2 * dt
    q[_V] = acc_noise**2 * dt
    q[_TILT] = cfg.tilt_noise**2 * dt if cfg.estimate_tilt else 0.0
    q[_BIAS] = cfg.gyro_bias_noise**2 * dt if cfg.estimate_tilt else 0.0
    for i in range(2):
        w = min(max(float(trust[i]), 0.0), 1.0)
        q[6 + 3 * i:9 + 3 * i] = (cfg.foot_stance_noise**2 + (1.0 - w) * cfg.foot_swing_noise**2) * dt
    cov.flat[::N_STATE + 1] += q
    return KalmanState(x=x, cov=cov)


def _measurement_template() -> Array:
    """H (14, 18) with the constant blocks: per foot 3 kinematics rows, 3 velocity rows, 1 floor row."""
    h = np.zeros((14, N_STATE))  # rows: 14 measurements; columns: the state
    for i in range(2):
        r = 7 * i
        h[r:r + 3, _P] = -np.eye(3)
        h[r:r + 3, _foot(i)] = np.eye(3)
        h[r + 3:r + 6, _V] = np.eye(3)
        h[r + 6, _foot(i).start + 2] = 1.0
    return h


_H = _measurement_template()
_KEEP_ALL = np.ones(14, bool)


def _put_skew(h: Array, row: int, v: Array) -> None:
    """Write [v]x into h's rows row..row+2, tilt columns (no temporary arrays: this runs four times a tick)."""
    c = _TILT.start
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    h[row, c + 1], h[row, c + 2] = -vz, vy
    h[row + 1, c], h[row + 1, c + 2] = vz, -vx
    h[row + 2, c], h[row + 2, c + 1] = -vy, vx


def update(state: KalmanState, feet_world_rel: Array | None, feet_vel_world: Array | None, trust: Array,
           cfg: KalmanConfig) -> KalmanState:
    """Correct with feet (2, 3) = R_est p_foot_body and foot-velocity estimates of v (2, 3); None skips the legs."""
    if feet_world_rel is None:
        return state
    y = np.asarray(feet_world_rel, dtype=float)
    w = [max(min(max(float(v), 0.0), 1.0) ** cfg.trust_power, cfg.min_trust) for v in trust]
    h = _H.copy()
    z = np.zeros(14)
    var = np.empty(14)
    for i in range(2):
        r = 7 * i
        z[r:r + 3] = y[i]
        var[r:r + 3] = cfg.kinematics_noise**2
        var[r + 3:r + 6] = cfg.foot_velocity_noise**2 / w[i]
        var[r + 6] = cfg.floor_height_noise**2 / w[i]
        if cfg.estimate_tilt:
            _put_skew(h, r, y[i])
        if feet_vel_world is not None:
            zv = np.asarray(feet_vel_world[i], dtype=float)
            z[r + 3:r + 6] = zv
            if cfg.estimate_tilt:
                _put_skew(h, r + 3, zv)
    keep = _KEEP_ALL.copy()
    if feet_vel_world is None:
        keep[[3, 4, 5, 10, 11, 12]] = False
    if not cfg.flat_floor:
        keep[[6, 13]] = False
    innovation = z - h @ state.x
    ph = state.cov @ h.T
    s = h @ ph
    s.flat[::15] += var
    if feet_vel_world is not None:
        d = s.diagonal()
        for r in (3, 10):  # a loaded foot whose velocity disagrees beyond the gate is slipping: drop it
            # chi-square on the block's variances (its off-diagonal terms are small: one velocity, three axes)
            if float(np.sum(innovation[r:r + 3] ** 2 / d[r:r + 3])) > cfg.velocity_gate:
                keep[r:r + 3] = False
    if not keep.all():
        rows = np.flatnonzero(keep)
        innovation, ph, s = innovation[rows], ph[:, rows], s[np.ix_(rows, rows)]
    gain = np.linalg.solve(s, ph.T).T
    x = state.x + gain @ innovation
    cov = state.cov - gain @ ph.T
    cov = 0.5 * (cov + cov.T)
    return KalmanState(x=x, cov=cov)


def reset_tilt(state: KalmanState) -> tuple[KalmanState, Array]:
    """Hand the orientation error phi (3,) rad (world) to the orientation and zero it in the state."""
    phi = state.x[_TILT].copy()
    x = state.x.copy()
    x[_TILT] = 0.0
    return KalmanState(x=x, cov=state.cov), phi
