"""The MuJoCo model of SLIDER, generated from the robot description (the one place MJCF is written).

Floating torso; per leg hip roll -> hip pitch -> slide -> foot pitch -> foot roll with the description's origins,
axes and limits; primitive geoms; only the four foot pads collide (with the terrain). The ankle is modelled as
serial pitch/roll joints: the parallel linkage lives in the hardware layer, and the model sees it only through
the joint-space gains, armature and force limits it implies (K_joint = J^T K_motor J, tau = J^T tau_motor).
Position (impedance) actuators act in joint space, one per joint, in the description's joint order.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from slider_stack.kinematics.drives import JointDrive, joint_drives  # noqa: F401  (named here as before)
from slider_stack.robot.description import Inertial, RobotDescription, default
from slider_stack.robot.terrain import Terrain

IMU_SITE = "imu"
BASE_BODY = "base_link"


def standing_height(desc: RobotDescription) -> float:
    """Base (hip) height (m) with the nominal pose's slides and the pads on flat ground."""
    q_slide = desc.joint("right_slide").nominal
    return -desc.joint("right_slide").origin[2] - q_slide + desc.foot.sole_below_ankle


def _fmt(v: object) -> str:
    if isinstance(v, (tuple, list, np.ndarray)):
        return " ".join(f"{float(x):.6g}" for x in v)
    return f"{float(v):.6g}" if isinstance(v, (int, float)) else str(v)


def _el(parent: ET.Element, tag: str, **attrs: object) -> ET.Element:
    return ET.SubElement(parent, tag, {k: _fmt(v) for k, v in attrs.items()})


def _inertial(body: ET.Element, inert: Inertial, mirror_y: bool) -> None:
    com = (inert.com[0], -inert.com[1] if mirror_y else inert.com[1], inert.com[2])
    _el(body, "inertial", pos=com, mass=inert.mass, diaginertia=inert.inertia)


def build_xml(
    desc: RobotDescription | None = None,
    terrain: Terrain | None = None,
    mass_set: str | None = None,
) -> str:
    """MJCF text of SLIDER on a terrain (default: the shipped description, flat ground, its mass set)."""
    desc = desc or default()
    terrain = terrain or Terrain()
    masses: Mapping[str, Inertial] = desc.inertials(mass_set)
    drives = joint_drives(desc)

    root = ET.Element("mujoco", model="slider")
    _el(root, "compiler", angle="radian", autolimits="true")
    _el(
        root,
        "option",
        timestep=desc.physics_dt,
        integrator="implicitfast",
        solver="Newton",
        iterations=4,
        ls_iterations=8,
        cone="pyramidal",
    )
    _el(root, "size", memory="4M")
    visual = _el(root, "visual")
    _el(visual, "global", offwidth=1280, offheight=720)
    asset = _el(root, "asset")
    _el(asset, "texture", name="grid", type="2d", builtin="checker", rgb1=".25 .3 .35", rgb2=".35 .4 .45",
        width=256, height=256)
    _el(asset, "material", name="ground", texture="grid", texrepeat="8 8", reflectance=0.05)
    _el(asset, "texture", name="sky", type="skybox", builtin="gradient", rgb1=".6 .75 .9", rgb2="0.1 0.15 0.2",
        width=256, height=256)
    default_el = _el(root, "default")
    _el(default_el, "geom", contype=0, conaffinity=0, condim=3, rgba=".7 .7 .75 1")

    world = _el(root, "worldbody")
    _el(world, "light", name="sun", pos="0 0 4", dir="0 0 -1", directional="true")
    terrain.add_to(world)

    base = _el(world, "body", name=BASE_BODY, pos=(0, 0, standing_height(desc)))
    _el(base, "freejoint", name="root")
    _inertial(base, masses["torso"], False)
    _el(base, "geom", name="torso", type="box", size=np.array(desc.torso.size) / 2, pos=desc.torso.center,
        rgba=".3 .4 .6 1")
    _el(base, "site", name=IMU_SITE, pos="0 0 0", size="0.01")
    _el(base, "camera", name="track", mode="trackcom", pos="0.5 -2.5 0.3", xyaxes="1 0.2 0 0 0 1")

    for side in ("right", "left"):
        mirror = side == "left"
        j = {g: desc.joint(f"{side}_{g}") for g in ("hip_roll", "hip_pitch", "slide", "foot_roll", "foot_pitch")}

        def joint_el(body: ET.Element, group: str, j: dict = j) -> None:  # bind this side's joints
            jt = j[group]
            fit = jt.fitted
            _el(body, "joint", name=jt.name, type=jt.kind, axis=jt.axis, range=jt.limits,
                armature=drives[jt.name].armature,
                damping=desc.damping[group] if fit.damping is None else fit.damping,
                frictionloss=desc.frictionloss[group] if fit.frictionloss is None else fit.frictionloss)

        casing = _el(base, "body", name=f"{side}_pitch_casing", pos=j["hip_roll"].origin)
        joint_el(casing, "hip_roll")
        _inertial(casing, masses["pitch_casing"], mirror)
        _el(casing, "geom", type="cylinder", size="0.045 0.04", euler="0 1.5708 0", rgba=".5 .5 .55 1")

        slide_casing = _el(casing, "body", name=f"{side}_slide_casing", pos=j["hip_pitch"].origin)
        joint_el(slide_casing, "hip_pitch")
        _inertial(slide_casing, masses["slide_casing"], mirror)
        _el(slide_casing, "geom", type="box", size="0.05 0.035 0.06", rgba=".5 .5 .55 1")

        rod = _el(slide_casing, "body", name=f"{side}_leg_rod", pos=j["slide"].origin)
        joint_el(rod, "slide")
        _inertial(rod, masses["leg_rod"], mirror)
        _el(rod, "geom", type="capsule", fromto="0 0 0 0 0 1.0", size="0.015", rgba=".8 .8 .85 1")

        pitch_link = _el(rod, "body", name=f"{side}_foot_pitch_link", pos=j["foot_pitch"].origin)
        joint_el(pitch_link, "foot_pitch")
        _inertial(pitch_link, masses["foot_pitch_link"], mirror)

        foot = _el(pitch_link, "body", name=f"{side}_foot", pos=j["foot_roll"].origin)
        joint_el(foot, "foot_roll")
        _inertial(foot, masses["foot"], mirror)
        f = desc.foot
        sole = -f.sole_below_ankle
        _el(foot, "geom", name=f"{side}_sole", type="box", size=(f.length / 2, f.width / 2, 0.01),
            pos=(0, 0, sole + 0.012), rgba=".2 .2 .2 1")
        for ix, x in enumerate((f.length / 2, -f.length / 2)):
            for iy, y in enumerate((f.width / 2, -f.width / 2)):
                _el(foot, "geom", name=f"{side}_pad_{'fr'[ix]}{'lr'[iy]}", type="sphere", size=f.pad_radius,
                    pos=(x, y, sole + f.pad_radius), contype=1, conaffinity=0, condim=3,
                    friction=f"{f.friction} 0.02 0.001", rgba=".1 .1 .1 1")
        _el(foot, "site", name=f"{side}_sole", type="box", pos=(0, 0, sole + f.pad_radius),
            size=(f.length / 2 + f.pad_radius, f.width / 2 + f.pad_radius, 2 * f.pad_radius))

    terrain.add_obstacles_to(world)

    act = _el(root, "actuator")
    for jt in desc.joints:
        d = drives[jt.name]
        _el(act, "position", name=jt.name, joint=jt.name, kp=d.kp, kv=d.kd, ctrlrange=jt.limits,
            forcerange=(-d.force_limit, d.force_limit))

    sens = _el(root, "sensor")
    _el(sens, "gyro", name="imu_gyro", site=IMU_SITE)
    _el(sens, "accelerometer", name="imu_acc", site=IMU_SITE)
    _el(sens, "framequat", name="imu_quat", objtype="site", objname=IMU_SITE)
    for side in ("right", "left"):
        _el(sens, "touch", name=f"{side}_foot_touch", site=f"{side}_sole")
    for jt in desc.joints:
        _el(sens, "jointpos", name=f"{jt.name}_pos", joint=jt.name)
    for jt in desc.joints:
        _el(sens, "jointvel", name=f"{jt.name}_vel", joint=jt.name)
    # ground truth, for evaluation only
    _el(sens, "framepos", name="truth_pos", objtype="xbody", objname=BASE_BODY)
    _el(sens, "framelinvel", name="truth_linvel", objtype="xbody", objname=BASE_BODY)

    qpos = [0, 0, standing_height(desc), 1, 0, 0, 0, *_tree_order(desc, desc.nominal_pose)]
    keys = _el(root, "keyframe")
    _el(keys, "key", name="stand", qpos=qpos, ctrl=desc.nominal_pose)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _tree_order(desc: RobotDescription, values: tuple[float, ...]) -> list[float]:
    """Joint-order values rearranged to MuJoCo's qpos order (roll, pitch, slide, foot pitch, foot roll)."""
    by_name = dict(zip(desc.joint_names, values))
    order = ("hip_roll", "hip_pitch", "slide", "foot_pitch", "foot_roll")
    return [by_name[f"{s}_{g}"] for s in ("right", "left") for g in order]


def build_model(
    desc: RobotDescription | None = None,
    terrain: Terrain | None = None,
    mass_set: str | None = None,
) -> mujoco.MjModel:
    """Compiled MjModel of SLIDER (see build_xml)."""
    return mujoco.MjModel.from_xml_string(build_xml(desc, terrain, mass_set))


@dataclass(frozen=True)
class ModelIndex:
    """Indices resolved once from names, in the description's joint order."""

    qpos: np.ndarray  # (10,) qpos address of each joint
    dof: np.ndarray  # (10,) dof address of each joint
    actuator: np.ndarray  # (10,) actuator id of each joint
    base_body: int
    imu_site: int
    foot_bodies: np.ndarray  # (2,) right, left
    foot_sites: np.ndarray  # (2,) right, left
    pad_geoms: np.ndarray  # (2, 4) right, left


def index(model: mujoco.MjModel, desc: RobotDescription | None = None) -> ModelIndex:
    """Resolve the description's names to the model's indices."""
    desc = desc or default()
    jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in desc.joint_names]
    return ModelIndex(
        qpos=np.array([model.jnt_qposadr[i] for i in jid]),
        dof=np.array([model.jnt_dofadr[i] for i in jid]),
        actuator=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in desc.joint_names]),
        base_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BASE_BODY),
        imu_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, IMU_SITE),
        foot_bodies=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{s}_foot") for s in ("right", "left")]),
        foot_sites=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{s}_sole") for s in ("right", "left")]),
        pad_geoms=np.array(
            [[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_pad_{a}{b}") for a in "fr" for b in "lr"]
             for s in ("right", "left")]
        ),
    )
