"""`slider model` and `slider view`: export the generated MJCF, look at the model."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from slider_stack import progress
from slider_stack.robot import description as D
from slider_stack.robot.terrain import Terrain


def add_terrain_args(p: argparse.ArgumentParser) -> None:
    """--terrain flat|slope|stairs with its parameters."""
    g = p.add_argument_group("terrain")
    g.add_argument("--terrain", choices=("flat", "slope", "stairs"), default="flat", help="ground (default flat)")
    g.add_argument("--slope-deg", type=float, default=10.0, help="slope peak angle, degrees (default 10)")
    g.add_argument("--step-height", type=float, default=0.03, help="stair step height, m (default 0.03)")
    g.add_argument("--n-steps", type=int, default=3, help="stairs: steps up (and down), default 3")


def terrain_from_args(args: argparse.Namespace) -> Terrain:
    """The Terrain the terrain arguments describe."""
    return Terrain(kind=args.terrain, angle_deg=args.slope_deg, step_height=args.step_height, n_steps=args.n_steps)


def description_from_args(args: argparse.Namespace) -> D.RobotDescription:
    """The robot description named by the global --robot (default: the shipped SLIDER)."""
    path = getattr(args, "robot", None)
    return D.load(path) if path else D.default()


def _model(args: argparse.Namespace) -> int:
    from slider_stack.robot.model import build_xml

    desc = description_from_args(args)
    xml = build_xml(desc, terrain_from_args(args), args.mass_set)
    if args.export in (None, "-"):
        sys.stdout.write(xml)
    else:
        if Path(args.export).is_dir():
            raise ValueError(f"--export {args.export} is a directory; give a file, "
                             f"e.g. {Path(args.export) / 'slider.xml'}")
        Path(args.export).write_text(xml)
        print(f"wrote {args.export} ({desc.name}, mass set {args.mass_set or desc.mass_set}, "
              f"{desc.total_mass(args.mass_set):.2f} kg, terrain {args.terrain})")
    return 0


def _view(args: argparse.Namespace) -> int:
    from slider_stack.robot.model import build_model

    desc = description_from_args(args)
    model = build_model(desc, terrain_from_args(args), args.mass_set)
    if args.video:
        from slider_stack.robot.render import NoRenderBackend, render_standing

        try:
            n = render_standing(model, args.video, seconds=args.seconds,
                                shown=progress.bar(int(args.seconds * 30), f"video {args.video}", unit="frame"))
        except NoRenderBackend as e:
            print(f"slider view: {e}", file=sys.stderr)
            return 2
        print(f"wrote {args.video}: {n} frames of the model standing on its PD (no policy)")
        return 0
    if not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
        print("no display: use `slider view --video out.mp4` to render headless (MUJOCO_GL=egl or osmesa)",
              file=sys.stderr)
        return 2
    import mujoco
    import mujoco.viewer

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.viewer.launch(model, data)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider model` and `slider view`."""
    p = sub.add_parser("model", help="write the generated MuJoCo model (MJCF)",
                       description="Write SLIDER's MJCF, generated from the robot description, for MuJoCo's "
                       "`simulate` or any MJCF tool.")
    p.add_argument("--export", metavar="FILE.xml", help="output file (default: stdout)")
    p.add_argument("--mass-set", choices=("measured", "cad"), help="mass set (default: the description's)")
    add_terrain_args(p)
    p.set_defaults(func=_model)

    v = sub.add_parser("view", help="open the MuJoCo viewer, or render a video headless",
                       description="Interactive MuJoCo viewer of SLIDER standing on its PD. With --video, renders "
                       "offscreen instead (the follow camera, 1280x720); set MUJOCO_GL=egl (a GPU driver or Mesa) "
                       "or MUJOCO_GL=osmesa on a machine without a display.")
    v.add_argument("--video", metavar="OUT.mp4", help="render headless to this file instead of a window")
    v.add_argument("--seconds", type=float, default=3.0, help="video length, s (default 3)")
    v.add_argument("--mass-set", choices=("measured", "cad"), help="mass set (default: the description's)")
    add_terrain_args(v)
    v.set_defaults(func=_view)
