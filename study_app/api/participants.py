"""Participants, the study overview and the audit log, as JSON.

* ``GET  /api/overview``                      counts, order balance, flags, recent audit events
* ``GET  /api/participants``                  every participant
* ``POST /api/participants``                  ``{"code", "age"?, "gender"?}`` -> 201, with the order
* ``GET  /api/participants/{id}``             one participant with their sessions' states
* ``POST /api/participants/{id}/exclude``     ``{"reason"}`` (a running session is aborted)
* ``POST /api/participants/{id}/complete``    ``{"final_interview"?}`` after the last session
* ``GET  /api/audit?participant=&actor=&action=&limit=&offset=``  the audit log, newest first
* ``GET  /api/audit.csv?participant=&actor=&action=``  the same as CSV, oldest first
* ``GET  /api/flags``, ``POST /api/flags/resolve``, ``POST /api/flags/reopen``  flags and states
* ``POST /api/participants/{id}/withdraw``  ``{"keep_data", "reason"?}``
* ``POST /api/participants/{id}/delete``    ``{"confirm_code"}``

In blind mode condition labels and orders are left out (``null``).
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import re
from collections.abc import Iterator
from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Query, Request, Response
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, ConfigDict, Field
from sqlmodel import Session, col, select

from study_app.api import _blind
from study_app.api.auth import ApiExperimenter, ApiUser, is_blind
from study_app.api.deps import DbDep, StudyDep
from study_app.api.roles import may_see_tokens
from study_app.api.sessions import (
    FlagOut,
    RobotDep,
    SessionStateOut,
    base_url_of,
    flag_out,
    session_state,
)
from study_app.models import AuditEvent, Participant, Study, StudySession, Task
from study_app.services import audit, flags, participants
from study_app.services.robot_link import RobotLink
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
    consent_version: str | None = Field(
        None, max_length=40, description="version of the consent text the participant signed"
    )


class WithdrawIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    keep_data: bool = Field(description="the participant's choice for the data collected so far")
    reason: str = Field("", max_length=500)


class DeleteIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    confirm_code: str = Field(min_length=1, max_length=40, description="the participant's code")


class ReasonIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: str = Field(min_length=1, max_length=500)


class FlagResolveIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    key: str = Field(min_length=1, max_length=120)
    note: str = Field(min_length=1, max_length=1000)


class FlagKeyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    key: str = Field(min_length=1, max_length=120)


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
    order_slot: int | None = Field(description="null in blind mode")
    order_index: int | None = Field(
        description="row of the counterbalancing scheme (0-based); null in blind mode: with the "
        "session's position it would name the condition"
    )
    condition_order: list[str] | None = Field(description="null in blind mode")
    group: dict[str, str] | None = Field(
        description="the participant's level of each between factor ({} when the design has "
        "none); null in blind mode"
    )
    exclusion_reason: str | None
    created_at: datetime
    completed_at: datetime | None
    excluded_at: datetime | None
    consent_version: str | None
    consented_at: datetime | None
    withdrawn_at: datetime | None
    withdrawal_data: str | None = Field(description="kept | deleted, after a withdrawal")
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
    target: str = Field("", description="what it was done to, in words: P01 session 2 task 1")
    summary: str = Field("", description="the details in words")
    details: dict[str, Any]


class BalanceRowOut(BaseModel):
    order_index: int
    order: list[str] | None = Field(description="null in blind mode")
    group: str = Field("", description="between group label ('' without between factors)")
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
    terms = _blind.terms_if(db, blind)
    return ParticipantOut(
        id=participant.id,
        code=participant.code,
        age=participant.age,
        gender=participant.gender,
        status=participant.status,
        enrolment_index=participant.enrolment_index,
        order_slot=None if blind else participant.order_slot,
        order_index=None if blind else participant.order_index,
        condition_order=None if blind else list(participant.condition_order),
        group=None if blind else dict(participant.group_levels),
        exclusion_reason=participant.exclusion_reason,
        created_at=participant.created_at,
        completed_at=participant.completed_at,
        excluded_at=participant.excluded_at,
        consent_version=participant.consent_version,
        consented_at=participant.consented_at,
        withdrawn_at=participant.withdrawn_at,
        withdrawal_data=participant.withdrawal_data,
        sessions=[
            SessionSummaryOut(
                id=s.id or 0,
                position=s.position,
                title=f"Session {s.position} of {n}",
                condition=None if blind else s.condition_label,
                status=s.status,
                flag_reason=_blind.reason(s.flag_reason, blind=blind, terms=terms),
            )
            for s in sessions
        ],
        next_session_id=next_session.id if next_session else None,
        final_interview=final[0].text if final else None,
    )


def audit_out(
    event: AuditEvent,
    *,
    blind: bool,
    targets: dict[tuple[str, int], str] | None = None,
    terms: re.Pattern[str] = _blind.NO_TERMS,
) -> AuditOut:
    details = _blind.audit_details(event.details, blind=blind, terms=terms)
    target = event.target_type.replace("_", " ")
    if event.target_id is not None:
        target = (targets or {}).get(
            (event.target_type, event.target_id), f"{target} {event.target_id}"
        )
    return AuditOut(
        id=event.id or 0,
        at=event.at,
        actor=event.actor,
        action=event.action,
        target_type=event.target_type,
        target_id=event.target_id,
        target=target,
        summary=describe_details(details),
        details=details,
    )


def describe_details(details: dict[str, Any]) -> str:
    """An event's details as words: ``order 1, reason: lost track`` (not ``order_slot=0``)."""
    parts = []
    for key, value in details.items():
        if key in ("robot_command_id", "response_id") or value is None or value == {}:
            continue
        if key == "order_slot":
            continue  # internal: the slot of the counterbalancing sequence
        if key == "order_number":
            parts.append(f"order {value}")
            continue
        words = key.replace("_", " ")
        if isinstance(value, bool):
            parts.append(words if value else f"no {words}")
        elif isinstance(value, list):
            label = "conditions" if key == "order" else words
            parts.append(f"{label}: {' → '.join(str(v) for v in value)}")
        elif isinstance(value, dict):
            inner = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in value.items())
            parts.append(f"{words}: {inner}")
        elif key in ("task", "position"):
            parts.append(f"{'session' if key == 'position' else 'task'} {value}")
        else:
            parts.append(f"{words}: {value}")
    return "; ".join(parts)


def audit_targets(db: Session, events: list[AuditEvent]) -> dict[tuple[str, int], str]:
    """Words for the rows the events are about: ``P01``, ``P01 session 2``, ``P01 session 2
    task 1`` (a few queries for a whole page)."""
    ids: dict[str, set[int]] = {}
    for event in events:
        if event.target_id is not None:
            ids.setdefault(event.target_type, set()).add(event.target_id)
    words: dict[tuple[str, int], str] = {}
    tasks = list(db.exec(select(Task).where(col(Task.id).in_(ids.get("task", set())))))
    session_ids = ids.get("study_session", set()) | {t.session_id for t in tasks}
    sessions = {
        s.id: s for s in db.exec(select(StudySession).where(col(StudySession.id).in_(session_ids)))
    }
    participant_ids = ids.get("participant", set()) | {s.participant_id for s in sessions.values()}
    codes = {
        p.id: p.code
        for p in db.exec(select(Participant).where(col(Participant.id).in_(participant_ids)))
    }
    for pid, code in codes.items():
        words[("participant", pid or 0)] = code
    for sid, session in sessions.items():
        code = codes.get(session.participant_id, "?")
        words[("study_session", sid or 0)] = f"{code} session {session.position}"
    for task in tasks:
        owner = sessions.get(task.session_id)
        if owner is not None:
            code = codes.get(owner.participant_id, "?")
            words[("task", task.id or 0)] = f"{code} session {owner.position} task {task.number}"
    return words


def audit_rows(db: Session, events: list[AuditEvent], *, blind: bool) -> list[AuditOut]:
    targets = audit_targets(db, events)
    terms = _blind.terms_if(db, blind)
    return [audit_out(e, blind=blind, targets=targets, terms=terms) for e in events]


def flags_of(db: Session, study: Study, *, blind: bool) -> list[FlagOut]:
    """Every flag of the study with its state (open, resolved, excluded)."""
    assert study.id is not None
    terms = _blind.terms_if(db, blind)
    return [
        flag_out(f, blind=blind, terms=terms)
        for f in flags.flags_of_study(db=db, study_id=study.id)
    ]


def balance_rows(db: Session, study: Study, *, blind: bool) -> list[BalanceRowOut]:
    if blind:
        # Per order even the counts tell: the one order "in progress" is the running
        # participant's, and with the session's position it names the condition.
        return []
    design = design_of(study)
    assert study.id is not None
    everyone = participants.list_participants(db=db, study_id=study.id)
    rows = []
    # With between factors, every group has every order: a row per group and order.
    for group, (index, order) in itertools.product(design.groups, enumerate(design.orders)):
        members = [
            p for p in everyone if p.order_index == index and p.group_levels == group.as_dict()
        ]
        rows.append(
            BalanceRowOut(
                order_index=index,
                order=None if blind else [design.conditions[i].label for i in order],
                group=group.label,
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
        audit=audit_rows(
            db, audit.recent(db=db, study_id=study.id, limit=audit_limit), blind=blind
        ),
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
        consent_version=body.consent_version,
        actor=user.username,
    )
    db.commit()
    return participant_out(db, participant, blind=is_blind(request))


def session_states(
    request: Request, db: Session, link: RobotLink, participant_id: int
) -> list[SessionStateOut]:
    """The state of each of a participant's sessions as this caller may see it (blinded, the
    questionnaire links only for those who may see tokens)."""
    return [
        session_state(
            db=db,
            session=s,
            link=link,
            blind=is_blind(request),
            base_url=base_url_of(request),
            show_link=may_see_tokens(request),
        )
        for s in participants.sessions_of(db=db, participant_id=participant_id)
    ]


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
    states = session_states(request, db, link, participant_id)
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


AUDIT_CSV_COLUMNS = (
    "at",
    "actor",
    "action",
    "target",
    "target_type",
    "target_id",
    "summary",
    "details",
)


def audit_filter(
    participant: str | None = Query(None, max_length=40, description="a participant's code"),
    actor: str | None = Query(None, max_length=80),
    action: str | None = Query(
        None, max_length=60, description="an action, or a family ending in '.' (session.)"
    ),
) -> audit.AuditFilter:
    return audit.AuditFilter(
        participant=participant or None, actor=actor or None, action=action or None
    )


AuditFilterDep = Annotated[audit.AuditFilter, Depends(audit_filter)]


@router.get("/audit", response_model=list[AuditOut])
def get_audit(
    request: Request,
    response: Response,
    db: DbDep,
    study: StudyDep,
    _user: ApiUser,
    where: AuditFilterDep,
    limit: int = Query(200, ge=1, le=5000),
    offset: int = Query(0, ge=0),
) -> list[AuditOut]:
    """The audit log of the study, newest first, filtered and a page at a time (the total
    number of matching events in the ``X-Total-Count`` header)."""
    assert study.id is not None
    events, total = audit.search(db=db, study_id=study.id, where=where, limit=limit, offset=offset)
    response.headers["X-Total-Count"] = str(total)
    return audit_rows(db, events, blind=is_blind(request))


def csv_cell(value: Any) -> str:
    """A cell a spreadsheet shows as text: a leading = + - @ would start a formula."""
    text = "" if value is None else str(value)
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") else text


def audit_csv_lines(
    db: Session, study: Study, where: audit.AuditFilter, *, blind: bool
) -> Iterator[str]:
    assert study.id is not None
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(AUDIT_CSV_COLUMNS)
    chunk: list[AuditEvent] = []

    def flush_rows() -> str:
        for row in audit_rows(db, chunk, blind=blind):
            writer.writerow(
                csv_cell(v)
                for v in (
                    row.at.isoformat(),
                    row.actor,
                    row.action,
                    row.target,
                    row.target_type,
                    row.target_id,
                    row.summary,
                    json.dumps(row.details, ensure_ascii=False),
                )
            )
        chunk.clear()
        text = buffer.getvalue()
        buffer.seek(0)
        buffer.truncate()
        return text

    yield flush_rows()
    for event in audit.all_matching(db=db, study_id=study.id, where=where):
        chunk.append(event)
        if len(chunk) >= 500:
            yield flush_rows()
    yield flush_rows()


@router.get("/audit.csv", response_class=StreamingResponse)
def get_audit_csv(
    request: Request, db: DbDep, study: StudyDep, _user: ApiUser, where: AuditFilterDep
) -> StreamingResponse:
    """The whole (filtered) audit log as CSV, oldest first."""
    lines = audit_csv_lines(db, study, where, blind=is_blind(request))
    return StreamingResponse(
        lines,
        media_type="text/csv; charset=utf-8",
        headers={
            "Content-Disposition": f'attachment; filename="{study.name}-audit.csv"',
            "Cache-Control": "no-store",
        },
    )


@router.get("/flags", response_model=list[FlagOut])
def get_flags(request: Request, db: DbDep, study: StudyDep, _user: ApiUser) -> list[FlagOut]:
    """Every flag of the study with its state: open, resolved (note, by whom, when), excluded."""
    return flags_of(db, study, blind=is_blind(request))


@router.post("/flags/resolve", response_model=FlagOut)
def resolve_flag(
    body: FlagResolveIn, request: Request, db: DbDep, user: ApiExperimenter
) -> FlagOut:
    """Resolve a flag with a note: looked at, the data stays (audited)."""
    flag = flags.resolve(db=db, key=body.key, note=body.note, actor=user.username)
    db.commit()
    blind = is_blind(request)
    return flag_out(flag, blind=blind, terms=_blind.terms_if(db, blind))


@router.post("/flags/reopen", response_model=FlagOut)
def reopen_flag(body: FlagKeyIn, request: Request, db: DbDep, user: ApiExperimenter) -> FlagOut:
    """Open a resolved flag again (audited)."""
    flag = flags.reopen(db=db, key=body.key, actor=user.username)
    db.commit()
    blind = is_blind(request)
    return flag_out(flag, blind=blind, terms=_blind.terms_if(db, blind))


@router.post("/participants/{participant_id}/withdraw", response_model=ParticipantOut)
def withdraw(
    participant_id: int,
    body: WithdrawIn,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: ApiExperimenter,
) -> ParticipantOut:
    """The participant withdraws; a live session is aborted, their order goes to the next
    enrolled, their data is kept or deleted as they chose (audited)."""
    _load(db, study, participant_id)
    participant = runner.committed(
        db=db,
        link=link,
        session_id=None,
        work=lambda: runner.withdraw_participant(
            db=db,
            link=link,
            participant_id=participant_id,
            keep_data=body.keep_data,
            reason=body.reason,
            actor=user.username,
        ),
    )
    db.refresh(participant)
    return participant_out(db, participant, blind=is_blind(request))


class DeletedOut(BaseModel):
    deleted: str = Field(description="the code of the participant deleted")


@router.post("/participants/{participant_id}/delete", response_model=DeletedOut)
def delete(
    participant_id: int,
    body: DeleteIn,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: ApiExperimenter,
) -> DeletedOut:
    """Delete a participant and everything recorded about them (the code confirms it)."""
    participant = _load(db, study, participant_id)
    if body.confirm_code.strip() != participant.code:
        raise participants.ParticipantError(
            f"confirm_code must be the participant's code ({participant.code})"
        )
    code = runner.committed(
        db=db,
        link=link,
        session_id=None,
        work=lambda: runner.delete_participant(
            db=db, link=link, participant_id=participant_id, actor=user.username
        ),
    )
    return DeletedOut(deleted=code)
