"""Hardware layer: CAN motors (can/) and the IMU (imu/)."""
