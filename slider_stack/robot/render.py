"""Headless rendering to video, with a clear message where no OpenGL backend is available."""

from __future__ import annotations

import os
from typing import Callable

import mujoco
import numpy as np


class NoRenderBackend(RuntimeError):
    """No OpenGL context could be created for offscreen rendering."""


def make_renderer(model: mujoco.MjModel, width: int = 640, height: int = 384) -> mujoco.Renderer:
    """An offscreen renderer; tries EGL then OSMesa when MUJOCO_GL is not set."""
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # the GL backends raise a variety of errors
        raise NoRenderBackend(
            f"could not create an OpenGL context ({e}). Set MUJOCO_GL=egl (GPU driver) or MUJOCO_GL=osmesa "
            "(apt install libosmesa6) and try again."
        ) from e


def render_video(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    path: str,
    seconds: float,
    advance: Callable[[], None],
    fps: int = 30,
    camera: str = "track",
) -> int:
    """Render ``seconds`` of simulation to ``path``; ``advance()`` moves the simulation on by 1/fps s."""
    import imageio.v2 as imageio

    renderer = make_renderer(model)
    frames = int(seconds * fps)
    with imageio.get_writer(path, fps=fps) as writer:
        for _ in range(frames):
            advance()
            renderer.update_scene(data, camera=camera)
            writer.append_data(np.asarray(renderer.render()))
    renderer.close()
    return frames


def render_standing(model: mujoco.MjModel, path: str, seconds: float = 3.0, fps: int = 30) -> int:
    """Render the model standing on its PD actuators from the 'stand' keyframe."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    n = max(1, int(round(1.0 / (fps * model.opt.timestep))))

    def advance() -> None:
        mujoco.mj_step(model, data, n)

    return render_video(model, data, path, seconds, advance, fps)
