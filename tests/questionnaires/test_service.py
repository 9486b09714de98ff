"""The questionnaire service on both databases (SQLite and PostgreSQL)."""

from __future__ import annotations

import pytest
from sqlmodel import Session

from study_app.services import participants
from study_app.services import questionnaire as service
from study_app.services.studies import current_study, protocol_of
from study_app.statuses import SessionStatus


def _first_session(db: Session, code: str) -> int:
    study = current_study(db=db)
    assert study is not None
    participant = participants.enrol(db=db, study=study, code=code)
    assert participant.id is not None
    session = participants.sessions_of(db=db, participant_id=participant.id)[0]
    assert session.id is not None
    session.status = SessionStatus.QUESTIONNAIRE  # its tasks done: the link may be made
    return session.id


def test_whole_questionnaire_round_trip(db: Session) -> None:
    session_id = _first_session(db, "S01")
    response = service.create_link(db=db, session_id=session_id, seed=7)
    db.commit()
    assert service.create_link(db=db, session_id=session_id).token == response.token
    found = service.find_by_token(db=db, token=response.token)
    plan = service.plan_of(db=db, response=found)
    assert [p.instrument.id for p in plan.pages] == ["rosas", "godspeed"]
    for k, item in enumerate(plan.items):
        service.save_answer(
            db=db, response=found, item_id=item.id, value=k % 7 + 1, elapsed_ms=1500 * (k + 1)
        )
    service.save_answer(db=db, response=found, item_id=plan.items[0].id, value=7, elapsed_ms=99_000)
    service.submit(db=db, response=found)
    db.commit()
    summary = service.summarize(db=db, response=found)
    assert summary.status == "submitted" and summary.n_answered == 11
    assert summary.scores is not None and set(summary.scores) == {"warmth", "likeability"}
    assert set(summary.page_timings) == {"rosas", "godspeed"}
    with pytest.raises(service.QuestionnaireClosedError):
        service.submit(db=db, response=found)
    with pytest.raises(service.QuestionnaireClosedError):
        service.save_answer(db=db, response=found, item_id=plan.items[1].id, value=1)
    rows = service.answer_rows(db=db, study_id=current_study(db=db).id)  # type: ignore[union-attr, arg-type]
    assert len(rows) == 11
    assert next(r for r in rows if r["item_id"] == plan.items[0].id)["changes"] == 1


def test_order_is_seeded_per_response(db: Session) -> None:
    study = current_study(db=db)
    assert study is not None
    protocol = protocol_of(study)
    same = [
        [i.id for i in service.plan_questionnaire(protocol=protocol, seed=3).items]
        for _ in range(2)
    ]
    other = [i.id for i in service.plan_questionnaire(protocol=protocol, seed=4).items]
    assert same[0] == same[1] and other != same[0]
    assert sorted(other) == sorted(same[0])


def test_notes_and_bad_notes(db: Session) -> None:
    session_id = _first_session(db, "S02")
    note = service.save_session_note(db=db, session_id=session_id, text="Rushed.", author="e")
    again = service.save_session_note(
        db=db, session_id=session_id, text="Rushed, kind.", author="f"
    )
    assert again.id == note.id and again.text == "Rushed, kind." and again.author == "f"
    with pytest.raises(service.InterviewNoteError, match="empty"):
        service.save_session_note(db=db, session_id=session_id, text=" \n ", author="e")
    with pytest.raises(service.InterviewNoteError, match="longer"):
        service.save_final_interview(
            db=db,
            participant_id=note.participant_id,
            text="x" * (service.MAX_NOTE_CHARS + 1),
            author="e",
        )
    with pytest.raises(service.QuestionnaireNotFoundError):
        service.find_by_token(db=db, token="nope")


def test_a_link_made_without_a_seed_is_stored_on_both_databases(db: Session) -> None:
    """The drawn seed must fit the 32-bit INTEGER column of PostgreSQL."""
    session_id = _first_session(db, "S99")
    response = service.create_link(db=db, session_id=session_id)
    db.commit()
    db.refresh(response)
    assert 0 <= response.item_order_seed < 2**31
