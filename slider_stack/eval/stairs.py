"""Stair climbing (report section 5.3): steps 0.5 m deep, up then down, a sweep of step heights, one batch.

Each height gets ``trials`` robots walking at 0.5 m/s over ``n_steps`` steps up, a top two steps deep, and the
steps down (``slider_stack.robot.terrain``); success as in ``slider_stack.eval.course``. ``full_success_m`` is
the largest height up to which every trial succeeded (the report: 0.03 m).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from slider_stack.eval.common import Policy, check_sweep
from slider_stack.eval.course import CourseProtocol, sweep_result, traverse
from slider_stack.robot.description import RobotDescription
from slider_stack.robot.terrain import Terrain
from slider_stack.sim.config import EnvConfig

DEFAULT_HEIGHTS_M = (0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08)
REPORT_FULL_SUCCESS_M = 0.03
STEP_DEPTH_M = 0.5  # the report's


def stairs_sweep(
    policy: Policy,
    heights_m: Sequence[float] = DEFAULT_HEIGHTS_M,
    trials: int = 8,
    seed: int = 50_000,
    n_steps: int = 3,
    step_depth: float = STEP_DEPTH_M,
    protocol: CourseProtocol | None = None,
    randomise: bool = True,
    cfg: EnvConfig | None = None,
    desc: RobotDescription | None = None,
    nthread: int = 1,
) -> dict[str, Any]:
    """Success rates over step heights (m, each in (0, 0.3]) and ``full_success_m``."""
    heights = check_sweep(heights_m, "heights_m", 0.0, 0.3)
    pr = protocol or CourseProtocol()
    terrains = [Terrain(kind="stairs", step_height=h, n_steps=n_steps, step_depth=step_depth, start_x=1.0)
                for h in heights]
    r = traverse(policy, terrains, trials, seed, pr, randomise, cfg, desc, nthread)
    out = sweep_result("stairs", "heights_m", "m", heights, r, trials, seed, randomise, pr)
    out["n_steps"], out["step_depth_m"] = n_steps, step_depth
    out["report_full_success_m"] = REPORT_FULL_SUCCESS_M
    return out
