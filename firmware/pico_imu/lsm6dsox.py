# LSM6DSOX over I2C by direct register access (MicroPython; also runs under CPython against the host's register
# model). Only what the IMU firmware needs: identify, configure 208 Hz with the chip's low-pass, batch gyro,
# accelerometer and timestamp into the FIFO, drain it into preallocated buffers.
# Register map and codes: ST LSM6DSOX datasheet (DS12814), registers 01h-7Eh.

try:
    from micropython import const
except ImportError:  # CPython (host tests)

    def const(x):
        return x


WHO_AM_I = const(0x0F)
WHO_AM_I_VALUE = const(0x6C)
FIFO_CTRL1 = const(0x07)  # WTM[7:0]
FIFO_CTRL2 = const(0x08)
FIFO_CTRL3 = const(0x09)  # BDR_GY[7:4] | BDR_XL[3:0]
FIFO_CTRL4 = const(0x0A)  # ODR_TS_BATCH[7:6] | ODR_T_BATCH[5:4] | FIFO_MODE[2:0]
INT1_CTRL = const(0x0D)
CTRL1_XL = const(0x10)  # ODR_XL[7:4] | FS_XL[3:2] | LPF2_XL_EN[1]
CTRL2_G = const(0x11)  # ODR_G[7:4] | FS_G[3:2] | FS_125[1]
CTRL3_C = const(0x12)  # BOOT[7] BDU[6] H_LACTIVE[5] PP_OD[4] SIM[3] IF_INC[2] - SW_RESET[0]
CTRL4_C = const(0x13)  # LPF1_SEL_G[1]
CTRL6_C = const(0x15)  # FTYPE[2:0]: gyro LPF1 bandwidth
CTRL8_XL = const(0x17)  # HPCF_XL[7:5] | HP_SLOPE_XL_EN[2]: with LPF2_XL_EN, 000 = LPF2 at ODR/4
CTRL10_C = const(0x19)  # TIMESTAMP_EN[5]
STATUS_REG = const(0x1E)  # TDA[2] GDA[1] XLDA[0]: data-ready (unused: the FIFO carries every sample)
OUTX_L_G = const(0x22)  # gyro x, y, z then accelerometer x, y, z (0x28): 12 bytes, little-endian int16
OUTX_L_A = const(0x28)
FIFO_STATUS1 = const(0x3A)  # DIFF_FIFO[7:0]: unread words
FIFO_STATUS2 = const(0x3B)  # WTM_IA[7] OVR_IA[6] FULL_IA[5] COUNTER_BDR_IA[4] OVR_LATCHED[3] - DIFF_FIFO[9:8]
TIMESTAMP0 = const(0x40)  # 4 bytes, little-endian, 25 us per tick (typical); the FIFO's timestamp words carry it
FIFO_DATA_OUT_TAG = const(0x78)  # TAG_SENSOR[7:3] | TAG_CNT[2:1] | TAG_PARITY[0], then 6 data bytes (79h-7Eh)

TAG_GYRO = const(0x01)  # gyroscope, not compressed
TAG_ACC = const(0x02)  # accelerometer, not compressed
TAG_TIMESTAMP = const(0x04)

ODR_208HZ = const(0b0101)  # the same code sets ODR_XL, ODR_G and the FIFO batch rates BDR_XL, BDR_GY
RATE_HZ = 208
FIFO_MODE_CONTINUOUS = const(0b110)  # keep the newest samples; the oldest are overwritten when full
TS_BATCH_EVERY = const(0b01)  # a timestamp word at every batch event

# full scale -> (register code, sensitivity per LSB): mg/LSB for the accelerometer, mdps/LSB for the gyro
ACC_FS = {2: (0b00, 0.061), 4: (0b10, 0.122), 8: (0b11, 0.244), 16: (0b01, 0.488)}
GYRO_FS = {250: (0b00, 8.75), 500: (0b01, 17.5), 1000: (0b10, 35.0), 2000: (0b11, 70.0)}
G = 9.80665
DEG = 0.017453292519943295


def _s16(lo, hi):
    v = lo | (hi << 8)
    return v - 65536 if v & 0x8000 else v


class Lsm6dsox:
    """One LSM6DSOX on an I2C bus: configure() then read_fifo(); every I2C error surfaces as OSError."""

    def __init__(self, i2c, address=0x6A, acc_fs_g=8, gyro_fs_dps=1000, acc_lpf2=True):
        if acc_fs_g not in ACC_FS:
            raise ValueError("acc_fs_g must be one of 2, 4, 8, 16")
        if gyro_fs_dps not in GYRO_FS:
            raise ValueError("gyro_fs_dps must be one of 250, 500, 1000, 2000")
        self.i2c = i2c
        self.address = address
        self.acc_fs_g = acc_fs_g
        self.gyro_fs_dps = gyro_fs_dps
        self.acc_lpf2 = acc_lpf2
        self.acc_scale = ACC_FS[acc_fs_g][1] * 1e-3 * G  # m/s^2 per LSB
        self.gyro_scale = GYRO_FS[gyro_fs_dps][1] * 1e-3 * DEG  # rad/s per LSB
        # preallocated: the sample loop allocates no buffers
        self._one = bytearray(1)
        self._status = bytearray(2)
        self._word = bytearray(7)
        self.raw_gyro = [0, 0, 0]
        self.raw_acc = [0, 0, 0]
        self.ticks = 0
        self.overruns = 0

    def _write(self, reg, value):
        self._one[0] = value
        self.i2c.writeto_mem(self.address, reg, self._one)

    def _read(self, reg):
        self.i2c.readfrom_mem_into(self.address, reg, self._one)
        return self._one[0]

    def who_am_i(self):
        """The identity register (0x6C for an LSM6DSOX)."""
        return self._read(WHO_AM_I)

    def configure(self):
        """Reset, then 208 Hz gyro and accelerometer with the chip's low-pass, FIFO with timestamps; raises OSError."""
        who = self.who_am_i()
        if who != WHO_AM_I_VALUE:
            raise OSError("WHO_AM_I 0x%02x, not an LSM6DSOX (0x6C)" % who)
        self._write(CTRL3_C, 0x01)  # SW_RESET: back to power-on defaults (clears any half-done configuration)
        for _ in range(100):
            if not self._read(CTRL3_C) & 0x01:
                break
        self._write(CTRL3_C, 0x44)  # BDU (no torn high/low bytes) | IF_INC (burst reads)
        self._write(CTRL8_XL, 0x00)  # HPCF_XL 000, low-pass path: LPF2 at ODR/4 = 52 Hz
        self._write(CTRL10_C, 0x20)  # TIMESTAMP_EN
        self._write(FIFO_CTRL3, (ODR_208HZ << 4) | ODR_208HZ)  # batch both at 208 Hz
        self._write(FIFO_CTRL4, (TS_BATCH_EVERY << 6) | FIFO_MODE_CONTINUOUS)
        self._write(CTRL2_G, (ODR_208HZ << 4) | (GYRO_FS[self.gyro_fs_dps][0] << 2))
        self._write(CTRL1_XL, (ODR_208HZ << 4) | (ACC_FS[self.acc_fs_g][0] << 2) | (0x02 if self.acc_lpf2 else 0))

    def fifo_level(self):
        """Unread FIFO words (a sample is three: timestamp, gyro, accelerometer); counts overruns seen."""
        self.i2c.readfrom_mem_into(self.address, FIFO_STATUS1, self._status)
        if self._status[1] & 0x40:
            self.overruns += 1
        return self._status[0] | ((self._status[1] & 0x03) << 8)

    def read_word(self):
        """Pop one FIFO word into the raw buffers; returns its tag (TAG_GYRO, TAG_ACC, TAG_TIMESTAMP or other)."""
        b = self._word
        self.i2c.readfrom_mem_into(self.address, FIFO_DATA_OUT_TAG, b)
        tag = b[0] >> 3
        if tag == TAG_GYRO:
            r = self.raw_gyro
        elif tag == TAG_ACC:
            r = self.raw_acc
        elif tag == TAG_TIMESTAMP:
            self.ticks = b[1] | (b[2] << 8) | (b[3] << 16) | (b[4] << 24)
            return tag
        else:
            return tag
        r[0] = _s16(b[1], b[2])
        r[1] = _s16(b[3], b[4])
        r[2] = _s16(b[5], b[6])
        return tag
