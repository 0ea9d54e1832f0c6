"""Velocity tracking evaluation: the walking criterion, measured over a batch of episodes of the batched env.

``track`` runs ``episodes`` robots in parallel for one episode each at a fixed v_ref and returns the fall rate,
the mean velocity error over the last ``window_s`` seconds (error of the window-averaged velocity), the success
rate (no fall and |mean vx - vx_ref| <= tol) and gait measures (foot slip, single-support fraction, touchdowns).
``sweep`` repeats it over a grid of v_ref.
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
    shown = progress.bar(steps, f"track vx {vx:+.2f} vy {vy:+.2f}: {n} robots", unit="step")
    for k in range(steps):
        shown.update()
        res = env.step(policy(obs))
        obs = res.obs
        inputs = env.reward_inputs_last
        live = alive.copy()
        contact = inputs.foot_force > CONTACT_N
        if k >= first:
            v_sum[live] += inputs.linvel[live, :2]
            abs_err_sum[live] += np.abs(inputs.linvel[live, 0] - vx)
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
