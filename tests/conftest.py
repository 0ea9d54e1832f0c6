"""Shared fixtures for the DDS tests: each test gets its own DDS domain so parallel runs never hear each other."""

from __future__ import annotations

import pytest

from slider_stack.graph.testing import isolated_domain, spawn_node, spin_until


@pytest.fixture
def domain(monkeypatch) -> int:
    """A random ROS_DOMAIN_ID set in the environment for this test and its children; loopback config."""
    d = isolated_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    monkeypatch.delenv("SLIDER_DDS", raising=False)
    for var in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS", "SLIDER_ROS_DISTRO"):
        monkeypatch.delenv(var, raising=False)  # the defaults: LOCALHOST, Jazzy's graph info
    return d


@pytest.fixture
def spawn():
    """spawn(kind, params_json, duration=None, name=None) -> Popen of one node process."""
    return spawn_node


@pytest.fixture
def spin():
    """spin(ctx, cond, timeout_s) -> whether cond() became true while spinning."""
    return spin_until
