"""The video camera frames the walking robot: checked through MuJoCo's own camera (pose and fovy), not pixels."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from slider_stack.robot import description as D
from slider_stack.robot import render as R
from slider_stack.robot.model import build_model

ROOT = Path(__file__).resolve().parents[2]
POLICY = ROOT / "policies" / "walk.onnx"


def _walk_boxes(view: str, seconds: float) -> tuple[list[tuple[float, float, float, float]], float]:
    """The robot's projected box at every policy step of a walk of the shipped policy at 0.5 m/s (randomised)."""
    from slider_stack.eval.common import policy_env_config
    from slider_stack.sim.track import eval_config
    from slider_stack.learn.runtime import OnnxPolicy
    from slider_stack.sim.core import BatchedEnv

    policy = OnnxPolicy(POLICY)
    cfg = eval_config(policy_env_config(POLICY, policy.metadata), 0.5, 0.0, True, seconds)
    env = BatchedEnv(cfg, [3])
    obs = env.reset()
    data = env.batch.get_data(0)
    mujoco.mj_forward(env.model, data)
    cam = R.FollowCamera(env.model, data, view)
    scene = mujoco.MjvScene(env.model, maxgeom=1000)
    boxes, x0, x = [], float(data.qpos[0]), float(data.qpos[0])
    for _ in range(env.max_steps):
        r = env.step(policy(obs))
        obs = r.obs
        assert not r.terminated[0], "the shipped policy fell: the framing test needs a whole walk"
        data = env.batch.get_data(0)
        mujoco.mj_forward(env.model, data)
        if r.truncated[0]:
            break  # (the env has reset this robot)
        boxes.append(R.robot_box(env.model, data, cam.update(data, env.dt), scene=scene))
        x = float(data.qpos[0])
    return boxes, x - x0


def test_track_camera_keeps_the_whole_robot_large_in_frame() -> None:
    boxes, walked = _walk_boxes("track", 4.0)
    assert walked > 1.0  # it did walk out of where a fixed camera would look
    b = np.array(boxes)
    assert len(b) >= 150
    # torso to both feet (every robot geom's bounding box) inside the 1280x720 frame at every step
    assert b[:, 0].min() > -1 and b[:, 1].max() < 1 and b[:, 2].min() > -1 and b[:, 3].max() < 1, b[[0, -1]]
    height = (b[:, 3] - b[:, 2]) / 2  # share of the frame height
    assert height.min() >= 1 / 3, height.min()
    assert height.max() <= 0.8  # and not cut off by coming too close


def test_top_camera_keeps_the_robot_in_frame() -> None:
    b = np.array(_walk_boxes("top", 2.0)[0])
    assert b[:, 0].min() > -1 and b[:, 1].max() < 1 and b[:, 2].min() > -1 and b[:, 3].max() < 1


def test_projection_matches_mujoco_camera_axes() -> None:
    """A point on the camera's axis projects to the frame centre, one at the top edge of the frustum to y = 1."""
    m = build_model(D.default())
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    cam = R.FollowCamera(m, d, "track")
    g = R.gl_camera(m, d, cam.cam)
    pos, fwd, up = np.array(g.pos), np.array(g.forward), np.array(g.up)
    on_axis = pos + 2.0 * fwd
    top = pos + 2.0 * fwd + 2.0 * np.tan(np.radians(m.vis.global_.fovy) / 2) * up
    uv = R.project(g, np.stack([on_axis, top]), 16 / 9)
    np.testing.assert_allclose(uv, [[0, 0], [0, 1]], atol=1e-4)
    np.testing.assert_allclose(np.array(cam.cam.lookat), d.xpos[1] - [0, 0, cam.drop])


def test_unknown_view_and_size_are_named() -> None:
    m = build_model(D.default())
    d = mujoco.MjData(m)
    with pytest.raises(ValueError, match="unknown view 'side'"):
        R.FollowCamera(m, d, "side")
    with pytest.raises(Exception, match="WIDTHxHEIGHT"):
        R.parse_size("big")
    assert R.parse_size("1280x720") == (1280, 720)


def test_replay_video_renders(tmp_path: Path) -> None:
    """A twin replay renders through the follow camera with the overlay (EGL in a fresh process, as walk does)."""
    m = build_model(D.default())
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    q = np.repeat(d.qpos[None], 6, axis=0)
    q[:, 0] += np.linspace(0, 0.1, 6)  # walks forward 10 cm
    np.save(tmp_path / "qpos.npy", q)
    out = tmp_path / "walk.mp4"
    code = "import sys; from slider_stack.twin.walk import render_replay; render_replay(*sys.argv[1:])"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "qpos.npy"), str(out), "", "track:320x180:0.5"],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    import imageio.v2 as imageio

    frames = [f for f in imageio.get_reader(out)]  # (list() asks its length: inf for ffmpeg)
    assert len(frames) == 6 and frames[0].shape == (180, 320, 3)
    assert frames[0].std() > 10  # a picture, not a blank frame
    assert frames[0][:20, :60].mean() < 60  # the overlay's dark text box in the top-left corner


def test_foot_contacts_standing_and_lifted() -> None:
    m = build_model(D.default())
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    assert R.foot_contacts(m, d) == (True, True)
    d.qpos[2] += 0.05  # the whole robot 5 cm up
    mujoco.mj_forward(m, d)
    assert R.foot_contacts(m, d) == (False, False)


def test_the_sun_follows_the_camera_but_not_the_headlight() -> None:
    m = build_model(D.default())
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[0] = 10.0  # walked 10 m
    mujoco.mj_forward(m, d)
    cam = R.FollowCamera(m, d, "track")
    scene = mujoco.MjvScene(m, maxgeom=1000)
    mujoco.mjv_updateScene(m, d, mujoco.MjvOption(), None, cam.cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
    head = [np.array(scene.lights[i].pos) for i in range(scene.nlight) if scene.lights[i].headlight]
    R.follow_sun(scene, np.array(cam.cam.lookat))
    suns = [scene.lights[i] for i in range(scene.nlight) if not scene.lights[i].headlight]
    assert suns and all(abs(s.pos[0] - cam.cam.lookat[0]) < 1e-5 for s in suns)
    assert all(np.allclose(scene.lights[i].pos, h) for i, h in
               zip([i for i in range(scene.nlight) if scene.lights[i].headlight], head))
