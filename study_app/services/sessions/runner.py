"""The session steps: each checks the state machine, talks to the robot, stores what happened.

Every step is a plain function run in a worker thread with ``link.lock`` held (``run``); robot
commands are sent through the link, which runs them on the event loop and waits for the
acknowledgement. The caller commits (``run`` does): a refused step (`StepRefusedError`) rolls
back, a robot that did not answer (`RobotUnavailableError`) keeps the record of the attempt.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, TypeVar

from sqlmodel import Session, col, delete

from study_app.models import (
    CrossingMetrics,
    Participant,
    RobotCommand,
    StudySession,
    Task,
    TelemetrySample,
    utcnow,
)
from study_app.robot.link.interface import TaskSpec
from study_app.robot.types import Condition
from study_app.services import audit, participants
from study_app.services import questionnaire as questionnaires
from study_app.services.robot_link import RobotLink, RobotUnavailableError
from study_app.services.sessions import machine
from study_app.services.sessions.errors import StepRefusedError
from study_app.services.sessions.facts import (
    GO_TO,
    failure_of,
    last_go_to,
    load_facts,
    participant_of,
    place_of,
    session_of,
    study_of,
    task_of,
    tasks_of,
)
from study_app.services.sessions.machine import FailureCause
from study_app.services.sessions.steps import StepName
from study_app.services.studies import design_of, protocol_of
from study_app.statuses import ParticipantStatus, SessionStatus, TaskStatus

T = TypeVar("T")


@dataclass(frozen=True)
class StepInputs:
    """What a step may be given besides the session and task: a reason, a note, simulation
    options (how the simulated person walks, sensor faults, the task's seed)."""

    reason: str = ""
    note: str | None = None
    pedestrian: dict[str, Any] | None = None
    faults: dict[str, Any] | None = None
    seed: int | None = None


def robot_condition(db: Session, session: StudySession) -> Condition:
    """What the robot runs in ``session``: the overrides its factor levels set (the protocol's
    ``[factors.robot]``), labelled with every factor's ``factor=level``."""
    participant = participant_of(db, session.participant_id)
    design = design_of(study_of(db, participant))
    levels = dict(session.condition_levels)
    try:
        overrides = design.overrides_for(levels)
    except ValueError as exc:
        raise StepRefusedError(f"the session's condition cannot go to the robot: {exc}") from exc
    return Condition(label=design.full_label(levels), overrides=tuple(overrides.items()))


def task_ref(task: Task) -> str:
    """The id the robot echoes in every event of a task."""
    return f"task-{task.id}"


def check_allowed(
    *,
    db: Session,
    link: RobotLink,
    session: StudySession,
    step: StepName,
    task_number: int | None = None,
) -> None:
    """Raise `StepRefusedError` with the state machine's sentence if ``step`` is not allowed."""
    facts = load_facts(db=db, session=session, robot_connected=link.connected)
    sentence = machine.refusal(facts, step, task_number)
    if sentence is not None:
        raise StepRefusedError(sentence)


def send(
    *,
    db: Session,
    link: RobotLink,
    kind: str,
    payload: dict[str, Any],
    call: Callable[[], Any],
    session_id: int | None = None,
    task_id: int | None = None,
) -> RobotCommand:
    """Send one command and record it with its acknowledgement (flushed).

    Raises `RobotUnavailableError` after recording a refused or unanswered command; the caller
    commits either way, so the attempt is kept.
    """
    command = RobotCommand(session_id=session_id, task_id=task_id, kind=kind, payload=payload)
    problem: str | None = None
    try:
        ack = link.call(call)
    except RobotUnavailableError as exc:
        problem = str(exc)
    else:
        command.ack = ack
        command.acked_at = utcnow()
        command.ok = True
    if problem is not None:
        command.ok = False
        command.ack = {"error": problem}
    db.add(command)
    db.flush()
    if problem is not None:
        raise RobotUnavailableError(f"{kind}: {problem}")
    return command


# ----------------------------------------------------------------------------- steps


def start_session(*, db: Session, link: RobotLink, session_id: int, actor: str) -> StudySession:
    """Send the session's condition to the robot, then the robot to task 1's place."""
    session = session_of(db, session_id)
    check_allowed(db=db, link=link, session=session, step=StepName.START_SESSION)
    participant = participant_of(db, session.participant_id)
    condition = robot_condition(db, session)
    command = send(
        db=db,
        link=link,
        kind="configure",
        payload={"condition": condition.to_dict()},
        call=functools.partial(link.client.configure, condition),
        session_id=session.id,
    )
    session.status = SessionStatus.RUNNING
    session.started_at = utcnow()
    session.robot_ack_at = command.acked_at
    db.add(session)
    if participant.status == ParticipantStatus.ENROLLED:
        participant.status = ParticipantStatus.ACTIVE
        db.add(participant)
    audit.log(
        db,
        actor=actor,
        action="session.start",
        about=session,
        details={
            "participant": participant.code,
            "position": session.position,
            "condition": session.condition_label,
            "robot_command_id": command.id,
        },
    )
    db.flush()
    first = tasks_of(db=db, session_id=session_id)[0]
    send_robot_for(db=db, link=link, session=session, task=first, actor=actor)
    return session


def send_robot_for(
    *, db: Session, link: RobotLink, session: StudySession, task: Task, actor: str
) -> RobotCommand:
    """Send the robot to the place where it waits before ``task`` (no state check)."""
    participant = participant_of(db, session.participant_id)
    place = place_of(protocol_of(study_of(db, participant)), task.number)
    command = send(
        db=db,
        link=link,
        kind=GO_TO,
        payload={"place": place},
        call=functools.partial(link.client.go_to, place),
        session_id=session.id,
        task_id=task.id,
    )
    audit.log(
        db,
        actor=actor,
        action="robot.go_to",
        about=task,
        details={"place": place, "task": task.number, "robot_command_id": command.id},
    )
    db.flush()
    return command


def current_task(db: Session, session: StudySession) -> Task | None:
    for task in tasks_of(db=db, session_id=session.id or 0):
        if task.status != TaskStatus.DONE:
            return task
    return None


def send_robot(
    *, db: Session, link: RobotLink, session_id: int, task_number: int, actor: str
) -> RobotCommand:
    """(Re)send the robot to the place of the session's current task, unless it is on its way."""
    session = session_of(db, session_id)
    task = task_of(db, session_id, task_number)
    check_allowed(
        db=db, link=link, session=session, step=StepName.SEND_ROBOT, task_number=task_number
    )
    return send_robot_for(db=db, link=link, session=session, task=task, actor=actor)


def start_task(
    *,
    db: Session,
    link: RobotLink,
    session_id: int,
    task_number: int,
    actor: str,
    pedestrian: dict[str, Any] | None = None,
    faults: dict[str, Any] | None = None,
    seed: int | None = None,
) -> Task:
    """Start a task's crossing; the robot must be waiting at the task's place.

    ``pedestrian``, ``faults`` and ``seed`` only matter to the simulated robot (rehearsals).
    """
    session = session_of(db, session_id)
    task = task_of(db, session_id, task_number)
    check_allowed(
        db=db, link=link, session=session, step=StepName.START_TASK, task_number=task_number
    )
    if link.active is not None:
        raise StepRefusedError(f"Task {task_number} cannot start: another task is running.")
    participant = participant_of(db, session.participant_id)
    protocol = protocol_of(study_of(db, participant))
    spec = TaskSpec(
        task_ref=task_ref(task),
        aisle=task.aisle,
        robot_waits_at=place_of(protocol, task.number),
        pedestrian=pedestrian,
        faults=faults,
        seed=seed,
    )
    arrived = last_go_to(db=db, task_id=task.id or 0)
    # Collect from before the command: a fast robot's first samples come with its reply.
    link.begin_task(task_ref=spec.task_ref, task_id=task.id or 0, session_id=session_id)
    try:
        command = send(
            db=db,
            link=link,
            kind="start_task",
            payload=spec.to_dict(),
            call=functools.partial(link.client.start_task, spec),
            session_id=session_id,
            task_id=task.id,
        )
    except Exception:
        link.end_task()
        raise
    now = utcnow()
    if arrived is not None:
        # The robot leaves its waiting place with the crossing: a repeat must send it back.
        arrived.ack = {**(arrived.ack or {}), "left_at": now.isoformat()}
        db.add(arrived)
    task.status = TaskStatus.RUNNING
    task.started_at = now
    db.add(task)
    audit.log(
        db,
        actor=actor,
        action="task.start",
        about=task,
        details={
            "participant": participant.code,
            "position": session.position,
            "task": task.number,
            "aisle": task.aisle,
            # "no simulated pedestrian" read wrong while the simulator's own walker crossed:
            # say what was sent, not what walks.
            "walker": "as sent with the task"
            if pedestrian is not None
            else "none sent (a real person, or the simulator's default walker)",
            "faults": faults,
            "robot_command_id": command.id,
        },
    )
    db.flush()
    return task


def fail_task(
    db: Session,
    *,
    task: Task,
    session: StudySession,
    reason: str,
    actor: str,
    cause: FailureCause = FailureCause.OTHER,
    details: dict[str, Any] | None = None,
) -> None:
    """Mark a task failed and flagged with ``reason`` (it can be repeated). ``cause`` (and
    ``details``) is stored with it: the state machine reads it (``TaskFacts.failure``)."""
    now = utcnow()
    task.status = TaskStatus.FAILED
    task.ended_at = now
    task.flag_reason = reason
    # A failed task has no condition check: its check holds why it failed (a retry clears it).
    task.check = {
        "failure": {
            "cause": cause.value,
            "reason": reason,
            "at": now.isoformat(),
            **(details or {}),
        }
    }
    db.add(task)
    flag_session(session, f"task {task.number}: {reason}")
    db.add(session)
    audit.log(
        db,
        actor=actor,
        action="task.flag",
        about=task,
        details={
            "task": task.number,
            "position": session.position,
            "reason": reason,
            "cause": cause.value,
        },
    )
    db.flush()


def mark_stopped_after_lost_link(db: Session, *, session_id: int, actor: str) -> None:
    """The experimenter stopped the robot after a task's link dropped: the robot's late report
    of that crossing must not complete the task any more (it failed ``stopped`` now)."""
    for task in tasks_of(db=db, session_id=session_id):
        if failure_of(task) == FailureCause.LINK_LOST:
            check = dict(task.check or {})
            check["failure"] = {
                **check.get("failure", {}),
                "cause": FailureCause.STOPPED.value,
                "stopped_by": actor,
            }
            task.check = check
            db.add(task)


def flag_session(session: StudySession, reason: str) -> None:
    reasons = [r for r in (session.flag_reason or "").split("\n") if r]
    if reason not in reasons:
        reasons.append(reason)
    session.flag_reason = "\n".join(reasons)[:1000]


def _interrupt_drive(db: Session, session_id: int, why: str) -> None:
    """Mark the session's go_to still on its way as interrupted (the robot was stopped)."""
    for task in tasks_of(db=db, session_id=session_id):
        command = last_go_to(db=db, task_id=task.id or 0)
        if command is not None and command.ok and not (command.ack or {}).get("arrived_at"):
            command.ok = False
            command.ack = {**(command.ack or {}), "stopped": why}
            db.add(command)


def _stop_robot(
    *, db: Session, link: RobotLink, session: StudySession, reason: str, actor: str, why: str
) -> list[Task]:
    """Stop the robot for ``session``: the stop command, the running task failed, the drive
    interrupted. The running tasks that were failed."""
    assert session.id is not None
    running = [t for t in tasks_of(db=db, session_id=session.id) if t.status == TaskStatus.RUNNING]
    try:
        send(
            db=db,
            link=link,
            kind="stop",
            payload={"reason": reason},
            call=link.client.stop,
            session_id=session.id,
            task_id=running[0].id if running else None,
        )
    finally:
        # Whatever the robot answered, the app stops collecting and waiting.
        if running:
            link.end_task()
        for task in running:
            fail_task(
                db, task=task, session=session, reason=why, actor=actor, cause=FailureCause.STOPPED
            )
        mark_stopped_after_lost_link(db, session_id=session.id, actor=actor)
        _interrupt_drive(db, session.id, why)
    return running


def stop(
    *, db: Session, link: RobotLink, session_id: int, actor: str, reason: str = ""
) -> StudySession:
    """Stop the robot; a running task fails and is flagged (repeat it or abort)."""
    session = session_of(db, session_id)
    check_allowed(db=db, link=link, session=session, step=StepName.STOP)
    reason = reason.strip()
    why = f"stopped by {actor}" + (f": {reason}" if reason else "")
    _stop_robot(db=db, link=link, session=session, reason=reason, actor=actor, why=why)
    audit.log(
        db,
        actor=actor,
        action="robot.stop",
        about=session,
        details={"position": session.position, "reason": reason},
    )
    db.flush()
    return session


def retry_task(
    *, db: Session, link: RobotLink, session_id: int, task_number: int, actor: str
) -> Task:
    """Repeat a failed task: its partial telemetry is dropped and the robot sent back."""
    session = session_of(db, session_id)
    task = task_of(db, session_id, task_number)
    check_allowed(
        db=db, link=link, session=session, step=StepName.RETRY_TASK, task_number=task_number
    )
    if not link.connected:
        raise RobotUnavailableError("retry: the robot controller is not connected")
    old_reason = task.flag_reason
    db.exec(delete(TelemetrySample).where(col(TelemetrySample.task_id) == task.id))
    db.exec(delete(CrossingMetrics).where(col(CrossingMetrics.task_id) == task.id))
    task.status = TaskStatus.PENDING
    task.started_at = None
    task.ended_at = None
    task.condition_shown = None
    task.check = None
    task.flag_reason = None
    db.add(task)
    audit.log(
        db,
        actor=actor,
        action="task.retry",
        about=task,
        details={"task": task.number, "position": session.position, "previous_flag": old_reason},
    )
    db.flush()
    send_robot_for(db=db, link=link, session=session, task=task, actor=actor)
    return task


def save_note(
    *, db: Session, link: RobotLink, session_id: int, actor: str, note: str | None = None
) -> Any:
    """Save (or replace) the session's interview note."""
    session = session_of(db, session_id)
    check_allowed(db=db, link=link, session=session, step=StepName.SAVE_NOTE)
    return questionnaires.save_session_note(
        db=db, session_id=session_id, text=note or "", author=actor
    )


def finish_session(
    *, db: Session, link: RobotLink, session_id: int, actor: str, note: str | None = None
) -> StudySession:
    """Close a session after its questionnaire and interview note."""
    session = session_of(db, session_id)
    check_allowed(db=db, link=link, session=session, step=StepName.FINISH_SESSION)
    participant = participant_of(db, session.participant_id)
    if note and note.strip():
        questionnaires.save_session_note(db=db, session_id=session_id, text=note, author=actor)
    existing = [
        n
        for n in questionnaires.notes_of(db=db, participant_id=participant.id or 0)
        if n.session_id == session_id and n.kind == "session"
    ]
    if not existing:
        raise StepRefusedError(
            f"Session {session.position} cannot be finished without the interview note "
            "(write what the participant said, or 'no comment')."
        )
    session.status = SessionStatus.COMPLETED
    session.ended_at = utcnow()
    db.add(session)
    audit.log(
        db,
        actor=actor,
        action="session.complete",
        about=session,
        details={"participant": participant.code, "position": session.position},
    )
    db.flush()
    return session


def abort_session(
    *, db: Session, link: RobotLink, session_id: int, reason: str, actor: str
) -> StudySession:
    """Give up a session, stopping the robot if it runs; its questionnaire link is withdrawn."""
    reason = reason.strip()
    if not reason:
        raise StepRefusedError("Aborting a session needs a reason.")
    session = session_of(db, session_id)
    check_allowed(db=db, link=link, session=session, step=StepName.ABORT_SESSION)
    participant = participant_of(db, session.participant_id)
    if session.status == SessionStatus.RUNNING:
        # A robot that cannot be reached must not block the abort (the attempt is recorded).
        with contextlib.suppress(RobotUnavailableError):
            _stop_robot(
                db=db,
                link=link,
                session=session,
                reason=reason,
                actor=actor,
                why=f"aborted: {reason}",
            )
    session.status = SessionStatus.ABORTED
    session.ended_at = utcnow()
    flag_session(session, f"aborted: {reason}")
    db.add(session)
    audit.log(
        db,
        actor=actor,
        action="session.abort",
        about=session,
        details={"participant": participant.code, "position": session.position, "reason": reason},
    )
    db.flush()
    return session


def rerun_session(
    *, db: Session, link: RobotLink, session_id: int, actor: str, reason: str = ""
) -> StudySession:
    """Run an aborted session again: a new attempt, same position and condition (audited)."""
    session = session_of(db, session_id)
    check_allowed(db=db, link=link, session=session, step=StepName.RERUN_SESSION)
    return participants.rerun_session(db=db, session=session, reason=reason, actor=actor)


def complete_participant(
    *, db: Session, participant_id: int, actor: str, final_interview: str | None = None
) -> Participant:
    """After the last session: store the final interview, mark the participant completed."""
    participant = participant_of(db, participant_id)
    if participant.status in (ParticipantStatus.EXCLUDED, ParticipantStatus.WITHDRAWN):
        raise StepRefusedError(f"Participant {participant.code} is {participant.status.value}.")
    if participant.status == ParticipantStatus.COMPLETED:
        raise StepRefusedError(f"Participant {participant.code} has already completed the study.")
    open_sessions = [
        s
        for s in participants.current_sessions_of(db=db, participant_id=participant_id)
        if s.status != SessionStatus.COMPLETED
    ]
    if open_sessions:
        raise StepRefusedError(
            "The final interview comes after the last session; "
            + ", ".join(f"session {s.position} is {s.status}" for s in open_sessions)
            + "."
        )
    if final_interview and final_interview.strip():
        questionnaires.save_final_interview(
            db=db, participant_id=participant_id, text=final_interview, author=actor
        )
    notes = questionnaires.notes_of(db=db, participant_id=participant_id)
    if not any(n.kind == "final" for n in notes):
        raise StepRefusedError("Write the final interview before completing the participant.")
    participant.status = ParticipantStatus.COMPLETED
    participant.completed_at = utcnow()
    db.add(participant)
    audit.log(
        db,
        actor=actor,
        action="participant.complete",
        about=participant,
        details={"code": participant.code},
    )
    db.flush()
    return participant


def stop_live_sessions(
    *, db: Session, link: RobotLink, participant_id: int, reason: str, actor: str
) -> None:
    """Abort every live session of a participant (before an exclusion or a withdrawal)."""
    for session in participants.sessions_of(db=db, participant_id=participant_id):
        if session.status in machine.LIVE:
            abort_session(db=db, link=link, session_id=session.id or 0, reason=reason, actor=actor)


def exclude_participant(
    *, db: Session, link: RobotLink, participant_id: int, reason: str, actor: str
) -> Participant:
    """Exclude a participant (their order goes to the next enrolled); a live session is aborted."""
    participant_of(db, participant_id)
    stop_live_sessions(
        db=db,
        link=link,
        participant_id=participant_id,
        reason=f"participant excluded: {reason.strip()}",
        actor=actor,
    )
    return participants.exclude(db=db, participant_id=participant_id, reason=reason, actor=actor)


def withdraw_participant(
    *,
    db: Session,
    link: RobotLink,
    participant_id: int,
    keep_data: bool,
    reason: str,
    actor: str,
) -> Participant:
    """The participant withdraws: a live session is aborted (the robot stopped), their order
    goes to the next enrolled, their data kept or deleted as they chose."""
    participant_of(db, participant_id)
    stop_live_sessions(
        db=db,
        link=link,
        participant_id=participant_id,
        reason="participant withdrew" + (f": {reason.strip()}" if reason.strip() else ""),
        actor=actor,
    )
    return participants.withdraw(
        db=db, participant_id=participant_id, keep_data=keep_data, reason=reason, actor=actor
    )


def delete_participant(*, db: Session, link: RobotLink, participant_id: int, actor: str) -> str:
    """Delete a participant with all their data (a live session is aborted first)."""
    participant_of(db, participant_id)
    stop_live_sessions(
        db=db,
        link=link,
        participant_id=participant_id,
        reason="participant deleted",
        actor=actor,
    )
    db.flush()
    return participants.delete_participant(db=db, participant_id=participant_id, actor=actor)


# ----------------------------------------------------------------------------- the table


# The function that runs each session step; `run_step` gives each the inputs it names.
RUNNERS: dict[StepName, Callable[..., Any]] = {
    StepName.START_SESSION: start_session,
    StepName.SEND_ROBOT: send_robot,
    StepName.START_TASK: start_task,
    StepName.RETRY_TASK: retry_task,
    StepName.STOP: stop,
    StepName.SAVE_NOTE: save_note,
    StepName.FINISH_SESSION: finish_session,
    StepName.ABORT_SESSION: abort_session,
    StepName.RERUN_SESSION: rerun_session,
}
_TAKES: dict[StepName, frozenset[str]] = {
    name: frozenset(inspect.signature(function).parameters) for name, function in RUNNERS.items()
}


def run_step(
    *,
    db: Session,
    link: RobotLink,
    step: StepName,
    session_id: int,
    task_number: int | None,
    actor: str,
    inputs: StepInputs,
) -> Any:
    """Run the step called ``step`` (the JSON routes and the dashboard forms both come here)."""
    if step not in RUNNERS:
        raise StepRefusedError(f"{step.value.replace('_', ' ')} is not a session step.")
    offered: dict[str, Any] = {
        "db": db,
        "link": link,
        "session_id": session_id,
        "actor": actor,
        "task_number": task_number or 0,
        **{f.name: getattr(inputs, f.name) for f in fields(inputs)},
    }
    return RUNNERS[step](**{k: v for k, v in offered.items() if k in _TAKES[step]})


def committed(*, db: Session, link: RobotLink, session_id: int | None, work: Callable[[], T]) -> T:
    """Run ``work`` under the robot lock and commit it; a refusal rolls back, a robot that did
    not answer keeps the record of the attempt. Dashboards are told either way."""
    with link.lock:
        try:
            result = work()
        except RobotUnavailableError:
            db.commit()
            link.notify_session(session_id)
            raise
        except Exception:
            db.rollback()
            raise
        db.commit()
    link.notify_session(session_id)
    return result
