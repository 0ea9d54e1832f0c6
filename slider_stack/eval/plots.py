"""The report's validation figures from eval results (PNG, headless matplotlib).

``impulse_curves`` (Fig. 11: success vs pure x and pure y impulse), ``impulse_map`` (Fig. 12: success over the
force grid, yellow = full success), ``sweep_plot`` (Figs. 13 and 14: success vs slope angle or step height, with
the share of trials that reached the top and crossed, and the report's full-success value marked).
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
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p
