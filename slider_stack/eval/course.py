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

from slider_stack import progress
from slider_stack.eval.common import Policy, full_success, trial_config
from slider_stack.robot.description import RobotDescription
from slider_stack.robot.terrain import Terrain
from slider_stack.sim.config import EnvConfig
from slider_stack.sim.config import task_preset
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


class CourseLog:
    """Progress of n robots over their courses, fed one policy step at a time (world x, y in m; t in s)."""

    def __init__(self, x0: np.ndarray, terrains: Sequence[Terrain], pr: CourseProtocol) -> None:
        n = len(terrains)
        self.pr, self.x0 = pr, np.asarray(x0, float).copy()
        self.top = np.array([t.start_x + t.length / 2 for t in terrains])  # the terrain is fixed in the world
        self.end = np.array([t.end_x for t in terrains])
        self.target = self.end + pr.after_m
        self.alive = np.ones(n, bool)  # still being judged
        self.fell, self.off = np.zeros(n, bool), np.zeros(n, bool)
        self.max_x = self.x0.copy()
        self.t_end = np.full(n, np.nan)  # when each robot crossed the obstacle's end (NaN: never)
        self.t_goal = np.full(n, np.nan)  # when it reached the end of the exit stretch

    def update(self, t: float, x: np.ndarray, y: np.ndarray, terminated: np.ndarray) -> bool:
        """Record one step (a terminated robot fell; its env resets it); False once no robot is judged."""
        a = self.alive
        self.fell |= terminated & a
        a &= ~terminated
        self.max_x = np.where(a, np.maximum(self.max_x, x), self.max_x)
        self.off |= a & (np.abs(y) > self.pr.lane_m)
        self.t_end = np.where(a & np.isnan(self.t_end) & (x >= self.end), t, self.t_end)
        reached = a & (x >= self.target)
        self.t_goal = np.where(reached, t, self.t_goal)
        a &= ~reached & ~self.off
        return bool(a.any())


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
    log = CourseLog(env.qpos[:, 0].copy(), per_robot, pr)
    name = "/".join(sorted({t.kind for t in terrains}))
    with progress.bar(round(limit_s / env.dt), f"{name}: {n} robots", unit="step") as shown:
        for k in range(round(limit_s / env.dt)):
            res = env.step(policy(obs))
            obs = res.obs
            shown.update()
            if not log.update((k + 1) * env.dt, env.qpos[:, 0], env.qpos[:, 1], res.terminated):
                break
    success = course_success(log.fell, log.off, log.t_end, log.t_goal, pr)

    def rate(flags: np.ndarray) -> np.ndarray:
        return flags.reshape(len(terrains), trials).mean(1)

    return {
        "success": rate(success), "fell": rate(log.fell), "off_course": rate(log.off),
        "reached_top": rate(log.max_x >= log.top), "crossed": rate(np.isfinite(log.t_end)),
        "max_x": (log.max_x - log.x0).reshape(len(terrains), trials).mean(1),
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
