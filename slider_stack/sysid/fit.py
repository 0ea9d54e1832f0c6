"""Fit named model parameters to a recording: checks first, then an estimator, then an overlay TOML.

Checks raise RecordingError before any fitting: missing samples and unknown joints (``recording.validate``),
joints a parameter acts on that the recording never moved (no excitation), a commanded joint that did not
follow (motor off), kd and viscous damping of one joint without a velocity reference (the data cannot tell
them apart), and, after one batched Jacobian, any parameter that does not change the simulated trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from slider_stack import progress
from slider_stack.robot.description import RobotDescription
from slider_stack.sysid import estimators as E
from slider_stack.sysid.recording import Recording, RecordingError, validate
from slider_stack.sysid.rollout import Param, Replay, nominal_values, parse_params

DEFAULT_RATIO = 4.0  # default bounds: nominal / 4 .. nominal * 4
MIN_MOTION = 0.02  # fraction of a joint's range it must move for its parameters to be fitted


@dataclass(frozen=True)
class Fit:
    """A finished fit: parameters, initial and fitted values (P,), the estimator's result, and trajectories."""

    params: tuple[Param, ...]
    initial: np.ndarray
    values: np.ndarray
    result: E.Result
    rel_std: np.ndarray  # (P,) 1-sigma relative uncertainty from the Jacobian (nan where there is none)
    q_initial: np.ndarray  # (T, J) simulated with the initial values, recorded joints
    q_fitted: np.ndarray  # (T, J)

    def table(self) -> list[dict[str, float | str]]:
        """One row per parameter: name, unit, initial, fitted, relative uncertainty."""
        return [{"name": p.name, "unit": p.unit, "initial": float(a), "fitted": float(b), "rel_std": float(s)}
                for p, a, b, s in zip(self.params, self.initial, self.values, self.rel_std)]


def check_excitation(rec: Recording, desc: RobotDescription, params: Sequence[Param]) -> None:
    """RecordingError if a parameter's joint was not moved, did not follow its command, or kd/damping clash."""
    needed: set[str] = set()
    for p in params:
        if p.body is not None:  # a leg body's mass shows through any joint above or at it
            needed |= {f"{s}_{g}" for s in ("right", "left") for g in ("hip_roll", "hip_pitch")}
            continue
        for j in p.joints:
            if j not in rec.joints:
                raise RecordingError(f"sysid: {p.name} acts on {j}, which the recording does not hold "
                                     f"(recorded: {rec.joints})")
    moved = {}
    for c, j in enumerate(rec.joints):
        lo, hi = desc.joint(j).limits
        threshold = MIN_MOTION * (hi - lo)
        cmd_span, q_span = float(np.ptp(rec.cmd_q[:, c])), float(np.ptp(rec.q[:, c]))
        if cmd_span > threshold and q_span < 0.2 * cmd_span:
            raise RecordingError(f"sysid: {j} was commanded over {cmd_span:.3g} but moved only {q_span:.3g}: "
                                 "was the motor enabled? (no usable excitation)")
        moved[j] = q_span > threshold
    for p in params:
        if p.body is not None:
            if not any(moved.get(j, False) for j in needed):
                raise RecordingError(f"sysid: no excitation for {p.name}: no hip joint moved more than "
                                     f"{MIN_MOTION:.0%} of its range in the recording")
            continue
        still = [j for j in p.joints if not moved[j]]
        if len(still) == len(p.joints):
            raise RecordingError(f"sysid: no excitation for {p.name}: {still} moved less than {MIN_MOTION:.0%} of "
                                 "the joint range; record with that joint driven (slider sysid record --joints)")
    no_vref = not np.any(np.abs(rec.cmd_qd) > 0)
    for a in params:
        for b in params:
            if a.field == "kd" and b.field == "damping" and set(a.joints) & set(b.joints) and no_vref:
                raise RecordingError(f"sysid: {a.name} and {b.name} cannot be told apart: the recording has no "
                                     "velocity targets (cmd_qd is zero), so both only damp the measured velocity; "
                                     "fit one of them, or record with velocity targets")


def full_commands(rec: Recording, desc: RobotDescription) -> tuple[np.ndarray, ...]:
    """(cmd_q, cmd_qd, q0, qd0) over all 10 joints; joints the recording lacks hold their nominal pose."""
    n = len(desc.joints)
    cmd_q = np.tile(np.array(desc.nominal_pose), (rec.n, 1))
    cmd_qd = np.zeros((rec.n, n))
    q0, qd0 = np.array(desc.nominal_pose), np.zeros(n)
    for c, j in enumerate(rec.joints):
        k = desc.joint_names.index(j)
        cmd_q[:, k], cmd_qd[:, k], q0[k], qd0[k] = rec.cmd_q[:, c], rec.cmd_qd[:, c], rec.q[0, c], rec.qd[0, c]
    return cmd_q, cmd_qd, q0, qd0


class TrajectoryResidual:
    """Residual of simulated vs measured positions, each joint divided by its range; sum of squares = MSE."""

    def __init__(self, rec: Recording, desc: RobotDescription, params: Sequence[Param], nsim: int,
                 nthread: int = 0) -> None:
        cmd_q, cmd_qd, q0, qd0 = full_commands(rec, desc)
        self.replay = Replay(desc, params, rec.dt, cmd_q, cmd_qd, q0, qd0, nsim=nsim, nthread=nthread)
        self.cols = np.array([desc.joint_names.index(j) for j in rec.joints])
        span = np.array([desc.joint(j).limits[1] - desc.joint(j).limits[0] for j in rec.joints])
        self.measured = rec.q
        self.weight = 1.0 / (span * np.sqrt(self.measured.size))

    def trajectories(self, values: np.ndarray) -> np.ndarray:
        """(k, T, J) simulated positions of the recorded joints."""
        return self.replay.simulate(values)[:, :, self.cols]

    def __call__(self, values: np.ndarray) -> np.ndarray:
        """(k, T*J) residuals."""
        q = self.trajectories(values)
        return ((q - self.measured[None]) * self.weight).reshape(q.shape[0], -1)


def bounds_for(params: Sequence[Param], lo: Sequence[float] | None = None,
               hi: Sequence[float] | None = None, ratio: float = DEFAULT_RATIO) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) bounds: given, or nominal / ratio .. nominal * ratio; ValueError for a zero nominal."""
    x0 = nominal_values(params)
    if lo is None or hi is None:
        zero = [p.name for p, v in zip(params, x0) if v <= 0]
        if zero:
            raise ValueError(f"sysid: {zero} are zero in the model: give explicit bounds for them")
    low = np.asarray(lo, float) if lo is not None else x0 / ratio
    high = np.asarray(hi, float) if hi is not None else x0 * ratio
    if (low <= 0).any() or (high <= low).any():
        raise ValueError("sysid: bounds must satisfy 0 < lo < hi for every parameter")
    return low, high


def relative_std(jac_z: np.ndarray | None, cost: float, n_res: int) -> np.ndarray:
    """(P,) 1-sigma relative uncertainty of each parameter from a log-coordinate Jacobian (Gauss-Newton)."""
    if jac_z is None:
        return np.full(0, np.nan)
    p = jac_z.shape[1]
    s2 = cost / max(1, n_res - p)  # residual variance per (weighted) sample
    try:
        cov = s2 * np.linalg.inv(jac_z.T @ jac_z)
    except np.linalg.LinAlgError:
        return np.full(p, np.inf)
    return np.sqrt(np.clip(np.diag(cov), 0, None))


def fit(rec: Recording, desc: RobotDescription, params: str | Sequence[str] | Sequence[Param],
        method: str = "mujoco", max_rollouts: int = 2000, lo: Sequence[float] | None = None,
        hi: Sequence[float] | None = None, nthread: int = 0, seed: int = 0,
        initial: Sequence[float] | None = None, scale: float = 0.02) -> Fit:
    """Fit ``params`` to ``rec`` with ``method`` (one of estimators.METHODS); RecordingError if it cannot.

    ``scale`` is Algorithm 2's noise scale (method "random" only); bounds default to nominal / 4 .. * 4.
    """
    if method not in E.METHODS:
        raise ValueError(f"sysid: unknown method {method!r}; choose one of {sorted(E.METHODS)}")
    validate(rec, desc)
    ps = tuple(params) if params and isinstance(next(iter(params)), Param) else parse_params(params, desc)  # type: ignore[arg-type]
    check_excitation(rec, desc, ps)
    x0 = nominal_values(ps) if initial is None else np.asarray(initial, float)
    low, high = bounds_for(ps, lo, hi)
    x0 = np.clip(x0, low, high)
    nsim = {"random": 1, "cma": 4 + int(3 * np.log(len(ps)))}.get(method, len(ps) + 1)
    residual = TrajectoryResidual(rec, desc, ps, nsim=max(nsim, 2), nthread=nthread)
    obj = E.Objective(residual, batch_size=max(nsim, 2))
    _check_sensitivity(obj, ps, x0, high)
    obj.rollouts, obj.best_cost, obj.best_x, obj.trace = 0, float("inf"), None, []  # the check is not the fit
    kwargs: dict[str, float] = {"seed": seed} if method in ("random", "cma") else {}
    if method == "random":
        kwargs["scale"] = scale  # Algorithm 2's noise scale
    with progress.bar(max_rollouts, f"sysid fit ({method})", unit="rollout") as shown:
        simulate = obj.residual_fn

        def counted(x: np.ndarray) -> np.ndarray:
            r = simulate(x)
            shown.update(len(x))
            shown.set_postfix_str(f"best mse {obj.best_cost:.3g}", refresh=False)
            return r

        obj.residual_fn = counted
        result = E.METHODS[method](obj, x0, low, high, max_rollouts, **kwargs)
        obj.residual_fn = simulate
    jac = result.jacobian
    if jac is None:  # estimate the uncertainty at the answer (not counted in the method's rollouts)
        _, jac = E.batched_jacobian(E.Objective(residual, residual.replay.nsim), result.x,
                                     np.zeros(len(ps)), None, 1e-6, np.log(high / result.x))
    rel = relative_std(jac, result.cost, rec.q.size)
    q_pair = residual.trajectories(np.vstack([x0, result.x]))
    return Fit(ps, x0, result.x, result, rel, q_pair[0], q_pair[1])


def _check_sensitivity(obj: E.Objective, ps: Sequence[Param], x0: np.ndarray, high: np.ndarray) -> None:
    """RecordingError naming each parameter that does not change the simulated trajectory at x0."""
    _, jac = E.batched_jacobian(obj, x0, np.zeros(len(ps)), None, 1e-3, np.log(high / x0))
    norms = np.linalg.norm(jac, axis=0)
    dead = [p.name for p, n in zip(ps, norms) if not n > 1e-9 * max(1.0, float(norms.max()))]
    if dead:
        raise RecordingError(f"sysid: no excitation for {dead}: changing them does not change the simulated "
                             "trajectory of this recording; drive the joints they act on")
