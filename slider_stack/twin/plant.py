"""The twin's plant: MuJoCo SLIDER driven by emulated AK motors through the real transmission (no I/O here).

Each 2 ms physics step: the simulator's joint positions and velocities go through the *inverse* transmission
(slide ratio, ankle linkage) to motor angles and velocities, which set the emulated motors' shafts; each motor's
own MIT PD law on the last command it received gives its torque (clamped to its model's range); the torques go
back through the transmission (tau_joint = J^T tau_motor) and act as joint forces (``qfrc_applied``). The
model's joint-space position actuators are switched off (zero gains): only the motors drive the joints.

The IMU is sampled at the Pico's rate from the model's gyro and accelerometer (each sample the mean over its
period, as the sensor's own low-pass delivers it), with white noise, constant bias and gyro bias random walk
(``hardware.imu.noise.ImuNoise``), and fused by the emulated Pico (the report's filter) into its line
protocol. Until ``release()`` (or automatically once every motor is enabled and holding
with gains for ``release_after_s``) a harness holds the torso in place, as the gantry does on the real robot.

A ``Miswiring`` (``twin/miswiring.py``) makes the plant a lab's own build, hidden from the stack: the motors
report their shafts with unknown offsets (and reversed where mounted so), answer to swapped ids, stay silent or
send another firmware's replies; the joints' stops sit off the description's limits; hung, the gantry carries
the torso high with the legs free, and a calibration jig can hold hip rolls, slides and feet.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from slider_stack import config as C
from slider_stack.hardware.can.emulator import EmulatedMotor, EmulatedMotorConfig, Faults, MotorBank
from slider_stack.hardware.can.models import motor_ranges
from slider_stack.hardware.imu.emulator import EmulatedPico
from slider_stack.hardware.imu.noise import ImuNoise, draw_bias
from slider_stack.hardware.imu.filter import PICO_RATE_HZ
from slider_stack.kinematics.transmission import Transmission
from slider_stack.robot import description as D
from slider_stack.robot.model import build_model, index
from slider_stack.sim.config import FALL_HEIGHT_M, RandomisationConfig
from slider_stack.twin.miswiring import JIG_JOINT_GROUPS, Miswiring

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TwinConfig:
    """Twin settings: randomised physics (training's ranges) and seed, IMU noise on/off, Pico rate (Hz), mass set,
    harness release delay (s, after every motor holds with gains within ``release_tolerance`` of the nominal
    pose; negative: release only by ``release()``)."""

    randomise: bool = False
    seed: int = 0
    imu_noise: bool = True
    imu_rate_hz: float = PICO_RATE_HZ
    mass_set: str | None = None
    release_after_s: float = 0.5
    release_tolerance: float = 0.05  # rad or m from the nominal pose, every joint, before the harness lets go
    firmware: str | None = None
    reply_length: int = 8
    firmware_watchdog_s: float = 0.0  # the motors' own CAN timeout (zero torque without commands); 0: off
    # each IMU sample the mean of the physics steps since the last one: the LSM6DSOX low-passes its samples to
    # about half its output rate, so touchdown spikes shorter than a sample period do not alias into single
    # samples (off: the model's instantaneous sensor at each sample, which the estimator, stepping at the motor
    # rate, reads at a phase that changes with the processes' timing)
    imu_average: bool = True

    def __post_init__(self) -> None:
        if not self.imu_rate_hz > 0:
            raise ValueError(f"TwinConfig.imu_rate_hz must be > 0, got {self.imu_rate_hz}")

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], source: str = "TwinConfig", key: str = "") -> TwinConfig:
        """Build from a dict by the config loader: unknown keys and wrong types refused, naming the key."""
        return C.parse(cls, raw, source, key)


@dataclass(frozen=True)
class TwinPhysics:
    """The physical parameters of one twin run (drawn once): body masses (kg), pad friction, per-motor torque
    scale (motor order), slide belt ratio (m/rad)."""

    body_mass: Array
    friction: float
    strength: Array
    slide_ratio: float


def draw_physics(model: mujoco.MjModel, desc: D.RobotDescription, cfg: TwinConfig) -> TwinPhysics:
    """The nominal physics, or (``cfg.randomise``) a draw from training's randomisation ranges."""
    n = len(desc.motors)
    pad = model.geom_friction[model.geom_contype > 0]
    nominal = TwinPhysics(model.body_mass.copy(), float(pad[0, 0]), np.ones(n), desc.slide_ratio)
    if not cfg.randomise:
        return nominal
    r, rng = RandomisationConfig(), np.random.default_rng(cfg.seed)
    return TwinPhysics(
        body_mass=nominal.body_mass * rng.uniform(1 - r.mass, 1 + r.mass, len(nominal.body_mass)),
        friction=float(rng.uniform(*r.friction)),
        strength=rng.uniform(1 - r.strength, 1 + r.strength, n),
        slide_ratio=desc.slide_ratio * float(rng.uniform(1 - r.slide_ratio, 1 + r.slide_ratio)),
    )


@dataclass(frozen=True)
class Truth:
    """Ground truth (evaluation only): sim time (s), torso position (3,) m, orientation (4,) wxyz, linear velocity
    (3,) m/s world, angular velocity (3,) rad/s torso frame, falls so far, harness on."""

    t: float
    pos: Array
    quat: Array
    linvel: Array
    angvel: Array
    falls: int
    harnessed: bool


@dataclass
class PlantStats:
    """Counters: physics steps, IMU lines, unreachable ankle poses met (torque held at zero), harness release time."""

    steps: int = 0
    imu_lines: int = 0
    ankle_unreachable: int = 0
    released_at: float = math.nan
    fell_at: float = math.nan
    extra: dict[str, float] = field(default_factory=dict)


class TwinPlant:
    """MuJoCo SLIDER + two banks of emulated AK motors + the emulated Pico. Not thread-safe: one stepping thread."""

    def __init__(self, desc: D.RobotDescription | None = None, config: TwinConfig = TwinConfig(),
                 miswiring: Miswiring | None = None) -> None:
        self.desc = desc or D.default()
        self.config = config
        # the build's hidden faults (twin/miswiring.py): what the motors report and how they are wired
        self.miswiring = mw = miswiring or Miswiring()
        mw.check(self.desc)
        self.model = build_model(self.desc, mass_set=config.mass_set)
        self.idx = index(self.model, self.desc)
        self.physics = draw_physics(self.model, self.desc, config)
        m = self.model
        m.body_mass[:] = self.physics.body_mass
        m.geom_friction[m.geom_contype > 0, 0] = self.physics.friction
        m.actuator_gainprm[self.idx.actuator, 0] = 0.0  # the motors drive the joints, not MuJoCo's PD
        m.actuator_biasprm[self.idx.actuator, 1:3] = 0.0
        for jt in self.desc.joints:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jt.name)
            if jt.name in mw.stop_error:  # the build's stops, stiff as steel against a 2 ms step allows
                e_lo, e_hi = mw.stop_error[jt.name]
                m.jnt_range[jid] = (jt.limits[0] + e_lo, jt.limits[1] + e_hi)
                m.jnt_solref[jid] = (0.005, 1.0)
        self.data = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, self.data, 0)
        self.raised = mw.hung  # on the gantry, feet in the air: no automatic release
        if mw.hung:
            self.data.qpos[2] += mw.hang_height_m
        self.jig_on = mw.jig
        self._jig_cols = [i for i, j in enumerate(self.desc.joints) if j.group in JIG_JOINT_GROUPS]
        self._jig_pose = np.array([self.desc.joints[i].nominal + mw.jig_error.get(self.desc.joints[i].name, 0.0)
                                   for i in self._jig_cols])
        if mw.jig:
            self.data.qpos[self.idx.qpos[self._jig_cols]] = self._jig_pose
        mujoco.mj_forward(m, self.data)
        self.dt = float(m.opt.timestep)
        # the plant's true transmission (its belt ratio may be randomised); the stack uses the description's
        true_desc = self.desc.with_overrides(slide_ratio=self.physics.slide_ratio)
        self.transmission = Transmission.from_description(true_desc)
        cfg = lambda mm: EmulatedMotorConfig(reply_length=mw.reply_length.get(mm.name, config.reply_length),
                                             inertia=max(mm.model.armature, 1e-4),
                                             watchdog_s=config.firmware_watchdog_s)
        ids = {mm.name: mm.can_id for mm in self.desc.motors}
        if mw.swapped is not None:
            a, b = mw.swapped
            ids[a], ids[b] = ids[b], ids[a]
        self.banks: dict[str, MotorBank] = {}
        for bus in dict.fromkeys(mm.bus for mm in self.desc.motors):
            self.banks[bus] = MotorBank([
                EmulatedMotor(mm.name, ids[mm.name], motor_ranges(mm, mw.firmware.get(mm.name, config.firmware)),
                              cfg(mm)) for mm in self.desc.motors if mm.bus == bus])
            for mm in self.desc.motors:
                if mm.bus == bus and mm.name in mw.silent:
                    self.banks[bus].set_faults(mm.name, Faults(silent=True))
        self._hidden_offset = np.array([mw.offset(mm) for mm in self.desc.motors])
        self._motor_sign = np.array([mw.sign(mm) for mm in self.desc.motors])
        self.motors: tuple[EmulatedMotor, ...] = tuple(
            self.banks[mm.bus].motor(mm.name) for mm in self.desc.motors)  # motor (description) order
        self.pico = EmulatedPico(config.imu_rate_hz)
        self.noise = ImuNoise() if config.imu_noise else ImuNoise(0.0, 0.0, 0.0, 0.0, 0.0)
        self._rng = np.random.default_rng(config.seed + 1)
        self.bias = draw_bias(self.noise, self._rng)
        self._gyro_walk = np.zeros(3)
        self._gyro_adr = self._sensor("imu_gyro")
        self._acc_adr = self._sensor("imu_acc")
        self._next_imu_t = 0.0
        self._imu_sum = np.zeros(6)  # gyro and accelerometer summed over the steps of the current sample period
        self._imu_steps = 0
        self._harness_pose = self.data.qpos[:7].copy()
        self._nominal = np.array(self.desc.nominal_pose)
        self.harnessed = True
        self._holding_since = math.nan
        self.falls = 0
        self._fallen = False
        self.stats = PlantStats()
        self._tau_motor = np.zeros(len(self.motors))
        self._passive_damping = m.dof_damping[self.idx.dof].copy()
        self._jacobian_structure()
        self._jac = np.zeros((len(self.motors), len(self.desc.joint_names)))
        self._theta = np.zeros(len(self.motors))
        self._sync_motors()

    def _sensor(self, name: str) -> slice:
        sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        adr = int(self.model.sensor_adr[sid])
        return slice(adr, adr + int(self.model.sensor_dim[sid]))

    # ------------------------------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        """Simulation time (s)."""
        return float(self.data.time)

    def joint_state(self) -> tuple[Array, Array]:
        """Joint positions and velocities (10,) each, description order."""
        return self.data.qpos[self.idx.qpos].copy(), self.data.qvel[self.idx.dof].copy()

    def truth(self) -> Truth:
        """Ground truth of the torso now (evaluation only)."""
        d = self.data
        return Truth(self.t, d.qpos[:3].copy(), d.qpos[3:7].copy(), d.qvel[:3].copy(), d.qvel[3:6].copy(),
                     self.falls, self.harnessed)

    def release(self) -> None:
        """Take the harness off (the robot stands on its own from now on)."""
        if self.harnessed:
            self.harnessed = False
            self.stats.released_at = self.t

    # ------------------------------------------------------------------------------------------ stepping
    def _jacobian_structure(self) -> None:
        """Which (motor, joint) entries of d theta / d q can be non-zero, from the motors' roles."""
        jn = {n: i for i, n in enumerate(self.desc.joint_names)}
        self._rows_a, self._cols_a, self._rows_b, self._cols_b = [], [], [], []
        for i, mm in enumerate(self.desc.motors):
            if mm.role == "ankle":
                self._rows_a.append(i)
                self._cols_a.append(jn[f"{mm.side}_foot_roll"])
                self._rows_b.append(i)
                self._cols_b.append(jn[f"{mm.side}_foot_pitch"])
            else:
                self._rows_a.append(i)
                self._cols_a.append(jn[mm.joint])
        # unit joint velocities whose motor velocities are the Jacobian's columns (feet are independent)
        self._vel_a = np.ones(len(jn))
        self._vel_a[self._cols_b] = 0.0
        self._vel_b = np.zeros(len(jn))
        self._vel_b[self._cols_b] = 1.0

    def _sync_motors(self) -> None:
        """Motor angles from the joints through the transmission, the Jacobian J = d theta / d q, the shafts set."""
        q, qd = self.joint_state()
        try:
            a = self.transmission.joint_to_motor(q, self._vel_a, check_motor_limits=False)
            b = self.transmission.joint_to_motor(q, self._vel_b, check_motor_limits=False)
        except ValueError:  # an ankle pose outside the linkage (after a fall): keep the last map
            self.stats.ankle_unreachable += 1
        else:
            jac = np.zeros((len(self.motors), len(q)))
            jac[self._rows_a, self._cols_a] = a.vel[self._rows_a]
            jac[self._rows_b, self._cols_b] = b.vel[self._rows_b]
            self._jac, self._theta = jac, a.pos
        thd = self._jac @ qd
        for mot, p, v, off, s in zip(self.motors, self._theta, thd, self._hidden_offset, self._motor_sign):
            mot.set_shaft(float(s * p + off), float(s * v))

    def step(self, now: float | None = None) -> bytes | None:
        """One physics step (``now``: the monotonic clock for the motors' watchdogs); the Pico's line if one is due.

        The motors' damping would be explicit at 2 ms and unstable on the light feet: its diagonal joint-space
        part D = diag(J^T Kd J) is moved into MuJoCo's implicitly integrated joint damping and added back to the
        applied force, so the net force is still exactly J^T tau_motor.
        """
        tau = np.array([mot.torque(now) for mot in self.motors]) * self.physics.strength * self._motor_sign
        kd = np.array([mot.command.kd if mot.enabled else 0.0 for mot in self.motors]) * self.physics.strength
        self._tau_motor = tau
        qd = self.data.qvel[self.idx.dof]
        d_joint = (self._jac**2 * kd[:, None]).sum(axis=0)
        self.model.dof_damping[self.idx.dof] = self._passive_damping + d_joint
        self.data.qfrc_applied[self.idx.dof] = self._jac.T @ tau + d_joint * qd
        # hung high, the gantry carries the torso's weight: without it the kinematic hold lets the whole robot
        # fall freely each step, and the hanging legs would feel no gravity relative to the torso
        if self.raised:
            self.data.qfrc_applied[:6] = self.data.qfrc_bias[:6] if self.harnessed else 0.0
        mujoco.mj_step(self.model, self.data)
        self.stats.steps += 1
        held = self.harnessed
        if self.jig_on:  # the jig holds slides and feet as rigidly as the gantry holds the torso
            self.data.qpos[self.idx.qpos[self._jig_cols]] = self._jig_pose
            self.data.qvel[self.idx.dof[self._jig_cols]] = 0.0
        if self.harnessed:
            self.data.qpos[:7] = self._harness_pose
            self.data.qvel[:6] = 0.0
        if held or self.jig_on:
            mujoco.mj_forward(self.model, self.data)
        if self.harnessed:
            self._maybe_release()
        self._sync_motors()
        z = float(self.data.qpos[2])
        if not self._fallen and z < FALL_HEIGHT_M:
            self._fallen = True
            self.falls += 1
            self.stats.fell_at = self.t
        return self._imu_line()

    def remove_jig(self) -> None:
        """The operator takes the calibration jig off (hip rolls, slides and feet)."""
        self.jig_on = False

    def lower(self) -> None:
        """The operator lowers the gantry to standing height (feet on the ground, the harness still on)."""
        if self.raised:
            self._harness_pose[2] -= self.miswiring.hang_height_m
            self.raised = False
            self.data.qfrc_applied[:6] = 0.0

    def _maybe_release(self) -> None:
        if self.raised:
            return
        wait = self.config.release_after_s
        q = self.data.qpos[self.idx.qpos]
        standing = bool(np.all(np.abs(q - self._nominal) <= self.config.release_tolerance))
        holding = standing and all(m.enabled and m.command.kp > 0 for m in self.motors)
        if not holding:
            self._holding_since = math.nan
            return
        if math.isnan(self._holding_since):
            self._holding_since = self.t
        if wait >= 0 and self.t - self._holding_since >= wait:
            self.release()

    def _imu_line(self) -> bytes | None:
        if self.config.imu_average:
            self._imu_sum[:3] += self.data.sensordata[self._gyro_adr]
            self._imu_sum[3:] += self.data.sensordata[self._acc_adr]
            self._imu_steps += 1
        if self.t + 1e-9 < self._next_imu_t:
            return None
        self._next_imu_t += self.pico.dt
        if self.config.imu_average:
            mean = self._imu_sum / self._imu_steps
            gyro, acc = mean[:3], mean[3:]
            self._imu_sum[:] = 0.0
            self._imu_steps = 0
        else:
            gyro = self.data.sensordata[self._gyro_adr]
            acc = self.data.sensordata[self._acc_adr]
        if self.harnessed:  # held still on the gantry (the kinematic hold would read as free fall)
            gyro = np.zeros(3)
            acc = self.data.site_xmat[self.idx.imu_site].reshape(3, 3).T @ -self.model.opt.gravity
        n = self.noise
        self._gyro_walk += self._rng.normal(0.0, n.gyro_bias_walk * math.sqrt(self.pico.dt), 3)
        g = gyro + self.bias.gyro + self._gyro_walk + self._rng.normal(0.0, n.gyro_noise, 3)
        a = acc + self.bias.acc + self._rng.normal(0.0, n.acc_noise, 3)
        self.stats.imu_lines += 1
        return self.pico.step(g, a)

    def motor_torques(self) -> Array:
        """The motor torques (Nm, motor order) applied in the last step."""
        return self._tau_motor.copy()
