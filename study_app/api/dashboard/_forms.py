"""What every dashboard form post does: run the work, turn a refusal into the error message the
JSON API would answer (the same error mapping), redirect back (post/redirect/get)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import HTTPException, Request
from fastapi.responses import RedirectResponse
from sqlmodel import Session

from study_app.api._render import flash
from study_app.api.errors import HANDLED, detail_of
from study_app.models import Participant, Study
from study_app.services.robot_link import RobotLink
from study_app.services.sessions import runner


def back(path: str) -> RedirectResponse:
    """The redirect of a form post back to a page (303: the browser follows with a GET)."""
    return RedirectResponse(path, status_code=303)


def local(path: str, fallback: str = "/") -> str:
    """Only paths of this site as redirect targets."""
    return path if path.startswith("/") and not path.startswith("//") else fallback


def form_step(
    request: Request,
    *,
    to: str,
    step: Callable[[], Any],
    success: str | None = None,
) -> RedirectResponse:
    """Run ``step`` for a form post; its refusal becomes an error message on the page."""
    try:
        step()
    except HANDLED as exc:
        flash(request, detail_of(exc), kind="error")
        return back(to)
    if success:
        flash(request, success, kind="ok")
    return back(to)


def committed_step(
    request: Request,
    *,
    db: Session,
    link: RobotLink,
    to: str,
    work: Callable[[], Any],
    success: str | None = None,
    session_id: int | None = None,
) -> RedirectResponse:
    """`form_step` of work run under the robot lock and committed (`runner.committed`)."""
    return form_step(
        request,
        to=to,
        success=success,
        step=lambda: runner.committed(db=db, link=link, session_id=session_id, work=work),
    )


def participant_or_404(db: Session, study: Study, participant_id: int) -> Participant:
    participant = db.get(Participant, participant_id)
    if participant is None or participant.study_id != study.id:
        raise HTTPException(status_code=404, detail=f"no participant with id {participant_id}")
    return participant
