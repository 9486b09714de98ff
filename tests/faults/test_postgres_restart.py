"""PostgreSQL crashes and comes back under load: clean 503s, then recovery without an app restart.

Tablets keep answering against a real ``study-app serve`` on a PostgreSQL cluster of the test's
own; the cluster is stopped like a crash (``pg_ctl -m immediate``) for a while and started again.
While it is down every request is answered 503 quickly with a message (never 500, never a hang);
after it is back, answers succeed again on the same server process, and every answer that was
acknowledged at any time is in the database.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from tests.faults._harness import Link, Server, questionnaire_links, stored_answers
from tests.faults.conftest import Cluster

pytestmark = [pytest.mark.slow, pytest.mark.postgres]

N_TABLETS = 6
DOWN_FOR_S = 3.0
MAX_REQUEST_S = 12.0  # the pool timeout (10 s) is the longest a request may wait
RECOVER_WITHIN_S = 8.0


@dataclass
class Log:
    events: list[tuple[float, float, int | str]] = field(default_factory=list)  # at, took, code
    bodies_503: list[str] = field(default_factory=list)
    acked: dict[tuple[int, str], int] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)


def _tablet(server: Server, link: Link, log: Log, stop: threading.Event) -> None:
    with httpx.Client(base_url=server.url, timeout=30) as client:
        n = 0
        while not stop.is_set():
            item_id = link.item_ids[n % len(link.item_ids)]
            value = n % 7 + 1
            body = {"item_id": item_id, "value": value, "elapsed_ms": 1000 + n}
            started = time.monotonic()
            try:
                response = client.post(f"/api/q/{link.token}/answers", json=body)
                code: int | str = response.status_code
            except httpx.HTTPError as error:
                code = type(error).__name__
            took = time.monotonic() - started
            with log.lock:
                log.events.append((started, took, code))
                if code == 200:
                    log.acked[(link.response_id, item_id)] = int(response.json()["value"])
                elif code == 503:
                    log.bodies_503.append(response.text)
            n += 1
            time.sleep(0.05)


def test_postgres_restart_gives_503s_then_recovers(
    throwaway_postgres: Cluster, tmp_path: Path
) -> None:
    cluster = throwaway_postgres
    links = questionnaire_links(cluster.url, N_TABLETS)
    log, stop = Log(), threading.Event()
    with Server(database_url=cluster.url, workdir=tmp_path) as server:
        tablets = [
            threading.Thread(target=_tablet, args=(server, link, log, stop)) for link in links
        ]
        for tablet in tablets:
            tablet.start()
        time.sleep(2.0)
        down_at = time.monotonic()
        cluster.crash()
        time.sleep(DOWN_FOR_S)
        health_down = httpx.get(server.url + "/healthz", timeout=10).status_code
        cluster.start()
        up_at = time.monotonic()
        time.sleep(RECOVER_WITHIN_S)
        stop.set()
        for tablet in tablets:
            tablet.join(30)
        health_up = httpx.get(server.url + "/healthz", timeout=10).status_code
        pid_alive = server.process is not None and server.process.poll() is None

    codes = [code for _at, _took, code in log.events]
    assert set(codes) <= {200, 503}, f"unexpected answers: {sorted(set(map(str, codes)))}"
    assert max(took for _at, took, _code in log.events) < MAX_REQUEST_S
    during = [code for at, _took, code in log.events if down_at + 0.5 < at < up_at - 0.2]
    assert during and set(during) == {503}, f"while PostgreSQL was down: {set(during)}"
    assert all("database" in body for body in log.bodies_503)
    assert health_down == 503 and health_up == 200 and pid_alive
    after = [code for at, _took, code in log.events if at > up_at + RECOVER_WITHIN_S / 2]
    assert after and set(after) == {200}, f"not recovered: {after[-10:]}\n{server.log()[-3000:]}"

    stored = stored_answers(cluster.url, [link.response_id for link in links])
    lost = {key: value for key, value in log.acked.items() if stored.get(key) != value}
    assert lost == {}, f"acknowledged answers lost: {lost}"
