"""Shared fixtures: python-can virtual bus pairs (host end, motor end) with unique channels."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator

import can
import pytest

from slider_stack.robot import description as D


@pytest.fixture
def desc() -> D.RobotDescription:
    return D.default()


@pytest.fixture
def bus_pair() -> Iterator[Callable[[], tuple[can.BusABC, can.BusABC]]]:
    """A factory of connected virtual buses (host, peer); all are shut down after the test."""
    opened: list[can.BusABC] = []

    def make() -> tuple[can.BusABC, can.BusABC]:
        ch = f"test-{uuid.uuid4().hex[:10]}"
        pair = (can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch))
        opened.extend(pair)
        return pair

    yield make
    for b in opened:
        b.shutdown()
