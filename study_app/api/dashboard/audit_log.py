"""The audit log's page: newest first, filtered by participant, actor and action."""

from __future__ import annotations

from typing import Annotated
from urllib.parse import urlencode

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse

from study_app.api._render import render
from study_app.api.auth import PageUser, is_blind
from study_app.api.deps import DbDep, StudyDep
from study_app.api.participants import AuditFilterDep, audit_rows
from study_app.services import audit

router = APIRouter(include_in_schema=False)

AUDIT_PAGE_SIZE = 100


@router.get("/audit", response_class=HTMLResponse)
def audit_page(
    request: Request,
    db: DbDep,
    study: StudyDep,
    user: PageUser,
    where: AuditFilterDep,
    page: Annotated[int, Query(ge=1)] = 1,
) -> HTMLResponse:
    """The audit log, newest first, filtered by participant, actor and action, page by page."""
    assert study.id is not None
    offset = (page - 1) * AUDIT_PAGE_SIZE
    events, total = audit.search(
        db=db, study_id=study.id, where=where, limit=AUDIT_PAGE_SIZE, offset=offset
    )
    actions, actors = audit.actions_and_actors(db=db, study_id=study.id)
    query = urlencode(
        {
            k: v
            for k, v in (
                ("participant", where.participant),
                ("actor", where.actor),
                ("action", where.action),
            )
            if v
        }
    )
    return render(
        request,
        "audit.html",
        {
            "nav": "audit",
            "events": audit_rows(db, events, blind=is_blind(request)),
            "where": where,
            "actions": actions,
            "families": sorted({a.split(".")[0] + "." for a in actions if "." in a}),
            "actors": actors,
            "total": total,
            "page": page,
            "first": offset + 1,
            "last": offset + len(events),
            "query": query,
        },
    )
