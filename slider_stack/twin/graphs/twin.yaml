# The digital twin and the robot's composed control loop, as `slider walk` runs them (see slider_stack/twin/walk.py;
# `slider walk --nodes` runs twin_nodes.yaml, the same stack as separate node processes).
# The twin node speaks the robot's protocols on pseudo-terminals: slcan CAN adapters (can0, can1) and the
# Pico's serial port (imu) under its link_dir; the control loop is the one that runs on the robot, pointed at
# those ports, loop_bridge carries its topics (shared memory <-> DDS), and loop_watchdog disables every motor when
# the loop's heartbeat stops. `slider walk` fills in
# link_dir, the ports, the heartbeat and the policy; `slider launch` can run it as is once a twin is up at runs/twin.
name: twin
description: digital twin + the deployed stack with the control loop composed in one process (CAN, IMU, estimator, policy, safety)
nodes:
  - name: twin
    kind: slider_stack.twin.node:TwinNode
    realtime_priority: 90   # the plant's 2 ms wall-clock pacing (root needed)
    stop_order: 95          # last: the stack's motors-first shutdown still talks to live emulated motors
    params: {link_dir: runs/twin}
  - name: control_loop
    kind: control_loop
    # the whole process at FIFO 80 (its loop thread 85): no thread of it sits preempted on the GIL the loop needs
    realtime_priority: 80
    start_delay_s: 5.0      # after the other nodes' imports: a start-up CPU spike must not starve its feedback
    params:
      # slcan_chunked with a 50 ms reader timeout, as in twin_nodes.yaml (python-can's slcan reads a byte per call)
      buses:
        can0: {interface: slcan_chunked, channel: runs/twin/can0, bitrate: 1000000, options: {sleep_after_open: 0.0, timeout: 0.05}}
        can1: {interface: slcan_chunked, channel: runs/twin/can1, bitrate: 1000000, options: {sleep_after_open: 0.0, timeout: 0.05}}
      imu_port: runs/twin/imu
      shm: runs/twin/loop    # shared memory with loop_bridge (its topics) and loop_watchdog (its heartbeat)
      # the policy, estimator and safety settings of twin_nodes.yaml's policy and motor controller nodes (see the
      # reasons there): action scale 1.0 (the twin's physics is the simulator's), the Kalman noises raised for the
      # IMU's lag, the policy acting on the previous tick's estimate, 1.5 rad at the ankle cranks, 24 rad at the
      # slides, 25 stale periods for the slcan ptys
      loop: {policy: policies/walk.onnx, action_scale: 1.0, estimator: kalman, act_before_estimate: true,
             estimator_config: {kalman: {accel_noise: 0.2, foot_velocity_noise: 0.1}}, realtime_priority: 85,
             safety: {discontinuity_rad: [1.0, 1.0, 24.0, 1.5, 1.5, 1.0, 1.0, 24.0, 1.5, 1.5], stale_periods: 25}}
  - name: loop_bridge
    kind: loop_bridge
    # below the loop's thread (85), above other work: the operator's enable and e-stop come in through it
    realtime_priority: 60
    params: {shm: runs/twin/loop}   # its topics: joint_states, motor_states, odom, pose, imu, goals, status
  - name: loop_watchdog
    kind: loop_watchdog
    realtime_priority: 90
    params:
      buses:
        can0: {interface: slcan_chunked, channel: runs/twin/can0}
        can1: {interface: slcan_chunked, channel: runs/twin/can1}
      heartbeat: runs/twin/loop/heartbeat
