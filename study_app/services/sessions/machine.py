"""The session state machine as one pure function: stored facts in, allowed steps out.

`plan(facts)` answers every step allowed now (``allowed``), the one to offer as the big button
(``next``) and, for every step that is not allowed, the sentence that says why (``refusals``).
The runner refuses a step with exactly that sentence (409), the dashboard draws its buttons
from ``allowed``, the JSON state carries both - so the three can never disagree. Nothing here
touches the database; `facts.load_facts` builds the input from the stored rows, and the tests
build it by hand (``tests/dashboard/test_machine.py``).

The procedure (paper Sec. 5.2.4, docs/paper.md "Procedure")::

    pending --start_session--> running: the condition is sent to the robot and acknowledged,
                               the robot goes to the top of task 1's aisle
    running, for each task:  robot on its way -> robot arrived -> start_task -> task running
                             -> task done (robot reports) -> the robot goes to the next place
                             a failed task: retry_task (the robot is sent back)
                             stop: the robot stops (a running task fails, a drive is interrupted)
    running --last task done--> questionnaire (the link exists only from here on)
    questionnaire --participant submits--> interview --finish_session (note)--> completed
    after the last session: final_interview -> participant completed
    abort_session: from pending, running, questionnaire or interview (the robot is stopped)
    aborted --rerun_session--> a new attempt (pending) of the same position and condition; the
                               participant's order waits for it like for any earlier session

A task whose link to the robot dropped fails at once (``failure`` ``link_lost``), but the robot
runs the crossing to its end and sends its ``task_done`` when the link is back. While the task
is still failed that way - nobody repeated it, stopped the robot or gave the session up - the
system step ``accept_late_result`` is allowed: the link's genuine late report completes the
task (docs/robot-protocol.md, "A crossing cut off by a lost link"). A retry, a stop or an abort
takes that away: the retry's crossing is the one that counts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum

from study_app.services.sessions.steps import StepName
from study_app.statuses import (
    ParticipantStatus,
    ResponseStatus,
    RobotLeg,
    SessionStatus,
    TaskStatus,
)

FINISHED = (SessionStatus.COMPLETED, SessionStatus.ABORTED)
LIVE = (SessionStatus.RUNNING, SessionStatus.QUESTIONNAIRE, SessionStatus.INTERVIEW)
GONE = (ParticipantStatus.EXCLUDED, ParticipantStatus.WITHDRAWN)


def place_words(place: str | None) -> str:
    """A map place as a sentence says it: ``top_of_left_aisle`` -> ``the top of the left aisle``."""
    if not place:
        return "its place"
    words = place.replace("_", " ").strip()
    words = words.replace(" of left ", " of the left ").replace(" of right ", " of the right ")
    return words if words.startswith("the ") else f"the {words}"


class FailureCause(StrEnum):
    """Why a failed task failed (stored with it, ``Task.check["failure"]["cause"]``)."""

    LINK_LOST = "link_lost"  # the link dropped while the robot drove the crossing
    STOPPED = "stopped"  # the experimenter stopped the robot (also after a lost link)
    OTHER = "other"  # a fault, a refused report, an app restart ...


@dataclass(frozen=True)
class TaskFacts:
    number: int
    aisle: str
    place: str  # where the robot waits before the task (protocol)
    status: TaskStatus
    leg: RobotLeg = RobotLeg.NOT_SENT  # the robot's way to ``place`` for this task
    flag_reason: str | None = None
    failure: FailureCause | None = None  # set while the task is failed


@dataclass(frozen=True)
class SessionFacts:
    """What the state machine needs to know about one session, read from the database."""

    position: int
    n_sessions: int
    status: SessionStatus
    participant_code: str
    participant_status: ParticipantStatus
    tasks: tuple[TaskFacts, ...]
    # earlier sessions of the participant that are neither completed nor aborted
    earlier_open: tuple[tuple[int, SessionStatus], ...] = ()
    # another session that has the robot: ("P01", 1) for session 1 of P01
    robot_busy_with: tuple[str, int] | None = None
    robot_connected: bool = True
    questionnaire: ResponseStatus | None = None
    later_pending: int | None = None  # position of the participant's next pending session
    all_sessions_completed: bool = False
    flag_reason: str | None = None
    attempt: int = 1
    rerun_attempt: int | None = None  # the attempt that runs this aborted session again


@dataclass(frozen=True)
class Allowed:
    step: StepName
    task_number: int | None = None


@dataclass(frozen=True)
class NextStep:
    """What the experimenter can do (``action``) or is waiting for (``waiting``) now."""

    action: StepName | None
    waiting: str | None  # "previous" | "robot" | "crossing" | "connection" | "questionnaire"
    task_number: int | None
    message: str


@dataclass(frozen=True)
class Plan:
    next: NextStep
    allowed: tuple[Allowed, ...]
    refusals: Mapping[StepName, str] = field(default_factory=dict)

    def allows(self, step: StepName, task_number: int | None = None) -> bool:
        return any(
            a.step == step and (a.task_number is None or a.task_number == task_number)
            for a in self.allowed
        )

    def refusal(self, step: StepName, task_number: int | None = None) -> str | None:
        """None when ``step`` (for ``task_number``) is allowed, else the sentence why not."""
        if self.allows(step, task_number):
            return None
        sentence = self.refusals.get(step)
        if sentence is None:
            return f"{step.value.replace('_', ' ')} is not possible now"
        return sentence


def current_task(facts: SessionFacts) -> TaskFacts | None:
    """The first task that is not done (None once all are)."""
    return next((t for t in facts.tasks if t.status != TaskStatus.DONE), None)


def _session_word(facts: SessionFacts) -> str:
    return f"Session {facts.position}"


def _gone(facts: SessionFacts) -> str | None:
    if facts.participant_status in GONE:
        return f"participant {facts.participant_code} is {facts.participant_status.value}"
    return None


def _start_refusal(facts: SessionFacts) -> str | None:
    who = _session_word(facts)
    if (gone := _gone(facts)) is not None:
        return f"{who} cannot start: {gone}."
    if facts.participant_status == ParticipantStatus.COMPLETED:
        return f"{who} cannot start: the participant has completed the study."
    if facts.status != SessionStatus.PENDING:
        return f"{who} cannot start: it is already {facts.status.value}."
    if facts.earlier_open:
        position, status = facts.earlier_open[0]
        return (
            f"{who} cannot start before session {position} is finished "
            f"(session {position} is {status.value}); run or abort session {position} first."
        )
    if facts.robot_busy_with is not None:
        code, position = facts.robot_busy_with
        return (
            f"{who} cannot start: the robot is busy with session {position} of participant "
            f"{code}; finish or abort that session first."
        )
    return None


def _task_refusals(facts: SessionFacts, current: TaskFacts | None) -> dict[StepName, str]:
    """Why each task step is refused, for the session's current task (running sessions)."""
    refusals: dict[StepName, str] = {}
    if current is None:
        done = "all tasks of the session are done"
        for step in (StepName.SEND_ROBOT, StepName.START_TASK, StepName.RETRY_TASK):
            refusals[step] = f"{step.value.replace('_', ' ').capitalize()}: {done}."
        return refusals
    n = current.number
    where = place_words(current.place)
    send = {
        RobotLeg.ON_ITS_WAY: f"The robot is already on its way to {where} for task {n}; wait "
        "for it to arrive, or stop it first.",
        RobotLeg.ARRIVED: f"The robot already waits at {where} for task {n}.",
    }
    if current.status == TaskStatus.RUNNING:
        refusals[StepName.SEND_ROBOT] = f"Task {n} is running; stop the robot first."
        refusals[StepName.START_TASK] = f"Task {n} is already running."
        refusals[StepName.RETRY_TASK] = f"Task {n} is running; stop it before repeating it."
        return refusals
    if current.status == TaskStatus.FAILED:
        refusals[StepName.SEND_ROBOT] = f"Task {n} failed; repeat it (the robot is sent back)."
        refusals[StepName.START_TASK] = f"Task {n} failed; repeat it first."
        return refusals
    # pending
    refusals[StepName.RETRY_TASK] = f"Only a failed task can be repeated; task {n} is pending."
    if current.leg in send:
        refusals[StepName.SEND_ROBOT] = send[current.leg]
    if current.leg != RobotLeg.ARRIVED:
        refusals[StepName.START_TASK] = (
            f"Task {n} cannot start: the robot has not arrived at {where} yet."
        )
    elif not facts.robot_connected:
        refusals[StepName.START_TASK] = (
            f"Task {n} cannot start: the robot controller is not connected."
        )
    return refusals


def _late_result_refusal(current: TaskFacts | None) -> str | None:
    """None when the robot's late report may complete ``current`` (a running session's current
    task), else why it no longer counts."""
    if current is None:
        return "All tasks of the session are done; a late report of the robot no longer counts."
    n = current.number
    if current.status == TaskStatus.FAILED:
        if current.failure == FailureCause.LINK_LOST:
            return None
        if current.failure == FailureCause.STOPPED:
            return (
                f"Task {n} was stopped by the experimenter; the robot's late report of its "
                "crossing does not count."
            )
        return (
            f"Task {n} failed for another reason than a lost link "
            f"({current.flag_reason or 'no reason given'}); only a crossing cut off by a lost "
            "link is taken from the robot's late report."
        )
    if current.status == TaskStatus.PENDING:
        return (
            f"Task {n} was repeated after the link was lost; the repeat's crossing is the one "
            "that counts."
        )
    return f"Task {n} is running again; the repeat's crossing is the one that counts."


def _not_running(facts: SessionFacts) -> dict[StepName, str]:
    who = _session_word(facts)
    status = facts.status.value
    hint = " (start the session first)" if facts.status == SessionStatus.PENDING else ""
    sentence = f"{who} is {status}{hint}; tasks only run while the session runs."
    return {
        StepName.SEND_ROBOT: sentence,
        StepName.START_TASK: sentence,
        StepName.RETRY_TASK: sentence,
        StepName.STOP: f"Nothing to stop: {who.lower()} is {status}.",
        StepName.ACCEPT_LATE_RESULT: f"{who} is {status}; a late report of the robot no longer "
        "counts.",
    }


def _finish_refusal(facts: SessionFacts) -> str | None:
    if facts.status == SessionStatus.INTERVIEW:
        return None
    hint = {
        SessionStatus.PENDING: "it has not started",
        SessionStatus.RUNNING: "its tasks are not done",
        SessionStatus.QUESTIONNAIRE: "the questionnaire is not submitted yet",
        SessionStatus.COMPLETED: "it is already completed",
        SessionStatus.ABORTED: "it was aborted",
    }[facts.status]
    return f"{_session_word(facts)} cannot be finished: {hint}."


def _rerun_refusal(facts: SessionFacts) -> str | None:
    who = _session_word(facts)
    if facts.status != SessionStatus.ABORTED:
        return f"{who} can be run again only once it is aborted (it is {facts.status.value})."
    if facts.rerun_attempt is not None:
        return f"{who} is already run again (attempt {facts.rerun_attempt})."
    if (gone := _gone(facts)) is not None:
        return f"{who} cannot be run again: {gone}."
    if facts.participant_status == ParticipantStatus.COMPLETED:
        return f"{who} cannot be run again: the participant has completed the study."
    return None


def plan(facts: SessionFacts) -> Plan:
    """Every step allowed in ``facts``' state, the one to do next, and why the others are not."""
    allowed: list[Allowed] = []
    refusals: dict[StepName, str] = {}
    status = facts.status
    current = current_task(facts) if status == SessionStatus.RUNNING else None
    gone = _gone(facts)

    # -- start
    start = _start_refusal(facts)
    if start is None:
        allowed.append(Allowed(StepName.START_SESSION))
    else:
        refusals[StepName.START_SESSION] = start

    # -- tasks and the robot
    if status == SessionStatus.RUNNING:
        refusals.update(_task_refusals(facts, current))
        allowed.append(Allowed(StepName.STOP))
        if current is not None:
            for step in (StepName.SEND_ROBOT, StepName.START_TASK, StepName.RETRY_TASK):
                if step not in refusals:
                    allowed.append(Allowed(step, current.number))
        late = _late_result_refusal(current)
        if late is None and current is not None:
            allowed.append(Allowed(StepName.ACCEPT_LATE_RESULT, current.number))
        elif late is not None:
            refusals[StepName.ACCEPT_LATE_RESULT] = late
    else:
        refusals.update(_not_running(facts))

    # -- interview note, finish
    if status in (SessionStatus.QUESTIONNAIRE, SessionStatus.INTERVIEW):
        allowed.append(Allowed(StepName.SAVE_NOTE))
    else:
        refusals[StepName.SAVE_NOTE] = (
            f"The interview note comes after the session's tasks; "
            f"{_session_word(facts).lower()} is {status.value}."
        )
    finish = _finish_refusal(facts)
    if finish is None:
        allowed.append(Allowed(StepName.FINISH_SESSION))
    else:
        refusals[StepName.FINISH_SESSION] = finish

    # -- abort
    if status in FINISHED:
        refusals[StepName.ABORT_SESSION] = f"{_session_word(facts)} is already {status.value}."
    else:
        allowed.append(Allowed(StepName.ABORT_SESSION))

    # -- run an aborted session again
    rerun = _rerun_refusal(facts)
    if rerun is None:
        allowed.append(Allowed(StepName.RERUN_SESSION))
    else:
        refusals[StepName.RERUN_SESSION] = rerun

    # -- final interview
    if (
        status == SessionStatus.COMPLETED
        and facts.all_sessions_completed
        and facts.participant_status not in (ParticipantStatus.COMPLETED, *GONE)
    ):
        allowed.append(Allowed(StepName.FINAL_INTERVIEW))
    else:
        refusals[StepName.FINAL_INTERVIEW] = (
            "The final interview comes after the participant's last session."
        )

    if gone is not None:
        # An excluded or withdrawn participant's session can only be given up.
        allowed = [a for a in allowed if a.step in (StepName.STOP, StepName.ABORT_SESSION)]
        kept = {a.step for a in allowed}
        for step in StepName:
            if step not in kept and step != StepName.START_SESSION:
                refusals[step] = f"Not possible: {gone}."
    return Plan(next=_next(facts, current, refusals), allowed=tuple(allowed), refusals=refusals)


def _next(
    facts: SessionFacts, current: TaskFacts | None, refusals: dict[StepName, str]
) -> NextStep:
    """The big button: the one step the procedure asks for now, or what it waits for."""
    status = facts.status
    if (gone := _gone(facts)) is not None:
        if status in LIVE:
            return NextStep(StepName.ABORT_SESSION, None, None, f"The {gone}; abort this session.")
        return NextStep(None, None, None, f"The {gone}; nothing more to run.")
    if status == SessionStatus.PENDING:
        if StepName.START_SESSION in refusals:
            return NextStep(None, "previous", None, refusals[StepName.START_SESSION])
        return NextStep(
            StepName.START_SESSION,
            None,
            None,
            f"Start session {facts.position} of {facts.n_sessions}: "
            "the condition is sent to the robot.",
        )
    if status == SessionStatus.RUNNING:
        if current is None:
            return NextStep(None, "robot", None, "Waiting for the robot to report the last task.")
        n, where = current.number, place_words(current.place)
        if current.status == TaskStatus.FAILED:
            late = (
                " The robot's own report of the crossing may still come when the link is back; "
                "it completes the task unless you repeat it first."
                if current.failure == FailureCause.LINK_LOST
                else ""
            )
            return NextStep(
                StepName.RETRY_TASK,
                None,
                n,
                f"Task {n} failed ({current.flag_reason or 'no reason given'}). Repeat it, "
                f"or abort the session.{late}",
            )
        if current.status == TaskStatus.RUNNING:
            return NextStep(
                StepName.STOP,
                "crossing",
                n,
                f"Task {n} is running: the participant crosses the robot in the "
                f"{current.aisle} aisle.",
            )
        if current.leg == RobotLeg.ON_ITS_WAY:
            return NextStep(
                StepName.STOP,
                "robot",
                n,
                f"The robot is on its way to {where} for task {n}.",
            )
        if current.leg in (RobotLeg.NOT_SENT, RobotLeg.INTERRUPTED):
            again = " again" if current.leg == RobotLeg.INTERRUPTED else ""
            return NextStep(
                StepName.SEND_ROBOT,
                None,
                n,
                f"Send the robot{again} to {where} for task {n}.",
            )
        if not facts.robot_connected:
            return NextStep(None, "connection", n, "Waiting for the robot connection.")
        return NextStep(
            StepName.START_TASK,
            None,
            n,
            f"The robot waits at {where}. Give the participant the shopping list of task {n}, "
            "then start the task.",
        )
    if status == SessionStatus.QUESTIONNAIRE:
        return NextStep(
            None,
            "questionnaire",
            None,
            "Hand the participant the tablet: the questionnaire is open (link and QR code below).",
        )
    if status == SessionStatus.INTERVIEW:
        return NextStep(
            StepName.FINISH_SESSION,
            None,
            None,
            "Questionnaire submitted. Ask the interview question, write the note, finish.",
        )
    if status == SessionStatus.COMPLETED:
        if facts.later_pending is not None:
            return NextStep(None, None, None, f"Session done. Next: session {facts.later_pending}.")
        if facts.participant_status != ParticipantStatus.COMPLETED:
            if StepName.FINAL_INTERVIEW not in refusals:
                return NextStep(
                    StepName.FINAL_INTERVIEW,
                    None,
                    None,
                    "All sessions done. Hold the final interview and write it down.",
                )
            return NextStep(None, None, None, "Session done.")
        return NextStep(None, None, None, "The participant has completed the study.")
    line = (facts.flag_reason or "").split("\n")[-1] if facts.flag_reason else ""
    # The stored line says "aborted: <reason>"; the sentence says "aborted" once.
    reason = line.removeprefix("aborted:").strip()
    said = f"The session was aborted{': ' + reason if reason else ''}."
    if facts.rerun_attempt is not None:
        again = f" It is run again (attempt {facts.rerun_attempt})."
        return NextStep(None, None, None, said + again)
    if StepName.RERUN_SESSION not in refusals:
        return NextStep(
            StepName.RERUN_SESSION,
            None,
            None,
            f"{said} Run it again: the same condition, a new attempt, so the participant keeps "
            "all their conditions.",
        )
    return NextStep(None, None, None, said)


TASK_STEPS = (
    StepName.SEND_ROBOT,
    StepName.START_TASK,
    StepName.RETRY_TASK,
    StepName.ACCEPT_LATE_RESULT,
)
_VERBS = {
    StepName.SEND_ROBOT: "get the robot",
    StepName.START_TASK: "start",
    StepName.RETRY_TASK: "be repeated",
    StepName.ACCEPT_LATE_RESULT: "be completed from the robot's late report",
}


def refusal(facts: SessionFacts, step: StepName, task_number: int | None = None) -> str | None:
    """None when ``step`` may be taken now, else the sentence the experimenter is told (409)."""
    the_plan = plan(facts)
    if the_plan.allows(step, task_number):
        return None
    current = current_task(facts) if facts.status == SessionStatus.RUNNING else None
    if step in TASK_STEPS and current is not None and task_number != current.number:
        asked = next((t for t in facts.tasks if t.number == task_number), None)
        if asked is not None and asked.status == TaskStatus.DONE:
            return f"Task {task_number} is already done; task {current.number} is the current task."
        return (
            f"Task {task_number} cannot {_VERBS[step]} before task {current.number} is done "
            f"(task {current.number} is {current.status.value})."
        )
    return the_plan.refusal(step, task_number)
