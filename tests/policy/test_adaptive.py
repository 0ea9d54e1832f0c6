"""Issue 21's actions: a chosen step frequency (one clock for env and robot) and joint stiffness (simulator
actuators, PolicyCore's gains, the MIT commands' motor gains), the touchdown cost, the report's preset kept."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from slider_stack.kinematics.drives import joint_drives, motor_gains
from slider_stack.learn.export import PolicyWeights, to_onnx
from slider_stack.learn.runtime import NumpyPolicy, OnnxPolicy
from slider_stack.policy import observation as O
from slider_stack.policy.core import ACTED, PolicyCore, PolicyInputs
from slider_stack.policy.spec import KP_FACTOR, STEP_FREQUENCY, OutputEntry, PolicySpec, spec_from_env
from slider_stack.robot.description import default
from slider_stack.sim.config import ActionConfig, EnvConfig, RewardScales, Stage, task_preset, with_randomisation
from slider_stack.sim.core import BatchedEnv, mixed_terrains

DESC = default()


def adaptive(randomise: bool = False, **kw) -> EnvConfig:
    return with_randomisation(replace(task_preset("adaptive"), **kw), randomise)


def random_weights(d: int, a: int, seed: int = 0, gain: float = 0.8) -> PolicyWeights:
    rng = np.random.default_rng(seed)
    sizes = (d, 32, a)
    layers = tuple((rng.normal(0, gain / np.sqrt(i), (o, i)).astype(np.float32), rng.normal(0, 0.2, o).astype(
        np.float32)) for i, o in zip(sizes[:-1], sizes[1:]))
    return PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 10.0, 0.0, layers, "elu")


def test_the_report_preset_is_unchanged():
    cfg = task_preset("walk")
    spec = spec_from_env(cfg, DESC)
    assert spec.extra_outputs == () and spec.action_size == 10 and spec.obs_size == 97
    assert cfg.reward.extra_touchdowns == 0.0 and cfg.gait_period_s == 0.8
    assert not cfg.action.chooses_frequency and not cfg.action.chooses_stiffness
    env = BatchedEnv(with_randomisation(cfg, False), [0])
    env.reset()
    for k in range(1, 41):  # the fixed 0.8 s clock: 40 steps of 20 ms is one cycle
        r = env.step(np.zeros((1, 10)))
        np.testing.assert_allclose(r.obs[0, -2:], O.gait_clock(k * env.dt, 0.8), atol=1e-6)
        assert (r.info["cycle_touchdowns_right"][0] >= 0) == (k == 40)
    assert np.all(r.info["reward/extra_touchdowns"] == 0.0)


def test_adaptive_spec_layout_and_round_trip():
    spec = spec_from_env(task_preset("adaptive"), DESC)
    names = [e.name for e in spec.extra_outputs]
    assert names[0] == STEP_FREQUENCY and len(names) == 9 and spec.action_size == 19
    assert names[1:] == [f"{KP_FACTOR}{s}_{g}" for s in ("right", "left")
                         for g in ("hip_roll", "hip_pitch", "slide", "ankle")]
    f = spec.extra_outputs[0]
    assert (f.lower, f.upper) == (0.9, 2.0) and (f.offset + f.scale, f.offset - f.scale) == pytest.approx((2.0, 0.9))
    assert PolicySpec.from_dict(spec.to_dict()) == spec
    assert PolicySpec.from_metadata(spec.to_metadata()) == spec


@pytest.mark.parametrize("bad, match", [
    (OutputEntry("step_rate", "Hz", 10, 11, 1.0, 0.5, 0.5, 1.5), "step_rate"),
    (OutputEntry(STEP_FREQUENCY, "Hz", 10, 12, 1.0, 0.5, 0.5, 1.5), "one value"),
    (OutputEntry(STEP_FREQUENCY, "Hz", 10, 11, 1.0, 0.5, 0.0, 1.5), "lower > 0"),
    (OutputEntry(f"{KP_FACTOR}right_knee", "1", 10, 11, 1.0, 0.5, 0.5, 1.5), "right_knee"),
])
def test_policy_core_refuses_outputs_it_cannot_run(bad, match):
    spec = replace(spec_from_env(task_preset("walk"), DESC), extra_outputs=(bad,), action_size=bad.stop)
    with pytest.raises(ValueError, match=match):
        PolicyCore(spec)


def test_a_partial_set_of_stiffness_outputs_is_refused():
    spec = spec_from_env(task_preset("adaptive"), DESC)
    cut = spec.extra_outputs[:-1]
    with pytest.raises(ValueError, match="left_ankle"):
        PolicyCore(replace(spec, extra_outputs=cut, action_size=cut[-1].stop))
    with pytest.raises(ValueError, match="lower <= upper"):
        replace(spec, extra_outputs=(replace(spec.extra_outputs[0], lower=3.0),) + spec.extra_outputs[1:])


def test_env_clock_integrates_the_chosen_frequency():
    env = BatchedEnv(adaptive(), [0, 1, 2])
    env.reset()
    a = np.zeros((3, env.action_size))
    a[:, 10] = [-1.0, 0.0, 1.0]  # 0.9, 1.45, 2.0 Hz
    for k in range(1, 61):
        r = env.step(a)
        want = np.mod(2 * np.pi * np.array([0.9, 1.45, 2.0]) * k * env.dt, 2 * np.pi)
        np.testing.assert_allclose(np.cos(env.phase), np.cos(want), atol=1e-9)
        np.testing.assert_allclose(r.obs[:, -2:], O.phase_clock(want), atol=1e-6)
        ended = r.info["cycle_touchdowns_right"] >= 0
        assert ended.tolist() == [k == 56, k == 35, k in (25, 50)]  # 1/(f dt) steps per cycle, rounded up
    assert np.allclose(env.frequency, [0.9, 1.45, 2.0])


@pytest.mark.parametrize("terrain", ["flat", "all"])
def test_stiffness_actions_set_the_simulators_actuator_gains(terrain):
    cfg = adaptive(randomise=True, stages=(Stage("s", terrain=terrain, slope_deg=8.0, step_height=0.03),))
    env = BatchedEnv(cfg, [0, 1, 2])
    env.reset()
    base_kp, base_kd = env.episode_kp.copy(), env.episode_kd.copy()
    a = np.zeros((3, env.action_size))
    a[0, 11:] = 1.0  # robot 0 all stiff (1.5), robot 1 all soft (0.5), robot 2 right hip roll soft only
    a[1, 11:] = -1.0
    a[2, 11] = -1.0
    env.step(a)
    ix = env.ix.actuator
    models = env.sim_models if env.sim_models is not None else [env.batch.get_model(i) for i in range(3)]
    kp = np.array([m.actuator_gainprm[ix, 0] for m in models])
    kd = -np.array([m.actuator_biasprm[ix, 2] for m in models])
    np.testing.assert_allclose(-np.array([m.actuator_biasprm[ix, 1] for m in models]), kp)
    np.testing.assert_allclose(kp[0], 1.5 * base_kp[0])
    np.testing.assert_allclose(kd[0], base_kd[0])  # kd stays at nominal above a factor of 1
    np.testing.assert_allclose(kp[1], 0.5 * base_kp[1])
    np.testing.assert_allclose(kd[1], np.sqrt(0.5) * base_kd[1])
    soft = np.array(DESC.joint_names) == "right_hip_roll"
    np.testing.assert_allclose(kp[2], np.where(soft, 0.5, 1.0) * base_kp[2])
    assert not np.allclose(base_kp[0], base_kp[1])  # randomised per robot: the factor acts on each one's own


def test_the_simulator_can_slew_the_stiffness_as_the_motor_controller_does():
    cfg = adaptive(action=replace(task_preset("adaptive").action, stiffness_slew_per_s=10.0))
    env = BatchedEnv(cfg, [0])
    env.reset()
    a = np.zeros((1, env.action_size))
    a[0, 11:] = 1.0  # ask for 1.5 at once: 0.2 per 20 ms step at 10 nominal/s
    seen = []
    for _ in range(4):
        env.step(a)
        seen.append(env.kp_factor[0, 0])
    np.testing.assert_allclose(seen, [1.2, 1.4, 1.5, 1.5])


def test_env_and_deployed_policy_core_step_the_same_policy_alike(tmp_path):
    """One exported policy, stepped by the env and by PolicyCore on the robot's inputs (ns stamps): the same
    observations (clock phase included), targets, frequency and gains."""
    cfg = adaptive()
    env = BatchedEnv(cfg, [5])
    spec = env.policy_spec
    path = to_onnx(random_weights(spec.obs_size, spec.action_size), tmp_path / "p.onnx", spec.to_metadata())
    onnx = OnnxPolicy(path)
    assert onnx.spec == spec
    seen = []
    core = PolicyCore(onnx.spec, lambda o: (seen.append(o), onnx(o))[1])
    state = core.initial_state(1)
    obs = env.reset()
    period_ns = 20_000_000
    for k in range(80):
        st = env.robot_state()
        inp = PolicyInputs(v_ref=env.v_ref.copy(), stamp=np.array([k * period_ns + 123], np.int64), stamp_per_s=1e9,
                           **{key: v.copy() for key, v in st.items()})
        targets, kp, kd, state = core.step_gains(inp, state)
        assert state.status[0] == ACTED
        np.testing.assert_allclose(seen[-1], obs, atol=2e-6)
        action = onnx(obs)
        np.testing.assert_allclose(targets, env.targets(action), atol=1e-9)
        r = env.step(action)
        if r.terminated[0] or r.truncated[0]:  # the env reset the robot: its clock and gains too
            break
        assert np.isclose(state.frequency[0], env.frequency[0])
        want_kp = np.array(spec.kp) * env.kp_factor[0]
        np.testing.assert_allclose(kp[0], want_kp)
        np.testing.assert_allclose(kd[0], np.array(spec.kd) * np.sqrt(np.minimum(env.kp_factor[0], 1.0)))
        obs = r.obs
    assert k > 20
    assert np.ptp([s[0, -1] for s in seen]) > 0.5  # the clock moved


def test_policy_core_restarts_its_clock_with_the_walk():
    spec = spec_from_env(task_preset("adaptive"), DESC)
    core = PolicyCore(spec, lambda o: np.zeros((len(o), spec.action_size)))
    n = 2
    z = np.zeros((n, 10))
    inp = lambda t, enabled=None: PolicyInputs(  # noqa: E731
        quat=np.tile([1.0, 0, 0, 0], (n, 1)), gyro=np.zeros((n, 3)), linvel=np.zeros((n, 3)), height=np.full(n, 0.7),
        joint_pos=np.tile(DESC.nominal_pose, (n, 1)), joint_vel=z, v_ref=np.zeros((n, 2)), stamp=np.full(n, t),
        enabled=enabled)
    state = core.initial_state(n)
    for t in (10.0, 10.1, 10.3):
        _, state = core.step(inp(t), state)
    np.testing.assert_allclose(state.phase, 2 * np.pi * 1.45 * 0.3)  # a = 0: the band's middle, 1.45 Hz
    _, state = core.step(inp(10.4, np.array([True, False])), state)  # robot 1 disabled: its walk restarts
    _, state = core.step(inp(10.5), state)
    np.testing.assert_allclose(state.phase, [np.mod(2 * np.pi * 1.45 * 0.5, 2 * np.pi), 0.0])
    np.testing.assert_allclose(state.kp, np.tile(spec.kp, (n, 1)))


def test_old_states_without_the_new_fields_still_step():
    spec = spec_from_env(task_preset("adaptive"), DESC)
    core = PolicyCore(spec, lambda o: np.zeros((len(o), spec.action_size)))
    old = replace(core.initial_state(1), phase=None, frequency=None, t_last=None, kp=None, kd=None)
    inp = PolicyInputs(quat=np.array([[1.0, 0, 0, 0]]), gyro=np.zeros((1, 3)), linvel=np.zeros((1, 3)),
                       height=np.array([0.7]), joint_pos=np.array([DESC.nominal_pose]), joint_vel=np.zeros((1, 10)),
                       v_ref=np.zeros((1, 2)), stamp=np.array([0.0]))
    targets, state = core.step(inp, old)
    np.testing.assert_allclose(targets[0], DESC.nominal_pose)
    assert state.phase[0] == 0.0 and state.frequency[0] == pytest.approx(1.45)


def test_motor_gains_map_joint_factors_onto_the_mit_commands():
    drives = joint_drives(DESC)
    kp0 = np.array([drives[n].kp for n in DESC.joint_names])
    kd0 = np.array([drives[n].kd for n in DESC.joint_names])
    mkp, mkd = motor_gains(DESC, kp0, kd0)
    np.testing.assert_allclose(mkp, [m.kp for m in DESC.motors])
    np.testing.assert_allclose(mkd, [m.kd for m in DESC.motors])
    f = np.linspace(0.5, 1.4, 10)
    f[3:5] = 0.7  # the right ankle's pair together
    f[8], f[9] = 0.6, 0.9  # the left's disagree: the softer wins
    mkp, mkd = motor_gains(DESC, kp0 * f, kd0 * np.sqrt(np.minimum(f, 1)))
    for m, got in zip(DESC.motors, mkp):
        joint = f"{m.side}_foot_roll" if m.role == "ankle" else m.joint
        want = 0.6 if (m.role == "ankle" and m.side == "left") else f[DESC.joint_names.index(joint)]
        assert got == pytest.approx(m.kp * want)
    with pytest.raises(ValueError, match="not finite"):
        motor_gains(DESC, np.full(10, np.nan), kd0)


def test_touchdowns_after_the_first_in_a_cycle_cost_and_cycles_are_counted():
    cfg = replace(adaptive(), reward=RewardScales(extra_touchdowns=2.0, touchdown_force=20.0))
    env = BatchedEnv(cfg, [0])
    env.reset()
    # right foot: lift, touch, lift, touch (a tap), left: stays down; then the cycle ends
    seq = [(0, 50), (40, 50), (5, 50), (60, 50)]
    extras = []
    for right, left in seq:
        extra, ended = env._touchdowns(np.array([[right, left]], float), np.array([False]))
        extras.append(extra[0])
        assert ended.tolist() == [[-1, -1]]
    assert extras == [0.0, 0.0, 0.0, 1.0]
    extra, ended = env._touchdowns(np.array([[0.0, 50.0]]), np.array([True]))
    assert ended.tolist() == [[2, 0]] and env.cycle_touchdowns.tolist() == [[0, 0]]
    extra, _ = env._touchdowns(np.array([[30.0, 50.0]]), np.array([False]))
    assert extra[0] == 0.0  # the new cycle's first touchdown is free


def test_all_terrain_stage_puts_a_third_on_each():
    ts = mixed_terrains(Stage("s", terrain="all", slope_deg=9.0, step_height=0.03), 9)
    assert [t.kind for t in ts] == ["flat", "slope", "stairs"] * 3
    assert [t.angle_deg for t in ts[1::3]] == [3.0, 6.0, 9.0]
    assert [t.step_height for t in ts[2::3]] == [0.01, 0.02, 0.03]


def test_band_config_errors_name_the_field():
    with pytest.raises(ValueError, match="action.frequency_hz"):
        ActionConfig(frequency_hz=(2.0, 1.0))
    with pytest.raises(ValueError, match="action.stiffness"):
        ActionConfig(stiffness=(1.2, 1.5))
    cfg = EnvConfig.from_dict({"task": "adaptive", "action": {"frequency_hz": [1.0, 1.5]}})
    assert cfg.action.frequency_hz == (1.0, 1.5) and cfg.action.stiffness == (0.5, 1.5)


def test_joint_goals_with_gains_reach_the_motor_commands():
    """A JointCommand through the real codec: with joint-space kp/kd the joint controller's map sends them as
    motor gains; without, the description's; half a pair is refused."""
    from slider_stack.graph import messages as M
    from slider_stack.graph.cdr import codec
    from slider_stack.nodes.joint_controller import JointSpaceMap

    c = codec(M.JointCommand)
    names = tuple(DESC.joint_names)
    spec = spec_from_env(task_preset("adaptive"), DESC)
    f = np.full(10, 0.5)
    kp, kd = np.array(spec.kp) * f, np.array(spec.kd) * np.sqrt(f)
    msg = c.decode(c.encode(1, names, "", position=np.array(DESC.nominal_pose), kp=kp, kd=kd))
    jmap = JointSpaceMap(DESC)
    mkp, mkd = jmap.gains(msg)
    np.testing.assert_allclose(mkp, 0.5 * jmap.kp)
    np.testing.assert_allclose(mkd, np.sqrt(0.5) * jmap.kd)
    plain = c.decode(c.encode(1, names, "", position=np.array(DESC.nominal_pose)))
    assert jmap.gains(plain)[0] is jmap.kp
    with pytest.raises(ValueError, match="kd too"):
        jmap.gains(c.decode(c.encode(1, names, "", position=np.array(DESC.nominal_pose), kp=kp)))


def test_lockstep_twin_walks_an_adaptive_policy_with_its_gains(tmp_path, monkeypatch):
    """The deployed step on the twin: the MIT frames carry the policy's gains (a policy that asks for soft
    joints gets soft motors: half the description's kp in every frame after the first policy step)."""
    from slider_stack.hardware.can import protocol as P
    from slider_stack.twin.lockstep import LockstepConfig, run

    sent = []
    encode = P.encode_command
    monkeypatch.setattr(P, "encode_command", lambda cmd, ranges: (sent.append(cmd.kp), encode(cmd, ranges))[1])

    spec = spec_from_env(task_preset("adaptive"), DESC)
    d, a = spec.obs_size, spec.action_size
    bias = np.zeros(a, np.float32)
    bias[11:] = -1.0  # kp factor 0.5 everywhere
    w = PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 10.0, 1e-8,
                      ((np.zeros((a, d), np.float32), bias),), "tanh")
    path = to_onnx(w, tmp_path / "soft.onnx", spec.to_metadata())
    r = run(str(path), LockstepConfig(seconds=0.3, settle_s=0.2, state="truth"))
    assert r["falls"] == 0
    nominal = [m.kp for m in DESC.motors]
    assert sent[:10] == nominal  # the settle: the description's gains
    np.testing.assert_allclose(sent[-10:], 0.5 * np.array(nominal))
