# Board entry point: MicroPython runs main.py at power-up. Edit the wiring here if yours differs (README,
# "Hardware: the Pico IMU"). `slider imu flash` copies this folder and slider_stack/hardware/imu/cfstep.py.
import sys
import time

from machine import I2C, Pin

import imu_app
from lsm6dsox import Lsm6dsox

I2C_ID = 0  # I2C0 ...
SDA_PIN = 4  # ... on GP4 (board pin 6)
SCL_PIN = 5  # ... and GP5 (board pin 7)
I2C_HZ = 400000  # fast mode: a 7-byte FIFO word takes about 0.25 ms
ADDRESS = 0x6A  # 0x6B when the breakout's DO/SDO pin is tied to 3V3
EXTENDED_LINE = True  # False: exactly the report's ten fields
ACC_FS_G = 8
GYRO_FS_DPS = 1000

sensor = Lsm6dsox(I2C(I2C_ID, sda=Pin(SDA_PIN), scl=Pin(SCL_PIN), freq=I2C_HZ), ADDRESS, ACC_FS_G, GYRO_FS_DPS)
imu_app.Firmware(sensor, sys.stdout, time, extended=EXTENDED_LINE).run()
