"""Participants: enrol (with their counterbalanced order), complete, exclude."""

from __future__ import annotations

from sqlmodel import Session, col, select

from study_app.conditions import next_slot, order_balance
from study_app.models import Participant, Study, StudySession, Task, utcnow
from study_app.services import audit, codes
from study_app.services.studies import design_of, protocol_of
from study_app.statuses import ParticipantStatus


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
    actor: str = "system",
) -> Participant:
    """Enrol a participant, give them the next free order, create their sessions and tasks."""
    try:
        code = codes.normalise_code(code)  # NFKC, no invisible/control/bidi characters
    except codes.CodeError as error:
        raise ParticipantError(str(error)) from error
    if age is not None and not 0 <= age <= 130:
        raise ParticipantError(f"age must be between 0 and 130, got {age}")
    assert study.id is not None
    existing = list_participants(db=db, study_id=study.id)
    if (twin := codes.lookalike_of(code, (p.code for p in existing))) is not None:
        same = "is already used" if twin == code else f"looks like '{twin}', already used"
        raise DuplicateCodeError(f"participant code '{code}' {same} in this study")
    design = design_of(study)
    protocol = protocol_of(study)
    slot = next_slot(p.order_slot for p in existing if p.status != "excluded")
    order_index, conditions = design.order_for_slot(slot)
    participant = Participant(
        study_id=study.id,
        code=code,
        age=age,
        gender=gender or None,
        enrolment_index=len(existing),
        order_slot=slot,
        order_index=order_index,
        condition_order=[c.label for c in conditions],
    )
    db.add(participant)
    db.flush()
    for position, condition in enumerate(conditions, start=1):
        session = StudySession(
            participant_id=participant.id,  # type: ignore[arg-type]
            position=position,
            condition_label=condition.label,
            condition_levels=condition.as_dict(),
        )
        db.add(session)
        db.flush()
        for task in protocol.session.tasks:
            db.add(Task(session_id=session.id, number=task.number, aisle=task.aisle))  # type: ignore[arg-type]
    audit.record(
        db=db,
        actor=actor,
        action="participant.enrol",
        target_type="participant",
        target_id=participant.id,
        study_id=study.id,
        details={"code": code, "order_slot": slot, "order": participant.condition_order},
    )
    db.flush()
    return participant


def exclude(*, db: Session, participant_id: int, reason: str, actor: str = "system") -> Participant:
    """Exclude a participant; their order slot goes to the next participant enrolled."""
    reason = reason.strip()
    if not reason:
        raise ParticipantError("an exclusion needs a reason (it is reported with the results)")
    participant = get_participant(db=db, participant_id=participant_id)
    if participant.status == "excluded":
        raise ParticipantStateError(f"participant {participant.code} is already excluded")
    participant.status = ParticipantStatus.EXCLUDED
    participant.exclusion_reason = reason
    participant.excluded_at = utcnow()
    db.add(participant)
    audit.record(
        db=db,
        actor=actor,
        action="participant.exclude",
        target_type="participant",
        target_id=participant.id,
        study_id=participant.study_id,
        details={"code": participant.code, "reason": reason},
    )
    db.flush()
    return participant


def sessions_of(*, db: Session, participant_id: int) -> list[StudySession]:
    statement = (
        select(StudySession)
        .where(StudySession.participant_id == participant_id)
        .order_by(col(StudySession.position))
    )
    return list(db.exec(statement))


def balance(*, db: Session, study: Study) -> dict[int, int]:
    """Completed participants per counterbalancing order (what the analysed set will hold)."""
    assert study.id is not None
    completed = [
        p.order_index
        for p in list_participants(db=db, study_id=study.id)
        if p.status == "completed"
    ]
    return order_balance(completed, len(design_of(study).orders))
