# Sim-only policy check: the real policy node (ONNX, the env's observation, 50 Hz) against MuJoCo at topic level.
# No protocols, no estimator: it isolates the policy, its export and the node's timing. A scripted joystick
# enables at 1.5 s and asks for 0.3 m/s; the run ends at 12 s (script_end: exit stops the graph).
#   slider launch policy_check --set policy.policy=policies/walk.onnx
# Watch it live in Foxglove (ws://127.0.0.1:8765) or afterwards in the recording (runs/record/).
name: policy_check
description: policy node + MuJoCo plant (topic level), scripted operator, recorder and telemetry
nodes:
  - name: sim
    kind: sim_plant
    params: {release_after_s: 1.0}
  - name: policy
    kind: policy
    params: {policy: policies/walk.onnx, action_scale: 1.0}   # 1.0: as trained (the robot used 0.75)
  - name: joystick
    kind: joystick
    params:
      source: script
      script_end: exit
      script:
        - {t: 0.0, enable: false}
        - {t: 1.5, enable: true, vx: 0.0}
        - {t: 3.0, vx: 0.3}
        - {t: 12.0, vx: 0.0}
  - name: recorder
    kind: recorder
    required: false
  - name: telemetry
    kind: telemetry
    required: false
    params: {port: 8765}
