"""A robot written from the protocol document alone runs whole sessions behind the app, and
each way a robot can break the document ends as the document promises.

The robot (``independent_robot.py``) imports nothing of ``study_app``; the app talks to it
over a real WebSocket through ``STUDY_APP_ROBOT_URL`` exactly as to a lab's robot.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from sqlmodel import Session, col, select

from study_app.models import AuditEvent, CrossingMetrics, RobotCommand, TelemetrySample
from study_app.robot.link.transports.websocket import RemoteTiming
from study_app.settings import Settings
from tests.dashboard.conftest import enrol, login, run_tasks, wait
from tests.robot_link.independent_robot import IndependentRobot, Misbehaviour

pytestmark = pytest.mark.slow

# Deadlines from the protocol's timing rules (docs/robot-protocol.md), not guesses: what the
# app promises, so a loaded machine that keeps the promise does not fail these tests.
TIMING = RemoteTiming()
# a robot that comes up (or back) is connected by then: the longest back-off wait, one
# connection attempt, and the hello and configure acknowledgements
CONNECT_S = TIMING.reconnect_max_delay_s + TIMING.connect_timeout_s + 2 * TIMING.ack_timeout_s
# a robot that goes away is noticed by then (drop detection, checked every watchdog period)
DROP_S = TIMING.drop_timeout_s + TIMING.watchdog_period_s
# a command is acknowledged by then
ACK_S = TIMING.ack_timeout_s


@pytest.fixture
def robots() -> Iterator[Callable[..., IndependentRobot]]:
    started: list[IndependentRobot] = []

    def start(misbehaviour: Misbehaviour | None = None, *, port: int = 0) -> IndependentRobot:
        robot = IndependentRobot(misbehaviour, port=port).start()
        started.append(robot)
        return robot

    yield start
    for robot in started:
        robot.stop()


def _app(settings: Settings, url: str, **extra: Any) -> Any:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    return TestClient(create_app(settings.model_copy(update={"robot_url": url, **extra})))


def _until(check: Callable[[], bool], *, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline, f"{what}: not within {timeout_s} s"
        time.sleep(0.05)


def _audit(db: Session, action: str) -> list[AuditEvent]:
    db.expire_all()
    return list(db.exec(select(AuditEvent).where(AuditEvent.action == action)).all())


def _link_events(db: Session) -> list[tuple[str, dict[str, Any]]]:
    """What the link went through (drops, refusals, late reports): for failure messages."""
    db.expire_all()
    return [
        (e.action, e.details)
        for e in db.exec(select(AuditEvent).order_by(col(AuditEvent.id))).all()
        if e.action.startswith(("robot.", "task.late", "task.flag")) and e.action != "robot.go_to"
    ]


def _connected(client: Any) -> None:
    """Wait until the app's link is up (on a loaded machine the first connect may be retried)."""
    status = lambda: client.get("/api/live/status").json()["state"]  # noqa: E731
    _until(lambda: status() == "connected", timeout_s=CONNECT_S, what="connecting to the robot")


def _start_first_task(client: Any, headers: dict[str, str]) -> int:
    _connected(client)
    session_id = int(enrol(client, headers, "P01")["sessions"][0]["id"])
    started = client.post(f"/api/sessions/{session_id}/start", headers=headers)
    assert started.status_code == 200, started.text
    wait(client, session_id, "start_task")
    task = client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
    assert task.status_code == 200, task.text
    return session_id


@pytest.mark.parametrize("people_only", [False, True], ids=["with-truth", "people-only"])
def test_a_whole_session_with_every_task_checked(
    app_settings: Settings,
    users: None,
    app_db: Session,
    robots: Callable[..., IndependentRobot],
    people_only: bool,
) -> None:
    """people-only: what a real robot sends - no person_truth, no metrics, a tracker's
    people[] with changing ids, missed ticks and nobody seen behind the robot (issue 20)."""
    robot = robots(Misbehaviour(people_only=people_only))
    conditions = set()
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        _connected(client)
        # The first sessions of four participants cover the four conditions (Latin square).
        for number in range(1, 5):
            session = enrol(client, headers, f"P0{number}")["sessions"][0]
            conditions.add(session["condition"])
            state = run_tasks(client, headers, session["id"])
            assert state["status"] == "questionnaire"
            for task in state["tasks"]:
                # What the protocol promises, whatever the load: every sample the robot
                # numbered is stored, in order - seq gaps are resumed, and a drop mid-task
                # is bridged by the robot's late report (the stored crossing is then whole).
                sent = robot.samples_sent[f"task-{task['id']}"]
                assert task["samples"] == sent, (task, _link_events(app_db))
                # every task checked: the condition was seen in the telemetry, nothing flagged
                assert task["condition_shown"] is True, task
                assert not task["flag_reason"], (task, _link_events(app_db))
    assert len(conditions) == 4
    rows = app_db.exec(select(CrossingMetrics)).all()
    assert len(rows) == 12
    for row in rows:
        # the robot sent "metrics": null; the app computed them from the stored telemetry
        assert row.metrics["provenance"]["computed_by"] == "app"
        assert row.metrics["provenance"]["robot_metrics"] is None
        assert row.metrics["person_got_past"] and row.metrics["reached_goal"]
        assert row.metrics["person_source"] == ("tracked" if people_only else "truth")
        assert row.metrics["crossing_undecided"] is None
    kinds = [c.kind for c in app_db.exec(select(RobotCommand).order_by(col(RobotCommand.id)))]
    assert kinds[:2] == ["configure", "go_to"] and kinds.count("start_task") == 12


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _finished_first_task(client: Any, session_id: int) -> dict[str, Any]:
    state = wait(client, session_id, "start_task", "retry_task", "questionnaire", timeout_s=30)
    task: dict[str, Any] = state["tasks"][0]
    assert task["status"] in ("done", "failed"), task
    return task


def test_nan_absurd_and_backwards_samples_are_refused_flagged_and_never_stored(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    from sqlalchemy import text

    robot = robots(Misbehaviour(nan_sample_at=30, absurd_sample_at=40, backwards_t_at=50))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        task = _finished_first_task(client, session_id)
        assert task["status"] == "done"
        reason = task["flag_reason"]
        assert "3 robot protocol problems" in reason, reason
        assert "NaN is not JSON" in reason
        page = client.get(f"/sessions/{session_id}").text
        assert "robot protocol problems" in page
    refused = _audit(app_db, "robot.message_refused")
    reasons = " | ".join(e.details["reason"] for e in refused)
    assert len(refused) == 3, reasons
    assert "x_m" in reasons and "less than or equal to 1000" in reasons
    assert "t_s went from" in reasons
    # what is stored is valid JSON, in range: a whole-table json_extract works
    values = app_db.exec(
        text("SELECT json_extract(data, '$.robot_pose.x_m') FROM telemetry_sample")  # type: ignore[call-overload]
    ).all()
    assert values and max(abs(v[0]) for v in values) < 10
    times = [r.t_s for r in app_db.exec(select(TelemetrySample).order_by(col(TelemetrySample.id)))]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))


def test_a_configure_ack_with_another_condition_is_refused(
    app_settings: Settings, users: None, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(wrong_condition_ack=True))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        _connected(client)
        session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
        started = client.post(f"/api/sessions/{session_id}/start", headers=headers)
        assert started.status_code == 502, started.text
        assert "acknowledged the condition" in started.json()["detail"]
    assert "go_to" not in robot.commands  # the session never went on with a wrong condition


def test_an_early_task_done_is_refused_and_fails_the_task(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(early_task_done_after=23))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        task = _finished_first_task(client, session_id)
        assert task["status"] == "failed"
        assert "task_done refused" in task["flag_reason"]
        assert "24 samples" in task["flag_reason"]  # 23 and the last, "idle" one
    assert app_db.exec(select(CrossingMetrics)).first() is None  # nothing stored as a result
    assert _audit(app_db, "robot.task_done_refused")


def test_a_task_done_for_an_unknown_task_is_refused(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(unknown_task_done=True))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        task = _finished_first_task(client, session_id)
        # the real task ran on and was checked; the stray report changed nothing
        assert task["status"] == "done" and task["condition_shown"] and not task["flag_reason"]
    refusals = _audit(app_db, "robot.task_done_refused")
    assert any("task-99999" in e.details["reason"] for e in refusals)


def test_a_fault_without_task_ref_fails_the_running_task_with_its_text(
    app_settings: Settings, users: None, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(fault_at=30))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        task = _finished_first_task(client, session_id)
        assert task["status"] == "failed"
        assert "bumper pressed" in task["flag_reason"]
        assert "bumper pressed" in client.get(f"/sessions/{session_id}").text


def test_a_seq_gap_is_resumed_and_the_task_is_whole(
    app_settings: Settings, users: None, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(skip_seq_once=100))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        task = _finished_first_task(client, session_id)
        assert task["status"] == "done" and task["condition_shown"], task
        assert not task["flag_reason"], task
    assert robot.commands.count("resume") == 2  # the first after hello, one for the gap


def test_events_the_robot_cannot_replay_flag_the_task(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(lose_events_once=100))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        task = _finished_first_task(client, session_id)
        assert "100 robot events after" in task["flag_reason"], task
    assert _audit(app_db, "robot.events_missed")


def test_partial_metrics_are_replaced_by_the_apps_and_kept_beside(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(partial_metrics=True))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        task = _finished_first_task(client, session_id)
        assert task["status"] == "done" and task["condition_shown"], task
    row = app_db.exec(select(CrossingMetrics)).one()
    provenance = row.metrics["provenance"]
    assert provenance["computed_by"] == "app"
    assert provenance["robot_metrics"] == {
        "collision": False,
        "reached_goal": True,
        "crossing_s": 1.0,
    }
    assert len(provenance["missing_from_robot"]) == 25
    assert row.metrics["crossing_s"] != 1.0  # the app's own measure is what is stored


def test_a_robot_switched_on_after_the_app_is_connected(
    app_settings: Settings, users: None, robots: Callable[..., IndependentRobot]
) -> None:
    port = _free_port()
    with _app(app_settings, f"ws://127.0.0.1:{port}") as client:
        headers = login(client, "alice")
        status = lambda: client.get("/api/live/status").json()  # noqa: E731
        assert status()["state"] == "disconnected"
        time.sleep(1.0)  # a few refused attempts first: the back-off has grown
        assert status()["state"] == "disconnected"
        robots(port=port)
        _until(lambda: status()["state"] == "connected", timeout_s=CONNECT_S, what="connecting")
        session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
        state = run_tasks(client, headers, session_id)
        assert all(t["condition_shown"] for t in state["tasks"])


def test_a_swapped_robot_is_noticed_and_shown(
    app_settings: Settings, users: None, app_db: Session, robots: Callable[..., IndependentRobot]
) -> None:
    first = robots()
    with _app(app_settings, first.url) as client:
        login(client, "alice")
        status = lambda: client.get("/api/live/status").json()  # noqa: E731
        _until(lambda: status()["state"] == "connected", timeout_s=CONNECT_S, what="connecting")
        assert status()["instance_id"] == first.instance_id
        first.stop()
        second = robots(port=first.port)
        _until(
            lambda: status()["instance_id"] == second.instance_id,
            timeout_s=DROP_S + CONNECT_S,
            what="the swap",
        )
        changed = status()["instance_changed"]
        assert changed["from"] == first.instance_id and changed["to"] == second.instance_id
        # the live view has the place the dashboard's script writes it into
        assert 'id="robot-instance"' in client.get("/live").text
    assert _audit(app_db, "robot.instance_changed")


def test_a_token_is_required_when_the_robot_has_one(
    app_settings: Settings, users: None, robots: Callable[..., IndependentRobot]
) -> None:
    robot = robots(Misbehaviour(token="lab-secret"))
    with _app(app_settings, robot.url, robot_token="wrong") as client:
        login(client, "alice")
        status = lambda: client.get("/api/live/status").json()  # noqa: E731
        _until(
            lambda: "wrong or missing token" in (status()["error"] or ""),
            timeout_s=CONNECT_S,
            what="the refusal shown",
        )
        assert status()["state"] == "disconnected"
    with _app(app_settings, robot.url, robot_token="lab-secret") as client:
        login(client, "alice")
        status = lambda: client.get("/api/live/status").json()  # noqa: E731
        _until(lambda: status()["state"] == "connected", timeout_s=CONNECT_S, what="connecting")


@pytest.mark.parametrize("step", ["stop", "abort"])
def test_stop_and_abort_stop_the_robot_mid_task(
    app_settings: Settings, users: None, robots: Callable[..., IndependentRobot], step: str
) -> None:
    robot = robots(Misbehaviour(realtime=True))
    with _app(app_settings, robot.url) as client:
        headers = login(client, "alice")
        session_id = _start_first_task(client, headers)
        _until(lambda: robot.activity == "task", timeout_s=ACK_S, what="the task starting")
        # mid-task: half a second of its telemetry sent (10 Hz), however slow the machine
        _until(lambda: sum(robot.samples_sent.values()) >= 5, timeout_s=ACK_S, what="telemetry")
        response = client.post(
            f"/api/sessions/{session_id}/{step}", json={"reason": "test"}, headers=headers
        )
        assert response.status_code == 200, response.text
        _until(lambda: robot.activity == "idle", timeout_s=ACK_S, what="the robot stopping")
        assert "stop" in robot.commands
        task = client.get(f"/api/sessions/{session_id}").json()["tasks"][0]
        assert task["status"] == "failed"
