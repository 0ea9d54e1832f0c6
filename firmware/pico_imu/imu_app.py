# The IMU firmware's logic (MicroPython on the Pico; CPython in the host tests): boot line, gyro bias while still,
# then drain the LSM6DSOX FIFO, fuse every sample with the report's filter (cfstep, the host's own source) and
# print the report's line (optionally extended with the sequence number and sensor timestamp) over USB serial.
# A sensor that stops answering or stops producing is said so on the line and re-initialised; the loop never
# exits, so the USB port stays up. The line format is slider_stack/hardware/imu/protocol.py's.
#
# Everything outside (the sensor, the output stream, the clock) is passed in: on the board main.py passes the
# driver on machine.I2C, sys.stdout and the time module (ticks_ms, ticks_us, ticks_diff, sleep_ms).

from array import array

import cfstep

VERSION = "1.0"
SETTLE_SAMPLES = 16  # dropped after every (re)configuration: gyro turn-on and the low-pass settling (77 ms)
BIAS_SAMPLES = 208  # 1 s of samples averaged for the gyro bias
BIAS_TRIES = 3  # not still after this many windows: run with zero bias (and say so)
STILL_GYRO_SPAN = 0.05  # rad/s: max - min per gyro axis over the window for it to count as still
STILL_ACC_TOL = 0.1  # | |acc| / g - 1 | allowed while still
RETRY_MS = 500  # between re-initialisation attempts while the sensor is lost
SAY_AGAIN_RETRIES = 4  # while lost, the #sensor line again every 4 retries (2 s)
STALL_MS = 100  # no sample for this long (about 20 periods) while answering: re-initialise
PERF_EVERY = 1040  # samples between #perf lines, each followed by the #bias line again (5 s at 208 Hz)
TICK_US = 25  # LSM6DSOX timestamp tick
SEQ_MOD = 1 << 30  # as protocol.SEQ_MOD
TICKS_PER_SAMPLE = 1000000 / TICK_US / 208  # used only to size the gap after a FIFO overrun
G = 9.80665

RUN = 0
BIAS = 1
LOST = 2


def _err(e):
    # an OSError's errno or message, as one key=value word
    a = e.args[0] if e.args else "?"
    return str(a).replace(" ", "_")


class Firmware:
    def __init__(self, sensor, out, clock, extended=True, gain=cfstep.GAIN, bias_samples=BIAS_SAMPLES):
        self.sensor = sensor
        self.out = out
        self.clock = clock
        self.extended = extended
        self.gain = gain
        self.dt = 1.0 / 208
        self.bias_samples = bias_samples
        self.q = array("f", [1.0, 0.0, 0.0, 0.0])  # float32, as the RP2040's floats
        self.bias = array("f", [0.0, 0.0, 0.0])
        self.gyro = array("f", [0.0, 0.0, 0.0])  # last sample, bias removed, rad/s
        self.acc = array("f", [0.0, 0.0, 0.0])  # m/s^2
        self._sum = array("f", [0.0] * 3)
        self._lo = array("f", [0.0] * 3)
        self._hi = array("f", [0.0] * 3)
        self._acc_dev = 0.0
        self._n_bias = 0
        self._bias_tries = 0
        self.seq = 0  # data-ready events: every (gyro, accelerometer) pair the sensor produced since configure()
        self.state = LOST
        # bit 0 gyro, bit 1 accelerometer of the pair being assembled: a sample is one of each, in either order, with
        # the last timestamp word read before the pair completes
        self._have = 0
        self._settle = SETTLE_SAMPLES
        self._last_ticks = -1
        self._last_sample_ms = 0
        self._lost_ms = 0
        self._retry_ms = 0
        self._retries = 0
        self._bias_done = False
        self._perf_n = 0
        self._perf_us = 0
        self._perf_max = 0
        self._overruns = 0
        self._gap_pending = False
        self._last_err = ""
        self._bias_text = ""
        self._lost_how = "absent"

    # -- output ------------------------------------------------------------------------------------------------
    def say(self, text):
        """One status line ('#kind key=value ...'); a leading newline ends any line cut short before it."""
        self.out.write("#" + text + "\n")

    def boot_line(self):
        s = self.sensor
        return "boot fw=pico_imu version=%s rate_hz=208 acc_fs_g=%d gyro_fs_dps=%d acc_lpf=%s fifo=continuous " \
               "line=%s tick_us=%d addr=0x%02x" % (VERSION, s.acc_fs_g, s.gyro_fs_dps,
                                                     "odr/4" if s.acc_lpf2 else "off",
                                                     "extended" if self.extended else "report", TICK_US, s.address)

    def _line(self):
        q = self.q
        g = self.gyro
        a = self.acc
        if self.extended:
            self.out.write("%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%d,%d\n" % (
                q[0], q[1], q[2], q[3], g[0], g[1], g[2], a[0], a[1], a[2], self.seq, self.sensor.ticks))
        else:
            self.out.write("%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f\n" % (
                q[0], q[1], q[2], q[3], g[0], g[1], g[2], a[0], a[1], a[2]))

    # -- life cycle ---------------------------------------------------------------------------------------------
    def start(self):
        """Print the boot line and bring the sensor up (or report it absent and keep retrying from poll())."""
        self.out.write("\n")
        self.say(self.boot_line())
        self._lost_ms = self._retry_ms = self.clock.ticks_ms()
        if not self._configure():
            self._lost_how = "absent"
            self.say("sensor state=absent err=%s retry_ms=%d" % (self._last_err, RETRY_MS))

    def run(self):
        """The board's main loop: never returns (Ctrl-C, a BaseException, still stops it: mpremote needs that)."""
        self.start()
        while True:
            if self.step() == 0:
                self.clock.sleep_ms(1)

    def step(self):
        """poll(), and any error it did not expect said on the line and met like a lost sensor: the loop goes on."""
        try:
            return self.poll()
        except Exception as e:  # a bug or a memory error must not end the loop: the port would go quiet
            self._lose("error", "%s:%s" % (type(e).__name__, _err(e)))
            return 0

    def _configure(self):
        try:
            self.sensor.configure()
        except OSError as e:
            self._last_err = _err(e)
            return False
        self._have = 0
        self._settle = SETTLE_SAMPLES
        self.seq = 0  # data-ready events since this configuration (the host starts over at #boot / #sensor back)
        self._last_ticks = -1
        self._last_sample_ms = self.clock.ticks_ms()
        self.state = RUN if self._bias_done else BIAS
        if self.state == BIAS:
            self._bias_reset()
        return True

    def poll(self):
        """One pass: drain the FIFO, fuse and print every sample in it; returns the samples handled."""
        if self.state == LOST:
            self._recover()
            return 0
        t0 = self.clock.ticks_us()
        n = 0
        try:
            words = self.sensor.fifo_level()
            if self.sensor.overruns != self._overruns:
                self._overruns = self.sensor.overruns
                self._gap_pending = True
                self.say("fifo state=overrun count=%d" % self._overruns)
            for _ in range(words):
                tag = self.sensor.read_word()
                if tag == 1:
                    self._have |= 1
                elif tag == 2:
                    self._have |= 2
                if self._have == 3:
                    self._have = 0
                    self._sample()
                    n += 1
        except OSError as e:
            self._lose("lost", _err(e))
            return n
        now = self.clock.ticks_ms()
        if n:
            self._last_sample_ms = now
            dt_us = self.clock.ticks_diff(self.clock.ticks_us(), t0)
            self._perf(n, dt_us)
        elif self.clock.ticks_diff(now, self._last_sample_ms) > STALL_MS:
            self._lose("stalled", "no_data_ms=%d" % self.clock.ticks_diff(now, self._last_sample_ms))
        return n

    def _lose(self, how, why):
        self.state = LOST
        self._lost_ms = self._retry_ms = self.clock.ticks_ms()
        self._retries = 0
        self._lost_how = how
        self.say("sensor state=%s err=%s retry_ms=%d" % (how, why, RETRY_MS))

    def _recover(self):
        now = self.clock.ticks_ms()
        if self.clock.ticks_diff(now, self._retry_ms) < RETRY_MS:
            return
        self._retry_ms = now
        self._retries += 1
        if self._configure():
            self.say("sensor state=back after_ms=%d retries=%d bias=%s" % (
                self.clock.ticks_diff(now, self._lost_ms), self._retries, "kept" if self._bias_done else "pending"))
        elif self._retries % SAY_AGAIN_RETRIES == 0:  # again, for a host that attached since
            self.say("sensor state=%s err=%s retries=%d" % (self._lost_how, self._last_err, self._retries))

    # -- per sample ---------------------------------------------------------------------------------------------
    def _sample(self):
        s = self.sensor
        ticks = s.ticks
        if self._gap_pending:
            # the FIFO overran and the sensor overwrote samples: advance seq by the gap its timestamps show
            self._gap_pending = False
            if self._last_ticks >= 0:
                gap = int(((ticks - self._last_ticks) % 4294967296) / TICKS_PER_SAMPLE + 0.5) - 1
                if gap > 0:
                    self.seq = (self.seq + gap) % SEQ_MOD
        self._last_ticks = ticks
        self.seq = (self.seq + 1) % SEQ_MOD
        if self._settle:
            self._settle -= 1
            return
        gs = s.gyro_scale
        As = s.acc_scale
        rg = s.raw_gyro
        ra = s.raw_acc
        g = self.gyro
        a = self.acc
        b = self.bias
        g[0] = rg[0] * gs - b[0]
        g[1] = rg[1] * gs - b[1]
        g[2] = rg[2] * gs - b[2]
        a[0] = ra[0] * As
        a[1] = ra[1] * As
        a[2] = ra[2] * As
        if self.state == BIAS:
            self._bias_add()
            return
        cfstep.step(self.q, g[0], g[1], g[2], a[0], a[1], a[2], self.dt, self.gain)
        self._line()

    def _perf(self, n, dt_us):
        self._perf_n += n
        self._perf_us += dt_us
        per = dt_us // n
        if per > self._perf_max:
            self._perf_max = per
        if self._perf_n >= PERF_EVERY:
            self.say("perf us_per_sample=%d max_us=%d samples=%d" % (
                self._perf_us // self._perf_n, self._perf_max, self._perf_n))
            if self._bias_text:  # again, for a host that attached after boot
                self.say(self._bias_text)
            self._perf_n = self._perf_us = self._perf_max = 0

    # -- gyro bias while still ----------------------------------------------------------------------------------
    def _bias_reset(self):
        self._n_bias = 0
        self._acc_dev = 0.0
        for i in range(3):
            self._sum[i] = 0.0
            self._lo[i] = 1e9
            self._hi[i] = -1e9

    def _bias_add(self):
        g = self.gyro  # bias is still zero here
        for i in range(3):
            v = g[i]
            self._sum[i] += v
            if v < self._lo[i]:
                self._lo[i] = v
            if v > self._hi[i]:
                self._hi[i] = v
        a = self.acc
        dev = abs((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) ** 0.5 / G - 1.0)
        if dev > self._acc_dev:
            self._acc_dev = dev
        self._n_bias += 1
        if self._n_bias < self.bias_samples:
            return
        span = max(self._hi[0] - self._lo[0], self._hi[1] - self._lo[1], self._hi[2] - self._lo[2])
        still = span <= STILL_GYRO_SPAN and self._acc_dev <= STILL_ACC_TOL
        self._bias_tries += 1
        if not still and self._bias_tries < BIAS_TRIES:
            self.say("bias still=0 span=%.4f acc_dev=%.3f try=%d" % (span, self._acc_dev, self._bias_tries))
            self._bias_reset()
            return
        for i in range(3):
            self.bias[i] = self._sum[i] / self._n_bias if still else 0.0
        self._bias_text = "bias gx=%.5f gy=%.5f gz=%.5f still=%d n=%d span=%.4f" % (
            self.bias[0], self.bias[1], self.bias[2], 1 if still else 0, self._n_bias, span)
        self.say(self._bias_text)
        self._bias_done = True
        self.state = RUN
