"""The study app runs a whole session on the ROS 2 controller, over its WebSocket link, exactly
as it does on the simulator: ``STUDY_APP_ROBOT_URL`` points at ``study-app robot --ros2``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from sqlmodel import Session, select

from study_app.models import RobotCommand, TelemetrySample
from study_app.settings import Settings
from tests.dashboard.conftest import app_db, enrol, login, run_tasks, users  # noqa: F401
from tests.ros2._harness import RosGraph

pytestmark = [pytest.mark.ros2, pytest.mark.slow]


def test_a_whole_session_runs_on_the_ros2_controller(
    app_settings: Settings,
    users: None,  # noqa: F811
    app_db: Session,  # noqa: F811
    ros_graph: Callable[..., RosGraph],
) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    graph = ros_graph()
    settings = app_settings.model_copy(update={"robot_url": graph.url})
    with TestClient(create_app(settings)) as client:
        headers = login(client, "alice")
        session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
        state: dict[str, Any] = run_tasks(client, headers, session_id)
    assert state["status"] == "questionnaire"
    tasks = state["tasks"]
    assert len(tasks) == 3
    for task in tasks:
        assert task["samples"] > 50 and task["condition_shown"], task
        assert not task.get("flagged"), task
    kinds = [
        c.kind
        for c in app_db.exec(select(RobotCommand).where(RobotCommand.session_id == session_id))
    ]
    assert kinds[:2] == ["configure", "go_to"] and kinds.count("start_task") == 3
    assert app_db.exec(select(TelemetrySample)).first() is not None
    # the simulated base brought one person per task, in the task's aisle
    people = graph.probe.messages("/study_app/sim/people") if graph.probe else []
    assert people
