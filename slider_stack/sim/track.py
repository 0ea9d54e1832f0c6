"""Velocity tracking evaluation: the walking criterion, measured over a batch of episodes of the batched env.

``track`` runs ``episodes`` robots in parallel for one episode each at a fixed v_ref and returns the fall rate,
the mean velocity error over the last ``window_s`` seconds (error of the window-averaged velocity), the success
rate (no fall and |mean vx - vx_ref| <= tol) and gait measures (foot slip, single-support fraction, touchdowns;
over the window: touchdowns per gait cycle and foot, the fraction of cycles with exactly one per foot, the
mechanical cost of transport, the step frequency and stiffness factors the policy chose). ``sweep`` repeats it
over a grid of v_ref; ``speed_sweep`` over forward speeds (vx 0-1.0 m/s) with the speed bias per speed.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable

import numpy as np

from slider_stack import progress
from slider_stack.robot.description import RobotDescription
from slider_stack.sim.config import EnvConfig, Stage, task_preset, with_randomisation
from slider_stack.sim.core import BatchedEnv
from slider_stack.sim.reward import slip as slip_term

Policy = Callable[[np.ndarray], np.ndarray]
CONTACT_N = 20.0  # foot normal force (N) above which a foot counts as in contact
WALK_TOL_MPS = 0.1  # the walking criterion's |mean vx - 0.5| bound
WALK_SUCCESS = 0.95
TRACK_TOL_MPS = 0.15


def eval_config(base: EnvConfig | None, vx: float, vy: float, randomise: bool, episode_s: float) -> EnvConfig:
    """The env config of an evaluation: one stage with a fixed v_ref, randomisation on or off."""
    cfg = base or task_preset("walk")
    cfg = replace(cfg, episode_s=episode_s, stages=(Stage("eval", (vx, vx), (vy, vy)),))
    return with_randomisation(cfg, randomise)


def track(
    policy: Policy,
    vx: float = 0.5,
    vy: float = 0.0,
    episodes: int = 100,
    seed: int = 10_000,
    randomise: bool = True,
    episode_s: float = 20.0,
    window_s: float = 15.0,
    tol: float = WALK_TOL_MPS,
    cfg: EnvConfig | None = None,
    desc: RobotDescription | None = None,
    nthread: int = 1,
) -> dict[str, float]:
    """Walking-criterion metrics of ``policy`` over ``episodes`` episodes (seeds seed .. seed + episodes - 1)."""
    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    if not 0 < window_s <= episode_s:
        raise ValueError("window_s must be in (0, episode_s]")
    t0 = time.perf_counter()
    env = BatchedEnv(eval_config(cfg, vx, vy, randomise, episode_s), [seed + i for i in range(episodes)], desc,
                     nthread)
    obs = env.reset()
    n, steps = episodes, env.max_steps
    first = steps - int(round(window_s / env.dt))
    alive = np.ones(n, bool)
    fell = np.zeros(n, bool)
    v_sum = np.zeros((n, 2))
    abs_err_sum = np.zeros(n)
    slip_sum, single, samples = np.zeros(n), np.zeros(n), np.zeros(n)
    touchdowns = np.zeros((n, 2))
    contact_prev = np.ones((n, 2), bool)
    cycles, one_cycles, cycle_tds = np.zeros(n), np.zeros(n), np.zeros(n)  # (cycle, foot) pairs in the window
    work, dist, freq_sum, win_samples = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    factor_sum = np.zeros((n, 10))
    core = env.policy_core
    shown = progress.bar(steps, f"track vx {vx:+.2f} vy {vy:+.2f}: {n} robots", unit="step")
    for k in range(steps):
        shown.update()
        action = policy(obs)
        chosen_f = core.frequency(action)  # what the policy chose (the env resets a finished robot's)
        if chosen_f is None:  # the report's fixed clock
            chosen_f = np.full(n, 1.0 / env.cfg.gait_period_s)
        chosen_kp = core.kp_factors(action)
        res = env.step(action)
        obs = res.obs
        inputs = env.reward_inputs_last
        live = alive.copy()
        contact = inputs.foot_force > CONTACT_N
        if k >= first:
            v_sum[live] += inputs.linvel[live, :2]
            abs_err_sum[live] += np.abs(inputs.linvel[live, 0] - vx)
            ended = np.stack([res.info["cycle_touchdowns_right"], res.info["cycle_touchdowns_left"]], -1)
            done_cycle = (ended >= 0) & live[:, None]
            cycles += done_cycle.sum(1)
            one_cycles += (done_cycle & (ended == 1)).sum(1)
            cycle_tds += np.where(done_cycle, ended, 0).sum(1)
            work[live] += np.abs(inputs.joint_force * inputs.joint_vel).sum(1)[live] * env.dt
            dist[live] += np.hypot(*inputs.linvel[live, :2].T) * env.dt
            freq_sum[live] += chosen_f[live]
            factor_sum[live] += chosen_kp[live]
            win_samples[live] += 1
        slip_sum[live] += slip_term(inputs, env.cfg.reward)[live]
        single[live] += (contact.sum(1) == 1)[live]
        touchdowns[live] += (contact & ~contact_prev)[live]
        samples[live] += 1
        contact_prev = contact
        fell |= res.terminated & alive
        alive &= ~(res.terminated | res.truncated)
        if not alive.any():
            break
    shown.close()
    win = steps - first
    v_mean = v_sum / win
    vx_err = np.abs(v_mean[:, 0] - vx)
    vy_err = np.abs(v_mean[:, 1] - vy)
    ok = ~fell
    success = ok & (vx_err <= tol)
    dur = np.maximum(samples, 1) * env.dt
    mass = float(env.model.body_mass.sum())
    moving = ok & (dist > 0.05 * win * env.dt)  # cost of transport only where the robot went >= 5 cm/s
    ws = np.maximum(win_samples, 1)[:, None]
    groups = {}
    for g in ("hip_roll", "hip_pitch", "slide", "foot_roll", "foot_pitch"):
        cols = [i for i, j in enumerate(env.desc.joints) if j.group == g]
        groups[g] = float((factor_sum / ws)[ok][:, cols].mean()) if ok.any() else float("nan")
    any_cycles = cycles.sum() > 0
    return {
        "vx_ref": vx, "vy_ref": vy, "episodes": n, "randomised": randomise,
        "fall_rate": float(fell.mean()),
        "success_rate": float(success.mean()),
        "mean_vx_err_mps": float(vx_err[ok].mean()) if ok.any() else float("nan"),
        "mean_vy_err_mps": float(vy_err[ok].mean()) if ok.any() else float("nan"),
        "mean_v_err_mps": float(np.hypot(vx_err, vy_err)[ok].mean()) if ok.any() else float("nan"),
        "mean_vx_mps": float(v_mean[ok, 0].mean()) if ok.any() else float("nan"),
        # the stricter reading: per-step |vx - vx_ref| averaged over the window (includes in-stride swings)
        "mean_abs_vx_err_instant_mps": float((abs_err_sum / win)[ok].mean()) if ok.any() else float("nan"),
        "slip_cost_mean": float((slip_sum / np.maximum(samples, 1)).mean()),
        "single_support_frac": float((single / np.maximum(samples, 1)).mean()),
        "touchdowns_per_s_per_foot": float((touchdowns.sum(1) / 2 / dur).mean()),
        # the gait clock's cycles ending inside the window, over robots without a fall
        "touchdowns_per_cycle_per_foot": float(cycle_tds[ok].sum() / max(cycles[ok].sum(), 1)) if any_cycles
        else float("nan"),
        "one_touchdown_cycle_frac": float(one_cycles[ok].sum() / max(cycles[ok].sum(), 1)) if any_cycles
        else float("nan"),
        "cost_of_transport": float((work[moving] / (mass * 9.81 * dist[moving])).mean()) if moving.any()
        else float("nan"),
        "step_frequency_hz": float((freq_sum / np.maximum(win_samples, 1))[ok].mean()) if ok.any() else float("nan"),
        "kp_factor": groups,
        "speed_bias": float(v_mean[ok, 0].mean() / vx - 1.0) if ok.any() and vx > 0 else float("nan"),
        "wall_s": time.perf_counter() - t0,
    }


def walking(m: dict[str, float]) -> bool:
    """The walking criterion: success_rate >= 0.95 (no fall and |mean vx - vx_ref| <= 0.1)."""
    return m["success_rate"] >= WALK_SUCCESS


def sweep(policy: Policy, vxs: tuple[float, ...] = (0.0, 0.4, 0.8), vys: tuple[float, ...] = (-0.3, 0.0, 0.3),
          episodes: int = 20, seed: int = 20_000, **kw: object) -> dict[str, object]:
    """Tracking over a v_ref grid: per point metrics and the worst mean velocity error (m/s)."""
    points = []
    for vx in vxs:
        for vy in vys:
            points.append(track(policy, vx, vy, episodes, seed, tol=TRACK_TOL_MPS, **kw))  # type: ignore[arg-type]
    worst = max(p["mean_v_err_mps"] if np.isfinite(p["mean_v_err_mps"]) else 9.9 for p in points)
    falls = max(p["fall_rate"] for p in points)
    return {"points": points, "worst_mean_v_err_mps": worst, "worst_fall_rate": falls,
            "tracks": bool(worst <= TRACK_TOL_MPS and falls <= 1 - WALK_SUCCESS)}


SPEEDS = (0.0, 0.2, 0.3, 0.5, 0.8, 1.0)  # m/s: standing, the bias speeds, the report's range


def speed_sweep(policy: Policy, vxs: tuple[float, ...] = SPEEDS, episodes: int = 20, seed: int = 20_000,
                **kw: object) -> dict[str, object]:
    """Forward speeds (vy 0): per speed the criterion's metrics with the gait's (touchdowns per cycle, cost of
    transport, chosen frequency and stiffness) and the speed bias; the worst |bias| over moving speeds."""
    points = [track(policy, vx, 0.0, episodes, seed, **kw) for vx in vxs]  # type: ignore[arg-type]
    biases = [abs(p["speed_bias"]) for p in points if p["vx_ref"] > 0 and np.isfinite(p["speed_bias"])]
    return {"points": points, "worst_abs_speed_bias": max(biases) if biases else float("nan"),
            "worst_fall_rate": max(p["fall_rate"] for p in points)}
