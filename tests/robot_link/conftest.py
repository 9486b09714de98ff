"""Fixtures that start real ``study-app robot`` processes (stopped after each test)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from tests.dashboard.conftest import app_db, users  # noqa: F401  (fixtures for the app tests)
from tests.robot_link._harness import RobotServerProcess


@pytest.fixture
def robot_server_factory() -> Iterator[Callable[..., RobotServerProcess]]:
    """Start real ``study-app robot`` processes; all are stopped after the test."""
    started: list[RobotServerProcess] = []

    def start(*, fast: bool = True, seed: int = 0, port: int | None = None) -> RobotServerProcess:
        server = RobotServerProcess(fast=fast, seed=seed).start(port)
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()


@pytest.fixture
def fast_server(robot_server_factory: Callable[..., RobotServerProcess]) -> RobotServerProcess:
    return robot_server_factory(fast=True)
