"""Slope climbing (report section 5.2): the "peak" (up then down at one angle), a sweep of angles, one batch.

Each angle gets ``trials`` robots walking at 0.5 m/s onto a peak of ``ramp_length`` m up and as much down
(``slider_stack.robot.terrain``); success as in ``slider_stack.eval.course``. ``full_success_deg`` is the largest
angle up to which every trial succeeded (the report: 12.5 deg).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from slider_stack.eval.common import Policy, check_sweep
from slider_stack.eval.course import CourseProtocol, sweep_result, traverse
from slider_stack.robot.description import RobotDescription
from slider_stack.robot.terrain import Terrain
from slider_stack.sim.config import EnvConfig

DEFAULT_ANGLES_DEG = (2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0)
REPORT_FULL_SUCCESS_DEG = 12.5


def slope_sweep(
    policy: Policy,
    angles_deg: Sequence[float] = DEFAULT_ANGLES_DEG,
    trials: int = 8,
    seed: int = 40_000,
    ramp_length: float = 2.0,
    protocol: CourseProtocol | None = None,
    randomise: bool = True,
    cfg: EnvConfig | None = None,
    desc: RobotDescription | None = None,
    nthread: int = 1,
) -> dict[str, Any]:
    """Success rates over slope angles (deg, each in (0, 45)) and ``full_success_deg``."""
    angles = check_sweep(angles_deg, "angles_deg", 0.0, 44.9)
    pr = protocol or CourseProtocol()
    terrains = [Terrain(kind="slope", angle_deg=a, ramp_length=ramp_length, start_x=1.0) for a in angles]
    r = traverse(policy, terrains, trials, seed, pr, randomise, cfg, desc, nthread)
    out = sweep_result("slope", "angles_deg", "deg", angles, r, trials, seed, randomise, pr)
    out["ramp_length_m"] = ramp_length
    out["report_full_success_deg"] = REPORT_FULL_SUCCESS_DEG
    return out
