"""Forwarded robot steps (several workers) on the real database, without two processes.

The middleware of a worker without the robot link is driven directly: its step waits for a
"holder" that takes the step from the table and then dies (stops renewing its lease), and a
request without a login must not reach the holder's queue at all.
"""

from __future__ import annotations

import asyncio
import json
import time
from types import SimpleNamespace
from typing import Any

import pytest
from sqlmodel import Session, func, select

from study_app.api.forwarding import ForwardRobotSteps
from study_app.db import make_engine
from study_app.models import ForwardedRequest
from study_app.services import accounts, login_sessions, workers
from study_app.statuses import Role


def _scope(engine: Any, session: dict[str, str]) -> dict[str, Any]:
    ownership = SimpleNamespace(me="follower", holding=False, engine=engine)
    app = SimpleNamespace(state=SimpleNamespace(ownership=ownership))
    return {
        "type": "http",
        "method": "POST",
        "path": "/api/sessions/1/start",
        "query_string": b"",
        "headers": [(b"content-type", b"application/json")],
        "app": app,
        "session": session,
    }


async def _call(scope: dict[str, Any], inner: Any) -> tuple[int, dict[str, Any]]:
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"{}", "more_body": False}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    await ForwardRobotSteps(inner)(scope, receive, send)
    body = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    return sent[0]["status"], json.loads(body)


def _login(url: str, role: Role) -> dict[str, str]:
    engine = make_engine(url)
    with Session(engine) as db:
        user = accounts.create_user(db=db, username=f"u{role.value}", password="x" * 12, role=role)
        token = login_sessions.open_session(db=db, user=user, lifetime_s=600)
        db.commit()
    engine.dispose()
    return {"sid": token}


def _queued(engine: Any) -> int:
    with Session(engine) as db:
        return int(db.exec(select(func.count()).select_from(ForwardedRequest)).one())


async def _inner_refuses(scope: Any, receive: Any, send: Any) -> None:
    await send({"type": "http.response.start", "status": 401, "headers": []})
    await send({"type": "http.response.body", "body": b'{"detail": "log in first"}'})


def test_a_step_whose_holder_dies_while_running_it_is_answered(database_url: str) -> None:
    """Before: the follower waited for ever (the dead holder's row was cleared as stale)."""
    engine = make_engine(database_url)
    scope = _scope(engine, _login(database_url, Role.EXPERIMENTER))
    assert workers.hold_lease(engine=engine, holder="holder-1")

    async def holder_takes_it_and_dies() -> None:
        while workers.claim_next(engine=engine, holder="holder-1") is None:
            await asyncio.sleep(0.05)
        # ... and never answers nor renews its lease (SIGKILL)

    async def run() -> tuple[int, dict[str, Any]]:
        dying = asyncio.create_task(holder_takes_it_and_dies())
        answer = await asyncio.wait_for(_call(scope, _inner_refuses), timeout=20)
        await dying
        return answer

    started = time.monotonic()
    status, body = asyncio.run(run())
    waited_s = time.monotonic() - started
    assert status == 503 and "stopped while it ran this step" in body["detail"]
    assert waited_s < workers.LEASE_S + 3 * workers.RENEW_EVERY_S
    assert _queued(engine) == 0
    engine.dispose()


@pytest.mark.parametrize("who", ["nobody", "analyst"])
def test_a_step_without_an_experimenters_login_is_not_forwarded(sqlite_url: str, who: str) -> None:
    """Before: 250 such requests were queued for the holder and slowed a real step to 26 s."""
    engine = make_engine(sqlite_url)
    session = {} if who == "nobody" else _login(sqlite_url, Role.ANALYST)
    status, body = asyncio.run(_call(_scope(engine, session), _inner_refuses))
    assert status == 401 and body["detail"] == "log in first"  # this worker's own answer
    assert _queued(engine) == 0
    engine.dispose()
