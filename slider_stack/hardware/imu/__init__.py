"""The IMU: the Pico's complementary filter and line protocol, the serial reader, a better host-side filter."""
