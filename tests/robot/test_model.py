"""The generated MuJoCo model: compiles, matches the description, stands on its PD."""

import mujoco
import numpy as np
import pytest

from slider_stack.robot import description as D
from slider_stack.robot.model import build_model, build_xml, index, joint_drives
from slider_stack.robot.terrain import Terrain


@pytest.mark.parametrize("mass_set,total", [("measured", 15.78), ("cad", 11.98)])
def test_total_mass(mass_set: str, total: float) -> None:
    m = build_model(mass_set=mass_set)
    assert float(np.sum(m.body_mass)) == pytest.approx(total, abs=0.01)


def test_joints_match_description() -> None:
    d = D.default()
    m = build_model()
    for jt in d.joints:
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jt.name)
        assert i >= 0, jt.name
        np.testing.assert_allclose(m.jnt_range[i], jt.limits)
        np.testing.assert_allclose(m.jnt_axis[i], jt.axis)
        assert m.jnt_type[i] == (mujoco.mjtJoint.mjJNT_SLIDE if jt.kind == "slide" else mujoco.mjtJoint.mjJNT_HINGE)
        a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, jt.name)
        np.testing.assert_allclose(m.actuator_ctrlrange[a], jt.limits)


def test_drives_follow_transmission() -> None:
    d = D.default()
    dr = joint_drives(d)
    r = d.slide_ratio
    assert dr["right_slide"].kp == pytest.approx(3.7 / r**2)  # K = kp / r^2: about 51 kN/m
    assert dr["right_slide"].force_limit == pytest.approx(9.0 / r)
    # ankle pitch sees about 2 x 2.4^2 x kp of the two motors
    assert dr["left_foot_pitch"].kp == pytest.approx(2 * 2.403**2 * 20.0, rel=1e-3)
    assert dr["right_hip_roll"].armature == pytest.approx(6e-5 * 80**2)


def test_stands_five_seconds() -> None:
    m = build_model()
    data = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, data, 0)
    mujoco.mj_forward(m, data)
    z0 = data.qpos[2]
    tilts, zs = [], []
    for _ in range(int(5.0 / m.opt.timestep)):
        mujoco.mj_step(m, data)
        q = data.qpos[3:7]
        tilts.append(np.degrees(np.arccos(np.clip(1 - 2 * (q[1] ** 2 + q[2] ** 2), -1, 1))))
        zs.append(data.qpos[2])
    assert max(abs(z - z0) for z in zs) < 0.02
    assert max(tilts) < 3.0


def test_feet_only_collide() -> None:
    m = build_model()
    idx = index(m)
    colliding = {i for i in range(m.ngeom) if m.geom_contype[i] != 0}
    assert colliding == set(idx.pad_geoms.ravel().tolist())


@pytest.mark.parametrize("angle", [0.0, 5.0, 12.5, 20.0, 30.0])
def test_slope_compiles(angle: float) -> None:
    t = Terrain(kind="slope", angle_deg=angle)
    m = build_model(terrain=t)
    assert m.nbody > 10
    assert t.height_at(t.start_x + t.ramp_length) == pytest.approx(t.ramp_length * np.tan(np.radians(angle)))


@pytest.mark.parametrize("h", [0.0, 0.01, 0.03, 0.05, 0.1])
def test_stairs_compile(h: float) -> None:
    t = Terrain(kind="stairs", step_height=h, n_steps=3)
    m = build_model(terrain=t)
    assert m.nbody > 10
    assert t.height_at(t.start_x + 2.6 * t.step_depth) == pytest.approx(3 * h)
    assert t.height_at(t.end_x + 0.1) == 0.0


def test_terrain_rejects_bad_params() -> None:
    with pytest.raises(ValueError, match="angle_deg"):
        Terrain(kind="slope", angle_deg=60)
    with pytest.raises(ValueError, match="kind"):
        Terrain(kind="lava")  # type: ignore[arg-type]


def test_xml_round_trips() -> None:
    xml = build_xml()
    assert "<freejoint" in xml and 'name="imu_gyro"' in xml
