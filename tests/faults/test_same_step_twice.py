"""Two experimenters press the same step at the same moment: one wins, the other is told (409).

Against a real ``study-app serve`` (simulated robot at full speed), two logged-in experimenters
send the same step in the same instant, several times over: starting a session and starting its
first task. Exactly one request of each pair succeeds; the other is refused with 409 and a message
that says why, and the step happened once (one ``session.start`` / ``task.start`` in the audit log,
one ``configure`` / ``start_task`` command sent to the robot).
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlmodel import Session, col, func, select

from study_app.db import make_engine
from study_app.models import AuditEvent, RobotCommand
from tests.faults._harness import Server, add_user, enrol, load_study, login

pytestmark = pytest.mark.slow

ROUNDS = 3


def _press_together(
    clients: list[tuple[httpx.Client, dict[str, str]]], path: str
) -> list[httpx.Response]:
    barrier = threading.Barrier(len(clients))
    results: list[Any] = [None] * len(clients)

    def press(k: int) -> None:
        client, headers = clients[k]
        barrier.wait()
        results[k] = client.post(path, headers=headers, json={})

    threads = [threading.Thread(target=press, args=(k,)) for k in range(len(clients))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(60)
    return results


def _one_won(responses: list[httpx.Response]) -> str:
    codes = sorted(r.status_code for r in responses)
    assert codes == [200, 409], [(r.status_code, r.text[:200]) for r in responses]
    refused = next(r for r in responses if r.status_code == 409)
    detail = str(refused.json()["detail"])
    assert detail, "the refused experimenter is not told why"
    return detail


def _count(database_url: str, model: Any, *where: Any) -> int:
    engine = make_engine(database_url)
    with Session(engine) as db:
        n = db.exec(select(func.count()).select_from(model).where(*where)).one()
    engine.dispose()
    return int(n)


def test_the_same_step_pressed_twice_happens_once(database_url: str, tmp_path: Path) -> None:
    load_study(database_url)
    add_user(database_url, "alice")
    add_user(database_url, "carol")
    with Server(
        database_url=database_url, workdir=tmp_path, env_extra={"STUDY_APP_ROBOT_SPEED": "fast"}
    ) as server:
        alice = httpx.Client(base_url=server.url, timeout=60)
        carol = httpx.Client(base_url=server.url, timeout=60)
        clients = [(alice, login(alice, "alice")), (carol, login(carol, "carol"))]
        for round_ in range(ROUNDS):
            session_id = enrol(alice, clients[0][1], f"P{round_ + 1:02d}")["next_session_id"]
            detail = _one_won(_press_together(clients, f"/api/sessions/{session_id}/start"))
            assert "already" in detail or "running" in detail, detail
            waited = alice.get(
                f"/api/sessions/{session_id}/wait",
                params={"action": "start_task", "timeout_s": 30},
            )
            assert waited.status_code == 200, waited.text
            path = f"/api/sessions/{session_id}/tasks/1/start"
            _one_won(_press_together(clients, path))
            aborted = alice.post(
                f"/api/sessions/{session_id}/abort",
                headers=clients[0][1],
                json={"reason": "fault test: next round"},
            )
            assert aborted.status_code == 200, aborted.text
            for action, kind in (("session.start", "configure"), ("task.start", "start_task")):
                events = _count(database_url, AuditEvent, col(AuditEvent.action) == action)
                assert events == round_ + 1, action
                sent = _count(
                    database_url,
                    RobotCommand,
                    col(RobotCommand.kind) == kind,
                    col(RobotCommand.session_id) == session_id,
                )
                assert sent == 1, kind
        alice.close()
        carol.close()
