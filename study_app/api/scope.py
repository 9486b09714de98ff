"""Every id in a path belongs to the study the app serves, or it is a 404.

When a second study is loaded the app serves the newer one, but the first one's rows stay in
the database with their ids: without this check ``/api/sessions/{id}`` of an old session was
still answered (and its steps run). `in_current_study` is a dependency of the whole API router
(beside `roles.authorize`): for each of ``participant_id``, ``session_id``, ``task_id`` and
``observation_id`` in the route's path it looks up the row's study and answers 404 - the same
answer as for an id that does not exist - when it is another study's. Rows that do not exist
are left to the route.
"""

from __future__ import annotations

from typing import Any

from fastapi import HTTPException
from sqlalchemy import select
from sqlmodel import Session
from starlette.concurrency import run_in_threadpool
from starlette.requests import HTTPConnection

from study_app.models import ObservedCrossing, Participant, StudySession, Task
from study_app.services.studies import current_study

_WHAT = {
    "participant_id": "participant",
    "session_id": "study session",
    "task_id": "task",
    "observation_id": "observation",
}


def _study_of(db: Session, name: str, row_id: int) -> int | None:
    participants = Participant.__table__  # type: ignore[attr-defined]
    sessions = StudySession.__table__  # type: ignore[attr-defined]
    tasks = Task.__table__  # type: ignore[attr-defined]
    statement: Any
    if name == "participant_id":
        statement = select(participants.c.study_id).where(participants.c.id == row_id)
    elif name == "session_id":
        statement = (
            select(participants.c.study_id)
            .join(sessions, sessions.c.participant_id == participants.c.id)
            .where(sessions.c.id == row_id)
        )
    elif name == "task_id":
        statement = (
            select(participants.c.study_id)
            .join(sessions, sessions.c.participant_id == participants.c.id)
            .join(tasks, tasks.c.session_id == sessions.c.id)
            .where(tasks.c.id == row_id)
        )
    else:
        observed = ObservedCrossing.__table__  # type: ignore[attr-defined]
        statement = select(observed.c.study_id).where(observed.c.id == row_id)
    found = db.execute(statement).scalar()
    return None if found is None else int(found)


async def in_current_study(connection: HTTPConnection) -> None:
    """404 for a path id of another study's row (see the module docstring).

    Async, so that a route without ids (the tablets') costs no hop to a worker thread (as
    `roles.authorize`); the look-up runs in one.
    """
    ids = _path_ids(connection)
    if ids:
        await run_in_threadpool(_check_study_of, connection, ids)


def _path_ids(connection: HTTPConnection) -> dict[str, int]:
    """The path's ids to check (none: the tablets' routes and lists, or a non-number the
    route's own validation answers)."""
    ids = {}
    for name in _WHAT:
        raw = connection.path_params.get(name)
        if raw is not None:
            try:
                ids[name] = int(raw)
            except (TypeError, ValueError):
                return {}
    return ids


def _check_study_of(connection: HTTPConnection, ids: dict[str, int]) -> None:
    with Session(connection.app.state.engine) as db:
        study = current_study(db=db)
        if study is None:
            return  # the routes say that no study is loaded
        for name, row_id in ids.items():
            owner = _study_of(db, name, row_id)
            if owner is not None and owner != study.id:
                raise HTTPException(status_code=404, detail=f"no {_WHAT[name]} with id {row_id}")
