"""Blind mode: no page, JSON answer or live message of a blinded experimenter tells it."""

from __future__ import annotations

import re
from typing import Any

from sqlmodel import Session

from study_app.models import Task
from study_app.settings import Settings
from tests.dashboard.conftest import answer_questionnaire, enrol, login, run_tasks

# Condition labels, factor levels and the planner's condition-specific phases.
LEAK = re.compile(
    r"R[+-]S[+-]|\b(rotation|slide)\b\W{0,3}\b(on|off|true|false)\b|no slide|no rotation"
    r"|rotation_state|\"phase\":\s*\"(slide|wait)\"|turned only",
    re.IGNORECASE,
)


def _everything(client: Any, participant: dict[str, Any], task_id: int) -> dict[str, str]:
    pid = participant["id"]
    paths = ["/", "/participants", f"/participants/{pid}", "/live", "/results", "/audit"]
    for summary in participant["sessions"]:
        paths += [f"/sessions/{summary['id']}", f"/sessions/{summary['id']}/panel"]
        paths.append(f"/api/sessions/{summary['id']}")
    paths += [
        "/api/overview",
        "/api/participants",
        f"/api/participants/{pid}",
        "/api/audit",
        f"/api/tasks/{task_id}",
        f"/api/tasks/{task_id}/telemetry",
        "/api/live/status",
        "/api/live/last-task",
    ]
    pages = {}
    for path in paths:
        response = client.get(path)
        assert response.status_code == 200, (path, response.text)
        pages[path] = response.text
    with client.websocket_connect("/api/live/ws") as socket:
        pages["ws"] = "\n".join(str(socket.receive_text()) for _ in range(3))
    return pages


def _run_one_session(client: Any, headers: dict[str, str], settings: Settings) -> dict[str, Any]:
    participant = enrol(client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    state = run_tasks(client, headers, session_id)
    answer_questionnaire(settings.database_url, client, state["questionnaire"]["url"])
    client.post(f"/api/sessions/{session_id}/finish", json={"note": "ok"}, headers=headers)
    client.post(f"/api/sessions/{participant['sessions'][1]['id']}/start", headers=headers)
    return participant


def _flag_with_condition_words(app_db: Session, task_id: int) -> None:
    task = app_db.get(Task, task_id)
    assert task is not None
    task.flag_reason = (
        "rotation on but the robot turned only 20 deg before the crossing (needs at least 50 deg)"
        "; the robot lost track of the person for 1.2 s"
    )
    app_db.add(task)
    app_db.commit()


def test_blind_mode_never_shows_the_condition(
    fast_client: Any, app_settings: Settings, app_db: Session
) -> None:
    headers = login(fast_client, "alice", blind=True)
    participant = _run_one_session(fast_client, headers, app_settings)
    task_id = fast_client.get("/api/live/last-task").json()["task_id"]
    _flag_with_condition_words(app_db, task_id)
    pages = _everything(fast_client, participant, task_id)
    for path, text in pages.items():
        match = LEAK.search(text)
        assert match is None, f"{path} shows {match.group(0)!r} in blind mode"
    session_page = pages[f"/sessions/{participant['sessions'][0]['id']}"]
    assert "Session 1 of 4" in session_page
    # the sensing problem stays visible, the behaviour it was checked for does not
    assert "lost track of the person" in pages["/"]
    assert "did not match the session&#39;s condition" in pages["/"]


def test_without_blind_mode_the_same_pages_show_it(
    fast_client: Any, app_settings: Settings, app_db: Session
) -> None:
    headers = login(fast_client, "alice", blind=False)
    participant = _run_one_session(fast_client, headers, app_settings)
    task_id = fast_client.get("/api/live/last-task").json()["task_id"]
    _flag_with_condition_words(app_db, task_id)
    pages = _everything(fast_client, participant, task_id)
    assert LEAK.search(pages[f"/participants/{participant['id']}"])
    assert LEAK.search(pages[f"/sessions/{participant['sessions'][0]['id']}"])
    assert "turned only 20 deg" in pages["/"]
    assert "rotation=on,slide=on" in pages["/"]  # the order table


def test_blind_mode_can_be_switched_in_the_page(fast_client: Any) -> None:
    login(fast_client, "alice")
    page = fast_client.get("/")
    token = re.search(r'name="csrf_token" value="([^"]+)"', page.text)
    assert token
    switched = fast_client.post(
        "/blind", data={"csrf_token": token.group(1), "blind": "true", "next": "/"}
    )
    assert switched.status_code == 200
    assert "Blind mode: on" in switched.text
    assert fast_client.get("/api/auth/me").json()["blind"] is True


def test_a_blind_study_cannot_be_unblinded_from_the_dashboard(
    app_settings: Settings, users: None
) -> None:
    """STUDY_APP_BLIND_MODE: every experimenter is blind, whatever they ask for at login."""
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from tests.dashboard.conftest import fast_robot

    settings = app_settings.model_copy(update={"blind_mode": True})
    with TestClient(create_app(settings, robot_client=fast_robot())) as client:
        headers = login(client, "alice", blind=False)
        assert client.get("/api/auth/me").json()["blind"] is True
        participant = enrol(client, headers, "P01")
        assert participant["condition_order"] is None
        page = client.get(f"/participants/{participant['id']}").text
        assert LEAK.search(page) is None
        refused = client.post("/api/auth/blind", json={"blind": False}, headers=headers)
        assert refused.status_code == 409
        assert "STUDY_APP_BLIND_MODE" in refused.json()["detail"]
        token = re.search(r'name="csrf_token" value="([^"]+)"', client.get("/").text)
        assert token
        form = client.post(
            "/blind", data={"csrf_token": token.group(1), "blind": "false", "next": "/"}
        )
        assert "cannot be turned off here" in form.text
        assert client.get("/api/auth/me").json()["blind"] is True


def test_leaving_blind_mode_needs_a_confirmation_and_is_audited(
    fast_client: Any, app_db: Any
) -> None:
    from sqlmodel import col, select

    from study_app.models import AuditEvent

    headers = login(fast_client, "alice", blind=True)
    token = fast_client.get("/api/auth/me").json()["csrf_token"]
    page = fast_client.get("/").text
    assert 'id="blind-confirm"' in page and "required" in page
    one_click = fast_client.post("/blind", data={"csrf_token": token, "blind": "false"})
    assert "tick that you may see the conditions" in one_click.text
    assert fast_client.get("/api/auth/me").json()["blind"] is True
    unconfirmed = fast_client.post("/api/auth/blind", json={"blind": False}, headers=headers)
    assert unconfirmed.status_code == 409 and "confirm" in unconfirmed.json()["detail"]
    assert fast_client.get("/api/auth/me").json()["blind"] is True

    confirmed = fast_client.post(
        "/blind", data={"csrf_token": token, "blind": "false", "confirm": "true"}
    )
    assert "Blind mode off." in confirmed.text
    assert fast_client.get("/api/auth/me").json()["blind"] is False
    fast_client.post("/api/auth/blind", json={"blind": True}, headers=headers)
    fast_client.post("/api/auth/blind", json={"blind": False, "confirm": True}, headers=headers)
    switches = app_db.exec(
        select(AuditEvent)
        .where(col(AuditEvent.action).startswith("blind."))
        .order_by(col(AuditEvent.id))
    ).all()
    assert [(e.action, e.actor, e.details["via"]) for e in switches] == [
        ("blind.off", "alice", "form"),
        ("blind.on", "alice", "api"),
        ("blind.off", "alice", "api"),
    ]
    assert all(e.study_id is not None for e in switches)
