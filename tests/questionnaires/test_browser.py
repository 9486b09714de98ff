"""A real browser (Debian's Chromium through Playwright) takes the paper's questionnaire.

It opens a link on a tablet-sized screen, answers half, goes offline for one answer, reloads and
finds every answer kept, finishes, submits twice and finds one submitted response in the
database. Screenshots at 768 px and 375 px go to tests.browser.screenshot_dir() for people to
look at.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlmodel import Session, select

from study_app.db import make_engine
from study_app.migrate import upgrade
from study_app.models import AuditEvent, ItemAnswer, QuestionnaireResponse
from study_app.protocol import load_protocol
from study_app.rehearsal.server import free_port
from study_app.services.studies import ensure_study
from study_app.settings import DEFAULT_PROTOCOL_PATH, PROJECT_DIR
from tests.browser import CHROMIUM, ITEM_IDS, require_chromium, screenshot_dir
from tests.questionnaires.conftest import Link, make_links

pytestmark = [pytest.mark.browser, pytest.mark.slow]

# A varied answer pattern, so the restore check could catch a wrong value.
VALUES = {item_id: k % 7 + 1 for k, item_id in enumerate(ITEM_IDS)}


def _wait_until_up(url: str, process: subprocess.Popen[bytes], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"uvicorn exited with {process.returncode}")
        try:
            with urllib.request.urlopen(url, timeout=1.0) as response:
                if response.status == 200:
                    return
        except OSError:
            time.sleep(0.2)
    raise RuntimeError(f"server at {url} did not come up in {timeout_s} s")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str, list[Link]]]:
    """A real uvicorn on a free port, on a fresh SQLite database built by the migrations."""
    require_chromium()
    database_url = f"sqlite:///{tmp_path_factory.mktemp('browser') / 'study.db'}"
    upgrade(database_url)
    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        db.commit()
    engine.dispose()
    links = make_links(database_url, ["B01", "B02", "B03", "B04"])
    port = free_port()
    env = {**os.environ, "STUDY_APP_DATABASE_URL": database_url}
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "uvicorn",
            "study_app.app:create_app",
            "--factory",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--log-level",
            "warning",
        ],
        env=env,
        cwd=PROJECT_DIR,
    )
    base_url = f"http://127.0.0.1:{port}"
    try:
        _wait_until_up(f"{base_url}/healthz", process)
        yield base_url, database_url, links
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()


def _server_answers(base_url: str, token: str) -> dict[str, int]:
    with urllib.request.urlopen(f"{base_url}/api/q/{token}", timeout=5) as response:
        answers: dict[str, int] = json.load(response)["answers"]
    return answers


def _wait_for_answers(base_url: str, token: str, n: int, timeout_s: float = 10.0) -> dict[str, int]:
    deadline = time.monotonic() + timeout_s
    answers = _server_answers(base_url, token)
    while len(answers) < n and time.monotonic() < deadline:
        time.sleep(0.1)
        answers = _server_answers(base_url, token)
    return answers


def _full_page_screenshot(page: object, path: Path) -> None:
    # A full-page capture would paint the sticky status bar in the middle of the page; for the
    # picture put it back in the flow, at the end, where the participant sees it after scrolling.
    # (Through the CSSOM: the page's CSP refuses an injected <style>, as it should.)
    page.evaluate("document.querySelector('.q-footer').style.position = 'static'")  # type: ignore[attr-defined]
    page.screenshot(path=str(path), full_page=True)  # type: ignore[attr-defined]


def _choose(page: object, item_id: str, value: int) -> None:
    # Tap the option's label, as a participant's finger would.
    page.locator(f'label.option:has(input[name="{item_id}"][value="{value}"])').click()  # type: ignore[attr-defined]


def test_participant_takes_the_questionnaire_on_a_tablet(
    server: tuple[str, str, list[Link]], browser: object
) -> None:
    base_url, database_url, links = server
    token = links[0].token
    context = browser.new_context(viewport={"width": 768, "height": 1024}, locale="en-US")  # type: ignore[attr-defined]
    page = context.new_page()
    page.goto(f"{base_url}/q/{token}?lang=en")
    assert page.locator("fieldset.q-item").count() == 11

    # answer half (5 of 11), then one more while offline
    first_half = ITEM_IDS[:5]
    for item_id in first_half:
        _choose(page, item_id, VALUES[item_id])
    page.locator("#status.status-saved").wait_for(timeout=10_000)
    assert _wait_for_answers(base_url, token, 5) == {i: VALUES[i] for i in first_half}

    context.set_offline(True)
    offline_item = ITEM_IDS[5]
    _choose(page, offline_item, VALUES[offline_item])
    page.locator("#status.status-offline").wait_for(timeout=10_000)
    assert "Offline" in page.locator("#status").inner_text()
    queued = page.evaluate(f"localStorage.getItem('sq:queue:{token}')")
    assert offline_item in queued
    assert offline_item not in _server_answers(base_url, token)
    context.set_offline(False)
    page.locator("#status.status-saved").wait_for(timeout=15_000)
    assert _wait_for_answers(base_url, token, 6)[offline_item] == VALUES[offline_item]

    # keyboard: arrow keys move within a radio group and the change is saved too
    page.locator(f'input[name="{ITEM_IDS[0]}"][value="{VALUES[ITEM_IDS[0]]}"]').focus()
    page.keyboard.press("ArrowRight")
    changed_value = VALUES[ITEM_IDS[0]] + 1
    checked = f"document.querySelector('input[name=\"{ITEM_IDS[0]}\"]:checked').value"
    page.wait_for_function(f"{checked} === '{changed_value}'")
    deadline = time.monotonic() + 10.0
    while _server_answers(base_url, token)[ITEM_IDS[0]] != changed_value:
        assert time.monotonic() < deadline, "the keyboard change never reached the server"
        time.sleep(0.1)
    expected = {i: VALUES[i] for i in ITEM_IDS[:6]} | {ITEM_IDS[0]: changed_value}

    # reload: every answer is still there, restored from the server
    page.reload()
    for item_id, value in expected.items():
        assert page.locator(f'input[name="{item_id}"][value="{value}"]').is_checked(), item_id
    assert page.locator('input[type="radio"]:checked').count() == 6

    # submitting with items missing names the problem and focuses the first gap
    page.locator("#submit").click()
    assert page.locator("#missing").is_visible()
    assert "5" in page.locator("#missing").inner_text()
    assert page.locator(".q-item.is-missing").count() == 5
    focused = page.evaluate("document.activeElement.name")
    assert focused in ITEM_IDS[6:]

    for item_id in ITEM_IDS[6:]:
        _choose(page, item_id, VALUES[item_id])
    page.locator("#status.status-saved").wait_for(timeout=10_000)
    assert page.locator("#missing").is_hidden()  # all answered: the reminder goes away
    assert page.locator(".q-item.is-missing").count() == 0
    page.evaluate("window.scrollTo(0, 0)")
    _full_page_screenshot(page, screenshot_dir() / "questionnaire-tablet.png")

    # submit twice (a double tap), then once more behind the page's back
    page.locator("#submit").dblclick()
    page.locator("#thanks").wait_for(timeout=10_000)
    again = page.request.post(f"{base_url}/api/q/{token}/submit", data={"token": token})
    assert again.status == 409
    late = page.request.post(
        f"{base_url}/api/q/{token}/answers", data={"item_id": ITEM_IDS[0], "value": 1}
    )
    assert late.status == 409
    page.reload()
    assert page.locator("#thanks").is_visible()
    assert page.locator('input[type="radio"]').count() == 0
    context.close()

    engine = make_engine(database_url)
    with Session(engine) as db:
        responses = db.exec(
            select(QuestionnaireResponse).where(
                QuestionnaireResponse.session_id == links[0].session_id
            )
        ).all()
        assert len(responses) == 1 and responses[0].status == "submitted"
        answers = db.exec(select(ItemAnswer).where(ItemAnswer.response_id == responses[0].id)).all()
        assert {a.item_id: a.value for a in answers} == {**VALUES, ITEM_IDS[0]: changed_value}
        assert all(a.elapsed_ms is not None and a.elapsed_ms >= 0 for a in answers)
        submits = db.exec(
            select(AuditEvent).where(AuditEvent.action == "questionnaire.submit")
        ).all()
        assert len(submits) == 1
    engine.dispose()


def test_answers_before_a_language_switch_keep_their_language(
    server: tuple[str, str, list[Link]], browser: object
) -> None:
    """Issue 22: the items answered on the Japanese page before a switch to English were
    recorded as English. The link B04 is this test's alone."""
    base_url, database_url, links = server
    token = links[3].token
    context = browser.new_context(viewport={"width": 768, "height": 1024}, locale="ja-JP")  # type: ignore[attr-defined]
    page = context.new_page()
    page.goto(f"{base_url}/q/{token}?lang=ja")
    japanese = ITEM_IDS[:3]
    for item_id in japanese:
        _choose(page, item_id, VALUES[item_id])
    page.locator("#status.status-saved").wait_for(timeout=10_000)
    assert len(_wait_for_answers(base_url, token, 3)) == 3
    page.locator('nav.lang-switch a[hreflang="en"]').click()
    page.wait_for_function("document.documentElement.lang === 'en'")
    english = ITEM_IDS[3:5]
    for item_id in english:
        _choose(page, item_id, VALUES[item_id])
    page.locator("#status.status-saved").wait_for(timeout=10_000)
    assert len(_wait_for_answers(base_url, token, 5)) == 5
    context.close()

    engine = make_engine(database_url)
    with Session(engine) as db:
        response = db.exec(
            select(QuestionnaireResponse).where(QuestionnaireResponse.token == token)
        ).one()
        answers = db.exec(select(ItemAnswer).where(ItemAnswer.response_id == response.id)).all()
    engine.dispose()
    assert response.language == "en"
    assert {a.item_id: a.language for a in answers} == {i: "ja" for i in japanese} | {
        i: "en" for i in english
    }


@pytest.mark.parametrize(
    ("width", "height", "lang", "name", "link_index"),
    [
        (375, 812, "ja", "questionnaire-phone.png", 1),
        (768, 1024, "ja", "questionnaire-tablet-ja.png", 2),
    ],
)
def test_layout_fits_phone_and_tablet(
    server: tuple[str, str, list[Link]],
    browser: object,
    width: int,
    height: int,
    lang: str,
    name: str,
    link_index: int,
) -> None:
    base_url, _database_url, links = server
    context = browser.new_context(viewport={"width": width, "height": height})  # type: ignore[attr-defined]
    page = context.new_page()
    page.goto(f"{base_url}/q/{links[link_index].token}?lang={lang}")
    assert page.evaluate("document.documentElement.lang") == lang
    # nothing wider than the screen: no sideways scrolling on a phone
    overflowing = page.evaluate(
        "[...document.querySelectorAll('*')]"
        ".filter(e => e.getBoundingClientRect().right > innerWidth + 0.5)"
        ".map(e => e.tagName + '.' + e.className)"
    )
    assert page.evaluate("document.documentElement.scrollWidth") <= width, overflowing
    for item_id in ITEM_IDS[:3]:
        _choose(page, item_id, VALUES[item_id])
    page.locator("#status.status-saved").wait_for(timeout=10_000)
    # every option is a comfortable touch target
    boxes = page.eval_on_selector_all(
        "label.option",
        "els => els.map(e => [e.getBoundingClientRect().width, e.getBoundingClientRect().height])",
    )
    assert min(h for _w, h in boxes) >= 44
    assert min(w for w, _h in boxes) >= 40, min(w for w, _h in boxes)
    _full_page_screenshot(page, screenshot_dir() / name)
    context.close()


def test_chromium_is_debians() -> None:
    # The test must never download a browser; it uses the system one.
    assert shutil.which("chromium") == CHROMIUM or Path(CHROMIUM).exists()
