"""The fitted overlay: merges into the description, keeps earlier fits, and bad fitted tables are rejected."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from slider_stack.robot import description as D
from slider_stack.robot.model import build_model, index, joint_drives
from slider_stack.sysid.overlay import overlay_dict, to_toml, write_overlay
from slider_stack.sysid.rollout import parse_params


def test_overlay_reaches_the_model(desc: D.RobotDescription, tmp_path: Path) -> None:
    ps = parse_params("hip_pitch.kp,right_hip_roll.kd,right_slide.frictionloss,right_foot_pitch.armature,"
                      "right_hip_pitch.damping,foot.mass", desc)
    vals = [61.5, 6.25, 1.75, 0.0125, 0.8, 0.25]
    d2 = D.load(overlay=write_overlay(tmp_path / "o.toml", desc, ps, vals, header="test"))
    m, i = build_model(d2), None
    i = index(m, d2)
    names = d2.joint_names
    assert m.actuator_gainprm[i.actuator[names.index("right_hip_pitch")], 0] == 61.5
    assert m.actuator_gainprm[i.actuator[names.index("left_hip_pitch")], 0] == 61.5  # a group sets both
    assert m.actuator_biasprm[i.actuator[names.index("right_hip_roll")], 2] == -6.25
    assert m.dof_frictionloss[i.dof[names.index("right_slide")]] == 1.75
    assert m.dof_armature[i.dof[names.index("right_foot_pitch")]] == 0.0125
    assert m.dof_damping[i.dof[names.index("right_hip_pitch")]] == 0.8
    assert m.dof_damping[i.dof[names.index("left_hip_pitch")]] == desc.damping["hip_pitch"]  # untouched
    assert d2.inertials()["foot"].mass == 0.25
    np.testing.assert_allclose(d2.inertials()["foot"].inertia,
                               np.array(desc.inertials()["foot"].inertia) * 0.25 / desc.inertials()["foot"].mass)
    # everything else is the description's
    assert joint_drives(d2)["right_slide"] == joint_drives(desc)["right_slide"]


def test_second_fit_keeps_the_first(desc: D.RobotDescription) -> None:
    first = D.from_dict(D.merge_overlay(_raw(), overlay_dict(desc, parse_params("right_hip_pitch.kp", desc), [55.0])))
    second = overlay_dict(first, parse_params("right_hip_pitch.kd", first), [4.5])
    assert second["joints"][0]["fitted"] == {"kp": 55.0, "kd": 4.5}


def test_toml_is_valid_and_round_trips(desc: D.RobotDescription) -> None:
    ps = parse_params("right_hip_pitch.frictionloss,leg_rod.mass", desc)
    text = to_toml(overlay_dict(desc, ps, [1e-5, 2.0]), header="two\nlines")
    raw = tomllib.loads(text)
    assert raw["joints"][0]["fitted"]["frictionloss"] == 1e-5 and raw["masses"]["measured"]["leg_rod"]["mass"] == 2.0
    assert text.startswith("# two\n# lines")


def test_bad_values_are_refused(desc: D.RobotDescription) -> None:
    ps = parse_params("right_hip_pitch.kp", desc)
    with pytest.raises(ValueError, match="not a finite non-negative"):
        overlay_dict(desc, ps, [float("nan")])
    with pytest.raises(ValueError, match="1 params but 2 values"):
        overlay_dict(desc, ps, [1.0, 2.0])


@pytest.mark.parametrize("fitted,msg", [({"stiffness": 1.0}, "unknown key"), ({"kd": -1.0}, "must be >= 0"),
                                        ({"kp": 0.0}, "kp: must be > 0"), ({"kp": "high"}, "must be a number"),
                                        (3.0, "must be a table")])
def test_description_checks_fitted_table(fitted: object, msg: str) -> None:
    raw = D.merge_overlay(_raw(), {"joints": [{"name": "right_hip_pitch", "fitted": fitted}]})
    with pytest.raises(D.DescriptionError, match=msg):
        D.from_dict(raw)


def _raw() -> dict:
    with D.default_path().open("rb") as f:
        return tomllib.load(f)
