"""`slider sysid record|export|fit`: excite a hung-up robot, record it, fit the model, write an overlay."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from slider_stack.extras import require
from slider_stack.progress import add_quiet_argument
from slider_stack.robot import description as D
from slider_stack.robot.commands import description_from_args
from slider_stack.sysid.excitation import ExcitationConfig
from slider_stack.sysid.plots import plot_cost, plot_trajectories
from slider_stack.sysid.recording import load, save_parquet, validate

if TYPE_CHECKING:
    from slider_stack.sysid.excitation import ExcitationConfig
    from slider_stack.sysid.recording import Recording

SOURCES = ("sim", "emulator", "can")  # sim: hung-up MuJoCo; emulator/can: the motor controller (sources.Source)


def _split(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in text.split(",") if s.strip())


def _record(args: argparse.Namespace) -> int:
    from slider_stack.sysid.sources import SimSource, record

    desc = description_from_args(args)
    joints = _split(args.joints)
    for j in joints:
        if j not in desc.joint_names:
            raise ValueError(f"--joints: unknown joint {j!r}; joints are {', '.join(desc.joint_names)}")
    cfg = ExcitationConfig(joints=joints, chirp_s=args.chirp_s, f0_hz=args.f0, f1_hz=args.f1,
                           amplitude=args.amplitude, n_steps=args.n_steps, rate_hz=desc.motor_rate_hz,
                           seed=args.seed)
    if args.source == "sim":
        robot = D.load(getattr(args, "robot", None), overlay=args.plant_overlay) if args.plant_overlay else desc
        source = SimSource(robot, noise_q=args.noise, noise_qd=20 * args.noise, seed=args.seed)
        rec = record(source, desc, cfg)
    else:
        rec = _record_controller(args, desc, cfg)
    out = save_parquet(rec, args.out)
    print(f"wrote {out}: {rec.n} ticks ({rec.t[-1]:.1f} s at {1 / rec.dt:.0f} Hz), driven {', '.join(joints)}, "
          f"source {rec.meta.get('source')}")
    return 0


def _record_controller(args: argparse.Namespace, desc: D.RobotDescription, cfg: ExcitationConfig) -> Recording:
    """Record through the motor controller: emulated motors (ak_emulator) or real buses (python-can)."""
    import can

    from slider_stack.hardware.can.controller import MotorController
    from slider_stack.sysid.sources import ControllerSource, record

    interface = "ak_emulator" if args.source == "emulator" else args.interface
    names = list(dict.fromkeys(m.bus for m in desc.motors))
    channels = dict(zip(names, _split(args.channels))) if args.channels else {n: n for n in names}
    buses = {n: can.Bus(interface=interface, channel=channels[n]) for n in names}
    try:
        with MotorController.from_description(desc, buses) as controller:
            rec = record(ControllerSource(controller, desc), desc, cfg)
    finally:
        for b in buses.values():
            b.shutdown()

    return replace(rec, meta={**rec.meta, "source": f"controller:{interface}"})


def _fit(args: argparse.Namespace) -> int:
    require("sysid")
    from slider_stack.sysid.fit import fit
    from slider_stack.sysid.overlay import write_overlay

    desc = description_from_args(args)
    rec = load(args.log)
    result = fit(rec, desc, args.params, method=args.method, max_rollouts=args.max_rollouts, seed=args.seed)
    header = (f"fitted by `slider sysid fit {args.log} --params {args.params} --method {args.method}`\n"
              f"{result.result.rollouts} rollouts, {result.result.seconds:.1f} s, final MSE {result.result.cost:.3e}"
              "\nload with slider_stack.robot.description.load(description, overlay=<this file>)")
    rows = result.table()
    if args.out:
        write_overlay(args.out, desc, result.params, result.values, header)
    if args.plot:
        plot_trajectories(rec, result.q_initial, result.q_fitted, Path(args.plot) / "trajectories.png")
        plot_cost({args.method: result.result.trace}, Path(args.plot) / "cost.png")
    if args.json:
        print(json.dumps({"params": rows, "rollouts": result.result.rollouts, "cost": result.result.cost,
                          "seconds": result.result.seconds, "out": args.out}))
        return 0
    print(f"{'parameter':<32}{'initial':>12}{'fitted':>12}{'+-1 sigma':>11}  unit")
    for r in rows:
        sigma = f"{100 * r['rel_std']:.2f}%" if np.isfinite(r["rel_std"]) else "n/a"
        print(f"{r['name']:<32}{r['initial']:>12.5g}{r['fitted']:>12.5g}{sigma:>11}  {r['unit']}")
    weak = [r["name"] for r in rows if not r["rel_std"] < 0.05]
    if weak:
        print(f"warning: {', '.join(weak)} poorly determined (> 5 % uncertainty): excite their joints more",
              file=sys.stderr)
    print(f"{result.result.rollouts} rollouts in {result.result.seconds:.1f} s; MSE {result.result.cost:.3e}"
          + (f"; wrote {args.out}" if args.out else "") + (f"; plots in {args.plot}" if args.plot else ""))
    return 0


def _export(args: argparse.Namespace) -> int:
    rec = load(args.log)
    validate(rec, description_from_args(args))
    out = save_parquet(rec, args.out)
    print(f"wrote {out}: {rec.n} ticks of {len(rec.joints)} joints")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider sysid record|export|fit`."""
    p = sub.add_parser("sysid", help="excite, record and fit the model's joint parameters",
                       description="System identification of the hung-up robot: record excitation "
                       "trajectories, then fit the MuJoCo model's gains, armature, friction and masses to them.")
    ssub = p.add_subparsers(dest="sysid_command", metavar="SUBCOMMAND")

    r = ssub.add_parser("record", help="drive joints through chirps and steps and record them (parquet)",
                        description="Drive the chosen joints of the hung-up robot (base fixed) one after another "
                        "through a ramp, a chirp, steps and a ramp back, within the joint limits and under half "
                        "the motor speed limit, and record commands and responses to parquet. --source sim "
                        "records the MuJoCo model (optionally with --plant-overlay as the 'real' robot); "
                        "--source emulator drives the motor controller on emulated AK motors; --source can drives "
                        "the real motors (hang the robot up first: its base must not touch anything).")
    r.add_argument("--joints", required=True, help="comma-separated joints to drive, e.g. right_hip_pitch")
    r.add_argument("--out", required=True, metavar="FILE.parquet", help="output recording")
    r.add_argument("--source", choices=SOURCES, default="sim", help="where the motion happens (default sim)")
    r.add_argument("--interface", default="socketcan", help="can: python-can interface (default socketcan)")
    r.add_argument("--channels", help="can: channels for the description's buses in order (default can0,can1)")
    r.add_argument("--plant-overlay", metavar="FILE.toml", help="sim: overlay giving the simulated robot "
                   "parameters other than the description's (a synthetic 'real' robot)")
    r.add_argument("--noise", type=float, default=1e-3, help="sim: position noise, rad (default 1e-3)")
    r.add_argument("--chirp-s", type=float, default=5.0, help="chirp length per joint, s (default 5)")
    r.add_argument("--f0", type=float, default=0.3, help="chirp start frequency, Hz (default 0.3)")
    r.add_argument("--f1", type=float, default=2.5, help="chirp end frequency, Hz (capped by speed limits)")
    r.add_argument("--amplitude", type=float, default=0.25, help="fraction of the half range (default 0.25)")
    r.add_argument("--n-steps", type=int, default=4, help="position steps after the chirp (default 4)")
    r.add_argument("--seed", type=int, default=0, help="step levels and noise seed (default 0)")
    r.set_defaults(func=_record)

    e = ssub.add_parser("export", help="convert a recorder MCAP to a parquet recording (checked)",
                        description="Read joint_states and joint_goals from the recorder node's MCAP, pair each "
                        "state with the goal in force, check for missing samples and unknown joints, and write "
                        "the parquet recording `slider sysid fit` reads.")
    e.add_argument("log", metavar="LOG.mcap", help="recording from the recorder node")
    e.add_argument("--out", required=True, metavar="FILE.parquet", help="output recording")
    e.set_defaults(func=_export)

    f = ssub.add_parser("fit", help="fit model parameters to a recording; write an overlay TOML",
                        description="Replay the recorded commands in MuJoCo (batched, one parameter set per "
                        "simulation) and fit the named parameters to the measured joint positions. Parameters: "
                        "<joint>.<field> or <group>.<field> (both sides tied), field kp, kd, armature, damping, "
                        "frictionloss; or <leg body>.mass. --out writes the fitted values as an overlay of the robot "
                        "description (in Python: description.load(overlay=OUT)). Progress on stderr (--quiet: none).")
    f.add_argument("log", metavar="LOG", help="recording (.parquet, or .mcap from the recorder node)")
    f.add_argument("--params", required=True, help="comma-separated, e.g. hip_pitch.kp,right_hip_roll.kd,"
                   "leg_rod.mass")
    f.add_argument("--out", metavar="OVERLAY.toml", help="write the fitted values as a description overlay")
    f.add_argument("--plot", metavar="DIR", help="write trajectories.png (measured/initial/fitted) and cost.png")
    f.add_argument("--method", choices=("mujoco", "scipy", "cma", "random"), default="mujoco",
                   help="estimator (default mujoco least squares; random = the report's Algorithm 2)")
    f.add_argument("--max-rollouts", type=int, default=2000, help="rollout budget (default 2000)")
    f.add_argument("--seed", type=int, default=0, help="seed of the stochastic estimators")
    f.add_argument("--json", action="store_true", help="print the result as one JSON object")
    add_quiet_argument(f)
    f.set_defaults(func=_fit)

    def _help(args: argparse.Namespace) -> int:
        p.print_help()
        return 0

    p.set_defaults(func=_help)
