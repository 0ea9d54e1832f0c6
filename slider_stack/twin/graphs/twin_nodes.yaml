# The digital twin and the robot's loop split into separate node processes, as `slider walk --nodes` runs them
# (twin.yaml runs the composed loop) (see slider_stack/twin/walk.py).
# The twin node speaks the robot's protocols on pseudo-terminals: slcan CAN adapters (can0, can1) and the
# Pico's serial port (imu) under its link_dir; every other node is the one that runs on the robot, pointed at
# those ports. `slider walk` fills in link_dir, the ports and the policy; `slider launch` can run it as is once
# a twin is up at runs/twin.
name: twin_nodes
description: digital twin + the deployed stack (motor controller with the transmission, IMU, policy with the estimator)
nodes:
  - name: twin
    kind: slider_stack.twin.node:TwinNode
    realtime_priority: 90   # the plant's 2 ms wall-clock pacing; the robot graph's priorities below (root needed)
    stop_order: 95          # last: the stack's motors-first shutdown still talks to live emulated motors
    params: {link_dir: runs/twin}
  - name: motor_controller
    kind: motor_controller
    realtime_priority: 80
    start_delay_s: 5.0      # after the other nodes' imports: a start-up CPU spike must not starve its feedback
    params:
      # per motor, the description's motor order: 1 rad is the facts' discontinuity limit, but at a slide motor
      # 1 rad is only 8.5 mm of slide; 24 rad = 0.2 m there, the policy's whole slide goal span (nominal +- 0.1 m):
      # a walking policy's slide goal can lead the measured slide by 13 cm (the twin latched the error state, and
      # the robot fell, at 12 rad)
      # stale_periods 25 (250 ms, the robot's graph keeps 10): feedback stalls of 100-160 ms were measured on
      # this shared 2-core host with python-can's byte-by-byte slcan reader (~170 us of CPU per frame; the
      # chunked reader below takes 25 us, the margin is kept); on socketcan (the robot, or vcan) the default applies
      # the transmission (slide belt, ankle linkage) runs in this process: joint goals in, joint states out at
      # the motor rate, two DDS hops and a process fewer in the loop (the joint_controller node does the same
      # mapping as its own process for motor-space graphs)
      joint_space: true
      # the ankle cranks 1.5 rad: their whole range is 1.15 rad ([-0.45, 0.7]) and a loaded foot is pushed beyond
      # it, so 1 rad there refuses only goals at one end of the range while the crank is held at the other: a
      # walking policy at full action scale asks exactly that when a foot is slapped flat (6 of 9 randomised twin
      # walks latched the error state at 1.0-1.34 rad, and fell); goals stay clipped into the range, NaN refused
      # send_on_goal: each goal goes out as it arrives (2-3 ms after the states it answers) besides every tick,
      # instead of waiting for the next tick (10 ms); the policy was trained on 0-16 ms of actuation latency
      controller: {safety: {discontinuity_rad: [1.0, 1.0, 24.0, 1.5, 1.5, 1.0, 1.0, 24.0, 1.5, 1.5], stale_periods: 25}, realtime_priority: 85, send_on_goal: true}
      buses:
      # slcan_chunked: python-can's slcan with a reader that takes the waiting bytes in one call (python-can's
      # reads a byte per system call: 127 vs 25 us of CPU per frame here, hardware/can/slcan_bus.py);
      # timeout: the reader blocks this long for the next byte (the 1 ms default wakes both reader threads
      # 1000 times a second with nothing to read)
        can0: {interface: slcan_chunked, channel: runs/twin/can0, bitrate: 1000000, options: {sleep_after_open: 0.0, timeout: 0.05}}
        can1: {interface: slcan_chunked, channel: runs/twin/can1, bitrate: 1000000, options: {sleep_after_open: 0.0, timeout: 0.05}}
  - name: imu
    kind: imu
    realtime_priority: 70
    params: {port: runs/twin/imu}
  - name: policy
    kind: policy
    realtime_priority: 78   # the loop's chain above the IMU's 200 Hz lines: a line can wait
    # the Kalman estimator in the policy's process (the estimator node's code): joint states in, goals out,
    # the estimate published on odom for the rest of the graph; one process and one DDS hop fewer in the loop
    # action_scale 1.0: the twin's physics is the training simulator's, so the 0.75 the report needed on the
    # hardware (the node's default, kept in robot.yaml) only slows the gait here (lockstep on the deployed chain:
    # 5.03 m in 12 s at 1.0, 3.47 m at 0.75)
    # estimator_config: the Kalman filter's accelerometer and foot-velocity noises raised 4x and 2x: the twin's IMU
    # reaches the estimator 2-7 ms after the joint state it is fused with, and the accelerometer's weight in the
    # prediction makes the estimate sensitive to that (`slider lockstep --seconds 20 --state estimate --imu pico
    # --replies codec --randomise --delay-ms 12 --imu-lag-lines 1`, seeds 1-20: 5 falls with the defaults, 1 with
    # these; randomised twin walks before the twin's IMU averaged its samples, seeds 21-29: 4 falls in 9 with the
    # defaults); the robot's own numbers belong to its recordings
    # act_before_estimate: the goal from this joint state's joints and the previous one's torso estimate, then
    # the estimate: the estimator's step leaves the loop
    params: {policy: policies/walk.onnx, estimator: kalman, action_scale: 1.0, act_before_estimate: true,
             estimator_config: {kalman: {accel_noise: 0.2, foot_velocity_noise: 0.1}}}
