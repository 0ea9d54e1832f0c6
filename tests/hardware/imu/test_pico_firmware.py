"""The Pico firmware (firmware/pico_imu) on the host: it compiles for MicroPython, and under CPython against the
register-level LSM6DSOX model it configures the chip, measures the bias, prints lines the serial reader decodes,
whose filter output is the host filter's, and it survives a sensor that stops answering, a cut line and a reboot.
Every clock is the model's (injected): nothing here depends on how fast the test machine runs."""

import ast
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import mpy_cross
import numpy as np
import pytest

from slider_stack.hardware.imu import cfstep
from slider_stack.hardware.imu.emulator import PtyPico
from slider_stack.hardware.imu.filter import PICO_RATE_HZ, ComplementaryFilter, quat_conj, quat_mul
from slider_stack.hardware.imu.firmware import FIRMWARE_DIR, CaptureOut, FirmwarePico, ModelClock, PtyUsb, image, load
from slider_stack.hardware.imu.lsm6dsox_model import SwayMotion
from slider_stack.hardware.imu.protocol import SEQ_MOD, DecodeStats, LineDecoder
from slider_stack.hardware.imu.serial_reader import SerialConfig, SerialImuReader

BOARD_MODULES = {"machine", "micropython", "sys", "time", "array", "cfstep", "imu_app", "lsm6dsox"}
FW = load()["imu_app"]  # the firmware's own constants
SKIP = FW.SETTLE_SAMPLES + FW.BIAS_SAMPLES  # data-ready events before the first line: settling, then the bias
MOTION = SwayMotion()  # still 1.5 s, then a 0.5 rad sway at 0.5 Hz about (0.6, -0.8, 0); gyro bias (0.01, -0.02, 0.005)


def _mpy_cross(src: Path, out: Path) -> subprocess.CompletedProcess:
    p = mpy_cross.run(str(src), "-o", str(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    stdout, stderr = p.communicate(timeout=60)
    return subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr)


def _run(seconds: float, motion: SwayMotion = MOTION, **kw) -> tuple[FirmwarePico, CaptureOut, LineDecoder, list]:
    out = CaptureOut()
    pico = FirmwarePico(out, motion, **kw)
    pico.run(seconds)
    dec = LineDecoder(synced=True)
    samples = dec.feed(bytes(out.data))
    return pico, out, dec, samples


def _wait(cond, timeout: float = 10.0) -> bool:  # noqa: ANN001
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


# -- it is MicroPython ---------------------------------------------------------------------------------------------
def test_every_firmware_file_compiles_with_mpy_cross(tmp_path: Path) -> None:
    files = image()
    assert set(files) == {"main.py", "imu_app.py", "lsm6dsox.py", "cfstep.py"}
    assert list(files)[-1] == "main.py"
    for name, path in files.items():
        res = _mpy_cross(path, tmp_path / (name[:-3] + ".mpy"))
        assert res.returncode == 0, (name, res.stderr.decode())
        assert (tmp_path / (name[:-3] + ".mpy")).stat().st_size > 100


def test_mpy_cross_catches_code_only_cpython_takes(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f(x):\n    match x:\n        case 1:\n            return 2\n")
    compile(bad.read_text(), "bad.py", "exec")  # CPython takes it
    assert _mpy_cross(bad, tmp_path / "bad.mpy").returncode != 0


def test_firmware_imports_only_what_the_board_has() -> None:
    for name, path in image().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                mods = {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                mods = {(node.module or "").split(".")[0]}
            else:
                continue
            assert mods <= BOARD_MODULES, (name, mods)


# -- the chip is configured as the report asks ---------------------------------------------------------------------
def test_register_configuration() -> None:
    pico, _, _, _ = _run(0.05)
    r = pico.model.regs
    assert r[0x10] == 0x5E  # CTRL1_XL: ODR 208 Hz (0101), +-8 g (11), LPF2 on
    assert r[0x11] == 0x58  # CTRL2_G: ODR 208 Hz, 1000 dps (10)
    assert r[0x12] == 0x44  # CTRL3_C: BDU | IF_INC
    assert r[0x17] == 0x00  # CTRL8_XL: low-pass path, LPF2 at ODR/4
    assert r[0x19] == 0x20  # CTRL10_C: timestamp on
    assert r[0x09] == 0x55  # FIFO_CTRL3: gyro and accelerometer batched at 208 Hz
    assert r[0x0A] == 0x46  # FIFO_CTRL4: timestamp every batch, continuous mode
    sensor = pico.sensor
    assert math.isclose(sensor.acc_scale, 0.244e-3 * 9.80665)
    assert math.isclose(sensor.gyro_scale, 35e-3 * math.pi / 180)


def test_model_data_ready_flags_and_output_registers() -> None:
    from slider_stack.hardware.imu.lsm6dsox_model import Lsm6dsoxModel

    t = [0.0]
    chip = Lsm6dsoxModel(SwayMotion(gyro_bias=(0.1, -0.2, 0.3)), now=lambda: t[0])
    one = bytearray(1)
    chip.readfrom_mem_into(0x6A, 0x0F, one)
    assert one[0] == 0x6C
    chip.writeto_mem(0x6A, 0x11, bytes([0x58]))  # gyro 208 Hz, 1000 dps
    chip.writeto_mem(0x6A, 0x10, bytes([0x5C]))  # accelerometer 208 Hz, 8 g
    chip.readfrom_mem_into(0x6A, 0x1E, one)
    assert one[0] & 0x03 == 0  # no sample yet
    t[0] = 1.5 / 208
    chip.readfrom_mem_into(0x6A, 0x1E, one)
    assert one[0] & 0x03 == 0x03 and chip.events == 1  # XLDA | GDA
    out = bytearray(12)
    chip.readfrom_mem_into(0x6A, 0x22, out)  # gyro then accelerometer, one burst (IF_INC)
    raw = np.frombuffer(bytes(out), "<i2")
    np.testing.assert_allclose(raw[:3] * 35e-3 * math.pi / 180, [0.1, -0.2, 0.3], atol=35e-3 * math.pi / 180)
    np.testing.assert_allclose(raw[3:] * 0.244e-3 * 9.80665, [0, 0, 9.80665], atol=0.244e-3 * 9.80665)
    chip.readfrom_mem_into(0x6A, 0x1E, one)
    assert one[0] & 0x03 == 0  # read: cleared until the next sample
    assert not chip.fifo  # nothing batched: FIFO_CTRL3/4 not set
    with pytest.raises(OSError):
        chip.readfrom_mem_into(0x6B, 0x0F, one)  # nobody at the other address


def test_wrong_address_or_chip_is_reported_and_retried() -> None:
    out = CaptureOut()
    pico = FirmwarePico(out, MOTION, address=0x6B)
    pico.sensor.address = 0x6A  # the driver asks 0x6A, the chip answers at 0x6B (DO/SDO tied high)
    pico.run(1.2)
    text = out.data.decode()
    assert "#sensor state=absent err=5" in text and text.count("\n") == 3  # blank, boot, absent; no data line
    assert pico.fw.state == 2  # LOST, still retrying
    pico.sensor.address = 0x6B
    pico.run(1.0)
    assert "#sensor state=back" in out.data.decode()


# -- lines, boot, bias, sequence -----------------------------------------------------------------------------------
def test_boot_line_bias_and_sequence_counting_data_ready_events() -> None:
    pico, _, dec, samples = _run(4.0)
    boot = dec.last_status["boot"].values
    assert boot["fw"] == "pico_imu" and boot["version"] and boot["rate_hz"] == "208"
    assert (boot["acc_fs_g"], boot["gyro_fs_dps"], boot["acc_lpf"], boot["line"]) == ("8", "1000", "odr/4", "extended")
    bias = dec.last_status["bias"].values
    assert bias["still"] == "1" and bias["n"] == "208"
    lsb = 35e-3 * math.pi / 180
    got = [float(bias[k]) for k in ("gx", "gy", "gz")]
    np.testing.assert_allclose(got, MOTION.gyro_bias, atol=lsb / 2 + 1e-5)  # the bias to within quantisation
    # seq counts the model's data-ready events: the first ones settle the chip and give the bias, then every one
    # is a line
    seqs = [s.seq for s in samples]
    assert seqs == list(range(SKIP + 1, pico.model.events_since_reset + 1))
    assert dec.stats.lost == 0 and dec.stats.rejected == 0 and dec.stats.blank == 1
    ticks = np.array([s.ticks for s in samples])
    np.testing.assert_allclose(np.diff(ticks), 1 / 208 / 25e-6, atol=1.01)  # the sensor's 25 us timestamps
    assert abs(np.mean(np.array(samples[-1].gyro) - pico.model.truth_log[-1][3] + MOTION.gyro_bias)) < 2e-3


def test_perf_and_bias_lines_repeat_for_a_late_listener() -> None:
    _, _, dec, samples = _run(12.0)
    perf = [s for s in dec.status_lines if s.kind == "perf"]
    bias = [s for s in dec.status_lines if s.kind == "bias"]
    assert len(perf) == (len(samples) // FW.PERF_EVERY) >= 1 and len(bias) == 1 + len(perf)
    assert len({b.text for b in bias}) == 1
    # under CPython the model's bus time is all the time there is: 2 + 3 x 7 bytes at 400 kHz, ~0.8 ms a sample
    assert 600 < int(perf[-1].values["us_per_sample"]) < 1000
    assert dec.stats.rejected == 0 and dec.stats.lost == 0


def test_not_still_at_boot_runs_with_zero_bias_and_says_so() -> None:
    moving = SwayMotion(still_s=0.0)
    _, _, dec, samples = _run(4.0, moving)
    tries = [s for s in dec.status_lines if s.kind == "bias"]
    assert [t.values["still"] for t in tries] == ["0", "0", "0"]
    assert float(tries[-1].values["gx"]) == 0.0
    assert samples and samples[0].seq == FW.SETTLE_SAMPLES + 3 * 208 + 1  # three windows of 208, then lines


def test_report_line_form() -> None:
    _, out, dec, samples = _run(2.0, extended=False)
    assert samples and all(s.seq is None for s in samples) and dec.stats.extended == 0
    line = out.data.decode().splitlines()[-1]
    assert line.count(",") == 9 and all(len(f.split(".")[1]) == 3 for f in line.split(","))


# -- the filter on the board is the host's -------------------------------------------------------------------------
def _inputs(pico: FirmwarePico, samples: list) -> tuple[np.ndarray, np.ndarray]:
    """The gyro (bias removed) and accelerometer values the firmware fed its filter, recomputed from the model."""
    by_event = {e: (g, a) for e, _, _, g, a in pico.model.truth_log}
    g_lsb, a_lsb = 35e-3 * math.pi / 180, 0.244e-3 * 9.80665
    bias = np.array(pico.fw.bias, dtype=np.float32)
    offset = pico.model.events - pico.fw.seq  # seq = event - offset (0: the firmware started with the model)
    gyro = np.array([np.float32(np.round(by_event[s.seq + offset][0] / g_lsb) * g_lsb) - bias for s in samples])
    acc = np.array([np.float32(np.round(by_event[s.seq + offset][1] / a_lsb) * a_lsb) for s in samples])
    return gyro.astype(np.float32), acc.astype(np.float32)


def test_lines_match_the_host_filter_within_one_printed_digit() -> None:
    pico, _, _, samples = _run(8.0)
    gyro, acc = _inputs(pico, samples)
    printed_g = np.array([s.gyro for s in samples])
    np.testing.assert_allclose(printed_g, gyro, atol=5e-4 + 1e-6)  # the line's gyro is the filter's input, rounded
    host = ComplementaryFilter()
    q_host = np.array([host.update(g, a, 1 / PICO_RATE_HZ).copy() for g, a in zip(gyro.astype(float), acc)])
    q_line = np.array([s.quat for s in samples])
    assert np.max(np.abs(q_line - q_host)) <= 1e-3
    # and it tracks the truth (the sway's tilt; the report's filter lags a little and drifts no yaw here)
    truth = {e: q for e, _, q, _, _ in pico.model.truth_log}
    offset = pico.model.events - pico.fw.seq
    err = [2 * math.degrees(math.asin(min(1.0, np.linalg.norm(quat_mul(quat_conj(truth[s.seq + offset]), s.quat)[1:]))))
           for s in samples]
    assert max(err) < 3.0 and np.mean(err) < 1.5


def test_float32_filter_equals_the_host_filter() -> None:
    pico, _, _, samples = _run(8.0)
    gyro, acc = _inputs(pico, samples)
    f32 = np.float32
    q = [f32(1.0), f32(0.0), f32(0.0), f32(0.0)]
    dt, c = f32(1 / PICO_RATE_HZ), f32(cfstep.GAIN)
    host = ComplementaryFilter()
    worst = 0.0
    for g, a in zip(gyro, acc):
        cfstep.step(q, *(f32(v) for v in g), *(f32(v) for v in a), dt, c)
        qh = host.update(g.astype(float), a.astype(float), 1 / PICO_RATE_HZ)
        assert all(type(v) is np.float32 for v in q)  # it stayed in single precision, as on the RP2040
        worst = max(worst, float(np.max(np.abs(np.array(q, dtype=float) - qh))))
        printed32 = np.round(np.array(q, dtype=float) * 1000)
        assert np.max(np.abs(printed32 - np.round(qh * 1000))) <= 1
    assert worst < 1e-4  # far inside one printed digit (1e-3)


# -- faults ----------------------------------------------------------------------------------------------------------
def test_sensor_that_stops_answering_is_said_and_recovered() -> None:
    out = CaptureOut()
    pico = FirmwarePico(out, MOTION)
    pico.run(3.0)
    pico.model.answering = False  # unplugged, or the bus stuck
    pico.run(1.2)
    mid = out.data.decode()
    assert "#sensor state=lost err=5 retry_ms=500" in mid
    n_before = LineDecoder(synced=True).feed(bytes(out.data))
    pico.model.answering = True
    pico.run(2.0)
    dec = LineDecoder(synced=True)
    samples = dec.feed(bytes(out.data))
    back = dec.last_status["sensor"]
    assert back.values["state"] == "back" and back.values["bias"] == "kept"
    assert 1000 <= int(back.values["after_ms"]) <= 1700
    assert len(samples) > len(n_before) + 300  # lines again
    assert dec.stats.rejected == 0 and dec.stats.lost == 0 and dec.stats.restarts == 1
    assert samples[-1].seq == pico.model.events_since_reset  # seq counts the events since the re-configuration


def test_sensor_that_resets_itself_is_found_stalled_and_reconfigured() -> None:
    out = CaptureOut()
    pico = FirmwarePico(out, MOTION)
    pico.run(2.5)
    pico.model.power_cycle()  # a brown-out: it answers, with power-on registers, and produces nothing
    pico.run(1.5)
    dec = LineDecoder(synced=True)
    dec.feed(bytes(out.data))
    sensor = [s for s in dec.status_lines if s.kind == "sensor"]
    assert [s.values["state"] for s in sensor] == ["stalled", "back"]
    assert pico.model.regs[0x10] == 0x5E  # configured again


def test_an_unexpected_error_is_said_and_the_loop_goes_on() -> None:
    out = CaptureOut()
    pico = FirmwarePico(out, MOTION)
    pico.run(2.0)
    real = pico.sensor.read_word
    pico.sensor.read_word = lambda: (_ for _ in ()).throw(ValueError("a bug"))
    pico.run(0.1)
    pico.sensor.read_word = real
    pico.run(1.5)
    dec = LineDecoder(synced=True)
    samples = dec.feed(bytes(out.data))
    states = [s.values["state"] for s in dec.status_lines if s.kind == "sensor"]
    assert states == ["error", "back"] and "ValueError:a_bug" in out.data.decode()
    assert samples[-1].seq == pico.model.events_since_reset and dec.stats.rejected == 0  # seq restarted with it
    assert dec.stats.restarts == 1 and dec.stats.lost == 0


def test_ticks_wrap_does_not_disturb_the_firmware() -> None:
    clock = ModelClock()
    start_ms, start_us = clock.ticks_ms(), clock.ticks_us()
    clock.advance(4.0)  # crosses MicroPython's 2**30 wrap
    assert clock.ticks_ms() < start_ms and clock.ticks_diff(clock.ticks_ms(), start_ms) == 4000
    assert clock.ticks_us() < start_us and clock.ticks_diff(clock.ticks_us(), start_us) == 4_000_000
    _, _, dec, _ = _run(4.0)  # the runs above and this one all start 3 s before the wrap
    assert not any(s.kind == "sensor" for s in dec.status_lines)  # no false stall across it


def test_fifo_overrun_is_counted_as_lost_samples() -> None:
    out = CaptureOut()
    pico = FirmwarePico(out, MOTION)
    pico.run(2.5)
    pico.clock.advance(3.0)  # the firmware stalls 3 s: 624 events, the FIFO holds 340
    pico.run(0.5)
    dec = LineDecoder(synced=True)
    samples = dec.feed(bytes(out.data))
    assert "fifo" in dec.last_status and pico.model.fifo_overwritten > 0
    assert [s.seq for s in samples][-1] == pico.model.events_since_reset  # seq still counts the sensor's events
    assert abs(dec.stats.lost - pico.model.fifo_overwritten) <= 1


# -- over a pty, read by the project's serial reader -----------------------------------------------------------------
def test_partial_line_and_reboot_through_the_serial_reader(tmp_path: Path) -> None:
    got = []
    with PtyPico(tmp_path / "pico") as port:
        reader = SerialImuReader(SerialConfig(port=port.path, reconnect_s=0.05), on_sample=got.append).start()
        try:
            assert _wait(lambda: reader.stats.connected)
            usb = PtyUsb(port)
            pico = FirmwarePico(usb, SwayMotion(still_s=10.0))  # still through the reboot's bias window too
            pico.run(2.5)
            n1 = pico.model.events - SKIP
            assert _wait(lambda: reader.stats.decode.accepted == n1)
            port.write_blocking(b"0.998,0.012,-0.0")  # power cut in the middle of a line...
            pico.reboot()  # ...and the board restarts: boot line, bias again, seq from 1
            pico.run(2.0)
            n2 = pico.fw.seq - SKIP
            assert _wait(lambda: reader.stats.decode.accepted == n1 + n2)
            st = reader.stats
            boot = reader.status("boot")
        finally:
            reader.stop()
    d = st.decode
    assert d.field_count == 1 and d.rejected == 1  # the cut line, glued to nothing, is one rejection
    assert d.lost == 0 and d.restarts == 1 and d.partial == 0
    assert boot is not None and boot.values["fw"] == "pico_imu"
    seqs = [s.seq for s in got]
    assert seqs == list(range(SKIP + 1, SKIP + 1 + n1)) + list(range(SKIP + 1, SKIP + 1 + n2))


def test_dropped_lines_are_counted_exactly(tmp_path: Path) -> None:
    with PtyPico(tmp_path / "pico") as port:
        reader = SerialImuReader(SerialConfig(port=port.path)).start()
        try:
            assert _wait(lambda: reader.stats.connected)
            usb = PtyUsb(port, drop=lambda seq: seq % 7 == 3 or 500 <= seq < 520)
            pico = FirmwarePico(usb, MOTION)
            pico.run(5.0)
            assert _wait(lambda: reader.stats.decode.accepted == usb.lines)
            st = reader.stats
        finally:
            reader.stop()
    first, last = SKIP + 1, pico.fw.seq
    expected = sum(1 for s in usb.dropped_seqs if first < s < last)
    assert expected > 100 and port.dropped_lines == 0
    assert st.decode.lost == expected and st.decode.accepted == pico.model.events - SKIP - len(usb.dropped_seqs)


def test_seq_wraps_without_loss() -> None:
    dec = LineDecoder(synced=True)
    line = "0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787,{},{}\n"
    data = "".join(line.format(s % SEQ_MOD, 1000 + k) for k, s in enumerate(range(SEQ_MOD - 3, SEQ_MOD + 3)))
    assert len(dec.feed(data.encode())) == 6 and dec.stats.lost == 0 and dec.stats.restarts == 0


# -- the commands ---------------------------------------------------------------------------------------------------
def _emulate_and_listen(tmp_path: Path, *emulate_args: str) -> tuple[dict, dict]:
    """`slider imu emulate --firmware` and `slider imu listen --stats --json` as processes; both JSON results.

    The emulator runs until the listener is done (then Ctrl-C), so the listener's window is all lines however long
    either process takes to start on a loaded machine."""
    link = tmp_path / "pico"
    cli = [sys.executable, "-m", "slider_stack.cli", "imu"]
    emu = subprocess.Popen(cli + ["emulate", "--firmware", "--link", str(link), "--seconds", "120", "--json",
                                  *emulate_args], stdout=subprocess.PIPE, text=True)
    try:
        assert "emulated Pico" in emu.stdout.readline() and link.is_symlink()
        out = subprocess.run(cli + ["listen", "--port", str(link), "--stats", "--json", "--seconds", "1.5"],
                             capture_output=True, text=True, timeout=60)
        emu.send_signal(signal.SIGINT)
        emu_res = json.loads(emu.stdout.readline())
    finally:
        emu.kill()
        emu.wait(10)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1]), emu_res


def test_listen_stats_reports_no_loss_at_208_hz(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # `slider imu listen --stats` in this process (its import cost is paid once), the firmware at 208 Hz in real
    # time on a thread; the process-level run of both commands is the test below
    import threading

    from slider_stack.cli import main

    done = threading.Event()
    with PtyPico(tmp_path / "pico") as port:
        pico = FirmwarePico(PtyUsb(port, block_s=0.5), MOTION, realtime=True)
        board = threading.Thread(target=pico.run, args=(60.0, done.is_set), daemon=True)
        board.start()
        try:
            rc = main(["imu", "listen", "--port", port.path, "--stats", "--json", "--seconds", "2.0"])
        finally:
            done.set()
            board.join(10)
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and res["extended"] == res["accepted"] > 100 and res["lost"] == 0
    assert res["last_seq"] - res["first_seq"] + 1 == res["accepted"]  # every data-ready event in between arrived
    assert res["rejected"] <= 1  # at most the line cut by joining mid-stream
    assert res["line_age_ms"] is not None and res["delay_excess_ms"] is not None


def test_stats_summary_delay_bias_and_cost() -> None:
    from slider_stack.hardware.imu.line_stats import LineStats, format_summary, summary
    from slider_stack.hardware.imu.protocol import TICK_MOD, ImuSample, StatusLine
    from slider_stack.hardware.imu.serial_reader import ReaderStats

    lines = LineStats()
    z = np.zeros(3)
    for k in range(400):  # the host clock runs 0.1 % fast and 2.0 s ahead; line 300 is 7 ms late
        ticks = (TICK_MOD - 1000 + k * 192) % TICK_MOD  # the sensor counter wraps on the way
        stamp = 2.0 + 1.001 * k * 192 * 25e-6 + (7e-3 if k == 300 else 0.0)
        lines.add(ImuSample(np.array([1.0, 0, 0, 0]), z, z, stamp, seq=k + 10, ticks=ticks))
    d = lines.delay_excess_ms()
    assert d["p50"] < 0.05 and 6.9 < d["max"] < 7.1 and abs(d["clock_ratio"] - 1.001) < 1e-4
    st = ReaderStats(True, 1, 0, 208.0, False, 10.0, DecodeStats(accepted=400, extended=400, lost=2), 0, 0)
    status = {"bias": StatusLine("bias", {"gx": "0.01", "gy": "-0.02", "gz": "0.005", "still": "1"}),
              "perf": StatusLine("perf", {"us_per_sample": "2400", "max_us": "3900"}), "boot": None, "sensor": None}
    out = summary(st, lines, status, now=10.004)
    assert (out["first_seq"], out["last_seq"]) == (10, 409) and abs(out["line_age_ms"] - 4.0) < 1e-9
    assert out["bias_rad_s"] == {"gx": 0.01, "gy": -0.02, "gz": 0.005, "still": 1.0}
    assert out["pico_us_per_sample"] == 2400 and out["lost"] == 2
    text = format_summary(out)
    assert "lost 2 " in text and "2400 us/sample (max 3900) of 4808 us" in text and "still=1.0" in text
    report_only = ReaderStats(True, 1, 0, 208.0, False, 10.0, DecodeStats(accepted=400), 0, 0)
    out = summary(report_only, LineStats(), {}, now=10.004)
    assert out["lost"] is None and out["delay_excess_ms"] is None  # the report's line: loss is unknown
    assert "lost n/a" in format_summary(out)


def test_emulated_firmware_listen_stats_counts_drops_exactly(tmp_path: Path) -> None:
    res, emu = _emulate_and_listen(tmp_path, "--drop-every", "25")
    first, last = res["first_seq"], res["last_seq"]
    expected = sum(1 for s in range(first + 1, last) if s % 25 == 0)
    assert expected >= 4 and res["lost"] == expected  # every drop counted, no other loss
    assert res["accepted"] == last - first + 1 - expected
    assert emu["pty_dropped"] == 0 and emu["dropped_on_purpose"] >= expected


def test_flash_without_a_board_says_so(capsys: pytest.CaptureFixture) -> None:
    from slider_stack.cli import main

    assert main(["imu", "flash", "--port", str(Path("/nonexistent/ttyACM7"))]) == 2
    assert "no board at /nonexistent/ttyACM7" in capsys.readouterr().err
    assert main(["imu", "flash", "--dry-run"]) == 0
    cmd = capsys.readouterr().out
    assert cmd.startswith("mpremote connect auto cp ") and cmd.strip().endswith("+ reset")
    for name in image():
        assert f":{name}" in cmd


@pytest.mark.parametrize("sensor_wired", [True, False])
def test_flash_runs_mpremote_then_checks_the_firmware(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture, sensor_wired: bool) -> None:
    import threading

    from slider_stack.cli import main

    fake = tmp_path / "bin" / "mpremote"  # a stand-in for mpremote: records its arguments, touches nothing
    fake.parent.mkdir()
    fake.write_text(f"#!/bin/sh\necho \"$@\" > {tmp_path / 'args'}\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:{__import__('os').environ['PATH']}")
    done = threading.Event()
    with PtyPico(tmp_path / "pico") as port:  # the board after its reset: the firmware's lines on its port
        pico = FirmwarePico(PtyUsb(port, block_s=0.2), MOTION)
        if not sensor_wired:
            pico.model.answering = False
        # The board runs until the check is over, however long the host takes to open the port: lines written
        # while nobody reads are dropped after block_s, and the firmware says its state again (every 2 s of its
        # clock), so the check's answer does not depend on how fast this machine is. --check-s only bounds a failure.
        board = threading.Thread(target=pico.run, args=(float("inf"), done.is_set), daemon=True)
        board.start()
        try:
            rc = main(["imu", "flash", "--port", port.path, "--check-s", "300"])
        finally:
            done.set()
            board.join(10)
    captured = capsys.readouterr()
    args = (tmp_path / "args").read_text().split()
    assert args[:2] == ["connect", port.path] and args[-1] == "reset"
    assert [a for a in args if a.startswith(":")] == [":" + n for n in image()]
    if sensor_wired:
        assert rc == 0 and "the firmware is up" in captured.out
    else:
        assert rc == 3 and "has no sensor" in captured.err and "check the wiring" in captured.err


def test_flash_help_explains_the_steps(capsys: pytest.CaptureFixture) -> None:
    from slider_stack.cli import main

    with pytest.raises(SystemExit):
        main(["imu", "flash", "--help"])
    out = capsys.readouterr().out
    for words in ("BOOTSEL", "uf2", "GP4", "GP5", "0x6A", "0x6B", "mpremote", "still", "listen --stats"):
        assert words in out, words


def test_listen_without_a_board_exits_nonzero(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from slider_stack.cli import main

    assert main(["imu", "listen", "--port", str(tmp_path / "none"), "--seconds", "0.2", "--stats"]) == 1
    assert "no board at" in capsys.readouterr().err


def test_firmware_dir_is_where_flash_looks() -> None:
    assert (FIRMWARE_DIR / "main.py").is_file()
    with pytest.raises(FileNotFoundError, match="--src"):
        image(Path("/nonexistent"))
