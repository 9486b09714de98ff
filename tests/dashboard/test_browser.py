"""A real browser (Debian's Chromium through Playwright) runs one whole session from the dashboard.

A real uvicorn serves the app on a free port, on a SQLite database built by the migrations,
with the in-process simulated robot in fast mode (a task takes a fraction of a second). The
experimenter logs in, enrols a participant, runs session 1 step by step while following the
live view, opens the questionnaire link in a second page (the participant's tablet), which
submits; then writes the interview note and finishes the session - and the test finds all of
it in the database. Screenshots of the dashboard and the live view go to
tests.browser.screenshot_dir().
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from typing import Any

import pytest
from playwright.sync_api import expect
from sqlmodel import Session, col, select

from study_app.db import make_engine
from study_app.migrate import upgrade
from study_app.models import (
    AuditEvent,
    CrossingMetrics,
    InterviewNote,
    ItemAnswer,
    Participant,
    QuestionnaireResponse,
    RobotCommand,
    StudySession,
    Task,
    TelemetrySample,
)
from study_app.protocol import load_protocol
from study_app.rehearsal.server import serve_in_background
from study_app.services import accounts
from study_app.services.studies import ensure_study
from study_app.settings import DEFAULT_PROTOCOL_PATH, Settings
from tests.browser import ITEM_IDS, log_in, require_chromium, screenshot_dir
from tests.dashboard.conftest import PASSWORD, fast_robot

pytestmark = [pytest.mark.browser, pytest.mark.slow]

NOTE = "A robot that made room for me; it looked at me when we crossed."
TIMEOUT_MS = 20_000


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str]]:
    require_chromium()
    database_url = f"sqlite:///{tmp_path_factory.mktemp('dashboard') / 'study.db'}"
    upgrade(database_url)
    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        accounts.create_user(db=db, username="alice", password=PASSWORD, role="experimenter")
        db.commit()
    engine.dispose()
    settings = Settings(database_url=database_url, secret_key="browser-test-secret-0123456789")
    with serve_in_background(settings, robot_client=fast_robot(seed=3)) as base_url:
        yield base_url, database_url


def _canvas_ink(page: Any) -> int:
    """How many pixels of the live view are robot blue (drawn robot footprint/heading)."""
    return int(
        page.evaluate(
            """() => {
              const c = document.getElementById('store-canvas');
              const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
              let n = 0;
              for (let i = 0; i < d.length; i += 4) {
                if (d[i + 2] > 150 && d[i] < 120 && d[i + 1] < 160) n++;
              }
              return n;
            }"""
        )
    )


def _crossing_index(page: Any, base_url: str, task_id: int) -> int:
    """The replay sample where the person is level with the robot."""
    samples = page.request.get(f"{base_url}/api/tasks/{task_id}/telemetry").json()["samples"]
    best, best_gap = 0, float("inf")
    for index, sample in enumerate(samples):
        person = sample.get("person_truth")
        if person is None:
            continue
        gap = abs(person["y_m"] - sample["robot_pose"]["y_m"])
        if gap < best_gap:
            best, best_gap = index, gap
    return best


def _show_replay_sample(page: Any, index: int) -> None:
    page.evaluate(
        "n => { const s = document.getElementById('replay-slider'); s.value = n;"
        " s.dispatchEvent(new Event('input')); }",
        index,
    )


def _start_task(page: Any, number: int) -> None:
    button = page.locator("#btn-start-task")
    button.wait_for(timeout=TIMEOUT_MS)
    assert button.inner_text() == f"Start task {number}"
    button.click()
    page.wait_for_load_state()


def _wait_until(locator: Any, predicate: str, timeout_s: float = TIMEOUT_MS / 1000) -> None:
    """Poll ``predicate`` on the element from Python: the dashboard's CSP forbids the in-page
    eval that ``page.wait_for_function`` needs."""
    deadline = time.monotonic() + timeout_s
    while not locator.evaluate(predicate):
        assert time.monotonic() < deadline, f"still not true after {timeout_s} s: {predicate}"
        time.sleep(0.1)


def test_an_experimenter_runs_a_whole_session_in_the_browser(
    server: tuple[str, str], browser: Any
) -> None:
    base_url, database_url = server
    context = browser.new_context(viewport={"width": 1280, "height": 900}, locale="en-US")
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))

    # log in
    page.goto(f"{base_url}/")
    assert "/login" in page.url
    page.fill("input[name=username]", "alice")
    page.fill("input[name=password]", PASSWORD)
    page.click("button[type=submit]")
    page.wait_for_url(f"{base_url}/")
    page.locator("#robot-badge[data-state=connected]").wait_for(timeout=TIMEOUT_MS)

    # enrol: the participant's page shows the order
    page.goto(f"{base_url}/participants")
    page.fill("input[name=code]", "B01")
    page.fill("input[name=age]", "27")
    page.select_option("select[name=gender]", "female")
    page.fill("input[name=consent_version]", "2026-12 v1")
    page.check("input[name=consent]")  # the participant signed that consent form
    page.click("form[action='/participants/enrol'] button[type=submit]")
    page.wait_for_url("**/participants/*")
    # One of the Williams square's orders (handed out in permuted blocks).
    label = r"rotation=o(?:n|ff),slide=o(?:n|ff)"
    enrolled = re.search(rf"B01 enrolled: ((?:{label}(?: → )?){{4}})\.", page.inner_text("main"))
    assert enrolled and sorted(enrolled.group(1).split(" → ")) == sorted(
        [
            "rotation=on,slide=on",
            "rotation=on,slide=off",
            "rotation=off,slide=on",
            "rotation=off,slide=off",
        ]
    )

    # run session 1: condition to the robot, robot to the aisle, three tasks
    page.click("text=run →")
    page.wait_for_url("**/sessions/*")
    session_id = int(page.url.rsplit("/", 1)[1])
    assert page.inner_text("h1").startswith("Session 1 of 4")
    page.locator("#store-canvas").wait_for()
    page.click("#btn-start-session")
    page.wait_for_load_state()
    _start_task(page, 1)
    # the live view follows the robot: samples arrive and the robot is drawn
    expect(page.locator("#live-phase")).not_to_have_text("-", timeout=TIMEOUT_MS)
    assert _canvas_ink(page) > 200
    _start_task(page, 2)
    _start_task(page, 3)
    link = page.locator("#questionnaire-link")
    link.wait_for(timeout=TIMEOUT_MS)
    _wait_until(page.locator("#questionnaire-qr"), "img => img.complete && img.naturalWidth > 0")
    assert page.locator("#task-3 .status-done").inner_text() == "done"
    page.screenshot(path=str(screenshot_dir() / "dashboard-session.png"), full_page=True)

    # replay the last crossing from the stored telemetry
    page.click("#task-3 button.replay-task")
    page.locator("#replay-slider:not([disabled])").wait_for(timeout=TIMEOUT_MS)
    n_samples = int(page.get_attribute("#replay-slider", "max") or 0) + 1
    assert n_samples > 50
    page.click("#replay-play")  # pause the auto-play, then go to the crossing
    task_id = int(page.get_attribute("#task-3 button.replay-task", "data-task-id") or 0)
    crossing = _crossing_index(page, base_url, task_id)
    _show_replay_sample(page, crossing)
    assert "replay of task" in page.inner_text("#live-mode")
    page.locator("#live").screenshot(path=str(screenshot_dir() / "live-view-replay.png"))

    # the participant's tablet: a second page opens the link, answers, submits
    url = link.get_attribute("href")
    assert url and url.startswith(base_url + "/q/")
    tablet = context.new_page()
    tablet.set_viewport_size({"width": 768, "height": 1024})
    tablet.goto(url + "?lang=en")
    for index, item_id in enumerate(ITEM_IDS):
        value = index % 7 + 1
        tablet.locator(f'label.option:has(input[name="{item_id}"][value="{value}"])').click()
    tablet.locator("#status.status-saved").wait_for(timeout=TIMEOUT_MS)
    tablet.locator("#submit").click()
    tablet.locator("#thanks").wait_for(timeout=TIMEOUT_MS)
    tablet.close()

    # back on the dashboard: the panel moved on by itself; write the note, finish
    page.locator("#btn-finish:not([disabled])").wait_for(timeout=TIMEOUT_MS)
    page.fill("#interview-note", NOTE)
    page.click("#btn-finish")
    page.wait_for_url("**/sessions/*")
    assert page.inner_text("h1").startswith("Session 2 of 4")
    assert "Session completed." in page.inner_text("main")

    page.goto(f"{base_url}/")
    assert page.inner_text("#count-in-progress") == "1"
    page.screenshot(path=str(screenshot_dir() / "dashboard-overview.png"), full_page=True)
    page.goto(f"{base_url}/live")
    page.locator("#robot-badge[data-state=connected]").wait_for(timeout=TIMEOUT_MS)
    page.click("#replay-last")
    page.locator("#replay-slider:not([disabled])").wait_for(timeout=TIMEOUT_MS)
    page.click("#replay-play")
    _show_replay_sample(page, max(0, crossing - 8))
    page.screenshot(path=str(screenshot_dir() / "live-view-page.png"), full_page=True)
    assert errors == [], errors
    context.close()

    # everything is in the database
    engine = make_engine(database_url)
    with Session(engine) as db:
        participant = db.exec(select(Participant).where(Participant.code == "B01")).one()
        assert (participant.age, participant.gender, participant.status) == (27, "female", "active")
        session = db.get(StudySession, session_id)
        assert session is not None and session.status == "completed"
        assert session.robot_ack_at is not None
        tasks = db.exec(select(Task).where(Task.session_id == session_id)).all()
        assert [t.status for t in tasks] == ["done", "done", "done"]
        for task in tasks:
            n = len(
                db.exec(select(TelemetrySample).where(TelemetrySample.task_id == task.id)).all()
            )
            assert n > 50
            assert db.exec(select(CrossingMetrics).where(CrossingMetrics.task_id == task.id)).one()
        kinds = [
            c.kind
            for c in db.exec(
                select(RobotCommand)
                .where(RobotCommand.session_id == session_id)
                .order_by(col(RobotCommand.id))
            )
        ]
        assert kinds[0] == "configure" and kinds.count("start_task") == 3
        response = db.exec(
            select(QuestionnaireResponse).where(QuestionnaireResponse.session_id == session_id)
        ).one()
        assert response.status == "submitted"
        answers = db.exec(select(ItemAnswer).where(ItemAnswer.response_id == response.id)).all()
        assert {a.item_id for a in answers} == set(ITEM_IDS)
        note = db.exec(select(InterviewNote).where(InterviewNote.session_id == session_id)).one()
        assert note.text == NOTE and note.author == "alice"
        actions = {e.action for e in db.exec(select(AuditEvent))}
        assert {"participant.enrol", "session.start", "task.done", "session.complete"} <= actions
    engine.dispose()


def test_blind_mode_in_the_browser_shows_session_numbers_only(
    server: tuple[str, str], browser: Any
) -> None:
    base_url, _database_url = server
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.goto(f"{base_url}/login")
    page.fill("input[name=username]", "alice")
    page.fill("input[name=password]", PASSWORD)
    page.check("input[name=blind]")
    page.click("button[type=submit]")
    page.wait_for_url(f"{base_url}/")
    for path in ["/", "/participants", "/live"]:
        page.goto(base_url + path)
        text = page.content()
        for label in (
            "rotation=on,slide=on",
            "rotation=on,slide=off",
            "rotation=off,slide=on",
            "rotation=off,slide=off",
        ):
            assert label not in text, (path, label)
    page.goto(f"{base_url}/participants")
    page.click("text=next session →")
    page.wait_for_url("**/sessions/*")
    assert page.inner_text("h1").startswith("Session 2 of 4")
    for label in (
        "rotation=on,slide=on",
        "rotation=on,slide=off",
        "rotation=off,slide=on",
        "rotation=off,slide=off",
    ):
        assert label not in page.content()
    page.screenshot(path=str(screenshot_dir() / "dashboard-session-blind.png"), full_page=True)
    context.close()


def test_no_dashboard_page_breaks_its_content_security_policy(
    server: tuple[str, str], browser: Any
) -> None:
    """Every dashboard page, opened in Chromium, is refused nothing by its CSP (no inline
    style or script): the policy has no 'unsafe-inline', so a violation is a broken page."""
    base_url, _database_url = server
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    violations: list[str] = []
    page.on(
        "console",
        lambda message: (
            violations.append(f"{page.url}: {message.text}")
            if "Content Security Policy" in message.text
            else None
        ),
    )
    log_in(page, base_url, password=PASSWORD)
    # a participant of this test's own, so that its pages exist whatever ran before
    page.goto(f"{base_url}/participants")
    page.fill("input[name=code]", "C01")
    page.fill("input[name=age]", "31")
    page.select_option("select[name=gender]", "male")
    page.fill("input[name=consent_version]", "2026-12 v1")
    page.check("input[name=consent]")
    page.click("form[action='/participants/enrol'] button[type=submit]")
    page.wait_for_url("**/participants/*")
    paths = ["/", "/participants", "/live", "/observations", "/results", "/results/report"]
    paths += ["/audit", "/accounts"]  # alice is no admin: /accounts is its 403 page
    page.goto(f"{base_url}/participants")
    for link in page.locator("a[href^='/participants/'], a[href^='/sessions/']").all():
        href = link.get_attribute("href")
        if href and "#" not in href and href not in paths:
            paths.append(href)
    assert any(p.startswith("/participants/") for p in paths), paths
    for path in paths:
        response = page.goto(base_url + path)
        assert response is not None, path
        assert response.status < 400 or (path, response.status) == ("/accounts", 403), path
        page.wait_for_load_state("networkidle")
        assert "unsafe-inline" not in (response.headers.get("content-security-policy") or "x")
    assert violations == [], violations
    context.close()
