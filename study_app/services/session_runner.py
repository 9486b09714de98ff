"""Running a study session step by step: the state machine behind the dashboard.

A session of the paper's procedure (Sec. 5.2.4), with every step stored on the server so a
closed browser comes back to where it was::

    pending --start--> running: the condition is sent to the robot and acknowledged; the robot
                       goes to the top of task 1's aisle
    running: for each task, in order
        send robot (automatic)  -> the robot reports ``arrived`` at the task's place
        start task (experimenter, participant ready) -> telemetry ... ``task_done``
        -> telemetry + crossing metrics stored, condition checked, task flagged if needed
        -> the robot goes to the top of the next task's aisle
    running --last task done--> questionnaire: the link (and QR code) is made
    questionnaire --participant submits--> interview (``questionnaire.submit`` moves it)
    interview --finish (with the interview note)--> completed
    after the last session: final interview -> participant completed

A step asked for out of order is refused with `StepRefusedError` (the API answers 409) and a
message that says what has to happen first. Steps that talk to the robot are coroutines and
must be called with ``link.lock`` held; the caller commits (``run_step`` in the API does both).
"""

from __future__ import annotations

import functools
import logging
import secrets
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from sqlmodel import Session, col, delete, select

from study_app.models import (
    CrossingMetrics,
    Participant,
    RobotCommand,
    Study,
    StudySession,
    Task,
    TelemetrySample,
    utcnow,
)
from study_app.protocol import Protocol
from study_app.robot.link.interface import RobotEvent, TaskSpec
from study_app.robot.types import Condition
from study_app.services import audit, participants
from study_app.services import questionnaire as questionnaires
from study_app.services.studies import protocol_of

if TYPE_CHECKING:
    from study_app.services.robot_link import RobotLink

ROBOT_FACTORS = ("rotation", "slide")
logger = logging.getLogger(__name__)


class StepRefusedError(ValueError):
    """A step that cannot be taken now; the message says what must happen first."""


class NotFoundError(LookupError):
    """No such session, task or participant."""


# ----------------------------------------------------------------------------- lookups


def _session(db: Session, session_id: int) -> StudySession:
    session = db.get(StudySession, session_id)
    if session is None:
        raise NotFoundError(f"no study session with id {session_id}")
    return session


def _participant(db: Session, participant_id: int) -> Participant:
    participant = db.get(Participant, participant_id)
    if participant is None:
        raise NotFoundError(f"no participant with id {participant_id}")
    return participant


def _study(db: Session, participant: Participant) -> Study:
    study = db.get(Study, participant.study_id)
    if study is None:  # pragma: no cover - foreign key
        raise NotFoundError(f"participant {participant.id} has no study")
    return study


def tasks_of(*, db: Session, session_id: int) -> list[Task]:
    statement = select(Task).where(Task.session_id == session_id).order_by(col(Task.number))
    return list(db.exec(statement))


def _task(db: Session, session_id: int, number: int) -> Task:
    for task in tasks_of(db=db, session_id=session_id):
        if task.number == number:
            return task
    raise NotFoundError(f"session {session_id} has no task {number}")


def _place_of(protocol: Protocol, number: int) -> str:
    for task in protocol.session.tasks:
        if task.number == number:
            return task.robot_waits_at
    raise NotFoundError(f"the protocol has no task {number}")


def robot_condition(session: StudySession) -> Condition:
    """The robot's switches for a session's condition levels."""
    levels = session.condition_levels
    missing = [f for f in ROBOT_FACTORS if f not in levels]
    if missing:
        raise StepRefusedError(
            f"the session's condition {levels} does not name the robot's switches "
            f"{', '.join(missing)}; the robot only knows rotation and slide"
        )
    return Condition(rotation=levels["rotation"] == "on", slide=levels["slide"] == "on")


def task_ref(task: Task) -> str:
    """The id the robot echoes in every event of a task."""
    return f"task-{task.id}"


def _task_id_of_ref(ref: Any) -> int | None:
    if isinstance(ref, str) and ref.startswith("task-") and ref[5:].isdigit():
        return int(ref[5:])
    return None


def last_go_to(*, db: Session, task_id: int) -> RobotCommand | None:
    """The latest ``go_to`` sent for a task (where the robot waits before it)."""
    statement = (
        select(RobotCommand)
        .where(RobotCommand.task_id == task_id, RobotCommand.kind == "go_to")
        .order_by(col(RobotCommand.id).desc())
    )
    return db.exec(statement).first()


def robot_arrived(command: RobotCommand | None) -> bool:
    return bool(command and command.ok and (command.ack or {}).get("arrived_at"))


def running_session(*, db: Session, study_id: int) -> StudySession | None:
    """The session that has the robot (status running), if any."""
    statement = (
        select(StudySession)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .where(Participant.study_id == study_id, StudySession.status == "running")
    )
    return db.exec(statement).first()


# ----------------------------------------------------------------------------- the next step


@dataclass(frozen=True)
class NextStep:
    """What the experimenter can do (``action``) or is waiting for (``waiting``) now."""

    action: str | None
    waiting: str | None
    task_number: int | None
    message: str


def next_step(*, db: Session, session: StudySession, robot_connected: bool = True) -> NextStep:
    """The one thing to do next in ``session`` (the dashboard shows it as the big button)."""
    assert session.id is not None
    participant = _participant(db, session.participant_id)
    n_sessions = len(participants.sessions_of(db=db, participant_id=participant.id or 0))
    if participant.status == "excluded":
        return NextStep(None, None, None, "The participant is excluded; nothing more to run.")
    if session.status == "pending":
        blocker = _start_blocker(db, session, participant)
        if blocker:
            return NextStep(None, "previous", None, blocker)
        return NextStep(
            "start_session",
            None,
            None,
            f"Start session {session.position} of {n_sessions}: "
            "the condition is sent to the robot.",
        )
    if session.status == "running":
        tasks = tasks_of(db=db, session_id=session.id)
        for task in tasks:
            if task.status == "done":
                continue
            if task.status == "failed":
                return NextStep(
                    "retry_task",
                    None,
                    task.number,
                    f"Task {task.number} failed ({task.flag_reason or 'no reason'}). Repeat it, "
                    "or abort the session.",
                )
            if task.status == "running":
                return NextStep(
                    "stop",
                    "crossing",
                    task.number,
                    f"Task {task.number} is running: the participant crosses the robot in the "
                    f"{task.aisle} aisle.",
                )
            command = last_go_to(db=db, task_id=task.id or 0)
            if command is None or not command.ok:
                return NextStep(
                    "send_robot",
                    None,
                    task.number,
                    f"Send the robot to the top of the {task.aisle} aisle for task {task.number}.",
                )
            if not robot_arrived(command):
                place = command.payload.get("place")
                return NextStep(
                    "send_robot",
                    "robot",
                    task.number,
                    f"The robot is on its way to {place} for task {task.number}.",
                )
            if not robot_connected:
                return NextStep(
                    None, "connection", task.number, "Waiting for the robot connection."
                )
            return NextStep(
                "start_task",
                None,
                task.number,
                f"The robot waits at the top of the {task.aisle} aisle. Give the participant "
                f"the shopping list of task {task.number}, then start the task.",
            )
        return NextStep(None, "robot", None, "Waiting for the robot to report the last task.")
    if session.status == "questionnaire":
        return NextStep(
            None,
            "questionnaire",
            None,
            "Hand the participant the tablet: the questionnaire is open (link and QR code below).",
        )
    if session.status == "interview":
        return NextStep(
            "finish_session",
            None,
            None,
            "Questionnaire submitted. Ask the interview question, write the note, finish.",
        )
    if session.status == "completed":
        later = [
            s
            for s in participants.sessions_of(db=db, participant_id=participant.id or 0)
            if s.position > session.position and s.status == "pending"
        ]
        if later:
            return NextStep(None, None, None, f"Session done. Next: session {later[0].position}.")
        if participant.status != "completed":
            return NextStep(
                "final_interview",
                None,
                None,
                "All sessions done. Hold the final interview and write it down.",
            )
        return NextStep(None, None, None, "The participant has completed the study.")
    return NextStep(None, None, None, f"The session was aborted: {session.flag_reason or ''}")


def _start_blocker(db: Session, session: StudySession, participant: Participant) -> str | None:
    for other in participants.sessions_of(db=db, participant_id=participant.id or 0):
        if other.position < session.position and other.status not in ("completed", "aborted"):
            return (
                f"session {session.position} cannot start: session {other.position} is not "
                f"finished yet ({other.status})"
            )
    running = running_session(db=db, study_id=participant.study_id)
    if running is not None and running.id != session.id:
        owner = db.get(Participant, running.participant_id)
        code = owner.code if owner else "?"
        return (
            f"session {session.position} cannot start: the robot is busy with session "
            f"{running.position} of participant {code}"
        )
    return None


# ----------------------------------------------------------------------------- steps


async def start_session(
    *, db: Session, link: RobotLink, session_id: int, actor: str
) -> StudySession:
    """Send the session's condition to the robot, then the robot to task 1's place."""
    session = _session(db, session_id)
    participant = _participant(db, session.participant_id)
    if participant.status in ("excluded", "completed"):
        raise StepRefusedError(
            f"session {session.position} cannot start: the participant is {participant.status}"
        )
    if session.status != "pending":
        raise StepRefusedError(
            f"session {session.position} cannot start: it is already {session.status}"
        )
    blocker = _start_blocker(db, session, participant)
    if blocker:
        raise StepRefusedError(blocker)
    condition = robot_condition(session)
    command = await link.send(
        db=db,
        kind="configure",
        payload={"condition": condition.to_dict()},
        call=lambda: link.client.configure(condition),
        session_id=session.id,
    )
    now = utcnow()
    session.status = "running"
    session.started_at = now
    session.robot_ack_at = command.acked_at
    db.add(session)
    if participant.status == "enrolled":
        participant.status = "active"
        db.add(participant)
    audit.record(
        db=db,
        actor=actor,
        action="session.start",
        target_type="study_session",
        target_id=session.id,
        study_id=participant.study_id,
        details={
            "participant": participant.code,
            "position": session.position,
            "condition": session.condition_label,
            "robot_command_id": command.id,
        },
    )
    db.flush()
    first = tasks_of(db=db, session_id=session_id)[0]
    await _send_robot_for(db=db, link=link, session=session, task=first, actor=actor)
    return session


async def _send_robot_for(
    *, db: Session, link: RobotLink, session: StudySession, task: Task, actor: str
) -> RobotCommand:
    participant = _participant(db, session.participant_id)
    place = _place_of(protocol_of(_study(db, participant)), task.number)
    command = await link.send(
        db=db,
        kind="go_to",
        payload={"place": place},
        call=lambda: link.client.go_to(place),
        session_id=session.id,
        task_id=task.id,
    )
    audit.record(
        db=db,
        actor=actor,
        action="robot.go_to",
        target_type="task",
        target_id=task.id,
        study_id=participant.study_id,
        details={"place": place, "task": task.number, "robot_command_id": command.id},
    )
    db.flush()
    return command


def _current_task(db: Session, session: StudySession) -> Task | None:
    for task in tasks_of(db=db, session_id=session.id or 0):
        if task.status != "done":
            return task
    return None


async def send_robot(
    *, db: Session, link: RobotLink, session_id: int, task_number: int, actor: str
) -> RobotCommand:
    """(Re)send the robot to the place of the session's current task."""
    session = _session(db, session_id)
    if session.status != "running":
        raise StepRefusedError(
            f"the robot can only be sent while the session runs (it is {session.status})"
        )
    task = _task(db, session_id, task_number)
    current = _current_task(db, session)
    if current is None or current.id != task.id:
        raise StepRefusedError(
            f"task {task_number} is not the current task"
            + (f" (task {current.number} is)" if current else " (all tasks are done)")
        )
    if task.status != "pending":
        raise StepRefusedError(f"task {task_number} is {task.status}; the robot stays where it is")
    return await _send_robot_for(db=db, link=link, session=session, task=task, actor=actor)


async def start_task(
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
    session = _session(db, session_id)
    if session.status != "running":
        raise StepRefusedError(
            f"task {task_number} cannot start: session {session.position} is {session.status}"
            + (" (start the session first)" if session.status == "pending" else "")
        )
    task = _task(db, session_id, task_number)
    for earlier in tasks_of(db=db, session_id=session_id):
        if earlier.number < task_number and earlier.status != "done":
            raise StepRefusedError(
                f"task {task_number} cannot start before task {earlier.number} is done "
                f"(it is {earlier.status})"
            )
    if task.status != "pending":
        raise StepRefusedError(f"task {task_number} cannot start: it is already {task.status}")
    command = last_go_to(db=db, task_id=task.id or 0)
    place = command.payload.get("place") if command else None
    if not robot_arrived(command):
        raise StepRefusedError(
            f"task {task_number} cannot start: the robot has not arrived at "
            f"{place or 'the top of the ' + task.aisle + ' aisle'} yet"
        )
    if link.active is not None:
        raise StepRefusedError(f"task {task_number} cannot start: another task is running")
    participant = _participant(db, session.participant_id)
    protocol = protocol_of(_study(db, participant))
    spec = TaskSpec(
        task_ref=task_ref(task),
        aisle=task.aisle,
        robot_waits_at=_place_of(protocol, task.number),
        pedestrian=pedestrian,
        faults=faults,
        seed=seed,
    )
    # Collect from before the command: a fast robot's first samples come with its reply.
    link.begin_task(task_ref=spec.task_ref, task_id=task.id or 0, session_id=session_id)
    try:
        command = await link.send(
            db=db,
            kind="start_task",
            payload=spec.to_dict(),
            call=lambda: link.client.start_task(spec),
            session_id=session_id,
            task_id=task.id,
        )
    except Exception:
        link.end_task()
        raise
    task.status = "running"
    task.started_at = utcnow()
    db.add(task)
    audit.record(
        db=db,
        actor=actor,
        action="task.start",
        target_type="task",
        target_id=task.id,
        study_id=participant.study_id,
        details={
            "participant": participant.code,
            "position": session.position,
            "task": task.number,
            "aisle": task.aisle,
            "simulated_pedestrian": pedestrian is not None,
            "faults": faults,
            "robot_command_id": command.id,
        },
    )
    db.flush()
    return task


def _fail_task(db: Session, *, task: Task, session: StudySession, reason: str, actor: str) -> None:
    participant = _participant(db, session.participant_id)
    task.status = "failed"
    task.ended_at = utcnow()
    task.flag_reason = reason
    db.add(task)
    _flag_session(session, f"task {task.number}: {reason}")
    db.add(session)
    audit.record(
        db=db,
        actor=actor,
        action="task.flag",
        target_type="task",
        target_id=task.id,
        study_id=participant.study_id,
        details={"task": task.number, "position": session.position, "reason": reason},
    )
    db.flush()


def _flag_session(session: StudySession, reason: str) -> None:
    reasons = [r for r in (session.flag_reason or "").split("\n") if r]
    if reason not in reasons:
        reasons.append(reason)
    session.flag_reason = "\n".join(reasons)[:1000]


async def stop(
    *, db: Session, link: RobotLink, session_id: int, actor: str, reason: str = ""
) -> StudySession:
    """Stop the robot; a running task fails and is flagged (repeat it or abort)."""
    session = _session(db, session_id)
    if session.status != "running":
        raise StepRefusedError(f"nothing to stop: session {session.position} is {session.status}")
    running = [t for t in tasks_of(db=db, session_id=session_id) if t.status == "running"]
    await link.send(
        db=db,
        kind="stop",
        payload={"reason": reason},
        call=link.client.stop,
        session_id=session_id,
        task_id=running[0].id if running else None,
    )
    for task in running:
        link.end_task()
        _fail_task(
            db,
            task=task,
            session=session,
            reason=f"stopped by {actor}" + (f": {reason.strip()}" if reason.strip() else ""),
            actor=actor,
        )
    participant = _participant(db, session.participant_id)
    audit.record(
        db=db,
        actor=actor,
        action="robot.stop",
        target_type="study_session",
        target_id=session.id,
        study_id=participant.study_id,
        details={"position": session.position, "reason": reason},
    )
    db.flush()
    return session


async def retry_task(
    *, db: Session, link: RobotLink, session_id: int, task_number: int, actor: str
) -> Task:
    """Repeat a failed task: its partial telemetry is dropped and the robot sent back."""
    session = _session(db, session_id)
    if session.status != "running":
        raise StepRefusedError(
            f"task {task_number} cannot be repeated: the session is {session.status}"
        )
    task = _task(db, session_id, task_number)
    if task.status != "failed":
        raise StepRefusedError(
            f"only a failed task can be repeated; task {task_number} is {task.status}"
        )
    if not link.connected:
        from study_app.services.robot_link import RobotUnavailableError

        raise RobotUnavailableError("retry: the robot controller is not connected")
    participant = _participant(db, session.participant_id)
    old_reason = task.flag_reason
    db.exec(delete(TelemetrySample).where(col(TelemetrySample.task_id) == task.id))
    db.exec(delete(CrossingMetrics).where(col(CrossingMetrics.task_id) == task.id))
    task.status = "pending"
    task.started_at = None
    task.ended_at = None
    task.condition_shown = None
    task.check = None
    task.flag_reason = None
    db.add(task)
    audit.record(
        db=db,
        actor=actor,
        action="task.retry",
        target_type="task",
        target_id=task.id,
        study_id=participant.study_id,
        details={"task": task.number, "position": session.position, "previous_flag": old_reason},
    )
    db.flush()
    await _send_robot_for(db=db, link=link, session=session, task=task, actor=actor)
    return task


def finish_session(
    *, db: Session, session_id: int, actor: str, note: str | None = None
) -> StudySession:
    """Close a session after its questionnaire and interview note."""
    session = _session(db, session_id)
    if session.status != "interview":
        hint = {
            "pending": "it has not started",
            "running": "its tasks are not done",
            "questionnaire": "the questionnaire is not submitted yet",
            "completed": "it is already completed",
            "aborted": "it was aborted",
        }.get(session.status, session.status)
        raise StepRefusedError(f"session {session.position} cannot be finished: {hint}")
    participant = _participant(db, session.participant_id)
    if note and note.strip():
        questionnaires.save_session_note(db=db, session_id=session_id, text=note, author=actor)
    existing = [
        n
        for n in questionnaires.notes_of(db=db, participant_id=participant.id or 0)
        if n.session_id == session_id and n.kind == "session"
    ]
    if not existing:
        raise StepRefusedError(
            f"session {session.position} cannot be finished without the interview note "
            "(write what the participant said, or 'no comment')"
        )
    session.status = "completed"
    session.ended_at = utcnow()
    db.add(session)
    audit.record(
        db=db,
        actor=actor,
        action="session.complete",
        target_type="study_session",
        target_id=session.id,
        study_id=participant.study_id,
        details={"participant": participant.code, "position": session.position},
    )
    db.flush()
    return session


def complete_participant(
    *, db: Session, participant_id: int, actor: str, final_interview: str | None = None
) -> Participant:
    """After the last session: store the final interview, mark the participant completed."""
    participant = _participant(db, participant_id)
    if participant.status == "excluded":
        raise StepRefusedError(f"participant {participant.code} is excluded")
    if participant.status == "completed":
        raise StepRefusedError(f"participant {participant.code} has already completed the study")
    open_sessions = [
        s
        for s in participants.sessions_of(db=db, participant_id=participant_id)
        if s.status != "completed"
    ]
    if open_sessions:
        raise StepRefusedError(
            "the final interview comes after the last session; "
            + ", ".join(f"session {s.position} is {s.status}" for s in open_sessions)
        )
    if final_interview and final_interview.strip():
        questionnaires.save_final_interview(
            db=db, participant_id=participant_id, text=final_interview, author=actor
        )
    notes = questionnaires.notes_of(db=db, participant_id=participant_id)
    if not any(n.kind == "final" for n in notes):
        raise StepRefusedError("write the final interview before completing the participant")
    participant.status = "completed"
    participant.completed_at = utcnow()
    db.add(participant)
    audit.record(
        db=db,
        actor=actor,
        action="participant.complete",
        target_type="participant",
        target_id=participant.id,
        study_id=participant.study_id,
        details={"code": participant.code},
    )
    db.flush()
    return participant


async def abort_session(
    *, db: Session, link: RobotLink, session_id: int, reason: str, actor: str
) -> StudySession:
    """Give up a session (stopping the robot if it runs); its questionnaire link is withdrawn."""
    reason = reason.strip()
    if not reason:
        raise StepRefusedError("aborting a session needs a reason")
    session = _session(db, session_id)
    if session.status in ("completed", "aborted"):
        raise StepRefusedError(f"session {session.position} is already {session.status}")
    participant = _participant(db, session.participant_id)
    if session.status == "running":
        running = [t for t in tasks_of(db=db, session_id=session_id) if t.status == "running"]
        if running:
            from study_app.services.robot_link import RobotUnavailableError

            try:
                await link.send(
                    db=db,
                    kind="stop",
                    payload={"reason": reason},
                    call=link.client.stop,
                    session_id=session_id,
                    task_id=running[0].id,
                )
            except RobotUnavailableError:
                pass  # recorded; a robot that cannot be reached must not block the abort
            finally:
                link.end_task()
            for task in running:
                _fail_task(db, task=task, session=session, reason=f"aborted: {reason}", actor=actor)
    session.status = "aborted"
    session.ended_at = utcnow()
    _flag_session(session, f"aborted: {reason}")
    db.add(session)
    audit.record(
        db=db,
        actor=actor,
        action="session.abort",
        target_type="study_session",
        target_id=session.id,
        study_id=participant.study_id,
        details={"participant": participant.code, "position": session.position, "reason": reason},
    )
    db.flush()
    return session


async def exclude_participant(
    *, db: Session, link: RobotLink, participant_id: int, reason: str, actor: str
) -> Participant:
    """Exclude a participant (their order goes to the next enrolled); a live session is aborted."""
    _participant(db, participant_id)
    for session in participants.sessions_of(db=db, participant_id=participant_id):
        if session.status in ("running", "questionnaire", "interview"):
            await abort_session(
                db=db,
                link=link,
                session_id=session.id or 0,
                reason=f"participant excluded: {reason.strip()}",
                actor=actor,
            )
    try:
        return participants.exclude(
            db=db, participant_id=participant_id, reason=reason, actor=actor
        )
    except participants.ParticipantError as exc:
        raise StepRefusedError(str(exc)) from exc


# ----------------------------------------------------------------------------- restart


async def recover_after_restart(*, link: RobotLink) -> list[int]:
    """Pick up running sessions after the app (re)started; the ids of the sessions resumed.

    A task that was running has lost its telemetry with the old process: it fails, flagged,
    and can be repeated. A running session's condition is sent to the robot again (before
    anything else), then the robot to the place of the session's current task.
    """
    resumed: list[int] = []
    with link.new_db() as db:
        sessions = db.exec(select(StudySession).where(StudySession.status == "running")).all()
        for session in sessions:
            for task in tasks_of(db=db, session_id=session.id or 0):
                if task.status == "running":
                    _fail_task(
                        db,
                        task=task,
                        session=session,
                        reason="the study app restarted during the task",
                        actor="system",
                    )
            db.commit()
            if not link.connected:
                continue
            try:
                condition = robot_condition(session)
                await link.send(
                    db=db,
                    kind="configure",
                    payload={"condition": condition.to_dict(), "reason": "app restart"},
                    call=functools.partial(link.client.configure, condition),
                    session_id=session.id,
                )
                current = _current_task(db, session)
                if current is not None and current.status == "pending":
                    await _send_robot_for(
                        db=db, link=link, session=session, task=current, actor="system"
                    )
            except Exception as exc:  # the dashboard shows what to do next
                from study_app.services.robot_link import RobotUnavailableError

                if not isinstance(exc, RobotUnavailableError | StepRefusedError):
                    raise
            db.commit()
            resumed.append(session.id or 0)
    return resumed


# ----------------------------------------------------------------------------- robot events


def complete_task(
    *,
    db: Session,
    task: Task,
    metrics: dict[str, Any],
    samples: list[dict[str, Any]],
    expected_samples: int | None = None,
) -> Task:
    """Store a finished task's telemetry and metrics, check the condition, flag if needed."""
    from study_app.robot.condition_check import check_condition
    from study_app.robot.types import CrossingMetrics as Metrics
    from study_app.robot.types import TelemetrySample as Sample

    session = _session(db, task.session_id)
    participant = _participant(db, session.participant_id)
    t0 = float(samples[0].get("t_s", 0.0)) if samples else 0.0
    for sample in samples:
        t_s = float(sample.get("t_s", 0.0)) - t0
        db.add(TelemetrySample(task_id=task.id or 0, t_s=t_s, data=sample))
    db.add(CrossingMetrics(task_id=task.id or 0, metrics=metrics))
    reasons: list[str] = []
    check: dict[str, Any]
    try:
        result = check_condition(
            condition=robot_condition(session),
            metrics=Metrics.from_dict(metrics),
            samples=[Sample.from_dict(s) for s in samples],
        )
        check = result.to_dict()
        reasons = list(result.reasons)
        shown: bool | None = result.shown
        flagged = result.flagged
    except (ValueError, KeyError, TypeError) as exc:
        check = {"shown": None, "sensing_ok": None, "flagged": True, "error": str(exc)}
        reasons = [f"the telemetry could not be checked: {exc}"]
        shown = None
        flagged = True
    if expected_samples is not None and expected_samples != len(samples):
        check["samples_expected"] = expected_samples
        check["samples_stored"] = len(samples)
        if len(samples) < expected_samples:
            reasons.append(f"only {len(samples)} of {expected_samples} telemetry samples arrived")
            flagged = True
    task.status = "done"
    task.ended_at = utcnow()
    task.condition_shown = shown
    task.check = check
    task.flag_reason = "; ".join(reasons)[:1000] if flagged else None
    db.add(task)
    audit.record(
        db=db,
        actor="robot",
        action="task.done",
        target_type="task",
        target_id=task.id,
        study_id=participant.study_id,
        details={
            "task": task.number,
            "position": session.position,
            "samples": len(samples),
            "condition_shown": shown,
            "sensing_ok": check.get("sensing_ok"),
        },
    )
    if flagged:
        _flag_session(session, f"task {task.number}: {task.flag_reason}")
        db.add(session)
        audit.record(
            db=db,
            actor="robot",
            action="task.flag",
            target_type="task",
            target_id=task.id,
            study_id=participant.study_id,
            details={"task": task.number, "position": session.position, "reasons": reasons},
        )
    remaining = [t for t in tasks_of(db=db, session_id=session.id or 0) if t.status != "done"]
    if not remaining:
        session.status = "questionnaire"
        db.add(session)
        db.flush()
        # The seed fixes the item order; 31 bits fit the column on every database.
        questionnaires.create_link(
            db=db, session_id=session.id or 0, seed=secrets.randbits(31), actor="robot"
        )
        audit.record(
            db=db,
            actor="robot",
            action="session.questionnaire",
            target_type="study_session",
            target_id=session.id,
            study_id=participant.study_id,
            details={"position": session.position},
        )
    db.flush()
    return task


async def handle_robot_event(*, link: RobotLink, event: RobotEvent) -> None:
    """Act on one robot event (called by the link with its lock held)."""
    kind = event.kind
    payload = event.payload
    if kind == "arrived":
        link.place = payload.get("place")
        with link.new_db() as db:
            _record_arrival(db, payload)
            db.commit()
        link.notify_session(None)
        return
    if kind == "task_done":
        await _on_task_done(link, payload)
        return
    if kind == "fault":
        message = f"robot fault: {payload.get('message', '?')}"
        if payload.get("task_ref"):
            _fail_active(link, payload.get("task_ref"), message)
        else:
            with link.new_db() as db:
                _record_go_to_fault(db, message)
                db.commit()
            link.notify_session(None)
        return
    if kind == "connection_lost":
        link.mark_connection(lost=True)
        ref = link.active.task_ref if link.active else payload.get("task_ref")
        if ref:
            _fail_active(link, ref, "the connection to the robot was lost during the task")
        _audit_link_event(link, "robot.connection_lost", payload)
        return
    if kind == "connection_restored":
        link.mark_connection(lost=False)
        _audit_link_event(link, "robot.connection_restored", payload)
        link.notify_session(None)
        return
    if kind == "stopped" and payload.get("task_ref") and link.active is not None:
        _fail_active(link, payload.get("task_ref"), "the robot stopped the task")


def _record_arrival(db: Session, payload: dict[str, Any]) -> None:
    place = payload.get("place")
    statement = (
        select(RobotCommand)
        .where(RobotCommand.kind == "go_to")
        .order_by(col(RobotCommand.id).desc())
        .limit(1)
    )
    command = db.exec(statement).first()
    if command is None or (command.payload or {}).get("place") != place:
        return
    ack = dict(command.ack or {})
    if ack.get("arrived_at"):
        return
    if not command.ok and "fault" not in ack:
        return  # never acknowledged: this arrival belongs to no command of ours
    command.ok = True  # a fault reported on the way did not stop it
    ack["arrived_at"] = utcnow().isoformat()
    ack["arrived_pose"] = payload.get("pose")
    command.ack = ack
    db.add(command)


def _record_go_to_fault(db: Session, message: str) -> None:
    # A go_to the robot gave up on: the dashboard offers to send the robot again.
    statement = (
        select(RobotCommand)
        .where(RobotCommand.kind == "go_to", col(RobotCommand.ok).is_(True))
        .order_by(col(RobotCommand.id).desc())
        .limit(1)
    )
    command = db.exec(statement).first()
    if command is None or (command.ack or {}).get("arrived_at"):
        return
    command.ok = False
    command.ack = {**(command.ack or {}), "fault": message}
    db.add(command)


def _audit_link_event(link: RobotLink, action: str, payload: dict[str, Any]) -> None:
    with link.new_db() as db:
        study = db.exec(select(Study).order_by(col(Study.id).desc())).first()
        audit.record(
            db=db,
            actor="robot",
            action=action,
            target_type="robot",
            target_id=None,
            study_id=study.id if study else None,
            details={k: v for k, v in payload.items() if k in ("url", "reason", "downtime_s")},
        )
        db.commit()


def _fail_active_in(db: Session, task_id: int, reason: str) -> None:
    task = db.get(Task, task_id)
    if task is None or task.status != "running":
        return
    _fail_task(db, task=task, session=_session(db, task.session_id), reason=reason, actor="robot")
    db.commit()


def _fail_active(link: RobotLink, ref: Any, reason: str) -> None:
    task_id = _task_id_of_ref(ref)
    if task_id is None:
        return
    if link.active is not None and link.active.task_id == task_id:
        link.end_task()
    with link.new_db() as db:
        task = db.get(Task, task_id)
        if task is None or task.status != "running":
            return
        session = _session(db, task.session_id)
        _fail_task(db, task=task, session=session, reason=reason, actor="robot")
        db.commit()
        link.notify_session(session.id)


async def _on_task_done(link: RobotLink, payload: dict[str, Any]) -> None:
    task_id = _task_id_of_ref(payload.get("task_ref"))
    if task_id is None:
        return
    samples = link.end_task() if link.active and link.active.task_id == task_id else []
    expected = payload.get("samples") if isinstance(payload.get("samples"), int) else None
    if isinstance(payload.get("samples"), list):
        samples = list(payload["samples"])
        expected = len(samples)
    with link.new_db() as db:
        task = db.get(Task, task_id)
        if task is None or task.status != "running":
            return  # stopped or failed meanwhile: the late report is not this task's result
        try:
            complete_task(
                db=db,
                task=task,
                metrics=dict(payload.get("metrics") or {}),
                samples=samples,
                expected_samples=expected,
            )
            db.commit()
        except Exception as exc:
            # Never leave a task "running" for ever: fail it, with the reason, so it can be
            # repeated; the error itself goes to the log.
            db.rollback()
            logger.exception("storing the result of task %s failed", task_id)
            _fail_active_in(db, task_id, f"its result could not be stored ({type(exc).__name__})")
            link.notify_session(None)
            return
        session = _session(db, task.session_id)
        link.notify_session(session.id)
        following = _current_task(db, session) if session.status == "running" else None
        if following is None:
            return
        try:
            await _send_robot_for(db=db, link=link, session=session, task=following, actor="robot")
        except Exception as exc:  # shown on the dashboard as "send the robot"
            from study_app.services.robot_link import RobotUnavailableError

            if not isinstance(exc, RobotUnavailableError):
                raise
        db.commit()
        link.notify_session(session.id)
