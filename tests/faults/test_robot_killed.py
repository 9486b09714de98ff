"""The robot-controller process dies mid-task under a real server: shown, flagged, nothing else.

A real ``study-app serve`` drives a real ``study-app robot`` (real time, so the task is still
running) over ``STUDY_APP_ROBOT_URL``. The robot process gets SIGKILL during task 1: within 2 s
the dashboard's status (HTTP and live WebSocket) says the robot is not connected, the task is
failed and flagged with the reason, and the rest of the app goes on - health, the dashboard
pages and another participant's questionnaire.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import pytest
import websockets

from tests.faults._harness import Server, add_user, enrol, login, questionnaire_links
from tests.robot_link._harness import RobotServerProcess

pytestmark = pytest.mark.slow

SHOWN_WITHIN_S = 2.0


def _until(check: Callable[[], bool], *, timeout_s: float, what: str) -> float:
    started = time.monotonic()
    while not check():
        assert time.monotonic() - started < timeout_s, f"{what}: not within {timeout_s} s"
        time.sleep(0.05)
    return time.monotonic() - started


async def _live_state(url: str, cookie: str) -> str:
    async with websockets.connect(url, additional_headers={"Cookie": cookie}) as sock:
        while True:
            message = json.loads(await asyncio.wait_for(sock.recv(), 5))
            if message.get("type") == "status":
                return str(message["state"])


def test_killed_robot_process_is_shown_and_flagged_and_nothing_else_breaks(
    sqlite_url: str, tmp_path: Path
) -> None:
    other = questionnaire_links(sqlite_url, 1, prefix="OTHER")[0]
    add_user(sqlite_url, "alice")
    robot = RobotServerProcess(fast=False, seed=1).start()
    try:
        server = Server(
            database_url=sqlite_url, workdir=tmp_path, env_extra={"STUDY_APP_ROBOT_URL": robot.url}
        )
        with server:
            client = httpx.Client(base_url=server.url, timeout=30)
            headers = login(client, "alice")
            session_id = enrol(client, headers, "P01")["next_session_id"]
            assert client.post(f"/api/sessions/{session_id}/start", headers=headers).is_success
            waited = client.get(
                f"/api/sessions/{session_id}/wait",
                params={"action": "start_task", "timeout_s": 30},
            )
            assert waited.status_code == 200, waited.text
            started = client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
            assert started.status_code == 200, started.text
            time.sleep(1.0)

            robot.kill()
            status = lambda: client.get("/api/live/status").json()  # noqa: E731
            seconds = _until(
                lambda: status()["state"] != "connected",
                timeout_s=SHOWN_WITHIN_S,
                what="the dashboard showing the dead robot",
            )
            assert seconds <= SHOWN_WITHIN_S
            ws_url = server.url.replace("http://", "ws://") + "/api/live/ws"
            cookie = "; ".join(f"{k}={v}" for k, v in client.cookies.items())
            assert asyncio.run(_live_state(ws_url, cookie)) != "connected"

            def task_failed() -> bool:
                task = client.get(f"/api/sessions/{session_id}").json()["tasks"][0]
                return bool(task["status"] == "failed")

            _until(task_failed, timeout_s=SHOWN_WITHIN_S, what="the task being failed")
            state = client.get(f"/api/sessions/{session_id}").json()
            assert state["tasks"][0]["flagged"]
            assert "connection to the robot was lost" in state["tasks"][0]["flag_reason"]
            assert state["next"]["action"] == "retry_task"
            assert "connection to the robot was lost" in state["flag_reason"]

            # Nothing else breaks.
            assert client.get("/healthz").status_code == 200
            assert client.get(f"/sessions/{session_id}").status_code == 200
            assert client.get("/api/participants").status_code == 200
            assert client.get(f"/q/{other.token}").status_code == 200
            for item_id in other.item_ids:
                body = {"item_id": item_id, "value": 5, "elapsed_ms": 5000}
                answer = client.post(f"/api/q/{other.token}/answers", json=body)
                assert answer.status_code == 200, answer.text
            assert client.post(f"/api/q/{other.token}/submit", json={}).status_code == 200
            # A robot command now is refused with a reason, not a hang or a 500.
            retry = client.post(f"/api/sessions/{session_id}/tasks/1/retry", headers=headers)
            assert retry.status_code == 502 and "not connected" in retry.text
            client.close()
    finally:
        robot.stop()
