"""Linear Kalman filter fusing IMU acceleration and angular rate with leg kinematics (MIT Cheetah 3 style).

Why this filter and not the contact-aided invariant EKF (Hartley et al., 2020): SLIDER's orientation already comes
from the IMU's own filter (the report's complementary filter on the Pico, section 3.1), and the yaw it reports is
not observable from legs and an accelerometer anyway. With orientation taken as an input, the remaining model is
*linear* in the state (Bledt et al., "MIT Cheetah 3", IROS 2018): base position and velocity and the two feet in
the world, driven by the rotated accelerometer. The InEKF's advantages (orientation in the state, consistent
linearisation of the rotation, log-linear error dynamics) buy nothing once the rotation is not estimated here,
while the linear filter is 12 states, a fixed-size update, no manifold maths, easy to test by hand and well under
the 0.5 ms budget in numpy. Its weakness is the one it shares with every leg-odometry filter: yaw errors of the
orientation input rotate the whole track.

State x = [p (3), v (3), p_right (3), p_left (3)], world frame (m, m/s); p is the base (IMU) origin.
Process: p += v dt + a dt^2 / 2, v += a dt with a = R f + g (f: specific force from the accelerometer); feet are
constant with a process noise that grows as the foot's contact trust w in [0, 1] falls (a swing foot is free).
Measurements per foot: kinematics p_foot - p = R p_foot_body (always valid); zero foot velocity,
v = -R (omega x p_foot_body + J qdot) (weighted by w); flat floor p_foot_z = 0 (weighted by w, optional).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
GRAVITY = np.array([0.0, 0.0, -9.81])
N_STATE = 12
_P, _V = slice(0, 3), slice(3, 6)


def _foot(i: int) -> slice:
    return slice(6 + 3 * i, 9 + 3 * i)


@dataclass(frozen=True)
class KalmanConfig:
    """Noise densities and weights of the filter (SI units; densities per sqrt(s), std per sample)."""

    accel_noise: float = 0.5  # m/s^2/sqrt(s): accelerometer noise plus unmodelled tilt error
    position_noise: float = 0.002  # m/sqrt(s): base position random walk
    foot_stance_noise: float = 0.002  # m/sqrt(s): a loaded foot creeping (micro-slip, rolling on the sole)
    foot_swing_noise: float = 2.0  # m/sqrt(s): an unloaded foot moves freely
    kinematics_noise: float = 0.005  # m: foot position from encoders + orientation
    foot_velocity_noise: float = 0.05  # m/s: zero-velocity of a loaded foot, from J qdot and the gyro
    floor_height_noise: float = 0.01  # m: a loaded foot is on the flat floor (z = 0)
    flat_floor: bool = True  # use the floor-height measurement
    min_trust: float = 1e-3  # trust floor: an untrusted measurement's variance is divided by this
    degraded_accel_noise: float = 3.0  # m/s^2/sqrt(s) used while the IMU is stale (constant-velocity model)

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if isinstance(value, float) and not value > 0:
                raise ValueError(f"KalmanConfig.{name} must be > 0, got {value}")


@dataclass(frozen=True)
class KalmanState:
    """Mean x (12,) and covariance P (12, 12) of the filter."""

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
        return self.x[6:].reshape(2, 3)


def initialise(feet_world_rel: Array, position_std: float = 0.01) -> KalmanState:
    """Filter standing on the flat floor: base above the origin, feet (2, 3) = R p_foot_body placed at z = 0."""
    feet_world_rel = np.asarray(feet_world_rel, dtype=float)
    base = np.array([0.0, 0.0, -feet_world_rel[:, 2].mean()])
    x = np.concatenate([base, np.zeros(3), (feet_world_rel + base).ravel()])
    cov = np.eye(N_STATE) * position_std**2
    cov[_V, _V] = np.eye(3) * 0.01**2
    return KalmanState(x=x, cov=cov)


def predict(state: KalmanState, accel_world: Array | None, trust: Array, dt: float, cfg: KalmanConfig) -> KalmanState:
    """Propagate dt (s) with the world acceleration a (3,) m/s^2 (None: IMU stale, constant velocity)."""
    if dt <= 0:
        return state
    x = state.x.copy()
    if accel_world is None:
        a, acc_noise = np.zeros(3), cfg.degraded_accel_noise
    else:
        a, acc_noise = np.asarray(accel_world, dtype=float), cfg.accel_noise
    x[_P] += x[_V] * dt + 0.5 * a * dt * dt
    x[_V] += a * dt
    cov = state.cov.copy()
    # F = I + dt * E(p <- v): apply it without building F
    cov[_P, :] += dt * cov[_V, :]
    cov[:, _P] += dt * cov[:, _V]
    q = np.zeros(N_STATE)
    q[_P] = cfg.position_noise**2 * dt
    q[_V] = acc_noise**2 * dt
    for i in range(2):
        w = float(np.clip(trust[i], 0.0, 1.0))
        q[_foot(i)] = (cfg.foot_stance_noise**2 + (1.0 - w) * cfg.foot_swing_noise**2) * dt
    cov[np.diag_indices(N_STATE)] += q
    return KalmanState(x=x, cov=cov)


def update(state: KalmanState, feet_world_rel: Array | None, feet_vel_world: Array | None, trust: Array,
           cfg: KalmanConfig) -> KalmanState:
    """Correct with feet (2, 3) = R p_foot_body and foot-velocity estimates of v (2, 3); None skips the legs."""
    if feet_world_rel is None:
        return state
    rows: list[Array] = []
    values: list[Array] = []
    variances: list[Array] = []
    for i in range(2):
        w = max(float(np.clip(trust[i], 0.0, 1.0)), cfg.min_trust)
        h = np.zeros((3, N_STATE))
        h[:, _P] = -np.eye(3)
        h[:, _foot(i)] = np.eye(3)
        rows.append(h)
        values.append(feet_world_rel[i])
        variances.append(np.full(3, cfg.kinematics_noise**2))
        if feet_vel_world is not None:
            hv = np.zeros((3, N_STATE))
            hv[:, _V] = np.eye(3)
            rows.append(hv)
            values.append(feet_vel_world[i])
            variances.append(np.full(3, cfg.foot_velocity_noise**2 / w))
        if cfg.flat_floor:
            hz = np.zeros((1, N_STATE))
            hz[0, _foot(i).start + 2] = 1.0
            rows.append(hz)
            values.append(np.zeros(1))
            variances.append(np.array([cfg.floor_height_noise**2 / w]))
    h_all = np.vstack(rows)
    innovation = np.concatenate(values) - h_all @ state.x
    ph = state.cov @ h_all.T
    s = h_all @ ph + np.diag(np.concatenate(variances))
    gain = np.linalg.solve(s, ph.T).T
    x = state.x + gain @ innovation
    cov = state.cov - gain @ ph.T
    cov = 0.5 * (cov + cov.T)
    return KalmanState(x=x, cov=cov)
