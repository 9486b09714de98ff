"""The audit log: every state change, who made it, when; searched by participant, actor and
action, a page at a time (never capped), and exported whole as CSV."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from sqlalchemy import and_, false, func, or_
from sqlmodel import Session, SQLModel, col, select

from study_app.models import AuditEvent, Participant, Study, StudySession, Task, utcnow
from study_app.services import audit_chain


def record(
    *,
    db: Session,
    actor: str,
    action: str,
    target_type: str,
    target_id: int | None,
    study_id: int | None = None,
    details: dict[str, Any] | None = None,
) -> AuditEvent:
    """Add one audit event to ``db`` (committed with the change it describes), chained to the
    event before it (``audit_chain``)."""
    event = AuditEvent(
        study_id=study_id,
        at=utcnow(),
        actor=actor,
        action=action,
        target_type=target_type,
        target_id=target_id,
        details=details or {},
    )
    audit_chain.seal(db, event)
    db.add(event)
    return event


# The target of an event that is no row: the robot (its link, its connection).
ROBOT = "robot"


def study_id_of(db: Session, row: SQLModel) -> int | None:
    """The study a row belongs to, followed up its parents (a task's session's participant's
    study); None for rows of no study (accounts)."""
    if isinstance(row, Study):
        return row.id
    study_id = getattr(row, "study_id", None)
    if study_id is not None:
        return int(study_id)
    for key, parent_type in (
        ("participant_id", Participant),
        ("session_id", StudySession),
    ):
        parent_id = getattr(row, key, None)
        if parent_id is not None:
            parent = db.get(parent_type, parent_id)
            return study_id_of(db, parent) if parent is not None else None
    return None


def log(
    db: Session,
    *,
    actor: str,
    action: str,
    about: SQLModel | str,
    details: dict[str, Any] | None = None,
    study_id: int | None = None,
) -> AuditEvent:
    """Record that ``actor`` did ``action`` to the row ``about`` (its table and id name the
    target, its study is found from it) or to `ROBOT`; ``study_id`` only where the row cannot
    say (the robot's events)."""
    if isinstance(about, str):
        target_type, target_id = about, None
    else:
        target_type, target_id = str(about.__tablename__), getattr(about, "id", None)
        if study_id is None:
            study_id = study_id_of(db, about)
    return record(
        db=db,
        actor=actor,
        action=action,
        target_type=target_type,
        target_id=target_id,
        study_id=study_id,
        details=details,
    )


def recent(*, db: Session, study_id: int, limit: int = 100) -> list[AuditEvent]:
    """The newest ``limit`` events of a study, newest first."""
    statement = (
        select(AuditEvent)
        .where(AuditEvent.study_id == study_id)
        .order_by(col(AuditEvent.at).desc(), col(AuditEvent.id).desc())
        .limit(limit)
    )
    return list(db.exec(statement))


@dataclass(frozen=True)
class AuditFilter:
    """Which events to list: all of one participant (by code), by one actor, of one action
    (``session.start``) or family of actions (``session.``)."""

    participant: str | None = None
    actor: str | None = None
    action: str | None = None

    @property
    def active(self) -> bool:
        return bool(self.participant or self.actor or self.action)


def _filtered(db: Session, *, study_id: int, where: AuditFilter) -> Any:
    statement = select(AuditEvent).where(AuditEvent.study_id == study_id)
    if where.actor:
        statement = statement.where(AuditEvent.actor == where.actor.strip())
    if where.action:
        action = where.action.strip()
        if action.endswith("."):
            statement = statement.where(col(AuditEvent.action).startswith(action))
        else:
            statement = statement.where(AuditEvent.action == action)
    if where.participant:
        participant = db.exec(
            select(Participant).where(
                Participant.study_id == study_id, Participant.code == where.participant.strip()
            )
        ).first()
        if participant is None:
            return statement.where(false())
        session_ids = list(
            db.exec(select(StudySession.id).where(StudySession.participant_id == participant.id))
        )
        task_ids = list(db.exec(select(Task.id).where(col(Task.session_id).in_(session_ids))))
        # SQLite reuses the ids of deleted rows: events about an earlier participant (and its
        # sessions and tasks) with the same ids come before this one's enrolment in the chain.
        enrolled_at_seq = db.exec(
            select(func.max(AuditEvent.seq)).where(
                AuditEvent.action == "participant.enrol",
                AuditEvent.target_type == "participant",
                AuditEvent.target_id == participant.id,
            )
        ).one()
        if enrolled_at_seq is not None:
            statement = statement.where(col(AuditEvent.seq) >= enrolled_at_seq)
        statement = statement.where(
            or_(
                and_(
                    col(AuditEvent.target_type) == "participant",
                    col(AuditEvent.target_id) == participant.id,
                ),
                and_(
                    col(AuditEvent.target_type) == "study_session",
                    col(AuditEvent.target_id).in_(session_ids),
                ),
                and_(
                    col(AuditEvent.target_type) == "task", col(AuditEvent.target_id).in_(task_ids)
                ),
            )
        )
    return statement


def search(
    *, db: Session, study_id: int, where: AuditFilter, limit: int = 100, offset: int = 0
) -> tuple[list[AuditEvent], int]:
    """One page of the matching events, newest first, and how many match in all."""
    statement = _filtered(db, study_id=study_id, where=where)
    total = db.exec(select(func.count()).select_from(statement.subquery())).one()
    page = statement.order_by(col(AuditEvent.at).desc(), col(AuditEvent.id).desc())
    return list(db.exec(page.offset(offset).limit(limit))), int(total)


def all_matching(*, db: Session, study_id: int, where: AuditFilter) -> Iterator[AuditEvent]:
    """Every matching event, oldest first (for the CSV export), read in chunks."""
    statement = _filtered(db, study_id=study_id, where=where).order_by(
        col(AuditEvent.at), col(AuditEvent.id)
    )
    yield from db.exec(statement.execution_options(yield_per=500))


def actions_and_actors(*, db: Session, study_id: int) -> tuple[list[str], list[str]]:
    """The distinct actions and actors of a study's log (the filter's choices)."""
    actions = db.exec(
        select(AuditEvent.action).where(AuditEvent.study_id == study_id).distinct()
    ).all()
    actors = db.exec(
        select(AuditEvent.actor).where(AuditEvent.study_id == study_id).distinct()
    ).all()
    return sorted(actions), sorted(actors)
