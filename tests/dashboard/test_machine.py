"""The session state machine from a table of stored states, without a database."""

from __future__ import annotations

from dataclasses import replace

import pytest

from study_app.services.sessions.machine import (
    FailureCause,
    SessionFacts,
    TaskFacts,
    place_words,
    plan,
    refusal,
)
from study_app.services.sessions.steps import STEPS, StepName
from study_app.statuses import (
    ParticipantStatus,
    ResponseStatus,
    RobotLeg,
    SessionStatus,
    TaskStatus,
)

S = StepName
PLACES = {1: "top_of_left_aisle", 2: "top_of_right_aisle", 3: "top_of_left_aisle"}
AISLES = {1: "left", 2: "right", 3: "left"}


def tasks(*states: tuple[TaskStatus, RobotLeg]) -> tuple[TaskFacts, ...]:
    """Three tasks; the ones not given are pending and the robot not sent."""
    given = list(states) + [(TaskStatus.PENDING, RobotLeg.NOT_SENT)] * (3 - len(states))
    return tuple(
        TaskFacts(number=n, aisle=AISLES[n], place=PLACES[n], status=status, leg=leg)
        for n, (status, leg) in enumerate(given, start=1)
    )


BASE = SessionFacts(
    position=1,
    n_sessions=4,
    status=SessionStatus.PENDING,
    participant_code="P01",
    participant_status=ParticipantStatus.ENROLLED,
    tasks=tasks(),
)
RUNNING = replace(BASE, status=SessionStatus.RUNNING, participant_status=ParticipantStatus.ACTIVE)
DONE, PENDING, RUN, FAILED = (
    TaskStatus.DONE,
    TaskStatus.PENDING,
    TaskStatus.RUNNING,
    TaskStatus.FAILED,
)
NOT_SENT, WAY, ARRIVED, INTERRUPTED = (
    RobotLeg.NOT_SENT,
    RobotLeg.ON_ITS_WAY,
    RobotLeg.ARRIVED,
    RobotLeg.INTERRUPTED,
)


def failed_by(cause: FailureCause, *rest: tuple[TaskStatus, RobotLeg]) -> tuple[TaskFacts, ...]:
    """Task 1 failed with ``cause`` (the robot left its place with the crossing), then ``rest``."""
    first, *others = tasks((FAILED, INTERRUPTED), *rest)
    reason = "the connection to the robot was lost during the task"
    return (replace(first, failure=cause, flag_reason=reason), *others)


LOST = FailureCause.LINK_LOST

# (case, facts, the big button (action, task), every step allowed (step, task))
CASES: list[tuple[str, SessionFacts, tuple[S | None, int | None], set[tuple[S, int | None]]]] = [
    (
        "pending, first session",
        BASE,
        (S.START_SESSION, None),
        {(S.START_SESSION, None), (S.ABORT_SESSION, None)},
    ),
    (
        "pending, an earlier session still open",
        replace(BASE, position=2, earlier_open=((1, SessionStatus.RUNNING),)),
        (None, None),
        {(S.ABORT_SESSION, None)},
    ),
    (
        "pending, the robot busy with another participant",
        replace(BASE, robot_busy_with=("P02", 1)),
        (None, None),
        {(S.ABORT_SESSION, None)},
    ),
    (
        "running, robot not sent (its go_to was refused)",
        replace(RUNNING, tasks=tasks((PENDING, NOT_SENT))),
        (S.SEND_ROBOT, 1),
        {(S.SEND_ROBOT, 1), (S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, robot on its way: no send, no start",
        replace(RUNNING, tasks=tasks((PENDING, WAY))),
        (S.STOP, 1),
        {(S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, robot arrived",
        replace(RUNNING, tasks=tasks((PENDING, ARRIVED))),
        (S.START_TASK, 1),
        {(S.START_TASK, 1), (S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, robot arrived but the link is down",
        replace(RUNNING, tasks=tasks((PENDING, ARRIVED)), robot_connected=False),
        (None, 1),
        {(S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, task 1 crossing",
        replace(RUNNING, tasks=tasks((RUN, ARRIVED))),
        (S.STOP, 1),
        {(S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, task 1 failed",
        replace(RUNNING, tasks=tasks((FAILED, INTERRUPTED))),
        (S.RETRY_TASK, 1),
        {(S.RETRY_TASK, 1), (S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, task 1 failed by a lost link: the robot's late report may complete it",
        replace(RUNNING, tasks=failed_by(LOST)),
        (S.RETRY_TASK, 1),
        {
            (S.RETRY_TASK, 1),
            (S.ACCEPT_LATE_RESULT, 1),
            (S.STOP, None),
            (S.ABORT_SESSION, None),
        },
    ),
    (
        "running, task 1 failed by a lost link, the link still down",
        replace(RUNNING, tasks=failed_by(LOST), robot_connected=False),
        (S.RETRY_TASK, 1),
        {
            (S.RETRY_TASK, 1),
            (S.ACCEPT_LATE_RESULT, 1),
            (S.STOP, None),
            (S.ABORT_SESSION, None),
        },
    ),
    (
        "running, task 1 failed by a lost link, then the experimenter stopped the robot",
        replace(RUNNING, tasks=failed_by(FailureCause.STOPPED)),
        (S.RETRY_TASK, 1),
        {(S.RETRY_TASK, 1), (S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, task 1 failed by a robot fault: no late report counts",
        replace(RUNNING, tasks=failed_by(FailureCause.OTHER)),
        (S.RETRY_TASK, 1),
        {(S.RETRY_TASK, 1), (S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "aborted after task 1 failed by a lost link: it can be run again",
        replace(RUNNING, status=SessionStatus.ABORTED, tasks=failed_by(LOST)),
        (S.RERUN_SESSION, None),
        {(S.RERUN_SESSION, None)},
    ),
    (
        "running, task 1 failed by a lost link, participant withdrawn: only stop and abort",
        replace(RUNNING, participant_status=ParticipantStatus.WITHDRAWN, tasks=failed_by(LOST)),
        (S.ABORT_SESSION, None),
        {(S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, task 1 repeated, the robot still driving back",
        replace(RUNNING, tasks=tasks((PENDING, WAY))),
        (S.STOP, 1),
        {(S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, stopped on the way: send it again",
        replace(RUNNING, tasks=tasks((PENDING, INTERRUPTED))),
        (S.SEND_ROBOT, 1),
        {(S.SEND_ROBOT, 1), (S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "running, task 2 current",
        replace(RUNNING, tasks=tasks((DONE, INTERRUPTED), (PENDING, ARRIVED))),
        (S.START_TASK, 2),
        {(S.START_TASK, 2), (S.STOP, None), (S.ABORT_SESSION, None)},
    ),
    (
        "questionnaire open",
        replace(
            RUNNING,
            status=SessionStatus.QUESTIONNAIRE,
            tasks=tasks((DONE, INTERRUPTED), (DONE, INTERRUPTED), (DONE, INTERRUPTED)),
            questionnaire=ResponseStatus.OPEN,
        ),
        (None, None),
        {(S.SAVE_NOTE, None), (S.ABORT_SESSION, None)},
    ),
    (
        "interview",
        replace(RUNNING, status=SessionStatus.INTERVIEW, questionnaire=ResponseStatus.SUBMITTED),
        (S.FINISH_SESSION, None),
        {(S.SAVE_NOTE, None), (S.FINISH_SESSION, None), (S.ABORT_SESSION, None)},
    ),
    (
        "completed, more sessions to go",
        replace(RUNNING, status=SessionStatus.COMPLETED, later_pending=2),
        (None, None),
        set(),
    ),
    (
        "completed, the last one",
        replace(RUNNING, status=SessionStatus.COMPLETED, position=4, all_sessions_completed=True),
        (S.FINAL_INTERVIEW, None),
        {(S.FINAL_INTERVIEW, None)},
    ),
    (
        "completed, participant done",
        replace(
            RUNNING,
            status=SessionStatus.COMPLETED,
            all_sessions_completed=True,
            participant_status=ParticipantStatus.COMPLETED,
        ),
        (None, None),
        set(),
    ),
    (
        "aborted: run it again",
        replace(RUNNING, status=SessionStatus.ABORTED),
        (S.RERUN_SESSION, None),
        {(S.RERUN_SESSION, None)},
    ),
    (
        "aborted and already run again",
        replace(RUNNING, status=SessionStatus.ABORTED, rerun_attempt=2),
        (None, None),
        set(),
    ),
    (
        "aborted, participant withdrawn: not run again",
        replace(
            RUNNING, status=SessionStatus.ABORTED, participant_status=ParticipantStatus.WITHDRAWN
        ),
        (None, None),
        set(),
    ),
    (
        "pending, participant excluded",
        replace(BASE, participant_status=ParticipantStatus.EXCLUDED),
        (None, None),
        {(S.ABORT_SESSION, None)},
    ),
    (
        "running, participant withdrawn: only stop and abort",
        replace(
            RUNNING, participant_status=ParticipantStatus.WITHDRAWN, tasks=tasks((PENDING, ARRIVED))
        ),
        (S.ABORT_SESSION, None),
        {(S.STOP, None), (S.ABORT_SESSION, None)},
    ),
]


@pytest.mark.parametrize(
    ("facts", "button", "allowed"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_allowed_steps_and_the_big_button(
    facts: SessionFacts, button: tuple[S | None, int | None], allowed: set[tuple[S, int | None]]
) -> None:
    result = plan(facts)
    assert {(a.step, a.task_number) for a in result.allowed} == allowed
    assert (result.next.action, result.next.task_number) == button
    assert result.next.message.strip()
    # the big button is always one of the allowed steps
    if result.next.action is not None:
        assert result.allows(result.next.action, result.next.task_number)
    # every step not allowed has a sentence, never an internal name
    for step in StepName:
        for number in (1, 2, 3):
            sentence = refusal(facts, step, number if STEPS[step].needs_task else None)
            if result.allows(step, number if STEPS[step].needs_task else None):
                assert sentence is None
            else:
                assert sentence and sentence[0].isupper() and sentence.endswith("."), sentence
                assert "top_of_" not in sentence and "_aisle" not in sentence, sentence


@pytest.mark.parametrize(
    ("facts", "words"),
    [
        (replace(RUNNING, tasks=tasks((PENDING, WAY))), "repeated after the link was lost"),
        (replace(RUNNING, tasks=tasks((RUN, ARRIVED))), "running again"),
        (replace(RUNNING, tasks=failed_by(FailureCause.STOPPED)), "stopped by the experimenter"),
        (replace(RUNNING, tasks=failed_by(FailureCause.OTHER)), "another reason than a lost"),
        (replace(RUNNING, status=SessionStatus.ABORTED, tasks=failed_by(LOST)), "is aborted"),
        (
            replace(RUNNING, tasks=tasks((DONE, INTERRUPTED), (PENDING, ARRIVED))),
            "Task 1 is already done",
        ),
    ],
    ids=["repeated", "repeat running", "stopped", "other failure", "aborted", "done"],
)
def test_a_late_report_of_the_robot_is_refused_once_the_task_moved_on(
    facts: SessionFacts, words: str
) -> None:
    sentence = refusal(facts, S.ACCEPT_LATE_RESULT, 1)
    assert sentence is not None and words in sentence, sentence


def test_the_big_button_says_a_late_report_may_still_come() -> None:
    message = plan(replace(RUNNING, tasks=failed_by(LOST))).next.message
    assert "own report of the crossing may still come" in message
    other = plan(replace(RUNNING, tasks=failed_by(FailureCause.OTHER))).next.message
    assert "may still come" not in other


def test_send_robot_is_refused_while_the_robot_is_on_its_way() -> None:
    facts = replace(RUNNING, tasks=tasks((PENDING, WAY)))
    sentence = refusal(facts, S.SEND_ROBOT, 1)
    assert sentence == (
        "The robot is already on its way to the top of the left aisle for task 1; wait for it "
        "to arrive, or stop it first."
    )
    assert refusal(facts, S.STOP) is None


def test_a_task_out_of_turn_names_the_current_task() -> None:
    facts = replace(RUNNING, tasks=tasks((PENDING, ARRIVED)))
    assert refusal(facts, S.START_TASK, 2) == (
        "Task 2 cannot start before task 1 is done (task 1 is pending)."
    )
    done_first = replace(RUNNING, tasks=tasks((DONE, INTERRUPTED), (PENDING, ARRIVED)))
    assert refusal(done_first, S.RETRY_TASK, 1) == (
        "Task 1 is already done; task 2 is the current task."
    )


def test_an_earlier_session_blocks_with_a_sentence_that_says_what_to_do() -> None:
    facts = replace(BASE, position=4, earlier_open=((2, SessionStatus.PENDING),))
    assert refusal(facts, S.START_SESSION) == (
        "Session 4 cannot start before session 2 is finished (session 2 is pending); "
        "run or abort session 2 first."
    )


def test_no_questionnaire_step_before_the_tasks_are_done() -> None:
    for facts in (BASE, RUNNING):
        assert refusal(facts, S.SAVE_NOTE) is not None
        assert refusal(facts, S.FINISH_SESSION) is not None


def test_place_words() -> None:
    assert place_words("top_of_left_aisle") == "the top of the left aisle"
    assert place_words("bottom_of_right_aisle") == "the bottom of the right aisle"
    assert place_words("charging_dock") == "the charging dock"


def test_every_step_has_one_name_and_a_label() -> None:
    assert {s.name for s in STEPS.values()} == set(StepName)
    assert all(s.label for s in STEPS.values())
    paths = [s.api_path for s in STEPS.values() if s.api_path]
    assert len(paths) == len(set(paths))


def test_an_aborted_session_says_aborted_once_and_offers_to_run_it_again() -> None:
    aborted = replace(
        RUNNING,
        status=SessionStatus.ABORTED,
        flag_reason="task 1: aborted: fire alarm\naborted: fire alarm",
    )
    message = plan(aborted).next.message
    assert message.startswith("The session was aborted: fire alarm. Run it again")
    assert "aborted: aborted" not in message
    again = plan(replace(aborted, rerun_attempt=2)).next.message
    assert again.endswith("It is run again (attempt 2).")
    assert refusal(replace(aborted, rerun_attempt=2), S.RERUN_SESSION) == (
        "Session 1 is already run again (attempt 2)."
    )
    assert "only once it is aborted" in (refusal(RUNNING, S.RERUN_SESSION) or "")
