"""Shared fixtures: every test gets its own DDS domain so parallel test runs never hear each other."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time

import pytest


@pytest.fixture
def domain(monkeypatch) -> int:
    """A random ROS_DOMAIN_ID (100..230) set in the environment for this test and its children."""
    d = random.Random(os.getpid() * 1000 + time.time_ns()).randint(100, 230)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    monkeypatch.delenv("SLIDER_DDS", raising=False)
    return d


@pytest.fixture
def spawn():
    """spawn(kind, params_json, duration=None, name=None) -> Popen of one node process."""
    return spawn_node


@pytest.fixture
def spin():
    """spin(ctx, cond, timeout_s) -> whether cond() became true while spinning."""
    return spin_until


def spawn_node(kind: str, params: str = "{}", duration: float | None = None, name: str | None = None):
    """Start one node process (`python -m slider_stack.graph.run`) with the test's environment."""
    cmd = [sys.executable, "-m", "slider_stack.graph.run", kind, "--params", params]
    if name:
        cmd += ["--name", name]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=dict(os.environ))


def spin_until(ctx, cond, timeout_s: float = 10.0) -> bool:
    """Spin a Context until cond() is true or the timeout; whether it became true."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        ctx.spin_once(0.02)
        if cond():
            return True
    return False
