"""The report's complementary filter step in plain arithmetic: the one source for the host and the Pico.

This file is copied unchanged onto the Pico by `slider imu flash` (firmware/pico_imu runs it there) and is what
``filter.ComplementaryFilter`` calls on the host, so it keeps to the MicroPython subset: no imports, no
annotations, no f-strings. Square roots are ``** 0.5`` so that the same code run on numpy float32 scalars stays in
float32 (the RP2040's MicroPython floats are single precision); the host test uses that to check the board's
arithmetic. The maths, its frame convention and its two guards are explained in filter.py.
"""

GAIN = 0.99  # the report's filter constant c
MIN_ACC = 1e-6  # m/s^2 below which the accelerometer gives no direction


def step(q, gx, gy, gz, ax, ay, az, dt, c):
    """One update in place: q [w, x, y, z] (a list or array of 4), gyro rad/s, specific force m/s^2, dt s, gain c."""
    w = q[0]
    x = q[1]
    y = q[2]
    z = q[3]
    # w_W = q w_A q*: v + 2w (u x v) + 2 u x (u x v)
    tx = 2 * (y * gz - z * gy)
    ty = 2 * (z * gx - x * gz)
    tz = 2 * (x * gy - y * gx)
    wx = gx + w * tx + (y * tz - z * ty)
    wy = gy + w * ty + (z * tx - x * tz)
    wz = gz + w * tz + (x * ty - y * tx)
    # q' = q + 0.5 [0, w_W] q dt
    h = 0.5 * dt
    pw = w + h * (-wx * x - wy * y - wz * z)
    px = x + h * (wx * w + wy * z - wz * y)
    py = y + h * (-wx * z + wy * w + wz * x)
    pz = z + h * (wx * y - wy * x + wz * w)
    # g: the shortest arc a_A -> up, [|a| + a_z, a_y, -a_x, 0] normalised; lerp q' toward it
    norm_a = (ax * ax + ay * ay + az * az) ** 0.5
    gw = norm_a + az
    g_norm = (gw * gw + ay * ay + ax * ax) ** 0.5
    if norm_a > MIN_ACC and g_norm > 1e-9 * (norm_a if norm_a > 1.0 else 1.0):
        gw = gw / g_norm
        gxq = ay / g_norm
        gyq = -ax / g_norm
        if gw * pw + gxq * px + gyq * py < 0.0:  # q and -q are one rotation: lerp toward the nearer
            gw = -gw
            gxq = -gxq
            gyq = -gyq
        k = 1 - c
        pw = c * pw + k * gw
        px = c * px + k * gxq
        py = c * py + k * gyq
        pz = c * pz
    n = (pw * pw + px * px + py * py + pz * pz) ** 0.5
    q[0] = pw / n
    q[1] = px / n
    q[2] = py / n
    q[3] = pz / n
