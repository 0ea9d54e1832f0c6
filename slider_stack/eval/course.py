"""Obstacle traversal trials (report sections 5.2, 5.3): walk over a terrain, up, down, and back to walking.

``traverse`` runs one robot per (terrain, trial) in one ``BatchedEnv`` (each robot on its own model, through the
env's per-robot ``terrains``). A trial succeeds when the robot, walking at v_ref, crosses the whole obstacle
without falling, walks ``after_m`` on the flat beyond it at a mean speed within ``speed_tol`` of v_ref ("back
to normal walking"), stays on the course (|y| below ``lane_m``) and does it all within ``time_factor`` times
the time the distance takes at v_ref. Robot i is seeded ``seed + i``: deterministic for a seed.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from slider_stack.eval.common import Policy, full_success, trial_config
from slider_stack.robot.description import RobotDescription
from slider_stack.robot.terrain import Terrain
from slider_stack.sim.config import EnvConfig
from slider_stack.sim.core import BatchedEnv


@dataclass(frozen=True)
class CourseProtocol:
    """Success rule of a traversal: reference speed (m/s), exit stretch (m), tolerances, time limit factor."""

    vx: float = 0.5
    after_m: float = 1.0  # flat ground to walk past the obstacle's end
    speed_tol: float = 0.25  # |mean vx over the exit stretch - vx| bound (m/s)
    lane_m: float = 1.5  # |y| must stay below this (the course is 4 m wide)
    time_factor: float = 1.6  # time limit = factor * distance / vx

    def __post_init__(self) -> None:
        if self.vx <= 0 or self.after_m <= 0 or self.speed_tol <= 0 or self.lane_m <= 0:
            raise ValueError("vx, after_m, speed_tol and lane_m must be > 0")
        if self.time_factor < 1.0:
            raise ValueError(f"time_factor must be >= 1 (1 = exactly at v_ref), got {self.time_factor}")


def course_success(fell: np.ndarray, off: np.ndarray, t_end: np.ndarray, t_goal: np.ndarray,
                   pr: CourseProtocol) -> np.ndarray:
    """Success (n,) bool: no fall, on course, reached the goal, and walked the exit stretch (``after_m`` from the
    obstacle's end, crossed at ``t_end`` s, to the goal at ``t_goal`` s; NaN = never) within ``speed_tol`` of vx."""
    reached = np.isfinite(t_goal) & np.isfinite(t_end) & (t_goal > t_end)
    speed = np.where(reached, pr.after_m / np.where(reached, t_goal - t_end, 1.0), np.nan)
    return ~fell & ~off & reached & (np.abs(np.nan_to_num(speed, nan=-1e9) - pr.vx) <= pr.speed_tol)


def traverse(
    policy: Policy,
    terrains: Sequence[Terrain],
    trials: int = 8,
    seed: int = 40_000,
    protocol: CourseProtocol | None = None,
    randomise: bool = True,
    cfg: EnvConfig | None = None,
    desc: RobotDescription | None = None,
    nthread: int = 1,
) -> dict[str, np.ndarray | float]:
    """Per-terrain rates (len(terrains),): ``success``, ``fell``, ``reached_top``, ``crossed``; and ``max_x``."""
    from slider_stack.sim.config import task_preset

    pr = protocol or CourseProtocol()
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if not terrains:
        raise ValueError("terrains: give at least one terrain")
    t0 = time.perf_counter()
    per_robot = [t for t in terrains for _ in range(trials)]
    n = len(per_robot)
    goal = max(t.end_x for t in terrains) + pr.after_m
    limit_s = pr.time_factor * goal / pr.vx
    env = BatchedEnv(trial_config(cfg or task_preset("walk"), pr.vx, limit_s + 1.0, randomise),
                     [seed + i for i in range(n)], desc, nthread, terrains=per_robot)
    obs = env.reset()
    x0 = env.qpos[:, 0].copy()
    top = np.array([t.start_x + t.length / 2 for t in per_robot])  # world x (the terrain is fixed in the world)
    end = np.array([t.end_x for t in per_robot])
    target = end + pr.after_m
    steps = round(limit_s / env.dt)
    alive = np.ones(n, bool)  # still being judged
    fell = np.zeros(n, bool)
    off = np.zeros(n, bool)
    max_x = x0.copy()
    t_end = np.full(n, np.nan)  # time the robot crossed the obstacle's end (s)
    t_goal = np.full(n, np.nan)
    for k in range(steps):
        res = env.step(policy(obs))
        obs = res.obs
        t = (k + 1) * env.dt
        x, y = env.qpos[:, 0], env.qpos[:, 1]
        fell |= res.terminated & alive
        alive &= ~res.terminated
        max_x = np.where(alive, np.maximum(max_x, x), max_x)
        off |= alive & (np.abs(y) > pr.lane_m)
        t_end = np.where(alive & np.isnan(t_end) & (x >= end), t, t_end)
        reached = alive & (x >= target)
        t_goal = np.where(reached, t, t_goal)
        alive &= ~reached & ~off
        if not alive.any():
            break
    success = course_success(fell, off, t_end, t_goal, pr)

    def rate(flags: np.ndarray) -> np.ndarray:
        return flags.reshape(len(terrains), trials).mean(1)

    return {
        "success": rate(success), "fell": rate(fell), "off_course": rate(off),
        "reached_top": rate(max_x >= top), "crossed": rate(np.isfinite(t_end)),
        "max_x": (max_x - x0).reshape(len(terrains), trials).mean(1),
        "time_limit_s": limit_s, "robots": n, "wall_s": time.perf_counter() - t0,
    }


def sweep_result(name: str, key: str, unit: str, values: Sequence[float], r: dict[str, Any], trials: int,
                 seed: int, randomise: bool, pr: CourseProtocol) -> dict[str, Any]:
    """The JSON result of a terrain sweep: per-value rates and ``full_success_<unit>``."""
    success = [float(v) for v in r["success"]]
    return {
        "test": name,
        f"full_success_{unit}": full_success(values, success),
        f"any_success_{unit}": max([v for v, s in zip(values, success) if s > 0], default=0.0),
        key: [float(v) for v in values],
        "success_rate": success,
        "fall_rate": [float(v) for v in r["fell"]],
        "off_course_rate": [float(v) for v in r["off_course"]],
        "reached_top_rate": [float(v) for v in r["reached_top"]],
        "crossed_rate": [float(v) for v in r["crossed"]],
        "mean_max_progress_m": [float(v) for v in r["max_x"]],
        "trials": trials, "robots": int(r["robots"]), "seed": seed, "randomised": randomise,
        "vx_ref": pr.vx, "after_m": pr.after_m, "speed_tol_mps": pr.speed_tol,
        "time_limit_s": float(r["time_limit_s"]), "wall_s": float(r["wall_s"]),
    }
