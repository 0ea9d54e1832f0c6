"""`slider bringup rehearse`: the calibration's acceptance on the twin, seed by seed, with the commands a lab runs.

For each seed: a build with random hidden zero offsets and stop errors (``twin.miswiring.draw``), calibrated by
``slider bringup calibrate --twin`` (lockstep, the twin's scripted operator) into a fresh folder, then the
real-time ``slider walk`` on the twin running that build, once with ``--robot`` the written overlay and once with
the shipped description. Only this harness reads the build's truth (to score the recovered offsets); bring-up and
the walks see the replies, the IMU and the operator. Per seed a result, then a summary (the last line).

The core (:func:`rehearse`) takes the calibration and the walk as functions, so a test runs it with the lockstep
walk in their place; the shell runs the real commands in child processes (each walk its own DDS domain and CPUs).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from slider_stack import progress
from slider_stack.robot import description as D
from slider_stack.twin import miswiring as M

OFFSET_TOL_RAD = 0.01  # the acceptance: every offset within this of the hidden value
DISTANCE_FRACTION = 0.8  # the calibrated walk covers at least this part of the commanded distance, without a fall
REFUSED = "the harness did not let go"  # slider walk's reason when the stack never stood well enough to release
ERROR = "error: "  # a walk that gave no result (its command failed): neither a walk nor a refusal

Calibrate = Callable[[int, Path], dict[str, float]]  # (seed, overlay path) -> calibrated offsets (motor rad)
Walk = Callable[[str | None, str, Path], dict[str, Any]]  # (robot or None, miswire JSON, run dir) -> walk summary


def build(desc: D.RobotDescription, seed: int) -> M.Miswiring:
    """The hidden build of ``seed``: the same draw ``slider bringup calibrate --twin --miswire-seed SEED`` makes."""
    return M.draw(desc, seed)


def walk_miswire(mw: M.Miswiring) -> str:
    """The build's offsets and stop errors as ``slider walk --miswire`` JSON (no gantry or jig: the walk's twin
    starts in its own harness)."""
    return json.dumps({"offsets": dict(mw.offsets), "stop_error": {k: list(v) for k, v in mw.stop_error.items()}})


def offset_errors(desc: D.RobotDescription, mw: M.Miswiring, offsets: Mapping[str, float]) -> dict[str, float]:
    """Calibrated minus true zero offset per motor (rad at the motor): the truth is the description's offset plus
    the build's hidden one."""
    return {m.name: float(offsets[m.name] - (m.zero_offset + mw.offset(m))) for m in desc.motors}


def walk_outcome(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a walk's summary the acceptance reads: whether the stack refused to start (the harness never let
    go), whether it walked at all (not refused, no error), fell, and the fraction of the commanded distance."""
    reason = str(summary.get("reason"))
    refused = reason.startswith(REFUSED) if "released" not in summary else not summary["released"]
    started = not refused and not reason.startswith(ERROR)
    dist, cmd = summary.get("distance_m"), summary.get("commanded_distance_m")
    frac = float(dist) / float(cmd) if started and isinstance(dist, (int, float)) and math.isfinite(dist) and cmd \
        else 0.0
    return {"reason": reason, "refused": refused, "started": started, "fell": bool(summary.get("falls")),
            "distance_m": dist if isinstance(dist, (int, float)) and math.isfinite(dist) else None,
            "commanded_distance_m": cmd, "distance_fraction": round(frac, 4)}


def judge(err_max: float, with_overlay: Mapping[str, Any], without: Mapping[str, Any]) -> dict[str, bool]:
    """The acceptance of one seed: offsets within the tolerance; with the overlay the walk ran to its end without
    a fall over >= 80 % of the distance; without it the walk refused to start or fell."""
    walks = (with_overlay["started"] and not with_overlay["fell"] and with_overlay["reason"] == "done"
             and with_overlay["distance_fraction"] >= DISTANCE_FRACTION)
    return {"offsets_ok": err_max <= OFFSET_TOL_RAD, "walks_with_overlay": bool(walks),
            "refused_or_fell_without": bool(without["refused"] or without["fell"])}


def run_seed(desc: D.RobotDescription, seed: int, folder: Path, calibrate: Calibrate, walk: Walk) -> dict[str, Any]:
    """One seed: calibrate into ``folder``/calibration.toml, walk with and without it; the seed's result."""
    t0 = time.monotonic()
    mw = build(desc, seed)
    overlay = folder / "calibration.toml"
    try:
        offsets = calibrate(seed, overlay)
    except RuntimeError as e:  # refused or failed: this seed fails, the sweep goes on
        skipped = walk_outcome({"reason": f"{ERROR}no calibration"})
        return {"seed": seed, "offset_error_max_rad": None, "worst_motor": None, "calibration": None, "error": str(e),
                "with_overlay": skipped, "without_overlay": skipped, "offsets_ok": False, "walks_with_overlay": False,
                "refused_or_fell_without": False, "ok": False, "wall_s": round(time.monotonic() - t0, 1)}
    err = offset_errors(desc, mw, offsets)
    worst = max(err, key=lambda n: abs(err[n]))
    miswire = walk_miswire(mw)
    with_overlay = walk_outcome(walk(str(overlay), miswire, folder / "walk_with"))
    without = walk_outcome(walk(None, miswire, folder / "walk_without"))
    verdict = judge(abs(err[worst]), with_overlay, without)
    return {"seed": seed, "offset_error_max_rad": abs(err[worst]), "worst_motor": worst, "calibration": str(overlay),
            "with_overlay": with_overlay, "without_overlay": without, **verdict, "ok": all(verdict.values()),
            "wall_s": round(time.monotonic() - t0, 1)}


def summarise(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The sweep's summary: the largest offset error, the calibrated walks' falls and distance, the uncalibrated
    walks' refusals and falls, and whether every seed met the acceptance."""
    w = [r["with_overlay"] for r in results]
    wo = [r["without_overlay"] for r in results]
    return {
        "summary": True,
        "seeds": [r["seed"] for r in results],
        "offset_error_max_rad": max((r["offset_error_max_rad"] for r in results
                                     if r["offset_error_max_rad"] is not None), default=None),
        "offset_tolerance_rad": OFFSET_TOL_RAD,
        "seeds_offsets_ok": sum(r["offsets_ok"] for r in results),
        "with_overlay": {"walked": sum(r["walks_with_overlay"] for r in results), "fell": sum(x["fell"] for x in w),
                         "failed": sum(x["reason"].startswith(ERROR) for x in w),
                         "min_distance_fraction": min((x["distance_fraction"] for x in w), default=None)},
        "without_overlay": {"refused": sum(x["refused"] for x in wo), "fell": sum(x["fell"] for x in wo),
                            "walked": sum(x["started"] and not x["fell"] for x in wo),
                            "failed": sum(x["reason"].startswith(ERROR) for x in wo)},
        "seeds_ok": sum(r["ok"] for r in results),
        "ok": bool(results) and all(r["ok"] for r in results),
        "wall_s": round(sum(r["wall_s"] for r in results), 1),
    }


def rehearse(desc: D.RobotDescription, seeds: Sequence[int], out_dir: Path, calibrate: Calibrate, walk: Walk,
             emit: Callable[[dict[str, Any]], None] = lambda r: None) -> dict[str, Any]:
    """Every seed (each in ``out_dir``/seedNNN), ``emit`` called with each result as it comes; the summary."""
    results = []
    for seed in seeds:
        folder = out_dir / f"seed{seed:03d}"
        folder.mkdir(parents=True, exist_ok=True)
        results.append(run_seed(desc, seed, folder, calibrate, walk))
        emit(results[-1])
    return {**summarise(results), "out_dir": str(out_dir)}


# ------------------------------------------------------------------------------- the shell: the real commands


def slider_argv(*args: str) -> list[str]:
    """The ``slider`` command line in a child process of this interpreter (this checkout's package)."""
    return [sys.executable, "-m", "slider_stack.cli", *args]


def calibrate_argv(seed: int, overlay: Path) -> list[str]:
    """``slider bringup calibrate`` on the lockstep twin of ``seed``'s build, answered by the twin's operator."""
    return slider_argv("bringup", "calibrate", "--twin", "--miswire-seed", str(seed), "--operator", "twin",
                       "--calibration", str(overlay), "--out-dir", str(overlay.parent), "--json")


def walk_argv(robot: str | None, miswire: str, run_dir: Path, seconds: float, vx: float) -> list[str]:
    """The real-time ``slider walk`` (the default graph) on the twin as ``miswire``'s build; ``robot``: the
    description the robot's nodes run (the calibration overlay), None for the shipped one."""
    return slider_argv(*(("--robot", robot) if robot else ()), "walk", "--miswire", miswire, "--seconds",
                       f"{seconds:g}", "--vx", f"{vx:g}", "--run-dir", str(run_dir), "--json")


def _last_json(argv: list[str], what: str) -> dict[str, Any]:
    """Run a child (stderr shown as it goes) and read the JSON object of its last stdout line."""
    proc = subprocess.run(argv, stdout=subprocess.PIPE, text=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"{what}: exit {proc.returncode} and no JSON result: {' '.join(argv)}")
    return json.loads(lines[-1])


def cli_calibrate(seed: int, overlay: Path) -> dict[str, float]:
    """``slider bringup calibrate --twin`` in a child process; its offsets (RuntimeError if it refused)."""
    report = _last_json(calibrate_argv(seed, overlay), f"calibrate seed {seed}")
    if not report.get("ok"):
        raise RuntimeError(f"calibrate seed {seed}: {report.get('refused') or report.get('aborted')}")
    return {k: float(v) for k, v in report["offsets"].items()}


def cli_walk(seconds: float, vx: float) -> Walk:
    """The real-time ``slider walk`` in a child process, as a :data:`Walk` (a failed command: reason ``error: ...``,
    the sweep goes on)."""
    def walk(robot: str | None, miswire: str, run_dir: Path) -> dict[str, Any]:
        try:
            return _last_json(walk_argv(robot, miswire, run_dir, seconds, vx), "walk")
        except (RuntimeError, json.JSONDecodeError) as e:
            return {"reason": f"{ERROR}{e}"}

    return walk


def format_result(r: Mapping[str, Any]) -> str:
    """One seed's line for a person."""
    if r.get("error"):
        return f"seed {r['seed']}: calibration failed: {r['error']}  -> NOT OK"
    w, wo = r["with_overlay"], r["without_overlay"]
    without = ("refused to start" if wo["refused"] else "fell" if wo["fell"] else wo["reason"] if not wo["started"]
               else f"walked {wo['distance_fraction']:.0%} (no fall)")
    return (f"seed {r['seed']}: offsets max error {r['offset_error_max_rad']:.4f} rad ({r['worst_motor']}); with the "
            f"overlay {'fell' if w['fell'] else 'no fall'}, {w['distance_fraction']:.0%} of the distance "
            f"({w['reason']}); without it {without}  -> {'OK' if r['ok'] else 'NOT OK'}")


def main(seeds: Sequence[int], seconds: float, vx: float, out_dir: str | None, as_json: bool,
         robot: str | None = None) -> int:
    """The command: every seed through the real commands; per-seed lines, the summary JSON object last."""
    if robot:
        raise ValueError("bringup rehearse calibrates the twin of the shipped description; drop --robot")
    if not seeds:
        raise ValueError("--seeds must be at least 1")
    desc = D.default()
    folder = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="slider-rehearse-"))
    progress.note(f"rehearse: {len(seeds)} seed(s), calibration and walks in {folder}")

    def emit(r: dict[str, Any]) -> None:
        print(json.dumps(r) if as_json else format_result(r), flush=True)

    summary = rehearse(desc, seeds, folder, cli_calibrate, cli_walk(seconds, vx), emit)
    print(json.dumps(summary), flush=True)
    return 0 if summary["ok"] else 1
