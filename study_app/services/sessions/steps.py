"""The table of session steps: one name per step, used by the JSON routes, the dashboard's
forms, the big button and the state machine alike.

A step's ``name`` is what ``next.action`` says, what ``allowed`` lists, the last part of the
dashboard form's URL (``/sessions/{id}/action/{name}``) and the key of the function that runs it
(``runner.RUNNERS``); ``api_path`` is its JSON route under ``/api/sessions/{session_id}``, built
from the row (``api.sessions`` makes one route per step with a path).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class StepName(StrEnum):
    START_SESSION = "start_session"
    SEND_ROBOT = "send_robot"
    START_TASK = "start_task"
    RETRY_TASK = "retry_task"
    STOP = "stop"
    SAVE_NOTE = "save_note"
    FINISH_SESSION = "finish_session"
    ABORT_SESSION = "abort_session"
    RERUN_SESSION = "rerun_session"  # an aborted session again: same condition, a new attempt
    FINAL_INTERVIEW = "final_interview"  # on the participant's page, after the last session
    # The system's, never a button: a task failed by a lost link completed from the robot's
    # own late report of its crossing (``events.handle_robot_event``).
    ACCEPT_LATE_RESULT = "accept_late_result"


@dataclass(frozen=True)
class Step:
    """One step: how it is named, asked for and confirmed."""

    name: StepName
    label: str  # the button's words; ``{n}`` is the task number
    api_path: str | None  # JSON route under /api/sessions/{session_id}; None: not a session route
    needs_task: bool = False
    # The JSON body its route takes (``api.sessions.STEP_BODIES``): "none" | "task_options" |
    # "reason" | "required_reason" | "note" | "optional_note".
    body: str = "none"
    summary: str = ""
    done_message: str | None = None  # flashed on the dashboard after the form post
    danger: bool = False


STEPS: dict[StepName, Step] = {
    s.name: s
    for s in (
        Step(
            StepName.START_SESSION,
            "Start the session",
            "/start",
            summary="Send the session's condition to the robot (acknowledged), then the robot "
            "to the top of task 1's aisle.",
        ),
        Step(
            StepName.SEND_ROBOT,
            "Send the robot to task {n}'s aisle",
            "/tasks/{number}/send-robot",
            needs_task=True,
            summary="Send the robot (again) to the top of task n's aisle; only while it is not "
            "already on its way.",
        ),
        Step(
            StepName.START_TASK,
            "Start task {n}",
            "/tasks/{number}/start",
            needs_task=True,
            body="task_options",
            summary="Start task n's crossing (the robot waits at its place).",
        ),
        Step(
            StepName.RETRY_TASK,
            "Repeat task {n}",
            "/tasks/{number}/retry",
            needs_task=True,
            summary="Repeat a failed task: its partial data is dropped and the robot sent back.",
        ),
        Step(
            StepName.STOP,
            "Stop the robot",
            "/stop",
            body="reason",
            summary="Stop the robot; a running task fails and is flagged, a drive to a task's "
            "place is interrupted.",
            done_message="Robot stopped.",
            danger=True,
        ),
        Step(
            StepName.SAVE_NOTE,
            "Save note",
            "/note",
            body="note",
            summary="Save the interview note of the session.",
            done_message="Interview note saved.",
        ),
        Step(
            StepName.FINISH_SESSION,
            "Save note and finish the session",
            "/finish",
            body="optional_note",
            summary="Close the session after the questionnaire, with the interview note.",
            done_message="Session completed.",
        ),
        Step(
            StepName.ABORT_SESSION,
            "Abort",
            "/abort",
            body="required_reason",
            summary="Give the session up (the robot is stopped; the questionnaire link withdrawn).",
            done_message="Session aborted.",
            danger=True,
        ),
        Step(
            StepName.RERUN_SESSION,
            "Run this session again",
            "/rerun",
            body="reason",
            summary="Run an aborted session again: a new attempt with the same condition at the "
            "same place in the participant's order, so they keep all their conditions.",
            done_message="A new attempt of the session is ready to start.",
        ),
        Step(
            StepName.FINAL_INTERVIEW,
            "Go to the final interview",
            None,
            summary="After the last session: the final interview on the participant's page.",
        ),
        Step(
            StepName.ACCEPT_LATE_RESULT,
            "Complete task {n} from the robot's late report",
            None,
            needs_task=True,
            summary="The system's step: a task failed because the link to the robot dropped is "
            "completed from the robot's genuine task_done when the link is back.",
        ),
    )
}


def step_named(name: str) -> Step | None:
    """The step called ``name`` (also accepts the URL spelling ``start-task``), or None."""
    try:
        return STEPS[StepName(name.replace("-", "_"))]
    except ValueError:
        return None
