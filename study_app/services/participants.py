"""Participants: enrol (with consent and their counterbalanced order), exclude, withdraw, delete.

An excluded or withdrawn participant's order slot is free again: the next participant enrolled
runs the order that was lost, in the between group that lost it (``design.orders.next_slot``).
A withdrawal keeps or deletes the data collected so far, as the participant chooses; a deletion
removes the participant and all their data (e.g. enrolled by mistake, or an erasure request).
Both are audited with the code only.
"""

from __future__ import annotations

import re

from sqlmodel import Session, col, delete, select

from study_app.design.orders import next_slot, order_balance
from study_app.design.protocol import Protocol
from study_app.models import (
    CrossingMetrics,
    FlagReview,
    InterviewNote,
    ItemAnswer,
    Participant,
    QuestionnaireResponse,
    RobotCommand,
    Study,
    StudySession,
    Task,
    TelemetrySample,
    utcnow,
)
from study_app.services import audit, codes
from study_app.services.studies import design_of, protocol_of
from study_app.statuses import ParticipantStatus, SessionStatus, WithdrawalData

# Statuses whose order slot is free again for the next participant enrolled.
SLOT_FREED = (ParticipantStatus.EXCLUDED, ParticipantStatus.WITHDRAWN)


class ParticipantError(ValueError):
    """A participant operation that cannot be done; the message says why."""


class DuplicateCodeError(ParticipantError):
    """The participant code is already used in the study."""


class ParticipantNotFoundError(ParticipantError):
    """No participant with that id."""


class ParticipantStateError(ParticipantError):
    """The participant's status does not allow it (already excluded, withdrawn ...)."""


def list_participants(*, db: Session, study_id: int) -> list[Participant]:
    statement = (
        select(Participant)
        .where(Participant.study_id == study_id)
        .order_by(col(Participant.enrolment_index))
    )
    return list(db.exec(statement))


def get_participant(*, db: Session, participant_id: int) -> Participant:
    participant = db.get(Participant, participant_id)
    if participant is None:
        raise ParticipantNotFoundError(f"no participant with id {participant_id}")
    return participant


def enrol(
    *,
    db: Session,
    study: Study,
    code: str,
    age: int | None = None,
    gender: str | None = None,
    consent_version: str | None = None,
    actor: str = "system",
) -> Participant:
    """Enrol a participant, give them the next free order, create their sessions and tasks.

    ``consent_version`` is the version of the consent text the participant signed (recorded
    with the time); the dashboard's form asks for it, scripts may leave it out.
    """
    try:
        code = codes.normalise_code(code)  # NFKC, no invisible/control/bidi characters
    except codes.CodeError as error:
        raise ParticipantError(str(error)) from error
    if age is not None and not 0 <= age <= 130:
        raise ParticipantError(f"age must be between 0 and 130, got {age}")
    consent = (consent_version or "").strip() or None
    if consent is not None and len(consent) > 40:
        raise ParticipantError("the consent text version is at most 40 characters")
    assert study.id is not None
    existing = list_participants(db=db, study_id=study.id)
    if (twin := codes.lookalike_of(code, (p.code for p in existing))) is not None:
        same = "is already used" if twin == code else f"looks like '{twin}', already used"
        raise DuplicateCodeError(f"participant code '{code}' {same} in this study")
    design = design_of(study)
    protocol = protocol_of(study)
    slot = next_slot(p.order_slot for p in existing if p.status not in SLOT_FREED)
    # A freed slot comes back with its group and its order: a replacement stays in the group
    # of the participant they replace.
    assignment = design.assign(slot, study.allocation_seed)
    order_index, conditions = assignment.order_index, assignment.conditions
    participant = Participant(
        study_id=study.id,
        code=code,
        age=age,
        gender=gender or None,
        enrolment_index=max((p.enrolment_index for p in existing), default=-1) + 1,
        order_slot=slot,
        order_index=order_index,
        condition_order=[c.label for c in conditions],
        group_levels=assignment.group.as_dict(),
        consent_version=consent,
        consented_at=utcnow() if consent else None,
    )
    db.add(participant)
    db.flush()
    for position, condition in enumerate(conditions, start=1):
        session = StudySession(
            participant_id=participant.id,  # type: ignore[arg-type]
            position=position,
            condition_label=condition.label,
            condition_levels=design.session_levels(condition, assignment.group),
        )
        _add_session_with_tasks(db, session, protocol)
    audit.log(
        db,
        actor=actor,
        action="participant.enrol",
        about=participant,
        details={
            "code": code,
            "order_number": order_index + 1,
            "order_slot": slot,
            "order": participant.condition_order,  # hidden in blind mode (_blind)
            "group": assignment.group.label,  # hidden in blind mode (_blind)
            "consent_version": consent,
        },
    )
    db.flush()
    return participant


def exclude(*, db: Session, participant_id: int, reason: str, actor: str = "system") -> Participant:
    """Exclude a participant; their order slot goes to the next participant enrolled."""
    reason = reason.strip()
    if not reason:
        raise ParticipantError("an exclusion needs a reason (it is reported with the results)")
    participant = get_participant(db=db, participant_id=participant_id)
    if participant.status in SLOT_FREED:
        raise ParticipantStateError(
            f"participant {participant.code} is already {participant.status.value}"
        )
    participant.status = ParticipantStatus.EXCLUDED
    participant.exclusion_reason = reason
    participant.excluded_at = utcnow()
    db.add(participant)
    audit.log(
        db,
        actor=actor,
        action="participant.exclude",
        about=participant,
        details={"code": participant.code, "reason": reason},
    )
    db.flush()
    return participant


def _add_session_with_tasks(db: Session, session: StudySession, protocol: Protocol) -> None:
    """Store ``session`` with the protocol's tasks (pending)."""
    db.add(session)
    db.flush()
    for task in protocol.session.tasks:
        db.add(Task(session_id=session.id, number=task.number, aisle=task.aisle))  # type: ignore[arg-type]


def sessions_of(*, db: Session, participant_id: int) -> list[StudySession]:
    """Every session of a participant, every attempt, in order (position, then attempt)."""
    statement = (
        select(StudySession)
        .where(StudySession.participant_id == participant_id)
        .order_by(col(StudySession.position), col(StudySession.attempt))
    )
    return list(db.exec(statement))


def latest_attempts(sessions: list[StudySession]) -> list[StudySession]:
    """One session per position: its latest attempt (a rerun replaces an aborted attempt)."""
    latest: dict[int, StudySession] = {}
    for session in sessions:
        if session.position not in latest or session.attempt > latest[session.position].attempt:
            latest[session.position] = session
    return [latest[p] for p in sorted(latest)]


def current_sessions_of(*, db: Session, participant_id: int) -> list[StudySession]:
    """A participant's sessions as their order has them: the latest attempt of each position."""
    return latest_attempts(sessions_of(db=db, participant_id=participant_id))


def rerun_session(*, db: Session, session: StudySession, reason: str, actor: str) -> StudySession:
    """A new attempt of an aborted session: same position and condition, fresh tasks (no state
    check: the state machine's ``rerun_session`` step decides; ``runner.rerun_session``)."""
    participant = get_participant(db=db, participant_id=session.participant_id)
    protocol = protocol_of(db.get(Study, participant.study_id))  # type: ignore[arg-type]
    again = StudySession(
        participant_id=session.participant_id,
        position=session.position,
        attempt=session.attempt + 1,
        rerun_of_id=session.id,
        condition_label=session.condition_label,
        condition_levels=dict(session.condition_levels),
    )
    _add_session_with_tasks(db, again, protocol)
    audit.log(
        db,
        actor=actor,
        action="session.rerun",
        about=again,
        details={
            "participant": participant.code,
            "position": session.position,
            "attempt": again.attempt,
            "rerun_of": session.id,
            "condition": session.condition_label,  # hidden in blind mode (_blind)
            "reason": reason.strip()[:500],
        },
    )
    db.flush()
    return again


def balance(*, db: Session, study: Study) -> dict[int, int]:
    """Completed participants per counterbalancing order (what the analysed set will hold)."""
    assert study.id is not None
    completed = [
        p.order_index
        for p in list_participants(db=db, study_id=study.id)
        if p.status == "completed"
    ]
    return order_balance(completed, len(design_of(study).orders))


def deleted_codes(*, db: Session, study_id: int) -> list[str]:
    """Codes of participants deleted with their data (the audit log keeps that they existed)."""
    from study_app.models import AuditEvent

    events = db.exec(
        select(AuditEvent).where(
            AuditEvent.study_id == study_id, AuditEvent.action == "participant.delete"
        )
    )
    return [str(e.details.get("code")) for e in events if e.details.get("code")]


def suggest_code(codes: list[str], *, also_used: list[str] | tuple[str, ...] = ()) -> str:
    """The next free participant code after the last one enrolled: P07 after P06, else P01.

    ``also_used``: codes never to suggest again although nobody holds them now (a deleted
    participant's: their consent form and any paper notes still carry it)."""
    used = set(codes) | set(also_used)
    if codes:
        match = re.fullmatch(r"(.*?)(\d+)", codes[-1])
        if match:
            prefix, digits = match.groups()
            number = int(digits) + 1
            while f"{prefix}{number:0{len(digits)}d}" in used:
                number += 1
            return f"{prefix}{number:0{len(digits)}d}"
    number = 1
    while f"P{number:02d}" in used:
        number += 1
    return f"P{number:02d}"


def _delete_collected_data(db: Session, participant: Participant) -> dict[str, int]:
    """Remove every answer, note, telemetry sample and metric of a participant; the counts."""
    session_ids = [s.id for s in sessions_of(db=db, participant_id=participant.id or 0)]
    task_ids = list(db.exec(select(Task.id).where(col(Task.session_id).in_(session_ids))))
    response_ids = list(
        db.exec(
            select(QuestionnaireResponse.id).where(
                col(QuestionnaireResponse.session_id).in_(session_ids)
            )
        )
    )
    counts: dict[str, int] = {}

    def drop(name: str, statement: object) -> None:
        result = db.exec(statement)  # type: ignore[call-overload]
        counts[name] = int(result.rowcount or 0)

    drop("answers", delete(ItemAnswer).where(col(ItemAnswer.response_id).in_(response_ids)))
    drop(
        "questionnaires",
        delete(QuestionnaireResponse).where(col(QuestionnaireResponse.id).in_(response_ids)),
    )
    drop(
        "notes",
        delete(InterviewNote).where(col(InterviewNote.participant_id) == participant.id),
    )
    drop(
        "telemetry_samples",
        delete(TelemetrySample).where(col(TelemetrySample.task_id).in_(task_ids)),
    )
    drop("crossings", delete(CrossingMetrics).where(col(CrossingMetrics.task_id).in_(task_ids)))
    drop("flag_reviews", delete(FlagReview).where(col(FlagReview.participant_id) == participant.id))
    participant.age = None
    participant.gender = None
    return counts


def withdraw(
    *, db: Session, participant_id: int, keep_data: bool, reason: str = "", actor: str = "system"
) -> Participant:
    """The participant withdraws: their order slot goes to the next enrolled; the data
    collected so far is kept or deleted as they choose. Live sessions must be aborted first
    (``sessions.runner.stop_live_sessions``)."""
    participant = get_participant(db=db, participant_id=participant_id)
    if participant.status in SLOT_FREED:
        raise ParticipantStateError(
            f"participant {participant.code} is already {participant.status.value}"
        )
    sessions = sessions_of(db=db, participant_id=participant_id)
    live = [s for s in sessions if s.status in ("running", "questionnaire", "interview")]
    if live:
        raise ParticipantStateError(
            f"session {live[0].position} of {participant.code} is {live[0].status}; abort it first"
        )
    now = utcnow()
    for session in sessions:
        if session.status == SessionStatus.PENDING:
            session.status = SessionStatus.ABORTED
            session.ended_at = now
            session.flag_reason = "participant withdrew"
            db.add(session)
    counts = {} if keep_data else _delete_collected_data(db, participant)
    participant.status = ParticipantStatus.WITHDRAWN
    participant.withdrawn_at = now
    participant.withdrawal_data = WithdrawalData.KEPT if keep_data else WithdrawalData.DELETED
    db.add(participant)
    audit.log(
        db,
        actor=actor,
        action="participant.withdraw",
        about=participant,
        details={
            "code": participant.code,
            "data": participant.withdrawal_data.value,
            "reason": reason.strip()[:500],
            "deleted": counts,
        },
    )
    db.flush()
    return participant


def delete_participant(*, db: Session, participant_id: int, actor: str = "system") -> str:
    """Remove a participant with everything recorded about them; their code (for the message).

    The audit log keeps that the code was deleted, by whom and when - not the data.
    """
    participant = get_participant(db=db, participant_id=participant_id)
    sessions = sessions_of(db=db, participant_id=participant_id)
    live = [s for s in sessions if s.status in ("running", "questionnaire", "interview")]
    if live:
        raise ParticipantStateError(
            f"session {live[0].position} of {participant.code} is {live[0].status}; abort it first"
        )
    code = participant.code
    counts = _delete_collected_data(db, participant)
    session_ids = [s.id for s in sessions]
    task_ids = list(db.exec(select(Task.id).where(col(Task.session_id).in_(session_ids))))
    db.exec(
        delete(RobotCommand).where(
            col(RobotCommand.session_id).in_(session_ids) | col(RobotCommand.task_id).in_(task_ids)
        )
    )
    db.exec(delete(Task).where(col(Task.id).in_(task_ids)))
    db.exec(delete(StudySession).where(col(StudySession.id).in_(session_ids)))
    db.delete(participant)
    audit.log(
        db,
        actor=actor,
        action="participant.delete",
        about=participant,
        details={"code": code, "deleted": {**counts, "sessions": len(sessions)}},
    )
    db.flush()
    return code
