"""Flags: what the experimenter should look at, and what became of each.

A flag comes from the stored data (nothing writes "a flag" as such):

- ``task`` / ``sensing``: a task's ``flag_reason`` (the condition not shown, sensing lost, a
  failed or stopped crossing); ``sensing`` when the telemetry check says sensing failed;
- ``session``: a line of the session's ``flag_reason`` that no task flag shows any more - a task
  stopped and then repeated, an abort;
- ``questionnaire``: a submitted questionnaire answered very fast or all the same.

Its state: ``open``; ``resolved`` with a note by whom and when (a `FlagReview` row, or by the
system when a repeated task finished without a flag); ``excluded`` when the participant was
excluded. The Overview, the session page, Results, the exports and the audit log all read them
from here, so they say the same.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime

from sqlmodel import Session, col, select

from study_app.models import (
    FlagReview,
    Participant,
    QuestionnaireResponse,
    StudySession,
    Task,
    utcnow,
)
from study_app.services import audit
from study_app.services import questionnaire as questionnaires
from study_app.statuses import FlagState, ParticipantStatus, ResponseStatus, TaskStatus

SYSTEM = "system"


class FlagError(LookupError):
    """No flag with that key (404)."""


@dataclass(frozen=True)
class Flag:
    key: str
    kind: str  # "task" | "sensing" | "session" | "questionnaire"
    participant_id: int
    participant_code: str
    session_id: int
    position: int
    task_number: int | None
    reason: str
    state: FlagState
    note: str | None = None
    reviewed_by: str | None = None
    reviewed_at: datetime | None = None

    @property
    def is_open(self) -> bool:
        return self.state == FlagState.OPEN


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _instrument_name(instrument_id: str) -> str:
    """An instrument as people call it (``RoSAS``), not its file's id (``rosas``)."""
    from study_app.questionnaires.instruments import get_instrument

    try:
        return get_instrument(instrument_id).name
    except ValueError:
        return instrument_id


def _task_number_of_line(line: str) -> int | None:
    head, _, _rest = line.partition(":")
    words = head.split()
    if len(words) == 2 and words[0] == "task" and words[1].isdigit():
        return int(words[1])
    return None


def _raw_flags(
    session: StudySession, tasks: list[Task], summary: questionnaires.ResponseSummary | None
) -> list[tuple[str, str, int | None, str, str | None]]:
    """(key, kind, task number, reason, system note) of one session, before reviews;
    ``summary``: its submitted questionnaire's, None if none was submitted."""
    assert session.id is not None
    found: list[tuple[str, str, int | None, str, str | None]] = []
    shown_by_tasks: set[str] = set()
    by_number = {t.number: t for t in tasks}
    for task in tasks:
        if task.flag_reason:
            sensing = (task.check or {}).get("sensing_ok") is False
            found.append(
                (
                    f"task:{task.id}",
                    "sensing" if sensing else "task",
                    task.number,
                    task.flag_reason,
                    None,
                )
            )
            shown_by_tasks.add(f"task {task.number}: {task.flag_reason}")
    for line in (session.flag_reason or "").split("\n"):
        line = line.strip()
        if not line or line in shown_by_tasks:
            continue
        number = _task_number_of_line(line)
        note = None
        repeated = by_number.get(number) if number is not None else None
        if repeated is not None and repeated.status == TaskStatus.DONE and not repeated.flag_reason:
            note = f"task {number} was repeated and finished without a flag"
        # The flag names its task beside the reason: "task 2: " again would read "task 2: task 2:".
        reason = line.split(":", 1)[1].strip() if number is not None else line
        found.append((f"session:{session.id}:{_digest(line)}", "session", number, reason, note))
    if summary is not None and summary.flagged:
        pages = [p for p, f in summary.page_flags.items() if f.straightlined or f.too_fast]
        found.append(
            (
                f"questionnaire:{session.id}",
                "questionnaire",
                None,
                "questionnaire answered too fast or all the same on "
                + ", ".join(_instrument_name(page) for page in pages),
                None,
            )
        )
    return found


def _submitted_summaries(
    db: Session, session_ids: list[int | None]
) -> dict[int, questionnaires.ResponseSummary]:
    """Session id -> the summary of its submitted questionnaire (one query for the rows)."""
    statement = select(QuestionnaireResponse).where(
        col(QuestionnaireResponse.session_id).in_(session_ids),
        QuestionnaireResponse.status == ResponseStatus.SUBMITTED,
    )
    return {
        response.session_id: questionnaires.summarize(db=db, response=response)
        for response in db.exec(statement)
    }


def _flags_of(
    db: Session,
    pairs: Iterable[tuple[StudySession, Participant]],
    *,
    tasks_by_session: dict[int, list[Task]] | None = None,
    summaries: dict[int, questionnaires.ResponseSummary] | None = None,
) -> list[Flag]:
    """The flags of the sessions in ``pairs``; their tasks (by session id) and submitted
    questionnaires' summaries are read here unless the caller already has them."""
    pairs = list(pairs)
    session_ids = [s.id for s, _p in pairs]
    if tasks_by_session is None:
        tasks_by_session = {}
        for task in db.exec(
            select(Task).where(col(Task.session_id).in_(session_ids)).order_by(col(Task.number))
        ):
            tasks_by_session.setdefault(task.session_id, []).append(task)
    if summaries is None:
        summaries = _submitted_summaries(db, session_ids)
    participant_ids = list({p.id for _s, p in pairs})
    reviews = {
        r.flag_key: r
        for r in db.exec(
            select(FlagReview).where(col(FlagReview.participant_id).in_(participant_ids))
        )
    }
    flags: list[Flag] = []
    for session, participant in pairs:
        raw = _raw_flags(
            session, tasks_by_session.get(session.id or 0, []), summaries.get(session.id or 0)
        )
        for key, kind, number, reason, system_note in raw:
            review = reviews.get(key)
            state, note, by, at = FlagState.OPEN, None, None, None
            if review is not None:
                state, note = review.state, review.note
                by, at = review.reviewed_by, review.reviewed_at
            elif system_note is not None:
                state, note, by = FlagState.RESOLVED, system_note, SYSTEM
            elif participant.status == ParticipantStatus.EXCLUDED:
                state, note = FlagState.EXCLUDED, participant.exclusion_reason
                by, at = None, participant.excluded_at
            flags.append(
                Flag(
                    key=key,
                    kind=kind,
                    participant_id=participant.id or 0,
                    participant_code=participant.code,
                    session_id=session.id or 0,
                    position=session.position,
                    task_number=number,
                    reason=reason,
                    state=state,
                    note=note,
                    reviewed_by=by,
                    reviewed_at=at,
                )
            )
    return flags


def flags_of_study(*, db: Session, study_id: int) -> list[Flag]:
    """Every flag of the study, in the order of enrolment and session."""
    statement = (
        select(StudySession, Participant)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .where(Participant.study_id == study_id)
        .order_by(
            col(Participant.enrolment_index), col(StudySession.position), col(StudySession.attempt)
        )
    )
    return _flags_of(db, db.exec(statement))


def flags_of_session(*, db: Session, session_id: int) -> list[Flag]:
    session = db.get(StudySession, session_id)
    if session is None:
        return []
    participant = db.get(Participant, session.participant_id)
    assert participant is not None
    return _flags_of(db, [(session, participant)])


def flags_of_read_session(
    *,
    db: Session,
    session: StudySession,
    participant: Participant,
    tasks: list[Task],
    submitted: questionnaires.ResponseSummary | None,
) -> list[Flag]:
    """`flags_of_session` from rows the caller has read already (the session page's state):
    its tasks, and the summary of its questionnaire if that was submitted."""
    assert session.id is not None
    return _flags_of(
        db,
        [(session, participant)],
        tasks_by_session={session.id: tasks},
        summaries={} if submitted is None else {session.id: submitted},
    )


def _find(db: Session, key: str) -> Flag:
    parts = key.split(":")
    session_id: int | None = None
    try:
        if parts[0] == "task" and len(parts) == 2:
            task = db.get(Task, int(parts[1]))
            session_id = task.session_id if task else None
        elif parts[0] in ("session", "questionnaire") and len(parts) >= 2:
            session_id = int(parts[1])
    except ValueError:
        session_id = None
    for flag in flags_of_session(db=db, session_id=session_id) if session_id else []:
        if flag.key == key:
            return flag
    raise FlagError(f"no flag {key!r} (it may have been cleared by a repeated task)")


def _session_of(db: Session, flag: Flag) -> StudySession:
    session = db.get(StudySession, flag.session_id)
    if session is None:
        raise FlagError(f"no flag {flag.key!r}: its session is gone")
    return session


def resolve(*, db: Session, key: str, note: str, actor: str) -> Flag:
    """Mark a flag looked at and kept in the data, with a note saying why."""
    note = note.strip()
    if not note:
        raise FlagNoteError("resolving a flag needs a note (what was checked, why it can stay)")
    flag = _find(db, key)
    participant = db.get(Participant, flag.participant_id)
    assert participant is not None
    review = db.exec(select(FlagReview).where(FlagReview.flag_key == key)).first()
    if review is None:
        review = FlagReview(
            study_id=participant.study_id,
            participant_id=flag.participant_id,
            flag_key=key,
            kind=flag.kind,
            reviewed_by=actor,
        )
    review.state = FlagState.RESOLVED
    review.note = note[:1000]
    review.reviewed_by = actor
    review.reviewed_at = utcnow()
    db.add(review)
    audit.log(
        db,
        actor=actor,
        action="flag.resolve",
        about=_session_of(db, flag),
        details={
            "participant": flag.participant_code,
            "position": flag.position,
            "task": flag.task_number,
            "kind": flag.kind,
            "flag": flag.reason[:300],
            "note": note[:500],
        },
    )
    db.flush()
    return _find(db, key)


def reopen(*, db: Session, key: str, actor: str) -> Flag:
    """Undo a resolution: the flag is open again."""
    flag = _find(db, key)
    review = db.exec(select(FlagReview).where(FlagReview.flag_key == key)).first()
    if review is not None:
        db.delete(review)
    audit.log(
        db,
        actor=actor,
        action="flag.reopen",
        about=_session_of(db, flag),
        details={
            "participant": flag.participant_code,
            "position": flag.position,
            "kind": flag.kind,
            "flag": flag.reason[:300],
        },
    )
    db.flush()
    return _find(db, key)


class FlagNoteError(ValueError):
    """A resolution without a note (422)."""
