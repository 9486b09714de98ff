"""Every form the dashboard has, posted from Chromium: a sweep, like the blind sweep.

A real uvicorn serves a study with participants in the states a day leaves them in (all four
sessions done, a session with an open and a resolved flag, two waiting for their interview
note, a fresh enrolment, a coded crossing, a second account). Chromium visits every dashboard
page the routes list, for every participant and two sessions in each state, and collects each
form's submit buttons. Each form must carry this
login's CSRF token; each button is then pressed once (its fields filled the way a person would)
and its POST must be answered with the dashboard's redirect back, never a refusal (403 for a
missing token, 404/405/422 for a form that does not match its route). Every POST route of the
dashboard must have been reached by some form, so a form added later is swept too.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx
import pytest

from study_app.rehearsal.server import serve_in_background
from study_app.settings import Settings
from tests.browser import lab_database, log_in, require_chromium
from tests.dashboard.conftest import (
    PASSWORD,
    answer_questionnaire,
    enrol,
    fast_robot,
    run_tasks,
    wait,
)
from tests.security.test_malformed import app_routes

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TIMEOUT_MS = 20_000
# The pages' path parameters come from the study the fixture builds.
NOT_PAGES = ("/api", "/static", "/q/", "/healthz", "/favicon.ico", "/login", "/docs", "/redoc")
NOT_PAGES_EXACT = ("/openapi.json", "/sessions/{session_id}/panel")  # the panel: the page's part
# Pressed last, in this order: they end what the others need (a participant, the login).
LAST = ("/delete", "/withdraw", "/exclude", "/deactivate", "/abort_session", "/blind", "/logout")


@dataclass(frozen=True)
class Button:
    page: str  # the URL of the page the form is on
    action: str  # where the button posts (the button's formaction or the form's action)

    @property
    def route(self) -> str:
        """The action with its ids and step name replaced: one press per kind of form."""
        path = re.sub(r"/\d+(?=/|$)", "/{id}", self.action)
        return re.sub(r"/action/\w+$", "/action/{name}", path)


def _api_login(client: httpx.Client) -> dict[str, str]:
    response = client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert response.status_code == 200, response.text
    return {"X-CSRF-Token": response.json()["csrf_token"]}


def _build_day(base_url: str, database_url: str) -> None:
    """Participants in every state a lab day leaves them in, through the JSON API."""
    with httpx.Client(base_url=base_url, timeout=60) as client:
        headers = _api_login(client)

        def finished(session_id: int) -> None:
            state = run_tasks(client, headers, session_id)
            answer_questionnaire(database_url, client, state["questionnaire"]["url"])
            wait(client, session_id, "finish_session")
            done = client.post(
                f"/api/sessions/{session_id}/finish", json={"note": "fine"}, headers=headers
            )
            assert done.status_code == 200, done.text

        everyone_done = enrol(client, headers, "P01")
        for session in everyone_done["sessions"]:
            finished(session["id"])

        flagged = enrol(client, headers, "P02")
        second = flagged["sessions"][1]["id"]
        finished(flagged["sessions"][0]["id"])
        client.post(f"/api/sessions/{second}/start", headers=headers)
        for number in (1, 2, 3):  # tracking gaps in tasks 1 and 2: two flags
            wait(client, second, "start_task")
            started = client.post(
                f"/api/sessions/{second}/tasks/{number}/start",
                json={"faults": {"tracking_dropout_s": 2.5}} if number < 3 else None,
                headers=headers,
            )
            assert started.status_code == 200, started.text
        state = wait(client, second, "questionnaire")
        answer_questionnaire(database_url, client, state["questionnaire"]["url"])
        wait(client, second, "finish_session")
        client.post(f"/api/sessions/{second}/finish", json={"note": "ok"}, headers=headers)
        flags = client.get("/api/flags").json()
        assert len(flags) >= 2, flags
        resolved = client.post(
            "/api/flags/resolve",
            json={"key": flags[0]["key"], "note": "tracking gap only"},
            headers=headers,
        )
        assert resolved.status_code == 200, resolved.text

        # Two sessions waiting for their interview note (one is finished, one aborted).
        for code in ("P03", "P05"):
            at_interview = enrol(client, headers, code)
            state = run_tasks(client, headers, at_interview["sessions"][0]["id"])
            answer_questionnaire(database_url, client, state["questionnaire"]["url"])

        enrol(client, headers, "P04")
        coded = client.post(
            "/api/observations",
            json={"pair": "A", "role": "clerk", "pattern": "step-slide-rotate"},
            headers=headers,
        )
        assert coded.status_code in (200, 201), coded.text


@pytest.fixture(scope="module")
def day(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Any]]:
    require_chromium()
    database_url = lab_database(tmp_path_factory.mktemp("sweep"), admin=True, analyst="bob")
    settings = Settings(database_url=database_url, secret_key="sweep-test-secret-0123456789")
    with serve_in_background(settings, robot_client=fast_robot(seed=5)) as base_url:
        _build_day(base_url, database_url)
        from study_app.app import create_app

        yield base_url, create_app(settings)


def _pages(base_url: str, app: Any, page: Any) -> list[str]:
    """Every dashboard page (GET routes of HTML pages), for every participant and session."""
    participants = page.request.get(f"{base_url}/api/participants").json()
    # Two sessions of each state (the forms depend on it; a press can use up one), every
    # participant.
    by_state: dict[str, list[int]] = {}
    for participant in participants:
        for session in participant["sessions"]:
            by_state.setdefault(session["status"], []).append(session["id"])
    ids = {
        "participant_id": [p["id"] for p in participants],
        "session_id": [i for found in by_state.values() for i in found[:2]],
        "observation_id": [],
    }
    urls = []
    for method, path, _route in app_routes(app):
        if method != "GET" or path.startswith(NOT_PAGES) or path in NOT_PAGES_EXACT:
            continue
        names = re.findall(r"\{(\w+)\}", path)
        assert len(names) <= 1, f"a page with two path parameters: {path}; add it here"
        if not names:
            urls.append(path)
        else:
            urls.extend(path.replace("{" + names[0] + "}", str(i)) for i in ids[names[0]])
    return urls


# A form's enabled submit buttons and the path each posts to (its formaction or the form's).
BUTTONS = """(form) => [...form.querySelectorAll('button, input[type=submit]')]
    .filter(b => (b.type || 'submit') === 'submit' && !b.disabled)
    .map(b => [b, new URL(b.getAttribute('formaction') || form.getAttribute('action'),
                          location.href).pathname])"""


def _buttons_of(page: Any) -> list[tuple[str, str]]:
    """(action, csrf token) of every submit button of a POST form on the page."""
    found: list[tuple[str, str]] = page.locator("form[method=post]").evaluate_all(
        f"""forms => forms.flatMap(form => {{
            const token = (form.querySelector('input[name=csrf_token]') || {{}}).value || '';
            return ({BUTTONS})(form).map(([_b, action]) => [action, token]);
        }})"""
    )
    return found


def _actions_of_form(form: Any) -> list[str]:
    found: list[str] = form.evaluate(f"form => ({BUTTONS})(form).map(([_b, action]) => action)")
    return found


FILL = f"""(form, action) => {{
    for (const el of form.querySelectorAll('input, textarea, select')) {{
      if (el.type === 'hidden' || el.disabled) continue;
      if (el.type === 'checkbox') {{ el.checked = true; continue; }}
      if (el.type === 'radio') {{
        const group = `input[type=radio][name="${{el.name}}"]:checked`;
        if (!form.querySelector(group)) el.checked = true;
        continue;
      }}
      if (el.tagName === 'SELECT') continue;  // its first option, as a person leaves it
      if (el.value) continue;
      if (el.name === 'confirm_code') el.value = el.dataset.code || el.placeholder || 'P04';
      else if (el.type === 'number' || el.inputMode === 'numeric') el.value = el.min || '30';
      else if (el.type === 'password') el.value = 'a long sweep password 1';
      else el.value = 'sweep ' + (el.name || 'text');
    }}
    const [button] = ({BUTTONS})(form).find(([_b, path]) => path === action);
    const invalid = [...form.elements].filter(el => el.willValidate && !el.checkValidity());
    if (invalid.length) throw new Error('the sweep cannot fill ' + invalid.map(el => el.name));
    form.requestSubmit(button);
}}"""


def _press(page: Any, button: Button) -> int | None:
    """Press the button on a fresh copy of its page (the last form posting there: a second
    account, not one's own); the status of the POST's answer, None if it is gone."""
    page.goto(button.page)
    forms = page.locator("form[method=post]")
    candidates = [
        forms.nth(i)
        for i in range(forms.count())
        if button.action in _actions_of_form(forms.nth(i))
    ]
    if not candidates:
        return None
    with (
        page.expect_navigation(timeout=TIMEOUT_MS),
        page.expect_response(
            lambda r: r.request.method == "POST" and r.url.endswith(button.action),
            timeout=TIMEOUT_MS,
        ) as answer,
    ):
        candidates[-1].evaluate(FILL, button.action)
    page.wait_for_load_state()
    status: int = answer.value.status
    return status


def test_every_dashboard_form_posts_with_its_token_and_is_not_refused(
    day: tuple[str, Any], browser: Any
) -> None:
    base_url, app = day
    context = browser.new_context()
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.on("dialog", lambda dialog: dialog.accept())

    page.goto(f"{base_url}/login")
    [(_, login_token)] = _buttons_of(page)
    assert login_token, "the login form renders an empty CSRF token"
    log_in(page, base_url, password=PASSWORD)
    token = page.request.get(f"{base_url}/api/auth/me").json()["csrf_token"]

    # Every (route, step) with the buttons reaching it, in the order the pages were visited.
    buttons: dict[tuple[str, str], list[Button]] = {}
    empty: list[str] = []
    for url in _pages(base_url, app, page):
        response = page.goto(base_url + url)
        assert response is not None and response.status == 200, (url, response and response.status)
        for action, form_token in _buttons_of(page):
            if form_token != token:
                empty.append(f"{url}: form to {action} has CSRF token {form_token!r}")
            button = Button(page=base_url + url, action=action)
            step = action.rsplit("/", 1)[-1] if "/action/" in action else ""
            if button not in buttons.setdefault((button.route, step), []):
                buttons[(button.route, step)].append(button)
    assert not empty, "\n".join(empty)

    dashboard_posts = [
        path
        for method, path, _route in app_routes(app)
        if method == "POST" and not path.startswith(("/api", "/q/")) and path != "/login"
    ]
    actions = [b.action for found in buttons.values() for b in found]
    unreached = [
        path
        for path in dashboard_posts
        if not any(re.fullmatch(re.sub(r"\{\w+\}", "[^/]+", path), a) for a in actions)
    ]
    assert not unreached, f"POST routes no form reaches: {unreached}"

    refused = []

    # What ends something goes last; a participant's deletion on the newest enrolment.
    def lateness(key: tuple[str, str]) -> list[bool]:
        where = key[0].replace("{name}", key[1])
        return [where.endswith(x) for x in LAST][::-1]

    keys = sorted(buttons, key=lateness)
    for key in keys:
        if key[0] == "/logout":
            continue  # pressed at the very end
        candidates = buttons[key][::-1] if key[0].endswith("/delete") else buttons[key]
        for button in candidates:
            status = _press(page, button)
            if status is None:
                continue  # an earlier press changed that page: the next page that has it
            if status != 303:
                refused.append(f"{button.action} from {button.page}: {status}")
            elif "CSRF token" in page.content():
                refused.append(f"{button.action} from {button.page}: CSRF refusal")
            break
        else:
            refused.append(f"{key}: no page still has the form")
    status = _press(page, buttons[("/logout", "")][0])
    assert status == 303 and page.url.endswith("/login")
    assert not refused, "\n".join(refused)
    context.close()
