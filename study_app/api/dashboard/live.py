"""The live view's page: the store top-down, live, and the replay of the last task."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse
from sqlmodel import select

from study_app.api._render import render
from study_app.api.auth import PageUser, is_blind
from study_app.api.deps import DbDep, StudyDep
from study_app.api.live import last_task
from study_app.api.sessions import RobotDep
from study_app.models import CrossingMetrics
from study_app.services.sessions import facts as session_facts

router = APIRouter(include_in_schema=False)


@router.get("/live", response_class=HTMLResponse)
def live_page(
    request: Request, db: DbDep, study: StudyDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """The store top-down, live, and the replay of the last task's crossing."""
    assert study.id is not None
    last = last_task(db, study.id)
    metrics = None
    if last.task_id is not None and not is_blind(request):
        row = db.exec(
            select(CrossingMetrics).where(CrossingMetrics.task_id == last.task_id)
        ).first()
        metrics = row.metrics if row else None
    running = session_facts.running_session(db=db, study_id=study.id)
    return render(
        request,
        "live.html",
        {"nav": "live", "last": last, "metrics": metrics, "running": running},
    )
