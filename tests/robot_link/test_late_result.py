"""A crossing cut off by a lost link: the robot's own late report completes the task - when it
is genuine and nobody has moved the task on since.

The robot is the independent one (written from docs/robot-protocol.md alone), behind the app
over a real WebSocket. It freezes (its whole process hangs, like SIGSTOP) or its connection
goes silent (a dead network) during the first task; the app's client drops the link after
1.5 s of silence and fails the task, the robot runs the crossing to its end and, once the
client is back, replays the rest of the telemetry and its ``task_done``.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterator

import pytest
from sqlmodel import Session, col, select

from study_app.models import AuditEvent, TelemetrySample
from study_app.settings import Settings
from tests.dashboard.conftest import login, wait
from tests.robot_link._harness import RobotServerProcess
from tests.robot_link.independent_robot import IndependentRobot, Misbehaviour
from tests.robot_link.test_independent_robot import _app, _start_first_task, _until

pytestmark = pytest.mark.slow

LINK_LOST = "the connection to the robot was lost during the task"


@pytest.fixture
def robots() -> Iterator[Callable[..., IndependentRobot]]:
    started: list[IndependentRobot] = []

    def start(misbehaviour: Misbehaviour | None = None) -> IndependentRobot:
        robot = IndependentRobot(misbehaviour).start()
        started.append(robot)
        return robot

    yield start
    for robot in started:
        robot.stop()


def _audit(db: Session, action: str) -> list[AuditEvent]:
    db.expire_all()
    statement = select(AuditEvent).where(AuditEvent.action == action).order_by(col(AuditEvent.id))
    return list(db.exec(statement).all())


def _failed_by_the_drop(db: Session) -> AuditEvent:
    """The audit entry of task 1 failing because the link dropped (it must have happened)."""
    flags = [e for e in _audit(db, "task.flag") if e.details.get("reason") == LINK_LOST]
    assert len(flags) == 1, [e.details for e in _audit(db, "task.flag")]
    assert flags[0].details["cause"] == "link_lost"
    return flags[0]


@pytest.mark.parametrize(
    "misbehaviour",
    [
        Misbehaviour(realtime=True, freeze_at=30, freeze_s=3.0),
        Misbehaviour(silent_at=60),
    ],
    ids=["frozen robot", "silent connection"],
)
def test_the_robots_late_report_completes_the_task_and_resolves_the_flag(
    app_settings: Settings,
    users: None,
    app_db: Session,
    robots: Callable[..., IndependentRobot],
    misbehaviour: Misbehaviour,
) -> None:
    robot = robots(misbehaviour)
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        # task 1 failed with the drop, then the late report completed it and the robot was
        # sent on to task 2's place
        state = wait(client, session_id, "start_task", timeout_s=60)
        assert state["next"]["task_number"] == 2, state["next"]
        task = state["tasks"][0]
        assert task["status"] == "done", task
        assert task["condition_shown"] is True, task  # checked as usual
        assert not task["flag_reason"], task
        lost = [f for f in state["flags"] if f["reason"] == LINK_LOST and f["task_number"] == 1]
        assert len(lost) == 1, state["flags"]
        assert lost[0]["state"] == "resolved" and lost[0]["reviewed_by"] == "system"
        assert (
            "own report came" in lost[0]["note"] and "same controller instance" in lost[0]["note"]
        )
        assert not [f for f in state["flags"] if f["state"] == "open"], state["flags"]
    _failed_by_the_drop(app_db)
    accepted = _audit(app_db, "task.late_result_accepted")
    assert len(accepted) == 1
    late = accepted[0].details
    assert late["instance_id"] == robot.instance_id
    assert late["samples_after_drop"] > 0
    if misbehaviour.realtime:
        # 30 samples at 10 Hz came before the freeze; the rest were replayed after it
        assert late["samples_before_drop"] >= 25, late
    resolved = _audit(app_db, "flag.resolve")
    assert [e.actor for e in resolved] == ["system"]
    # the whole crossing is stored: what the robot sent, before and after the drop
    stored = app_db.exec(select(TelemetrySample).where(TelemetrySample.task_id == task["id"])).all()
    assert len(stored) == late["samples_before_drop"] + late["samples_after_drop"]
    assert not _audit(app_db, "task.late_result_refused")


def test_after_a_retry_the_late_report_is_refused_and_the_retry_counts(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    # A short freeze early in a real-time crossing: the link is back while the robot still
    # drives the old crossing, and the experimenter repeats the task before it ends.
    # (the repeat need not run in real time: only what happens to the old crossing is timed)
    robot = robots(
        Misbehaviour(realtime=True, realtime_first_task_only=True, freeze_at=20, freeze_s=2.5)
    )
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        wait(client, session_id, "retry_task", timeout_s=15)
        _until(
            lambda: client.get("/api/live/status").json()["state"] == "connected",
            timeout_s=15,
            what="the link coming back",
        )
        assert robot.activity == "task"  # the old crossing still runs
        retried = client.post(f"/api/sessions/{session_id}/tasks/1/retry", headers=headers)
        # the retry is kept; sending the robot back is refused while it still drives
        assert retried.status_code in (200, 502, 503), retried.text
        _until(lambda: bool(_audit(app_db, "task.late_result_refused")), timeout_s=30, what="x")
        refused = _audit(app_db, "task.late_result_refused")
        assert len(refused) == 1
        assert "repeated after the link was lost" in refused[0].details["reason"]
        assert refused[0].actor == "system"
        state = client.get(f"/api/sessions/{session_id}").json()
        assert state["tasks"][0]["status"] == "pending"  # not resurrected
        # the retry is unaffected: the robot goes back, the repeat runs and is checked
        _until(lambda: robot.activity == "idle", timeout_s=10, what="the old crossing ending")
        if state["next"]["action"] == "send_robot":
            sent = client.post(f"/api/sessions/{session_id}/tasks/1/send-robot", headers=headers)
            assert sent.status_code == 200, sent.text
        wait(client, session_id, "start_task", timeout_s=30)
        started = client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
        assert started.status_code == 200, started.text
        state = wait(client, session_id, "start_task", timeout_s=60)
        assert state["next"]["task_number"] == 2
        task = state["tasks"][0]
        assert task["status"] == "done" and task["condition_shown"] is True, task
    assert not _audit(app_db, "task.late_result_accepted")
    assert len(_audit(app_db, "task.start")) == 2


def test_a_late_report_from_another_controller_instance_is_refused(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(freeze_at=60, freeze_s=3.0, new_instance_after_freeze=True))
    first_instance = robot.instance_id
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        _until(
            lambda: bool(_audit(app_db, "task.late_result_refused")), timeout_s=30, what="refusal"
        )
        state = client.get(f"/api/sessions/{session_id}").json()
        task = state["tasks"][0]
        assert task["status"] == "failed" and task["flag_reason"] == LINK_LOST, task
        assert state["next"]["action"] == "retry_task"
    assert robot.instance_id != first_instance
    refused = _audit(app_db, "task.late_result_refused")
    assert len(refused) == 1
    reason = refused[0].details["reason"]
    assert "another controller instance" in reason and first_instance in reason, reason
    assert not _audit(app_db, "task.late_result_accepted")
    assert _audit(app_db, "robot.instance_changed")


@pytest.mark.timeout(180)
def test_our_robot_frozen_mid_crossing_delivers_it_when_it_thaws(
    app_settings: Settings,
    users: None,
    app_db: Session,
    robot_server_factory: Callable[..., RobotServerProcess],
) -> None:
    """The real ``study-app robot`` process stopped with SIGSTOP mid-crossing, then SIGCONT."""
    server = robot_server_factory(fast=False)  # real time: the crossing takes ~15 s
    with _app(app_settings, server.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        time.sleep(2.0)
        server.signal(signal.SIGSTOP)
        try:
            wait(client, session_id, "retry_task", timeout_s=15)  # the drop failed the task
        finally:
            time.sleep(1.0)
            server.signal(signal.SIGCONT)
        # the late report completed task 1 and sent the robot on to task 2's place (its drive
        # there, ~15 s in real time, is not waited for: "stop" is offered while it drives)
        state = wait(client, session_id, "start_task", "stop", timeout_s=90)
        assert state["next"]["task_number"] == 2, state["next"]
        assert state["next"]["waiting"] in ("robot", None), state["next"]
        task = state["tasks"][0]
        assert task["status"] == "done" and task["condition_shown"] is True, task
        assert not task["flag_reason"], task
    _failed_by_the_drop(app_db)
    (accepted,) = _audit(app_db, "task.late_result_accepted")
    assert accepted.details["samples_before_drop"] >= 10, accepted.details
    assert accepted.details["samples_after_drop"] > 0


def test_an_app_starved_mid_crossing_stores_every_sample(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    """The app's own event loop stalls for 2.5 s mid-crossing - what a machine at load 13 does
    to it: its watchdog may take the silence for a drop. Either way no sample is lost: the
    task is completed with every sample the robot sent, unflagged."""
    robot = robots(Misbehaviour(realtime=True))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        time.sleep(3.0)

        async def stall() -> None:
            time.sleep(2.5)  # blocks the app's event loop, as a starved process would be

        client.portal.call(stall)
        state = wait(client, session_id, "start_task", timeout_s=60)
        assert state["next"]["task_number"] == 2, state["next"]
        task = state["tasks"][0]
        assert task["samples"] == robot.samples_sent[f"task-{task['id']}"], task
        assert task["status"] == "done" and task["condition_shown"] is True, task
        assert not task["flag_reason"], task
