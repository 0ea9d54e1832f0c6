"""Estimators on a small known least-squares problem: Algorithm 2 exactly, and the three better optimisers."""

from __future__ import annotations

import numpy as np
import pytest

from slider_stack.sysid import estimators as E

TRUTH = np.array([60.0, 4.0, 0.3])
X0 = np.array([50.0, 5.0, 0.1])
LO, HI = X0 / 4, X0 * 4
A = np.random.default_rng(3).normal(size=(40, 3))


def residual(x: np.ndarray) -> np.ndarray:
    """(k, 40): linear in log x, zero at TRUTH, with a mild nonlinearity."""
    z = np.log(x / TRUTH)
    return (z + 0.1 * z**2) @ A.T / np.sqrt(40)


def test_objective_counts_and_keeps_best() -> None:
    obj = E.Objective(residual, batch_size=2)
    c = obj.cost(np.vstack([X0, TRUTH, X0 * 1.1]))
    assert obj.rollouts == 3 and len(obj.trace) == 2  # two chunks of at most 2
    assert obj.best_cost == pytest.approx(0.0) and np.array_equal(obj.best_x, TRUTH)
    assert c[1] == pytest.approx(0.0) and c[0] > 0


def test_objective_replaces_failed_rollouts() -> None:
    obj = E.Objective(lambda x: np.full((x.shape[0], 4), np.nan), batch_size=4)
    assert np.all(obj.cost(np.vstack([X0, X0])) == pytest.approx(4 * E.BAD_RESIDUAL**2))


def test_random_search_is_algorithm_2() -> None:
    obj = E.Objective(residual, batch_size=1)
    res = E.random_search(obj, X0, LO, HI, max_rollouts=200, scale=0.05, seed=7)
    # the algorithm by hand: nudge = range * N(0,1) * scale, clamp, keep if the cost drops
    rng = np.random.default_rng(7)
    cur, best = X0.copy(), np.inf
    for _ in range(200):
        trial = np.clip(cur + (HI - LO) * rng.standard_normal(3) * 0.05, LO, HI)
        c = float(np.sum(residual(trial[None]) ** 2))
        if c < best:
            cur, best = trial, c
    np.testing.assert_allclose(res.x, cur)
    assert res.cost == pytest.approx(best) and res.rollouts == 200
    costs = [t[1] for t in res.trace]
    assert all(b <= a for a, b in zip(costs, costs[1:]))


@pytest.mark.parametrize("method,budget", [("mujoco", 200), ("scipy", 200), ("cma", 1500)])
def test_better_optimisers_find_truth(method: str, budget: int) -> None:
    obj = E.Objective(residual, batch_size=8)
    res = E.METHODS[method](obj, X0, LO, HI, budget)
    np.testing.assert_allclose(res.x, TRUTH, rtol=1e-3)
    assert res.rollouts <= budget + 20


def test_least_squares_respects_bounds() -> None:
    obj = E.Objective(residual, batch_size=8)
    hi = TRUTH * np.array([1.0, 1.0, 0.5])  # the truth of the third is out of reach
    res = E.METHODS["mujoco"](obj, X0 * np.array([1, 1, 1.0]), LO, np.maximum(hi, X0 * 1.01), 300)
    assert res.x[2] <= max(hi[2], X0[2] * 1.01) * (1 + 1e-9)
