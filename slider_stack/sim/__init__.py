"""The learning environment: N SLIDERs on one ``mujoco.batch.Batch``; observation, reward, resets in numpy.

Build and step a batch (the core; every array is (N, ...), joints in the description's order)::

    from slider_stack.sim.config import task_preset, with_randomisation
    from slider_stack.sim.core import BatchedEnv
    cfg = with_randomisation(task_preset("walk"), True)       # EnvConfig: reward, action, DR, curriculum
    env = BatchedEnv(cfg, seeds=range(64), nthread=1)          # robot i draws from default_rng(seeds[i])
    obs = env.reset()                                          # (64, 97) float32
    res = env.step(actions)                                    # actions (64, 10) in [-1, 1]
    res.obs, res.reward, res.terminated, res.truncated, res.terminal_obs
    res.info["reward/slip"]                                    # every scaled reward term, (64,)
    env.ground_truth()        # base_pos, base_quat, base_linvel (world), base_angvel (body), foot_force, ...
    env.robot_state()         # what the robot can know: quat, gyro, linvel, height, joint_pos, joint_vel
    env.reward_inputs_last    # the RewardInputs of the last step (foot velocities and forces, ...)

Finished robots reset inside ``step`` (their last observation is ``res.terminal_obs``). A single robot:
``gymnasium.make("slider_stack:Slider-Walk-v0")`` (also ``Slider-Jump-v0``, ``Slider-Climb-v0``); for SB3:
``slider_stack.sim.vec_env.SliderVecEnv(cfg, num_envs, seed)``.

The env and the deployed policy run one ``slider_stack.policy.core.PolicyCore`` on the policy's ``PolicySpec``
(the ONNX file's metadata; ``BatchedEnv.policy_spec`` here): ``frame`` -> ``advance`` (history) -> ``observe``
(v_ref, clock), and ``decode``: joint targets ``nominal + action_scale * clip(a, -1, 1)`` clipped to the joint
limits (``BatchedEnv.targets`` adds the randomised action offset and noise through ``decode``'s offsets). The
``adaptive`` task's policy has outputs after the joints (``BatchedEnv.action_size`` 19): a step frequency the
gait clock's phase integrates (``BatchedEnv.phase``) and stiffness factors written into the actuators each step.

Modules: config (frozen dataclasses, task presets), observation, reward (named terms), randomise
(``(params, rng) -> params``), core (the batched env), vec_env (SB3 adapter), gym_env (Gymnasium adapter),
registration (the gym ids, registered on ``import slider_stack``).
"""
