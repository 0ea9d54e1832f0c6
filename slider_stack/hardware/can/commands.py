"""`slider can encode|decode` (the MIT frames by hand) and `slider motors status|enable|disable` (a real bus)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from slider_stack.hardware.can import models as M
from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.errors import BusError
from slider_stack.robot.commands import description_from_args


def _ranges(args: argparse.Namespace) -> M.Ranges:
    return M.ranges(args.model, args.firmware, description_from_args(args))


def _encode(args: argparse.Namespace) -> int:
    r = _ranges(args)
    if args.special:
        data = {"enable": P.ENABLE, "disable": P.DISABLE, "zero": P.ZERO}[args.special]
        fields: dict[str, Any] = {"special": args.special}
    else:
        cmd = P.Command(args.p, args.v, args.kp, args.kd, args.t)
        data = P.encode_command(cmd, r)
        sent = P.decode_command(data, r)
        fields = {"p": sent.p, "v": sent.v, "kp": sent.kp, "kd": sent.kd, "t": sent.t,
                  "clamped": [k for k, x, lo, hi in (("p", args.p, -r.p_max, r.p_max), ("v", args.v, -r.v_max, r.v_max),
                                                     ("kp", args.kp, 0, r.kp_max), ("kd", args.kd, 0, r.kd_max),
                                                     ("t", args.t, -r.t_max, r.t_max)) if not lo <= x <= hi]}
    out = {"id": args.id, "hex": data.hex(), **fields, "ranges": r.as_dict()}
    _print(out, args.json, f"id {args.id}: {data.hex(' ')}")
    return 0


def _decode(args: argparse.Namespace) -> int:
    r = _ranges(args)
    try:
        data = bytes.fromhex(args.hex.replace(" ", "").replace(":", ""))
    except ValueError as e:
        raise ValueError(f"HEX must be hexadecimal bytes, e.g. 0180007ff7ff: {e}") from e
    kind = P.special_kind(data)
    if kind:
        out: dict[str, Any] = {"id": args.id, "hex": data.hex(), "special": kind}
    elif args.command:
        c = P.decode_command(data, r)
        out = {"id": args.id, "hex": data.hex(), "p": c.p, "v": c.v, "kp": c.kp, "kd": c.kd, "t": c.t}
    else:
        rep = P.decode_reply(data, r)
        out = {"id": rep.motor_id, "hex": data.hex(), "position": rep.position, "velocity": rep.velocity,
               "torque": rep.torque, "temperature": rep.temperature, "error": rep.error,
               "error_text": None if rep.error is None else P.ERROR_CODES.get(rep.error, "unknown")}
    out["ranges"] = r.as_dict()
    _print(out, args.json, data.hex(" "))
    return 0


def _print(out: dict[str, Any], as_json: bool, head: str) -> None:
    if as_json:
        print(json.dumps(out))
        return
    print(head)
    for k, v in out.items():
        if k not in ("hex", "ranges"):
            print(f"  {k:>12}: {v:.5f}" if isinstance(v, float) else f"  {k:>12}: {v}")
    r = out["ranges"]
    print(f"  ranges {r['model']} ({r['firmware']}): P +-{r['p_max']} rad, V +-{r['v_max']} rad/s, "
          f"T +-{r['t_max']} Nm, KP 0..{r['kp_max']}, KD 0..{r['kd_max']}")


def _motors(args: argparse.Namespace) -> int:
    from slider_stack.hardware.can.bus import BusConfig, open_bus
    from slider_stack.hardware.can.manager import MotorManager, MotorSpec

    desc = description_from_args(args)
    on_bus = [m for m in desc.motors if m.bus == args.bus]
    if args.ids:
        by_id = {m.can_id: m for m in on_bus}
        specs = [MotorSpec.from_description(by_id[i], args.firmware) if i in by_id else
                 MotorSpec(f"id{i}", i, M.ranges(args.model, args.firmware, desc)) for i in args.ids]
    else:
        specs = [MotorSpec.from_description(m, args.firmware) for m in on_bus]
    if not specs:
        raise ValueError(f"no motors on bus {args.bus!r} in the description; pass --ids")
    opts = (("robot", args.robot),) if args.interface == "ak_emulator" and args.robot else ()
    cfg = BusConfig(args.interface, args.bus if args.channel is None else args.channel, args.bitrate, opts)
    try:
        bus = open_bus(cfg)
    except BusError as e:
        print(f"slider motors: {e} (on the robot: `ip link set {cfg.channel} up type can bitrate {args.bitrate}`)",
              file=sys.stderr)
        return 2
    try:
        with MotorManager(bus, specs, args.bus) as mgr:
            since = time.monotonic()
            if args.action == "enable":
                mgr.enable()
            elif args.action == "disable":
                mgr.disable()
            else:
                time.sleep(args.listen)  # a running controller's replies answer without touching the motors
                silent = [m.spec.name for m in mgr.motors if m.state.stamp < since]
                if silent and not args.passive:
                    mgr.disable(silent)  # the disable frame is the one query that cannot move a motor
            mgr.wait_replies(since, args.timeout)
            rows = [{"name": m.spec.name, "id": m.spec.can_id, "model": m.spec.ranges.model,
                     "answered": s.stamp >= since, "position": s.position, "velocity": s.velocity,
                     "torque": s.torque, "temperature": s.temperature, "error": s.error}
                    for m, s in zip(mgr.motors, mgr.states())]
            stats = mgr.stats()
    finally:
        bus.shutdown()
    if args.json:
        print(json.dumps({"bus": args.bus, "action": args.action, "motors": rows,
                          "ignored_frames": stats.ignored, "last_problem": stats.last_problem}))
    else:
        for r in rows:
            state = (f"pos {r['position']:+8.4f} rad  vel {r['velocity']:+7.3f}  torque {r['torque']:+7.3f} Nm  "
                     f"temp {r['temperature']}  error {r['error']}" if r["answered"] else "no reply")
            print(f"{r['name']:>18} id {r['id']:>3} {r['model']:>8}: {state}")
        if stats.ignored:
            print(f"ignored frames: {stats.ignored} ({stats.last_problem})")
    return 0 if all(r["answered"] for r in rows) else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider can` and `slider motors`."""
    p = sub.add_parser("can", help="encode or decode AK motor (MIT protocol) CAN frames",
                       description="Encode a command or decode a frame of the MIT mini-cheetah protocol the "
                       "CubeMars AK motors speak, with the model's ranges (--json: id, hex, the fields, ranges).")
    csub = p.add_subparsers(dest="can_command", metavar="ACTION")
    e = csub.add_parser("encode", help="pack a command (or a special frame) into its 8 bytes",
                        description="Pack position/velocity/kp/kd/torque into an MIT command frame, clamping each "
                        "field to the model's range (clamped fields are listed).")
    d = csub.add_parser("decode", help="unpack a reply (6/7/8 bytes), a command (--command) or a special frame",
                        description="Unpack HEX as a motor reply (id, position, velocity, torque, temperature, "
                        "error), as a command with --command, or recognise enable/disable/zero.")
    for q in (e, d):
        q.add_argument("--model", default="AK10-9",
                       help=f"AK model (default AK10-9): {', '.join(M.known_models())}")
        q.add_argument("--firmware", help="firmware variant of the model's ranges (default: the description's)")
        q.add_argument("--id", type=int, default=None, help="CAN id to show with the frame")
        q.add_argument("--json", action="store_true", help="print one JSON object")
    for name, default in (("p", 0.0), ("v", 0.0), ("kp", 0.0), ("kd", 0.0), ("t", 0.0)):
        e.add_argument(f"--{name}", type=float, default=default, help=f"{name} (default {default})")
    e.add_argument("--special", choices=("enable", "disable", "zero"), help="a special frame instead")
    e.set_defaults(func=_encode)
    d.add_argument("hex", metavar="HEX", help="frame data in hex, e.g. 0180007ff7ff1e00")
    d.add_argument("--command", action="store_true", help="decode as a command (host to motor)")
    d.set_defaults(func=_decode)

    m = sub.add_parser("motors", help="status, enable or disable the motors of one bus",
                       description="Talk to the motors of one bus (ids from the robot description, or --ids). "
                       "status listens first, then queries motors that were silent with the disable frame (the "
                       "one query that cannot move a motor; --passive only listens). Exit 1 if a motor is silent.")
    m.add_argument("action", choices=("status", "enable", "disable"), help="what to do")
    m.add_argument("--bus", default="can0", help="bus name in the description (default can0)")
    m.add_argument("--channel", help="interface channel if it differs from --bus (e.g. /dev/ttyACM0)")
    m.add_argument("--interface", default="socketcan", help="python-can interface (socketcan, slcan, ak_emulator)")
    m.add_argument("--bitrate", type=int, default=1_000_000, help="bit/s (default 1000000)")
    m.add_argument("--ids", type=int, nargs="+", help="CAN ids to talk to (default: the description's)")
    m.add_argument("--model", default="AK60-6", help="model for --ids not in the description (default AK60-6)")
    m.add_argument("--firmware", help="firmware variant of the ranges")
    m.add_argument("--listen", type=float, default=0.2, help="status: seconds to listen first (default 0.2)")
    m.add_argument("--passive", action="store_true", help="status: only listen, send nothing")
    m.add_argument("--timeout", type=float, default=0.3, help="seconds to wait for replies (default 0.3)")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    m.set_defaults(func=_motors)
