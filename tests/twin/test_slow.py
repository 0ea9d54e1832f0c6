"""`slider walk --slow F`: the CFS quota's arithmetic, its refusals, and the message where no cgroup is usable."""

from __future__ import annotations

import pytest

from slider_stack.twin import slow


def test_quota_is_cpus_times_period_over_factor_at_a_short_period():
    q = slow.CpuQuota(2.0, cpus=1)
    assert (q.period_us, q.quota_us) == (2000, 1000)
    assert slow.CpuQuota(2.0, cpus=3).quota_us == 3000
    with pytest.raises(ValueError, match="1 ms minimum"):
        slow.CpuQuota(4.0, cpus=1)  # 500 us per 2 ms: the kernel refuses it, say so up front
    with pytest.raises(ValueError, match="1..2 ms"):
        slow.CpuQuota(2.0, period_us=100_000)  # a 100 ms period is not a slower CPU
    with pytest.raises(ValueError, match=">= 1"):
        slow.CpuQuota(0.5)


def test_no_usable_cgroup_cpu_controller_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(slow, "_mounts", lambda: [])
    with pytest.raises(slow.SlowUnavailable, match="cgroup cpu controller"):
        slow.CpuQuota(2.0).create()


def test_cgroup_v2_without_the_cpu_controller_names_what_to_enable(monkeypatch, tmp_path):
    (tmp_path / "cgroup.controllers").write_text("memory pids\n")
    monkeypatch.setattr(slow, "_mounts", lambda: [(str(tmp_path), "cgroup2", "rw")])
    monkeypatch.setattr(slow, "_own_cgroup", lambda v2: "/")
    with pytest.raises(slow.SlowUnavailable, match="subtree_control"):
        slow.CpuQuota(2.0).create()


def test_walk_refuses_a_factor_below_one():
    from slider_stack.twin.walk import WalkConfig

    with pytest.raises(ValueError, match="--slow"):
        WalkConfig(slow=0.5)
