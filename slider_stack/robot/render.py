"""Headless videos a person can read: a camera that follows the torso, 1280x720, optional speed/contact overlays.

``FollowCamera`` is a MuJoCo free camera whose lookat follows the torso (low-passed, so the gait's bob does not
shake the picture) from the side-front, at the distance where the robot fills ``fill`` of the frame height
(from the robot's own height and the model's fovy); ``fixed`` keeps the start point in view, ``top`` looks down.
``VideoWriter`` takes one frame per call from any loop (the simulator's steps, a twin replay); ``robot_box``
projects the robot's geoms through MuJoCo's own camera (``mjv_updateScene``, no OpenGL), which is what the
tests check the framing with. Rendering needs an OpenGL backend: MUJOCO_GL=egl (also Mesa's software EGL) or
osmesa.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from slider_stack.robot.video_options import HEIGHT, VIEWS, WIDTH, parse_size  # noqa: F401 (re-exported)

TORSO_BODY = "base_link"
FOOT_BODIES = ("right_foot", "left_foot")
SHADOW_MAP = 1024  # shadow map size (px)
SHADOW_CLIP = 0.25  # the directional light's shadow box, in model extents (4 m each way for SLIDER's model)
CONTACT_GAP_M = 0.005  # a foot this close to the ground counts as on it (the overlay's lamps)


class NoRenderBackend(RuntimeError):
    """No OpenGL context could be created for offscreen rendering."""


def make_renderer(model: mujoco.MjModel, width: int = WIDTH, height: int = HEIGHT) -> mujoco.Renderer:
    """An offscreen renderer of ``width`` x ``height``; NoRenderBackend with the fix where GL is missing.

    Sets the model's visual settings it needs (they do not change the physics): an offscreen buffer of the size,
    a 1024 shadow map, which keeps the feet's shadows at a third of the 4096 map's cost in software GL, and no
    multisampling (at 1280x720 the robot reads as well without it, at less than half the cost in software GL)."""
    if model.vis.global_.offwidth < width or model.vis.global_.offheight < height:
        model.vis.global_.offwidth, model.vis.global_.offheight = max(width, 1), max(height, 1)
    model.vis.quality.shadowsize = min(model.vis.quality.shadowsize, SHADOW_MAP)
    model.vis.quality.offsamples = 0
    # the sun's shadow box at a quarter of MuJoCo's default, moved with the robot (follow_sun): the default
    # leaves black bands on the far floor (its shadow map stretched to the horizon)
    model.vis.map.shadowclip = min(model.vis.map.shadowclip, SHADOW_CLIP)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # the GL backends raise a variety of errors
        raise NoRenderBackend(
            f"could not create an OpenGL context ({e}). Set MUJOCO_GL=egl (GPU driver or Mesa) or "
            "MUJOCO_GL=osmesa (apt install libosmesa6) and try again."
        ) from e


def robot_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the robot's geoms (every geom not on the world body: floor and terrain excluded)."""
    return np.flatnonzero(model.geom_bodyid != 0)


def robot_points(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray | None = None) -> np.ndarray:
    """(8 k, 3) world corners of the oriented bounding boxes of the robot's geoms (the whole robot's outline)."""
    geoms = robot_geoms(model) if geoms is None else geoms
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    aabb = model.geom_aabb[geoms]  # (k, 6): centre (local) and half sizes
    local = aabb[:, None, :3] + signs[None] * aabb[:, None, 3:]  # (k, 8, 3)
    rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
    world = np.einsum("kij,knj->kni", rot, local) + data.geom_xpos[geoms][:, None]
    return world.reshape(-1, 3)


def robot_height(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Height (m) of the robot's outline in ``data``."""
    z = robot_points(model, data)[:, 2]
    return float(z.max() - z.min())


@dataclass(frozen=True)
class View:
    """How a camera looks at the robot: angles (deg, MuJoCo's free camera), share of the frame height it fills."""

    azimuth: float = 125.0  # from the robot's right-front (it walks +x): side-on enough to see the legs swing
    elevation: float = -12.0
    fill: float = 0.5
    follow: bool = True
    smooth_s: float = 0.3  # lookat low-pass time constant


PRESETS = {
    "track": View(),
    "fixed": View(fill=0.3, follow=False, azimuth=105.0, elevation=-8.0),
    "top": View(azimuth=90.0, elevation=-89.0, fill=0.5),
}


class FollowCamera:
    """A free camera aimed at the robot's middle, following the torso; ``update(data, dt)`` each frame."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, view: str | View = "track",
                 body: str = TORSO_BODY) -> None:
        if isinstance(view, str):
            if view not in PRESETS:
                raise ValueError(f"camera: unknown view {view!r}; choose one of {', '.join(VIEWS)}")
            view = PRESETS[view]
        if not 0 < view.fill <= 1:
            raise ValueError(f"camera fill must be in (0, 1], got {view.fill}")
        self.model, self.view = model, view
        self.body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if self.body < 0:
            raise ValueError(f"camera: no body {body!r} in the model")
        mujoco.mj_forward(model, data)
        pts = robot_points(model, data)
        height = float(np.ptp(pts[:, 2]))
        middle = 0.5 * (pts[:, 2].max() + pts[:, 2].min())
        self.drop = float(data.xpos[self.body, 2] - middle)  # the torso sits this far above the robot's middle
        half = math.tan(math.radians(model.vis.global_.fovy) / 2)
        # seen from elevation e, the robot's height appears as h cos(e) (from above: its length, about h / 2)
        apparent = height * max(abs(math.cos(math.radians(view.elevation))), 0.5)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.azimuth, self.cam.elevation = view.azimuth, view.elevation
        self.cam.distance = apparent / (view.fill * 2 * half)
        self.lookat = self._target(data)
        self.cam.lookat[:] = self.lookat

    def _target(self, data: mujoco.MjData) -> np.ndarray:
        return data.xpos[self.body] - np.array([0.0, 0.0, self.drop])

    def update(self, data: mujoco.MjData, dt: float) -> mujoco.MjvCamera:
        """Move the lookat towards the torso (first order, ``smooth_s``); the camera to render with."""
        if self.view.follow:
            a = 1.0 - math.exp(-dt / self.view.smooth_s) if self.view.smooth_s > 0 else 1.0
            self.lookat = self.lookat + a * (self._target(data) - self.lookat)
            self.cam.lookat[:] = self.lookat
        return self.cam


def gl_camera(model: mujoco.MjModel, data: mujoco.MjData, cam: mujoco.MjvCamera,
              scene: mujoco.MjvScene | None = None) -> mujoco.MjvGLCamera:
    """MuJoCo's own eye for ``cam`` (position, axes, frustum) from ``mjv_updateScene``; needs no OpenGL.

    The scene holds two eyes ipd apart; a mono render uses their average, as this does."""
    scene = scene or mujoco.MjvScene(model, maxgeom=1000)
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
    return mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])


def project(glcam: mujoco.MjvGLCamera, points: np.ndarray, aspect: float) -> np.ndarray:
    """(n, 2) normalised image coordinates (x right, y up; the frame is [-1, 1]^2) of world ``points``.

    The frustum is MuJoCo's: its near plane spans frustum_bottom..top vertically and, where frustum_width is 0
    (mjv_updateScene leaves it so), ``aspect`` times the vertical half-span horizontally, as mjr_render does."""
    fwd, up = np.array(glcam.forward), np.array(glcam.up)
    right = np.cross(fwd, up)
    rel = points - np.array(glcam.pos)
    z = rel @ fwd
    if np.any(z <= glcam.frustum_near):
        return np.full((len(points), 2), np.inf)  # behind the near plane: not in the frame
    near, bottom, top = glcam.frustum_near, glcam.frustum_bottom, glcam.frustum_top
    half_h = (top - bottom) / 2
    half_w = glcam.frustum_width or aspect * half_h
    y = (rel @ up) * near / z
    x = (rel @ right) * near / z
    return np.stack([(x - glcam.frustum_center) / half_w, (y - (top + bottom) / 2) / half_h], axis=1)


def robot_box(model: mujoco.MjModel, data: mujoco.MjData, cam: mujoco.MjvCamera, width: int = WIDTH,
              height: int = HEIGHT, scene: mujoco.MjvScene | None = None) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the robot's outline in normalised image coordinates ([-1, 1] = frame)."""
    uv = project(gl_camera(model, data, cam, scene), robot_points(model, data), width / height)
    return float(uv[:, 0].min()), float(uv[:, 0].max()), float(uv[:, 1].min()), float(uv[:, 1].max())


def foot_contacts(model: mujoco.MjModel, data: mujoco.MjData, feet: Sequence[str] = FOOT_BODIES,
                  within: float = CONTACT_GAP_M) -> tuple[bool, ...]:
    """Whether each foot body is on the ground or terrain: a foot geom within ``within`` m of a world geom.

    A distance, not ``data.contact``: a trajectory replayed on the nominal model (a randomised one walked it)
    may leave a standing foot a millimetre above the floor."""
    world = np.flatnonzero(model.geom_bodyid == 0)
    out = []
    for f in feet:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f)
        geoms = np.flatnonzero(model.geom_bodyid == b)
        out.append(any(mujoco.mj_geomDistance(model, data, int(g), int(w), within, None) < within
                       for g in geoms for w in world))
    return tuple(out)


@dataclass
class Overlay:
    """What the overlay shows: the commanded velocity (m/s) and whether to show contacts."""

    command: tuple[float, float] | None = None
    contacts: bool = True


def draw_overlay(frame: np.ndarray, t: float, command: tuple[float, float] | None, measured: np.ndarray | None,
                 contacts: tuple[bool, ...] | None) -> np.ndarray:
    """Text and foot-contact lamps drawn on an RGB frame (PIL, matplotlib's dependency)."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    size = max(12, frame.shape[0] // 30)
    try:
        font: Any = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: one fixed size
        font = ImageFont.load_default()
    lines = [f"t {t:5.2f} s"]
    if command is not None:
        lines.append(f"commanded  vx {command[0]:+.2f}  vy {command[1]:+.2f} m/s")
    if measured is not None:
        lines.append(f"measured   vx {measured[0]:+.2f}  vy {measured[1]:+.2f} m/s")
    pad = size // 2
    draw.rectangle([0, 0, int(size * 17), pad * 2 + len(lines) * int(size * 1.25)], fill=(0, 0, 0))
    for i, s in enumerate(lines):
        draw.text((pad, pad + i * int(size * 1.25)), s, fill=(255, 255, 255), font=font)
    if contacts is not None:
        for i, (name, on) in enumerate(zip(("R", "L"), contacts)):
            x0 = frame.shape[1] - (len(contacts) - i) * size * 3
            box = [x0, pad, x0 + size * 2, pad + size * 2]
            draw.rectangle(box, fill=(40, 200, 60) if on else (70, 70, 70), outline=(255, 255, 255))
            draw.text((x0 + size * 0.6, pad + size * 0.4), name, fill=(255, 255, 255), font=font)
    return np.asarray(img)


def follow_sun(scene: mujoco.MjvScene, lookat: np.ndarray) -> None:
    """Put the directional lights above ``lookat``: their shadow box is centred on the light, so a fixed sun
    loses the robot's shadows (and draws black bands on the floor) once it has walked a few metres away."""
    for i in range(scene.nlight):
        light = scene.lights[i]
        if light.type == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL and not light.headlight:
            light.pos[:2] = lookat[:2]


class Panel:
    """One view of one robot: its follow camera and the overlay's state (speed measured from the torso's motion,
    so a replayed trajectory has it too)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, view: str, overlay: Overlay | None,
                 label: str = "") -> None:
        self.model, self.overlay, self.label = model, overlay, label
        self.camera = FollowCamera(model, data, view)
        self.frames = 0
        self._last: np.ndarray | None = None
        self._vel = np.zeros(2)

    def render(self, renderer: mujoco.Renderer, data: mujoco.MjData, dt: float,
               command: tuple[float, float] | None = None) -> np.ndarray:
        """The next frame of ``data`` (kinematics computed: after mj_step or mj_forward)."""
        cam = self.camera.update(data, dt)
        renderer.update_scene(data, camera=cam)
        follow_sun(renderer.scene, np.array(cam.lookat))
        img = np.asarray(renderer.render())
        if self.overlay is not None:
            pos = data.xpos[self.camera.body, :2].copy()
            if self._last is not None:
                self._vel += (1.0 - math.exp(-dt / 0.5)) * ((pos - self._last) / dt - self._vel)
            self._last = pos
            contacts = foot_contacts(self.model, data) if self.overlay.contacts else None
            img = draw_overlay(img, self.frames * dt, command or self.overlay.command,
                               self._vel if self.frames else None, contacts)
        if self.label:
            img = draw_label(img, self.label)
        self.frames += 1
        return img


def draw_label(frame: np.ndarray, text: str) -> np.ndarray:
    """A caption along the bottom of a frame."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    size = max(12, frame.shape[0] // 28)
    try:
        font: Any = ImageFont.load_default(size=size)
    except TypeError:
        font = ImageFont.load_default()
    y = frame.shape[0] - int(size * 1.8)
    draw.rectangle([0, y, frame.shape[1], frame.shape[0]], fill=(0, 0, 0))
    draw.text((size // 2, y + size // 3), text, fill=(255, 255, 255), font=font)
    return np.asarray(img)


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


class VideoWriter:
    """An MP4 written one frame per ``frame(data)`` call, through a FollowCamera (a context manager); ``shown``,
    a progress bar (update(), close()), counts the frames."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, path: str, fps: float, view: str = "track",
                 width: int = WIDTH, height: int = HEIGHT, overlay: Overlay | None = None,
                 shown: Any = None) -> None:
        import imageio.v2 as imageio

        if width < 16 or height < 16:
            raise ValueError(f"video size must be at least 16x16, got {width}x{height}")
        self.fps = float(fps)
        self.panel = Panel(model, data, view, overlay)
        self.renderer = make_renderer(model, width, height)
        # yuv420p needs even sizes only; x264's veryfast preset: half the encoding time, a smaller file
        self.writer = imageio.get_writer(path, fps=self.fps, macro_block_size=2,
                                         ffmpeg_params=["-preset", "veryfast"])
        self.frames = 0
        self.shown = shown or _NoBar()  # a progress bar from the caller (slider_stack.progress.bar)

    @property
    def camera(self) -> FollowCamera:
        return self.panel.camera

    def frame(self, data: mujoco.MjData, command: tuple[float, float] | None = None) -> None:
        """Render ``data`` (kinematics computed: after mj_step or mj_forward) as the next frame."""
        self.append(self.panel.render(self.renderer, data, 1.0 / self.fps, command))

    def append(self, img: np.ndarray) -> None:
        """Write a finished frame."""
        self.writer.append_data(img)
        self.frames += 1
        self.shown.update()

    def close(self) -> None:
        self.shown.close()
        self.writer.close()
        self.renderer.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def side_by_side(model: mujoco.MjModel, left: np.ndarray, right: np.ndarray, path: str, fps: float = 30.0,
                 labels: tuple[str, str] = ("simulator", "digital twin"), view: str = "track", width: int = WIDTH,
                 height: int = HEIGHT, overlay: Overlay | None = None, shown: Any = None) -> int:
    """Two qpos trajectories (T, nq) at ``fps`` rendered next to each other (each panel width/2 x height), each
    through its own follow camera; the shorter one holds its last pose. Returns the frames written."""
    left, right = np.atleast_2d(left), np.atleast_2d(right)
    if left.shape[1] != model.nq or right.shape[1] != model.nq:
        raise ValueError(f"side_by_side: trajectories must be (T, {model.nq}), got {left.shape} and {right.shape}")
    half = (width // 2) // 2 * 2  # even, for the encoder
    datas = [mujoco.MjData(model) for _ in range(2)]
    for d, q in zip(datas, (left, right)):
        d.qpos[:] = q[0]
        mujoco.mj_forward(model, d)
    n = max(len(left), len(right))
    with VideoWriter(model, datas[0], path, fps, view, 2 * half, height, None, shown) as video:
        renderer = make_renderer(model, half, height)
        panels = [Panel(model, d, view, overlay, label) for d, label in zip(datas, labels)]
        try:
            for k in range(n):
                imgs = []
                for d, q, panel in zip(datas, (left, right), panels):
                    d.qpos[:] = q[min(k, len(q) - 1)]
                    mujoco.mj_forward(model, d)
                    imgs.append(panel.render(renderer, d, 1.0 / fps))
                video.append(np.concatenate(imgs, axis=1))
        finally:
            renderer.close()
    return n


def render_video(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    path: str,
    seconds: float,
    advance: Callable[[], None],
    fps: int = 30,
    camera: str = "track",
    width: int = WIDTH,
    height: int = HEIGHT,
    overlay: Overlay | None = None,
    shown: Any = None,
) -> int:
    """Render ``seconds`` of simulation to ``path``; ``advance()`` moves the simulation on by 1/fps s."""
    frames = int(seconds * fps)
    with VideoWriter(model, data, path, fps, camera, width, height, overlay, shown) as video:
        for _ in range(frames):
            advance()
            video.frame(data)
    return frames


def render_standing(model: mujoco.MjModel, path: str, seconds: float = 3.0, fps: int = 30,
                    camera: str = "track", shown: Any = None) -> int:
    """Render the model standing on its PD actuators from the 'stand' keyframe."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    n = max(1, int(round(1.0 / (fps * model.opt.timestep))))

    def advance() -> None:
        mujoco.mj_step(model, data, n)

    return render_video(model, data, path, seconds, advance, fps, camera, shown=shown)
