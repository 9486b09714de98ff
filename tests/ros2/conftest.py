"""ROS 2 tests: real processes over Fast DDS. Those marked ``ros2`` need the ``[ros2]`` extra;
without it they are skipped on a developer's machine and fail in CI (which installs it). The
MCAP export tests need no ROS."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

import pytest

from tests.ros2._harness import RosGraph


def _ros2_available() -> bool:
    try:
        from study_app.robot.ros2 import require_ros2

        require_ros2()
    except Exception:
        return False
    return True


@pytest.fixture(autouse=True)
def _needs_ros2(request: pytest.FixtureRequest) -> None:
    if request.node.get_closest_marker("ros2") is None or _ros2_available():
        return
    if os.environ.get("CI"):
        pytest.fail("the [ros2] extra is not installed; CI must install it (scripts/test.sh)")
    pytest.skip("the [ros2] extra is not installed (pip install -e '.[ros2]')")


@pytest.fixture
def ros_graph() -> Iterator[Callable[..., RosGraph]]:
    """Start sim-base + controller graphs on fresh domains; all stopped after the test."""
    graphs: list[RosGraph] = []

    def start(**kwargs: list[str]) -> RosGraph:
        graph = RosGraph(**kwargs)
        graphs.append(graph)
        return graph.start()

    yield start
    for graph in graphs:
        # the processes' stderr, shown by pytest when the test failed
        logs = graph.stop()
        if logs.strip():
            print(f"--- ROS graph on domain {graph.domain_id}:\n{logs}")
