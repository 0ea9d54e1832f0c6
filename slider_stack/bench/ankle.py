"""Ankle linkage and transmission: IK/FK speed per call, batch throughput, FK accuracy vs the report's baseline.

Timings are the best of ``--repeats`` blocks (the machine is shared). Accuracy: every pose of a dense grid over the
reachable workspace (loop closes, both cranks within ``ankle.motor_limits``) goes through the exact IK and back
through each FK; the error is the largest |q_fk - q| in rad.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from slider_stack.kinematics import ankle
from slider_stack.bench._report_fk import report_fk, report_fk_scalar
from slider_stack.kinematics.transmission import Transmission, WarmMotorToJoint
from slider_stack.robot.commands import description_from_args

MOTOR_RATE_TRAJECTORY_S = 5.0  # seconds of a 100 Hz foot trajectory for the warm-start timing


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--grid, --batch, --repeats."""
    p.add_argument("--grid", type=int, default=401, help="grid points per axis over the workspace (default 401)")
    p.add_argument("--batch", type=int, default=200_000, help="poses in the batch throughput run (default 200000)")
    p.add_argument(
        "--repeats",
        type=int,
        default=7,
        help="passes over every timed block; each block's best pass counts (default 7)",
    )


BLOCK_CALLS = 100  # one-state calls per timed block (~0.1-1 ms): short enough to often run unpreempted
BATCH_BLOCK = 16384  # poses per timed batch block


def _per_call(blocks: list[Callable[[], int]], repeats: int) -> float:
    """Seconds per call: each block's best pass over ``repeats`` (the machine is shared), summed over the blocks.

    Every block runs the same items in every pass, so the best-of is per item set, not biased to easy items.
    """
    best = [math.inf] * len(blocks)
    calls = [0] * len(blocks)
    for _ in range(repeats):
        for i, block in enumerate(blocks):
            t0 = time.perf_counter()
            calls[i] = block()
            best[i] = min(best[i], time.perf_counter() - t0)
    return sum(best) / sum(calls)


def _blocks(items: list[Any], run_block: Callable[[list[Any], int], int], size: int) -> list[Callable[[], int]]:
    return [
        (lambda lo=lo: run_block(items[lo : lo + size], lo))  # type: ignore[misc]
        for lo in range(0, len(items), size)
    ]


def _trajectory(link: Any, rate_hz: float) -> np.ndarray:
    """A smooth foot trajectory (k, 2) [roll, pitch] at the motor rate, inside the reachable workspace."""
    t = np.arange(0.0, MOTOR_RATE_TRAJECTORY_S, 1.0 / rate_hz)
    q = np.stack([0.3 * np.sin(2 * np.pi * 0.9 * t), 0.15 * np.sin(2 * np.pi * 0.6 * t + 0.5)], -1)
    return q[ankle.reachable(link, q[:, 0], q[:, 1])]


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure and return the benchmark's numbers."""
    desc = description_from_args(args)
    link = desc.ankle
    sol = ankle.solver(link)
    repeats = max(1, int(getattr(args, "repeats", 7)))
    grid = ankle.workspace_grid(link, int(getattr(args, "grid", 401)))
    psi_grid, _ = ankle.ankle_ik_jacobian(link, grid[:, 0], grid[:, 1])
    traj = _trajectory(link, desc.motor_rate_hz)
    traj_q = [(float(r), float(p)) for r, p in traj]
    traj_psi = [sol.ik(r, p) for r, p in traj_q]
    poses = [(float(r), float(p)) for r, p in grid[:: max(1, len(grid) // 2000)]]
    cranks = [sol.ik(r, p) for r, p in poses]

    def ik_block(items: list[Any], _lo: int) -> int:
        for r, p in items:
            sol.ik(r, p)
        return len(items)

    def fk_warm_block(items: list[Any], lo: int) -> int:
        q = traj_q[lo - 1]  # the previous tick's solution (the trajectory wraps around)
        for m in items:
            q = sol.fk(m[0], m[1], q)
        return len(items)

    def fk_cold_block(items: list[Any], _lo: int) -> int:
        for m in items:
            sol.fk(m[0], m[1])
        return len(items)

    def baseline_block(items: list[Any], _lo: int) -> int:
        for m in items:
            report_fk_scalar(link, m[0], m[1])
        return len(items)

    ik_s = _per_call(_blocks(poses, ik_block, BLOCK_CALLS), repeats)
    fk_s = _per_call(_blocks(traj_psi, fk_warm_block, BLOCK_CALLS), repeats)
    fk_cold_s = _per_call(_blocks(cranks, fk_cold_block, BLOCK_CALLS), repeats)
    base_s = _per_call(_blocks(cranks, baseline_block, BLOCK_CALLS), repeats)

    # batch: cold-started FK (no previous solution) and IK + Jacobian over many workspace poses
    n_batch = int(getattr(args, "batch", 200_000))
    reps = -(-n_batch // len(psi_grid))
    psi_batch = np.tile(psi_grid, (reps, 1))[:n_batch]
    q_batch = np.tile(grid, (reps, 1))[:n_batch]
    batch_fk_s = _per_call(
        [
            lambda lo=lo: len(ankle.ankle_fk(link, psi_batch[lo : lo + BATCH_BLOCK]))
            for lo in range(0, n_batch, BATCH_BLOCK)
        ],
        max(1, repeats // 2),
    )
    batch_ik_s = _per_call(
        [
            lambda lo=lo: len(
                ankle.ankle_ik_jacobian(link, q_batch[lo : lo + BATCH_BLOCK, 0], q_batch[lo : lo + BATCH_BLOCK, 1])[0]
            )
            for lo in range(0, n_batch, BATCH_BLOCK)
        ],
        max(1, repeats // 2),
    )

    # accuracy over the dense grid: batch FK, scalar FK (cold), the report's baseline
    fk_err = float(np.max(np.abs(ankle.ankle_fk(link, psi_grid) - grid)))
    scalar_err = max(
        max(abs(a - b) for a, b in zip(sol.fk(float(m0), float(m1)), q)) for (m0, m1), q in zip(psi_grid, grid)
    )
    base = report_fk(link, psi_grid)
    base_err = np.max(np.abs(base - grid), axis=-1)
    near = np.max(np.abs(grid), axis=-1) <= 0.1
    mid = np.max(np.abs(grid), axis=-1) <= 0.2

    # the full 10-vector map, one state (warm) and a batch
    tr = Transmission.from_description(desc)
    rng = np.random.default_rng(0)
    q_states = np.tile(np.array(desc.nominal_pose), (len(traj), 1))
    for f in ("right", "left"):
        q_states[:, desc.joint_names.index(f"{f}_foot_roll")] = -traj[:, 0]
        q_states[:, desc.joint_names.index(f"{f}_foot_pitch")] = -traj[:, 1] if f == "right" else traj[:, 1]
    qd_states = rng.normal(size=q_states.shape)
    tau_states = rng.normal(size=q_states.shape)
    motor = tr.joint_to_motor(q_states, qd_states, tau_states)
    rows = [(motor.pos[i], motor.vel[i], motor.tau[i]) for i in range(len(traj))]  # type: ignore[index]
    joint_rows = [(q_states[i], qd_states[i], tau_states[i]) for i in range(len(traj))]

    def m2j_block(items: list[Any], lo: int) -> int:
        warm = WarmMotorToJoint(tr)
        warm(*rows[lo - 1])  # warm from the previous tick, as in the loop
        for p, v, t in items:
            warm(p, v, t)
        return len(items)

    def j2m_block(items: list[Any], _lo: int) -> int:
        for p, v, t in items:
            tr.joint_to_motor(p, v, t)
        return len(items)

    m2j_s = _per_call(_blocks(rows, m2j_block, BLOCK_CALLS), repeats)
    j2m_s = _per_call(_blocks(joint_rows, j2m_block, BLOCK_CALLS), repeats)
    reps = -(-n_batch // len(traj)) // 5
    mb = [np.tile(x, (max(1, reps), 1)) for x in motor]  # type: ignore[arg-type]
    n_states = len(mb[0])
    step = BATCH_BLOCK // 4
    m2j_batch_s = _per_call(
        [lambda lo=lo: len(tr.motor_to_joint(*(x[lo : lo + step] for x in mb)).pos) for lo in range(0, n_states, step)],
        max(1, repeats // 2),
    )
    back = tr.motor_to_joint(*mb)
    m2j_err = float(np.max(np.abs(back.pos - np.tile(q_states, (max(1, reps), 1)))))

    return {
        "ik_us": round(ik_s * 1e6, 3),
        "fk_us": round(fk_s * 1e6, 3),
        "fk_cold_us": round(fk_cold_s * 1e6, 3),
        "baseline_fk_us": round(base_s * 1e6, 3),
        "fk_speedup_vs_baseline": round(base_s / fk_s, 3),
        "batch_solves_per_s": round(1.0 / batch_fk_s),
        "batch_ik_per_s": round(1.0 / batch_ik_s),
        "fk_max_err_rad": max(fk_err, scalar_err),
        "fk_batch_max_err_rad": fk_err,
        "fk_scalar_max_err_rad": scalar_err,
        "baseline_fk_max_err_rad": float(np.nanmax(base_err)) if np.isfinite(base_err).all() else float("inf"),
        "baseline_fk_max_err_rad_within_0.1": float(np.max(base_err[near])),
        "baseline_fk_max_err_rad_within_0.2": float(np.max(base_err[mid])),
        "fk_err_ratio_vs_baseline": float(max(fk_err, scalar_err) / np.max(base_err)),
        "grid_points": len(grid),
        "workspace_roll_rad": [float(grid[:, 0].min()), float(grid[:, 0].max())],
        "workspace_pitch_rad": [float(grid[:, 1].min()), float(grid[:, 1].max())],
        "motor_to_joint_us": round(m2j_s * 1e6, 3),
        "joint_to_motor_us": round(j2m_s * 1e6, 3),
        "motor_to_joint_batch_states_per_s": round(1.0 / m2j_batch_s),
        "motor_to_joint_batch_max_err": m2j_err,
        "batch": n_batch,
        "timing": f"per call: each block of {BLOCK_CALLS} calls (batch: {BATCH_BLOCK} poses) at its best of {repeats} "
        f"passes; fk_us warm along a {desc.motor_rate_hz:g} Hz foot trajectory (previous tick's solution)",
        "load_avg_1m": os.getloadavg()[0],
    }
