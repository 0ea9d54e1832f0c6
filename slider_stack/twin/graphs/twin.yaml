# The digital twin and the robot's composed control loop, as `slider walk` runs them (see slider_stack/twin/walk.py;
# `slider walk --nodes` runs twin_nodes.yaml, the same stack as separate node processes): the robot's graph with
# the twin added. The twin node speaks the robot's protocols on pseudo-terminals (slcan CAN adapters can0, can1
# and the Pico's serial port imu) under its link_dir; the control loop is the robot's, pointed at those ports,
# loop_bridge carries its topics (shared memory <-> DDS), and loop_watchdog disables every motor when the loop's
# heartbeat stops. `slider walk` fills in link_dir, the ports, the heartbeat and the policy (and starts the twin
# before the rest). Where the numbers differ from the robot's, and the measurements behind them:
# docs/experiments.md ("The twin graph's settings").
extends: ../../graph/graphs/robot.yaml
name: twin
description: digital twin + the deployed stack (the control loop composed in one process, its DDS bridge, its watchdog)
nodes:
  - name: twin
    kind: slider_stack.twin.node:TwinNode
    realtime_priority: 90   # the plant's 2 ms wall-clock pacing, above the robot graph's priorities (root needed)
    stop_order: 95          # last: the stack's motors-first shutdown still talks to live emulated motors
    # the harness holds 1.5 s after the stand-up (the plant's default 0.5): the gantry time in which a real robot
    # hangs still and its estimator learns the gyro's bias (estimation/estimator.py, still_window_s)
    params: {link_dir: runs/twin, release_after_s: 1.5}
  - name: control_loop
    start_delay_s: 5.0      # after the other nodes' imports: a start-up CPU spike must not starve its feedback
    params:
      buses:  # the twin's pty adapters; slcan_chunked reads the waiting bytes in one call
        can0: {interface: slcan_chunked, channel: runs/twin/can0, bitrate: 1000000, options: {sleep_after_open: 0.0, timeout: 0.05}}
        can1: {interface: slcan_chunked, channel: runs/twin/can1, bitrate: 1000000, options: {sleep_after_open: 0.0, timeout: 0.05}}
      imu_port: runs/twin/imu
      shm: runs/twin/loop
      # action scale 1.0 (the twin's physics is the simulator's), the Kalman noises raised for the IMU's lag;
      # by motor: 24 rad at the slides, 1.5 rad at the ankle cranks (a loaded foot is pushed beyond the crank
      # range), the facts' 1 rad elsewhere; stale_periods 25: slcan over a pty stalls longer than socketcan
      loop:
        action_scale: 1.0
        estimator_config: {kalman: {accel_noise: 0.2, foot_velocity_noise: 0.1, foot_velocity_noise_z: 0.1}}
        safety:
          discontinuity_rad: {right_slide: 24.0, right_foot_inner: 1.5, right_foot_outer: 1.5,
                              left_slide: 24.0, left_foot_inner: 1.5, left_foot_outer: 1.5}
          stale_periods: 25
  - name: loop_bridge
    params: {shm: runs/twin/loop}
  - name: loop_watchdog
    params:
      buses:
        can0: {interface: slcan_chunked, channel: runs/twin/can0}
        can1: {interface: slcan_chunked, channel: runs/twin/can1}
      heartbeat: runs/twin/loop/heartbeat
  # the operator, the recorder and Foxglove are `slider walk` options (--joystick, --record, --foxglove)
  - {name: joystick, drop: true}
  - {name: recorder, drop: true}
  - {name: telemetry, drop: true}
