"""Impulse rejection: small pushes survived, large ones not; deterministic for a seed; bad input; CLI outputs."""

import json

import numpy as np
import pytest

from slider_stack.cli import main
from slider_stack.eval.impulse import ImpulseProtocol, _survived, force_axis, impulse_grid


def standing(obs: np.ndarray) -> np.ndarray:
    """Zero actions: the nominal pose."""
    return np.zeros((len(obs), 10))


SHORT = ImpulseProtocol(push_window_s=(0.2, 0.4), duration_s=0.1, recover_s=1.2)


def _grid(seed: int) -> dict:
    r = impulse_grid(standing, (-900.0, 0.0, 900.0), (-900.0, 0.0, 900.0), trials=1, seed=seed, protocol=SHORT)
    r.pop("wall_s")
    return r


def test_grid_separates_no_push_from_a_large_push_and_repeats_for_a_seed():
    r = _grid(7)
    rate = np.array(r["success_rate"])
    assert rate.shape == (3, 3)
    assert rate[1, 1] == 1.0  # no force: the standing robot stays up
    assert rate[2, 1] == 0.0 and rate[0, 1] == 0.0  # 90 N s (~5.7 m/s on ~16 kg) along x topples it
    assert r["pure_x_success"] == list(rate[:, 1]) and r["pure_y_success"] == list(rate[1, :])
    assert r["max_impulse_x_Ns"] == 0.0 and r["fell_before_push_fraction"] == 0.0
    assert r["success_fraction"] == pytest.approx(rate.mean())
    assert _grid(7) == r


def test_largest_survived_impulse_is_contiguous_from_zero():
    j = np.array([5.0, 10.0, 15.0, 20.0])
    assert _survived(j, np.array([1.0, 1.0, 0.5, 1.0])) == 10.0
    assert _survived(j, np.array([0.75, 1.0, 1.0, 1.0])) == 0.0
    assert _survived(j[::-1], np.array([1.0, 1.0, 1.0, 1.0])) == 20.0


def test_bad_arguments_name_the_fix():
    with pytest.raises(ValueError, match="odd"):
        force_axis(100.0, 4)
    with pytest.raises(ValueError, match="max_force"):
        force_axis(-1.0, 3)
    with pytest.raises(ValueError, match="finite"):
        impulse_grid(standing, (0.0, float("nan")), (0.0,), protocol=SHORT)
    with pytest.raises(ValueError, match="trials"):
        impulse_grid(standing, (0.0,), (0.0,), trials=0, protocol=SHORT)
    with pytest.raises(ValueError, match="duration_s"):
        ImpulseProtocol(duration_s=0.0)
    with pytest.raises(ValueError, match="push_window_s"):
        ImpulseProtocol(push_window_s=(2.0, 1.0))


def test_cli_writes_figures_and_json(standing_onnx, tmp_path, capsys):
    rc = main(["eval", "impulse", "--policy", str(standing_onnx), "--out", str(tmp_path), "--points", "3",
               "--max-force", "900", "--trials", "1", "--json"])
    assert rc == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {"success_fraction", "max_impulse_x_Ns", "max_impulse_y_Ns"} <= set(last)
    assert last["robots"] == 9 and 0.0 < last["success_fraction"] < 1.0
    for name in ("impulse.json", "impulse_xy.png", "impulse_map.png"):
        assert (tmp_path / name).stat().st_size > 500
    assert json.loads((tmp_path / "impulse.json").read_text())["success_rate"] == last["success_rate"]


def test_threads_do_not_change_the_result():
    kw = {"trials": 1, "seed": 11, "protocol": SHORT}
    one = impulse_grid(standing, (-600.0, 0.0, 600.0), (0.0, 600.0), nthread=1, **kw)
    two = impulse_grid(standing, (-600.0, 0.0, 600.0), (0.0, 600.0), nthread=2, **kw)
    assert one["success_rate"] == two["success_rate"] and one["robots"] == 6


def test_cli_bad_input_is_a_clean_error(standing_onnx, tmp_path, capsys):
    assert main(["eval", "impulse", "--policy", str(standing_onnx), "--out", str(tmp_path), "--points", "4"]) == 2
    assert "points must be odd" in capsys.readouterr().err
    broken = tmp_path / "broken.onnx"
    broken.write_bytes(b"not an onnx graph")
    assert main(["eval", "slope", "--policy", str(broken), "--out", str(tmp_path)]) == 2
    assert "not a valid ONNX policy" in capsys.readouterr().err
    assert main(["eval", "stairs", "--policy", str(tmp_path / "none.onnx"), "--out", str(tmp_path)]) == 2
    assert "no policy file" in capsys.readouterr().err
