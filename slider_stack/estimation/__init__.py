"""State estimation: the report's leg odometry and a Kalman filter that fuses the IMU with leg kinematics.

Per-step API (`estimator.py`), the same for both estimators::

    est = KalmanEstimator(desc)            # or ReportEstimator(desc)
    out = est.step(t, JointSample(t_j, q, qd, tau), ImuSample(t_i, quat, gyro, acc))
    out.position, out.quat, out.velocity_world, out.velocity_body, out.contact, out.health.status

Joints in the description's order (right leg then left: hip_roll, hip_pitch, slide, foot_roll, foot_pitch), IMU
quaternion w x y z (base to world), gyro rad/s and specific force m/s^2 in the base frame. Modules: `legs`
(kinematics from the one robot description), `odometry` (the report's algorithm, pure), `kalman` (the filter,
pure), `attitude` (gyro integration), `sensors`, `gait` and `harness` (the scripted gait with ground truth),
`walks` (the library of the shipped policies' own walks) and `breakdown` (which input causes which error); run
them with `slider bench estimator`. Offer every IMU sample as it arrives with ``est.imu(sample)`` (optional): the
next step integrates their mean. docs/estimation.md has the figures and the height contract.
"""
