"""Estimators over a batched trajectory objective: the report's Algorithm 2, CMA-ES and two least-squares solvers.

Every estimator minimises the same cost, the mean squared error between simulated and measured joint
positions (each joint normalised by its range), within box bounds, and spends rollouts through one
``Objective``, which counts them. The solvers other than Algorithm 2 work in log coordinates
``z = log(x / x0)`` so that gains of 300 and frictions of 0.1 are searched on the same footing, and evaluate
their candidates (a CMA-ES population, the columns of a finite-difference Jacobian) as one batch in parallel.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

ResidualFn = Callable[[np.ndarray], np.ndarray]  # (k, P) values -> (k, R) residuals, sum of squares = MSE

BAD_RESIDUAL = 1e3  # a candidate whose simulation failed: far worse than any real fit


@dataclass
class Objective:
    """Counts rollouts and keeps the best point seen; ``residuals``/``cost`` take (k, P) physical values."""

    residual_fn: ResidualFn
    batch_size: int
    rollouts: int = 0
    best_cost: float = float("inf")
    best_x: np.ndarray | None = None
    trace: list[tuple[int, float, np.ndarray]] = field(default_factory=list)  # (rollouts, best cost, best x)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """(k, R) residuals, evaluated batch_size candidates at a time."""
        x = np.atleast_2d(x)
        out = []
        for start in range(0, x.shape[0], self.batch_size):
            chunk = x[start:start + self.batch_size]
            r = np.asarray(self.residual_fn(chunk), float)
            r = np.where(np.isfinite(r), r, BAD_RESIDUAL)
            self.rollouts += chunk.shape[0]
            out.append(r)
            costs = np.sum(r * r, axis=1)
            i = int(np.argmin(costs))
            if costs[i] < self.best_cost:
                self.best_cost, self.best_x = float(costs[i]), chunk[i].copy()
            self.trace.append((self.rollouts, self.best_cost, self.best_x.copy()))
        return np.concatenate(out)

    def cost(self, x: np.ndarray) -> np.ndarray:
        """(k,) mean squared errors."""
        r = self.residuals(x)
        return np.sum(r * r, axis=1)


@dataclass(frozen=True)
class Result:
    """An estimator's answer: the values (P,), their cost, rollouts spent, wall-clock (s), and its trace."""

    method: str
    x: np.ndarray
    cost: float
    rollouts: int
    seconds: float
    trace: tuple[tuple[int, float, np.ndarray], ...]
    jacobian: np.ndarray | None = None  # (R, P) in log coordinates at x, where the method has one


def random_search(obj: Objective, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_rollouts: int,
                  scale: float = 0.02, seed: int = 0) -> Result:
    """The report's Algorithm 2, exactly: one Gaussian nudge (range * N(0,1) * scale) per iteration, clamped,
    kept if the trajectory MSE drops; one rollout per iteration."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    current = np.asarray(x0, float).copy()
    span = hi - lo
    best = float("inf")
    for _ in range(max_rollouts):
        trial = np.clip(current + span * rng.standard_normal(current.size) * scale, lo, hi)
        c = float(obj.cost(trial[None])[0])
        if c < best:
            current, best = trial, c
    return Result("random", current, best, obj.rollouts, time.perf_counter() - t0, tuple(obj.trace))


def _z_bounds(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.log(lo / x0), np.log(hi / x0)


def cmaes(obj: Objective, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_rollouts: int,
          sigma0: float = 0.3, seed: int = 0, tol: float = 1e-12) -> Result:
    """CMA-ES (``cma``) in log coordinates; each generation's population is one parallel batch."""
    import cma

    t0 = time.perf_counter()
    zlo, zhi = _z_bounds(x0, lo, hi)
    opts = {"bounds": [list(zlo), list(zhi)], "seed": seed + 1, "verbose": -9, "maxfevals": max_rollouts,
            "tolfun": tol, "tolx": 1e-6}
    es = cma.CMAEvolutionStrategy(np.zeros(x0.size), sigma0, opts)
    while not es.stop():
        zs = np.array(es.ask())
        es.tell(list(zs), list(obj.cost(x0 * np.exp(zs))))
    return Result("cma", obj.best_x, obj.best_cost, obj.rollouts, time.perf_counter() - t0, tuple(obj.trace))


def batched_jacobian(obj: Objective, x0: np.ndarray, z: np.ndarray, r: np.ndarray | None, eps: float,
                      zhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward-difference Jacobian (R, P) in z, all P perturbed rollouts (and r if None) in one batch."""
    h = np.where(z + eps <= zhi, eps, -eps)  # step inward at an upper bound
    zs = z[None, :] + np.diag(h)
    if r is None:
        zs = np.vstack([z[None, :], zs])
    rs = obj.residuals(x0 * np.exp(zs))
    if r is None:
        r, rs = rs[0], rs[1:]
    return r, ((rs - r[None, :]) / h[:, None]).T


def scipy_least_squares(obj: Objective, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_rollouts: int,
                        eps: float = 1e-6, xtol: float = 1e-6, ftol: float = 1e-10) -> Result:
    """scipy's trust-region reflective least squares in log coordinates, the Jacobian's columns batched."""
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    zlo, zhi = _z_bounds(x0, lo, hi)
    cache: dict[bytes, np.ndarray] = {}

    def fun(z: np.ndarray) -> np.ndarray:
        r = obj.residuals((x0 * np.exp(z))[None])[0]
        cache[z.tobytes()] = r
        return r

    def jac(z: np.ndarray) -> np.ndarray:
        return batched_jacobian(obj, x0, z, cache.get(z.tobytes()), eps, zhi)[1]

    n_iter = max(1, max_rollouts // (x0.size + 1))
    sol = least_squares(fun, np.zeros(x0.size), jac=jac, bounds=(zlo, zhi), method="trf", max_nfev=n_iter,
                        xtol=xtol, ftol=ftol, gtol=1e-10)
    return Result("scipy", obj.best_x, obj.best_cost, obj.rollouts, time.perf_counter() - t0, tuple(obj.trace),
                  jacobian=sol.jac)


def mujoco_least_squares(obj: Objective, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_rollouts: int,
                         eps: float = 1e-6, xtol: float = 1e-6, gtol: float = 1e-10) -> Result:
    """``mujoco.minimize.least_squares`` (the solver behind ``mujoco.sysid``), its vectorised residual batched."""
    from mujoco import minimize

    t0 = time.perf_counter()
    zlo, zhi = _z_bounds(x0, lo, hi)

    def residual(z: np.ndarray) -> np.ndarray:  # (P, k) -> (R, k): mujoco.minimize's column convention
        return obj.residuals((x0[:, None] * np.exp(z)).T).T

    n_iter = max(1, max_rollouts // (x0.size + 1))
    _, log = minimize.least_squares(np.zeros(x0.size), residual, bounds=[zlo, zhi], eps=eps, xtol=xtol, gtol=gtol,
                                    max_iter=n_iter, verbose=minimize.Verbosity.SILENT)
    jac = log[-1].jacobian if log else None
    return Result("mujoco", obj.best_x, obj.best_cost, obj.rollouts, time.perf_counter() - t0, tuple(obj.trace),
                  jacobian=jac)


METHODS: dict[str, Callable[..., Result]] = {
    "random": random_search,
    "cma": cmaes,
    "scipy": scipy_least_squares,
    "mujoco": mujoco_least_squares,
}
