"""Running a session through the JSON API (what the dashboard's buttons and the rehearsal use).

Every step answers the session's new state (``SessionStateOut``: its status, the big button
``next``, every step ``allowed`` now, the tasks, the questionnaire link). The steps and their
paths come from one table (``services.sessions.steps.STEPS``); a step not allowed in the
session's state is refused with 409 and the sentence that says what must happen first; a robot
that refuses or does not answer gives 502 (the attempt is recorded as a ``RobotCommand`` row).
Errors are mapped to statuses by the app's exception handlers (``api.errors``). Changing
requests need the experimenter role and the ``X-CSRF-Token`` header.

* ``GET  /api/sessions/{id}``                         state, next step, tasks, questionnaire link
* ``GET  /api/sessions/{id}/wait?action=&timeout_s=`` long-poll until the next step is ``action``
* ``POST /api/sessions/{id}/start``                   condition -> robot, robot -> task 1's aisle
* ``POST /api/sessions/{id}/tasks/{n}/send-robot``    (re)send the robot to task n's place
* ``POST /api/sessions/{id}/tasks/{n}/start``         ``{"pedestrian"?, "faults"?, "seed"?}``
* ``POST /api/sessions/{id}/tasks/{n}/retry``         repeat a failed task
* ``POST /api/sessions/{id}/stop``                    ``{"reason"?}`` stop the robot
* ``POST /api/sessions/{id}/note``                    ``{"note"}`` the interview note
* ``POST /api/sessions/{id}/finish``                  ``{"note"?}`` after the questionnaire
* ``POST /api/sessions/{id}/abort``                   ``{"reason"}``
* ``POST /api/sessions/{id}/rerun``                   ``{"reason"?}`` an aborted session again
* ``GET  /api/tasks/{task_id}``                       one task with its metrics and check
* ``GET  /api/tasks/{task_id}/telemetry``             stored samples (for replays)

Every route is a plain ``def`` (FastAPI runs it in a worker thread) except the long poll, which
waits on the event loop without a database connection and reads the state in a worker thread.
"""

from __future__ import annotations

import asyncio
import inspect
import re
import time
from collections.abc import Callable
from datetime import datetime
from typing import Annotated, Any

import anyio.to_thread
from fastapi import APIRouter, Depends, HTTPException, Query, Request
from pydantic import BaseModel, ConfigDict, Field
from sqlmodel import Session, col, select

from study_app.api import _blind
from study_app.api.auth import ApiExperimenter, ApiUser, is_blind
from study_app.api.deps import DbDep
from study_app.api.roles import may_see_tokens
from study_app.models import (
    CrossingMetrics,
    RobotCommand,
    StudySession,
    Task,
    TelemetrySample,
)
from study_app.services import flags as flag_service
from study_app.services import questionnaire as questionnaires
from study_app.services.robot_link import RobotLink
from study_app.services.sessions import facts as session_facts
from study_app.services.sessions import machine, runner
from study_app.services.sessions.steps import STEPS, Step, StepName
from study_app.statuses import (
    FlagState,
    ParticipantStatus,
    ResponseStatus,
    SessionStatus,
    TaskStatus,
)

router = APIRouter(prefix="/api", tags=["sessions"])


def get_robot_link(request: Request) -> RobotLink:
    link: RobotLink | None = getattr(request.app.state, "robot_link", None)
    if link is None:
        raise HTTPException(status_code=503, detail="the robot link is not running")
    return link


RobotDep = Annotated[RobotLink, Depends(get_robot_link)]


# ----------------------------------------------------------------------------- models


class NextStepOut(BaseModel):
    action: StepName | None
    waiting: str | None
    task_number: int | None
    message: str
    label: str | None = Field(None, description="the big button's words")


class AllowedOut(BaseModel):
    step: StepName
    task_number: int | None
    label: str


class TaskOut(BaseModel):
    id: int
    number: int
    aisle: str
    status: TaskStatus
    robot_place: str | None
    robot_place_label: str | None
    robot_arrived: bool
    robot_leg: str
    started_at: datetime | None
    ended_at: datetime | None
    condition_shown: bool | None
    sensing_ok: bool | None
    flagged: bool
    flag_reason: str | None
    samples: int


class FlagOut(BaseModel):
    key: str
    kind: str = Field(description="task | sensing | session | questionnaire")
    participant_id: int
    participant_code: str
    session_id: int
    position: int
    task_number: int | None
    reason: str
    state: FlagState
    note: str | None
    reviewed_by: str | None
    reviewed_at: datetime | None


def flag_out(
    flag: flag_service.Flag, *, blind: bool, terms: re.Pattern[str] | None = None
) -> FlagOut:
    """A flag as this viewer may read it; ``terms``: the study's telling words (blind)."""
    words = terms if terms is not None else _blind.NO_TERMS
    return FlagOut(
        key=flag.key,
        kind=flag.kind,
        participant_id=flag.participant_id,
        participant_code=flag.participant_code,
        session_id=flag.session_id,
        position=flag.position,
        task_number=flag.task_number,
        reason=_blind.reason(flag.reason, blind=blind, terms=words) or "",
        state=flag.state,
        note=_blind.reason(flag.note, blind=blind, terms=words),
        reviewed_by=flag.reviewed_by,
        reviewed_at=flag.reviewed_at,
    )


class QuestionnaireOut(BaseModel):
    url: str | None = Field(description="the link (it carries the token); null for an analyst")
    qr_svg_url: str | None = Field(description="its QR code; null for an analyst")
    status: ResponseStatus
    n_items: int
    n_answered: int
    flagged: bool


class SessionStateOut(BaseModel):
    id: int
    participant_id: int
    participant_code: str
    participant_status: ParticipantStatus
    position: int
    n_sessions: int
    attempt: int = Field(description="1, or the how-manieth run of an aborted session")
    rerun_of_id: int | None = Field(description="the aborted attempt this one runs again")
    rerun_id: int | None = Field(description="the attempt that runs this aborted one again")
    title: str
    condition: str | None = Field(description="null in blind mode")
    condition_levels: dict[str, str] | None
    status: SessionStatus
    started_at: datetime | None
    ended_at: datetime | None
    flag_reason: str | None
    next: NextStepOut
    allowed: list[AllowedOut]
    flags: list[FlagOut]
    tasks: list[TaskOut]
    questionnaire: QuestionnaireOut | None
    interview_note: str | None
    robot: dict[str, Any]


def label_of(
    step: StepName | None, task_number: int | None, *, waiting: str | None = None
) -> str | None:
    """The words of a step's button (``Start task 2``)."""
    if step is None:
        return None
    if step == StepName.SEND_ROBOT and waiting:
        return "Send the robot again"
    return STEPS[step].label.replace("{n}", str(task_number or ""))


def tablet_warning(request: Request) -> str | None:
    """Why the questionnaire links would not open on a tablet (shown beside link and QR)."""
    from study_app.services.tablets import is_loopback, link_warning

    settings = request.app.state.settings
    # A request that reached us on a network address proves the server listens there; from
    # this computer itself only the configured host tells.
    server = request.scope.get("server") or (None, None)
    reached_at = server[0]
    bound = settings.host if reached_at is None or is_loopback(reached_at) else reached_at
    return link_warning(base_url=base_url_of(request), bound_host=bound, port=settings.port)


def base_url_of(request: Request) -> str:
    settings = request.app.state.settings
    return str(settings.public_base_url or request.base_url)


def sample_counts(db: Session, task_ids: list[int]) -> dict[int, int]:
    from sqlalchemy import func

    if not task_ids:
        return {}
    statement = (
        select(TelemetrySample.task_id, func.count())
        .where(col(TelemetrySample.task_id).in_(task_ids))
        .group_by(col(TelemetrySample.task_id))
    )
    return {int(task_id): int(n) for task_id, n in db.exec(statement)}


def task_out(
    task: Task,
    *,
    db: Session,
    blind: bool,
    samples: int,
    command: RobotCommand | None,
) -> TaskOut:
    """One task as the session page shows it; ``command``: its latest accepted ``go_to``
    (`facts.last_go_to`), None if the robot was never sent to its place."""
    assert task.id is not None
    check = task.check or {}
    place = (command.payload or {}).get("place") if command else None
    return TaskOut(
        id=task.id,
        number=task.number,
        aisle=task.aisle,
        status=task.status,
        robot_place=place,
        robot_place_label=machine.place_words(place) if place else None,
        robot_arrived=session_facts.robot_arrived(command),
        robot_leg=session_facts.leg_of(command).value,
        started_at=task.started_at,
        ended_at=task.ended_at,
        condition_shown=task.condition_shown,
        sensing_ok=check.get("sensing_ok"),
        flagged=bool(task.flag_reason),
        flag_reason=_blind.reason(task.flag_reason, blind=blind, terms=_blind.terms_if(db, blind)),
        samples=samples,
    )


def session_state(
    *,
    db: Session,
    session: StudySession,
    link: RobotLink,
    blind: bool,
    base_url: str,
    show_link: bool,
) -> SessionStateOut:
    """Everything the session page shows, blinded if asked; the questionnaire link (its token)
    only with ``show_link`` (`roles.may_see_tokens`: never for an analyst)."""
    assert session.id is not None
    rows = session_facts.read_rows(db=db, session=session)
    participant = rows.participant
    assert participant.id is not None
    n_sessions = len(rows.siblings)
    rerun = rows.rerun
    tasks = rows.tasks
    counts = sample_counts(db, [t.id for t in tasks if t.id is not None])
    response = rows.response
    questionnaire = None
    submitted = None  # its summary, once the questionnaire was submitted (for the flags)
    if response is not None:
        summary = questionnaires.summarize(db=db, response=response)
        if response.status == ResponseStatus.SUBMITTED:
            submitted = summary
        questionnaire = QuestionnaireOut(
            url=questionnaires.link_url(base_url=base_url, token=response.token)
            if show_link
            else None,
            qr_svg_url=f"/api/sessions/{session.id}/questionnaire/qr.svg" if show_link else None,
            status=response.status,
            n_items=summary.n_items,
            n_answered=summary.n_answered,
            flagged=summary.flagged,
        )
    notes = [
        n
        for n in questionnaires.notes_of(db=db, participant_id=participant.id)
        if n.session_id == session.id and n.kind == "session"
    ]
    the_plan = machine.plan(
        session_facts.facts_of(db=db, rows=rows, robot_connected=link.connected)
    )
    step = the_plan.next
    terms = _blind.terms_if(db, blind)
    return SessionStateOut(
        id=session.id,
        participant_id=participant.id,
        participant_code=participant.code,
        participant_status=participant.status,
        position=session.position,
        n_sessions=n_sessions,
        attempt=session.attempt,
        rerun_of_id=session.rerun_of_id,
        rerun_id=rerun.id if rerun is not None else None,
        title=f"Session {session.position} of {n_sessions}"
        + (f", attempt {session.attempt}" if session.attempt > 1 else ""),
        condition=None if blind else session.condition_label,
        condition_levels=None if blind else dict(session.condition_levels),
        status=session.status,
        started_at=session.started_at,
        ended_at=session.ended_at,
        flag_reason=_blind.reason(session.flag_reason, blind=blind, terms=terms),
        next=NextStepOut(
            action=step.action,
            waiting=step.waiting,
            task_number=step.task_number,
            message=step.message,
            label=label_of(step.action, step.task_number, waiting=step.waiting),
        ),
        allowed=[
            AllowedOut(
                step=a.step, task_number=a.task_number, label=label_of(a.step, a.task_number)
            )
            for a in the_plan.allowed
        ],
        flags=[
            flag_out(f, blind=blind, terms=terms)
            for f in flag_service.flags_of_read_session(
                db=db, session=session, participant=participant, tasks=tasks, submitted=submitted
            )
        ],
        tasks=[
            task_out(
                t,
                db=db,
                blind=blind,
                samples=counts.get(t.id or 0, 0),
                command=rows.go_tos.get(t.id or 0),
            )
            for t in tasks
        ],
        questionnaire=questionnaire,
        interview_note=notes[0].text if notes else None,
        robot=link.status(),
    )


def _load_session(db: Session, session_id: int) -> StudySession:
    session = db.get(StudySession, session_id)
    if session is None:
        raise HTTPException(status_code=404, detail=f"no study session with id {session_id}")
    return session


def _state(request: Request, db: Session, link: RobotLink, session_id: int) -> SessionStateOut:
    db.expire_all()
    return session_state(
        db=db,
        session=_load_session(db, session_id),
        link=link,
        blind=is_blind(request),
        base_url=base_url_of(request),
        show_link=may_see_tokens(request),
    )


# ----------------------------------------------------------------------------- bodies


class StepBodyIn(BaseModel):
    """The JSON body of a step's route; ``inputs`` is what the step is given from it."""

    model_config = ConfigDict(extra="forbid")

    def inputs(self) -> runner.StepInputs:
        raise NotImplementedError


class StartTaskIn(StepBodyIn):
    """Simulation only: how the simulated person walks, sensor faults, the task's seed."""

    pedestrian: dict[str, Any] | None = None
    faults: dict[str, Any] | None = None
    seed: int | None = Field(None, ge=0)

    def inputs(self) -> runner.StepInputs:
        return runner.StepInputs(pedestrian=self.pedestrian, faults=self.faults, seed=self.seed)


class ReasonIn(StepBodyIn):
    reason: str = Field("", max_length=500)

    def inputs(self) -> runner.StepInputs:
        return runner.StepInputs(reason=self.reason)


class RequiredReasonIn(ReasonIn):
    reason: str = Field(min_length=1, max_length=500)


class NoteIn(StepBodyIn):
    note: str = Field(min_length=1, max_length=questionnaires.MAX_NOTE_CHARS)

    def inputs(self) -> runner.StepInputs:
        return runner.StepInputs(note=self.note)


class FinishIn(StepBodyIn):
    note: str | None = Field(None, max_length=questionnaires.MAX_NOTE_CHARS)

    def inputs(self) -> runner.StepInputs:
        return runner.StepInputs(note=self.note)


# ----------------------------------------------------------------------------- routes


@router.get("/sessions/{session_id}", response_model=SessionStateOut)
def get_session(
    session_id: int, request: Request, db: DbDep, link: RobotDep, _user: ApiUser
) -> SessionStateOut:
    """The session's state and its next step."""
    return _state(request, db, link, session_id)


@router.get("/sessions/{session_id}/wait", response_model=SessionStateOut)
async def wait_for(
    session_id: int,
    request: Request,
    db: DbDep,
    link: RobotDep,
    _user: ApiUser,
    action: Annotated[list[str], Query(max_length=20)],
    timeout_s: Annotated[float, Query(gt=0, le=300)] = 30.0,
) -> SessionStateOut:
    """Wait (long poll) until the session's next step is one of ``action`` (or its status is).

    Answers the state when it happens, or 408 with the state's message once ``timeout_s`` has
    passed (measured from the request, whatever the robot broadcasts meanwhile). While it waits
    it holds no database connection: the state is read in a worker thread with a short session
    of its own each time a session changes.
    """
    db.close()  # the login check's connection goes back to the pool before the wait
    blind = is_blind(request)
    base_url = base_url_of(request)
    show_link = may_see_tokens(request)
    engine = request.app.state.engine

    def read() -> SessionStateOut:
        with Session(engine) as own:
            return session_state(
                db=own,
                session=_load_session(own, session_id),
                link=link,
                blind=blind,
                base_url=base_url,
                show_link=show_link,
            )

    deadline = time.monotonic() + timeout_s
    queue = link.subscribe_sessions()
    try:
        while True:
            state = await anyio.to_thread.run_sync(read)
            if state.next.action in action or state.status in action:
                return state
            if not await _session_changed(queue, session_id, deadline):
                raise HTTPException(
                    status_code=408,
                    detail=f"still waiting after {timeout_s:g} s: {state.next.message}",
                )
    finally:
        link.unsubscribe(queue)


async def _session_changed(
    queue: asyncio.Queue[dict[str, Any]], session_id: int, deadline: float
) -> bool:
    """Wait for a message saying ``session_id`` (or any session) changed; False at the deadline.

    Changes already queued behind it are taken too: one read of the state covers them all. A
    check every 5 s at the latest covers a message lost to a full queue.
    """
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        try:
            message = await asyncio.wait_for(queue.get(), min(remaining, 5.0))
        except TimeoutError:
            return time.monotonic() < deadline
        changed = _about(message, session_id)
        while not queue.empty():
            changed = _about(queue.get_nowait(), session_id) or changed
        if changed:
            return True


def _about(message: dict[str, Any], session_id: int) -> bool:
    return message.get("type") == "session" and message.get("session_id") in (None, session_id)


def _take_step(
    request: Request,
    db: Session,
    link: RobotLink,
    user: Any,
    *,
    step: StepName,
    session_id: int,
    task_number: int | None = None,
    inputs: runner.StepInputs | None = None,
) -> SessionStateOut:
    """Run one step of the table, commit it, answer the session's new state."""
    _load_session(db, session_id)
    runner.committed(
        db=db,
        link=link,
        session_id=session_id,
        work=lambda: runner.run_step(
            db=db,
            link=link,
            step=step,
            session_id=session_id,
            task_number=task_number,
            actor=user.username,
            inputs=inputs or runner.StepInputs(),
        ),
    )
    return _state(request, db, link, session_id)


# A step's ``body`` in the table -> the JSON body its route takes, and whether it is required.
STEP_BODIES: dict[str, tuple[type[StepBodyIn], bool]] = {
    "task_options": (StartTaskIn, False),
    "reason": (ReasonIn, False),
    "required_reason": (RequiredReasonIn, True),
    "note": (NoteIn, True),
    "optional_note": (FinishIn, False),
}


def _step_route(step: Step) -> Callable[..., SessionStateOut]:
    """The JSON route of one step of the table: its path parameters and body from the row.

    FastAPI reads a route's parameters from its signature, so the signature is built from the
    row (``number`` for a task's step, the body's model) instead of written once per step.
    """

    def take(
        session_id: int,
        request: Request,
        db: Session,
        link: RobotLink,
        user: Any,
        number: int | None = None,
        body: StepBodyIn | None = None,
    ) -> SessionStateOut:
        return _take_step(
            request,
            db,
            link,
            user,
            step=step.name,
            session_id=session_id,
            task_number=number,
            inputs=body.inputs() if body is not None else None,
        )

    keyword = inspect.Parameter.POSITIONAL_OR_KEYWORD
    parameters = [
        inspect.Parameter("session_id", keyword, annotation=int),
        inspect.Parameter("request", keyword, annotation=Request),
        inspect.Parameter("db", keyword, annotation=DbDep),
        inspect.Parameter("link", keyword, annotation=RobotDep),
        inspect.Parameter("user", keyword, annotation=ApiExperimenter),
    ]
    if step.needs_task:
        parameters.append(inspect.Parameter("number", keyword, annotation=int))
    if step.body != "none":
        model, required = STEP_BODIES[step.body]
        parameters.append(
            inspect.Parameter("body", keyword, annotation=model)
            if required
            else inspect.Parameter("body", keyword, annotation=model | None, default=None)
        )
    take.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
        parameters, return_annotation=SessionStateOut
    )
    take.__name__ = step.name.value
    take.__doc__ = step.summary
    return take


for _step in STEPS.values():
    if _step.api_path is not None:
        router.add_api_route(
            "/sessions/{session_id}" + _step.api_path,
            _step_route(_step),
            methods=["POST"],
            response_model=SessionStateOut,
            summary=_step.summary,
            name=_step.name.value,
        )


# ----------------------------------------------------------------------------- answers


class AnswerRowOut(BaseModel):
    item_id: str
    text: str
    text_asked: str
    value: int | None
    answered_at: datetime | None
    seconds: float | None
    changes: int
    reverse_keyed: bool


class AnswerPageOut(BaseModel):
    instrument: str
    rows: list[AnswerRowOut]
    too_fast: bool
    straightlined: bool
    median_item_s: float | None


class AnswersOut(BaseModel):
    session_id: int
    status: str
    language: str
    points: int
    opened_at: datetime | None
    submitted_at: datetime | None
    pages: list[AnswerPageOut]
    scores: dict[str, float] | None


@router.get("/sessions/{session_id}/answers", response_model=AnswersOut)
def get_answers(session_id: int, db: DbDep, _user: ApiUser) -> AnswersOut:
    """The session's questionnaire answers: item texts, values, times, changes, page flags."""
    from dataclasses import asdict

    from study_app.services.answers import answers_view

    _load_session(db, session_id)
    view = answers_view(db=db, session_id=session_id)
    if view is None:
        raise HTTPException(
            status_code=404,
            detail=f"session {session_id} has no questionnaire yet (it opens after the tasks)",
        )
    return AnswersOut.model_validate(asdict(view))


# ----------------------------------------------------------------------------- tasks


class TaskDetailOut(TaskOut):
    session_id: int
    session_position: int
    metrics: dict[str, Any] | None = Field(description="null in blind mode")
    check: dict[str, Any] | None = Field(description="null in blind mode")


class TelemetryOut(BaseModel):
    task_id: int
    samples: list[dict[str, Any]]


def _load_task(db: Session, task_id: int) -> Task:
    task = db.get(Task, task_id)
    if task is None:
        raise HTTPException(status_code=404, detail=f"no task with id {task_id}")
    return task


@router.get("/tasks/{task_id}", response_model=TaskDetailOut)
def get_task(task_id: int, request: Request, db: DbDep, _user: ApiUser) -> TaskDetailOut:
    """A task with its crossing metrics and condition check."""
    task = _load_task(db, task_id)
    blind = is_blind(request)
    session = _load_session(db, task.session_id)
    metrics = db.exec(select(CrossingMetrics).where(CrossingMetrics.task_id == task_id)).first()
    base = task_out(
        task,
        db=db,
        blind=blind,
        samples=sample_counts(db, [task_id]).get(task_id, 0),
        command=session_facts.last_go_to(db=db, task_id=task_id),
    )
    return TaskDetailOut(
        **base.model_dump(),
        session_id=session.id or 0,
        session_position=session.position,
        metrics=_blind.metrics(metrics.metrics, blind=blind) if metrics else None,
        check=None if blind else task.check,
    )


@router.get("/tasks/{task_id}/telemetry", response_model=TelemetryOut)
def get_telemetry(task_id: int, request: Request, db: DbDep, _user: ApiUser) -> TelemetryOut:
    """The task's stored 10 Hz samples, in time order (``t_s`` from the task's start)."""
    _load_task(db, task_id)
    blind = is_blind(request)
    statement = (
        select(TelemetrySample)
        .where(TelemetrySample.task_id == task_id)
        .order_by(col(TelemetrySample.t_s), col(TelemetrySample.id))
    )
    rows = db.exec(statement).all()
    return TelemetryOut(
        task_id=task_id,
        # Blind: no clock either (its sample times draw the robot's pace as well as positions).
        samples=[
            _blind.sample(r.data, blind=True) if blind else {**r.data, "t_task_s": r.t_s}
            for r in rows
        ],
    )
