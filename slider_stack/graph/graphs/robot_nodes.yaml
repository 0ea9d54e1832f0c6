# The real robot (report section 2.1) with the loop split into separate processes (motor controller, IMU, policy
# with the estimator): for debugging and for swapping in other implementations; robot.yaml runs the composed loop.
# Two CAN buses, the Pico IMU on USB serial, a gamepad, a laptop watching.
# Start it with `slider launch robot` on the robot's computer; Ctrl-C (or any node dying) stops the graph with
# the motor controller first, so the motors are disabled before anything that could command them goes away.
# Real-time priorities need root or CAP_SYS_NICE (a warning and normal priority otherwise).
# Across machines (telemetry on a laptop), set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET on both (multicast, as ROS 2).
name: robot_nodes
description: the deployed stack on SLIDER (socketcan can0/can1, Pico on /dev/ttyACM0, gamepad)
nodes:
  - name: motor_controller
    kind: motor_controller
    realtime_priority: 80
    params:
      buses:
        can0: {interface: socketcan, channel: can0, bitrate: 1000000}
        can1: {interface: socketcan, channel: can1, bitrate: 1000000}
      # discontinuity by motor: the facts' 1 rad, but 24 rad at the slide motors, where 1 rad is only 8.5 mm:
      # 24 rad = 0.2 m, the policy's whole slide goal span (docs/experiments.md)
      # the transmission (slide belt, ankle linkage) runs in this process: joint goals in, joint states out at
      # the motor rate, two DDS hops and a process fewer in the loop (the joint_controller node does the same
      # mapping as its own process for motor-space graphs)
      joint_space: true
      # send_on_goal: each goal is commanded as it arrives (as the report's callbacks did), not held to the next tick
      # gains: a policy that sets its own stiffness (issue 21) stays within 0.5-1.5 of each motor's kp and at most
      # its kd, and its kp moves at most 25 nominal/s (the band in two policy steps); nominal gains pass unchanged
      controller: {realtime_priority: 85, send_on_goal: true,
                   safety: {discontinuity_rad: {right_slide: 24.0, left_slide: 24.0},
                            kp_band: [0.5, 1.5], kd_band: [0.0, 1.0], kp_slew_per_s: 25.0}}
  - name: imu
    kind: imu
    realtime_priority: 70
    params: {port: /dev/ttyACM0}
  - name: policy
    kind: policy
    realtime_priority: 78   # the loop's chain (joint states -> estimate -> policy -> goals) above the IMU's lines
    # the Kalman estimator runs in the policy's process (odom published for the rest): a hop fewer in the loop;
    # act_before_estimate: each goal from its joint state's joints and the previous state's torso estimate, the
    # estimator's step after the goal (out of the loop, as in the twin graph)
    params: {policy: policies/walk.onnx, action_scale: 0.75, estimator: kalman, act_before_estimate: true}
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
