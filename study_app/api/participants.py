"""Participants, the study overview and the audit log, as JSON.

* ``GET  /api/overview``                      counts, order balance, flags, recent audit events
* ``GET  /api/participants``                  every participant
* ``POST /api/participants``                  ``{"code", "age"?, "gender"?}`` -> 201, with the order
* ``GET  /api/participants/{id}``             one participant with their sessions' states
* ``POST /api/participants/{id}/exclude``     ``{"reason"}`` (a running session is aborted)
* ``POST /api/participants/{id}/complete``    ``{"final_interview"?}`` after the last session
* ``GET  /api/audit?limit=``                  the audit log, newest first

In blind mode condition labels and orders are left out (``null``).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from fastapi import APIRouter, HTTPException, Query, Request
from pydantic import BaseModel, ConfigDict, Field
from sqlmodel import Session, col, select

from study_app.api import _blind
from study_app.api.auth import ApiExperimenter, ApiUser, is_blind
from study_app.api.deps import DbDep, StudyDep
from study_app.api.sessions import RobotDep, SessionStateOut, base_url_of, session_state
from study_app.models import AuditEvent, Participant, Study, StudySession, Task
from study_app.services import audit, participants
from study_app.services.sessions import facts as session_facts
from study_app.services.sessions import runner
from study_app.services.studies import design_of

router = APIRouter(prefix="/api", tags=["participants"])


# ----------------------------------------------------------------------------- models


class ParticipantIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: str = Field(min_length=1, max_length=40)
    age: int | None = Field(None, ge=0, le=130)
    gender: str | None = Field(None, max_length=40)


class ReasonIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: str = Field(min_length=1, max_length=500)


class CompleteIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    final_interview: str | None = Field(None, max_length=20_000)


class SessionSummaryOut(BaseModel):
    id: int
    position: int
    title: str
    condition: str | None
    status: str
    flag_reason: str | None


class ParticipantOut(BaseModel):
    id: int
    code: str
    age: int | None
    gender: str | None
    status: str
    enrolment_index: int
    order_slot: int
    order_index: int = Field(description="row of the counterbalancing scheme (0-based)")
    condition_order: list[str] | None = Field(description="null in blind mode")
    exclusion_reason: str | None
    created_at: datetime
    completed_at: datetime | None
    excluded_at: datetime | None
    sessions: list[SessionSummaryOut]
    next_session_id: int | None
    final_interview: str | None


class ParticipantDetailOut(ParticipantOut):
    session_states: list[SessionStateOut]


class AuditOut(BaseModel):
    id: int
    at: datetime
    actor: str
    action: str
    target_type: str
    target_id: int | None
    details: dict[str, Any]


class FlagOut(BaseModel):
    kind: str  # "task" | "session" | "questionnaire"
    participant_id: int
    participant_code: str
    session_id: int
    position: int
    task_number: int | None
    reason: str


class BalanceRowOut(BaseModel):
    order_index: int
    order: list[str] | None = Field(description="null in blind mode")
    assigned: int
    in_progress: int
    completed: int
    excluded: int


class OverviewOut(BaseModel):
    study: str
    title: str
    target_n: int | None
    counts: dict[str, int]
    balance: list[BalanceRowOut]
    flags: list[FlagOut]
    audit: list[AuditOut]
    robot: dict[str, Any]
    running_session_id: int | None


# ----------------------------------------------------------------------------- builders


def participant_out(db: Session, participant: Participant, *, blind: bool) -> ParticipantOut:
    from study_app.services import questionnaire as questionnaires

    assert participant.id is not None
    sessions = participants.sessions_of(db=db, participant_id=participant.id)
    n = len(sessions)
    next_session = next((s for s in sessions if s.status not in ("completed", "aborted")), None)
    final = [
        note
        for note in questionnaires.notes_of(db=db, participant_id=participant.id)
        if note.kind == "final"
    ]
    return ParticipantOut(
        id=participant.id,
        code=participant.code,
        age=participant.age,
        gender=participant.gender,
        status=participant.status,
        enrolment_index=participant.enrolment_index,
        order_slot=participant.order_slot,
        order_index=participant.order_index,
        condition_order=None if blind else list(participant.condition_order),
        exclusion_reason=participant.exclusion_reason,
        created_at=participant.created_at,
        completed_at=participant.completed_at,
        excluded_at=participant.excluded_at,
        sessions=[
            SessionSummaryOut(
                id=s.id or 0,
                position=s.position,
                title=f"Session {s.position} of {n}",
                condition=None if blind else s.condition_label,
                status=s.status,
                flag_reason=_blind.reason(s.flag_reason, blind=blind),
            )
            for s in sessions
        ],
        next_session_id=next_session.id if next_session else None,
        final_interview=final[0].text if final else None,
    )


def audit_out(event: AuditEvent, *, blind: bool) -> AuditOut:
    return AuditOut(
        id=event.id or 0,
        at=event.at,
        actor=event.actor,
        action=event.action,
        target_type=event.target_type,
        target_id=event.target_id,
        details=_blind.audit_details(event.details, blind=blind),
    )


def flags_of(db: Session, study: Study, *, blind: bool) -> list[FlagOut]:
    """Flagged tasks and sessions (of participants not excluded) for the experimenter to see."""
    from study_app.services import questionnaire as questionnaires

    statement = (
        select(StudySession, Participant)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .where(Participant.study_id == study.id)
        .order_by(col(Participant.enrolment_index), col(StudySession.position))
    )
    flags: list[FlagOut] = []
    for session, participant in db.exec(statement):
        if participant.status == "excluded":
            continue
        tasks = db.exec(
            select(Task).where(Task.session_id == session.id).order_by(col(Task.number))
        ).all()
        flagged_tasks = [t for t in tasks if t.flag_reason]
        for task in flagged_tasks:
            flags.append(
                FlagOut(
                    kind="task",
                    participant_id=participant.id or 0,
                    participant_code=participant.code,
                    session_id=session.id or 0,
                    position=session.position,
                    task_number=task.number,
                    reason=_blind.reason(task.flag_reason, blind=blind) or "",
                )
            )
        if session.flag_reason and not flagged_tasks:
            flags.append(
                FlagOut(
                    kind="session",
                    participant_id=participant.id or 0,
                    participant_code=participant.code,
                    session_id=session.id or 0,
                    position=session.position,
                    task_number=None,
                    reason=_blind.reason(session.flag_reason, blind=blind) or "",
                )
            )
        response = questionnaires.response_for_session(db=db, session_id=session.id or 0)
        if response is not None and response.status == "submitted":
            summary = questionnaires.summarize(db=db, response=response)
            if summary.flagged:
                pages = [
                    page for page, f in summary.page_flags.items() if f.straightlined or f.too_fast
                ]
                flags.append(
                    FlagOut(
                        kind="questionnaire",
                        participant_id=participant.id or 0,
                        participant_code=participant.code,
                        session_id=session.id or 0,
                        position=session.position,
                        task_number=None,
                        reason="questionnaire answered too fast or all the same on "
                        + ", ".join(pages),
                    )
                )
    return flags


def balance_rows(db: Session, study: Study, *, blind: bool) -> list[BalanceRowOut]:
    design = design_of(study)
    assert study.id is not None
    everyone = participants.list_participants(db=db, study_id=study.id)
    rows = []
    for index, order in enumerate(design.orders):
        members = [p for p in everyone if p.order_index == index]
        rows.append(
            BalanceRowOut(
                order_index=index,
                order=None if blind else [design.conditions[i].label for i in order],
                assigned=sum(1 for p in members if p.status != "excluded"),
                in_progress=sum(1 for p in members if p.status == "active"),
                completed=sum(1 for p in members if p.status == "completed"),
                excluded=sum(1 for p in members if p.status == "excluded"),
            )
        )
    return rows


def overview(
    db: Session, study: Study, *, link: Any, blind: bool, audit_limit: int = 30
) -> OverviewOut:
    from study_app.services.studies import protocol_of

    assert study.id is not None
    everyone = participants.list_participants(db=db, study_id=study.id)
    counts = {
        "enrolled": len(everyone),
        "waiting": sum(1 for p in everyone if p.status == "enrolled"),
        "in_progress": sum(1 for p in everyone if p.status == "active"),
        "completed": sum(1 for p in everyone if p.status == "completed"),
        "excluded": sum(1 for p in everyone if p.status == "excluded"),
    }
    running = session_facts.running_session(db=db, study_id=study.id)
    return OverviewOut(
        study=study.name,
        title=study.title,
        target_n=getattr(protocol_of(study).study, "target_n", None),
        counts=counts,
        balance=balance_rows(db, study, blind=blind),
        flags=flags_of(db, study, blind=blind),
        audit=[
            audit_out(e, blind=blind)
            for e in audit.recent(db=db, study_id=study.id, limit=audit_limit)
        ],
        robot=link.status() if link is not None else {"state": "disconnected"},
        running_session_id=running.id if running else None,
    )


def _load(db: Session, study: Study, participant_id: int) -> Participant:
    participant = db.get(Participant, participant_id)
    if participant is None or participant.study_id != study.id:
        raise HTTPException(status_code=404, detail=f"no participant with id {participant_id}")
    return participant


# ----------------------------------------------------------------------------- routes


@router.get("/overview", response_model=OverviewOut)
def get_overview(
    request: Request, db: DbDep, study: StudyDep, link: RobotDep, _user: ApiUser
) -> OverviewOut:
    """Counts, the counterbalancing balance, flags to look at and the latest audit events."""
    return overview(db, study, link=link, blind=is_blind(request))


@router.get("/participants", response_model=list[ParticipantOut])
def list_participants(
    request: Request, db: DbDep, study: StudyDep, _user: ApiUser
) -> list[ParticipantOut]:
    """Every participant, in the order of enrolment."""
    assert study.id is not None
    blind = is_blind(request)
    return [
        participant_out(db, p, blind=blind)
        for p in participants.list_participants(db=db, study_id=study.id)
    ]


@router.post("/participants", response_model=ParticipantOut, status_code=201)
def enrol(
    body: ParticipantIn, request: Request, db: DbDep, study: StudyDep, user: ApiExperimenter
) -> ParticipantOut:
    """Enrol a participant; they get the next free counterbalancing order."""
    participant = participants.enrol(
        db=db,
        study=study,
        code=body.code,
        age=body.age,
        gender=body.gender,
        actor=user.username,
    )
    db.commit()
    return participant_out(db, participant, blind=is_blind(request))


@router.get("/participants/{participant_id}", response_model=ParticipantDetailOut)
def get_participant(
    participant_id: int,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    _user: ApiUser,
) -> ParticipantDetailOut:
    """A participant with the full state of each session."""
    participant = _load(db, study, participant_id)
    blind = is_blind(request)
    base = participant_out(db, participant, blind=blind)
    states = [
        session_state(db=db, session=s, link=link, blind=blind, base_url=base_url_of(request))
        for s in participants.sessions_of(db=db, participant_id=participant_id)
    ]
    return ParticipantDetailOut(**base.model_dump(), session_states=states)


@router.post("/participants/{participant_id}/exclude", response_model=ParticipantOut)
def exclude(
    participant_id: int,
    body: ReasonIn,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: ApiExperimenter,
) -> ParticipantOut:
    """Exclude a participant with a reason; the next enrolled takes over their order."""
    _load(db, study, participant_id)
    participant = runner.committed(
        db=db,
        link=link,
        session_id=None,
        work=lambda: runner.exclude_participant(
            db=db, link=link, participant_id=participant_id, reason=body.reason, actor=user.username
        ),
    )
    db.refresh(participant)
    return participant_out(db, participant, blind=is_blind(request))


@router.post("/participants/{participant_id}/complete", response_model=ParticipantOut)
def complete(
    participant_id: int,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: ApiExperimenter,
    body: CompleteIn | None = None,
) -> ParticipantOut:
    """After the last session: the final interview, and the participant is completed."""
    _load(db, study, participant_id)
    text = (body or CompleteIn()).final_interview

    participant = runner.committed(
        db=db,
        link=link,
        session_id=None,
        work=lambda: runner.complete_participant(
            db=db, participant_id=participant_id, actor=user.username, final_interview=text
        ),
    )
    db.refresh(participant)
    return participant_out(db, participant, blind=is_blind(request))


@router.get("/audit", response_model=list[AuditOut])
def get_audit(
    request: Request,
    db: DbDep,
    study: StudyDep,
    _user: ApiUser,
    limit: int = Query(200, ge=1, le=5000),
) -> list[AuditOut]:
    """The audit log of the study, newest first."""
    assert study.id is not None
    blind = is_blind(request)
    return [audit_out(e, blind=blind) for e in audit.recent(db=db, study_id=study.id, limit=limit)]
