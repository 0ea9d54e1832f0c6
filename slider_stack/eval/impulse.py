"""Impulse rejection (report section 5.1): a grid of force vectors on the walking torso, one batch of trials.

Protocol per trial: walk at v_ref = 0.5 m/s; at a time drawn uniformly in [0.5, 2.5] s (the first 0.5 s to start
walking) a horizontal force (Fx, Fy), world frame (x: the walking direction), acts on the torso's centre of
mass for ``duration_s``; then the robot has 4.5 s to fall or recover. Success = no fall (torso below the fall
height) until then. Every (Fx, Fy, trial) is one robot of one ``BatchedEnv``; robot i is seeded ``seed + i`` and
its push time comes from ``default_rng(seed)``, so a grid is deterministic for a seed. Impulse = force x duration
(N s).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from slider_stack import progress
from slider_stack.eval.common import Policy, trial_config
from slider_stack.robot.description import RobotDescription
from slider_stack.sim.config import EnvConfig
from slider_stack.sim.config import task_preset
from slider_stack.sim.core import BatchedEnv


@dataclass(frozen=True)
class ImpulseProtocol:
    """Timing of one impulse trial (s) and the walking reference (m/s)."""

    vx: float = 0.5
    push_window_s: tuple[float, float] = (0.5, 2.5)  # the push starts uniformly in this window
    duration_s: float = 0.1  # how long the force acts
    recover_s: float = 4.5  # time after the push to fall or recover

    def __post_init__(self) -> None:
        lo, hi = self.push_window_s
        if not 0 <= lo <= hi:
            raise ValueError(f"push_window_s must be (lo, hi) with 0 <= lo <= hi, got {self.push_window_s}")
        if self.duration_s <= 0 or self.recover_s <= 0:
            raise ValueError("duration_s and recover_s must be > 0 (seconds)")

    @property
    def trial_s(self) -> float:
        """Longest trial: the latest push start + duration + recovery (s)."""
        return self.push_window_s[1] + self.duration_s + self.recover_s


def force_axis(max_force: float, points: int) -> tuple[float, ...]:
    """Symmetric force values (N): ``points`` (odd, so 0 is included) from -max_force to +max_force."""
    if points < 3 or points % 2 == 0:
        raise ValueError(f"points must be odd and >= 3 (0 N is the grid's centre), got {points}")
    if not max_force > 0:
        raise ValueError(f"max_force must be > 0 N, got {max_force}")
    return tuple(float(f) for f in np.linspace(-max_force, max_force, points))


def _survived(impulses: np.ndarray, rates: np.ndarray) -> float:
    """Largest impulse magnitude (N s) on one half-axis up to which every trial succeeded (0 if none)."""
    best = 0.0
    for j, r in sorted(zip(impulses, rates)):
        if r < 1.0:
            break
        best = float(j)
    return best


def impulse_grid(
    policy: Policy,
    forces_x: Sequence[float],
    forces_y: Sequence[float],
    trials: int = 4,
    seed: int = 30_000,
    protocol: ImpulseProtocol | None = None,
    randomise: bool = True,
    cfg: EnvConfig | None = None,
    desc: RobotDescription | None = None,
    nthread: int = 1,
) -> dict[str, Any]:
    """Success of ``trials`` trials at every (Fx, Fy) of the grid (N); see the module docstring."""

    pr = protocol or ImpulseProtocol()
    fx_axis, fy_axis = np.array(forces_x, float), np.array(forces_y, float)
    if fx_axis.ndim != 1 or fy_axis.ndim != 1 or not len(fx_axis) or not len(fy_axis):
        raise ValueError("forces_x and forces_y must be non-empty 1-D sequences of forces (N)")
    if not (np.isfinite(fx_axis).all() and np.isfinite(fy_axis).all()):
        raise ValueError("forces must be finite (N)")
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    t0 = time.perf_counter()
    gx, gy, _ = np.meshgrid(fx_axis, fy_axis, np.arange(trials), indexing="ij")
    fx, fy = gx.ravel(), gy.ravel()
    n = len(fx)
    env = BatchedEnv(trial_config(cfg or task_preset("walk"), pr.vx, pr.trial_s + 1.0, randomise),
                     [seed + i for i in range(n)], desc, nthread)
    dt = env.dt
    rng = np.random.default_rng(seed)
    start = np.round(rng.uniform(*pr.push_window_s, n) / dt).astype(int)  # policy step the push begins
    length = max(round(pr.duration_s / dt), 1)
    end = start + length + round(pr.recover_s / dt)  # step by which the robot must still be up
    xfrc = env.batch.bind("xfrc_applied")
    body = env.ix.base_body
    obs = env.reset()
    alive = np.ones(n, bool)
    fell = np.zeros(n, bool)
    fell_before = np.zeros(n, bool)
    with progress.bar(int(end.max()), f"impulse: {n} robots", unit="step") as shown:
        for k in range(int(end.max())):
            on = (k >= start) & (k < start + length) & alive
            xfrc[:, body, 0] = np.where(on, fx, 0.0)
            xfrc[:, body, 1] = np.where(on, fy, 0.0)
            res = env.step(policy(obs))
            obs = res.obs
            down = res.terminated & alive & (k < end)
            fell |= down
            fell_before |= down & (k < start)
            alive &= ~(res.terminated | res.truncated) & (k + 1 < end)
            shown.update()
            if not alive.any():
                break
    xfrc[:, body, :] = 0.0
    ok = ~fell
    rate = ok.reshape(len(fx_axis), len(fy_axis), trials).mean(-1)  # (nx, ny)
    dur = length * dt
    ix0 = np.where(fy_axis == 0.0)[0]
    iy0 = np.where(fx_axis == 0.0)[0]
    pure_x = rate[:, ix0[0]] if len(ix0) else np.full(len(fx_axis), np.nan)
    pure_y = rate[iy0[0], :] if len(iy0) else np.full(len(fy_axis), np.nan)
    jx, jy = fx_axis * dur, fy_axis * dur
    half = {
        "+x": _survived(jx[jx > 0], pure_x[jx > 0]), "-x": _survived(-jx[jx < 0], pure_x[jx < 0]),
        "+y": _survived(jy[jy > 0], pure_y[jy > 0]), "-y": _survived(-jy[jy < 0], pure_y[jy < 0]),
    }
    return {
        "test": "impulse",
        "success_fraction": float(ok.mean()),
        "max_impulse_x_Ns": min(half["+x"], half["-x"]) if len(ix0) else float("nan"),
        "max_impulse_y_Ns": min(half["+y"], half["-y"]) if len(iy0) else float("nan"),
        "survived_impulse_Ns": half,
        "fell_before_push_fraction": float(fell_before.mean()),
        "forces_x_N": fx_axis.tolist(), "forces_y_N": fy_axis.tolist(),
        "success_rate": rate.tolist(),  # [i][j]: Fx = forces_x_N[i], Fy = forces_y_N[j]
        "pure_x_success": pure_x.tolist(), "pure_y_success": pure_y.tolist(),
        "duration_s": dur, "trials": trials, "robots": n, "seed": seed, "randomised": randomise,
        "vx_ref": pr.vx, "push_window_s": list(pr.push_window_s), "recover_s": pr.recover_s,
        "wall_s": time.perf_counter() - t0,
    }
