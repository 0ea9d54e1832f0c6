"""`slider bringup scan|calibrate|check|stand` (a new build's wiring and zeros, before its first walk) and
`slider doctor` (is this computer ready to run the robot)."""

from __future__ import annotations

import argparse
import json
import signal
from pathlib import Path
from typing import Any

from slider_stack import config as C

from slider_stack.bringup.config import BringupConfig
from slider_stack.bringup.doctor import gather
from slider_stack.bringup.log import BringupLog, write_report
from slider_stack.bringup.operator import FixedOperator, TtyOperator, TwinOperator
from slider_stack.bringup.overlay import load_calibration, record_path, write_calibration
from slider_stack.hardware.imu.serial_reader import SerialConfig, SerialImuReader
from slider_stack.robot import description as D
from slider_stack.twin import miswiring as M
from slider_stack.twin import rehearse

PROCEDURE = """\
Bring-up of a real robot, step by step (each step refuses, naming every problem, until the one before passed):

  0. slider doctor                 real-time privilege, CAN at 1 Mbit/s or slcan adapters, USB latency, IMU rate
  1. Hang the robot on the gantry, feet clear; fit the calibration jig (hip rolls, slides and feet at their
     nominal pose). Power the motors.
  2. slider bringup scan           which ids answer on which bus, reply length; every mismatch with the description
                                   (missing, extra, on the other bus, another firmware) is named. Nothing is enabled.
  3. slider bringup calibrate      each hip pitch moved alone, a little (you confirm what moved), then homed alone
                                   against its stop (kp = 0, bounded torque, stall found from velocity); rolls,
                                   slides and feet are read in the jig. Writes the calibration overlay (--calibration:
                                   a description that extends --robot's, each motor's zero_offset by name; walk
                                   with slider --robot FILE walk) and its record (FILE.json).
  4. slider bringup check          every start: the rotor-turn check (a power cycle away from the calibration pose
                                   shifts a joint by 2*pi/gear) before anything is enabled, then all motors hold at
                                   low gains, you take the jig off, each motor moves alone and you confirm the joint
                                   and the way it moves; a reversed or swapped motor is named and nothing goes on.
  5. slider bringup stand          check, then the soft start to the stance (gains ramped) on your go-ahead, you lower
                                   the gantry and release; then slider walk with the calibrated description.

Every motion is bounded in speed, torque and range; an unanswered question, a silent motor, a joint past its limits
or Ctrl-C disables every motor; the motors' own CAN timeout covers a killed process. Each run writes an MCAP log
and a JSON report (--out-dir).

Rehearse on the twin: slider bringup rehearse --seeds 10 --json (per seed: a build with hidden offsets and stop
errors, calibrate, then the real-time slider walk with the overlay and without it; the summary JSON last).
"""


def _twin_parts(args: argparse.Namespace) -> tuple[Any, Any]:
    from slider_stack.bringup.io import LockstepIO
    from slider_stack.twin.plant import TwinConfig, TwinPlant

    truth = D.load(args.robot) if getattr(args, "robot", None) else D.default()
    mw = M.from_options(truth, args.miswire or "{}", args.miswire_seed, tuple(args.power_cycle or ()))
    return LockstepIO(plant := TwinPlant(truth, TwinConfig(firmware_watchdog_s=0.2), mw)), plant


def _io(args: argparse.Namespace) -> Any:
    import can

    from slider_stack.bringup.io import CanIO, parse_bus_spec

    specs = args.bus or ["can0=socketcan:can0", "can1=socketcan:can1"]
    buses = {}
    for spec in specs:
        name, kw = parse_bus_spec(spec)
        try:
            buses[name] = can.Bus(**kw)
        except (can.CanError, OSError, ValueError) as e:
            for b in buses.values():
                b.shutdown()
            raise ValueError(f"--bus {spec}: cannot open it: {e} (slider doctor says what is missing)") from e
    reader = None
    if args.imu:
        reader = SerialImuReader(SerialConfig(port=args.imu)).start()
    return CanIO(buses, reader)


def _bringup(args: argparse.Namespace) -> int:
    from slider_stack.bringup import session as S

    step = args.step
    if step == "rehearse":
        first = 100 if args.miswire_seed is None else args.miswire_seed
        return rehearse.main(range(first, first + args.seeds), args.seconds, args.vx, args.out_dir, args.json,
                    getattr(args, "robot", None))
    cfg = BringupConfig.from_dict(C.read(args.config), args.config) if args.config else BringupConfig()
    record: dict[str, Any] = {}
    if step in ("check", "stand"):
        desc, record = load_calibration(args.calibration)  # the overlay names the description it calibrates
    else:
        desc = D.load(args.robot) if getattr(args, "robot", None) else D.default()
    plant = None
    if args.twin:
        io, plant = _twin_parts(args)
    else:
        io = _io(args)
    operator = {"tty": lambda: TtyOperator(), "yes": lambda: FixedOperator(),
                "twin": lambda: TwinOperator(plant, accept=not args.refuse_shift)}[
        args.operator or ("twin" if args.twin else "tty")]()
    if args.operator == "twin" and plant is None:
        raise ValueError("--operator twin needs --twin (a person watching the twin)")
    out_dir = Path(args.out_dir or "bringup")
    log = BringupLog(out_dir / f"bringup_{step}.mcap")
    s = S.Session(io, desc, cfg, operator, log)

    def on_signal(signum: int, frame: object) -> None:
        s.disable_all()
        log.event(io.now(), "abort", f"signal {signum}: motors disabled")
        log.close()
        raise SystemExit(128 + signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    report: dict[str, Any] = {"step": step, "twin": bool(args.twin)}
    rc = 0
    try:
        if step == "scan":
            report.update(S.scan(s))
            rc = 0 if report["ok"] else 1
        elif step == "calibrate":
            res = S.calibrate(s)
            robot = getattr(args, "robot", None)
            res["record"]["robot"] = str(Path(robot).resolve()) if robot else None
            path = write_calibration(args.calibration, res["offsets"], res["record"],
                                     "zero offsets from slider bringup calibrate: slider --robot THIS_FILE walk")
            report.update(ok=True, offsets=res["offsets"], calibration=str(path), record=str(record_path(path)))
        else:
            res = S.check(s, record) if step == "check" else S.stand(s, record, release=not args.no_release)
            report.update(res)
            if res.get("corrections"):
                offsets = {m.name: m.zero_offset for m in s.desc.motors}
                for n, d in res["corrections"].items():
                    record["hung_readings"][n] += d  # the record of this power-up
                write_calibration(args.calibration, offsets, record, "zero offsets from slider bringup calibrate, "
                                  "corrected for the rotor turns of a power cycle by slider bringup check")
                report["calibration"] = str(args.calibration)
    except S.Refused as e:
        report.update(ok=False, refused=e.reason, findings=[f.as_dict() for f in e.findings])
        rc = 1
    except S.BringupAbort as e:
        report.update(ok=False, aborted=e.reason)
        rc = 1
    finally:
        s.disable_all()
        report["limits"] = S.limits_summary(s)
        report["events"] = log.events
        log.close()
        io.close()
    report["log"] = str(log.path)
    write_report(out_dir / f"bringup_{step}.json", report)
    if args.json:
        print(json.dumps({k: v for k, v in report.items() if k != "events"}, default=str))
    else:
        _print_report(report)
    return rc


def _print_report(r: dict[str, Any]) -> None:
    status = "OK" if r.get("ok") else "REFUSED" if "refused" in r else "ABORTED" if "aborted" in r else "NOT OK"
    print(f"bringup {r['step']}: {status}")
    for key in ("refused", "aborted"):
        if key in r:
            print(f"  {key}: {r[key]}")
    for f in r.get("findings", []):
        print(f"  - [{f['kind']}] {f['message']}")
    for n, off in (r.get("offsets") or {}).items():
        print(f"  {n:18s} zero_offset {off:+.5f}")
    for t in r.get("turns", []):
        if t["turns"]:
            print(f"  {t['motor']}: {t['turns']:+d} rotor turn(s)")
    if "calibration" in r:
        print(f"  calibration: {r['calibration']}")
    lim = r.get("limits", {})
    if lim:
        worst = max(lim["max_command_torque_nm"], key=lambda n: lim["max_command_torque_nm"][n] /
                    lim["torque_limit_nm"][n])
        print(f"  largest commanded torque: {worst} {lim['max_command_torque_nm'][worst]:.2f} of "
              f"{lim['torque_limit_nm'][worst]:.1f} Nm; most motors enabled at once: {lim['max_enabled_at_once']}")
    print(f"  log: {r.get('log')}")


def _doctor(args: argparse.Namespace) -> int:
    desc = D.load(args.robot) if getattr(args, "robot", None) else D.default()
    buses = list(dict.fromkeys(m.bus for m in desc.motors))
    checks = gather(buses, args.imu, args.imu_seconds)
    if args.json:
        print(json.dumps({"ok": all(c.status != "fail" for c in checks), "checks": [c.as_dict() for c in checks]}))
    else:
        for c in checks:
            print(f"{c.status.upper():4s}  {c.name:13s} {c.detail}")
            if c.fix:
                print(f"      fix: {c.fix}")
    return 0 if all(c.status != "fail" for c in checks) else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider bringup` and `slider doctor`."""
    b = sub.add_parser("bringup", help="a new build's wiring, zero offsets and first stand (scan, calibrate, "
                       "check, stand)", description=PROCEDURE, formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument("step", choices=("scan", "calibrate", "check", "stand", "rehearse"))
    b.add_argument("--bus", action="append", metavar="NAME=IFACE:CHANNEL",
                   help="a bus (repeat): can0=socketcan:can0 (default both legs on socketcan), can1=slcan:/dev/ttyACM1")
    b.add_argument("--imu", metavar="PORT", help="the Pico's serial port (e.g. /dev/ttyACM0)")
    b.add_argument("--calibration", default="bringup/calibration.toml", metavar="FILE.toml",
                   help="the calibration overlay calibrate writes and check/stand read (default %(default)s; its "
                        "record is FILE.json)")
    b.add_argument("--config", metavar="FILE", help="bring-up settings (BringupConfig keys), TOML, YAML or JSON")
    b.add_argument("--operator", choices=("tty", "yes", "twin"),
                   help="who answers: tty (default), yes (every answer yes: scripted rigs only), twin (--twin)")
    b.add_argument("--out-dir", help="where the MCAP log and JSON report go (default bringup; rehearse: a fresh "
                   "temporary folder for its calibrations and walks)")
    b.add_argument("--no-release", action="store_true", help="stand: stay on the lowered gantry")
    b.add_argument("--twin", action="store_true", help="rehearse on the twin's plant in this process (lockstep "
                   "clock); its build's faults from --miswire/--miswire-seed, hidden from bring-up")
    b.add_argument("--miswire", metavar="JSON", help="twin: the build's faults (twin/miswiring.py Miswiring keys)")
    b.add_argument("--miswire-seed", type=int, help="twin: random hidden offsets and stop errors from this seed")
    b.add_argument("--power-cycle", action="append", metavar="MOTOR[=TURNS]",
                   help="twin: the motor came up TURNS rotor turns away (a power cycle away from the calibration pose)")
    b.add_argument("--refuse-shift", action="store_true", help="twin operator: refuse rotor-turn corrections")
    b.add_argument("--seeds", type=int, default=10, help="rehearse: how many builds (default %(default)s, seeds "
                   "from --miswire-seed, default 100)")
    b.add_argument("--seconds", type=float, default=20.0, help="rehearse: each walk's seconds (default %(default)s)")
    b.add_argument("--vx", type=float, default=0.5, help="rehearse: the walks' speed, m/s (default %(default)s)")
    b.add_argument("--json", action="store_true", help="print the report as one JSON line (rehearse: one per seed, "
                   "the summary last)")
    b.set_defaults(func=_bringup)
    d = sub.add_parser("doctor", help="is this computer ready to run the robot (RT, CAN, USB latency, IMU, clock)")
    d.add_argument("--imu", default="/dev/ttyACM0", help="the Pico's serial port (default %(default)s)")
    d.add_argument("--imu-seconds", type=float, default=1.0, help="how long to count IMU lines (default 1 s)")
    d.add_argument("--json", action="store_true", help="one JSON object")
    d.set_defaults(func=_doctor)

