"""State estimation: the report's leg odometry and a Kalman filter that fuses the IMU with leg kinematics.

Per-step API (`estimator.py`), the same for both estimators::

    est = KalmanEstimator(desc)            # or ReportEstimator(desc)
    out = est.step(t, JointSample(t_j, q, qd, tau), ImuSample(t_i, quat, gyro, acc))
    out.position, out.quat, out.velocity_world, out.velocity_body, out.contact, out.health.status

Joints in the description's order (right leg then left: hip_roll, hip_pitch, slide, foot_roll, foot_pitch), IMU
quaternion w x y z (base to world), gyro rad/s and specific force m/s^2 in the base frame. Modules: `legs`
(kinematics from the one robot description), `odometry` (the report's algorithm, pure), `kalman` (the filter,
pure), `attitude` (gyro integration), `sensors`, `gait` and `harness` (evaluation with ground truth; run it with
`slider bench estimator`).
"""
