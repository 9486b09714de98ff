"""A session's pages (steps beside the live view, the answers) and the step buttons' posts."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from sqlmodel import select

from study_app.api._render import render
from study_app.api.auth import PageExperimenter, PageUser, is_blind
from study_app.api.dashboard._forms import back, committed_step
from study_app.api.deps import DbDep
from study_app.api.roles import may_see_tokens
from study_app.api.sessions import RobotDep, base_url_of, session_state, tablet_warning
from study_app.models import Participant, Study, StudySession
from study_app.services import participants
from study_app.services.sessions import runner
from study_app.services.sessions.steps import StepName, step_named
from study_app.services.studies import protocol_of

router = APIRouter(include_in_schema=False)


def _session_context(
    request: Request, db: DbDep, link: RobotDep, session_id: int
) -> dict[str, Any]:
    session = db.get(StudySession, session_id)
    if session is None:
        raise HTTPException(status_code=404, detail=f"no study session with id {session_id}")
    participant = db.get(Participant, session.participant_id)
    assert participant is not None
    study_protocol = None
    study = db.get(Study, participant.study_id)
    if study is not None:
        study_protocol = protocol_of(study)
    state = session_state(
        db=db,
        session=session,
        link=link,
        blind=is_blind(request),
        base_url=base_url_of(request),
        show_link=may_see_tokens(request),
    )
    tasks_by_number = {}
    if study_protocol is not None:
        tasks_by_number = {t.number: t for t in study_protocol.session.tasks}
    return {
        "nav": "participants",
        "s": state,
        "tablet_warning": tablet_warning(request),
        "protocol_tasks": tasks_by_number,
        "interview_question": study_protocol.interviews.after_session if study_protocol else "",
    }


@router.get("/sessions/{session_id}", response_class=HTMLResponse)
def session_page(
    session_id: int, request: Request, db: DbDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """Run a session step by step, with the live view beside the steps."""
    return render(request, "session.html", _session_context(request, db, link, session_id))


@router.get("/sessions/{session_id}/panel", response_class=HTMLResponse)
def session_panel(
    session_id: int, request: Request, db: DbDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """The step panel alone (the page's script swaps it in when the state changes)."""
    return render(request, "_session_panel.html", _session_context(request, db, link, session_id))


@router.get("/sessions/{session_id}/answers", response_class=HTMLResponse)
def answers_page(
    session_id: int, request: Request, db: DbDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """The session's questionnaire answers: item texts, values, times, changes, page flags."""
    from study_app.services.answers import answers_view

    context = _session_context(request, db, link, session_id)
    context["answers"] = answers_view(db=db, session_id=session_id)
    return render(request, "answers.html", context)


def _after(db: DbDep, session_id: int, step: StepName) -> str | None:
    """Where the page goes after a step that leaves it: a completed session to the
    participant's next session (or their page after the last one), a rerun to the new
    attempt."""
    session = db.get(StudySession, session_id)
    if session is None:
        return None
    if step == StepName.RERUN_SESSION:
        rerun = db.exec(select(StudySession).where(StudySession.rerun_of_id == session_id)).first()
        return f"/sessions/{rerun.id}" if rerun is not None else None
    if step != StepName.FINISH_SESSION or session.status != "completed":
        return None
    later = [
        s
        for s in participants.current_sessions_of(db=db, participant_id=session.participant_id)
        if s.status == "pending"
    ]
    return f"/sessions/{later[0].id}" if later else f"/participants/{session.participant_id}"


@router.post("/sessions/{session_id}/action/{name}")
def session_action(
    session_id: int,
    name: str,
    request: Request,
    db: DbDep,
    link: RobotDep,
    user: PageExperimenter,
    task: Annotated[int, Form()] = 0,
    reason: Annotated[str, Form(max_length=500)] = "",
    note: Annotated[str, Form(max_length=20_000)] = "",
) -> RedirectResponse:
    """One step of the session from its page's buttons (the step's name from the table)."""
    step = step_named(name)
    if step is None or step.api_path is None:
        raise HTTPException(status_code=404, detail=f"no session step {name!r}")
    if db.get(StudySession, session_id) is None:
        raise HTTPException(status_code=404, detail=f"no study session with id {session_id}")
    inputs = runner.StepInputs(reason=reason, note=note)
    response = committed_step(
        request,
        db=db,
        link=link,
        to=f"/sessions/{session_id}",
        success=step.done_message,
        session_id=session_id,
        work=lambda: runner.run_step(
            db=db,
            link=link,
            step=step.name,
            session_id=session_id,
            task_number=task or None,
            actor=user.username,
            inputs=inputs,
        ),
    )
    target = _after(db, session_id, step.name)
    return back(target) if target is not None else response
