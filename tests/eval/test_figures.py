"""Every evaluation figure is written, opens as a PNG of a sensible size, has labelled axes and is not blank."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from slider_stack.eval import plots


def check_figure(path: Path, *labels: str) -> None:
    """Opened from disk: a PNG at least 500x350, labelled axes (its text chunk), and real content."""
    img = Image.open(path)
    assert img.format == "PNG" and img.width >= 500 and img.height >= 350, (img.format, img.size)
    axes = img.text.get("Description", "")
    for label in labels:
        assert label in axes, f"{path.name}: axis label {label!r} missing from {axes!r}"
    assert all(part.strip(" ;") for part in axes.split("|")), f"{path.name}: an unlabelled axes: {axes!r}"
    px = np.asarray(img.convert("RGB"), float)
    ink = (px.min(axis=2) < 200).mean()  # share of pixels that are not (near) white
    assert 0.02 < ink < 0.9, f"{path.name}: blank or solid ({ink:.3f} inked)"
    assert len(np.unique(px.reshape(-1, 3), axis=0)) > 20  # lines, text and colour, not a flat fill


def _impulse() -> dict:
    f = [-100.0, -50.0, 0.0, 50.0, 100.0]
    rate = [[max(0.0, 1 - abs(x) / 150 - abs(y) / 150) for y in f] for x in f]
    return {"duration_s": 0.1, "trials": 2, "forces_x_N": f, "forces_y_N": f, "success_rate": rate,
            "pure_x_success": [r[2] for r in rate], "pure_y_success": rate[2]}


def _sweep(test: str) -> dict:
    if test == "slope":
        return {"test": "slope", "angles_deg": [5.0, 10.0, 15.0], "report_full_success_deg": 12.5,
                "full_success_deg": 10.0, "success_rate": [1.0, 1.0, 0.5], "reached_top_rate": [1, 1, 0.75],
                "crossed_rate": [1, 1, 0.5], "trials": 4}
    return {"test": "stairs", "heights_m": [0.02, 0.04], "report_full_success_m": 0.03, "full_success_m": 0.02,
            "success_rate": [1.0, 0.25], "reached_top_rate": [1, 0.5], "crossed_rate": [1, 0.25], "trials": 4}


def _track() -> dict:
    points = [{"vx_ref": vx, "vy_ref": vy, "episodes": 3, "fall_rate": 0.0 if vx < 0.8 else 1 / 3,
               "mean_v_err_mps": None if (vx, vy) == (0.8, 0.3) else 0.02 + 0.1 * vx + 0.1 * abs(vy)}
              for vx in (0.0, 0.4, 0.8) for vy in (-0.3, 0.0, 0.3)]
    return {"sweep": {"points": points, "worst_mean_v_err_mps": 0.14, "worst_fall_rate": 1 / 3, "tracks": False}}


def test_impulse_figures(tmp_path: Path) -> None:
    check_figure(plots.impulse_curves(_impulse(), tmp_path / "impulse_xy.png"), "impulse (N s)", "success rate")
    check_figure(plots.impulse_map(_impulse(), tmp_path / "impulse_map.png"), "Fx (N)", "Fy (N)")


@pytest.mark.parametrize("test,label", [("slope", "slope angle (deg)"), ("stairs", "step height (cm)")])
def test_sweep_figures(test: str, label: str, tmp_path: Path) -> None:
    check_figure(plots.sweep_plot(_sweep(test), tmp_path / f"{test}.png"), label, "rate")


def test_track_grid_figure(tmp_path: Path) -> None:
    path = plots.track_grid(_track(), tmp_path / "track.png")
    check_figure(path, "lateral reference vy (m/s)", "forward reference vx (m/s)")


def test_estimate_figure(tmp_path: Path) -> None:
    t = np.linspace(0, 5, 500)
    truth = np.stack([t + 100, 0.5 * t, 0.02 * np.sin(6 * t), np.full_like(t, 0.6), np.full_like(t, 0.5)], 1)
    est = np.stack([t[::5] + 100, 0.48 * t[::5] + 3.0, 0.01 * np.sin(6 * t[::5]) - 1.0], 1)  # its own origin
    path = plots.estimate_vs_truth(truth, est, tmp_path / "estimate.png", t0=100)
    check_figure(path, "position (m)", "time since the walk began (s)", "position error (cm)")
    with pytest.raises(ValueError, match="two samples"):
        plots.estimate_vs_truth(truth[:1], est, tmp_path / "x.png")


def test_checker_rejects_a_blank_figure(tmp_path: Path) -> None:
    Image.new("RGB", (600, 400), "white").save(tmp_path / "blank.png")
    with pytest.raises(AssertionError):
        check_figure(tmp_path / "blank.png")
