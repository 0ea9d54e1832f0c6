"""`slider walk`: placeholder until the digital twin lands (issue 10): runs the model standing in simulation."""

from __future__ import annotations

import argparse


def _walk(args: argparse.Namespace) -> int:
    import mujoco
    import numpy as np

    from slider_stack.robot.model import build_model

    model = build_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_step(model, data, int(args.seconds / model.opt.timestep))
    print(f"[placeholder] the digital twin is not built yet: SLIDER stood {args.seconds:.0f} s on its PD in "
          f"simulation, torso at z = {data.qpos[2]:.3f} m, x = {data.qpos[0]:+.3f} m; tilt "
          f"{np.degrees(2 * np.arcsin(np.linalg.norm(data.qpos[4:6]))):.2f} deg")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider walk`."""
    p = sub.add_parser("walk", help="walk the shipped policy on the digital twin (the main job)",
                       description="Start the digital twin and the robot's node graph and walk the shipped policy.")
    p.add_argument("--seconds", type=float, default=20.0, help="how long to walk (default 20 s)")
    p.set_defaults(func=_walk)
