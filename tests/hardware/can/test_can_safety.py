"""The controller's pure core on a simulated clock: watchdog timing, ramp, refusals, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slider_stack.hardware.can import safety as S
from slider_stack.hardware.can.errors import GoalRejected

N = 3
NAMES = ("a", "b", "c")
PERIOD = 0.01
KP, KD = np.full(N, 10.0), np.full(N, 1.0)
LO, HI = np.full(N, -1.0), np.full(N, 1.0)


def fb(now: float, pos: float | np.ndarray = 0.0, error: int = 0, stamp: float | None = None) -> S.Feedback:
    return S.Feedback(np.broadcast_to(np.asarray(pos, dtype=float), (N,)).copy(), np.zeros(N),
                      np.full(N, now if stamp is None else stamp), np.full(N, error, dtype=np.int64))


def goal(p: float | np.ndarray, stamp: float) -> S.Goal:
    z = np.zeros(N)
    return S.Goal("position", np.broadcast_to(np.asarray(p, dtype=float), (N,)).copy(), z, KP, KD, z, stamp)


def started(pose: float = 0.0) -> S.CoreState:
    return S.CoreState(mode=S.Mode.HOLD, ramp_from=np.full(N, pose))


def run(state: S.CoreState, g: S.Goal | None, t: float, cfg: S.SafetyConfig, pos: float = 0.0):
    return S.step(state, g, fb(t, pos), t, PERIOD, cfg, KP, KD, NAMES)


@pytest.mark.parametrize("timeout", [0.5, 0.05, 0.03])
def test_watchdog_disables_within_one_period(timeout: float) -> None:
    cfg = S.SafetyConfig(watchdog_s=timeout)
    g = goal(0.1, 0.0037)
    state = S.accept_goal(started(), g, np.zeros(N))
    t = 0.0
    while True:
        t += PERIOD
        state, out = run(state, g, t, cfg)
        if state.mode != S.Mode.RUN:
            break
    assert state.mode == S.Mode.WATCHDOG and out.kind == "disable" and "watchdog" in state.reason
    assert 0 < t - g.stamp - timeout <= PERIOD
    state, out = run(state, g, t + PERIOD, cfg)
    assert state.mode == S.Mode.WATCHDOG and out.kind == "none"  # latched


def test_watchdog_damping_mode() -> None:
    cfg = S.SafetyConfig(watchdog_s=0.05, watchdog_action="damping", damping_kd=2.0)
    g = goal(0.1, 0.0)
    state = S.accept_goal(started(), g, np.zeros(N))
    state, out = run(state, g, 0.07, cfg, pos=0.3)
    assert state.mode == S.Mode.WATCHDOG and out.kind == "command"
    assert np.all(out.kp == 0) and np.all(out.kd == 2.0) and np.all(out.t == 0) and np.allclose(out.p, 0.3)
    state, out = run(state, g, 0.5, cfg, pos=0.3)
    assert out.kind == "command" and np.all(out.kd == 2.0)  # keeps damping every tick


def test_no_watchdog_before_the_first_goal_and_hold_pose() -> None:
    cfg = S.SafetyConfig(watchdog_s=0.05)
    state, out = run(started(0.2), None, 10.0, cfg, pos=0.25)
    assert state.mode == S.Mode.HOLD and out.kind == "command"
    assert np.allclose(out.p, 0.2) and np.all(out.kp == KP) and np.all(out.v == 0)


def test_ramp_from_the_measured_pose() -> None:
    cfg = S.SafetyConfig(ramp_s=1.0)
    g = goal(0.8, 0.0)
    state = S.accept_goal(started(0.2), g, np.full(N, 0.2))
    assert state.mode == S.Mode.RUN
    ps = []
    for t in (0.0, 0.25, 0.5, 1.0, 2.0):
        state = S.accept_goal(state, goal(0.8, t), np.full(N, 0.2))
        state, out = S.step(state, goal(0.8, t), fb(t, 0.2), t, PERIOD, cfg, KP, KD, NAMES)
        ps.append(out.p[0])
    assert ps == pytest.approx([0.2, 0.35, 0.5, 0.8, 0.8])


def test_stale_feedback_faults_naming_the_motor() -> None:
    cfg = S.SafetyConfig(stale_periods=5)
    f = fb(1.0)
    f.stamp[1] = 1.0 - 6 * PERIOD
    state, out = S.step(started(), None, f, 1.0, PERIOD, cfg, KP, KD, NAMES)
    assert state.mode == S.Mode.ERROR and out.kind == "disable" and "motor b" in state.reason
    f.stamp[1] = 1.0 - 4 * PERIOD
    state, out = S.step(started(), None, f, 1.0, PERIOD, cfg, KP, KD, NAMES)
    assert state.mode == S.Mode.HOLD


def test_motor_error_code_faults() -> None:
    state, out = S.step(started(), None, fb(0.0, error=2), 0.0, PERIOD, S.SafetyConfig(), KP, KD, NAMES)
    assert state.mode == S.Mode.ERROR and "error code 2" in state.reason and out.kind == "disable"
    state, _ = S.step(started(), None, fb(0.0, error=2), 0.0, PERIOD, S.SafetyConfig(fault_on_motor_error=False),
                      KP, KD, NAMES)
    assert state.mode == S.Mode.HOLD


def test_check_goal_clips_and_counts() -> None:
    clipped, mask = S.check_goal([0.5, 1.4, -1.2], np.array([0.5, 0.9, -0.9]), LO, HI, 1.0, NAMES)
    assert clipped.tolist() == [0.5, 1.0, -1.0] and mask.tolist() == [False, True, True]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_check_goal_refuses_non_finite(bad: float) -> None:
    with pytest.raises(GoalRejected, match=r"not finite.*'b'"):
        S.check_goal([0.0, bad, 0.0], np.zeros(N), LO, HI, 1.0, NAMES)


def test_check_goal_refuses_a_discontinuity() -> None:
    with pytest.raises(GoalRejected, match="discontinuity: motor c"):
        S.check_goal([0.0, 0.0, 0.9], np.array([0.0, 0.0, -0.5]), LO, HI, 1.0, NAMES)
    # per-motor thresholds
    S.check_goal([0.0, 0.0, 0.9], np.array([0.0, 0.0, -0.5]), LO, HI, np.array([1.0, 1.0, 2.0]), NAMES)
    with pytest.raises(GoalRejected, match="shape"):
        S.check_goal([0.0, 0.0], np.zeros(N), LO, HI, 1.0, NAMES)


def test_reject_latches_error() -> None:
    state = S.reject(started(), "goal refused: x")
    out_state, out = run(state, None, 0.0, S.SafetyConfig())
    assert out_state.mode == S.Mode.ERROR and out.kind == "none"


def test_safety_config_validation() -> None:
    assert S.SafetyConfig.from_dict({"watchdog_s": 0.03}).watchdog_s == 0.03
    with pytest.raises(ValueError, match="unknown key"):
        S.SafetyConfig.from_dict({"watchdog": 0.5})
    with pytest.raises(ValueError, match="watchdog_s"):
        S.SafetyConfig(watchdog_s=0.0)
    with pytest.raises(ValueError, match="watchdog_action"):
        S.SafetyConfig(watchdog_action="explode")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="discontinuity"):
        S.SafetyConfig(discontinuity_rad=-1.0)


def test_discontinuity_limits_by_motor_name() -> None:
    names = ("right_roll", "right_slide", "left_slide")
    cfg = S.SafetyConfig.from_dict({"discontinuity_rad": {"right_slide": 24.0, "left_slide": 24.0}})
    assert S.discontinuity_thresholds(cfg.discontinuity_rad, names).tolist() == [1.0, 24.0, 24.0]
    assert S.discontinuity_thresholds(2.0, names).tolist() == [2.0, 2.0, 2.0]
    assert S.discontinuity_thresholds((1.0, 2.0, 3.0), names).tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(ValueError, match="unknown motor 'right_slid' \\(did you mean 'right_slide'\\?\\)"):
        S.discontinuity_thresholds({"right_slid": 24.0}, names)
    with pytest.raises(ValueError, match="one per motor \\(3\\)"):
        S.discontinuity_thresholds((1.0, 2.0), names)
    with pytest.raises(ValueError, match="discontinuity_rad"):
        S.SafetyConfig.from_dict({"discontinuity_rad": {"right_slide": -1.0}})


# ---------------------------------------------------------------------------------- gain band and kp slew
BANDED = S.SafetyConfig(kp_band=(0.5, 1.5), kd_band=(0.0, 1.0), kp_slew_per_s=10.0)


def test_check_gains_clips_into_the_band_and_says_which() -> None:
    kp, kd, clipped = S.check_gains(np.array([1.0, 10.0, 99.0]), np.array([2.0, 0.5, 1.0]), KP, KD, BANDED)
    assert kp.tolist() == [5.0, 10.0, 15.0] and kd.tolist() == [1.0, 0.5, 1.0]
    assert clipped.tolist() == [True, False, True]
    same = S.check_gains(np.array([1.0, 99.0, 3.0]), np.array([9.0, 9.0, 9.0]), KP, KD, S.SafetyConfig())
    assert same[0].tolist() == [1.0, 99.0, 3.0] and not same[2].any()  # no band configured: untouched


def test_kp_never_moves_faster_than_the_slew_nor_leaves_the_band() -> None:
    """A policy commanding random gains every tick: what goes out stays in the band and within the slew."""
    rng = np.random.default_rng(3)
    state = started()
    t, sent = 0.0, []
    state, out = run(state, None, t, BANDED)  # holding: nominal kp
    sent.append(out.kp)
    for k in range(200):
        t += PERIOD
        kp, kd, _ = S.check_gains(rng.uniform(-50, 80, N), rng.uniform(0, 5, N), KP, KD, BANDED)
        z = np.zeros(N)
        g = S.Goal("position", z, z, kp, kd, z, t)
        state = S.accept_goal(state, g, np.zeros(N))
        state, out = run(state, g, t, BANDED)
        assert out.kind == "command"
        sent.append(out.kp)
        assert np.all(out.kd <= KD) and np.all(out.kd >= 0)
    sent = np.array(sent)
    assert np.all(sent >= 0.5 * KP - 1e-12) and np.all(sent <= 1.5 * KP + 1e-12)
    steps = np.abs(np.diff(sent, axis=0))
    assert steps.max() <= 10.0 * KP[0] * PERIOD + 1e-9  # 1.0 per 10 ms tick at 10 nominal/s
    assert steps.max() > 0.9  # the limit binds: random goals ask for more


def test_slew_counts_the_time_since_the_last_command() -> None:
    state = S.CoreState(mode=S.Mode.RUN, ramp_from=np.zeros(N), ramp_t0=0.0, last_goal_t=0.0,
                        last_kp=KP.copy(), last_kp_t=0.0)
    cfg = S.SafetyConfig(kp_slew_per_s=10.0)
    assert np.allclose(S.slew_kp(state, np.full(N, 20.0), 0.005, KP, cfg), 10.5)  # half a tick: half the step
    assert np.allclose(S.slew_kp(state, np.full(N, 20.0), 1.0, KP, cfg), 20.0)
    assert np.allclose(S.slew_kp(state, np.full(N, 20.0), 0.005, KP, S.SafetyConfig()), 20.0)  # no limit


@pytest.mark.parametrize("raw", [{"kp_band": [1.5, 0.5]}, {"kp_band": [0.5]}, {"kd_band": [-1.0, 1.0]},
                                 {"kp_band": [0.5, float("nan")]}, {"kp_slew_per_s": 0.0},
                                 {"kp_slew_per_s": float("inf")}])
def test_gain_safety_config_errors_name_the_field(raw) -> None:
    with pytest.raises(ValueError, match=next(iter(raw))):
        S.SafetyConfig.from_dict(raw)


def test_gain_safety_config_from_lists() -> None:
    cfg = S.SafetyConfig.from_dict({"kp_band": [0.5, 1.5], "kd_band": [0, 1], "kp_slew_per_s": 20})
    assert cfg.kp_band == (0.5, 1.5) and cfg.kd_band == (0, 1) and cfg.kp_slew_per_s == 20
