"""Flags have a state - open, resolved with a note by whom and when, led to exclusion - shown the
same on the Overview, the session page, Results, in the JSON API and the audit log."""

from __future__ import annotations

from typing import Any

from sqlmodel import Session, select

from study_app.models import AuditEvent
from tests.dashboard.conftest import enrol, login, wait


def _sensing_flag(client: Any, headers: dict[str, str], code: str) -> tuple[int, int]:
    participant = enrol(client, headers, code)
    session_id = participant["sessions"][0]["id"]
    client.post(f"/api/sessions/{session_id}/start", headers=headers)
    wait(client, session_id, "start_task")
    started = client.post(
        f"/api/sessions/{session_id}/tasks/1/start",
        json={"faults": {"tracking_dropout_s": 2.5}},
        headers=headers,
    )
    assert started.status_code == 200, started.text
    wait(client, session_id, "start_task")
    return participant["id"], session_id


def test_a_flag_is_resolved_with_a_note_and_shown_so_everywhere(
    fast_client: Any, app_db: Session
) -> None:
    headers = login(fast_client, "alice")
    _participant_id, session_id = _sensing_flag(fast_client, headers, "P01")
    [flag] = fast_client.get("/api/flags").json()
    assert flag["state"] == "open" and flag["kind"] == "sensing"
    assert 'id="count-open-flags">1<' in fast_client.get("/").text

    no_note = fast_client.post(
        "/api/flags/resolve", json={"key": flag["key"], "note": ""}, headers=headers
    )
    assert no_note.status_code == 422
    analyst = fast_client.post(
        "/api/flags/resolve", json={"key": "task:999999", "note": "x"}, headers=headers
    )
    assert analyst.status_code == 404

    resolved = fast_client.post(
        "/api/flags/resolve",
        json={"key": flag["key"], "note": "video shows the robot turned; tracking gap only"},
        headers=headers,
    )
    assert resolved.status_code == 200, resolved.text
    body = resolved.json()
    assert body["state"] == "resolved" and body["reviewed_by"] == "alice"
    assert body["reviewed_at"] is not None

    overview = fast_client.get("/").text
    assert 'id="count-open-flags">0<' in overview
    assert "1 resolved or led to exclusion" in overview
    session_page = fast_client.get(f"/sessions/{session_id}").text
    assert "video shows the robot turned" in session_page
    # A resolved flag no longer shows red on its task (it did beside the green badge).
    assert 'class="flag"' not in session_page and "(resolved)" in session_page
    assert "resolved" in fast_client.get("/results").text
    state = fast_client.get(f"/api/sessions/{session_id}").json()
    assert [f["state"] for f in state["flags"]] == ["resolved"]
    event = app_db.exec(select(AuditEvent).where(AuditEvent.action == "flag.resolve")).one()
    assert event.actor == "alice" and event.details["note"].startswith("video shows")

    reopened = fast_client.post("/api/flags/reopen", json={"key": flag["key"]}, headers=headers)
    assert reopened.json()["state"] == "open"
    assert 'class="flag"' in fast_client.get(f"/sessions/{session_id}").text


def test_an_exclusion_marks_the_flags_as_leading_to_it(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    participant_id, _session_id = _sensing_flag(fast_client, headers, "P01")
    fast_client.post(
        f"/api/participants/{participant_id}/exclude",
        json={"reason": "the robot lost track of the participant"},
        headers=headers,
    )
    states = {f["state"] for f in fast_client.get("/api/flags").json()}
    assert states == {"excluded"}
    assert "led to exclusion" in fast_client.get("/").text


def test_the_dashboard_form_resolves_and_keeps_the_note(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    _participant_id, session_id = _sensing_flag(fast_client, headers, "P01")
    [flag] = fast_client.get("/api/flags").json()
    page = fast_client.get(f"/sessions/{session_id}")
    token = page.text.split('name="csrf_token" value="', 1)[1].split('"', 1)[0]
    response = fast_client.post(
        "/flags/resolve",
        data={
            "csrf_token": token,
            "key": flag["key"],
            "note": "checked",
            "back": f"/sessions/{session_id}",
        },
        follow_redirects=False,
    )
    assert response.status_code == 303
    assert response.headers["location"] == f"/sessions/{session_id}"
    assert fast_client.get("/api/flags").json()[0]["note"] == "checked"


def test_a_stop_before_a_clean_repeat_is_resolved_by_the_system(
    fast_client: Any, app_db: Session
) -> None:
    from study_app.models import StudySession, Task

    headers = login(fast_client, "alice")
    session_id = enrol(fast_client, headers, "P01")["sessions"][0]["id"]
    fast_client.post(f"/api/sessions/{session_id}/start", headers=headers)
    wait(fast_client, session_id, "start_task")
    fast_client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
    state = wait(fast_client, session_id, "start_task")
    assert state["tasks"][0]["status"] == "done"
    # as the stop of the first attempt left it on the session, the repeat clean
    task = app_db.exec(select(Task).where(Task.session_id == session_id, Task.number == 1)).one()
    task.flag_reason = None
    app_db.add(task)
    row = app_db.get(StudySession, session_id)
    assert row is not None
    row.flag_reason = "task 1: stopped by alice: tripped"
    app_db.add(row)
    app_db.commit()
    [flag] = fast_client.get(f"/api/sessions/{session_id}").json()["flags"]
    # The flag names task 1 beside its reason, once ("task 1: task 1: ..." on the pages).
    assert flag["task_number"] == 1 and flag["reason"] == "stopped by alice: tripped"
    assert flag["state"] == "resolved" and flag["reviewed_by"] == "system"
    panel = fast_client.get(f"/sessions/{session_id}").text
    assert "task 1: task 1" not in panel and "stopped by alice: tripped" in panel
    assert "repeated and finished without a flag" in flag["note"]


def test_a_questionnaire_flag_names_the_instruments_as_people_call_them() -> None:
    from study_app.services.flags import _instrument_name

    assert _instrument_name("rosas") == "Robotic Social Attributes Scale (RoSAS)"
    assert _instrument_name("godspeed") == "Godspeed questionnaire series"
    assert _instrument_name("not-an-instrument") == "not-an-instrument"
