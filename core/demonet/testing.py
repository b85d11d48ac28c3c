"""Fixtures for testing demonet stages the way demonet tests its own (a pytest plugin).

Registered through the ``pytest11`` entry point, so any project that has demonet
installed gets these fixtures: ``demonet_bus`` (a zenoh session on loopback,
closed after the test), and the paper's cases as ready-made symbolic inputs.
"""

from __future__ import annotations

import socket
from typing import Iterator

import pytest

from . import paper_cases


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def demonet_endpoint() -> str:
    """A fresh loopback TCP endpoint nobody listens on yet."""
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def demonet_bus(demonet_endpoint: str) -> Iterator["object"]:
    """A peer session listening on a free loopback port, in a fresh cell; closed after the test."""
    from .bus import Bus, BusConfig

    with Bus(BusConfig(mode="peer", listen=[demonet_endpoint]), cell=f"test{free_port()}") as bus:
        yield bus


@pytest.fixture
def paper() -> "object":
    """The paper's section V cases as symbolic motion messages (see :mod:`demonet.paper_cases`)."""
    return paper_cases
