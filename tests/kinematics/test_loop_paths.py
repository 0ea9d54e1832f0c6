"""The 100 Hz loop's fused transmission calls give the general calls' numbers exactly."""

from __future__ import annotations

import numpy as np
import pytest

from slider_stack.kinematics.transmission import NonFiniteState, Transmission
from slider_stack.robot import description as D


@pytest.mark.parametrize("margin", [0.0, 0.05])
def test_clipped_motor_pos_equals_clip_then_joint_to_motor(margin):
    tr = Transmission.from_description(D.default())
    rng = np.random.default_rng(11)
    outside = 0
    for k in range(400):
        q = rng.normal(size=10) * 0.15
        feet = [3, 4, 8, 9]
        q[feet] = rng.uniform(-0.9, 0.9, 4) * (1.0 if k % 3 == 0 else 0.3)  # a third well outside the reach
        ref = tr.joint_to_motor(tr.clip_feet(q, margin)).pos
        np.testing.assert_array_equal(tr.clipped_motor_pos(q, margin), ref)
        outside += not np.array_equal(tr.clip_feet(q, margin), q)
    assert outside > 50
    with pytest.raises(NonFiniteState, match="right_foot_roll"):
        tr.clipped_motor_pos(np.where(np.arange(10) == 3, np.nan, 0.0))
    np.testing.assert_array_equal(tr.clipped_motor_pos(np.zeros(10, dtype=int)),
                                  tr.joint_to_motor(tr.clip_feet(np.zeros(10))).pos)
