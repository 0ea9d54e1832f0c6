"""The report's ankle forward kinematics (its Alg. 1), kept as the named baseline of `slider bench ankle`.

A fixed-gain iteration from zero for a fixed number of steps: q <- q + G (psi - IK(q)), G constant. Exact near
the neutral pose, it drifts toward the edge of the workspace, where the linkage is most nonlinear; the stack uses
`slider_stack.kinematics.ankle.ankle_fk` (Newton on the analytic Jacobian) instead.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from slider_stack.kinematics.ankle import Array, Pair, _crank_psi_jac, _geom, _ik_scalar_raw, _trig, neutral_jacobian
from slider_stack.robot.description import AnkleLinkage

REPORT_FK_STEPS = 10


@lru_cache(maxsize=32)
def report_fk_gain(link: AnkleLinkage) -> Array:
    """The baseline's constant gain (2, 2): the neutral Jacobian's inverse to one decimal, as tuned by hand."""
    return np.round(np.linalg.inv(neutral_jacobian(link)), 1)


def report_fk(link: AnkleLinkage, psi: npt.ArrayLike, steps: int = REPORT_FK_STEPS) -> Array:
    """Foot [roll, pitch] (..., 2) (rad, linkage coords) for cranks psi (..., 2) by the report's iteration.

    No convergence check (as on the robot); NaN where an iterate leaves the linkage's reach.
    """
    psi = np.asarray(psi, dtype=float)
    g = _geom(link)
    (g00, g01), (g10, g11) = report_fk_gain(link).tolist()
    roll, pitch = np.zeros(psi.shape[:-1]), np.zeros(psi.shape[:-1])
    for _ in range(steps):
        trig = _trig(roll, pitch)
        e0 = psi[..., 0] - _crank_psi_jac(g, trig, -1, False)[0]
        e1 = psi[..., 1] - _crank_psi_jac(g, trig, 1, False)[0]
        roll, pitch = roll + g00 * e0 + g01 * e1, pitch + g10 * e0 + g11 * e1
    return np.stack([roll, pitch], -1)


def report_fk_scalar(link: AnkleLinkage, psi_minus: float, psi_plus: float, steps: int = REPORT_FK_STEPS) -> Pair:
    """``report_fk`` for one crank pair on plain floats (the baseline's speed, as the robot ran it)."""
    g = _geom(link)
    (g00, g01), (g10, g11) = report_fk_gain(link).tolist()
    roll = pitch = 0.0
    for _ in range(steps):
        ev = _ik_scalar_raw(g, roll, pitch, False)
        if ev is None:
            return math.nan, math.nan
        e0, e1 = psi_minus - ev[0], psi_plus - ev[1]
        roll, pitch = roll + g00 * e0 + g01 * e1, pitch + g10 * e0 + g11 * e1
    return roll, pitch
