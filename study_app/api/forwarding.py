"""Several workers: who holds the robot link, and robot steps handed to that worker.

`Ownership` runs in every worker's lifespan when ``STUDY_APP_WORKERS`` > 1. Each second it takes
or renews the robot lease (``services.workers.hold_lease``); the worker that holds it runs the
real `RobotLink`, mirrors its status for the others and answers their forwarded steps; every
other worker has a `FollowerLink`. When the holder stops (SIGTERM releases the lease, SIGKILL
lets it expire), another worker takes the lease and connects to the robot.

`ForwardRobotSteps` (ASGI middleware) sends every changing request to a session
(``/api/sessions/...`` and the dashboard's ``/sessions/...`` forms) that reaches a worker without
the link to the holder through the database, and answers with the holder's reply - so a step is
refused (409) or taken exactly as with one worker, whichever worker the browser reached. Only
requests with an experimenter's live login are forwarded (the others are refused here, as
with one worker), and a waiting worker answers 503 as soon as the worker that took its step
has lost the lease (it died while running it) instead of waiting for an answer that will never
come; it polls for the answer ever more slowly, at most twice a second. Every answer names the
worker that produced it in ``X-Study-App-Worker`` (for tests and logs).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
import re
import time
from collections.abc import Callable
from typing import Any

import anyio.to_thread
import httpx
from sqlalchemy.engine import Engine
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from study_app.services import workers
from study_app.services.robot_link import RobotLink

logger = logging.getLogger(__name__)

FORWARDED_PATHS = re.compile(r"^/(api/)?sessions/")
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
FORWARD_MARK = "study_app.forwarded"
WORKER_HEADER = b"x-study-app-worker"
_HOP_BY_HOP = frozenset({"content-length", "transfer-encoding", "connection", "keep-alive"})


class Ownership:
    """This worker's part in holding the robot link (see the module docstring)."""

    def __init__(self, app: Any, *, engine: Engine, make_link: Callable[[], RobotLink]) -> None:
        self.app = app
        self.engine = engine
        self.make_link = make_link
        self.me = workers.worker_id()
        self.holding = False
        self._loop_task: asyncio.Task[None] | None = None
        self._holder_tasks: list[asyncio.Task[None]] = []

    async def start(self) -> None:
        follower = workers.FollowerLink(engine=self.engine)
        await follower.start()
        self.app.state.robot_link = follower
        await self._tick()
        self._loop_task = asyncio.get_running_loop().create_task(self._run())

    async def _run(self) -> None:
        while True:
            await asyncio.sleep(workers.RENEW_EVERY_S)
            try:
                await self._tick()
            except Exception:  # a database outage: keep the role, try again
                logger.warning("renewing the robot lease failed", exc_info=True)

    async def _tick(self) -> None:
        held = await anyio.to_thread.run_sync(
            lambda: workers.hold_lease(engine=self.engine, holder=self.me)
        )
        if held and not self.holding:
            await self._become_holder()
        elif not held and self.holding:
            await self._become_follower()

    async def _become_holder(self) -> None:
        logger.info("worker %s holds the robot link", self.me)
        link = self.make_link()
        await link.start()
        previous, self.app.state.robot_link = self.app.state.robot_link, link
        await previous.close()
        self.holding = True
        loop = asyncio.get_running_loop()
        self._holder_tasks = [
            loop.create_task(workers.publish_status(link, engine=self.engine, holder=self.me)),
            loop.create_task(self._execute_forwarded()),
        ]

    async def _become_follower(self) -> None:
        logger.warning("worker %s lost the robot lease", self.me)
        await self._stop_holder_tasks()
        follower = workers.FollowerLink(engine=self.engine)
        await follower.start()
        previous, self.app.state.robot_link = self.app.state.robot_link, follower
        self.holding = False
        await previous.close()

    async def _stop_holder_tasks(self) -> None:
        for task in self._holder_tasks:
            task.cancel()
        for task in self._holder_tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._holder_tasks = []

    async def close(self) -> None:
        if self._loop_task is not None:
            self._loop_task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._loop_task
        await self._stop_holder_tasks()
        await self.app.state.robot_link.close()
        if self.holding:
            with contextlib.suppress(Exception):  # the lease expires by itself otherwise
                await anyio.to_thread.run_sync(
                    lambda: workers.release_lease(engine=self.engine, holder=self.me)
                )

    # ------------------------------------------------------------------ forwarded steps
    async def _execute_forwarded(self) -> None:
        # Quick polls while steps come (a session's steps come in runs), slower ones when none
        # came for a while: the idle holder's 20 reads a second were half an idle server's CPU.
        last_step_at = time.monotonic()
        while True:
            try:
                row = await anyio.to_thread.run_sync(
                    lambda: workers.claim_next(engine=self.engine, holder=self.me)
                )
            except Exception:
                logger.warning("reading forwarded steps failed", exc_info=True)
                row = None
            if row is None:
                recent = time.monotonic() - last_step_at < workers.FORWARD_BUSY_S
                await asyncio.sleep(
                    workers.FORWARD_POLL_S if recent else workers.FORWARD_IDLE_POLL_S
                )
                continue
            last_step_at = time.monotonic()
            assert row.id is not None
            try:
                status, headers, body = await self._replay(row)
            except Exception as error:
                logger.exception("replaying forwarded request %s failed", row.id)
                status, headers = 500, [["content-type", "application/json"]]
                body = json.dumps({"detail": f"forwarding failed: {type(error).__name__}"}).encode()
            answer = functools.partial(
                workers.answer_request,
                engine=self.engine,
                request_id=row.id,
                status=status,
                headers=headers,
                body=body,
            )
            await anyio.to_thread.run_sync(answer)

    async def _replay(self, row: Any) -> tuple[int, list[list[str]], bytes]:
        app = self.app

        async def marked(scope: Scope, receive: Receive, send: Send) -> None:
            await app({**scope, FORWARD_MARK: True}, receive, send)

        transport = httpx.ASGITransport(app=marked)
        target = row.path + (f"?{row.query}" if row.query else "")
        headers = [(k, v) for k, v in row.headers if k.lower() not in _HOP_BY_HOP]
        async with httpx.AsyncClient(transport=transport, base_url="http://forwarded") as client:
            response = await client.request(row.method, target, headers=headers, content=row.body)
        kept = [[k, v] for k, v in response.headers.multi_items() if k.lower() not in _HOP_BY_HOP]
        return response.status_code, kept, response.content


class ForwardRobotSteps:
    """ASGI middleware: robot steps reaching a worker without the link go to the holder."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        ownership: Ownership | None = getattr(scope["app"].state, "ownership", None)
        me = (ownership.me if ownership else "").encode()

        async def named(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), (WORKER_HEADER, me)]}
            await send(message)

        if (
            ownership is None
            or ownership.holding
            or scope.get(FORWARD_MARK)
            or scope["method"] in SAFE_METHODS
            or not FORWARDED_PATHS.match(scope["path"])
            or not await _may_change(ownership.engine, scope)
        ):
            # Served here - a request without an experimenter's login too: this worker's own
            # login check refuses it, and nothing reaches the holder's queue.
            await self.app(scope, receive, named)
            return
        await self._forward(ownership, scope, receive, named)

    async def _forward(
        self, ownership: Ownership, scope: Scope, receive: Receive, send: Send
    ) -> None:
        body = b""
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            if not message.get("more_body"):
                break
        headers = [[k.decode("latin-1"), v.decode("latin-1")] for k, v in scope["headers"]]
        engine = ownership.engine
        request_id = await anyio.to_thread.run_sync(
            lambda: workers.enqueue_request(
                engine=engine,
                method=scope["method"],
                path=scope["path"],
                query=scope.get("query_string", b"").decode("latin-1"),
                headers=headers,
                body=body,
            )
        )
        deadline = time.monotonic() + workers.FORWARD_TIMEOUT_S
        next_check = time.monotonic() + workers.RENEW_EVERY_S
        delay_s = workers.FORWARD_POLL_S
        while True:
            row = await anyio.to_thread.run_sync(
                lambda: workers.take_result(engine=engine, request_id=request_id)
            )
            if row is not None:
                break
            now = time.monotonic()
            if now > deadline or now > next_check:
                # Each second: did the worker that took the step die? At the deadline also:
                # has nobody taken it?
                pending_too = now > deadline
                why = await anyio.to_thread.run_sync(
                    functools.partial(
                        workers.give_up,
                        engine=engine,
                        request_id=request_id,
                        pending_too=pending_too,
                    )
                )
                if why is not None:
                    await _answer(send, 503, *_unanswered(why))
                    return
                next_check = now + workers.RENEW_EVERY_S
                if pending_too:
                    deadline = now + workers.FORWARD_TIMEOUT_S  # a live holder runs it: wait
            await asyncio.sleep(delay_s)
            delay_s = min(delay_s * 1.5, workers.FORWARD_POLL_MAX_S)
        await _answer(send, row.response_status or 500, row.response_headers, row.response_body)


def _unanswered(why: str) -> tuple[list[list[str]], bytes]:
    """The 503 of a forwarded step nobody will answer (headers, body)."""
    if why == workers.NOT_TAKEN:
        detail = "no worker holds the robot link right now; try again"
        return [["content-type", "application/json"], ["retry-after", "2"]], json.dumps(
            {"detail": detail}
        ).encode()
    # No Retry-After: the step may have reached the robot before its worker stopped.
    detail = (
        "the worker holding the robot link stopped while it ran this step; it may have been "
        "done - reload the session page and look before you repeat it"
    )
    return [["content-type", "application/json"]], json.dumps({"detail": detail}).encode()


async def _may_change(engine: Engine, scope: Scope) -> bool:
    """Whether the request carries a live login that may run steps (``roles.CHANGE``)."""
    from sqlmodel import Session
    from starlette.requests import HTTPConnection

    from study_app.api.auth import user_of_connection
    from study_app.api.roles import CHANGE, admits

    if "session" not in scope:
        return False
    connection = HTTPConnection(scope)

    def check() -> bool:
        with Session(engine) as db:
            return admits(CHANGE, user_of_connection(connection, db))

    return await anyio.to_thread.run_sync(check)


async def _answer(send: Send, status: int, headers: list[list[str]], body: bytes) -> None:
    raw = [(k.encode("latin-1"), v.encode("latin-1")) for k, v in headers]
    raw.append((b"content-length", str(len(body)).encode()))
    await send({"type": "http.response.start", "status": status, "headers": raw})
    await send({"type": "http.response.body", "body": body})
