"""Reading a session's stored rows into the state machine's `SessionFacts`, and the lookups the
steps share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlmodel import Session, col, select

from study_app.models import (
    Participant,
    QuestionnaireResponse,
    RobotCommand,
    Study,
    StudySession,
    Task,
)
from study_app.protocol import Protocol
from study_app.services import participants
from study_app.services import questionnaire as questionnaires
from study_app.services.sessions.errors import NotFoundError
from study_app.services.sessions.machine import FailureCause, SessionFacts, TaskFacts
from study_app.services.studies import protocol_of
from study_app.statuses import RobotLeg, SessionStatus, TaskStatus

GO_TO = "go_to"


def session_of(db: Session, session_id: int) -> StudySession:
    session = db.get(StudySession, session_id)
    if session is None:
        raise NotFoundError(f"no study session with id {session_id}")
    return session


def participant_of(db: Session, participant_id: int) -> Participant:
    participant = db.get(Participant, participant_id)
    if participant is None:
        raise NotFoundError(f"no participant with id {participant_id}")
    return participant


def study_of(db: Session, participant: Participant) -> Study:
    study = db.get(Study, participant.study_id)
    if study is None:  # pragma: no cover - foreign key
        raise NotFoundError(f"participant {participant.id} has no study")
    return study


def tasks_of(*, db: Session, session_id: int) -> list[Task]:
    statement = select(Task).where(Task.session_id == session_id).order_by(col(Task.number))
    return list(db.exec(statement))


def task_of(db: Session, session_id: int, number: int) -> Task:
    for task in tasks_of(db=db, session_id=session_id):
        if task.number == number:
            return task
    raise NotFoundError(f"session {session_id} has no task {number}")


def place_of(protocol: Protocol, number: int) -> str:
    for task in protocol.session.tasks:
        if task.number == number:
            return task.robot_waits_at
    raise NotFoundError(f"the protocol has no task {number}")


def last_go_to(*, db: Session, task_id: int) -> RobotCommand | None:
    """The latest ``go_to`` the robot accepted for a task (refused attempts do not move it)."""
    statement = (
        select(RobotCommand)
        .where(
            RobotCommand.task_id == task_id,
            RobotCommand.kind == GO_TO,
            col(RobotCommand.acked_at).is_not(None),
        )
        .order_by(col(RobotCommand.id).desc())
    )
    return db.exec(statement).first()


def last_go_tos(*, db: Session, task_ids: list[int]) -> dict[int, RobotCommand]:
    """`last_go_to` of several tasks in one query: task id -> its latest accepted ``go_to``
    (a task the robot was never sent to is missing)."""
    if not task_ids:
        return {}
    statement = (
        select(RobotCommand)
        .where(
            col(RobotCommand.task_id).in_(task_ids),
            RobotCommand.kind == GO_TO,
            col(RobotCommand.acked_at).is_not(None),
        )
        .order_by(col(RobotCommand.id).desc())
    )
    latest: dict[int, RobotCommand] = {}
    for command in db.exec(statement):
        if command.task_id is not None:
            latest.setdefault(command.task_id, command)
    return latest


def leg_of(command: RobotCommand | None) -> RobotLeg:
    """Where the robot is on its way to a task's place, from that task's latest ``go_to``."""
    if command is None:
        return RobotLeg.NOT_SENT
    ack: dict[str, Any] = command.ack or {}
    if ack.get("left_at"):
        return RobotLeg.INTERRUPTED  # it arrived, then drove a crossing: send it again
    if ack.get("arrived_at"):
        return RobotLeg.ARRIVED
    if not command.ok:
        return RobotLeg.INTERRUPTED  # stopped or faulted on the way
    return RobotLeg.ON_ITS_WAY


def failure_of(task: Task) -> FailureCause | None:
    """Why a failed task failed (stored by `runner.fail_task`); None unless it is failed.
    A failure stored before causes were kept counts as ``other``."""
    if task.status != TaskStatus.FAILED:
        return None
    cause = ((task.check or {}).get("failure") or {}).get("cause")
    try:
        return FailureCause(str(cause))
    except ValueError:
        return FailureCause.OTHER


def robot_arrived(command: RobotCommand | None) -> bool:
    return leg_of(command) == RobotLeg.ARRIVED


def running_session(*, db: Session, study_id: int) -> StudySession | None:
    """The session that has the robot (status running), if any."""
    statement = (
        select(StudySession)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .where(Participant.study_id == study_id, StudySession.status == SessionStatus.RUNNING)
    )
    return db.exec(statement).first()


@dataclass(frozen=True)
class SessionRows:
    """The stored rows a session's state is made of, read once.

    The state machine's facts and the session page both need them; read separately, one
    look at a session ran each query two or three times (24 statements, ~14 ms, 65 times per
    rehearsed participant).
    """

    session: StudySession
    participant: Participant
    protocol: Protocol
    attempts: list[StudySession]  # every attempt of every position, in order
    tasks: list[Task]  # in task order
    go_tos: dict[int, RobotCommand]  # task id -> its latest accepted go_to
    response: QuestionnaireResponse | None
    running: StudySession | None  # the session that has the robot, if any

    @property
    def siblings(self) -> list[StudySession]:
        """The participant's sessions, the latest attempt of each position."""
        return participants.latest_attempts(self.attempts)

    @property
    def rerun(self) -> StudySession | None:
        """The new attempt made of this session, if it was run again."""
        return next((s for s in self.attempts if s.rerun_of_id == self.session.id), None)


def read_rows(*, db: Session, session: StudySession) -> SessionRows:
    """The rows of ``session`` as stored now (one query per table)."""
    assert session.id is not None
    participant = participant_of(db, session.participant_id)
    tasks = tasks_of(db=db, session_id=session.id)
    return SessionRows(
        session=session,
        participant=participant,
        protocol=protocol_of(study_of(db, participant)),
        attempts=participants.sessions_of(db=db, participant_id=participant.id or 0),
        tasks=tasks,
        go_tos=last_go_tos(db=db, task_ids=[t.id for t in tasks if t.id is not None]),
        response=questionnaires.response_for_session(db=db, session_id=session.id),
        running=running_session(db=db, study_id=participant.study_id),
    )


def load_facts(*, db: Session, session: StudySession, robot_connected: bool = True) -> SessionFacts:
    """The state machine's view of ``session`` as stored now."""
    return facts_of(db=db, rows=read_rows(db=db, session=session), robot_connected=robot_connected)


def facts_of(*, db: Session, rows: SessionRows, robot_connected: bool) -> SessionFacts:
    """The state machine's view of the rows read by `read_rows` (``db`` only names the
    participant whose session has the robot, when that is another one)."""
    session, participant = rows.session, rows.participant
    siblings = rows.siblings
    rerun = rows.rerun
    tasks = tuple(
        TaskFacts(
            number=task.number,
            aisle=task.aisle,
            place=place_of(rows.protocol, task.number),
            status=task.status,
            leg=leg_of(rows.go_tos.get(task.id or 0)),
            flag_reason=task.flag_reason,
            failure=failure_of(task),
        )
        for task in rows.tasks
    )
    busy: tuple[str, int] | None = None
    running = rows.running
    if running is not None and running.id != session.id:
        owner = db.get(Participant, running.participant_id)
        busy = (owner.code if owner else "?", running.position)
    response = rows.response
    later = [s for s in siblings if s.position > session.position and s.status == "pending"]
    return SessionFacts(
        position=session.position,
        n_sessions=len(siblings),
        status=SessionStatus(session.status),
        participant_code=participant.code,
        participant_status=participant.status,
        tasks=tasks,
        earlier_open=tuple(
            (s.position, SessionStatus(s.status))
            for s in siblings
            if s.position < session.position
            and s.status not in (SessionStatus.COMPLETED, SessionStatus.ABORTED)
        ),
        robot_busy_with=busy,
        robot_connected=robot_connected,
        questionnaire=None if response is None else response.status,
        later_pending=later[0].position if later else None,
        all_sessions_completed=all(s.status == SessionStatus.COMPLETED for s in siblings),
        flag_reason=session.flag_reason,
        attempt=session.attempt,
        rerun_attempt=rerun.attempt if rerun is not None else None,
    )
