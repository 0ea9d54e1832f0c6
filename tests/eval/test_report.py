"""`slider eval all`: every trial, the figures, summary.json and report.md with the table beside the report."""

import json

from slider_stack.eval.report import SuiteSettings, run_all


def test_run_all_writes_every_figure_and_the_report(standing_onnx, tmp_path):
    s = SuiteSettings(impulse_max_force=900.0, impulse_points=3, impulse_trials=1, angles_deg=(12.5,),
                      heights_m=(0.03,), course_trials=1, track_episodes=2, track_seconds=2.0,
                      track_sweep_episodes=0)
    summary = run_all(standing_onnx, None, tmp_path, s)
    for name in ("impulse_xy.png", "impulse_map.png", "slope.png", "stairs.png", "impulse.json", "slope.json",
                 "stairs.json", "track.json", "summary.json", "report.md"):
        assert (tmp_path / name).is_file(), name
    assert summary["slope_full_success_deg"] == 0.0 and summary["meets_report"] is False
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    md = (tmp_path / "report.md").read_text()
    assert "| slope, full success | 0 deg | 12.5 deg | 15 deg | below |" in md
    assert "| stairs (0.5 m deep), full success | 0 cm | 3 cm | 5 cm | below |" in md
    assert "![impulse grid](impulse_map.png)" in md and "![slope sweep](slope.png)" in md


def test_report_renders_undefined_numbers_as_na(standing_onnx, tmp_path):
    from slider_stack.eval.report import write_report

    s = SuiteSettings(impulse_max_force=900.0, impulse_points=3, impulse_trials=1, angles_deg=(12.5,),
                      heights_m=(0.03,), course_trials=1, track_episodes=2, track_seconds=2.0,
                      track_sweep_episodes=0)
    run_all(standing_onnx, None, tmp_path, s)
    track = json.loads((tmp_path / "track.json").read_text())
    point = dict(track, mean_v_err_mps=None)
    track |= {"mean_vx_err_mps": None, "sweep": {"points": [point], "worst_mean_v_err_mps": None,
                                                  "worst_fall_rate": 1.0, "tracks": False}}
    (tmp_path / "track.json").write_text(json.dumps(track))
    md = write_report(tmp_path).read_text()
    assert "mean |vx error| n/a m/s" in md and "worst mean error n/a m/s" in md
    (tmp_path / "slope.json").unlink()
    import pytest

    with pytest.raises(FileNotFoundError, match="slope.json"):
        write_report(tmp_path)
