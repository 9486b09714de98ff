"""The dashboard with the real ``study-app robot`` process behind ``STUDY_APP_ROBOT_URL``."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from sqlmodel import Session, select

from study_app.models import RobotCommand, TelemetrySample
from study_app.settings import Settings
from tests.dashboard.conftest import enrol, login, robot_condition, run_tasks, wait
from tests.robot_link._harness import RobotServerProcess

pytestmark = pytest.mark.slow


@pytest.fixture
def robot_process() -> Iterator[Callable[..., RobotServerProcess]]:
    started: list[RobotServerProcess] = []

    def start(*, fast: bool) -> RobotServerProcess:
        server = RobotServerProcess(fast=fast, seed=1).start()
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()


def _remote_client(settings: Settings, url: str) -> Any:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    return TestClient(create_app(settings.model_copy(update={"robot_url": url})))


def _until(check: Callable[[], bool], *, timeout_s: float, what: str) -> float:
    start = time.monotonic()
    while not check():
        assert time.monotonic() - start < timeout_s, f"{what} took longer than {timeout_s} s"
        time.sleep(0.05)
    return time.monotonic() - start


def test_a_session_runs_with_the_remote_robot(
    app_settings: Settings,
    users: None,
    app_db: Session,
    robot_process: Callable[..., RobotServerProcess],
) -> None:
    server = robot_process(fast=True)
    with _remote_client(app_settings, server.url) as client:
        headers = login(client, "alice")
        session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
        state = run_tasks(client, headers, session_id)
        assert state["status"] == "questionnaire"
        assert all(t["samples"] > 50 and t["condition_shown"] for t in state["tasks"]), (
            state["condition"],
            [(t["samples"], t["condition_shown"], t["flag_reason"]) for t in state["tasks"]],
        )
    commands = app_db.exec(select(RobotCommand).where(RobotCommand.session_id == session_id))
    assert [c.kind for c in commands][:2] == ["configure", "go_to"]
    assert app_db.exec(select(TelemetrySample)).first() is not None


def test_a_killed_robot_process_is_shown_flagged_and_recovered(
    app_settings: Settings, users: None, robot_process: Callable[..., RobotServerProcess]
) -> None:
    server = robot_process(fast=False)  # real time: the task is still running when it dies
    with _remote_client(app_settings, server.url) as client:
        link = client.app.state.robot_link
        headers = login(client, "alice")
        first = enrol(client, headers, "P01")["sessions"][0]
        session_id = first["id"]
        client.post(f"/api/sessions/{session_id}/start", headers=headers)
        wait(client, session_id, "start_task")
        started = client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
        assert started.status_code == 200, started.text
        time.sleep(1.0)
        server.kill()
        status = lambda: client.get("/api/live/status").json()["state"]  # noqa: E731
        seconds = _until(lambda: status() != "connected", timeout_s=2.0, what="showing the drop")
        assert seconds <= 2.0
        state = wait(client, session_id, "retry_task", timeout_s=5)
        assert "connection to the robot was lost" in state["tasks"][0]["flag_reason"]
        page = client.get(f"/sessions/{session_id}")
        assert "connection to the robot was lost" in page.text

        server.restart()
        _until(lambda: status() == "connected", timeout_s=15.0, what="reconnecting")
        # the client sent the condition again before anything else
        _until(
            # a robot of revision 3: the label and the overrides, as sent
            lambda: (link.last_state.get("condition") or {}) == robot_condition(first["condition"]),
            timeout_s=5.0,
            what="the controller reporting the condition",
        )
        retried = client.post(f"/api/sessions/{session_id}/tasks/1/retry", headers=headers)
        assert retried.status_code == 200, retried.text
        state = wait(client, session_id, "start_task", timeout_s=30)
        assert state["tasks"][0]["status"] == "pending" and state["tasks"][0]["robot_arrived"]
