"""Two uvicorn workers on one PostgreSQL behave as one server.

``study-app serve --workers 2`` with the simulated robot: every request opens a new connection,
so the kernel hands them to either worker (each answer names its worker). Both workers serve the
login, the dashboard's state, the live status and the robot steps: one worker holds the robot
link, the other forwards its steps there and mirrors the robot's status. A whole session runs
with its requests spread over both; two experimenters pressing the same step on different
workers get one 200 and one 409; and when the worker holding the robot link is killed, the
other takes the link over.

Which worker the kernel hands a new connection to is chance, so the steps that must reach a
given worker go over a *pinned* connection: the test opens connections until one is answered by
that worker (``/healthz`` names it), then sends the step over that same kept-alive connection -
the holder is the ``worker_lease`` row's ``holder``.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlmodel import Session, func, select

from study_app.db import make_engine
from study_app.models import AuditEvent, ForwardedRequest, RobotCommand, WorkerLease
from tests.faults._harness import PASSWORD, Server, add_user, load_study

pytestmark = [pytest.mark.slow, pytest.mark.postgres]

WORKER = "x-study-app-worker"


class Browser:
    """A logged-in experimenter whose every request takes a new connection (any worker)."""

    def __init__(self, base_url: str, username: str) -> None:
        self.client = httpx.Client(
            base_url=base_url,
            timeout=60,
            limits=httpx.Limits(max_keepalive_connections=0),
        )
        response = self.client.post(
            "/api/auth/login", json={"username": username, "password": PASSWORD}
        )
        assert response.status_code == 200, response.text
        self.headers = {"X-CSRF-Token": response.json()["csrf_token"]}
        self.workers: set[str] = set()
        self.forwarded = 0  # answers made by the holder for the worker that was asked

    def _seen(self, response: httpx.Response) -> httpx.Response:
        names = response.headers.get_list(WORKER)
        self.workers.update(names)
        self.forwarded += len(set(names)) == 2
        return response

    def get(self, path: str, **kwargs: Any) -> httpx.Response:
        return self._seen(self.client.get(path, **kwargs))

    def post(self, path: str, json: Any = None) -> httpx.Response:
        return self._seen(self.client.post(path, headers=self.headers, json=json or {}))

    def pinned(self, worker: Callable[[str], bool], *, tries: int = 200) -> Pinned:
        """A kept-alive connection that ``worker`` (a test of its name) answers."""
        for _ in range(tries):
            client = httpx.Client(
                base_url=self.client.base_url, timeout=60, cookies=self.client.cookies
            )
            name = client.get("/healthz").headers[WORKER]
            if worker(name):
                return Pinned(client, name, self)
            client.close()
        raise AssertionError(f"no connection reached the worker wanted in {tries} tries")

    def wait(self, session_id: int, action: str) -> dict[str, Any]:
        response = self.get(
            f"/api/sessions/{session_id}/wait", params={"action": action, "timeout_s": 60}
        )
        assert response.status_code == 200, response.text
        result: dict[str, Any] = response.json()
        return result


class Pinned:
    """One kept-alive connection to one worker, with a browser's login."""

    def __init__(self, client: httpx.Client, worker: str, browser: Browser) -> None:
        self.client, self.worker, self.browser = client, worker, browser

    def post(self, path: str, json: Any = None) -> httpx.Response:
        response = self.client.post(path, headers=self.browser.headers, json=json or {})
        names = response.headers.get_list(WORKER)
        # the same connection, so the same worker answered (with the holder's name first
        # when it forwarded the step)
        assert names[-1] == self.worker, names
        return self.browser._seen(response)

    def close(self) -> None:
        self.client.close()


def _holder(database_url: str) -> str:
    """The worker holding the robot link now (the lease row)."""
    engine = make_engine(database_url)
    try:
        with Session(engine) as db:
            lease = db.get(WorkerLease, "robot")
            assert lease is not None and lease.holder, "nobody holds the robot lease"
            return lease.holder
    finally:
        engine.dispose()


def _count(database_url: str, statement: Any) -> int:
    engine = make_engine(database_url)
    try:
        with Session(engine) as db:
            return int(db.exec(statement).one())
    finally:
        engine.dispose()


def _until(check: Callable[[], bool], *, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline, f"{what}: not within {timeout_s} s"
        time.sleep(0.1)


def _both_workers(browser: Browser) -> None:
    """Until both workers have answered and both say the robot is connected."""
    connected: set[str] = set()

    def check() -> bool:
        response = browser.get("/api/live/status")
        if response.status_code == 200 and response.json()["connected"]:
            connected.add(response.headers[WORKER])
        return len(connected) == 2

    _until(check, timeout_s=30, what="both workers showing the connected robot")


def _pid_of(worker: str) -> int:
    return int(worker.split(":")[1])


def test_two_workers_on_one_postgres_behave_as_one(postgres_url: str, tmp_path: Path) -> None:
    load_study(postgres_url)
    add_user(postgres_url, "alice")
    add_user(postgres_url, "carol")
    server = Server(
        database_url=postgres_url,
        workdir=tmp_path,
        workers=2,
        env_extra={"STUDY_APP_ROBOT_SPEED": "fast"},
    )
    with server:
        alice = Browser(server.url, "alice")
        carol = Browser(server.url, "carol")  # logged in on either worker, valid on both
        _both_workers(alice)

        # A whole session, each request on whichever worker takes it.
        enrolled = alice.post("/api/participants", {"code": "P01", "age": 30})
        assert enrolled.status_code == 201, enrolled.text
        session_id = enrolled.json()["next_session_id"]
        assert alice.post(f"/api/sessions/{session_id}/start").status_code == 200
        holder = _holder(postgres_url)
        for number in (1, 2, 3):
            state = alice.wait(session_id, "start_task")
            assert state["next"]["task_number"] == number
            if number == 2:
                # Task 2 is started on the worker without the link, for certain: the step
                # goes through the forwarding table to the holder and is done there once.
                follower = carol.pinned(lambda name: name != holder)
                started = follower.post(f"/api/sessions/{session_id}/tasks/{number}/start")
                follower.close()
                assert started.headers.get_list(WORKER) == [holder, follower.worker]
                task_id = started.json()["tasks"][1]["id"]
            else:
                started = carol.post(f"/api/sessions/{session_id}/tasks/{number}/start")
            assert started.status_code == 200, started.text
        state = alice.wait(session_id, "questionnaire")
        assert [t["status"] for t in state["tasks"]] == ["done", "done", "done"]
        assert all(t["samples"] > 0 for t in state["tasks"])
        assert len(alice.workers | carol.workers) == 2, "the requests all went to one worker"
        assert carol.forwarded >= 1
        # done once: one start_task sent to the robot for task 2, one task.start in the audit
        # log, and the forwarding table emptied (the waiting worker deletes what it answered)
        starts = select(func.count()).where(
            RobotCommand.task_id == task_id, RobotCommand.kind == "start_task"
        )
        assert _count(postgres_url, starts) == 1
        audited = select(func.count()).where(
            AuditEvent.action == "task.start", AuditEvent.target_id == task_id
        )
        assert _count(postgres_url, audited) == 1
        assert _count(postgres_url, select(func.count()).select_from(ForwardedRequest)) == 0

        # The same step pressed on both workers at once: one wins, the other is told.
        second = alice.post("/api/participants", {"code": "P02", "age": 31}).json()
        holder = _holder(postgres_url)
        on_holder = alice.pinned(lambda name: name == holder)
        on_follower = carol.pinned(lambda name: name != holder)
        barrier = threading.Barrier(2)
        results: list[httpx.Response] = []

        def press(pinned: Pinned) -> None:
            barrier.wait()
            results.append(pinned.post(f"/api/sessions/{second['next_session_id']}/start"))

        threads = [threading.Thread(target=press, args=(p,)) for p in (on_holder, on_follower)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(60)
        on_holder.close()
        on_follower.close()
        assert sorted(r.status_code for r in results) == [200, 409], [r.text for r in results]
        assert {r.headers.get_list(WORKER)[-1] for r in results} == {holder, on_follower.worker}

        # The worker holding the robot link dies: the other one takes it over.
        os.kill(_pid_of(holder), signal.SIGKILL)

        def taken_over() -> bool:
            response = alice.get("/api/live/status")
            return (
                response.status_code == 200
                and response.json()["connected"]
                and _pid_of(response.headers[WORKER]) != _pid_of(holder)
            )

        _until(taken_over, timeout_s=20, what="another worker connecting the robot")
        state = alice.get(f"/api/sessions/{second['next_session_id']}").json()
        assert state["status"] == "running"  # the session's state is in the database
        alice.client.close()
        carol.client.close()
