"""`slider walk`'s estimate errors against the twin's truth: pure functions on synthetic series with known answers
(the estimates' stamps fall between the truth's, so the truth is interpolated at each estimate's own stamp)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from slider_stack.twin.walk import WalkConfig, estimate_errors, rmse_at_stamps, summarise


def test_rmse_interpolates_the_truth_at_each_estimates_stamp() -> None:
    t_truth = np.arange(0.0, 1.0001, 0.01)  # 100 Hz truth: a ramp, exact under linear interpolation
    truth = 2.0 * t_truth
    t_est = np.arange(0.003, 0.99, 0.0025)  # 400 Hz estimates, never on a truth stamp
    est = 2.0 * t_est + 0.1  # a constant 0.1 offset: RMSE 0.1 only if compared at the estimate's own stamp
    assert rmse_at_stamps(t_est, est, t_truth, truth) == pytest.approx(0.1, abs=1e-12)
    # compared at the nearest earlier truth row instead, the ramp would add up to 0.02: the answer tells them apart
    assert rmse_at_stamps(t_est, 2.0 * t_est, t_truth, truth) == pytest.approx(0.0, abs=1e-12)


def test_rmse_is_the_norm_of_each_rows_error_and_drops_what_it_cannot_compare() -> None:
    t_truth = np.array([0.0, 1.0, 2.0])
    truth = np.zeros((3, 2))
    t_est = np.array([-0.5, 0.25, 0.75, 1.5, 2.5])  # the first and last lie outside the truth: left out
    est = np.array([[9.0, 9.0], [3.0, 4.0], [np.nan, 0.0], [0.0, 5.0], [9.0, 9.0]])  # a lost estimate (NaN) too
    assert rmse_at_stamps(t_est, est, t_truth, truth) == pytest.approx(5.0)
    assert math.isnan(rmse_at_stamps(t_est[:1], est[:1], t_truth, truth))  # nothing left: NaN, not 0
    with pytest.raises(ValueError, match="columns"):
        rmse_at_stamps(t_est, est, t_truth, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="increase"):
        rmse_at_stamps(t_est, est, np.array([0.0, 0.0, 1.0]), truth)


def odom_rows(t: np.ndarray, yaw: float, v_body: tuple[float, float, float], z: float) -> np.ndarray:
    """Monitor.odom rows: arrival, x, y, z, quaternion w x y z, body velocity, stamp."""
    n = len(t)
    q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    return np.column_stack([t + 0.004, np.zeros((n, 2)), np.full(n, z), np.tile(q, (n, 1)),
                            np.tile(v_body, (n, 1)), t])


def truth_rows(t: np.ndarray, vx: float, vy: float, z: float) -> np.ndarray:
    """Monitor.truth rows: arrival, x, y, z, vx, vy (world), stamp."""
    n = len(t)
    return np.column_stack([t + 0.001, vx * t, vy * t, np.full(n, z), np.full(n, vx), np.full(n, vy), t])


def test_estimate_errors_turn_the_body_velocity_to_the_world_by_the_estimates_orientation() -> None:
    t_tr = np.arange(0.0, 2.0, 0.01)
    t_od = np.arange(0.0037, 1.99, 0.002)
    # yawed 90 degrees: a body-forward 0.5 m/s is world +y; the truth moves at 0.5 in y and 0.1 in x
    e = estimate_errors(odom_rows(t_od, math.pi / 2, (0.5, 0.0, 0.0), 0.62), truth_rows(t_tr, 0.1, 0.5, 0.60))
    assert e["estimator_vel_rmse_mps"] == pytest.approx(0.1, abs=1e-9)
    assert e["estimator_vx_rmse_mps"] == pytest.approx(0.1, abs=1e-9)
    assert e["estimator_height_rmse_m"] == pytest.approx(0.02, abs=1e-9)
    # truth rows arriving out of order (DDS) and repeated are sorted and deduplicated by their stamps
    tr = truth_rows(t_tr, 0.1, 0.5, 0.60)
    shuffled = np.concatenate([tr[::-1], tr[:5]])
    assert estimate_errors(odom_rows(t_od, math.pi / 2, (0.5, 0.0, 0.0), 0.62), shuffled) == e
    nothing = estimate_errors(np.zeros((0, 12)), tr)
    assert all(math.isnan(v) for v in nothing.values())


def test_the_walks_summary_carries_the_errors_over_the_walking_window() -> None:
    t_tr = np.arange(0.0, 6.0, 0.01)
    t_od = np.arange(0.0013, 6.0, 0.0025)
    od = odom_rows(t_od, 0.0, (0.45, 0.0, 0.0), 0.63)
    od[t_od < 0.9, 8] = 5.0  # well before the walk starts: a wild estimate that must not count
    mon = SimpleNamespace(truth=[tuple(r) for r in truth_rows(t_tr, 0.5, 0.0, 0.60)], odom=[tuple(r) for r in od],
                          release_t=0.0, hops_us={}, status=None, degraded=0, controller_events=[], drill_log=[])
    s = summarise(WalkConfig(seconds=4.0), mon, 1.0, 5.0, {})
    assert s["estimator_vel_rmse_mps"] == pytest.approx(0.05, abs=1e-9)
    assert s["estimator_vx_rmse_mps"] == pytest.approx(0.05, abs=1e-9)
    assert s["estimator_height_rmse_m"] == pytest.approx(0.03, abs=1e-9)
