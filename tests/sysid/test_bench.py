"""`slider bench sysid` on small budgets (slow: a few hundred rollouts)."""

from __future__ import annotations

import argparse

import pytest

from slider_stack.bench import sysid


@pytest.mark.slow
def test_bench_small_budget() -> None:
    p = argparse.ArgumentParser()
    sysid.add_arguments(p)
    out = sysid.run(p.parse_args(["--budget", "20", "--best-budget", "300"]))
    assert out["best_param_err_pct"] < 5.0 and out["best_rollouts"] < 300
    assert out["baseline_rollouts"] == 20 and out["baseline_param_err_pct"] > out["best_param_err_pct"]
    assert out["overlay_roundtrip_err"] < 1e-5
    assert set(out["best_err_pct_by_param"]) == set(sysid.HIDDEN)
