"""The session state machine through the JSON API, with the simulated robot in fast mode."""

from __future__ import annotations

import time
from typing import Any

import pytest
from sqlmodel import Session, col, select

from study_app.models import (
    AuditEvent,
    CrossingMetrics,
    InterviewNote,
    Participant,
    RobotCommand,
    StudySession,
    Task,
    TelemetrySample,
)
from study_app.settings import Settings
from tests.dashboard.conftest import (
    answer_questionnaire,
    enrol,
    login,
    robot_condition,
    run_tasks,
    switches,
    wait,
)
from tests.dashboard.fakes import ManualRobot


def test_a_whole_session_step_by_step(
    fast_client: Any, app_settings: Settings, app_db: Session
) -> None:
    headers = login(fast_client, "alice")
    participant = enrol(fast_client, headers, "P01")
    # Orders come in permuted blocks (the study's allocation seed): one of the square's rows.
    assert participant["condition_order"] in (
        [
            "rotation=on,slide=on",
            "rotation=on,slide=off",
            "rotation=off,slide=off",
            "rotation=off,slide=on",
        ],
        [
            "rotation=on,slide=off",
            "rotation=off,slide=on",
            "rotation=on,slide=on",
            "rotation=off,slide=off",
        ],
        [
            "rotation=off,slide=on",
            "rotation=off,slide=off",
            "rotation=on,slide=off",
            "rotation=on,slide=on",
        ],
        [
            "rotation=off,slide=off",
            "rotation=on,slide=on",
            "rotation=off,slide=on",
            "rotation=on,slide=off",
        ],
    )
    first = participant["sessions"][0]
    assert first["title"] == "Session 1 of 4"
    state = run_tasks(fast_client, headers, first["id"])

    assert state["status"] == "questionnaire"
    assert [t["status"] for t in state["tasks"]] == ["done", "done", "done"]
    commands = app_db.exec(
        select(RobotCommand)
        .where(RobotCommand.session_id == first["id"])
        .order_by(col(RobotCommand.id))
    ).all()
    # the condition first, acknowledged, then the robot to the top of each task's aisle
    assert commands[0].kind == "configure"
    assert commands[0].payload == {"condition": robot_condition(first["condition"])}
    assert commands[0].ok and commands[0].acked_at is not None
    session_row = app_db.get(StudySession, first["id"])
    assert session_row is not None and session_row.robot_ack_at is not None
    go_tos = [c.payload["place"] for c in commands if c.kind == "go_to"]
    assert go_tos == ["top_of_left_aisle", "top_of_right_aisle", "top_of_left_aisle"]
    assert all(c.ack and c.ack.get("arrived_at") for c in commands if c.kind == "go_to")
    kinds = [c.kind for c in commands]
    assert kinds.index("start_task") > kinds.index("go_to")
    for task in app_db.exec(select(Task).where(Task.session_id == first["id"])):
        samples = app_db.exec(select(TelemetrySample).where(TelemetrySample.task_id == task.id))
        rows = list(samples)
        assert len(rows) > 50, "10 Hz telemetry of the crossing is stored"
        assert min(r.t_s for r in rows) == 0.0
        metrics = app_db.exec(
            select(CrossingMetrics).where(CrossingMetrics.task_id == task.id)
        ).one()
        assert metrics.metrics["condition"] == robot_condition(first["condition"])
        assert task.check is not None and task.condition_shown is True, task.check
        assert task.flag_reason is None

    # the questionnaire opened only now; the participant answers on the tablet
    assert state["questionnaire"]["status"] == "open"
    premature = fast_client.post(f"/api/sessions/{first['id']}/finish", json={}, headers=headers)
    assert premature.status_code == 409
    assert "questionnaire is not submitted" in premature.json()["detail"]
    answer_questionnaire(app_settings.database_url, fast_client, state["questionnaire"]["url"])
    state = fast_client.get(f"/api/sessions/{first['id']}").json()
    assert state["status"] == "interview"
    assert state["next"]["action"] == "finish_session"

    no_note = fast_client.post(f"/api/sessions/{first['id']}/finish", json={}, headers=headers)
    assert no_note.status_code == 409
    assert "interview note" in no_note.json()["detail"]
    done = fast_client.post(
        f"/api/sessions/{first['id']}/finish",
        json={"note": "It moved aside politely."},
        headers=headers,
    )
    assert done.status_code == 200, done.text
    assert done.json()["status"] == "completed"
    note = app_db.exec(select(InterviewNote).where(InterviewNote.session_id == first["id"])).one()
    assert note.text == "It moved aside politely." and note.author == "alice"
    second = fast_client.get(f"/api/sessions/{participant['sessions'][1]['id']}").json()
    assert second["next"]["action"] == "start_session"


def test_out_of_order_steps_are_refused_with_409(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    sessions = enrol(fast_client, headers, "P01")["sessions"]
    first, second = sessions[0]["id"], sessions[1]["id"]

    def refused(path: str, fragment: str) -> None:
        response = fast_client.post(path, json={}, headers=headers)
        assert response.status_code == 409, (path, response.text)
        assert fragment in response.json()["detail"]

    refused(f"/api/sessions/{first}/tasks/1/start", "start the session first")
    refused(f"/api/sessions/{second}/start", "before session 1 is finished")
    refused(f"/api/sessions/{first}/finish", "has not started")
    assert fast_client.post(f"/api/sessions/{first}/start", headers=headers).status_code == 200
    refused(f"/api/sessions/{first}/start", "already running")
    refused(f"/api/sessions/{first}/tasks/2/start", "before task 1 is done")
    wait(fast_client, first, "start_task")
    refused(f"/api/sessions/{first}/tasks/1/retry", "Only a failed task can be repeated")
    other = enrol(fast_client, headers, "P02")["sessions"][0]["id"]
    refused(f"/api/sessions/{other}/start", "the robot is busy with session 1 of participant P01")
    response = fast_client.post(f"/api/participants/{sessions[0]['id']}/complete", headers=headers)
    assert response.status_code == 409
    assert "after the last session" in response.json()["detail"]
    assert fast_client.post("/api/sessions/9999/start", headers=headers).status_code == 404


def test_the_state_lives_on_the_server(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    session_id = enrol(fast_client, headers, "P01")["sessions"][0]["id"]
    fast_client.post(f"/api/sessions/{session_id}/start", headers=headers)
    wait(fast_client, session_id, "start_task")
    fast_client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
    wait(fast_client, session_id, "start_task")
    # the browser is closed: a new login (new cookie, new CSRF token) resumes at task 2
    fast_client.cookies.clear()
    assert fast_client.get(f"/sessions/{session_id}", follow_redirects=False).status_code == 303
    login(fast_client, "alice")
    state = fast_client.get(f"/api/sessions/{session_id}").json()
    assert state["next"]["action"] == "start_task" and state["next"]["task_number"] == 2
    page = fast_client.get(f"/sessions/{session_id}")
    assert 'id="btn-start-task"' in page.text
    assert "Start task 2" in page.text


def test_the_app_restarting_mid_task_fails_the_task_and_resends_the_condition(
    app_settings: Settings, users: None, app_db: Session
) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    robot = ManualRobot()
    with TestClient(create_app(app_settings, robot_client=robot)) as client:
        headers = login(client, "alice")
        first = enrol(client, headers, "P01")["sessions"][0]
        session_id = first["id"]
        client.post(f"/api/sessions/{session_id}/start", headers=headers)
        robot.emit("arrived", {"place": "top_of_left_aisle"})
        wait(client, session_id, "start_task")
        assert client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers).is_success
    again = ManualRobot()
    with TestClient(create_app(app_settings, robot_client=again)) as client:
        login(client, "alice")
        state = client.get(f"/api/sessions/{session_id}").json()
        assert state["next"]["action"] == "retry_task"
        assert "restarted" in state["tasks"][0]["flag_reason"]
        assert again.commands[0] == ("configure", robot_condition(first["condition"]))


def test_four_sessions_then_the_final_interview(
    fast_client: Any, app_settings: Settings, app_db: Session
) -> None:
    headers = login(fast_client, "alice")
    participant = enrol(fast_client, headers, "P01")
    for summary in participant["sessions"]:
        state = run_tasks(fast_client, headers, summary["id"])
        answer_questionnaire(app_settings.database_url, fast_client, state["questionnaire"]["url"])
        finished = fast_client.post(
            f"/api/sessions/{summary['id']}/finish", json={"note": "fine"}, headers=headers
        )
        assert finished.status_code == 200, finished.text
    assert finished.json()["next"]["action"] == "final_interview"
    empty = fast_client.post(f"/api/participants/{participant['id']}/complete", headers=headers)
    assert empty.status_code == 409
    completed = fast_client.post(
        f"/api/participants/{participant['id']}/complete",
        json={"final_interview": "The one that turned felt friendlier."},
        headers=headers,
    )
    assert completed.status_code == 200, completed.text
    assert completed.json()["status"] == "completed"
    row = app_db.get(Participant, participant["id"])
    assert row is not None and row.status == "completed" and row.completed_at is not None
    overview = fast_client.get("/api/overview").json()
    assert overview["counts"]["completed"] == 1
    assert overview["balance"][participant["order_index"]]["completed"] == 1
    actions = {e.action for e in app_db.exec(select(AuditEvent))}
    for expected in (
        "participant.enrol",
        "session.start",
        "robot.go_to",
        "task.start",
        "task.done",
        "session.questionnaire",
        "questionnaire.link",
        "questionnaire.submit",
        "interview.create",
        "session.complete",
        "participant.complete",
    ):
        assert expected in actions, expected


def test_excluding_aborts_the_session_and_frees_the_order(
    fast_client: Any, app_db: Session
) -> None:
    headers = login(fast_client, "alice")
    first = enrol(fast_client, headers, "P01")
    enrol(fast_client, headers, "P02")
    session_id = first["sessions"][0]["id"]
    fast_client.post(f"/api/sessions/{session_id}/start", headers=headers)
    wait(fast_client, session_id, "start_task")
    no_reason = fast_client.post(
        f"/api/participants/{first['id']}/exclude", json={"reason": ""}, headers=headers
    )
    assert no_reason.status_code == 422
    excluded = fast_client.post(
        f"/api/participants/{first['id']}/exclude",
        json={"reason": "sensor problem: lost track of the participant"},
        headers=headers,
    )
    assert excluded.status_code == 200, excluded.text
    assert excluded.json()["status"] == "excluded"
    session = app_db.get(StudySession, session_id)
    assert session is not None and session.status == "aborted"
    third = enrol(fast_client, headers, "P03")
    assert third["order_slot"] == first["order_slot"]
    assert third["condition_order"] == first["condition_order"]
    refused = fast_client.post(
        f"/api/sessions/{first['sessions'][1]['id']}/start", json={}, headers=headers
    )
    assert refused.status_code == 409
    assert "excluded" in refused.json()["detail"]
    audit = app_db.exec(
        select(AuditEvent).where(AuditEvent.action.in_(["participant.exclude", "session.abort"]))  # type: ignore[attr-defined]
    ).all()
    assert {e.action for e in audit} == {"participant.exclude", "session.abort"}


def test_a_sensor_fault_flags_the_task_with_its_reason(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    participant = enrol(fast_client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    fast_client.post(f"/api/sessions/{session_id}/start", headers=headers)
    wait(fast_client, session_id, "start_task")
    started = fast_client.post(
        f"/api/sessions/{session_id}/tasks/1/start",
        json={"faults": {"tracking_dropout_s": 2.5}},
        headers=headers,
    )
    assert started.status_code == 200, started.text
    state = wait(fast_client, session_id, "start_task")
    task = state["tasks"][0]
    assert task["status"] == "done" and task["flagged"]
    assert "lost track" in task["flag_reason"]
    assert task["sensing_ok"] is False
    flags = fast_client.get("/api/overview").json()["flags"]
    assert [(f["kind"], f["task_number"], f["state"]) for f in flags] == [("sensing", 1, "open")]
    page = fast_client.get("/")
    assert "lost track" in page.text


def test_a_dropped_connection_fails_the_running_task(
    app_settings: Settings, users: None, app_db: Session
) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    robot = ManualRobot()
    with TestClient(create_app(app_settings, robot_client=robot)) as client:
        headers = login(client, "alice")
        first = enrol(client, headers, "P01")["sessions"][0]
        session_id = first["id"]
        client.post(f"/api/sessions/{session_id}/start", headers=headers)
        robot.emit("arrived", {"place": "top_of_left_aisle"})
        wait(client, session_id, "start_task")
        client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
        task_ref = robot.last("start_task")["task_ref"]
        robot.emit("telemetry", {"task_ref": task_ref, "sample": {"t_s": 1.0}})
        robot.is_connected = False
        robot.emit("connection_lost", {"reason": "network", "task_ref": task_ref})
        state = wait(client, session_id, "retry_task", timeout_s=5)
        assert "connection to the robot was lost" in state["tasks"][0]["flag_reason"]
        deadline = time.monotonic() + 2.0
        while client.get("/api/live/status").json()["state"] != "disconnected":
            assert time.monotonic() < deadline, "the dashboard shows the drop within 2 s"
            time.sleep(0.05)
        refused = client.post(f"/api/sessions/{session_id}/tasks/1/retry", headers=headers)
        assert refused.status_code == 502
        robot.is_connected = True
        robot.emit("connection_restored", {"condition_resent": switches(first["condition"])})
        deadline = time.monotonic() + 2.0
        while client.get("/api/live/status").json()["state"] != "connected":
            assert time.monotonic() < deadline
            time.sleep(0.05)
        retried = client.post(f"/api/sessions/{session_id}/tasks/1/retry", headers=headers)
        assert retried.status_code == 200, retried.text
        assert robot.last("go_to") == "top_of_left_aisle"
        assert retried.json()["tasks"][0]["status"] == "pending"
        assert retried.json()["tasks"][0]["flag_reason"] is None
        retry = app_db.exec(select(AuditEvent).where(AuditEvent.action == "task.retry")).one()
        assert "connection" in retry.details["previous_flag"]


def test_a_robot_that_refuses_is_a_502_and_the_attempt_is_kept(
    app_settings: Settings, users: None, app_db: Session
) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    robot = ManualRobot()
    robot.refuse = "emergency stop pressed"
    with TestClient(create_app(app_settings, robot_client=robot)) as client:
        headers = login(client, "alice")
        session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
        response = client.post(f"/api/sessions/{session_id}/start", headers=headers)
        assert response.status_code == 502
        assert "emergency stop pressed" in response.json()["detail"]
        state = client.get(f"/api/sessions/{session_id}").json()
        assert state["status"] == "pending"
    command = app_db.exec(select(RobotCommand)).one()
    assert command.kind == "configure" and command.ok is False


@pytest.mark.parametrize("blind", [True, False])
def test_session_state_json_respects_blind_mode(fast_client: Any, blind: bool) -> None:
    headers = login(fast_client, "alice", blind=blind)
    participant = enrol(fast_client, headers, "P01")
    state = fast_client.get(f"/api/sessions/{participant['sessions'][0]['id']}").json()
    assert state["title"] == "Session 1 of 4"
    if blind:
        assert state["condition"] is None and participant["condition_order"] is None
    else:
        assert state["condition"] == participant["condition_order"][0]


def test_a_session_runs_on_sqlite_and_postgresql(any_backend_client: tuple[Any, str]) -> None:
    client, database_url = any_backend_client
    headers = login(client, "alice")
    participant = enrol(client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    state = run_tasks(client, headers, session_id)
    assert all(t["samples"] > 50 for t in state["tasks"])
    answer_questionnaire(database_url, client, state["questionnaire"]["url"])
    done = client.post(f"/api/sessions/{session_id}/finish", json={"note": "ok"}, headers=headers)
    assert done.status_code == 200 and done.json()["status"] == "completed"
    overview = client.get("/api/overview").json()
    assert overview["counts"]["in_progress"] == 1
    assert [e["action"] for e in overview["audit"]][0] == "session.complete"


def test_excluding_works_while_the_robot_is_unreachable(
    app_settings: Settings, users: None, app_db: Session
) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    robot = ManualRobot()
    with TestClient(create_app(app_settings, robot_client=robot)) as client:
        headers = login(client, "alice")
        participant = enrol(client, headers, "P01")
        session_id = participant["sessions"][0]["id"]
        client.post(f"/api/sessions/{session_id}/start", headers=headers)
        robot.emit("arrived", {"place": "top_of_left_aisle"})
        wait(client, session_id, "start_task")
        client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
        robot.refuse = "emergency stop pressed"
        excluded = client.post(
            f"/api/participants/{participant['id']}/exclude",
            json={"reason": "felt unwell"},
            headers=headers,
        )
        assert excluded.status_code == 200, excluded.text
        session = client.get(f"/api/sessions/{session_id}").json()
        assert session["status"] == "aborted"
        assert session["tasks"][0]["status"] == "failed"
    stop = app_db.exec(select(RobotCommand).where(RobotCommand.kind == "stop")).one()
    assert stop.ok is False


def test_a_fault_on_the_way_offers_to_send_the_robot_again(
    app_settings: Settings, users: None
) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    robot = ManualRobot()
    with TestClient(create_app(app_settings, robot_client=robot)) as client:
        headers = login(client, "alice")
        session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
        client.post(f"/api/sessions/{session_id}/start", headers=headers)
        robot.emit("fault", {"message": "did not reach 'top_of_left_aisle' in 120 s"})
        state = wait(client, session_id, "send_robot")
        assert state["next"]["waiting"] is None, "not waiting: the go_to has failed"
        refused = client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
        assert refused.status_code == 409
        assert "has not arrived at the top of the left aisle" in refused.json()["detail"]
        # it got there after all: the late arrival still counts
        robot.emit("arrived", {"place": "top_of_left_aisle"})
        assert wait(client, session_id, "start_task")["next"]["task_number"] == 1
