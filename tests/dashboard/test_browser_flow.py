"""In Chromium: a task stopped, repeated, the robot stopped on its way back and sent again,
ending in a finished task - the path that used to offer "send again" while the robot drove.

The robot is driven by hand (``ManualRobot``) behind a real uvicorn, so the test decides when
it arrives and when the task is done; the page must follow through its live updates alone.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest
from sqlmodel import Session, select

from study_app.db import make_engine
from study_app.migrate import upgrade
from study_app.models import RobotCommand, Task
from study_app.protocol import load_protocol
from study_app.rehearsal.server import serve_in_background
from study_app.services import accounts
from study_app.services.studies import ensure_study
from study_app.settings import DEFAULT_PROTOCOL_PATH, Settings
from tests.browser import log_in, require_chromium
from tests.dashboard.conftest import PASSWORD
from tests.dashboard.fakes import ManualRobot

pytestmark = [pytest.mark.browser, pytest.mark.slow]
TIMEOUT_MS = 20_000


@pytest.fixture(scope="module")
def manual_server(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[tuple[str, str, ManualRobot]]:
    require_chromium()
    database_url = f"sqlite:///{tmp_path_factory.mktemp('flow') / 'study.db'}"
    upgrade(database_url)
    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        accounts.create_user(db=db, username="alice", password=PASSWORD, role="experimenter")
        db.commit()
    engine.dispose()
    robot = ManualRobot()
    settings = Settings(database_url=database_url, secret_key="browser-flow-secret")
    with serve_in_background(settings, robot_client=robot) as base_url:
        yield base_url, database_url, robot


def _wait_for_command(robot: ManualRobot, kind: str, count: int) -> None:
    deadline = time.monotonic() + TIMEOUT_MS / 1000
    while sum(1 for k, _ in robot.commands if k == kind) < count:
        assert time.monotonic() < deadline, f"no {count}th {kind} command"
        time.sleep(0.05)


def _click(page: Any, selector: str) -> None:
    page.locator(selector).wait_for(timeout=TIMEOUT_MS)
    page.click(selector)
    page.wait_for_load_state()


def test_stop_retry_send_again_ends_in_a_finished_task(
    manual_server: tuple[str, str, ManualRobot], browser: Any
) -> None:
    base_url, database_url, robot = manual_server
    page = browser.new_context(viewport={"width": 1280, "height": 900}).new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    log_in(page, base_url, password=PASSWORD)
    page.goto(f"{base_url}/participants")
    page.fill("input[name=code]", "F01")
    page.fill("input[name=consent_version]", "2026-12 v1")
    page.check("input[name=consent]")  # the participant signed that consent form
    page.click("form[action='/participants/enrol'] button[type=submit]")
    page.wait_for_url("**/participants/*")
    page.click("#run-session-1")
    page.wait_for_url("**/sessions/*")

    _click(page, "#btn-start-session")
    # the robot drives to the aisle: nothing to send, only stop
    assert page.locator("#btn-send-robot").count() == 0
    assert "on its way to the top of the left aisle" in page.inner_text("#next-message")
    robot.emit("arrived", {"place": "top_of_left_aisle"})
    _click(page, "#btn-start-task")
    _click(page, "#btn-stop")
    assert "stopped by alice" in page.inner_text("#session-panel")
    _click(page, "#btn-retry-task")
    _wait_for_command(robot, "go_to", 2)
    # driving back after the repeat: still nothing to send; stop it on the way
    assert page.locator("#btn-send-robot").count() == 0
    _click(page, "#btn-stop")
    button = page.locator("#btn-send-robot")
    button.wait_for(timeout=TIMEOUT_MS)
    assert button.inner_text() == "Send the robot to task 1's aisle"
    assert "again" in page.inner_text("#next-message")
    _click(page, "#btn-send-robot")
    _wait_for_command(robot, "go_to", 3)
    robot.emit("arrived", {"place": "top_of_left_aisle"})  # the page updates by itself
    _click(page, "#btn-start-task")
    ref = robot.last("start_task")["task_ref"]
    condition = robot.configured()
    robot.cross(ref, rotation=condition.rotation, slide=condition.slide)
    page.locator("#task-1 .status-done").wait_for(timeout=TIMEOUT_MS)
    assert errors == []

    engine = make_engine(database_url)
    with Session(engine) as db:
        task = db.exec(select(Task).where(Task.number == 1)).first()
        assert task is not None and task.status == "done"
        kinds = [c.kind for c in db.exec(select(RobotCommand).order_by(RobotCommand.id))]  # type: ignore[arg-type]
    engine.dispose()
    assert kinds == [
        "configure",
        "go_to",
        "start_task",
        "stop",
        "go_to",
        "stop",
        "go_to",
        "start_task",
        "go_to",
    ]
