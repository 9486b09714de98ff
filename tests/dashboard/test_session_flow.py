"""The session flow where the real robot departs from the script: stop, retry, send again,
abort while driving, and the long poll's timeout (a robot the test drives by hand)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from study_app.settings import Settings
from tests.dashboard.conftest import enrol, login, wait
from tests.dashboard.fakes import ManualRobot


@pytest.fixture
def manual(app_settings: Settings, users: None) -> Iterator[tuple[Any, ManualRobot]]:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    robot = ManualRobot()
    with TestClient(create_app(app_settings, robot_client=robot)) as client:
        yield client, robot


def _kinds(robot: ManualRobot) -> list[str]:
    return [kind for kind, _arg in robot.commands]


def test_send_again_is_refused_while_the_robot_is_on_its_way(
    manual: tuple[Any, ManualRobot],
) -> None:
    client, robot = manual
    headers = login(client, "alice")
    session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
    state = client.post(f"/api/sessions/{session_id}/start", headers=headers).json()
    # the robot drives: no "send the robot" anywhere, stop is offered
    assert state["next"]["waiting"] == "robot"
    assert state["next"]["action"] == "stop"
    assert "send_robot" not in {a["step"] for a in state["allowed"]}
    again = client.post(f"/api/sessions/{session_id}/tasks/1/send-robot", headers=headers)
    assert again.status_code == 409
    assert "already on its way to the top of the left aisle" in again.json()["detail"]
    assert _kinds(robot).count("go_to") == 1, "the refused step sent nothing"
    page = client.get(f"/sessions/{session_id}").text
    assert "btn-send-robot" not in page
    assert "robot on its way to the top of the left aisle" in page

    # stopping on the way interrupts the drive: now the robot can be sent again
    stopped = client.post(f"/api/sessions/{session_id}/stop", json={}, headers=headers).json()
    assert _kinds(robot)[-1] == "stop"
    assert stopped["next"]["action"] == "send_robot"
    assert stopped["tasks"][0]["robot_leg"] == "interrupted"
    # an arrival reported after the stop answers no drive of ours
    robot.emit("arrived", {"place": "top_of_left_aisle"})
    time.sleep(0.3)
    assert client.get(f"/api/sessions/{session_id}").json()["next"]["action"] == "send_robot"
    sent = client.post(f"/api/sessions/{session_id}/tasks/1/send-robot", headers=headers)
    assert sent.status_code == 200, sent.text
    robot.emit("arrived", {"place": "top_of_left_aisle"})
    assert wait(client, session_id, "start_task", timeout_s=10)["next"]["task_number"] == 1


def test_stop_retry_then_the_task_finishes(manual: tuple[Any, ManualRobot]) -> None:
    client, robot = manual
    headers = login(client, "alice")
    session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
    client.post(f"/api/sessions/{session_id}/start", headers=headers)
    robot.emit("arrived", {"place": "top_of_left_aisle"})
    wait(client, session_id, "start_task", timeout_s=10)
    assert client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers).is_success
    state = client.post(
        f"/api/sessions/{session_id}/stop", json={"reason": "tripped"}, headers=headers
    ).json()
    assert state["tasks"][0]["status"] == "failed"
    assert state["next"]["action"] == "retry_task"
    retried = client.post(f"/api/sessions/{session_id}/tasks/1/retry", headers=headers).json()
    # the retry sent the robot back; while it drives there is nothing to send
    assert retried["next"]["waiting"] == "robot"
    assert (
        client.post(f"/api/sessions/{session_id}/tasks/1/send-robot", headers=headers).status_code
        == 409
    )
    assert (
        client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers).status_code == 409
    )
    robot.emit("arrived", {"place": "top_of_left_aisle"})
    wait(client, session_id, "start_task", timeout_s=10)
    assert client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers).is_success
    ref = robot.last("start_task")["task_ref"]
    condition = robot.configured()
    robot.cross(ref, rotation=condition.rotation, slide=condition.slide)
    deadline = time.monotonic() + 10
    while robot.last("go_to") != "top_of_right_aisle" and time.monotonic() < deadline:
        time.sleep(0.05)
    robot.emit("arrived", {"place": "top_of_right_aisle"})
    state = wait(client, session_id, "start_task", timeout_s=10)
    assert state["tasks"][0]["status"] == "done"
    assert state["next"]["task_number"] == 2
    # the stop stays on record, resolved by the successful repeat (its telemetry showed the
    # condition, so the repeat itself carries no flag)
    [flag] = [f for f in state["flags"] if f["kind"] == "session"]
    assert flag["task_number"] == 1
    assert flag["reason"] == "stopped by alice: tripped" and flag["task_number"] == 1
    assert flag["state"] == "resolved"


def test_aborting_while_the_robot_drives_stops_it(manual: tuple[Any, ManualRobot]) -> None:
    client, robot = manual
    headers = login(client, "alice")
    session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
    client.post(f"/api/sessions/{session_id}/start", headers=headers)
    aborted = client.post(
        f"/api/sessions/{session_id}/abort",
        json={"reason": "participant feels unwell"},
        headers=headers,
    )
    assert aborted.status_code == 200, aborted.text
    assert aborted.json()["status"] == "aborted"
    assert _kinds(robot)[-1] == "stop"
    # and while a task runs
    second = enrol(client, headers, "P02")["sessions"][0]["id"]
    client.post(f"/api/sessions/{second}/start", headers=headers)
    robot.emit("arrived", {"place": "top_of_left_aisle"})
    wait(client, second, "start_task", timeout_s=10)
    client.post(f"/api/sessions/{second}/tasks/1/start", headers=headers)
    n_stops = _kinds(robot).count("stop")
    client.post(f"/api/sessions/{second}/abort", json={"reason": "fire alarm"}, headers=headers)
    assert _kinds(robot).count("stop") == n_stops + 1
    state = client.get(f"/api/sessions/{second}").json()
    assert state["tasks"][0]["status"] == "failed"
    assert client.post(f"/api/sessions/{second}/stop", json={}, headers=headers).status_code == 409


def test_no_questionnaire_link_before_the_tasks(manual: tuple[Any, ManualRobot]) -> None:
    client, robot = manual
    headers = login(client, "alice")
    session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
    early = client.post(f"/api/sessions/{session_id}/questionnaire", headers=headers)
    assert early.status_code == 409, early.text
    assert "after the session's tasks" in early.json()["detail"]
    client.post(f"/api/sessions/{session_id}/start", headers=headers)
    assert (
        client.post(f"/api/sessions/{session_id}/questionnaire", headers=headers).status_code == 409
    )


def test_the_long_poll_ends_at_its_timeout_despite_status_ticks(
    manual: tuple[Any, ManualRobot],
) -> None:
    client, robot = manual
    headers = login(client, "alice")
    session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
    started = time.monotonic()
    response = client.get(
        f"/api/sessions/{session_id}/wait", params={"action": ["start_task"], "timeout_s": 1.5}
    )
    elapsed = time.monotonic() - started
    assert response.status_code == 408
    assert "still waiting after 1.5 s" in response.json()["detail"]
    assert 1.4 < elapsed < 4.0, elapsed


def test_waiting_polls_hold_no_database_connection(app_settings: Settings, users: None) -> None:
    """More waiting polls than the pool has connections: the server still answers."""
    from fastapi.testclient import TestClient
    from sqlalchemy.pool import QueuePool

    from study_app.app import create_app

    app = create_app(app_settings, robot_client=ManualRobot())
    pool = app.state.engine.pool
    size = pool.size() + pool._max_overflow if isinstance(pool, QueuePool) else 5
    with TestClient(app) as client:
        headers = login(client, "alice")
        session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
        results: list[int] = []

        def poll() -> None:
            r = client.get(
                f"/api/sessions/{session_id}/wait",
                params={"action": ["start_task"], "timeout_s": 8},
            )
            results.append(r.status_code)

        threads = [threading.Thread(target=poll) for _ in range(size + 4)]
        for thread in threads:
            thread.start()
        # Each poll reads the session once, then waits without a connection: once they have
        # all started waiting (a few seconds on a loaded machine), none is checked out.
        deadline = time.monotonic() + 6.0
        while app.state.engine.pool.checkedout() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert app.state.engine.pool.checkedout() == 0
        assert all(thread.is_alive() for thread in threads), "the polls must still be waiting"
        health = client.get("/healthz")
        assert health.status_code == 200
        assert client.get(f"/api/sessions/{session_id}").status_code == 200
        for thread in threads:
            thread.join(15)
        assert results == [408] * len(threads)
