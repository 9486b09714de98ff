"""The questionnaire service on both databases (SQLite and PostgreSQL)."""

from __future__ import annotations

import pytest
from sqlmodel import Session, select

from study_app.models import AuditEvent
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


def _link_read_twice(db: Session, code: str) -> tuple[Session, str]:
    """A link, and a second session on the same database that has not read it yet."""
    session_id = _first_session(db, code)
    token = service.create_link(db=db, session_id=session_id, seed=5).token
    db.commit()
    other = Session(db.get_bind())
    return other, token


def test_a_submit_read_before_another_request_submitted_is_refused(db: Session) -> None:
    """The routes read the response before their writer turn: a second submit that read it
    while it was still open must lose (409), not submit again over the first."""
    other, token = _link_read_twice(db, "R01")
    with other:
        late = service.find_by_token(db=other, token=token)  # read while open
        first = service.find_by_token(db=db, token=token)
        for item in service.plan_of(db=db, response=first).items:
            service.save_answer(db=db, response=first, item_id=item.id, value=4)
        service.submit(db=db, response=first)
        db.commit()
        assert late.status == "open"  # what the late request saw
        with pytest.raises(service.QuestionnaireClosedError):
            service.submit(db=other, response=late)
        other.rollback()
    submits = db.exec(select(AuditEvent).where(AuditEvent.action == "questionnaire.submit"))
    assert len(list(submits)) == 1


def test_an_opening_read_before_another_one_keeps_the_first_time(db: Session) -> None:
    other, token = _link_read_twice(db, "R02")
    with other:
        late = service.find_by_token(db=other, token=token)
        assert late.opened_at is None
        first = service.mark_opened(db=db, response=service.find_by_token(db=db, token=token))
        db.commit()
        assert first.opened_at is not None
        service.mark_opened(db=other, response=late, language="en")
        other.commit()
        assert late.opened_at == first.opened_at  # the late request reports the stored time
        assert late.language == "en"
    db.expire_all()
    stored = service.find_by_token(db=db, token=token)
    assert stored.opened_at == first.opened_at and stored.language == "en"


def test_a_language_switch_read_before_the_submit_leaves_the_language(db: Session) -> None:
    other, token = _link_read_twice(db, "R03")
    with other:
        late = service.find_by_token(db=other, token=token)
        language = late.language
        switched = "en" if language == "ja" else "ja"
        first = service.find_by_token(db=db, token=token)
        for item in service.plan_of(db=db, response=first).items:
            service.save_answer(db=db, response=first, item_id=item.id, value=2)
        service.submit(db=db, response=first)
        db.commit()
        service.mark_opened(db=other, response=late, language=switched)
        other.commit()
        assert late.language == language and late.status == "submitted"
