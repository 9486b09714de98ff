"""Blind mode in one place: a sweep over every GET route (from ``app.routes``) and the WebSocket.

With ``STUDY_APP_BLIND_MODE=true`` and a login that asks for ``blind: false``, nothing the
experimenter can fetch names a condition, and telemetry carries only the allowlisted fields.
The same sweep without blind mode must find the condition (so the sweep can fail).
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from typing import Any

import pytest

from study_app.api._blind import BLIND_SAMPLE_FIELDS
from tests.dashboard.conftest import answer_questionnaire, enrol, fast_robot, login, run_tasks
from tests.security.test_malformed import app_routes

LEAK = re.compile(
    r"R[+-]S[+-]|\b(rotation|slide)\b\W{0,3}\b(on|off|true|false)\b|no slide|no rotation"
    r"|rotation_state|t_cross_s|\"goal\"|\"command\"|omega_radps|robot_velocity"
    r"|\"phase\":\s*\"(slide|wait|step|slow_down|yield|pass|return|approach)\""
    r"|planner phase</b><span[^>]*>(slide|wait)|data-blind=\"false\""
    # an order number names the condition with the session's position (the square is public)
    r"|\"order_(index|slot|number)\":\s*\d|\border \d+ of \d+|order \d+(, |<)",
    re.IGNORECASE,
)
SKIPPED = (
    "/openapi.json",  # the spec names every field, by design
    "/docs",
    "/redoc",
    "/api/sessions/{session_id}/wait",  # a long poll; its answer is the session state, swept
    "/api/exports.zip",  # checked separately: refused in blind mode
    "/logout",
)
# Pages about the observation study's human-human crossings (paper Table 1): their pattern
# names ("step-no slide-rotate") describe observed people, not a session's condition.
NOT_ABOUT_CONDITIONS = ("/observations", "/api/observations")


def _app(sqlite_url: str, *, blind_mode: bool) -> Any:
    from study_app.app import create_app
    from tests.security.conftest import prepared_settings

    return create_app(
        prepared_settings(sqlite_url, blind_mode=blind_mode), robot_client=fast_robot()
    )


@pytest.fixture(params=[True, False], ids=["forced-blind", "not-blind"])
def study(
    request: pytest.FixtureRequest, sqlite_url: str
) -> Iterator[tuple[Any, dict[str, Any], bool]]:
    """A client after one finished session and a second one under way; forced blind or not."""
    from fastapi.testclient import TestClient

    blind = bool(request.param)
    with TestClient(_app(sqlite_url, blind_mode=blind)) as client:
        headers = login(client, "alice", blind=False)
        participant = enrol(client, headers, "P01")
        first = participant["sessions"][0]["id"]
        state = run_tasks(client, headers, first)
        answer_questionnaire(sqlite_url, client, state["questionnaire"]["url"])
        client.post(f"/api/sessions/{first}/finish", json={"note": "fine"}, headers=headers)
        second = participant["sessions"][1]["id"]
        client.post(f"/api/sessions/{second}/start", headers=headers)
        task_id = client.get("/api/live/last-task").json()["task_id"]
        observation = client.post(
            "/api/observations",
            json={"pair": "A", "role": "clerk", "pattern": "step-slide-rotate"},
            headers=headers,
        ).json()
        ids = {
            "participant_id": participant["id"],
            "session_id": first,
            "task_id": task_id,
            "token": state["questionnaire"]["url"].rsplit("/", 1)[1],
            "observation_id": observation["id"],
            "number": 1,
            "headers": headers,
            "second_session_id": second,
        }
        yield client, ids, blind


def _sweep(client: Any, ids: dict[str, Any]) -> dict[str, str]:
    seen: dict[str, str] = {}
    for method, path, _route in app_routes(client.app):
        if method != "GET" or path.startswith(SKIPPED) or path in SKIPPED:
            continue
        url = re.sub(r"\{(\w+)\}", lambda m: str(ids[m.group(1)]), path)
        response = client.get(url, params={"format": "json"} if "table1" in path else None)
        assert response.status_code < 500, (url, response.text[:300])
        if response.headers.get("content-type", "").startswith(("text/", "application/json")):
            seen[url] = response.text
    return seen


def _live_messages(client: Any, ids: dict[str, Any]) -> list[dict[str, Any]]:
    """Messages of the WebSocket while task 1 of the second session runs."""
    messages: list[dict[str, Any]] = []
    second = ids["second_session_id"]
    with client.websocket_connect("/api/live/ws") as socket:
        messages.append(socket.receive_json())
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            state = client.get(f"/api/sessions/{second}").json()
            if state["next"]["action"] == "start_task":
                break
            time.sleep(0.05)
        client.post(f"/api/sessions/{second}/tasks/1/start", headers=ids["headers"])
        while time.monotonic() < deadline and not any(m["type"] == "sample" for m in messages):
            messages.append(socket.receive_json())
        for _ in range(5):
            messages.append(socket.receive_json())
    return messages


def _check_blind_sample(sample: dict[str, Any], where: str) -> None:
    # No position, no person, no phase, no clock: each draws the robot's pace (the slide).
    extra = set(sample) - BLIND_SAMPLE_FIELDS
    assert not extra, f"{where}: blind sample has {sorted(extra)}"


@pytest.mark.slow
def test_no_route_and_no_live_message_tells_the_condition(
    study: tuple[Any, dict[str, Any], bool],
) -> None:
    client, ids, blind = study
    assert client.get("/api/auth/me").json()["blind"] is blind
    pages = _sweep(client, ids)
    assert len(pages) > 15  # the sweep found the app's routes
    messages = _live_messages(client, ids)
    samples = [m["sample"] for m in messages if m["type"] == "sample"]
    assert samples, "no live sample arrived"
    telemetry = client.get(f"/api/tasks/{ids['task_id']}/telemetry").json()["samples"]
    assert telemetry
    import json

    pages["ws"] = "\n".join(json.dumps(m) for m in messages)
    leaks = {
        url: m.group(0)
        for url, text in pages.items()
        if not url.startswith(NOT_ABOUT_CONDITIONS) and (m := LEAK.search(text))
    }
    if blind:
        assert leaks == {}, f"blind mode shows the condition: {leaks}"
        for sample in samples:
            _check_blind_sample(sample, "websocket")
        for sample in telemetry:
            _check_blind_sample(sample, "telemetry")
        assert client.get("/api/exports.zip").status_code == 403
    else:
        # the same sweep sees the condition when nothing is blinded: it has teeth
        assert len(leaks) >= 5, leaks
        assert "ws" in leaks and f"/api/tasks/{ids['task_id']}/telemetry" in leaks
        assert "theta_rad" in json.dumps(samples[-1])
