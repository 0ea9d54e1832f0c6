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
3. 18 states and a fixed 14-row update: numpy calls on small matrices, whose per-call overhead (not the
   flops) is the cost, so the mean and the measurement rows are scalar arithmetic and the rest a few dense products.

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
try:  # LAPACK's Cholesky solve straight from SciPy where it is installed (the sim and sysid extras)
    from scipy.linalg.lapack import dposv as _dposv
except ModuleNotFoundError:  # the robot's base install has no SciPy: numpy's LU solve, equal to round-off
    _dposv = None

Array = npt.NDArray[np.float64]
GRAVITY = np.array([0.0, 0.0, -9.81])
_G = tuple(float(g) for g in GRAVITY)  # plain floats: numpy scalars make scalar arithmetic slow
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

    accel_noise: float = 0.14  # m/s^2/sqrt(s): accelerometer noise and vibration (bias goes to the tilt states)
    position_noise: float = 0.001  # m/sqrt(s): base position random walk
    tilt_noise: float = 0.01  # rad/sqrt(s): gyro noise and residual bias on roll and pitch
    foot_stance_noise: float = 0.002  # m/sqrt(s): a loaded foot creeping (micro-slip, rolling on the sole)
    foot_swing_noise: float = 2.0  # m/sqrt(s): an unloaded foot moves freely
    kinematics_noise: float = 0.005  # m: foot position from encoders
    # m/s: zero-velocity of a loaded foot, from J qdot and the gyro, horizontal: the policy's loaded soles creep
    # and roll along the ground, the vertical less so (foot_velocity_noise_z; None: the same)
    foot_velocity_noise: float = 0.12
    foot_velocity_noise_z: float | None = 0.05
    floor_height_noise: float = 0.01  # m: a loaded foot is on the flat floor (z = 0)
    initial_tilt_std: float = 0.05  # rad: the first IMU quaternion's tilt error (the Pico starts at identity)
    initial_yaw_std: float = 1e-3  # rad: the first heading defines the world frame's x axis
    # rad/s: initial gyro bias uncertainty, each axis (after start-up calibration; an uncalibrated LSM6DSOX reads
    # up to 1 deg/s, which the zero-rate update learns while the robot stands: on the library 0.005 and 0.02 give
    # the same, while 0.02 lets the bias absorb tilt errors on the harness's scripted gait)
    gyro_bias_std: float = 0.005
    gyro_bias_noise: float = 1e-4  # rad/s/sqrt(s): bias random walk
    flat_floor: bool = True  # use the floor-height measurement
    estimate_tilt: bool = True  # False: trust the orientation input as it comes (phi stays 0)
    min_trust: float = 1e-3  # trust floor: an untrusted measurement's variance is divided by this
    trust_power: float = 2.0  # contact measurements' variance is divided by trust ** trust_power
    velocity_gate: float = 16.27  # chi-square (3 dof, 99.9 %) above which a foot's zero-velocity is rejected (slip)
    degraded_accel_noise: float = 3.0  # m/s^2/sqrt(s) used while the IMU is stale (constant-velocity model)
    zero_rate_noise: float = 0.005  # rad/s: a still robot's gyro reads its bias (zero-rate update), per sample

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if isinstance(value, float) and not value > 0:
                raise ValueError(f"KalmanConfig.{name} must be > 0, got {value}")


@dataclass(frozen=True)
class KalmanState:
    """Mean x (18,) and covariance P (18, 18) of the filter; which feet's zero-velocity the last update gated out
    (slip, right and left)."""

    x: Array
    cov: Array
    gated: tuple[bool, bool] = (False, False)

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
# flat indices into F (18 x 18) of the entries predict writes, in the order of its value list: position rows'
# velocity columns (dt), then the tilt rows' bias columns (-dt R), then the position and velocity rows' tilt
# columns (the specific force's coupling); one fancy assignment sets them (a list per block costs a call each)
_F_PV = [r * N_STATE + 3 + r for r in range(3)]
_F_TB = [(12 + r) * N_STATE + 15 + c for r in range(3) for c in range(3)]
_F_AT = [r * N_STATE + 12 + c for r in range(6) for c in range(3)]
_F_INDEX = {n: np.array(idx) for n, idx in ((3, _F_PV), (12, _F_PV + _F_TB), (30, _F_PV + _F_TB + _F_AT))}


def _float_rows(a) -> list[list[float]]:
    """A (n, m) array or nested sequence as rows of plain floats (a list of lists passes as it is)."""
    if isinstance(a, list) and isinstance(a[0], list):
        return a
    return a.tolist() if isinstance(a, np.ndarray) and a.dtype == np.float64 else np.asarray(a, float).tolist()


def _pair(v) -> tuple[float, float]:
    a, b = v.tolist() if isinstance(v, np.ndarray) else v
    return float(a), float(b)


def predict(state: KalmanState, force_world: Array | None, trust: Array, dt: float, cfg: KalmanConfig,
            rotation: Array | None = None) -> KalmanState:
    """Propagate dt (s) with the rotated specific force R_est f (3,) m/s^2 (None: IMU stale, constant velocity).

    rotation: R_est (3, 3), base to world (an array or three rows), which turns a body gyro-bias error into a tilt
    rate (None: identity). The mean is scalar arithmetic and the covariance one dense F P F^T, F's non-constant
    entries set in one assignment: numpy's per-call overhead, not the flops, is what a step of this size costs.
    """
    if dt <= 0:
        return state
    tilt = cfg.estimate_tilt
    vals = [dt, dt, dt]
    if tilt:  # the gyro is integrated with the bias estimate: tilt error grows as -R (b - b_hat)
        if rotation is None:
            vals += (-dt, 0.0, 0.0, 0.0, -dt, 0.0, 0.0, 0.0, -dt)
        else:
            r0, r1, r2 = _float_rows(rotation)
            vals += (-dt * r0[0], -dt * r0[1], -dt * r0[2], -dt * r1[0], -dt * r1[1], -dt * r1[2],
                     -dt * r2[0], -dt * r2[1], -dt * r2[2])
    x = state.x.tolist()
    px, py, pz, vx, vy, vz = x[0:6]
    dpx = dpy = dpz = dvx = dvy = dvz = 0.0
    if force_world is None:
        ax = ay = az = 0.0
        acc_noise = cfg.degraded_accel_noise
    else:
        fx, fy, fz = force_world.tolist() if isinstance(force_world, np.ndarray) else map(float, force_world)
        ax, ay, az = fx + _G[0], fy + _G[1], fz + _G[2]
        acc_noise = cfg.accel_noise
        if tilt:
            # d a / d phi = -[f]x, times dt^2 / 2 (position rows) and dt (velocity rows)
            h = 0.5 * dt * dt
            vals += (0.0, fz * h, -fy * h, -fz * h, 0.0, fx * h, fy * h, -fx * h, 0.0,
                     0.0, fz * dt, -fy * dt, -fz * dt, 0.0, fx * dt, fy * dt, -fx * dt, 0.0)
            t0, t1, t2 = x[12:15]
            dpx, dpy, dpz = (fz * t1 - fy * t2) * h, (fx * t2 - fz * t0) * h, (fy * t0 - fx * t1) * h
            dvx, dvy, dvz = (fz * t1 - fy * t2) * dt, (fx * t2 - fz * t0) * dt, (fy * t0 - fx * t1) * dt
    jac = _EYE.copy()
    jac.ravel()[_F_INDEX[len(vals)]] = vals
    hh = 0.5 * dt * dt
    x[0] = px + (vx * dt + ax * hh + dpx)
    x[1] = py + (vy * dt + ay * hh + dpy)
    x[2] = pz + (vz * dt + az * hh + dpz)
    x[3] = vx + (ax * dt + dvx)
    x[4] = vy + (ay * dt + dvy)
    x[5] = vz + (az * dt + dvz)
    cov = np.dot(np.dot(jac, state.cov), jac.T)  # np.dot: the same BLAS call as @ with less dispatch
    qp, qv = cfg.position_noise**2 * dt, acc_noise**2 * dt
    qt = cfg.tilt_noise**2 * dt if tilt else 0.0
    qb = cfg.gyro_bias_noise**2 * dt if tilt else 0.0
    stance, swing = cfg.foot_stance_noise**2, cfg.foot_swing_noise**2
    u0, u1 = _pair(trust)
    w0, w1 = min(max(u0, 0.0), 1.0), min(max(u1, 0.0), 1.0)
    q0 = (stance + (1.0 - w0) * swing) * dt
    q1 = (stance + (1.0 - w1) * swing) * dt
    cov.ravel()[::N_STATE + 1] += (qp, qp, qp, qv, qv, qv, q0, q0, q0, q1, q1, q1, qt, qt, qt, qb, qb, qb)
    return KalmanState(x=np.array(x), cov=cov, gated=state.gated)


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
_NO_VELOCITY = ((3, 6), (10, 13))  # row blocks [a, b) of H
_NO_FLOOR = ((6, 7), (13, 14))


def _skew_index(row: int) -> list[int]:
    """Flat indices into H (14 x 18) of [v]x's six non-zero entries in rows row..row+2, the tilt columns, in the
    order -vz, vy, vz, -vx, -vy, vx."""
    return [(row + r) * N_STATE + 12 + c for r, c in ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))]


_H_KIN = _skew_index(0) + _skew_index(7)
_H_INDEX = {12: np.array(_H_KIN), 24: np.array(_H_KIN + _skew_index(3) + _skew_index(10))}


def _solve_spd(s: Array, b: Array) -> Array | None:
    """S^-1 B for a symmetric positive definite S (Cholesky, LAPACK directly: np.linalg.solve's wrapper costs
    more than the 14x14 solve itself), or None if S is not positive definite. S is overwritten: LAPACK gets its
    transpose (column-major, no copy) and reads the lower triangle, i.e. S's upper one as ``dposv(S)`` would.
    Without SciPy: numpy's LU solve, S kept."""
    if _dposv is None:
        return np.linalg.solve(s, b)
    _, sol, info = _dposv(s.T, b, lower=1, overwrite_a=1)
    return sol if info == 0 else None


def _decouple(s: Array, ph: Array, e: list[float], drop: list[tuple[int, int]]) -> None:
    """Take the row blocks [a, b) in drop out of the update in place. A dropped row is decoupled instead of cut
    out (cheaper than gathering the kept rows): its column of P H^T and its innovation are zero and its block of
    S is the identity, so its gain column is exactly 0."""
    for a, b in drop:
        s[a:b, :] = 0.0
        s[:, a:b] = 0.0
        s[a:b, a:b] = _EYE[:b - a, :b - a]
        ph[:, a:b] = 0.0
        e[a:b] = [0.0] * (b - a)


def update(state: KalmanState, feet_world_rel: Array | None, feet_vel_world: Array | None, trust: Array,
           cfg: KalmanConfig) -> KalmanState:
    """Correct with feet (2, 3) = R_est p_foot_body and foot-velocity estimates of v (2, 3) (arrays or rows of
    floats); None skips the legs."""
    if feet_world_rel is None:
        return state
    y = _float_rows(feet_world_rel)
    u0, u1 = _pair(trust)
    tp, mt = cfg.trust_power, cfg.min_trust
    w = (max(min(max(u0, 0.0), 1.0) ** tp, mt), max(min(max(u1, 0.0), 1.0) ** tp, mt))
    zv = None if feet_vel_world is None else _float_rows(feet_vel_world)
    kin, fv, fl = cfg.kinematics_noise**2, cfg.foot_velocity_noise**2, cfg.floor_height_noise**2
    fvz = fv if cfg.foot_velocity_noise_z is None else cfg.foot_velocity_noise_z**2
    x = state.x.tolist()
    p0, p1, p2, v0, v1, v2 = x[0:6]
    t0, t1, t2 = x[12:15] if cfg.estimate_tilt else (0.0, 0.0, 0.0)  # the tilt columns of H are zero without it
    e: list[float] = []  # the innovation z - H x, row by row (scalar arithmetic: H is mostly +-1)
    var: list[float] = []
    skew: list[float] = []  # H's non-zero tilt entries (see _skew_index): kinematics rows, then velocity rows
    vskew: list[float] = []
    for i in range(2):
        f0, f1, f2 = x[6 + 3 * i:9 + 3 * i]
        yx, yy, yz = y[i]
        e += (yx - (f0 - p0 + (yy * t2 - yz * t1)), yy - (f1 - p1 + (yz * t0 - yx * t2)),
              yz - (f2 - p2 + (yx * t1 - yy * t0)))
        skew += (-yz, yy, yz, -yx, -yy, yx)
        if zv is None:
            e += (0.0 - v0, 0.0 - v1, 0.0 - v2)
        else:
            ux, uy, uz = zv[i]
            e += (ux - (v0 + (uy * t2 - uz * t1)), uy - (v1 + (uz * t0 - ux * t2)), uz - (v2 + (ux * t1 - uy * t0)))
            vskew += (-uz, uy, uz, -ux, -uy, ux)
        e.append(0.0 - f2)
        wi = w[i]
        var += (kin, kin, kin, fv / wi, fv / wi, fvz / wi, fl / wi)
    h = _H.copy()
    if cfg.estimate_tilt:
        skew += vskew
        h.ravel()[_H_INDEX[len(skew)]] = skew
    # P H^T with a spare last row for the innovation: one product then gives the covariance's and the mean's
    # corrections, (P H^T) K^T and e K^T
    phe = np.empty((N_STATE + 1, 14))
    ph = phe[:N_STATE]
    np.dot(state.cov, h.T, out=ph)
    s = np.dot(h, ph)
    diag = s.ravel()[::15]  # a view
    diag += var
    drop: list[tuple[int, int]] = []  # row blocks [a, b)
    g0 = g1 = False
    if zv is None:
        drop += _NO_VELOCITY
    if not cfg.flat_floor:
        drop += _NO_FLOOR
    if zv is not None:
        d = diag.tolist()
        # a loaded foot whose velocity disagrees beyond the gate is slipping: drop it (chi-square on the block's
        # variances: its off-diagonal terms are small, one velocity, three axes)
        if e[3] ** 2 / d[3] + e[4] ** 2 / d[4] + e[5] ** 2 / d[5] > cfg.velocity_gate:
            drop.append((3, 6))
            g0 = True
        if e[10] ** 2 / d[10] + e[11] ** 2 / d[11] + e[12] ** 2 / d[12] > cfg.velocity_gate:
            drop.append((10, 13))
            g1 = True
    _decouple(s, ph, e, drop)
    sol = _solve_spd(s, ph.T)  # S^-1 (P H^T)^T: the gain's transpose
    if sol is None:  # S not positive definite (round-off on a degenerate P): LU on S built again
        s = h @ ph
        s.ravel()[::15] += var
        _decouple(s, ph, e, drop)
        sol = np.linalg.solve(s, ph.T)
    phe[N_STATE] = e
    correction = np.dot(phe, sol)
    cov = state.cov - correction[:N_STATE]
    cov += cov.T
    cov *= 0.5
    return KalmanState(x=state.x + correction[N_STATE], cov=cov, gated=(g0, g1))


def update_zero_rate(state: KalmanState, gyro: Array, cfg: KalmanConfig) -> KalmanState:
    """Correct with a standing-still robot's gyro (3,) rad/s, body frame: it reads the bias (zero-rate update; yaw's
    bias is otherwise seen only through the feet in double support, too weakly to stop the heading drifting)."""
    b = _BIAS
    pb = state.cov[:, b]  # P H^T with H selecting the bias
    s = pb[b] + np.eye(3) * cfg.zero_rate_noise**2
    sol = np.linalg.solve(s, pb.T)  # (3, 18): the gain's transpose
    e = np.asarray(gyro, dtype=float) - state.x[b]
    cov = state.cov - pb @ sol
    return KalmanState(x=state.x + e @ sol, cov=0.5 * (cov + cov.T), gated=state.gated)


def reset_tilt(state: KalmanState) -> tuple[KalmanState, Array]:
    """Hand the orientation error phi (3,) rad (world) to the orientation and zero it in the state."""
    phi = state.x[_TILT].copy()
    x = state.x.copy()
    x[_TILT] = 0.0
    return KalmanState(x=x, cov=state.cov, gated=state.gated), phi
