"""An aborted session can be run again: a new attempt with the same condition at the same place
in the order, audited; the participant keeps all four conditions and the analysis uses the
completed attempt (an aborted attempt's answers never count)."""

from __future__ import annotations

from typing import Any

from sqlmodel import Session, col, select

from study_app.models import AuditEvent, StudySession
from study_app.services.dataset import load_study_dataset
from study_app.services.studies import current_study
from study_app.settings import Settings
from tests.dashboard.conftest import answer_questionnaire, enrol, login, run_tasks, wait


def _finish(client: Any, headers: dict[str, str], url: str, session_id: int) -> None:
    state = run_tasks(client, headers, session_id)
    answer_questionnaire(url, client, state["questionnaire"]["url"])
    wait(client, session_id, "finish_session")
    done = client.post(f"/api/sessions/{session_id}/finish", json={"note": "ok"}, headers=headers)
    assert done.status_code == 200, done.text


def test_an_aborted_session_is_run_again_and_only_the_completed_attempt_is_analysed(
    fast_client: Any, app_settings: Settings, app_db: Session
) -> None:
    url = app_settings.database_url
    headers = login(fast_client, "alice")
    participant = enrol(fast_client, headers, "P01")
    first = participant["sessions"][0]["id"]
    condition = participant["sessions"][0]["condition"]

    # Aborted at the interview, after the questionnaire was answered: those answers must not
    # count next to the rerun's.
    state = run_tasks(fast_client, headers, first)
    answer_questionnaire(url, fast_client, state["questionnaire"]["url"])
    wait(fast_client, first, "finish_session")
    aborted = fast_client.post(
        f"/api/sessions/{first}/abort", json={"reason": "fire alarm"}, headers=headers
    ).json()
    assert aborted["status"] == "aborted"
    assert aborted["next"]["action"] == "rerun_session"
    assert aborted["next"]["message"].startswith("The session was aborted: fire alarm.")

    second = participant["sessions"][1]["id"]
    assert fast_client.post(f"/api/sessions/{second}/start", headers=headers).status_code == 200
    wait(fast_client, second, "start_task")
    # Session 2 under way: the rerun waits in the order, it cannot start before session 2 ends.
    rerun = fast_client.post(
        f"/api/sessions/{first}/rerun", json={"reason": "after the alarm"}, headers=headers
    )
    assert rerun.status_code == 200, rerun.text
    old = rerun.json()
    new_id = old["rerun_id"]
    assert old["next"]["message"].endswith("It is run again (attempt 2).")
    again = fast_client.post(f"/api/sessions/{first}/rerun", headers=headers)
    assert again.status_code == 409 and "already run again" in again.json()["detail"]

    new = fast_client.get(f"/api/sessions/{new_id}").json()
    assert (new["position"], new["attempt"], new["rerun_of_id"]) == (1, 2, first)
    assert new["condition"] == condition and new["status"] == "pending"
    assert new["title"] == "Session 1 of 4, attempt 2" and new["n_sessions"] == 4
    fast_client.post(f"/api/sessions/{second}/abort", json={"reason": "test"}, headers=headers)

    _finish(fast_client, headers, url, new_id)
    for later in participant["sessions"][2:]:
        _finish(fast_client, headers, url, later["id"])
    # Session 2 was aborted too: the final interview waits until it is run again.
    refused = fast_client.post(
        f"/api/participants/{participant['id']}/complete",
        json={"final_interview": "liked the robot"},
        headers=headers,
    )
    assert refused.status_code == 409 and "session 2 is aborted" in refused.json()["detail"]
    rerun_2 = fast_client.post(f"/api/sessions/{second}/rerun", headers=headers).json()
    _finish(fast_client, headers, url, rerun_2["rerun_id"])
    completed = fast_client.post(
        f"/api/participants/{participant['id']}/complete",
        json={"final_interview": "liked the robot"},
        headers=headers,
    )
    assert completed.status_code == 200, completed.text

    app_db.expire_all()
    attempts = list(app_db.exec(select(StudySession).order_by(col(StudySession.id))))
    assert sorted((s.position, s.attempt, s.status) for s in attempts) == [
        (1, 1, "aborted"),
        (1, 2, "completed"),
        (2, 1, "aborted"),
        (2, 2, "completed"),
        (3, 1, "completed"),
        (4, 1, "completed"),
    ]
    events = list(app_db.exec(select(AuditEvent).where(AuditEvent.action == "session.rerun")))
    assert [(e.target_id, e.details["rerun_of"], e.details["attempt"]) for e in events] == [
        (new_id, first, 2),
        (rerun_2["rerun_id"], second, 2),
    ]
    assert events[0].details["reason"] == "after the alarm"

    study = current_study(db=app_db)
    assert study is not None and study.id is not None
    dataset = load_study_dataset(db=app_db, study_id=study.id)
    per_condition = dataset.scores.groupby("condition")["score"].count()
    assert len(per_condition) == 4 and set(per_condition) == {2}  # warmth and likeability, once
    items_of_first = dataset.items[dataset.items["session_position"] == 1]
    n_items = len(dataset.items) // 4
    assert len(items_of_first) == n_items  # the rerun's answers alone


def test_the_dashboard_offers_the_rerun_and_warns_before_an_abort(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    participant = enrol(fast_client, headers, "P01")
    first = participant["sessions"][0]["id"]
    fast_client.post(f"/api/sessions/{first}/start", headers=headers)
    wait(fast_client, first, "start_task")
    page = fast_client.get(f"/sessions/{first}").text
    assert 'id="abort-warning"' in page and "Run this session again" in page
    token = fast_client.get("/api/auth/me").json()["csrf_token"]
    fast_client.post(
        f"/sessions/{first}/action/abort_session",
        data={"csrf_token": token, "reason": "participant felt unwell"},
    )
    aborted_page = fast_client.get(f"/sessions/{first}").text
    assert f'action="/sessions/{first}/action/rerun_session"' in aborted_page
    assert "aborted: aborted" not in aborted_page
    moved = fast_client.post(
        f"/sessions/{first}/action/rerun_session",
        data={"csrf_token": token},
        follow_redirects=False,
    )
    assert moved.status_code == 303
    new_id = fast_client.get(f"/api/sessions/{first}").json()["rerun_id"]
    assert moved.headers["location"] == f"/sessions/{new_id}"
    assert "Session 1 of 4, attempt 2" in fast_client.get(moved.headers["location"]).text
