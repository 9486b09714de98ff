"""Does a flood of logins slow the participants down? (issue 11: it took answers 25 ms -> 1.17 s)

The app runs under uvicorn on a scratch SQLite database. First a tablet posts answers alone and
their latency is measured; then the same while ``--flooders`` clients post logins with wrong
passwords as fast as they can (one address: the login throttle's per-address back-off applies,
as it would to an attacker). Reports the answer latency's p50/p95 without and with the flood,
their ratio, and what the flood got (status counts, requests/s).

Run: ``.venv/bin/python benchmarks/bench_login_flood.py [--answers 300] [--flooders 16] [--json]``.
The load generator shares the machine's cores with the server: figures are for this machine.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import httpx

PROJECT_DIR = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT_DIR))


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _prepare(database_url: str) -> tuple[str, list[str]]:
    """A migrated database with the paper's study, one account and one open questionnaire."""
    from sqlmodel import Session

    from study_app.db import make_engine
    from study_app.migrate import upgrade
    from study_app.protocol import load_protocol
    from study_app.services import accounts, participants
    from study_app.services import questionnaire as service
    from study_app.services.studies import current_study, ensure_study
    from study_app.settings import DEFAULT_PROTOCOL_PATH
    from study_app.statuses import SessionStatus

    upgrade(database_url)
    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        accounts.create_user(
            db=db, username="alice", password="alice-password-1", role="experimenter"
        )
        study = current_study(db=db)
        assert study is not None
        participant = participants.enrol(db=db, study=study, code="B01")
        assert participant.id is not None
        session = participants.sessions_of(db=db, participant_id=participant.id)[0]
        assert session.id is not None
        session.status = SessionStatus.QUESTIONNAIRE
        response = service.create_link(db=db, session_id=session.id, seed=1)
        token = response.token
        items = [item.id for item in service.plan_of(db=db, response=response).items]
        db.commit()
    engine.dispose()
    return token, items


def _answer_latencies_ms(base: str, token: str, items: list[str], n: int) -> list[float]:
    latencies = []
    with httpx.Client(base_url=base, timeout=60) as client:
        for k in range(n):
            started = time.perf_counter()
            answer = {"item_id": items[k % len(items)], "value": k % 7 + 1}
            response = client.post(f"/api/q/{token}/answers", json=answer)
            latencies.append((time.perf_counter() - started) * 1000)
            response.raise_for_status()
    return latencies


def _flood(base: str, stop: threading.Event, counts: Counter[int], lock: threading.Lock) -> None:
    with httpx.Client(base_url=base, timeout=60) as client:
        n = 0
        while not stop.is_set():
            n += 1
            status = client.post(
                "/api/auth/login", json={"username": f"user{n % 50}", "password": "wrong-pass"}
            ).status_code
            with lock:
                counts[status] += 1


def _summary(latencies: list[float]) -> dict[str, float]:
    ordered = sorted(latencies)
    return {
        "p50_ms": round(statistics.median(ordered), 1),
        "p95_ms": round(ordered[int(0.95 * (len(ordered) - 1))], 1),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--answers", type=int, default=300, help="answers timed per phase")
    parser.add_argument("--flooders", type=int, default=16, help="concurrent login flooders")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        database_url = f"sqlite:///{scratch}/flood.db"
        token, items = _prepare(database_url)
        port = _free_port()
        env = {
            **os.environ,
            "PYTHONPATH": str(PROJECT_DIR),
            "STUDY_APP_DATABASE_URL": database_url,
            "STUDY_APP_ROBOT_SPEED": "fast",
        }
        server = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "study_app.app:create_app", "--factory",
             "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"],
            env=env, cwd=scratch,
        )  # fmt: skip
        base = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 30
            while True:
                try:
                    if httpx.get(base + "/healthz", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.2)
            _answer_latencies_ms(base, token, items, 20)  # warm up
            alone = _answer_latencies_ms(base, token, items, args.answers)
            stop = threading.Event()
            counts: Counter[int] = Counter()
            lock = threading.Lock()
            flooders = [
                threading.Thread(target=_flood, args=(base, stop, counts, lock))
                for _ in range(args.flooders)
            ]
            started = time.perf_counter()
            for thread in flooders:
                thread.start()
            time.sleep(1.0)  # let the flood build up
            flooded = _answer_latencies_ms(base, token, items, args.answers)
            stop.set()
            for thread in flooders:
                thread.join()
            flood_s = time.perf_counter() - started
        finally:
            server.terminate()
            server.wait(timeout=15)
    result: dict[str, Any] = {
        "answers_alone": _summary(alone),
        "answers_during_login_flood": _summary(flooded),
        "p50_ratio_flood_over_alone": round(
            statistics.median(flooded) / statistics.median(alone), 2
        ),
        "flood": {
            "clients": args.flooders,
            "requests": sum(counts.values()),
            "requests_per_s": round(sum(counts.values()) / flood_s, 1),
            "status_counts": dict(sorted(counts.items())),
        },
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"answers alone: p50 {result['answers_alone']['p50_ms']} ms, "
            f"p95 {result['answers_alone']['p95_ms']} ms"
        )
        print(
            f"during a flood of {args.flooders} login clients: p50 "
            f"{result['answers_during_login_flood']['p50_ms']} ms, p95 "
            f"{result['answers_during_login_flood']['p95_ms']} ms "
            f"(p50 x{result['p50_ratio_flood_over_alone']})"
        )
        print(f"flood: {result['flood']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
