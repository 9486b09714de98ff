"""SIGKILL of the server in the middle of questionnaires: every acknowledged answer survives.

Eight tablets answer (and change) their items against a real ``study-app serve``; the server is
killed with SIGKILL while answers are in flight, then started again on the same database. Every
answer the server had acknowledged (200) is stored with its last acknowledged value, the pages
open again showing those answers, and the questionnaires can be finished and submitted.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import httpx
import pytest

from tests.faults._harness import Link, Server, questionnaire_links, stored_answers

pytestmark = pytest.mark.slow

N_TABLETS = 8
KILL_AFTER_ACKS = 40


def _answer_until_dead(
    server: Server, link: Link, acked: dict[tuple[int, str], int], lock: threading.Lock
) -> None:
    """Answer every item, then change each; stop at the first failed request."""
    with httpx.Client(base_url=server.url, timeout=10) as client:
        for round_ in range(2):
            for k, item_id in enumerate(link.item_ids):
                value = (k + round_) % 7 + 1
                body = {"item_id": item_id, "value": value, "elapsed_ms": 1000 * (round_ * 50 + k)}
                try:
                    response = client.post(f"/api/q/{link.token}/answers", json=body)
                except httpx.HTTPError:
                    return
                if response.status_code != 200:
                    return
                with lock:
                    acked[(link.response_id, item_id)] = int(response.json()["value"])
                time.sleep(0.02)


def test_acknowledged_answers_survive_sigkill(database_url: str, tmp_path: Path) -> None:
    links = questionnaire_links(database_url, N_TABLETS)
    acked: dict[tuple[int, str], int] = {}
    lock = threading.Lock()
    server = Server(database_url=database_url, workdir=tmp_path).start()
    try:
        tablets = [
            threading.Thread(target=_answer_until_dead, args=(server, link, acked, lock))
            for link in links
        ]
        for tablet in tablets:
            tablet.start()
        deadline = time.monotonic() + 60
        while len(acked) < KILL_AFTER_ACKS and time.monotonic() < deadline:
            time.sleep(0.01)
        server.kill()  # SIGKILL, answers in flight
        for tablet in tablets:
            tablet.join(20)
    finally:
        server.kill()
    n_items = sum(len(link.item_ids) for link in links)
    assert KILL_AFTER_ACKS <= len(acked) < 2 * n_items, "the kill did not land mid-questionnaire"

    stored = stored_answers(database_url, [link.response_id for link in links])
    missing = {key: value for key, value in acked.items() if stored.get(key) != value}
    assert missing == {}, f"acknowledged answers lost or changed after SIGKILL: {missing}"

    with Server(database_url=database_url, workdir=tmp_path) as restarted:
        client = httpx.Client(base_url=restarted.url, timeout=10)
        for link in links:
            page = client.get(f"/q/{link.token}")
            assert page.status_code == 200, page.text
            state = client.get(f"/api/q/{link.token}").json()
            assert state["status"] == "open"
            mine = {i: v for (r, i), v in acked.items() if r == link.response_id}
            assert {i: state["answers"][i] for i in mine} == mine
            for item_id in link.item_ids:  # the page goes on: finish and submit
                if item_id not in state["answers"]:
                    body = {"item_id": item_id, "value": 4, "elapsed_ms": 900_000}
                    response = client.post(f"/api/q/{link.token}/answers", json=body)
                    assert response.status_code == 200, response.text
            submitted = client.post(f"/api/q/{link.token}/submit", json={})
            assert submitted.status_code == 200, submitted.text
        client.close()
