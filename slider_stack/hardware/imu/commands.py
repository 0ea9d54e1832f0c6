"""`slider imu listen` and `slider imu emulate`: read the Pico's serial lines; stand in for the Pico on a pty."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import asdict

from slider_stack.hardware.imu.filter import PICO_RATE_HZ
from slider_stack.hardware.imu.protocol import PICO_BAUD
from slider_stack.hardware.imu.serial_reader import DEFAULT_PORT, ReaderStats, SerialConfig, SerialImuReader


def _summary(st: ReaderStats) -> str:
    d = st.decode
    bad = ", ".join(f"{k} {v}" for k, v in asdict(d).items() if k != "accepted" and v)
    return (f"{'connected' if st.connected else 'waiting  '} rate {st.rate_hz:6.1f} Hz  accepted {d.accepted}  "
            f"rejected {d.rejected}{' (' + bad + ')' if bad else ''}  reconnects {max(0, st.connects - 1)}")


def _listen(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    config = SerialConfig(port=args.port, baud=args.baud)
    reader = SerialImuReader(config).start()
    t0 = time.monotonic()
    try:
        while args.seconds is None or time.monotonic() - t0 < args.seconds:
            time.sleep(min(args.interval, max(0.01, (args.seconds or 1e9) - (time.monotonic() - t0))))
            st = reader.stats
            line = _summary(st)
            s = reader.latest
            if s is not None and not args.json:
                line += f"  q [{', '.join(f'{v:+.3f}' for v in s.quat)}]"
            if not args.json:
                print(f"{time.monotonic() - t0:6.1f} s  {line}", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        reader.stop()
    st = reader.stats
    if args.json:
        print(json.dumps({"port": args.port, "baud": args.baud, "rate_hz": st.rate_hz, "connects": st.connects,
                          "disconnects": st.disconnects, **asdict(st.decode), "rejected": st.decode.rejected}))
    return 0


def _emulate(args: argparse.Namespace) -> int:
    import numpy as np

    from slider_stack.hardware.imu.emulator import EmulatedPico, PtyPico, stream
    from slider_stack.eval.imu import ImuNoise, add_noise, draw_bias, simulate
    from slider_stack.robot.commands import description_from_args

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


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider imu listen|emulate`."""
    p = sub.add_parser("imu", help="the Pico IMU: listen to its serial lines, or emulate it on a pty",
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
    ep.set_defaults(func=_emulate)
