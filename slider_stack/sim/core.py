"""The batched environment core: N SLIDERs on one ``mujoco.batch.Batch``, observation/reward/resets in numpy.

``BatchedEnv.reset()`` -> obs (N, D); ``BatchedEnv.step(actions (N, 10))`` -> ``StepResult`` (obs, reward,
terminated, truncated, info). Finished robots are reset inside ``step`` (auto-reset); the observation they ended
with is in ``StepResult.terminal_obs``. Robot i draws every random number from its own generator seeded
``seeds[i]``, so robot i of a batch and a one-robot env seeded ``seeds[i]`` make identical transitions.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from typing import Sequence

import mujoco
import mujoco.batch
import numpy as np

from slider_stack.kinematics.quaternion import quat_to_matrix
from slider_stack.kinematics.transmission import encoder_velocity_limits
from slider_stack.policy.core import PolicyCore, scaled_gains
from slider_stack.policy.spec import spec_from_env
from slider_stack.robot.description import RobotDescription, default
from slider_stack.robot.model import build_model, index
from slider_stack.robot.terrain import Terrain
from slider_stack.sim import observation as O
from slider_stack.sim.config import EnvConfig, Stage
from slider_stack.sim.randomise import EpisodeParams, nominal_params, randomise, stack
from slider_stack.sim.reward import RewardInputs, reward

ROOT_QPOS = slice(0, 7)
# the model fields domain randomisation writes per robot
SIM_MODEL_FIELDS = ("body_mass", "geom_friction", "actuator_gainprm", "actuator_biasprm", "actuator_forcerange")


@dataclass(frozen=True)
class StepResult:
    """One policy step of N robots; ``info`` maps names to (N,) arrays (``reward/<term>`` for every term)."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    terminal_obs: np.ndarray  # (N, D) the observation each robot ended with (= obs where not done)
    info: dict[str, np.ndarray]


def mixed_terrains(stage: Stage, n: int) -> tuple[Terrain, ...]:
    """Per-robot courses of a ``mixed`` stage: even robots on slopes, odd on stairs, difficulty spread evenly
    over (0, max] so every level up to the stage's maxima is trained at once; an ``all`` stage puts every third
    robot on flat ground (robots 0, 3, 6, ...) and spreads the others so."""
    kinds = ("flat", "slope", "stairs") if stage.terrain == "all" else ("slope", "stairs")
    k = len(kinds)
    count = max(1, (n + k - 1) // k)
    out = []
    for i in range(n):
        u = (i // k + 1) / count
        kind = kinds[i % k]
        if kind == "slope":
            out.append(Terrain(kind="slope", angle_deg=round(stage.slope_deg * u, 3), start_x=1.0))
        elif kind == "stairs":
            out.append(Terrain(kind="stairs", step_height=round(stage.step_height * u, 4), start_x=1.0))
        else:
            out.append(Terrain(start_x=1.0))
    return tuple(out)


def terrain_for(cfg: EnvConfig, stage: int) -> Terrain:
    """The terrain of a curriculum stage (flat unless the stage names a slope or stairs)."""
    s = cfg.stages[stage]
    if s.terrain == "slope":
        return Terrain(kind="slope", angle_deg=s.slope_deg, start_x=1.0)
    if s.terrain == "stairs":
        return Terrain(kind="stairs", step_height=s.step_height, start_x=1.0)
    return Terrain()


class BatchedEnv:
    """N robots stepped together; see the module docstring. ``nthread`` threads step the physics."""

    def __init__(
        self,
        cfg: EnvConfig,
        seeds: Sequence[int],
        desc: RobotDescription | None = None,
        nthread: int = 1,
        stage: int = 0,
        terrains: Sequence[Terrain] | None = None,
    ) -> None:
        if len(seeds) < 1:
            raise ValueError("seeds: give one seed per robot (at least one)")
        # terrains: one per robot (evaluation sweeps); they replace the curriculum's terrain. Each robot then
        # runs on its own MjModel (Batch.set_models), so every terrain must have the same number of geoms.
        self.sim_terrains = None if terrains is None else tuple(terrains)
        if self.sim_terrains is not None and len(self.sim_terrains) != len(seeds):
            raise ValueError(f"terrains: give one per robot ({len(seeds)}), got {len(self.sim_terrains)}")
        self.cfg = cfg
        self.desc = desc or default()
        self.num_envs = len(seeds)
        self.nthread = nthread
        self.seeds = [int(s) for s in seeds]
        self.rngs = [np.random.default_rng(s) for s in self.seeds]
        self.substeps = self.desc.substeps
        if cfg.randomisation.latency_substeps >= 2 * self.substeps:
            raise ValueError(f"randomisation.latency_substeps must be < {2 * self.substeps} (two policy steps), "
                             f"got {cfg.randomisation.latency_substeps}")
        self.dt = self.desc.physics_dt * self.substeps
        self.max_steps = int(round(cfg.episode_s / self.dt))
        self.nominal = np.array(self.desc.nominal_pose)
        # the AK replies saturate at each model's velocity range (a slide reads at most 0.36 m/s): the policy sees
        # joint speeds as the robot's encoders report them
        self.joint_vel_limit = encoder_velocity_limits(self.desc)
        groups = [j.group for j in self.desc.joints]
        self.slide_mask = np.array([g == "slide" for g in groups])
        self.lower, self.upper = np.array(self.desc.joint_lower), np.array(self.desc.joint_upper)
        # the deployed policy's own observation and decode (no ONNX here: SB3 supplies the actions)
        self.policy_spec = spec_from_env(cfg, self.desc)
        self.policy_core = PolicyCore(self.policy_spec)
        self.obs_size = self.policy_spec.obs_size
        self.action_size = self.policy_spec.action_size
        self.chooses_frequency = self.policy_core.frequency_out is not None
        self.chooses_stiffness = self.policy_core.factor_of_joint is not None
        self.stage = -1
        self.robot_terrains: tuple[Terrain, ...] | None = None  # one per robot, or None: all on self.terrain
        self.set_stage(stage)

    # ------------------------------------------------------------------------------------------------ setup
    def set_stage(self, stage: int) -> None:
        """Switch curriculum stage; a new terrain rebuilds the batch (and resets every robot)."""
        if not 0 <= stage < len(self.cfg.stages):
            raise ValueError(f"stage must be in [0, {len(self.cfg.stages)}), got {stage}")
        robot_terrains = self.sim_terrains
        if robot_terrains is None and self.cfg.stages[stage].terrain in ("mixed", "all"):
            robot_terrains = mixed_terrains(self.cfg.stages[stage], self.num_envs)
        new_terrain = terrain_for(self.cfg, stage) if robot_terrains is None else robot_terrains[0]
        rebuild = self.stage < 0 or new_terrain != self.terrain or robot_terrains != self.robot_terrains
        self.stage = stage
        if rebuild:
            self.terrain = new_terrain
            self.robot_terrains = robot_terrains
            self._build()

    def _build(self) -> None:
        m = self._scaled_model(self.terrain)
        ix = index(m, self.desc)
        self.model, self.ix = m, ix
        self.batch = mujoco.batch.Batch(m, nsim=self.num_envs, nthread=self.nthread)
        b = self.batch
        self.sim_models: list[mujoco.MjModel] | None = None
        if self.robot_terrains is not None:
            built = {t: self._scaled_model(t) for t in set(self.robot_terrains)}
            if len({mm.ngeom for mm in built.values()}) > 1:
                raise ValueError("terrains of one batch must have the same number of geoms: give every terrain "
                                 "one n_steps")
            # one model each: randomisation writes robot i's parameters into its own model
            self.sim_models = [copy.copy(built[t]) for t in self.robot_terrains]
            b.set_models(self.sim_models)
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.sensordata, self.act_force = b.bind("sensordata"), b.bind("actuator_force")
        self.cvel, self.site_xpos, self.subtree_com = b.bind("cvel"), b.bind("site_xpos"), b.bind("subtree_com")
        self.key_stand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "stand")
        self._adr = {n: (m.sensor(n).adr[0], m.sensor(n).dim[0]) for n in ("imu_acc", "right_foot_touch",
                                                                          "left_foot_touch")}
        self.pad_geoms = ix.pad_geoms.ravel()
        self.nominal_params = nominal_params(m, ix.actuator)
        self.randomised = self.cfg.randomisation.enabled
        if self.chooses_stiffness and not self.randomised and self.sim_models is None:
            self._gain, self._bias = self._model_field("actuator_gainprm"), self._model_field("actuator_biasprm")
        if self.randomised:
            self._mass, self._friction, self._gain, self._bias, self._force = (
                self._model_field(f) for f in SIM_MODEL_FIELDS)
        self.foot_root = m.body_rootid[ix.foot_bodies]
        n = self.num_envs
        self.t = np.zeros(n, dtype=np.int64)
        self.v_ref = np.zeros((n, 2))
        self.hist = np.zeros((n, self.cfg.history, O.FRAME_SIZE))
        self.prev_target = np.tile(self.nominal, (n, 1))
        self.prev2_target = self.prev_target.copy()
        self.params: list[EpisodeParams] = [self.nominal_params] * n
        self.push_v = np.zeros(n)
        self.latency = np.zeros(n, dtype=np.int64)
        self.action_offset = np.zeros((n, 10))
        self.obs_offset = np.zeros((n, O.FRAME_SIZE))
        self.obs_scale = np.ones((n, O.FRAME_SIZE))
        self.linvel_tau = np.zeros(n)  # the observed velocity's lag (s) per robot, and its filter state
        self.linvel_seen = np.zeros((n, 3))
        self.episode_return = np.zeros(n)
        # the policy's clock (its chosen step frequency) and gains, the episode's (randomised) joint gains, and
        # each foot's contact and touchdowns in the current gait cycle
        self.phase = np.zeros(n)
        self.frequency = np.full(n, 1.0 / self.cfg.gait_period_s)
        self.kp_factor = np.ones((n, 10))
        self.episode_kp = np.tile(self.nominal_params.kp, (n, 1))
        self.episode_kd = np.tile(self.nominal_params.kd, (n, 1))
        self.contact = np.ones((n, 2), bool)
        self.cycle_touchdowns = np.zeros((n, 2), np.int64)
        self.needs_reset = True

    def _scaled_model(self, terrain: Terrain) -> mujoco.MjModel:
        """The robot on a terrain with the config's training-only gain multipliers applied."""
        m = build_model(self.desc, terrain)
        ix = index(m, self.desc)
        ac = self.cfg.action
        groups = np.array([j.group for j in self.desc.joints])
        kp = ac.kp_scale * np.where(groups == "hip_pitch", ac.hip_pitch_kp_scale, 1.0)
        kd = ac.kd_scale * np.where(groups == "slide", ac.slide_kd_scale, 1.0)
        m.actuator_gainprm[ix.actuator, 0] *= kp
        m.actuator_biasprm[ix.actuator, 1] *= kp
        m.actuator_biasprm[ix.actuator, 2] *= kd
        return m

    def _model_field(self, name: str) -> np.ndarray:
        """Per-robot values (N, ...) of a model field: the batch's expanded field, or copies of the robots' own
        models' values (written back by ``_reset_ids``) when each robot has its own model."""
        if self.sim_models is None:
            return self.batch.expand(name)
        return np.stack([getattr(mm, name).copy() for mm in self.sim_models])

    # ---------------------------------------------------------------------------------------------- resets
    def reset(self) -> np.ndarray:
        """Reset every robot; observations (N, D) float32."""
        self._reset_ids(np.arange(self.num_envs))
        self.needs_reset = False
        return self._observe(np.arange(self.num_envs), fresh=True)

    def _reset_ids(self, ids: np.ndarray) -> None:
        cfg, rcfg = self.cfg, self.cfg.randomisation
        stage = cfg.stages[self.stage]
        self.batch.reset(ids, keyframe=self.key_stand, stage=mujoco.mjtStage.mjSTAGE_NONE)
        for i in ids:
            rng = self.rngs[i]
            p = randomise(self.nominal_params, rng, rcfg, self.slide_mask)
            self.params[i] = p
            self.v_ref[i] = (rng.uniform(*stage.vx), rng.uniform(*stage.vy))
            if stage.vx_zero_fraction > 0.0 and rng.random() < stage.vx_zero_fraction:  # no draw when off
                self.v_ref[i, 0] = 0.0
            noise = rng.uniform(-1.0, 1.0, 10) * (rcfg.init_joint_noise if rcfg.enabled else 0.0)
            self.qpos[i, self.ix.qpos] = np.clip(self.nominal + noise, self.lower, self.upper)
        if self.randomised:
            s = stack([self.params[i] for i in ids])
            a = self.ix.actuator
            self._mass[ids] = s["body_mass"]
            self._friction[np.ix_(ids, self.pad_geoms, [0])] = s["friction"][:, None, None]
            self._gain[np.ix_(ids, a, [0])] = s["kp"][:, :, None]
            self._bias[np.ix_(ids, a, [1])] = -s["kp"][:, :, None]
            self._bias[np.ix_(ids, a, [2])] = -s["kd"][:, :, None]
            self._force[np.ix_(ids, a, [0])] = -s["force_limit"][:, :, None]
            self._force[np.ix_(ids, a, [1])] = s["force_limit"][:, :, None]
            self.latency[ids] = s["latency_substeps"]
            self.action_offset[ids] = s["action_offset"]
            self.obs_offset[ids] = s["obs_offset"]
            self.obs_scale[ids] = s["obs_scale"]
            self.linvel_tau[ids] = s["obs_linvel_tau"]
            self.push_v[ids] = s["push_velocity"]
            if self.sim_models is not None:
                fields = (self._mass, self._friction, self._gain, self._bias, self._force)
                for i in ids:
                    for name, values in zip(SIM_MODEL_FIELDS, fields):
                        getattr(self.sim_models[i], name)[:] = values[i]
                self.batch.set_models(self.sim_models)
        self.episode_kp[ids] = [self.params[i].kp for i in ids]
        self.episode_kd[ids] = [self.params[i].kd for i in ids]
        self.phase[ids] = 0.0
        self.frequency[ids] = 1.0 / cfg.gait_period_s
        self.kp_factor[ids] = 1.0
        self.contact[ids] = True
        self.cycle_touchdowns[ids] = 0
        self.ctrl[ids] = self.nominal
        self.prev_target[ids] = self.nominal
        self.prev2_target[ids] = self.nominal
        self.batch.forward(ids)
        self.t[ids] = 0
        self.episode_return[ids] = 0.0

    # ----------------------------------------------------------------------------------------------- state
    def ground_height(self, x: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """Terrain height (m) under forward positions x (n,) of robots ``ids`` (default: all, in order)."""
        if self.robot_terrains is not None:
            ids = np.arange(self.num_envs) if ids is None else ids
            return np.array([self.robot_terrains[i].height_at(float(v)) for i, v in zip(ids, x)])
        if self.terrain.kind == "flat":
            return np.zeros_like(x)
        return np.array([self.terrain.height_at(float(v)) for v in x])

    def robot_state(self, ids: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """What the robot can know (its estimator's quantities) as exact values from the simulator."""
        ids = np.arange(self.num_envs) if ids is None else ids
        qpos, qvel = self.qpos[ids], self.qvel[ids]
        return {
            "quat": qpos[:, 3:7],
            "gyro": qvel[:, 3:6],  # free joint angular velocity is in the body frame
            "linvel": qvel[:, 0:3],  # free joint linear velocity is in the world frame
            "height": qpos[:, 2] - self.ground_height(qpos[:, 0], ids),
            "joint_pos": qpos[:, self.ix.qpos],
            "joint_vel": np.clip(qvel[:, self.ix.dof], -self.joint_vel_limit, self.joint_vel_limit),
        }

    def ground_truth(self) -> dict[str, np.ndarray]:
        """Simulator truth for evaluation (N robots): base position, quaternion, velocities, foot forces, time."""
        touch = self.sensordata
        return {
            "base_pos": self.qpos[:, 0:3].copy(),
            "base_quat": self.qpos[:, 3:7].copy(),
            "base_linvel": self.qvel[:, 0:3].copy(),
            "base_angvel": self.qvel[:, 3:6].copy(),
            "foot_force": np.stack([touch[:, self._adr["right_foot_touch"][0]],
                                    touch[:, self._adr["left_foot_touch"][0]]], -1),
            "joint_pos": self.qpos[:, self.ix.qpos].copy(),
            "joint_vel": self.qvel[:, self.ix.dof].copy(),
            "time_s": self.t * self.dt,
            "v_ref": self.v_ref.copy(),
        }

    def _observe(self, ids: np.ndarray, fresh: bool) -> np.ndarray:
        st = self.robot_state(ids)
        frame = self.policy_core.frame(st["quat"], st["gyro"], st["linvel"], st["height"], st["joint_pos"],
                                       st["joint_vel"])
        if self.randomised:
            rc = self.cfg.randomisation
            noise = np.array([self.rngs[i].normal(0.0, rc.obs_noise, O.FRAME_SIZE) for i in ids])
            if rc.obs_linvel_lag_s:  # an estimator's lag: the observed velocity follows the true one
                true_v = frame[:, O.LINVEL]
                alpha = self.dt / (self.linvel_tau[ids] + self.dt)
                seen = true_v if fresh else self.linvel_seen[ids] + alpha[:, None] * (true_v - self.linvel_seen[ids])
                self.linvel_seen[ids] = seen
                frame[:, O.LINVEL] = seen
            if rc.obs_linvel_noise:  # drawn after the frame's noise, only when asked for
                noise[:, O.LINVEL] += np.array([self.rngs[i].normal(0.0, rc.obs_linvel_noise, 3) for i in ids])
            frame = frame * self.obs_scale[ids] + self.obs_offset[ids] + noise
        self.hist[ids] = self.policy_core.advance(self.hist[ids], frame, fresh)
        return self.policy_core.observe(self.hist[ids], self.v_ref[ids], self.t[ids] * self.dt,
                                        self.phase[ids]).astype(np.float32)

    # ------------------------------------------------------------------------------------------------ step
    def targets(self, actions: np.ndarray) -> np.ndarray:
        """Joint position targets (N, 10) for normalised actions (N, A) (noise and offsets added)."""
        if not self.randomised:
            return self.policy_core.decode(actions)
        noise = np.array([r.normal(0.0, self.cfg.randomisation.action_noise, 10) for r in self.rngs])
        return self.policy_core.decode(actions, (self.action_offset, noise))

    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every robot one policy step (substeps x physics_dt) with normalised actions (N, A): the joint
        actions, then the spec's extra outputs (step frequency, stiffness factors)."""
        if self.needs_reset:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, self.action_size):
            raise ValueError(f"actions must be ({self.num_envs}, {self.action_size}), got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            raise ValueError(f"actions hold NaN/inf for robots {np.where(~np.isfinite(actions).all(1))[0]}")
        target = self.targets(actions)
        if self.chooses_frequency:
            self.frequency = self.policy_core.frequency(actions)
        if self.chooses_stiffness:
            # the gains act from the step's first substep (the robot's MIT command carries them with the targets;
            # its controller's slew limit is wider than the band in one step)
            factor = self.policy_core.kp_factors(actions)
            slew = self.cfg.action.stiffness_slew_per_s * self.dt
            self.kp_factor = np.clip(factor, self.kp_factor - slew, self.kp_factor + slew) if slew else factor
            self._write_gains(*scaled_gains(self.episode_kp, self.episode_kd, self.kp_factor))
        self._push()
        done_sub = 0
        lmax = int(self.latency.max()) if self.randomised else 0
        for k in range(min(lmax, self.substeps)):
            # latency L substeps: at substep k the targets issued L - k substeps ago act, i.e. this step's for
            # L <= k, the previous step's for 0 < L - k <= substeps, the one before for longer lags (up to
            # 2 policy steps: the deployed loop's state-to-motor delay is 10-30 ms)
            lag = (self.latency - k)[:, None]
            self.ctrl[:] = np.where(lag > self.substeps, self.prev2_target,
                                    np.where(lag > 0, self.prev_target, target))
            self.batch.step(nstep=1)
            done_sub += 1
        if done_sub < self.substeps:
            self.ctrl[:] = target
            self.batch.step(nstep=self.substeps - done_sub)
        self.prev2_target = self.prev_target
        self.prev_target = target
        self.t += 1
        old_phase = self.phase
        if self.chooses_frequency:
            self.phase = O.advance_phase(self.phase, self.frequency, self.dt)
            wrapped = self.phase < old_phase
        else:
            self.phase = 2.0 * np.pi * np.mod(self.t * self.dt / self.cfg.gait_period_s, 1.0)
            wrapped = (self.t * self.dt // self.cfg.gait_period_s) > ((self.t - 1) * self.dt // self.cfg.gait_period_s)
        return self._finish(wrapped)

    def _write_gains(self, kp: np.ndarray, kd: np.ndarray) -> None:
        """Every robot's joint actuator gains (N, 10)."""
        a = self.ix.actuator
        if self.sim_models is None:
            self._gain[:, a, 0] = kp
            self._bias[:, a, 1] = -kp
            self._bias[:, a, 2] = -kd
            return
        for mm, p, d in zip(self.sim_models, kp, kd):
            mm.actuator_gainprm[a, 0] = p
            mm.actuator_biasprm[a, 1] = -p
            mm.actuator_biasprm[a, 2] = -d
        self.batch.set_models(self.sim_models)

    def _push(self) -> None:
        rc = self.cfg.randomisation
        if not self.randomised or rc.push_interval_s <= 0:
            return
        p = self.dt / rc.push_interval_s
        u = np.array([r.random(3) for r in self.rngs])
        hit = (u[:, 0] < p) & (self.push_v > 0)
        if hit.any():
            ang = 2 * np.pi * u[:, 1]
            mag = self.push_v * u[:, 2]
            kick = np.stack([np.cos(ang) * mag, np.sin(ang) * mag], -1)
            self.qvel[hit, 0:2] += kick[hit]

    def reward_inputs(self) -> RewardInputs:
        """Reward quantities of every robot (contact, force and acceleration from the last substep)."""
        st = self.robot_state()
        rot = quat_to_matrix(st["quat"])
        sd = self.sensordata
        acc_adr = self._adr["imu_acc"][0]
        specific = np.sum(rot * sd[:, None, acc_adr:acc_adr + 3], axis=-1)  # R @ f, same rounding for any N
        sites = self.ix.foot_sites
        cv = self.cvel[:, self.ix.foot_bodies]  # (N, 2, 6): angular, linear at the tree's subtree com
        arm = self.site_xpos[:, sites] - self.subtree_com[:, self.foot_root]
        foot_vel = cv[..., 3:] + np.cross(cv[..., :3], arm)
        force = np.stack([sd[:, self._adr["right_foot_touch"][0]], sd[:, self._adr["left_foot_touch"][0]]], -1)
        return RewardInputs(
            v_ref=self.v_ref, linvel=st["linvel"], angvel=st["gyro"], rotation=rot, specific_force=specific,
            height=st["height"], joint_force=self.act_force[:, self.ix.actuator], joint_vel=st["joint_vel"],
            foot_vel=foot_vel, foot_force=force,
        )

    def _touchdowns(self, foot_force: np.ndarray, wrapped: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Count touchdowns: (this step's extra touchdowns per robot (N,), the touchdowns per foot (N, 2) of the
        gait cycles that ended this step, -1 where none ended)."""
        contact = foot_force > self.cfg.reward.touchdown_force
        down = contact & ~self.contact
        self.contact = contact
        extra = (down & (self.cycle_touchdowns >= 1)).sum(1).astype(np.float64)
        self.cycle_touchdowns += down
        ended = np.where(wrapped[:, None], self.cycle_touchdowns, -1)
        self.cycle_touchdowns[wrapped] = 0
        return extra, ended

    def _finish(self, wrapped: np.ndarray) -> StepResult:
        inputs = self.reward_inputs()
        extra, ended = self._touchdowns(inputs.foot_force, wrapped)
        inputs = replace(inputs, extra_touchdowns=extra, phase=self.phase)
        self.reward_inputs_last = inputs
        total, terms = reward(inputs, self.cfg.reward)
        finite = np.isfinite(self.qpos).all(1) & np.isfinite(self.qvel).all(1)
        terminated = (inputs.height < self.cfg.reward.fall_height) | ~finite
        total = np.where(finite, total, -self.cfg.reward.fall)
        truncated = (self.t >= self.max_steps) & ~terminated
        self.episode_return += total
        all_ids = np.arange(self.num_envs)
        obs = self._observe(all_ids, fresh=False)
        info = {f"reward/{k}": v for k, v in terms.items()}
        info["stage"] = np.full(self.num_envs, self.stage)
        info["vx"] = inputs.linvel[:, 0].copy()
        info["episode_return"] = self.episode_return.copy()
        info["episode_length"] = self.t.copy()
        info["cycle_touchdowns_right"] = ended[:, 0].astype(np.float64)  # -1: no gait cycle ended this step
        info["cycle_touchdowns_left"] = ended[:, 1].astype(np.float64)
        done = terminated | truncated
        terminal_obs = obs.copy()
        if done.any():
            ids = np.where(done)[0]
            self._reset_ids(ids)
            obs[ids] = self._observe(ids, fresh=True)
        return StepResult(obs, total, terminated, truncated, terminal_obs, info)
