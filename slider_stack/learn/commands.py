"""`slider train` and `slider play`: train a policy with SB3 PPO on the batched env; run a policy in simulation."""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import replace
from pathlib import Path

from slider_stack import progress
import numpy as np

from slider_stack.extras import require
from slider_stack.learn import config as C
from slider_stack.learn.runner import train
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.progress import add_quiet_argument
from slider_stack.robot.commands import description_from_args
from slider_stack.robot.video_options import add_video_arguments


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider train` and `slider play`."""
    p = sub.add_parser("train", help="train a policy (SB3 PPO on the batched env)",
                       description="Train a policy with Stable-Baselines3 PPO on the batched SLIDER env: config in "
                       "a TOML file (default learn/configs/<task>.toml), TensorBoard logs with every reward term, "
                       "checkpoints, resume, evaluation of checkpoints against the walking criterion, ONNX export.")
    p.add_argument("--task", choices=("walk", "jump", "climb", "adaptive"), default="walk",
                   help="task (default walk; adaptive: issue 21, step frequency and stiffness as actions)")
    p.add_argument("--config", metavar="FILE", help="training config TOML (default: the shipped one for the task)")
    p.add_argument("--steps", type=int, help="total env steps (overrides the config)")
    p.add_argument("--seed", type=int, help="seed (overrides the config)")
    p.add_argument("--run-dir", metavar="DIR", help="run folder (default runs/<task>-<seed>)")
    p.add_argument("--resume", metavar="RUN", help="resume the run in folder RUN from its latest checkpoint")
    p.add_argument("--init", metavar="RUN|ZIP", help="start a new run (this config, its curriculum from step 0) from "
                   "the weights and observation normalisation of another run's latest checkpoint (a run folder) "
                   "or of a checkpoint .zip with its _vecnorm.pkl beside it: fine-tunes (climb from walk); or from an "
                   "exported .onnx policy whose inputs and outputs this config's extends (learn.widen: an adaptive "
                   "policy that starts as the walking one)")
    p.set_defaults(func=_train)

    q = sub.add_parser("play", help="run a policy in the simulator (headless video optional)",
                       description="Run an ONNX policy in the simulator at a reference velocity; print distance, "
                       "mean velocity error and falls. --video writes an MP4 rendered headless (MUJOCO_GL=egl or "
                       "osmesa) from a camera that follows the robot, 1280x720 by default; --overlay adds the "
                       "commanded and measured speed and the foot contacts. Example: MUJOCO_GL=egl slider play "
                       "--policy policies/walk.onnx --seconds 4 --video walk.mp4 --overlay")
    q.add_argument("--policy", required=True, metavar="FILE", help="ONNX policy (e.g. policies/walk.onnx)")
    q.add_argument("--vx", type=float, default=0.5, help="reference forward velocity m/s (default 0.5)")
    q.add_argument("--vy", type=float, default=0.0, help="reference lateral velocity m/s (default 0)")
    q.add_argument("--seconds", type=float, default=20.0, help="duration s (default 20)")
    q.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    q.add_argument("--no-randomise", action="store_true", help="switch domain randomisation off")
    q.add_argument("--video", metavar="OUT.mp4", help="also write an MP4 (set MUJOCO_GL=egl or osmesa headless)")
    add_video_arguments(q)
    add_quiet_argument(q)
    q.set_defaults(func=_play)


def _train(args: argparse.Namespace) -> int:
    require("train")

    run_dir = args.resume
    if args.resume and args.init:
        raise SystemExit("--resume continues a run, --init starts one from another's weights: give one")
    cfg = C.load(args.config, args.task)
    if cfg.train.task != args.task:
        raise SystemExit(f"--task {args.task} but the config is for {cfg.train.task}")
    changes = {}
    if args.steps is not None:
        changes["steps"] = args.steps
    if args.seed is not None:
        changes["seed"] = args.seed
    cfg = replace(cfg, train=replace(cfg.train, **changes))
    run_dir = run_dir or args.run_dir or f"runs/{args.task}-{cfg.train.seed}"
    command = "slider " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    meta = train(cfg, Path(run_dir), command=command, resume=bool(args.resume), desc=description_from_args(args),
                 init=args.init)
    print(f"run {run_dir}: {meta['steps']} steps in {meta['train_wall_s']:.0f} s; "
          f"time to walk {meta['time_to_walk_s']}; policy {run_dir}/policy.onnx")
    return 0


def _play(args: argparse.Namespace) -> int:
    require("sim")

    from slider_stack.sim.track import eval_config
    from slider_stack.sim.core import BatchedEnv

    policy = OnnxPolicy(args.policy)
    cfg = eval_config(None, args.vx, args.vy, not args.no_randomise, args.seconds)
    env = BatchedEnv(cfg, [args.seed], description_from_args(args))
    obs = env.reset()
    frames: list[float] = []
    video, every = None, 1
    if args.video:
        import mujoco

        from slider_stack.robot.render import Overlay, VideoWriter

        every = max(1, round(1 / (30 * env.dt)))  # about 30 frames/s of the policy's steps
        data = env.batch.get_data(0)
        mujoco.mj_forward(env.model, data)
        video = VideoWriter(env.model, data, args.video, 1 / (every * env.dt), args.camera, *args.size,
                            Overlay((args.vx, args.vy)) if args.overlay else None,
                            progress.bar(-(-env.max_steps // every), f"video {Path(args.video).name}", unit="frame"))
    x0 = float(env.qpos[0, 0])
    errs, fell = [], False
    for k in range(env.max_steps):
        r = env.step(policy(obs))
        obs = r.obs
        v = env.reward_inputs_last.linvel[0]
        errs.append(float(np.hypot(v[0] - args.vx, v[1] - args.vy)))
        if video is not None and k % every == 0:
            import mujoco

            data = env.batch.get_data(0)
            mujoco.mj_forward(env.model, data)
            video.frame(data)
        if r.terminated[0]:
            fell = True
            break
        if r.truncated[0]:
            break
        frames.append(float(env.qpos[0, 0]))
    dist = (frames[-1] if frames else x0) - x0
    if video is not None:
        video.close()
    print(f"distance {dist:.2f} m in {len(errs) * env.dt:.1f} s; mean velocity error {np.mean(errs):.3f} m/s; "
          f"falls {int(fell)}" + (f"; video {args.video}" if args.video else ""))
    return 0
