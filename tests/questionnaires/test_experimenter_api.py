"""The experimenter's side: links, QR code, progress and scores, interview notes, exports."""

from __future__ import annotations

from typing import Any

import pandas as pd
import pytest
from sqlmodel import Session

from study_app.models import StudySession
from study_app.questionnaires.reliability import subscale_alphas
from study_app.services import questionnaire as service
from study_app.services.studies import current_study
from study_app.statuses import SessionStatus
from tests.questionnaires.conftest import Link
from tests.questionnaires.test_participant_api import PAPER_ITEM_IDS


def test_make_link_is_idempotent_and_reports_progress(
    experimenter: Any, client: Any, links: list[Link], app_db: Session
) -> None:
    session_id = links[0].session_id + 1  # the participant's second session: no link yet
    assert client.get(f"/api/sessions/{session_id}/questionnaire").status_code == 404
    # Before its tasks are done a session gets no link (409 with the reason) ...
    early = client.post(f"/api/sessions/{session_id}/questionnaire")
    assert early.status_code == 409 and "after the session's tasks" in early.json()["detail"]
    # ... once they are, it does.
    second = app_db.get(StudySession, session_id)
    assert second is not None
    second.status = SessionStatus.QUESTIONNAIRE
    app_db.commit()
    made = client.post(f"/api/sessions/{session_id}/questionnaire")
    assert made.status_code == 200
    body = made.json()
    again = client.post(f"/api/sessions/{session_id}/questionnaire").json()
    assert again["token"] == body["token"] and again["response_id"] == body["response_id"]
    assert body["url"].endswith(f"/q/{body['token']}")
    assert body["url"].startswith("http://testserver/")
    assert (body["status"], body["n_items"], body["n_answered"]) == ("open", 11, 0)
    assert body["scores"] is None and body["language"] == "ja"
    assert client.post("/api/sessions/99999/questionnaire").status_code == 404


def test_scores_and_flags_after_submit(experimenter: Any, client: Any, links: list[Link]) -> None:
    token = links[0].token
    # warmth 1..6 (mean 3.5) answered 0.4 s apart: a too-fast page; likeability all 6 slowly
    for k, item_id in enumerate(PAPER_ITEM_IDS[:6]):
        value = k + 1
        client.post(
            f"/api/q/{token}/answers",
            json={"item_id": item_id, "value": value, "elapsed_ms": 400 * (k + 1)},
        )
    for k, item_id in enumerate(PAPER_ITEM_IDS[6:]):
        client.post(
            f"/api/q/{token}/answers",
            json={"item_id": item_id, "value": 6, "elapsed_ms": 2400 + 3000 * (k + 1)},
        )
    assert client.post(f"/api/q/{token}/submit", json={}).status_code == 200
    info = client.get(f"/api/sessions/{links[0].session_id}/questionnaire").json()
    assert info["status"] == "submitted" and info["submitted_at"]
    assert info["scores"] == {"warmth": pytest.approx(3.5), "likeability": pytest.approx(6.0)}
    assert info["flags"]["rosas"]["too_fast"] is True
    assert info["flags"]["rosas"]["straightlined"] is False
    assert info["flags"]["godspeed"]["too_fast"] is False
    assert info["flags"]["godspeed"]["straightlined"] is True
    assert info["flags"]["godspeed"]["median_item_s"] == pytest.approx(3.0)
    assert info["flagged"] is True


def test_qr_code_is_an_svg_of_the_link(experimenter: Any, client: Any, links: list[Link]) -> None:
    response = client.get(f"/api/sessions/{links[0].session_id}/questionnaire/qr.svg")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("image/svg+xml")
    assert response.text.lstrip().startswith("<?xml") or "<svg" in response.text[:200]
    assert "<path" in response.text
    assert client.get("/api/sessions/99999/questionnaire/qr.svg").status_code == 404


def test_qr_svg_encodes_different_links_differently() -> None:
    first = service.qr_svg(url="http://tablet.local/q/" + "a" * 43)
    second = service.qr_svg(url="http://tablet.local/q/" + "b" * 43)
    assert "<svg" in first and first != second


def test_submit_moves_the_session_to_the_interview(
    client: Any, links: list[Link], app_db: Session
) -> None:
    session = app_db.get(StudySession, links[0].session_id)
    assert session is not None
    session.status = "questionnaire"
    app_db.add(session)
    app_db.commit()
    for item_id in PAPER_ITEM_IDS:
        client.post(f"/api/q/{links[0].token}/answers", json={"item_id": item_id, "value": 4})
    client.post(f"/api/q/{links[0].token}/submit", json={})
    app_db.expire_all()
    assert app_db.get(StudySession, links[0].session_id).status == "interview"  # type: ignore[union-attr]


def test_interview_notes_are_written_replaced_and_listed(
    experimenter: Any, client: Any, links: list[Link]
) -> None:
    session_url = f"/api/sessions/{links[0].session_id}/interview-note"
    # The audit log's actor is who is logged in: another author is refused, not stored.
    forged = client.put(session_url, json={"text": "Forged.", "author": "alice"})
    assert forged.status_code == 422 and "logged-in account" in forged.json()["detail"]
    first = client.put(session_url, json={"text": "  It was kind.  ", "author": "exp"})
    assert first.status_code == 200
    assert first.json()["text"] == "It was kind." and first.json()["kind"] == "session"
    replaced = client.put(session_url, json={"text": "It was kind; it looked at me."})
    assert replaced.json()["id"] == first.json()["id"]
    assert replaced.json()["author"] == "exp"  # the logged-in user edited it last
    final_url = f"/api/participants/{links[0].participant_id}/final-interview"
    final = client.put(final_url, json={"text": "Preferred the rotating robot."})
    assert final.status_code == 200 and final.json()["session_id"] is None
    notes = client.get(f"/api/participants/{links[0].participant_id}/interview-notes").json()
    assert [(n["kind"], n["text"]) for n in notes] == [
        ("session", "It was kind; it looked at me."),
        ("final", "Preferred the rotating robot."),
    ]
    assert client.get(f"/api/participants/{links[1].participant_id}/interview-notes").json() == []
    audit = client.get("/api/audit", params={"action": "interview."}).json()
    assert {e["actor"] for e in audit} == {"exp"} and len(audit) == 3


@pytest.mark.parametrize(
    ("path", "kwargs", "status", "message"),
    [
        ("session", {"json": {"text": "   "}}, 422, "empty"),
        ("session", {"json": {}}, 422, "text"),
        ("session", {"json": {"text": "x", "mood": "good"}}, 422, "mood"),
        ("session", {"content": b"plain text"}, 400, "not JSON"),
        ("missing-session", {"json": {"text": "x"}}, 404, "no study session"),
        ("missing-participant", {"json": {"text": "x"}}, 404, "no participant"),
    ],
)
def test_bad_interview_notes_are_rejected(
    experimenter: Any,
    client: Any,
    links: list[Link],
    path: str,
    kwargs: dict[str, Any],
    status: int,
    message: str,
) -> None:
    url = {
        "session": f"/api/sessions/{links[0].session_id}/interview-note",
        "missing-session": "/api/sessions/99999/interview-note",
        "missing-participant": "/api/participants/99999/final-interview",
    }[path]
    response = client.put(url, **kwargs)
    assert response.status_code == status
    assert message in response.json()["detail"]
    notes = client.get(f"/api/participants/{links[0].participant_id}/interview-notes").json()
    assert notes == []


def test_exports_feed_subscale_alphas(
    experimenter: Any, client: Any, links: list[Link], app_db: Session
) -> None:
    for link, offset in zip(links, (0, 2), strict=True):
        for k, item_id in enumerate(PAPER_ITEM_IDS):
            value = min(7, 1 + offset + k % 3)
            client.post(f"/api/q/{link.token}/answers", json={"item_id": item_id, "value": value})
    client.put(f"/api/sessions/{links[0].session_id}/interview-note", json={"text": "Kind."})
    study = current_study(db=app_db)
    assert study is not None and study.id is not None
    rows = service.answer_rows(db=app_db, study_id=study.id)
    assert len(rows) == 22
    assert {r["participant"] for r in rows} == {"P01", "P02"}
    assert all(r["points"] == 7 and r["reverse_keyed"] is False for r in rows)
    alphas = subscale_alphas(pd.DataFrame(rows))
    assert set(alphas["subscale"]) == {"warmth", "likeability"}
    assert (alphas["n_responses"] == 2).all()
    notes = service.note_rows(db=app_db, study_id=study.id)
    assert [(n["participant"], n["kind"], n["text"]) for n in notes] == [
        ("P01", "session", "Kind.")
    ]
    assert notes[0]["condition"]


def test_experimenter_endpoints_need_a_login_and_the_role(
    client: Any, links: list[Link], app_settings: Any
) -> None:
    from tests.questionnaires.conftest import add_user, log_in

    session_id, participant_id = links[0].session_id, links[0].participant_id
    for method, url in [
        ("post", f"/api/sessions/{session_id}/questionnaire"),
        ("get", f"/api/sessions/{session_id}/questionnaire"),
        ("get", f"/api/sessions/{session_id}/questionnaire/qr.svg"),
        ("put", f"/api/sessions/{session_id}/interview-note"),
        ("put", f"/api/participants/{participant_id}/final-interview"),
        ("get", f"/api/participants/{participant_id}/interview-notes"),
    ]:
        kwargs = {"json": {"text": "x"}} if method != "get" else {}
        response = getattr(client, method)(url, **kwargs)
        assert response.status_code == 401, url
    add_user(app_settings.database_url, "ana", "analyst")
    log_in(client, "ana")
    assert client.get(f"/api/sessions/{session_id}/questionnaire").status_code == 200
    refused = client.put(f"/api/sessions/{session_id}/interview-note", json={"text": "x"})
    assert refused.status_code == 403 and "analyst" in refused.json()["detail"]
    del client.headers["X-CSRF-Token"]
    add_user(app_settings.database_url, "exp2", "experimenter")
    log_in(client, "exp2")
    del client.headers["X-CSRF-Token"]
    no_csrf = client.put(f"/api/sessions/{session_id}/interview-note", json={"text": "x"})
    assert no_csrf.status_code == 403 and "CSRF" in no_csrf.json()["detail"]
    assert client.get(f"/api/participants/{participant_id}/interview-notes").json() == []
