"""`slider bench graph`: its baselines work, and (slow) the whole benchmark produces every number."""

from __future__ import annotations

import argparse

import pytest

from slider_stack.bench import graph as B


def test_codec_baseline_and_udp_floor():
    c = B.codec_baseline()  # it checks the fixed-layout codec's bytes equal the generic serializer's
    assert c["codec_fast_us"] > 0 and c["codec_generic_us"] > 0  # whether it pays for itself: timed, slow below
    lat = B.udp_one_way(120, None)
    assert len(lat) == 120 - B.WARMUP and min(lat) > 0


@pytest.mark.slow  # a wall-clock comparison (5-11x on an idle host, but two timeit runs on a loaded one)
def test_the_fixed_layout_codec_pays_for_itself():
    assert B.codec_baseline()["codec_speedup"] > 1.0


@pytest.mark.slow
def test_bench_graph_end_to_end(domain):
    args = argparse.Namespace(samples=200, loop_seconds=2.0, policy=None, realtime_priority=0)
    out = B.run(args)
    for key in ("one_way_us_p50", "one_way_us_p99", "loop_us_p99", "relay_rtt_us_p99", "udp_one_way_us_p99"):
        assert out[key] > 0, key
    assert out["loop_samples"] > 30 and out["policy_compute_us_p99"] > 0
