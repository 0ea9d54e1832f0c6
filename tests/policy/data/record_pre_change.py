"""Record the pre-change code's numbers (node, lockstep and env decode/observation) on fixed inputs."""
import numpy as np
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.robot import description as D
from slider_stack.sim import observation as O
desc = D.default()
pol = OnnxPolicy("policies/walk.onnx")
meta = pol.metadata
nominal = np.array(meta["nominal_pose"], float); scales = np.array(meta["action_scale"], float)
lower, upper = np.array(desc.joint_lower), np.array(desc.joint_upper)
rng = np.random.default_rng(19)
T = 4
quat = rng.normal(size=(T, 4)); quat /= np.linalg.norm(quat, axis=1, keepdims=True)
gyro = rng.normal(0, 0.3, (T, 3)); linvel = rng.normal(0, 0.3, (T, 3)); height = 0.7 + rng.normal(0, 0.02, T)
jp = nominal + rng.normal(0, 0.05, (T, 10)); jv = rng.normal(0, 0.5, (T, 10)); v_ref = np.array([0.4, -0.1])
stamps = np.array([1_000_000_000_123, 1_000_020_000_456, 1_000_040_001_789, 1_000_060_000_001], np.int64)
# the policy node's way (action_scale 0.75), stamps in ns
hist = None; node_t = []; node_obs = []
for k in range(T):
    f = O.state_frame(quat[k], gyro[k], linvel[k], height[k], jp[k], jv[k], nominal)
    if hist is None:
        hist = O.initial_history(f, int(meta["history"])); t0 = int(stamps[k])
    else:
        hist = O.push_history(hist, f)
    obs = O.observation(hist, v_ref, (int(stamps[k]) - t0) / 1e9, float(meta["gait_period_s"]))
    a = np.clip(pol(obs), -1.0, 1.0)
    node_obs.append(obs); node_t.append(np.clip(nominal + 0.75 * scales * a, lower, upper))
# the lockstep's way (seconds, action_scale 1.0)
ts = np.array([2.4, 2.42, 2.44, 2.46]); hist = None; lock_t = []
for k in range(T):
    f = O.state_frame(quat[k], gyro[k], linvel[k], height[k], jp[k], jv[k], nominal)
    hist = O.initial_history(f, int(meta["history"])) if hist is None else O.push_history(hist, f)
    obs = O.observation(hist, v_ref, ts[k] - ts[0], float(meta["gait_period_s"]))
    lock_t.append(np.clip(nominal + 1.0 * scales * np.clip(pol(obs), -1, 1), lower, upper))
# the env's decode with offsets and noise (randomised), a batch of 4
acts = rng.uniform(-1.3, 1.3, (4, 10)); off = rng.normal(0, 0.02, (4, 10)); noise = rng.normal(0, 0.02, (4, 10))
a = np.clip(np.asarray(acts, dtype=np.float64), -1.0, 1.0); a = a + off + noise
env_t = np.clip(nominal + scales * a, lower, upper)
np.savez("tests/policy/data/recorded_step.npz", quat=quat, gyro=gyro, linvel=linvel, height=height, joint_pos=jp,
         joint_vel=jv, v_ref=v_ref, stamps_ns=stamps, lockstep_t_s=ts, node_obs=np.array(node_obs),
         node_targets=np.array(node_t), lockstep_targets=np.array(lock_t), env_actions=acts, env_offset=off,
         env_noise=noise, env_targets=env_t)
print(np.array(node_t)[:, :3], np.array(lock_t)[:, :3], env_t[:, :3])
