# The digital twin and the robot's loop split into separate node processes, as `slider walk --nodes` runs them
# (twin.yaml runs the composed loop): robot_nodes.yaml with the twin added. The twin node speaks the robot's
# protocols on pseudo-terminals (slcan CAN adapters can0, can1 and the Pico's serial port imu) under its link_dir;
# every other node is the robot's, pointed at those ports. `slider walk` fills in link_dir, the ports and the policy; `slider launch` can run it
# as is once a twin is up at runs/twin. Where the numbers differ from the robot's, and the measurements behind
# them: docs/experiments.md ("The twin graph's settings").
extends: ../../graph/graphs/robot_nodes.yaml
name: twin_nodes
description: digital twin + the deployed stack (motor controller with the transmission, IMU, policy with the estimator)
nodes:
  - name: twin
    kind: slider_stack.twin.node:TwinNode
    realtime_priority: 90   # the plant's 2 ms wall-clock pacing, above the robot graph's priorities (root needed)
    stop_order: 95          # last: the stack's motors-first shutdown still talks to live emulated motors
    # the harness holds 1.5 s after the stand-up (the plant's default 0.5): the gantry time in which a real robot
    # hangs still and its estimator learns the gyro's bias (estimation/estimator.py, still_window_s)
    params: {link_dir: runs/twin, release_after_s: 1.5}
  - name: motor_controller
    start_delay_s: 5.0      # after the other nodes' imports: a start-up CPU spike must not starve its feedback
    params:
      controller:
        safety:
          # by motor: 24 rad at the slides (0.2 m of slide), 1.5 rad at the ankle cranks (a loaded foot is pushed
          # beyond the crank range), the facts' 1 rad elsewhere; stale_periods 25: slcan over a pty stalls longer
          # than socketcan
          discontinuity_rad: {right_slide: 24.0, right_foot_inner: 1.5, right_foot_outer: 1.5,
                              left_slide: 24.0, left_foot_inner: 1.5, left_foot_outer: 1.5}
          stale_periods: 25
      buses:  # the twin's pty adapters; slcan_chunked reads the waiting bytes in one call
        can0: {interface: slcan_chunked, channel: runs/twin/can0, bitrate: 1000000, options: {sleep_after_open: 0.0, timeout: 0.05}}
        can1: {interface: slcan_chunked, channel: runs/twin/can1, bitrate: 1000000, options: {sleep_after_open: 0.0, timeout: 0.05}}
  - name: imu
    params: {port: runs/twin/imu}
  - name: policy
    # action_scale 1.0: the twin's physics is the training simulator's (the robot keeps the report's 0.75);
    # the Kalman noises raised for the twin's IMU, which reaches the estimator 2-7 ms after the joint state
    params: {action_scale: 1.0, estimator_config: {kalman: {accel_noise: 0.2, foot_velocity_noise: 0.1, foot_velocity_noise_z: 0.1}}}
  # the operator, the recorder and Foxglove are `slider walk` options (--joystick, --record, --foxglove)
  - {name: joystick, drop: true}
  - {name: recorder, drop: true}
  - {name: telemetry, drop: true}
