"""The dashboard's front page: counts, order balance, flags, the latest audit events."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, RedirectResponse

from study_app.api._render import render
from study_app.api.auth import PageUser, is_blind
from study_app.api.deps import DbDep, StudyDep
from study_app.api.participants import overview
from study_app.api.sessions import RobotDep
from study_app.models import StudySession
from study_app.services import participants

router = APIRouter(include_in_schema=False)


@router.get("/favicon.ico")
def favicon() -> RedirectResponse:
    """Browsers ask for /favicon.ico on every page without a link tag (the tablet's too)."""
    return RedirectResponse("/static/favicon.svg", status_code=301)


@router.get("/", response_class=HTMLResponse)
def overview_page(
    request: Request, db: DbDep, study: StudyDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """Counts, order balance, flags and the latest audit events."""
    data = overview(db, study, link=link, blind=is_blind(request), audit_limit=15)
    running = None
    if data.running_session_id is not None:
        session = db.get(StudySession, data.running_session_id)
        if session is not None:
            running = {
                "id": session.id,
                "position": session.position,
                "code": participants.get_participant(
                    db=db, participant_id=session.participant_id
                ).code,
            }
    return render(
        request,
        "overview.html",
        {
            "nav": "overview",
            "data": data,
            "running": running,
        },
    )
