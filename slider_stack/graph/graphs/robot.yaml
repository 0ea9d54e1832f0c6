# The real robot (report section 2.1): two CAN buses, the Pico IMU on USB serial, a gamepad, a laptop watching.
# The control loop is composed: one process, one thread (SCHED_FIFO 85) reads both buses and the IMU, runs the
# transmission, the Kalman estimator, the policy (50 Hz), the safety core and writes the commands every 10 ms;
# its topics (joint_states, odom, imu, goals, status, as the separate nodes published them) and cmd_vel/operator
# go through loop_bridge, a process fed through shared memory: no DDS thread shares the loop's GIL.
# robot_nodes.yaml is the same robot with the loop split into separate processes.
# Start it with `slider launch robot` on the robot's computer; Ctrl-C (or any node dying) stops the graph with
# the loop first, so the motors are disabled before anything that could command them goes away. If the loop's
# process dies without disabling them (SIGKILL, a crash), loop_watchdog does: it reads the loop's heartbeat and
# sends the disable frame to every motor within timeout_s (50 ms) of the last beat.
# Real-time priorities need root or CAP_SYS_NICE (normal priority otherwise; the loop's stats say which it got).
# Across machines (telemetry on a laptop), set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET on both (multicast, as ROS 2).
name: robot
description: the deployed stack on SLIDER, the control loop composed in one process (socketcan can0/can1, Pico on /dev/ttyACM0, gamepad)
nodes:
  - name: control_loop
    kind: control_loop
    # the whole process at FIFO 80 (its loop thread 85): no thread of it sits preempted on the GIL the loop needs
    realtime_priority: 80
    params:
      buses:
        can0: {interface: socketcan, channel: can0, bitrate: 1000000}
        can1: {interface: socketcan, channel: can1, bitrate: 1000000}
      imu_port: /dev/ttyACM0
      shm: /dev/shm/slider-loop    # shared memory with loop_bridge (its topics) and loop_watchdog (its heartbeat)
      # discontinuity by motor: the facts' 1 rad, but 24 rad at the slide motors, where 1 rad is only 8.5 mm:
      # 24 rad = 0.2 m, the policy's whole slide goal span (docs/experiments.md)
      # gains: the band and kp slew of robot_nodes' motor controller (issue 21); the safety core applies the slew,
      # the loop commands each motor's nominal gains, which pass unchanged
      loop: {policy: policies/walk.onnx, action_scale: 0.75, estimator: kalman, act_before_estimate: true,
             realtime_priority: 85, safety: {discontinuity_rad: {right_slide: 24.0, left_slide: 24.0},
                                             kp_band: [0.5, 1.5], kd_band: [0.0, 1.0], kp_slew_per_s: 25.0}}
  - name: loop_bridge
    kind: loop_bridge
    # below the loop's thread (85), above other work: the operator's enable and e-stop come in through it
    realtime_priority: 60
    params: {shm: /dev/shm/slider-loop}   # its topics: joint_states, motor_states, odom, pose, imu, goals, status
  - name: loop_watchdog
    kind: loop_watchdog
    realtime_priority: 90   # above the loop's thread: a loop spinning at FIFO 85 must not starve its watchdog
    params:
      buses:
        can0: {interface: socketcan, channel: can0, bitrate: 1000000}
        can1: {interface: socketcan, channel: can1, bitrate: 1000000}
      heartbeat: /dev/shm/slider-loop/heartbeat
  - name: joystick
    kind: joystick
    params: {source: auto}     # a gamepad if one is connected, else the keyboard of this terminal
  - name: recorder
    kind: recorder
    required: false
    params: {path: ""}         # runs/record/<time>.mcap
  - name: telemetry
    kind: telemetry
    required: false
    params: {host: 127.0.0.1, port: 8765}
