"""`slider imu listen|emulate|flash`: read the Pico's serial lines; stand in for it on a pty; put the firmware on it."""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import serial
from serial.tools import list_ports

from slider_stack.hardware.imu.emulator import EmulatedPico, PtyPico, stream
from slider_stack.hardware.imu.filter import PICO_RATE_HZ
from slider_stack.hardware.imu.firmware import FIRMWARE_DIR, FirmwarePico, PtyUsb, image
from slider_stack.hardware.imu.line_stats import LineStats, format_summary, summary
from slider_stack.hardware.imu.lsm6dsox_model import SwayMotion
from slider_stack.hardware.imu.protocol import PICO_BAUD, LineDecoder
from slider_stack.hardware.imu.serial_reader import DEFAULT_PORT, ReaderStats, SerialConfig, SerialImuReader
from slider_stack.robot.commands import description_from_args


def _summary(st: ReaderStats) -> str:
    d = st.decode
    bad = ", ".join(f"{k} {v}" for k, v in asdict(d).items() if k != "accepted" and v)
    return (f"{'connected' if st.connected else 'waiting  '} rate {st.rate_hz:6.1f} Hz  accepted {d.accepted}  "
            f"rejected {d.rejected}{' (' + bad + ')' if bad else ''}  reconnects {max(0, st.connects - 1)}")


def _listen(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    config = SerialConfig(port=args.port, baud=args.baud)
    lines = LineStats()
    reader = SerialImuReader(config, on_sample=lines.add).start()
    t0 = time.monotonic()

    def stats_now() -> dict:
        status = {k: reader.status(k) for k in ("boot", "bias", "perf", "sensor")}
        return summary(reader.stats, lines, status, time.monotonic())

    try:
        while args.seconds is None or time.monotonic() - t0 < args.seconds:
            time.sleep(min(args.interval, max(0.01, (args.seconds or 1e9) - (time.monotonic() - t0))))
            if args.json:
                continue
            if args.stats:
                print(f"{time.monotonic() - t0:6.1f} s\n{format_summary(stats_now())}", flush=True)
                continue
            line = _summary(reader.stats)
            s = reader.latest
            if s is not None:
                line += f"  q [{', '.join(f'{v:+.3f}' for v in s.quat)}]"
            print(f"{time.monotonic() - t0:6.1f} s  {line}", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        final = stats_now() if args.stats else None  # before stopping: "connected" as the board left it
        reader.stop()
    st = reader.stats
    if args.json:
        res = {"port": args.port, "baud": args.baud, "rate_hz": st.rate_hz, "connects": st.connects,
               "disconnects": st.disconnects, **asdict(st.decode), "rejected": st.decode.rejected}
        if final is not None:
            res.update(final)
        print(json.dumps(res))
    elif final is not None:
        print(format_summary(final), flush=True)
    if st.connects == 0:
        print(f"no board at {args.port}: nothing to open there. Is the Pico plugged in and flashed "
              f"(`slider imu flash`)? `ls /dev/serial/by-id/` lists attached boards.", file=sys.stderr)
        return 1
    return 0


def _emulate(args: argparse.Namespace) -> int:
    if args.firmware:
        return _emulate_firmware(args)

    from slider_stack.eval.imu import ImuNoise, add_noise, draw_bias, simulate

    (rec,) = simulate(description_from_args(args), seconds=10.0, settle_s=2.0, rate_hz=args.rate,
                      scenarios=(args.scenario,))
    rng = np.random.default_rng(args.seed)
    noise = ImuNoise() if not args.no_noise else ImuNoise(0, 0, 0, 0, 0)
    gyro, acc = add_noise(rec, noise, draw_bias(noise, rng), rng)
    pico = EmulatedPico(args.rate)
    with PtyPico(args.link) as port:
        print(f"emulated Pico on {port.path} (device {port.device}): {args.scenario}, {args.rate:g} Hz, "
              f"{'no noise' if args.no_noise else 'LSM6DSOX-like noise and bias'}; Ctrl-C to stop", flush=True)
        n, t0 = 0, time.monotonic()
        try:
            while args.seconds is None or time.monotonic() - t0 < args.seconds:
                left = None if args.seconds is None else args.seconds - (time.monotonic() - t0)
                k = len(gyro) if left is None else max(1, min(len(gyro), int(left * args.rate)))
                n += stream(pico, port, zip(gyro[:k], acc[:k]), realtime=True)
        except KeyboardInterrupt:
            pass
        print(f"wrote {n} lines ({port.dropped_lines} dropped: no reader)", flush=True)
    return 0


def _emulate_firmware(args: argparse.Namespace) -> int:
    if args.drop_every is not None and args.drop_every < 2:
        raise ValueError(f"--drop-every must be >= 2 (drop the lines whose seq is a multiple of it); got {args.drop_every}")
    drop = None if args.drop_every is None else (lambda seq: seq % args.drop_every == 0)
    motion = SwayMotion(gyro_noise=0.0 if args.no_noise else 0.002, acc_noise=0.0 if args.no_noise else 0.02,
                        seed=args.seed)
    with PtyPico(args.link) as port:
        usb = PtyUsb(port, drop=drop)  # waits for its reader: every loss is a chosen one (or a FIFO overrun, said)
        pico = FirmwarePico(usb, motion, extended=not args.report_line, realtime=True)
        print(f"emulated Pico (the firmware on the LSM6DSOX register model) on {port.path} (device {port.device}): "
              f"{'report' if args.report_line else 'extended'} lines at 208 Hz"
              f"{'' if drop is None else f', dropping seq % {args.drop_every} == 0'}; Ctrl-C to stop", flush=True)
        try:
            pico.run(args.seconds if args.seconds is not None else float("inf"))
        except KeyboardInterrupt:
            pass
        res = {"events": pico.model.events, "lines": usb.lines, "dropped_on_purpose": len(usb.dropped_seqs),
               "pty_dropped": port.dropped_lines, "last_seq": pico.fw.seq}
        print(json.dumps(res) if args.json else
              f"wrote {usb.lines} lines for {pico.model.events} data-ready events; dropped on purpose "
              f"{len(usb.dropped_seqs)}, by the pty (no reader) {port.dropped_lines}", flush=True)
    return 0


def _flash(args: argparse.Namespace) -> int:
    files = image(Path(args.src) if args.src else FIRMWARE_DIR)
    cmd = ["connect", args.port or "auto"]
    for name, path in files.items():
        cmd += ["cp", str(path), f":{name}", "+"]
    cmd += ["reset"]
    if args.dry_run:
        print("mpremote " + " ".join(cmd))
        return 0
    port = args.port or _find_pico()
    if port is None:
        print("no Pico found: no USB serial device with the Raspberry Pi vendor id (2e8a) is attached. Plug the "
              "Pico in (a data cable, not a charge-only one); if it has no MicroPython yet, hold BOOTSEL while "
              "plugging it in and copy the MicroPython .uf2 for the Pico onto the RPI-RP2 drive first.",
              file=sys.stderr)
        return 2
    if not Path(port).exists():
        print(f"no board at {port}: that device does not exist (`ls /dev/serial/by-id/` lists attached boards)",
              file=sys.stderr)
        return 2
    mpremote = shutil.which("mpremote")
    if mpremote is None:
        print("mpremote is not installed: install slider-stack[pico] (pip install -e '.[pico]')", file=sys.stderr)
        return 2
    cmd[1] = port
    print(f"flashing {len(files)} files to {port}: {', '.join(files)}", flush=True)
    rc = subprocess.run([mpremote, *cmd]).returncode
    if rc != 0:
        print(f"mpremote failed (exit {rc}); is the board running MicroPython, and is no other program "
              f"(slider imu listen, the IMU node) holding {port}?", file=sys.stderr)
        return rc
    if args.no_check:
        return 0
    return _check_boot(port, args.check_s)


def _find_pico() -> str | None:
    for p in list_ports.comports():
        if p.vid == PICO_USB_VID:
            return p.device
    return None


def _check_boot(port: str, seconds: float) -> int:
    """After the reset: wait for the firmware's lines (the #boot line may go out before the port reopens)."""
    dec = LineDecoder()
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (dec.stats.accepted or {"bias", "sensor"} & set(dec.last_status)):
        try:
            with serial.Serial(port, PICO_BAUD, timeout=0.1) as ser:
                while time.monotonic() < end and not (dec.stats.accepted or {"bias", "sensor"} & set(dec.last_status)):
                    dec.feed(ser.read(256))
        except (OSError, serial.SerialException):
            time.sleep(0.2)  # the board is re-enumerating after its reset
    for status in dec.status_lines:
        print(status.text)
    sensor = dec.last_status.get("sensor")
    if sensor is not None and sensor.values.get("state") in ("absent", "lost", "stalled", "error"):
        print(f"the firmware runs but has no sensor ({sensor.text}): check the wiring and the address "
              f"(0x6A, or 0x6B with DO/SDO high: ADDRESS in main.py)", file=sys.stderr)
        return 3
    if not dec.stats.accepted and "bias" not in dec.last_status:
        print(f"flashed, but no line from the firmware within {seconds:g} s: check with "
              f"`slider imu listen --stats --port {port}`", file=sys.stderr)
        return 1
    print(f"the firmware is up on {port}: {dec.stats.accepted} samples in the first seconds")
    return 0


PICO_USB_VID = 0x2E8A  # Raspberry Pi: MicroPython on the Pico enumerates with it
FLASH_HELP = """Put the IMU firmware (firmware/pico_imu, MicroPython) on a Raspberry Pi Pico, step by step:

  1. MicroPython on the Pico (once): hold BOOTSEL while plugging the Pico into USB; it appears as a drive named
     RPI-RP2; copy the MicroPython .uf2 for the Raspberry Pi Pico onto it; it reboots into MicroPython.
  2. Wire the LSM6DSOX (README, "Hardware: the Pico IMU"): 3V3(OUT) pin 36 -> VIN, GND pin 38 -> GND,
     GP4 pin 6 -> SDA, GP5 pin 7 -> SCL; address 0x6A (0x6B with DO/SDO tied to 3V3: set ADDRESS in main.py).
  3. slider imu flash [--port /dev/ttyACM0]: copies imu_app.py, lsm6dsox.py, cfstep.py and main.py with
     mpremote, resets the board and waits for its first lines (exit 3: the firmware runs but finds no sensor).
  4. Keep the robot still for the first second after power-up (gyro bias), then
     slider imu listen --stats --port /dev/ttyACM0 shows rate, lost samples, line age, bias and the Pico's cost.

Without a board attached it says so and exits 2. --dry-run prints the mpremote command instead."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider imu listen|emulate`."""
    p = sub.add_parser("imu", help="the Pico IMU: listen to its serial lines, emulate it on a pty, flash it",
                       description="The torso IMU (report 3.1): a Pico fuses the LSM6DSOX with the report's "
                       "complementary filter and prints w,x,y,z,gx,gy,gz,ax,ay,az lines at 115200 baud.")
    isub = p.add_subparsers(dest="imu_command", metavar="ACTION")
    p.set_defaults(func=lambda _args: (p.print_help(), 0)[1])

    lp = isub.add_parser("listen", help="read the Pico's serial port; print sample rate and decode counts",
                         description="Open the IMU serial port, decode the Pico's lines and print the sample rate, "
                         "accepted samples and rejected lines by reason once per interval; reconnects when the "
                         "device disappears and comes back. Never opens the port at 1200 baud (the Pico's "
                         "bootloader trigger).")
    lp.add_argument("--port", default=DEFAULT_PORT, help=f"serial device (default {DEFAULT_PORT})")
    lp.add_argument("--baud", type=int, default=PICO_BAUD, help=f"baud rate (default {PICO_BAUD}; 1200 is refused)")
    lp.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    lp.add_argument("--interval", type=float, default=1.0, help="seconds between status lines (default 1)")
    lp.add_argument("--json", action="store_true", help="print only the final counts, as one JSON object")
    lp.add_argument("--stats", action="store_true",
                    help="rate, lost samples (from the extended line's sequence number), line age, delay beyond the "
                    "fastest line (sequence timestamps), the bias and the per-sample cost the firmware reports")
    lp.set_defaults(func=_listen)

    ep = isub.add_parser("emulate", help="stand in for the Pico: simulated IMU lines on a pseudo-terminal",
                         description="Simulate the torso IMU in MuJoCo (a stand, push or walk scenario, looped), "
                         "fuse it with the report's filter as the Pico does, and write the Pico's lines to a "
                         "pseudo-terminal in real time; point `slider imu listen --port` (or the IMU node) at it.")
    ep.add_argument("--link", help="also make this symlink to the pty (a stable path, like /dev/serial/by-id)")
    ep.add_argument("--scenario", choices=("stand", "push", "walk"), default="walk", help="motion (default walk)")
    ep.add_argument("--rate", type=float, default=PICO_RATE_HZ, help=f"sample rate, Hz (default {PICO_RATE_HZ:g})")
    ep.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    ep.add_argument("--seed", type=int, default=0, help="noise and bias seed (default 0)")
    ep.add_argument("--no-noise", action="store_true", help="perfect sensor: no noise, no bias")
    ep.add_argument("--firmware", action="store_true",
                    help="run the Pico firmware itself (firmware/pico_imu, under CPython) against the LSM6DSOX "
                    "register model with a sway motion, instead of the simulated robot and the host filter; its "
                    "USB waits for a slow reader and the model waits with it (no loss but the --drop-every ones)")
    ep.add_argument("--report-line", action="store_true", help="with --firmware: the report's ten-field line")
    ep.add_argument("--drop-every", type=int, help="with --firmware: lose the lines whose seq is a multiple of N")
    ep.add_argument("--json", action="store_true", help="with --firmware: the final counts as one JSON object")
    ep.set_defaults(func=_emulate)

    fp = isub.add_parser("flash", help="copy the IMU firmware onto a Pico running MicroPython (mpremote)",
                         description=FLASH_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    fp.add_argument("--port", help="the Pico's serial device (default: the attached board with vendor id 2e8a)")
    fp.add_argument("--src", help="firmware folder (default: firmware/pico_imu of this checkout)")
    fp.add_argument("--dry-run", action="store_true", help="print the mpremote command, touch no board")
    fp.add_argument("--no-check", action="store_true", help="do not wait for the firmware's boot line")
    fp.add_argument("--check-s", type=float, default=8.0, help="seconds to wait for the boot line (default 8)")
    fp.set_defaults(func=_flash)
