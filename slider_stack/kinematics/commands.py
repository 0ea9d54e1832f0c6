"""`slider ankle ik|fk`: solve one foot's parallel linkage (check a foot on the robot with a level)."""

from __future__ import annotations

import argparse
import json
import math

from slider_stack.kinematics.transmission import Transmission
from slider_stack.robot.commands import description_from_args


def _transmission(args: argparse.Namespace) -> Transmission:
    return Transmission.from_description(description_from_args(args))


def _rad(args: argparse.Namespace, value: float) -> float:
    return math.radians(value) if args.deg else value


def _ik(args: argparse.Namespace) -> int:
    tr = _transmission(args)
    roll, pitch = _rad(args, args.roll), _rad(args, args.pitch)
    motors = tr.foot_ik(args.side, roll, pitch, check_motor_limits=not args.ignore_motor_limits)
    out = {
        "side": args.side,
        "roll_rad": roll,
        "pitch_rad": pitch,
        "motors": list(tr.foot_motors(args.side)),
        "motors_rad": list(motors),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{args.side} foot roll {roll:+.6f} rad ({math.degrees(roll):+.3f} deg), "
            f"pitch {pitch:+.6f} rad ({math.degrees(pitch):+.3f} deg)"
        )
        for name, m in zip(out["motors"], motors):
            print(f"  {name:>18}: {m:+.9f} rad ({math.degrees(m):+.4f} deg)")
    return 0


def _fk(args: argparse.Namespace) -> int:
    tr = _transmission(args)
    m1, m2 = _rad(args, args.m1), _rad(args, args.m2)
    roll, pitch = tr.foot_fk(args.side, m1, m2)
    out = {
        "side": args.side,
        "motors": list(tr.foot_motors(args.side)),
        "motors_rad": [m1, m2],
        "roll_rad": roll,
        "pitch_rad": pitch,
    }
    if args.json:
        print(json.dumps(out))
    else:
        names = out["motors"]
        print(f"{args.side} foot from {names[0]} {m1:+.6f} rad, {names[1]} {m2:+.6f} rad:")
        print(f"  foot_roll : {roll:+.9f} rad ({math.degrees(roll):+.4f} deg)")
        print(f"  foot_pitch: {pitch:+.9f} rad ({math.degrees(pitch):+.4f} deg)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider ankle ik` and `slider ankle fk`."""
    p = sub.add_parser(
        "ankle",
        help="ankle linkage: foot roll/pitch <-> the two ankle motor angles",
        description="Solve one foot's parallel ankle linkage exactly, from the robot description: `ik` gives the "
        "two ankle motor angles for a foot roll/pitch (closed form), `fk` the foot roll/pitch for two motor angles "
        "(Newton on the analytic Jacobian). Angles are the description's joint foot_roll/foot_pitch and the motors' "
        "own angles (after direction and zero offset), in rad; motors are listed in the description's motor order.",
    )
    asub = p.add_subparsers(dest="ankle_command", metavar="ik|fk")
    ik = asub.add_parser(
        "ik",
        help="motor angles for a foot roll/pitch",
        description="Inverse kinematics: the two ankle motor angles (rad) that put the foot at "
        "--roll/--pitch (rad, joint foot_roll/foot_pitch). Poses outside the linkage's reach or "
        "the motor limits are refused with an error.",
    )
    ik.add_argument("--roll", type=float, required=True, help="foot roll joint angle, rad")
    ik.add_argument("--pitch", type=float, required=True, help="foot pitch joint angle, rad")
    ik.add_argument("--side", choices=("right", "left"), default="right", help="which foot (default right)")
    ik.add_argument(
        "--ignore-motor-limits",
        action="store_true",
        help="solve beyond ankle.motor_limits (the linkage's reach is still required)",
    )
    ik.add_argument("--deg", action="store_true", help="--roll/--pitch are in degrees (the JSON stays in rad)")
    ik.add_argument("--json", action="store_true", help="print one JSON object with motors_rad")
    ik.set_defaults(func=_ik)
    fk = asub.add_parser(
        "fk",
        help="foot roll/pitch for two motor angles",
        description="Forward kinematics: foot roll/pitch (rad, joint foot_roll/foot_pitch) from the "
        "side's two ankle motor angles (rad), --m1 and --m2 in the description's motor order "
        "(right: right_foot_inner, right_foot_outer). Reports non-convergence as an error.",
    )
    fk.add_argument("--m1", type=float, required=True, help="first ankle motor angle of the side, rad")
    fk.add_argument("--m2", type=float, required=True, help="second ankle motor angle of the side, rad")
    fk.add_argument("--side", choices=("right", "left"), default="right", help="which foot (default right)")
    fk.add_argument("--deg", action="store_true", help="--m1/--m2 are in degrees (the JSON stays in rad)")
    fk.add_argument("--json", action="store_true", help="print one JSON object with roll_rad and pitch_rad")
    fk.set_defaults(func=_fk)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
