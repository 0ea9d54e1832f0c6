"""Helpers for tests of nodes and graphs (used by tests/graph, tests/nodes and other parts' graph tests).

`isolated_domain(env)` gives a test its own DDS domain so parallel test runs never hear each other;
`spawn_node` starts one node process; `spin_until` spins a Context until a condition holds.
"""

from __future__ import annotations

import os
import random
import subprocess
import time
from collections.abc import Callable
from typing import Any

from slider_stack.graph.run import command


def isolated_domain() -> int:
    """A random ROS_DOMAIN_ID in 100..230 (the caller sets it in the environment)."""
    return random.Random(os.getpid() * 1000 + time.time_ns()).randint(100, 230)


def spawn_node(kind: str, params: str = "{}", duration: float | None = None, name: str | None = None,
               robot: str | None = None) -> subprocess.Popen:
    """Start one node process (`python -m slider_stack.graph.run`) with this process's environment."""

    cmd = command(kind, "--params", params)
    if name:
        cmd += ["--name", name]
    if robot:
        cmd += ["--robot", robot]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    env = dict(os.environ)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # as the launcher does
        env.setdefault(var, "1")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)


def spin_until(ctx: Any, cond: Callable[[], Any], timeout_s: float = 10.0) -> bool:
    """Spin a transport Context until cond() is true or the timeout; whether it became true."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        ctx.spin_once(0.02)
        if cond():
            return True
    return False
