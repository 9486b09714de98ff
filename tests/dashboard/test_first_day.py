"""A whole first lab day in Chromium, from the dashboard alone: enrol, run, stop and repeat a
task, abort a session and run it again, the tablet's questionnaires, resolve every flag, the
final interview, export, a withdrawal - ending with no open flag (issue 22's Done when).

The robot is driven by hand (``ManualRobot``) behind a real uvicorn: the test says when it
arrives and does each crossing (a simulated one's telemetry), the pages follow on their own.
"""

from __future__ import annotations

import io
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout
from sqlmodel import Session, select

from study_app.db import make_engine
from study_app.models import Participant, StudySession
from study_app.rehearsal.server import serve_in_background
from study_app.settings import Settings
from tests.browser import ITEM_IDS, lab_database, log_in, require_chromium
from tests.dashboard.conftest import PASSWORD
from tests.dashboard.fakes import ManualRobot

pytestmark = [pytest.mark.browser, pytest.mark.slow]
TIMEOUT_MS = 20_000
AISLES = {1: "left", 2: "right", 3: "left"}


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str, ManualRobot]]:
    require_chromium()
    database_url = lab_database(tmp_path_factory.mktemp("first-day"), admin=True)
    robot = ManualRobot()
    settings = Settings(database_url=database_url, secret_key="first-day-secret-0123456789")
    with serve_in_background(settings, robot_client=robot) as base_url:
        yield base_url, database_url, robot


class Day:
    """The experimenter's hands (the page) and the robot's (the test)."""

    def __init__(self, page: Any, robot: ManualRobot, base_url: str) -> None:
        self.page, self.robot, self.base_url = page, robot, base_url
        self.go_tos_answered = 0

    def click(self, selector: str) -> None:
        self.page.locator(selector).first.wait_for(timeout=TIMEOUT_MS)
        self.page.locator(selector).first.click()
        self.page.wait_for_load_state()

    def arrive(self) -> None:
        """The robot reaches the place of the last go_to the app sent."""
        deadline = time.monotonic() + TIMEOUT_MS / 1000
        while sum(1 for k, _ in self.robot.commands if k == "go_to") <= self.go_tos_answered:
            assert time.monotonic() < deadline, "the app sent the robot nowhere"
            time.sleep(0.05)
        self.go_tos_answered = sum(1 for k, _ in self.robot.commands if k == "go_to")
        self.robot.emit("arrived", {"place": self.robot.last("go_to")})

    def cross(self, number: int) -> None:
        condition = self.robot.configured()
        self.robot.cross(
            self.robot.last("start_task")["task_ref"],
            aisle=AISLES[number],
            rotation=condition.rotation,
            slide=condition.slide,
        )
        self.page.locator(f"#task-{number} .status-done").wait_for(timeout=TIMEOUT_MS)

    def task(self, number: int, *, stop_first: bool = False) -> None:
        self.arrive()
        self.click("#btn-start-task")
        if stop_first:
            self.page.fill("#next-step input[name=reason]", "participant tripped")
            self.click("#btn-stop")
            assert "stopped by alice" in self.page.inner_text("#session-panel")
            self.click("#btn-retry-task")
            self.arrive()
            self.click("#btn-start-task")
        self.cross(number)

    def questionnaire(self) -> None:
        link = self.page.locator("#questionnaire-link")
        link.wait_for(timeout=TIMEOUT_MS)
        tablet = self.page.context.new_page()
        tablet.goto(link.get_attribute("href") + "?lang=en")
        for index, item_id in enumerate(ITEM_IDS):
            value = index % 5 + 2
            tablet.locator(f'label.option:has(input[name="{item_id}"][value="{value}"])').click()
        tablet.locator("#status.status-saved").wait_for(timeout=TIMEOUT_MS)
        tablet.locator("#submit").click()
        tablet.locator("#thanks").wait_for(timeout=TIMEOUT_MS)
        tablet.close()

    def finish(self, note: str) -> None:
        self.page.locator("#btn-finish:not([disabled])").wait_for(timeout=TIMEOUT_MS)
        self.page.fill("#interview-note", note)
        self.click("#btn-finish")

    def session(self, *, stop_in_task: int | None = None) -> None:
        """Run the session whose page is open, start to finish."""
        self.click("#btn-start-session")
        for number in (1, 2, 3):
            self.task(number, stop_first=number == stop_in_task)
        self.questionnaire()
        self.finish("It moved aside for me.")

    def abort(self, reason: str) -> None:
        """Open "Abort this session", read its warning, give the reason, abort. The panel is
        swapped in whole when the session changes, which can close the details under the
        hand: then open them again, as a person would."""
        for _attempt in range(5):
            self.page.click("text=Abort this session")
            # a swap between the click and the read closes the details again: the warning
            # then reads empty, so open them once more (seen at load 11)
            warning = self.page.locator("#abort-warning")
            try:
                warning.wait_for(state="visible", timeout=2000)
            except PlaywrightTimeout:
                continue
            text = warning.inner_text()
            if not text:
                continue
            assert "Run this session again" in text
            field = self.page.locator("form[action$='/action/abort_session'] input[name=reason]")
            try:
                field.fill(reason, timeout=2000)
                self.page.locator("form[action$='/action/abort_session'] button").click(
                    timeout=2000
                )
            except PlaywrightTimeout:
                continue
            self.page.wait_for_load_state()
            return
        raise AssertionError("the abort form never stayed open")

    def enrol(self, code: str) -> None:
        self.page.goto(f"{self.base_url}/participants")
        self.page.fill("input[name=code]", code)
        self.page.fill("input[name=age]", "31")
        self.page.fill("input[name=consent_version]", "2026-12 v1")
        self.page.check("input[name=consent]")
        self.click("form[action='/participants/enrol'] button[type=submit]")
        assert f"{code} enrolled" in self.page.inner_text("main")


def test_a_whole_first_day_ends_with_no_flag_left_open(
    lab: tuple[str, str, ManualRobot], browser: Any
) -> None:
    base_url, database_url, robot = lab
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    day = Day(page, robot, base_url)
    log_in(page, base_url, password=PASSWORD)

    # P01: session 1 with a stopped and repeated task, session 2 aborted and run again.
    day.enrol("P01")
    day.click("#run-session-1")
    day.session(stop_in_task=2)
    assert page.inner_text("h1").startswith("Session 2 of 4")
    day.click("#btn-start-session")
    day.task(1)
    day.arrive()  # the robot waits for task 2: the panel holds still while the form is filled
    page.locator("#btn-start-task").wait_for(timeout=TIMEOUT_MS)
    day.abort("fire alarm")
    message = page.inner_text("#next-message")
    assert (
        message.startswith("The session was aborted: fire alarm.")
        and "aborted: aborted" not in message
    )
    day.click("#btn-rerun-session")
    assert page.inner_text("h1").startswith("Session 2 of 4, attempt 2")
    day.session()
    for _position in (3, 4):
        day.session()
    # After the last session the participant's page, with the final interview (the aborted
    # attempt does not hold it back: its rerun completed position 2).
    page.locator("#final-interview").wait_for(timeout=TIMEOUT_MS)
    page.fill("#final-interview textarea[name=final_interview]", "The rotating one was polite.")
    day.click("#final-interview button[type=submit]")
    assert "completed the study" in page.inner_text("main")

    # P02: one session, then they withdraw and keep their data.
    day.enrol("P02")
    day.click("#run-session-1")
    day.session()
    page.goto(f"{base_url}/participants")
    page.click("text=P02")
    page.click("text=The participant withdraws")
    page.check("#withdraw-form input[value=keep]")
    page.fill("#withdraw-form input[name=reason]", "had to leave")
    day.click("#withdraw-form button[type=submit]")
    assert "Participant withdrawn; their data is kept." in page.inner_text("main")

    # Every flag of the day is resolved from the Overview, one form after the other.
    page.goto(f"{base_url}/")
    resolved = 0
    while page.locator("form.resolve-form").count():
        form = page.locator("form.resolve-form").first
        form.locator("input[name=note]").fill("checked the video: the data can stay")
        form.locator("button[type=submit]").click()
        page.wait_for_load_state()
        assert "Flag resolved." in page.inner_text("main"), page.inner_text("main")[:500]
        resolved += 1
        assert resolved < 20
    assert resolved >= 2  # the stop in P01's session 1 and the abort of its session 2
    assert page.inner_text("#count-open-flags") == "0"
    flags = page.request.get(f"{base_url}/api/flags").json()
    assert flags and all(f["state"] != "open" for f in flags), flags

    # The exports, from the Results page's link.
    page.goto(f"{base_url}/results")
    with page.expect_download(timeout=TIMEOUT_MS) as download:
        page.click("#exports-link")
    archive = zipfile.ZipFile(io.BytesIO(Path(download.value.path()).read_bytes()))
    names = set(archive.namelist())
    assert {"participants.csv", "sessions.csv"} <= names, names
    assert errors == [], errors
    context.close()

    engine = make_engine(database_url)
    with Session(engine) as db:
        statuses = {p.code: p.status for p in db.exec(select(Participant))}
        attempts = [
            (s.position, s.attempt, s.status)
            for s in db.exec(select(StudySession).order_by(StudySession.position))  # type: ignore[arg-type]
            if s.participant_id == 1
        ]
    engine.dispose()
    assert statuses == {"P01": "completed", "P02": "withdrawn"}
    assert (2, 1, "aborted") in attempts and (2, 2, "completed") in attempts
