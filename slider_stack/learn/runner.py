"""The training runner: SB3 PPO on the batched VecEnv, curriculum, logs, checkpoints, resume, evaluation, export.

A run lives in one folder: ``config.json`` (the resolved config), ``tb/`` (TensorBoard: every reward term and
the curriculum stage), ``checkpoints/latest.zip`` + ``latest_vecnorm.pkl`` (resume), ``state.json`` (wall-clock
so far, evaluations, time to walk), ``evals.jsonl``, ``policy.onnx`` + ``policy.json`` (the exported policy and
its metadata), and for walk ``first_walk.onnx`` (the first checkpoint that met the walking criterion).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.learn.config import TrainConfig
from slider_stack.learn.export import PolicyWeights, to_onnx, weights_from_sb3
from slider_stack.learn.runtime import NumpyPolicy
from slider_stack.learn.widen import load_into, onnx_weights, widen
from slider_stack.policy.spec import spec_from_env
from slider_stack.robot.description import RobotDescription, default


def git_commit() -> str:
    """The current git commit of the checkout (or 'unknown')."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def config_dict(cfg: TrainConfig) -> dict[str, Any]:
    """The resolved config as plain JSON data."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def policy_metadata(cfg: TrainConfig, desc: RobotDescription) -> dict[str, Any]:
    """What a deployed policy needs besides the graph: the policy spec (joint order, action scales, nominal pose,
    trained gains, clock, observation layout) with its flat keys, and the training's gain scales and task."""
    env = cfg.env
    return {
        **spec_from_env(env, desc).to_metadata(),
        "kp_scale": env.action.kp_scale,
        "kd_scale": env.action.kd_scale,
        "task": env.task,
        "observation": "slider_stack.sim.observation (state_frame x history, v_ref, cos/sin clock)",
    }


def make_env(cfg: TrainConfig, desc: RobotDescription | None = None) -> Any:
    """The normalised training VecEnv (SliderVecEnv inside VecNormalize)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from slider_stack.sim.vec_env import SliderVecEnv

    raw = SliderVecEnv(cfg.env, cfg.train.num_envs, cfg.train.seed, desc, cfg.train.nthread)
    return VecNormalize(raw, norm_obs=True, norm_reward=cfg.ppo.norm_reward, clip_obs=cfg.ppo.clip_obs,
                        gamma=cfg.ppo.gamma)


def make_ppo(cfg: TrainConfig, venv: Any, tb_dir: str | None) -> Any:
    """An untrained SB3 PPO for the config."""
    import torch
    from stable_baselines3 import PPO

    p = cfg.ppo
    act = {"elu": torch.nn.ELU, "tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[p.activation]
    return PPO(
        "MlpPolicy", venv, n_steps=p.n_steps, batch_size=p.batch_size, n_epochs=p.n_epochs,
        learning_rate=p.learning_rate, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
        ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm,
        target_kl=p.target_kl or None, seed=cfg.train.seed, device="cpu", tensorboard_log=tb_dir, verbose=0,
        policy_kwargs={"net_arch": {"pi": list(p.net_arch), "vf": list(p.net_arch)}, "activation_fn": act,
                       "log_std_init": p.log_std_init},
    )


def export_policy(model: Any, venv: Any, cfg: TrainConfig, desc: RobotDescription, path: Path) -> PolicyWeights:
    """Write the ONNX policy (with its normalisation and metadata) and return its weights."""
    w = weights_from_sb3(model, venv)
    to_onnx(w, path, policy_metadata(cfg, desc))
    return w


def set_extra_log_std(model: Any, n_joints: int, log_std: float) -> None:
    """Set the action noise (log std) of a PPO policy's outputs after its ``n_joints`` joint actions."""
    import torch

    with torch.no_grad():
        model.policy.log_std[n_joints:].fill_(log_std)


class _State:
    """Mutable run bookkeeping persisted to state.json."""

    def __init__(self, path: Path) -> None:
        self.path = path
        data = json.loads(path.read_text()) if path.is_file() else {}
        self.train_wall_s: float = data.get("train_wall_s", 0.0)
        self.eval_wall_s: float = data.get("eval_wall_s", 0.0)
        self.time_to_walk_s: float | None = data.get("time_to_walk_s")
        self.walk_steps: int | None = data.get("walk_steps")
        self.evals: list[dict[str, Any]] = data.get("evals", [])
        self.commands: list[str] = data.get("commands", [])
        self.init: str | None = data.get("init")  # the checkpoint a fine-tune started from
        self.checkpoints: list[dict[str, Any]] = data.get("checkpoints", [])  # steps and wall-clock of each save

    def save(self) -> None:
        self.path.write_text(json.dumps(self.__dict__ | {"path": str(self.path)}, indent=1))


def init_checkpoint(init: str | Path) -> tuple[Path, Path]:
    """(model .zip, VecNormalize .pkl) of ``init``: a run folder (its latest checkpoint) or a checkpoint .zip."""
    p = Path(init)
    if p.is_dir():
        p = p / "checkpoints" / "latest.zip"
    norm = p.with_name(p.stem + "_vecnorm.pkl")
    if not p.is_file() or p.suffix != ".zip":
        raise FileNotFoundError(f"--init {init}: no checkpoint .zip there (give a run folder or a checkpoint .zip)")
    if not norm.is_file():
        raise FileNotFoundError(f"--init {init}: {norm.name} (its observation normalisation) is missing beside it")
    return p, norm


def train(cfg: TrainConfig, run_dir: str | Path, command: str = "", resume: bool = False,
          desc: RobotDescription | None = None, init: str | Path | None = None) -> dict[str, Any]:
    """Train (or resume) a run in ``run_dir``; returns the run's metadata (also written to policy.json).

    ``init``: start from another run's weights and observation normalisation (a fine-tune); this run's steps,
    curriculum and hyper-parameters start afresh."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize
    from tqdm import tqdm

    from slider_stack.sim.track import track, walking

    torch.set_num_threads(1)
    desc = desc or default()
    run = Path(run_dir)
    ckpt = run / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    state = _State(run / "state.json")
    state.commands.append(command)  # the first is the run's command; resumes follow
    set_random_seed(cfg.train.seed)
    venv = make_env(cfg, desc)
    init_onnx = init is not None and not resume and Path(init).suffix == ".onnx"  # widen an exported policy
    init_files = init_checkpoint(init) if init is not None and not resume and not init_onnx else None
    if init_files is not None:
        if (ckpt / "latest.zip").is_file():
            raise FileExistsError(f"{run} already has a checkpoint: --resume it, or --init into a new folder")
        stats = VecNormalize.load(str(init_files[1]), venv.venv)
        venv.obs_rms, venv.ret_rms = stats.obs_rms, stats.ret_rms
        state.init = str(init_files[0])
    if resume and (ckpt / "latest.zip").is_file():
        venv = VecNormalize.load(str(ckpt / "latest_vecnorm.pkl"), venv.venv)
        model = PPO.load(str(ckpt / "latest.zip"), env=venv, device="cpu", tensorboard_log=str(run / "tb"))
    else:
        if resume:
            raise FileNotFoundError(f"nothing to resume in {run}: no checkpoints/latest.zip")
        model = make_ppo(cfg, venv, str(run / "tb"))
        if init_onnx:
            if (ckpt / "latest.zip").is_file():
                raise FileExistsError(f"{run} already has a checkpoint: --resume it, or --init into a new folder")
            old, old_spec = onnx_weights(str(init))
            load_into(model, venv, widen(old, old_spec, spec_from_env(cfg.env, desc)))
            state.init = str(init)
        if init_files is not None:
            model.set_parameters(str(init_files[0]), exact_match=True, device="cpu")
            if cfg.ppo.reset_log_std is not None:
                with torch.no_grad():
                    model.policy.log_std.fill_(cfg.ppo.reset_log_std)
        if cfg.ppo.extra_log_std is not None:
            set_extra_log_std(model, len(desc.joints), cfg.ppo.extra_log_std)
    (run / "config.json").write_text(json.dumps(config_dict(cfg), indent=1))
    raw_env = venv.venv
    total = cfg.train.steps
    tc = cfg.train

    class Logger(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.sums: dict[str, float] = {}
            self.count = 0
            self.t_mark = time.perf_counter()
            self.next_ckpt = (model.num_timesteps // tc.checkpoint_every + 1) * tc.checkpoint_every \
                if tc.checkpoint_every else None
            self.next_eval = max(tc.eval_after, (model.num_timesteps // tc.eval_every + 1) * tc.eval_every) \
                if tc.eval_every else None
            self.bar = tqdm(total=total, initial=model.num_timesteps, unit="step", unit_scale=True,
                            mininterval=30.0, smoothing=0.1, desc=cfg.train.task)

        def _tick(self) -> None:
            now = time.perf_counter()
            state.train_wall_s += now - self.t_mark
            self.t_mark = now

        def _on_rollout_start(self) -> None:
            stage = cfg.env.stage_at(self.num_timesteps)
            if stage != raw_env.core.stage:
                raw_env.set_stage(stage)

        def _on_step(self) -> bool:
            info = raw_env.last_info
            for k, v in info.items():
                if k.startswith("reward/"):
                    self.sums[k] = self.sums.get(k, 0.0) + float(v.mean())
            self.count += 1
            self.bar.update(raw_env.num_envs)
            return True

        def _on_rollout_end(self) -> None:
            for k, v in self.sums.items():
                self.logger.record(k, v / max(self.count, 1))
            self.logger.record("curriculum/stage", raw_env.core.stage)
            self.logger.record("time/train_wall_s", state.train_wall_s)
            self.sums, self.count = {}, 0
            self._tick()
            n = self.num_timesteps
            if self.next_ckpt is not None and n >= self.next_ckpt:
                self.next_ckpt += tc.checkpoint_every
                save()
            if self.next_eval is not None and n >= self.next_eval:
                self.next_eval += tc.eval_every
                evaluate(n)
            self.t_mark = time.perf_counter()

    def save() -> None:
        model.save(str(ckpt / "latest.zip"))
        venv.save(str(ckpt / "latest_vecnorm.pkl"))
        if not tc.eval_every:  # no checkpoint evaluations to export them: keep each checkpoint's policy
            export_policy(model, venv, cfg, desc, ckpt / f"step_{model.num_timesteps}.onnx")
        state.checkpoints.append({"steps": int(model.num_timesteps), "train_wall_s": state.train_wall_s})
        state.save()

    def evaluate(n: int) -> None:
        t0 = time.perf_counter()
        w = export_policy(model, venv, cfg, desc, ckpt / f"step_{n}.onnx")
        policy = NumpyPolicy(w)
        m = track(policy, 0.5, 0.0, min(tc.eval_screen_episodes, tc.eval_episodes), cfg=cfg.env, desc=desc)
        if walking(m) and tc.eval_screen_episodes < tc.eval_episodes:  # confirm on the full held-out set
            m = track(policy, 0.5, 0.0, tc.eval_episodes, cfg=cfg.env, desc=desc)
        m |= {"steps": n, "train_wall_s": state.train_wall_s, "walking": walking(m)}
        state.evals.append(m)
        with open(run / "evals.jsonl", "a") as f:
            f.write(json.dumps(m) + "\n")
        if m["walking"] and state.time_to_walk_s is None:
            state.time_to_walk_s, state.walk_steps = state.train_wall_s, n
            (run / "first_walk.onnx").write_bytes((ckpt / f"step_{n}.onnx").read_bytes())
        state.eval_wall_s += time.perf_counter() - t0
        state.save()
        tqdm.write(f"eval @ {n}: fall {m['fall_rate']:.2f} success {m['success_rate']:.2f} "
                   f"vx {m['mean_vx_mps']:.3f} err {m['mean_vx_err_mps']:.3f} wall {state.train_wall_s:.0f}s")

    cb = Logger()
    remaining = max(total - model.num_timesteps, 0)
    t_start = time.perf_counter()
    model.learn(remaining, callback=cb, reset_num_timesteps=not resume, tb_log_name="ppo",
                progress_bar=False)
    cb._tick()
    cb.bar.close()
    save()
    export_policy(model, venv, cfg, desc, run / "policy.onnx")
    meta = {
        "command": command, "config": config_dict(cfg), "seed": cfg.train.seed, "steps": int(model.num_timesteps),
        "train_wall_s": state.train_wall_s, "eval_wall_s": state.eval_wall_s,
        "session_wall_s": time.perf_counter() - t_start, "time_to_walk_s": state.time_to_walk_s,
        "walk_steps": state.walk_steps, "evals": state.evals, "git_commit": git_commit(), "init": state.init,
        "torch_threads": torch.get_num_threads(),
    }
    (run / "policy.json").write_text(json.dumps(meta, indent=1))
    return meta


def mean_return(policy: Any, cfg: TrainConfig, episodes: int, seed: int) -> float:
    """Mean undiscounted return of ``policy`` (obs -> action) over one episode each of ``episodes`` robots."""
    from slider_stack.sim.core import BatchedEnv

    env = BatchedEnv(cfg.env, [seed + i for i in range(episodes)])
    obs = env.reset()
    ret, alive = np.zeros(episodes), np.ones(episodes, bool)
    for _ in range(env.max_steps):
        r = env.step(policy(obs))
        ret += np.where(alive, r.reward, 0.0)
        alive &= ~(r.terminated | r.truncated)
        obs = r.obs
        if not alive.any():
            break
    return float(ret.mean())
