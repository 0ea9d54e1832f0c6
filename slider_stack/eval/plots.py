"""The report's validation figures from eval results (PNG, headless matplotlib).

``impulse_curves`` (Fig. 11: success vs pure x and pure y impulse), ``impulse_map`` (Fig. 12: success over the
force grid, yellow = full success), ``sweep_plot`` (Figs. 13 and 14: success vs slope angle or step height, with
the share of trials that reached the top and crossed, and the report's full-success value marked),
``track_grid`` (the mean velocity error over the v_ref grid, each cell's fall rate written in it) and
``estimate_vs_truth`` (a twin walk: the estimator's position against the simulator's truth, and their gap).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def impulse_curves(result: Mapping[str, Any], path: str | Path) -> Path:
    """Fig. 11: success rate vs impulse (N s) for pure x and pure y pushes; returns the PNG path."""
    plt = _pyplot()
    dur = float(result["duration_s"])
    fig, ax = plt.subplots(figsize=(6, 4))
    for axis, forces, rates in (("x", result["forces_x_N"], result["pure_x_success"]),
                                ("y", result["forces_y_N"], result["pure_y_success"])):
        ax.plot(np.array(forces) * dur, np.array(rates, float), "o-", label=f"pure {axis} impulse")
    ax.set_xlabel(f"impulse (N s), force held {dur:.2f} s")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"Impulse rejection, pure X and Y ({result['trials']} trials per point)")
    return _save(fig, path)


def impulse_map(result: Mapping[str, Any], path: str | Path) -> Path:
    """Fig. 12: success rate over the (Fx, Fy) grid as a colour map (yellow = full success)."""
    plt = _pyplot()
    fx, fy = np.array(result["forces_x_N"]), np.array(result["forces_y_N"])
    rate = np.array(result["success_rate"], float)  # (nx, ny)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    mesh = ax.pcolormesh(_edges(fx), _edges(fy), rate.T, cmap="viridis", vmin=0.0, vmax=1.0, shading="flat")
    fig.colorbar(mesh, ax=ax, label="success rate")
    ax.set_xlabel("Fx (N)")
    ax.set_ylabel("Fy (N)")
    ax.set_aspect("equal" if np.ptp(fx) and np.ptp(fy) else "auto")
    ax.set_title(f"Impulse rejection grid, {result['duration_s']:.2f} s pushes")
    return _save(fig, path)


def sweep_plot(result: Mapping[str, Any], path: str | Path) -> Path:
    """Figs. 13/14: success (and reached-top, crossed) rate vs slope angle (deg) or step height (cm)."""
    plt = _pyplot()
    if result["test"] == "slope":
        x, label, ref = np.array(result["angles_deg"]), "slope angle (deg)", result.get("report_full_success_deg")
        full, unit = result["full_success_deg"], "deg"
    else:
        x, label = 100 * np.array(result["heights_m"]), "step height (cm)"
        ref = 100 * result["report_full_success_m"] if result.get("report_full_success_m") else None
        full, unit = 100 * result["full_success_m"], "cm"
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(x, result["success_rate"], "o-", lw=2, label="success (up, down, back to walking)")
    ax.plot(x, result["reached_top_rate"], "s--", alpha=0.7, label="reached the top")
    ax.plot(x, result["crossed_rate"], "^--", alpha=0.7, label="crossed the obstacle")
    if ref:
        ax.axvline(ref, color="grey", ls=":", label=f"report full success ({ref:g})")
    ax.set_xlabel(label)
    ax.set_ylabel("rate")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{result['test'].capitalize()}: full success up to {full:g} {unit} ({result['trials']} trials each)")
    return _save(fig, path)


def track_grid(result: Mapping[str, Any], path: str | Path) -> Path:
    """Tracking over the v_ref grid (``result["sweep"]`` of eval track): mean velocity error (m/s) per cell."""
    plt = _pyplot()
    points = result["sweep"]["points"]
    vxs = sorted({float(p["vx_ref"]) for p in points})
    vys = sorted({float(p["vy_ref"]) for p in points})
    err = np.full((len(vxs), len(vys)), np.nan)
    falls = np.full_like(err, np.nan)
    for p in points:
        i, j = vxs.index(float(p["vx_ref"])), vys.index(float(p["vy_ref"]))
        e = p.get("mean_v_err_mps")
        err[i, j] = np.nan if e is None else float(e)
        falls[i, j] = float(p["fall_rate"])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    vmax = max(0.3, float(np.nanmax(err)) if np.isfinite(err).any() else 0.3)
    mesh = ax.pcolormesh(_edges(np.array(vys)), _edges(np.array(vxs)), err, cmap="magma_r", vmin=0.0, vmax=vmax,
                         shading="flat")
    fig.colorbar(mesh, ax=ax, label="mean velocity error (m/s)")
    for i, vx in enumerate(vxs):
        for j, vy in enumerate(vys):
            text = "all fell" if not np.isfinite(err[i, j]) else f"{err[i, j]:.2f}\nfalls {falls[i, j]:.0%}"
            ax.text(vy, vx, text, ha="center", va="center", fontsize=8,
                    color="white" if np.isfinite(err[i, j]) and err[i, j] > 0.6 * vmax else "black")
    ax.set_xlabel("lateral reference vy (m/s)")
    ax.set_ylabel("forward reference vx (m/s)")
    sw = result["sweep"]
    ax.set_title(f"Velocity tracking over the v_ref grid ({points[0]['episodes']} episodes each); "
                 f"worst {sw['worst_mean_v_err_mps']:.2f} m/s", fontsize=9)
    return _save(fig, path)


def estimate_vs_truth(truth: np.ndarray, estimate: np.ndarray, path: str | Path, t0: float = 0.0,
                      title: str = "Twin walk: estimator against the simulator's truth") -> Path:
    """A walk's estimated (t, x, y) rows against the true (t, x, y, ...) rows: x and y over time, and the gap.

    Both start at the truth's first position (the estimate's origin is where it started); times from ``t0``."""
    plt = _pyplot()
    truth, estimate = np.asarray(truth, float), np.asarray(estimate, float)
    if len(truth) < 2 or len(estimate) < 2:
        raise ValueError("estimate_vs_truth: need at least two samples of the truth and of the estimate")
    tt, te = truth[:, 0] - t0, estimate[:, 0] - t0
    est = estimate[:, 1:3] - estimate[0, 1:3] + np.array([np.interp(te[0], tt, truth[:, k]) for k in (1, 2)])
    gap = np.hypot(est[:, 0] - np.interp(te, tt, truth[:, 1]), est[:, 1] - np.interp(te, tt, truth[:, 2]))
    fig, (ax, ax_gap) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, height_ratios=(2, 1))
    for k, name in ((1, "x"), (2, "y")):
        ax.plot(tt, truth[:, k], lw=2, color=f"C{k - 1}", alpha=0.6, label=f"{name} true")
        ax.plot(te, est[:, k - 1], "--", lw=1.5, color=f"C{k - 1}", label=f"{name} estimated")
    ax.set_ylabel("position (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    ax.set_title(title, fontsize=10)
    ax_gap.plot(te, 100 * gap, color="C3")
    ax_gap.set_xlabel("time since the walk began (s)")
    ax_gap.set_ylabel("position error (cm)")
    ax_gap.grid(alpha=0.3)
    return _save(fig, path)


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around sorted cell centres (a single centre gets a 1-unit cell)."""
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _save(fig: Any, path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    # the axes' labels go into the PNG's text chunks too: a reader (or a test) can tell what a figure shows
    labels = " | ".join(f"{a.get_xlabel()} ; {a.get_ylabel()}" for a in fig.axes if a.get_xlabel() or a.get_ylabel())
    title = next((a.get_title() for a in fig.axes if a.get_title()), "")
    fig.savefig(p, dpi=110, metadata={"Title": title, "Description": labels})
    plt.close(fig)
    return p
