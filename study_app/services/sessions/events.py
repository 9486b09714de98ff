"""What the robot's events do to the stored sessions, and picking sessions up after a restart.

`handle_robot_event` and `recover_after_restart` are the callbacks the app's lifespan gives the
`RobotLink`; the link runs them in a worker thread with its lock held, so the link itself knows
nothing about sessions (no import cycle) and no database work runs on the event loop.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import secrets
from typing import Any

from sqlalchemy import insert
from sqlmodel import Session, col, select

from study_app.models import (
    CrossingMetrics,
    RobotCommand,
    Study,
    StudySession,
    Task,
    TelemetrySample,
    utcnow,
)
from study_app.robot.link.interface import RobotEvent
from study_app.services import audit, flags
from study_app.services import questionnaire as questionnaires
from study_app.services.robot_link import RobotLink, RobotUnavailableError
from study_app.services.sessions import machine
from study_app.services.sessions.errors import StepRefusedError
from study_app.services.sessions.facts import (
    GO_TO,
    load_facts,
    participant_of,
    session_of,
    study_of,
    tasks_of,
)
from study_app.services.sessions.machine import FailureCause
from study_app.services.sessions.runner import (
    current_task,
    fail_task,
    flag_session,
    robot_condition,
    send,
    send_robot_for,
)
from study_app.services.sessions.steps import StepName
from study_app.services.studies import protocol_of
from study_app.statuses import SessionStatus, TaskStatus

logger = logging.getLogger(__name__)

LINK_LOST_REASON = "the connection to the robot was lost during the task"


def _task_id_of_ref(ref: Any) -> int | None:
    if isinstance(ref, str) and ref.startswith("task-") and ref[5:].isdigit():
        return int(ref[5:])
    return None


# ----------------------------------------------------------------------------- restart


def recover_after_restart(link: RobotLink) -> list[int]:
    """Pick up running sessions after the app (re)started; the ids of the sessions resumed.

    A task that was running has lost its telemetry with the old process: it fails, flagged,
    and can be repeated. A running session's condition is sent to the robot again (before
    anything else), then the robot to the place of the session's current task.
    """
    resumed: list[int] = []
    with link.new_db() as db:
        sessions = db.exec(
            select(StudySession).where(StudySession.status == SessionStatus.RUNNING)
        ).all()
        for session in sessions:
            for task in tasks_of(db=db, session_id=session.id or 0):
                if task.status == TaskStatus.RUNNING:
                    fail_task(
                        db,
                        task=task,
                        session=session,
                        reason="the study app restarted during the task",
                        actor="system",
                    )
            _forget_drives(db, session.id or 0)
            db.commit()
            if not link.connected:
                continue
            try:
                condition = robot_condition(db, session)
                send(
                    db=db,
                    link=link,
                    kind="configure",
                    payload={"condition": condition.to_dict(), "reason": "app restart"},
                    call=functools.partial(link.client.configure, condition),
                    session_id=session.id,
                )
                current = current_task(db, session)
                if current is not None and current.status == TaskStatus.PENDING:
                    send_robot_for(db=db, link=link, session=session, task=current, actor="system")
            except (RobotUnavailableError, StepRefusedError):
                pass  # the dashboard shows what to do next
            db.commit()
            resumed.append(session.id or 0)
    return resumed


def _forget_drives(db: Session, session_id: int) -> None:
    # Where the robot drove before the restart is unknown now: every leg must be sent again.
    for task in tasks_of(db=db, session_id=session_id):
        statement = select(RobotCommand).where(
            RobotCommand.task_id == task.id, RobotCommand.kind == GO_TO
        )
        for command in db.exec(statement):
            ack = dict(command.ack or {})
            if command.acked_at is not None and not ack.get("left_at"):
                ack["left_at"] = utcnow().isoformat()
                command.ack = ack
                db.add(command)


# ----------------------------------------------------------------------------- tasks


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

    session = session_of(db, task.session_id)
    t0 = float(samples[0].get("t_s", 0.0)) if samples else 0.0
    if samples:
        # One executemany, not an ORM object per sample: a crossing sends ~250 samples and the
        # unit of work's flush of them was most of what storing a task cost.
        db.execute(
            insert(TelemetrySample),
            [
                {
                    "task_id": task.id or 0,
                    "t_s": float(sample.get("t_s", 0.0)) - t0,
                    "data": sample,
                }
                for sample in samples
            ],
        )
    db.add(CrossingMetrics(task_id=task.id or 0, metrics=metrics))
    reasons: list[str] = []
    check: dict[str, Any]
    try:
        study = study_of(db, participant_of(db, session.participant_id))
        result = check_condition(
            condition=robot_condition(db, session),
            metrics=Metrics.from_dict(metrics),
            samples=[Sample.from_dict(s) for s in samples],
            # the protocol's robot: the condition's overrides apply to it (its rotation
            # angle, its speed), not to the defaults
            params=protocol_of(study).robot.params(),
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
    task.status = TaskStatus.DONE
    task.ended_at = utcnow()
    task.condition_shown = shown
    task.check = check
    task.flag_reason = "; ".join(reasons)[:1000] if flagged else None
    db.add(task)
    audit.log(
        db,
        actor="robot",
        action="task.done",
        about=task,
        details={
            "task": task.number,
            "position": session.position,
            "samples": len(samples),
            "condition_shown": shown,
            "sensing_ok": check.get("sensing_ok"),
        },
    )
    if flagged:
        flag_session(session, f"task {task.number}: {task.flag_reason}")
        db.add(session)
        audit.log(
            db,
            actor="robot",
            action="task.flag",
            about=task,
            details={"task": task.number, "position": session.position, "reasons": reasons},
        )
    remaining = [
        t for t in tasks_of(db=db, session_id=session.id or 0) if t.status != TaskStatus.DONE
    ]
    if not remaining:
        session.status = SessionStatus.QUESTIONNAIRE
        db.add(session)
        db.flush()
        # The seed fixes the item order; 31 bits fit the column on every database.
        questionnaires.create_link(
            db=db, session_id=session.id or 0, seed=secrets.randbits(31), actor="robot"
        )
        audit.log(
            db,
            actor="robot",
            action="session.questionnaire",
            about=session,
            details={"position": session.position},
        )
    db.flush()
    return task


# ----------------------------------------------------------------------------- events


def handle_robot_event(link: RobotLink, event: RobotEvent) -> None:
    """Act on one robot event (the link calls it in a worker thread with its lock held)."""
    kind = event.kind
    payload = event.payload
    if kind == "arrived":
        link.place = payload.get("place")
        with link.new_db() as db:
            _record_arrival(db, payload)
            db.commit()
        link.notify_session(None)
    elif kind == "task_done" and payload.get("late") is not None:
        _on_late_task_done(link, payload)
    elif kind == "task_done":
        _on_task_done(link, payload)
    elif kind == "fault":
        message = f"robot fault: {payload.get('message', '?')}"
        if payload.get("task_ref"):
            _fail_active(link, payload.get("task_ref"), message)
        else:
            with link.new_db() as db:
                _record_go_to_fault(db, message)
                db.commit()
            link.notify_session(None)
    elif kind == "connection_lost":
        link.mark_connection(lost=True)
        # The link's edge has moved the running task to ``link.held`` (its late report).
        held = link.held if link.active is None else None
        ref = held.task_ref if held is not None else payload.get("task_ref")
        if ref:
            _fail_active(
                link,
                ref,
                LINK_LOST_REASON,
                cause=FailureCause.LINK_LOST,
                details={
                    "task_ref": ref,
                    "instance_id": held.instance_id if held is not None else None,
                    "samples_before_drop": held.samples_before_drop if held is not None else 0,
                },
            )
        _audit_link_event(link, "robot.connection_lost", payload)
    elif kind == "connection_restored":
        link.mark_connection(lost=False)
        _audit_link_event(link, "robot.connection_restored", payload)
        link.notify_session(None)
    elif kind == "stopped" and payload.get("task_ref") and link.active is not None:
        _fail_active(link, payload.get("task_ref"), "the robot stopped the task")


def _latest_accepted_go_to(db: Session, *, ok_only: bool = False) -> RobotCommand | None:
    statement = select(RobotCommand).where(
        RobotCommand.kind == GO_TO, col(RobotCommand.acked_at).is_not(None)
    )
    if ok_only:
        statement = statement.where(col(RobotCommand.ok).is_(True))
    return db.exec(statement.order_by(col(RobotCommand.id).desc()).limit(1)).first()


def _record_arrival(db: Session, payload: dict[str, Any]) -> None:
    place = payload.get("place")
    command = _latest_accepted_go_to(db)
    if command is None or (command.payload or {}).get("place") != place:
        return
    ack = dict(command.ack or {})
    if ack.get("arrived_at") or ack.get("stopped") or ack.get("left_at"):
        return  # already recorded, or stopped on the way: the arrival answers no open drive
    command.ok = True  # a fault reported on the way did not stop it
    ack["arrived_at"] = utcnow().isoformat()
    ack["arrived_pose"] = payload.get("pose")
    command.ack = ack
    db.add(command)


def _record_go_to_fault(db: Session, message: str) -> None:
    # A go_to the robot gave up on: the dashboard offers to send the robot again.
    command = _latest_accepted_go_to(db, ok_only=True)
    if command is None or (command.ack or {}).get("arrived_at"):
        return
    command.ok = False
    command.ack = {**(command.ack or {}), "fault": message}
    db.add(command)


def _audit_link_event(link: RobotLink, action: str, payload: dict[str, Any]) -> None:
    with link.new_db() as db:
        study = db.exec(select(Study).order_by(col(Study.id).desc())).first()
        audit.log(
            db,
            actor="robot",
            action=action,
            about=audit.ROBOT,
            study_id=study.id if study else None,
            details={k: v for k, v in payload.items() if k in ("url", "reason", "downtime_s")},
        )
        db.commit()


def _fail_active_in(db: Session, task_id: int, reason: str) -> None:
    task = db.get(Task, task_id)
    if task is None or task.status != TaskStatus.RUNNING:
        return
    fail_task(db, task=task, session=session_of(db, task.session_id), reason=reason, actor="robot")
    db.commit()


def _fail_active(
    link: RobotLink,
    ref: Any,
    reason: str,
    *,
    cause: FailureCause = FailureCause.OTHER,
    details: dict[str, Any] | None = None,
) -> None:
    task_id = _task_id_of_ref(ref)
    if task_id is None:
        return
    if link.active is not None and link.active.task_id == task_id:
        link.end_task()
    with link.new_db() as db:
        task = db.get(Task, task_id)
        if task is None or task.status != TaskStatus.RUNNING:
            return
        session = session_of(db, task.session_id)
        fail_task(
            db,
            task=task,
            session=session,
            reason=reason,
            actor="robot",
            cause=cause,
            details=details,
        )
        db.commit()
        link.notify_session(session.id)


def _on_task_done(link: RobotLink, payload: dict[str, Any]) -> None:
    task_id = _task_id_of_ref(payload.get("task_ref"))
    if task_id is None:
        return
    samples = link.end_task() if link.active and link.active.task_id == task_id else []
    expected = _expected_samples(payload)
    if isinstance(payload.get("samples"), list):
        samples = list(payload["samples"])
        expected = len(samples)
    _store_task_done(link, task_id, payload, samples, expected)


def _expected_samples(payload: dict[str, Any]) -> int | None:
    return payload.get("samples") if isinstance(payload.get("samples"), int) else None


def _store_task_done(
    link: RobotLink,
    task_id: int,
    payload: dict[str, Any],
    samples: list[dict[str, Any]],
    expected: int | None,
) -> None:
    with link.new_db() as db:
        task = db.get(Task, task_id)
        if task is None or task.status != TaskStatus.RUNNING:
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
        session = session_of(db, task.session_id)
        link.notify_session(session.id)
        _send_robot_on(link, db, session)


def _send_robot_on(link: RobotLink, db: Session, session: StudySession) -> None:
    """After a task is done: the robot to the place of the session's next task, if any."""
    following = current_task(db, session) if session.status == SessionStatus.RUNNING else None
    if following is None:
        return
    # A robot that does not answer shows on the dashboard as "send the robot".
    with contextlib.suppress(RobotUnavailableError):
        send_robot_for(db=db, link=link, session=session, task=following, actor="robot")
    db.commit()
    link.notify_session(session.id)


def _on_late_task_done(link: RobotLink, payload: dict[str, Any]) -> None:
    """The robot's genuine report of a crossing whose link dropped (the link's edge checked
    the wire side): it completes the task if the state machine says the task still waits for
    it, else it is refused - both in the audit log."""
    ref = str(payload.get("task_ref"))
    task_id = _task_id_of_ref(ref)
    samples = link.take_samples(ref)
    late: dict[str, Any] = dict(payload.get("late") or {})
    if task_id is None:
        return
    with link.new_db() as db:
        task = db.get(Task, task_id)
        if task is None:
            return
        session = session_of(db, task.session_id)
        facts = load_facts(db=db, session=session, robot_connected=link.connected)
        sentence = machine.refusal(facts, StepName.ACCEPT_LATE_RESULT, task.number)
        if sentence is not None:
            logger.warning("late task_done for %s refused: %s", ref, sentence)
            audit.log(
                db,
                actor="system",
                action="task.late_result_refused",
                about=task,
                details={"task": task.number, "position": session.position, "reason": sentence}
                | late,
            )
            db.commit()
            link.notify_session(session.id)
            return
        lost_reason = task.flag_reason
        try:
            complete_task(
                db=db,
                task=task,
                metrics=dict(payload.get("metrics") or {}),
                samples=samples,
                expected_samples=_expected_samples(payload),
            )
        except Exception:
            # The task stays failed (it can be repeated); the error itself goes to the log.
            db.rollback()
            logger.exception("storing the late result of task %s failed", task_id)
            return
        note = (
            f"The link to the robot dropped during task {task.number}, but the robot ran the "
            f"crossing to its end: its own report came {late.get('lost_for_s', 0):.1f} s after "
            f"the drop from the same controller instance, with all {len(samples)} telemetry "
            f"samples ({late.get('samples_before_drop')} before the drop, "
            f"{late.get('samples_after_drop')} replayed after it, no hole). The task was "
            "completed from it and its condition checked as usual."
        )
        audit.log(
            db,
            actor="system",
            action="task.late_result_accepted",
            about=task,
            details={"task": task.number, "position": session.position, "note": note} | late,
        )
        session = session_of(db, task.session_id)
        for flag in flags.flags_of_session(db=db, session_id=session.id or 0):
            # Not one a person has reviewed already (the system's own guess,
            # "repeated and finished without a flag", would be wrong here).
            if (
                flag.kind == "session"
                and flag.task_number == task.number
                and flag.reason == lost_reason
                and flag.reviewed_at is None
            ):
                flags.resolve(db=db, key=flag.key, note=note, actor="system")
        db.commit()
        link.notify_session(session.id)
        _send_robot_on(link, db, session)
