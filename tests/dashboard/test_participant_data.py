"""Participants' data: consent at enrolment, withdrawal (data kept or deleted, the order slot
replaced), deletion, the answers view - on SQLite and PostgreSQL."""

from __future__ import annotations

from typing import Any

from sqlmodel import Session, col, select

from study_app.db import make_engine
from study_app.models import (
    AuditEvent,
    InterviewNote,
    ItemAnswer,
    Participant,
    QuestionnaireResponse,
    StudySession,
    Task,
    TelemetrySample,
)
from tests.dashboard.conftest import answer_questionnaire, enrol, login, run_tasks


def _csrf(page_html: str) -> str:
    return page_html.split('name="csrf_token" value="', 1)[1].split('"', 1)[0]


def _one_session_with_data(
    client: Any, database_url: str, headers: dict[str, str], code: str
) -> dict[str, Any]:
    participant = enrol(client, headers, code)
    session_id = participant["sessions"][0]["id"]
    state = run_tasks(client, headers, session_id)
    answer_questionnaire(database_url, client, state["questionnaire"]["url"])
    finished = client.post(
        f"/api/sessions/{session_id}/finish", json={"note": "it was polite"}, headers=headers
    )
    assert finished.status_code == 200, finished.text
    return participant


def _counts(database_url: str, participant_id: int) -> dict[str, int]:
    engine = make_engine(database_url)
    with Session(engine) as db:
        sessions = [
            s.id
            for s in db.exec(
                select(StudySession).where(StudySession.participant_id == participant_id)
            )
        ]
        tasks = [t.id for t in db.exec(select(Task).where(col(Task.session_id).in_(sessions)))]
        responses = [
            r.id
            for r in db.exec(
                select(QuestionnaireResponse).where(
                    col(QuestionnaireResponse.session_id).in_(sessions)
                )
            )
        ]
        counts = {
            "participant": 1 if db.get(Participant, participant_id) else 0,
            "sessions": len(sessions),
            "answers": len(
                db.exec(select(ItemAnswer).where(col(ItemAnswer.response_id).in_(responses))).all()
            ),
            "notes": len(
                db.exec(
                    select(InterviewNote).where(InterviewNote.participant_id == participant_id)
                ).all()
            ),
            "samples": len(
                db.exec(
                    select(TelemetrySample).where(col(TelemetrySample.task_id).in_(tasks))
                ).all()
            ),
        }
    engine.dispose()
    return counts


def test_consent_withdrawal_and_deletion_on_both_databases(
    any_backend_client: tuple[Any, str],
) -> None:
    client, database_url = any_backend_client
    headers = login(client, "alice")
    keeper = _one_session_with_data(client, database_url, headers, "P01")
    leaver = _one_session_with_data(client, database_url, headers, "P02")
    gone = _one_session_with_data(client, database_url, headers, "P03")
    assert keeper["consent_version"] == "2026-12 v1" and keeper["consented_at"] is not None

    # withdraw, keeping the data: everything stays, the order is free again
    kept = client.post(
        f"/api/participants/{keeper['id']}/withdraw", json={"keep_data": True}, headers=headers
    )
    assert kept.status_code == 200, kept.text
    assert kept.json()["status"] == "withdrawn" and kept.json()["withdrawal_data"] == "kept"
    assert [s["status"] for s in kept.json()["sessions"]][1:] == ["aborted"] * 3
    before = _counts(database_url, keeper["id"])
    assert before["answers"] == 11 and before["notes"] == 1 and before["samples"] > 0
    again = client.post(
        f"/api/participants/{keeper['id']}/withdraw", json={"keep_data": True}, headers=headers
    )
    assert again.status_code == 409
    successor = enrol(client, headers, "P04")
    assert successor["order_slot"] == keeper["order_slot"]
    assert successor["condition_order"] == keeper["condition_order"]

    # withdraw, deleting the data: the participant row stays (withdrawn), the data goes
    deleted = client.post(
        f"/api/participants/{leaver['id']}/withdraw",
        json={"keep_data": False, "reason": "changed their mind"},
        headers=headers,
    )
    assert deleted.status_code == 200, deleted.text
    assert deleted.json()["withdrawal_data"] == "deleted" and deleted.json()["age"] is None
    after = _counts(database_url, leaver["id"])
    assert after["participant"] == 1 and after["answers"] == 0
    assert after["notes"] == 0 and after["samples"] == 0

    # delete: nothing of the participant remains, the audit log says who did it
    wrong = client.post(
        f"/api/participants/{gone['id']}/delete", json={"confirm_code": "P0"}, headers=headers
    )
    assert wrong.status_code == 422
    removed = client.post(
        f"/api/participants/{gone['id']}/delete", json={"confirm_code": "P03"}, headers=headers
    )
    assert removed.status_code == 200, removed.text
    assert _counts(database_url, gone["id"]) == {
        "participant": 0,
        "sessions": 0,
        "answers": 0,
        "notes": 0,
        "samples": 0,
    }
    assert client.get(f"/api/participants/{gone['id']}").status_code == 404
    engine = make_engine(database_url)
    with Session(engine) as db:
        actions = {
            (e.action, e.details.get("code"), e.actor)
            for e in db.exec(select(AuditEvent).where(col(AuditEvent.action).like("participant.%")))
        }
    engine.dispose()
    assert ("participant.withdraw", "P01", "alice") in actions
    assert ("participant.withdraw", "P02", "alice") in actions
    assert ("participant.delete", "P03", "alice") in actions
    # the freed orders go to the next participants, the lowest slot first
    assert enrol(client, headers, "P05")["order_slot"] == leaver["order_slot"]
    assert enrol(client, headers, "P06")["order_slot"] == gone["order_slot"]


def test_withdrawing_during_a_session_stops_it(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    participant = enrol(fast_client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    fast_client.post(f"/api/sessions/{session_id}/start", headers=headers)
    withdrawn = fast_client.post(
        f"/api/participants/{participant['id']}/withdraw", json={"keep_data": True}, headers=headers
    )
    assert withdrawn.status_code == 200, withdrawn.text
    assert withdrawn.json()["sessions"][0]["status"] == "aborted"
    state = fast_client.get(f"/api/sessions/{session_id}").json()
    assert state["allowed"] == []


def test_the_enrol_form_keeps_what_was_typed_and_suggests_the_next_code(
    fast_client: Any,
) -> None:
    headers = login(fast_client, "alice")
    enrol(fast_client, headers, "S07")
    page = fast_client.get("/participants").text
    assert 'value="S08"' in page
    assert 'value="2026-12 v1"' in page, "the consent version used last is suggested"
    refused = fast_client.post(
        "/participants/enrol",
        data={
            "csrf_token": _csrf(page),
            "code": "S07",
            "age": "31",
            "gender": "female",
            "consent": "yes",
            "consent_version": "v2",
        },
    )
    assert "already used" in refused.text
    assert 'value="S07"' in refused.text and 'value="31"' in refused.text
    assert '<option value="female" selected>' in refused.text and 'value="v2"' in refused.text
    no_consent = fast_client.post(
        "/participants/enrol",
        data={"csrf_token": _csrf(refused.text), "code": "S09", "consent_version": "v2"},
    )
    assert "signed the consent form" in no_consent.text
    assert 'value="S09"' in no_consent.text


def test_the_answers_page_shows_item_texts_values_and_times(
    fast_client: Any, app_settings: Any
) -> None:
    headers = login(fast_client, "alice")
    participant = _one_session_with_data(fast_client, app_settings.database_url, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    answers = fast_client.get(f"/api/sessions/{session_id}/answers").json()
    rows = [r for page in answers["pages"] for r in page["rows"]]
    assert len(rows) == 11 and all(r["value"] in (3, 4, 5) for r in rows)
    assert all(r["seconds"] is not None for r in rows)
    page = fast_client.get(f"/sessions/{session_id}/answers").text
    assert "Happy" in page or "happy" in page
    assert "reverse-keyed" in page or all(not r["reverse_keyed"] for r in rows)
    assert (
        f'href="/sessions/{session_id}/answers"'
        in fast_client.get(f"/participants/{participant['id']}").text
    )
    pending = participant["sessions"][1]["id"]
    assert fast_client.get(f"/api/sessions/{pending}/answers").status_code == 404
