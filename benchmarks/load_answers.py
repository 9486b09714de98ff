"""Load benchmark of the participants' questionnaire (issue 11): N tablets at once.

Each simulated tablet (asyncio + httpx, one connection each) opens its questionnaire page (and,
as the page's script does without waiting for it, reports the opening: ``POST .../open``),
answers every item, changes two answers, and submits - as the page does, resending a
request that got 503 or no answer. The app runs as ``study-app serve --workers 2`` (uvicorn) on
SQLite (WAL) and on PostgreSQL. Then the database is checked against what the server
acknowledged: every acknowledged answer is there with its last acknowledged value, none twice,
every acknowledged submit stored.

In the same run a bare FastAPI endpoint doing the same write (look the answer row up, insert or
update it, commit; same engine settings, same uvicorn, same workers) takes the same number of
answer posts from the same number of clients; the goal is that the app's answer throughput is at
least 0.70 of the bare one's. Two ratios: over the answer phase (from the last page open to the
last answer), and over the whole run up to the last answer, the 200 page opens included. The
bare baseline is itself checked: it must store every answer it acknowledged (before issue 23
it answered 422 to every request and the tool said ok).

The page carries its answers so far and does not ask for its state when it opens (it does
when it comes back into view, ``questionnaire.js``); ``--state-on-open`` adds that
``GET /api/q/{token}`` to every opening anyway, as this tool did before (a harsher load).

Several rounds, interleaved (bare, app, bare, app, ...; ``--rounds``, 3 by default), each on
fresh databases and servers: the figures are the rounds' medians with their lowest and highest
round, the latencies (p50/p95/p99 per request kind) are over every round's requests, and the
1-minute load average is read before and after every server's run (the machine may be shared:
read the figures with it). Every round's database is checked; a progress line per round goes
to stderr.

Run: ``.venv/bin/python benchmarks/load_answers.py [--rounds 3] [--tablets 200] [--workers 2]
[--databases sqlite,postgresql] [--state-on-open] [--json]``. PostgreSQL comes from
``STUDY_APP_TEST_POSTGRES_URL`` (``eval "$(scripts/start-postgres.sh)"``); a scratch database is
made and dropped. The load generator shares the machine's cores with the server: figures are
for this machine, client included.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import random
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from study_app.services.seeding import OpenLink, open_questionnaire_links  # noqa: E402

RATIO_GOAL = 0.70
CHANGED_PER_TABLET = 2
MAX_ATTEMPTS = 8
RETRY_PAUSE_S = 0.25
REQUEST_TIMEOUT_S = 60.0
SECRET_KEY = "load-benchmark-secret-key-0123456789abcdef0123456789abcdef"


# ----------------------------------------------------------------------------- databases


@contextlib.contextmanager
def scratch_database(kind: str, directory: Path) -> Iterator[str]:
    """A fresh, migrated database with the paper's study (dropped afterwards on PostgreSQL)."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    from study_app.services.bootstrap import prepare_database
    from study_app.settings import DEFAULT_PROTOCOL_PATH

    if kind == "sqlite":
        url = f"sqlite:///{directory / f'load-{uuid.uuid4().hex[:8]}.db'}"
        prepare_database(database_url=url, protocol_path=DEFAULT_PROTOCOL_PATH)
        yield url
        return
    admin_url = os.environ.get("STUDY_APP_TEST_POSTGRES_URL")
    if not admin_url:
        raise SystemExit(
            "STUDY_APP_TEST_POSTGRES_URL is not set: eval $(scripts/start-postgres.sh)"
        )
    name = f"study_load_{uuid.uuid4().hex[:10]}"
    admin = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    url = make_url(admin_url).set(database=name).render_as_string(hide_password=False)
    try:
        prepare_database(database_url=url, protocol_path=DEFAULT_PROTOCOL_PATH)
        yield url
    finally:
        with admin.connect() as connection:
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def seed_questionnaires(database_url: str, n: int) -> list[OpenLink]:
    """``n`` participants, each with the questionnaire link of their first session."""
    from sqlmodel import Session

    from study_app.db import make_engine

    engine = make_engine(database_url)
    with Session(engine) as db:
        links = open_questionnaire_links(db=db, n=n, code_prefix="L")
        db.commit()
    engine.dispose()
    return links


# ----------------------------------------------------------------------------- servers


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@dataclass(frozen=True)
class Server:
    url: str
    process_group: int

    def cpu_s(self) -> float:
        """CPU seconds (user + system) used so far by the server's processes (its workers)."""
        return process_group_cpu_s(self.process_group)


def process_group_cpu_s(group: int) -> float:
    """CPU seconds of every live process in process group ``group`` (Linux ``/proc``)."""
    ticks = 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            # the fields after the command's closing parenthesis; pgrp is the 3rd, utime 12th
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) == group:
                ticks += int(fields[11]) + int(fields[12])
    return ticks / os.sysconf("SC_CLK_TCK")


@contextlib.contextmanager
def server(command: list[str], env: dict[str, str], log_path: Path) -> Iterator[Server]:
    """Run ``command`` (which must take ``--port``) until /healthz answers."""
    port = _free_port()
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("STUDY_APP_")}
    full_env.update(env, PYTHONPATH=str(ROOT))
    with log_path.open("ab") as log:
        process = subprocess.Popen(
            [*command, "--port", str(port)],
            cwd=log_path.parent,
            env=full_env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            if process.poll() is not None or time.monotonic() > deadline:
                raise SystemExit(f"server did not start, see {log_path}")
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(url + "/healthz", timeout=2).status_code == 200:
                    break
            time.sleep(0.3)
        yield Server(url=url, process_group=process.pid)  # the leader of its own session
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(5)


def app_server(
    database_url: str, workers: int, log_dir: Path, pool_size: int | None = None
) -> contextlib.AbstractContextManager[Server]:
    command = [sys.executable, "-m", "study_app.cli.main", "serve", "--workers", str(workers)]
    env = {
        "STUDY_APP_DATABASE_URL": database_url,
        "STUDY_APP_SECRET_KEY": SECRET_KEY,
        "STUDY_APP_ROBOT_SPEED": "fast",
    }
    if pool_size is not None:
        env["STUDY_APP_DB_POOL_SIZE"] = str(pool_size)
    return server(command, env, log_dir / "app.log")


def bare_server(
    database_url: str, workers: int, log_dir: Path, pool_size: int | None = None
) -> contextlib.AbstractContextManager[Server]:
    command = [
        sys.executable,
        "-m",
        "uvicorn",
        "benchmarks.load_answers:bare_app",
        "--factory",
        "--workers",
        str(workers),
        "--log-level",
        "warning",
        "--no-access-log",
    ]
    env = {"BENCH_BARE_DATABASE_URL": database_url}
    if pool_size is not None:
        env["BENCH_BARE_POOL_SIZE"] = str(pool_size)
    return server(command, env, log_dir / "bare.log")


def bare_app() -> Any:
    """The reference: FastAPI doing only the answer write, on the same engine settings.

    ``Request`` is imported at the top of the module: under ``from __future__ import
    annotations`` FastAPI resolves the annotation in the module's globals, and a local import
    made it a required query parameter - every bare request was a 422 (issue 23).
    """
    from sqlalchemy.exc import OperationalError
    from sqlmodel import Session, select

    from study_app.db import make_engine
    from study_app.models import ItemAnswer

    pool: dict[str, Any] = (
        {"pool_size": int(os.environ["BENCH_BARE_POOL_SIZE"])}
        if "BENCH_BARE_POOL_SIZE" in os.environ
        else {}
    )
    engine = make_engine(os.environ["BENCH_BARE_DATABASE_URL"], **pool)
    app = FastAPI()

    @app.get("/healthz")
    def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @app.post("/bare/{response_id}/answers", response_model=None)
    async def answer(response_id: int, request: Request) -> dict[str, Any] | JSONResponse:
        body = await request.json()
        try:
            return await _in_thread(response_id, body)
        except OperationalError:  # SQLite still locked after its busy timeout: as the app does
            return JSONResponse({"detail": "busy"}, status_code=503, headers={"Retry-After": "1"})

    async def _in_thread(response_id: int, body: dict[str, Any]) -> dict[str, Any]:
        from starlette.concurrency import run_in_threadpool

        return await run_in_threadpool(write, response_id, body)

    def write(response_id: int, body: dict[str, Any]) -> dict[str, Any]:
        with Session(engine) as db:
            row = db.exec(
                select(ItemAnswer).where(
                    ItemAnswer.response_id == response_id, ItemAnswer.item_id == body["item_id"]
                )
            ).first()
            if row is None:
                row = ItemAnswer(
                    response_id=response_id,
                    instrument_id="bare",
                    subscale_id="bare",
                    item_id=body["item_id"],
                    value=body["value"],
                    elapsed_ms=body.get("elapsed_ms"),
                )
            else:
                row.value = body["value"]
                row.changes += 1
            db.add(row)
            db.commit()
            return {"item_id": row.item_id, "value": row.value}

    return app


# ----------------------------------------------------------------------------- tablets


@dataclass
class Run:
    """What the clients saw."""

    latencies_s: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    statuses: dict[str, dict[int | str, int]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(int))
    )
    retries: int = 0
    failures: list[str] = field(default_factory=list)
    acked: dict[tuple[int, str], int] = field(default_factory=dict)
    submitted: set[int] = field(default_factory=set)
    wall_s: float = 0.0
    started_at: float = 0.0
    answer_phase_s: float = 0.0
    with_opens_s: float = 0.0
    answer_posts: int = 0
    answers_from: float = 0.0
    last_answer_at: float = 0.0
    opened: int = 0
    server_cpu_s: float = 0.0  # the server's workers, while the tablets ran

    @property
    def requests(self) -> int:
        return sum(len(v) for v in self.latencies_s.values())


async def _request(
    client: httpx.AsyncClient, run: Run, kind: str, method: str, url: str, **kwargs: Any
) -> httpx.Response | None:
    """One request as the page sends it: resent after a 503 or a dropped connection."""
    for attempt in range(MAX_ATTEMPTS):
        started = time.perf_counter()
        try:
            response = await client.request(method, url, **kwargs)
        except httpx.HTTPError as error:
            run.statuses[kind][type(error).__name__] += 1
        else:
            run.latencies_s[kind].append(time.perf_counter() - started)
            run.statuses[kind][response.status_code] += 1
            if response.status_code != 503:
                return response
        if attempt < MAX_ATTEMPTS - 1:
            run.retries += 1
            await asyncio.sleep(RETRY_PAUSE_S * (attempt + 1))
    run.failures.append(f"{kind} {url}: no answer after {MAX_ATTEMPTS} attempts")
    return None


async def _post_answer(
    client: httpx.AsyncClient, run: Run, url: str, key: tuple[int, str], body: dict[str, Any]
) -> None:
    run.answer_posts += 1
    response = await _request(client, run, "answer", "POST", url, json=body)
    if response is None:
        return
    run.last_answer_at = max(run.last_answer_at, time.perf_counter())
    if response.status_code == 200:
        run.acked[key] = int(response.json()["value"])
    else:
        run.failures.append(f"answer {key}: {response.status_code} {response.text[:120]}")


async def tablet(
    client: httpx.AsyncClient,
    run: Run,
    questionnaire: OpenLink,
    all_open: asyncio.Event,
    n_tablets: int,
    rng: random.Random,
    *,
    bare: bool,
    state_on_open: bool = False,
) -> None:
    token, response_id = questionnaire.token, questionnaire.response_id
    opening = None
    if not bare:  # what the page does when it opens
        await _request(client, run, "page", "GET", f"/q/{token}")
        # The page reports its opening without waiting for the answer (questionnaire.js).
        opening = asyncio.create_task(
            _request(client, run, "open", "POST", f"/api/q/{token}/open", json={"language": "en"})
        )
        if state_on_open:
            await _request(client, run, "state", "GET", f"/api/q/{token}")
    run.opened += 1
    if run.opened == n_tablets:  # the last page open starts the timed answer phase
        run.answers_from = time.perf_counter()
        all_open.set()
    await all_open.wait()
    answer_url = f"/bare/{response_id}/answers" if bare else f"/api/q/{token}/answers"
    elapsed_ms = 1000
    values: dict[str, int] = {}
    for item_id in questionnaire.item_ids:
        elapsed_ms += rng.randint(800, 4000)
        values[item_id] = rng.randint(1, 7)
        body = {"item_id": item_id, "value": values[item_id], "elapsed_ms": elapsed_ms}
        await _post_answer(client, run, answer_url, (response_id, item_id), body)
    for item_id in rng.sample(questionnaire.item_ids, CHANGED_PER_TABLET):
        elapsed_ms += rng.randint(800, 4000)
        values[item_id] = values[item_id] % 7 + 1  # always a different value
        body = {"item_id": item_id, "value": values[item_id], "elapsed_ms": elapsed_ms}
        await _post_answer(client, run, answer_url, (response_id, item_id), body)
    if opening is not None:
        await opening
    if not bare:
        response = await _request(client, run, "submit", "POST", f"/api/q/{token}/submit", json={})
        if response is not None and response.status_code == 200:
            run.submitted.add(response_id)
        elif response is not None:
            run.failures.append(f"submit {response_id}: {response.status_code}")


async def drive(
    base_url: str,
    questionnaires: list[OpenLink],
    *,
    bare: bool,
    seed: int,
    state_on_open: bool = False,
) -> Run:
    """All tablets at once; the answer phase is timed from the moment every page is open."""
    run = Run()
    n = len(questionnaires)
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    timeout = httpx.Timeout(REQUEST_TIMEOUT_S)
    all_open = asyncio.Event()
    async with httpx.AsyncClient(base_url=base_url, limits=limits, timeout=timeout) as client:
        started = run.started_at = time.perf_counter()
        await asyncio.gather(
            *(
                tablet(
                    client,
                    run,
                    q,
                    all_open,
                    n,
                    random.Random(seed + k),
                    bare=bare,
                    state_on_open=state_on_open,
                )
                for k, q in enumerate(questionnaires)
            )
        )
        run.wall_s = time.perf_counter() - started
    run.answer_phase_s = max(1e-9, run.last_answer_at - run.answers_from)
    run.with_opens_s = max(1e-9, run.last_answer_at - run.started_at)  # page opens included
    return run


# ----------------------------------------------------------------------------- checks


def check_database(database_url: str, questionnaires: list[OpenLink], run: Run) -> dict[str, int]:
    """Compare the stored answers with what the server acknowledged."""
    from sqlalchemy import func
    from sqlmodel import Session, col, select

    from study_app.db import make_engine
    from study_app.models import ItemAnswer, QuestionnaireResponse

    ids = [q.response_id for q in questionnaires]
    engine = make_engine(database_url)
    with Session(engine) as db:
        rows = list(db.exec(select(ItemAnswer).where(col(ItemAnswer.response_id).in_(ids))))
        per_key = db.exec(
            select(ItemAnswer.response_id, ItemAnswer.item_id, func.count())
            .where(col(ItemAnswer.response_id).in_(ids))
            .group_by(col(ItemAnswer.response_id), col(ItemAnswer.item_id))
        ).all()
        statuses = dict(
            db.exec(
                select(QuestionnaireResponse.id, QuestionnaireResponse.status).where(
                    col(QuestionnaireResponse.id).in_(ids)
                )
            ).all()
        )
    engine.dispose()
    stored = {(r.response_id, r.item_id): r.value for r in rows}
    lost = sum(1 for key in run.acked if key not in stored)
    wrong = sum(1 for key, value in run.acked.items() if key in stored and stored[key] != value)
    duplicated = sum(int(n) - 1 for _r, _i, n in per_key if int(n) > 1)
    unacked_stored = sum(1 for key in stored if key not in run.acked)
    submit_lost = sum(1 for rid in run.submitted if statuses.get(rid) != "submitted")
    return {
        "acknowledged": len(run.acked),
        "stored": len(stored),
        "lost": lost,
        "wrong_value": wrong,
        "duplicated": duplicated,
        "stored_not_acknowledged": unacked_stored,
        "submits_acknowledged": len(run.submitted),
        "submits_lost": submit_lost,
    }


def _percentiles_ms(values: list[float]) -> dict[str, float]:
    if not values:
        return {"p50": float("nan"), "p95": float("nan"), "p99": float("nan")}
    cuts = (
        statistics.quantiles(values, n=100, method="inclusive") if len(values) > 1 else values * 99
    )
    return {
        "p50": round(cuts[49] * 1000, 1),
        "p95": round(cuts[94] * 1000, 1),
        "p99": round(cuts[98] * 1000, 1),
    }


def summarize(run: Run) -> dict[str, Any]:
    every = [t for values in run.latencies_s.values() for t in values]
    return {
        "requests": run.requests,
        "wall_s": round(run.wall_s, 2),
        "req_per_s": round(run.requests / run.wall_s, 1),
        "answer_posts": run.answer_posts,
        "answer_phase_s": round(run.answer_phase_s, 2),
        "answers_per_s": round(run.answer_posts / run.answer_phase_s, 1),
        "with_opens_s": round(run.with_opens_s, 2),
        "answers_per_s_with_opens": round(run.answer_posts / run.with_opens_s, 1),
        "server_cpu_s": round(run.server_cpu_s, 2),
        # every request of the run included (page opens, submits), per answer posted
        "server_cpu_ms_per_answer": round(1000 * run.server_cpu_s / max(1, run.answer_posts), 2),
        "latency_ms": _percentiles_ms(every),
        "latency_ms_by_kind": {k: _percentiles_ms(v) for k, v in sorted(run.latencies_s.items())},
        "statuses": {k: {str(s): n for s, n in v.items()} for k, v in run.statuses.items()},
        "retries": run.retries,
        "failures": run.failures[:10],
        "n_failures": len(run.failures),
    }


# ----------------------------------------------------------------------------- main


def _load_average() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _app_ok(
    check: dict[str, int], app: dict[str, Any], expected_answers: int, tablets: int
) -> bool:
    return (
        check["lost"] == check["duplicated"] == check["wrong_value"] == 0
        and check["submits_lost"] == 0
        and check["submits_acknowledged"] == tablets
        and check["acknowledged"] == expected_answers
        and app["n_failures"] == 0
    )


def _bare_ok(check: dict[str, int], bare: dict[str, Any], expected_answers: int) -> bool:
    # The reference must really store what it acknowledges, or its figure means nothing
    # (before issue 23 it answered 422 to every request and the tool said ok).
    return (
        check["acknowledged"] == check["stored"] == expected_answers
        and check["lost"] == check["wrong_value"] == check["duplicated"] == 0
        and bare["n_failures"] == 0
    )


def _one_run(
    kind: str,
    *,
    bare: bool,
    tablets: int,
    workers: int,
    work: Path,
    seed: int,
    state_on_open: bool,
    pool_size: int | None,
) -> tuple[Run, dict[str, int], int, dict[str, list[float]]]:
    """One server (app or bare) on a fresh database: what the clients saw, the database check,
    the answers expected and the load average before and after."""
    load = {"before": _load_average()}
    with scratch_database(kind, work) as url:
        questionnaires = seed_questionnaires(url, tablets)
        serve = bare_server if bare else app_server
        with serve(url, workers, work, pool_size) as running:
            cpu_before = running.cpu_s()
            run = asyncio.run(
                drive(
                    running.url,
                    questionnaires,
                    bare=bare,
                    seed=seed,
                    state_on_open=state_on_open and not bare,
                )
            )
            run.server_cpu_s = running.cpu_s() - cpu_before
        check = check_database(url, questionnaires, run)
    load["after"] = _load_average()
    return run, check, sum(len(q.item_ids) for q in questionnaires), load


def bench_round(
    kind: str,
    *,
    tablets: int,
    workers: int,
    work: Path,
    seed: int,
    state_on_open: bool = False,
    pool_size: int | None = None,
) -> dict[str, Any]:
    """One round: the bare insert, then the app, each on a fresh database and server."""
    common: dict[str, Any] = {
        "tablets": tablets,
        "workers": workers,
        "work": work,
        "seed": seed,
        "state_on_open": state_on_open,
        "pool_size": pool_size,
    }
    bare_run, bare_check, expected, bare_load = _one_run(kind, bare=True, **common)
    app_run, check, _expected, app_load = _one_run(kind, bare=False, **common)
    app, bare = summarize(app_run), summarize(bare_run)
    return {
        "app": app,
        "database_check": check,
        "bare": bare,
        "bare_database_check": bare_check,
        "ratio_to_bare": round(app["answers_per_s"] / bare["answers_per_s"], 3),
        # The stricter figure: the app's window starts with its page opens, the bare one has none.
        "ratio_to_bare_with_opens": round(
            app["answers_per_s_with_opens"] / bare["answers_per_s_with_opens"], 3
        ),
        "load_average": {"bare": bare_load, "app": app_load},
        "ok": _app_ok(check, app, expected, tablets),
        "bare_ok": _bare_ok(bare_check, bare, expected),
        # pooled over the rounds by `bench_database`; not in the JSON
        "_latencies_s": {"app": app_run.latencies_s, "bare": bare_run.latencies_s},
    }


def spread(values: list[float]) -> dict[str, Any]:
    """Median, lowest and highest of one figure over the rounds."""
    return {
        "median": round(statistics.median(values), 3),
        "min": round(min(values), 3),
        "max": round(max(values), 3),
        "values": values,
    }


def bench_database(
    kind: str,
    *,
    rounds: int,
    tablets: int,
    workers: int,
    work: Path,
    seed: int,
    state_on_open: bool = False,
    pool_size: int | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    """``rounds`` interleaved rounds (bare, app, bare, app, ...): a machine that gets busier or
    quieter during the run moves both sides alike, and one noisy round cannot make the figure."""
    per_round = []
    pooled: dict[str, dict[str, list[float]]] = {
        "app": defaultdict(list),
        "bare": defaultdict(list),
    }
    for number in range(1, rounds + 1):
        result = bench_round(
            kind,
            tablets=tablets,
            workers=workers,
            work=work,
            seed=seed + 1000 * (number - 1),
            state_on_open=state_on_open,
            pool_size=pool_size,
        )
        for side, latencies in result.pop("_latencies_s").items():
            for request_kind, values in latencies.items():
                pooled[side][request_kind].extend(values)
        result["round"] = number
        per_round.append(result)
        if progress is not None:
            progress(_round_line(kind, number, rounds, result))
    ratios = [r["ratio_to_bare"] for r in per_round]
    with_opens = [r["ratio_to_bare_with_opens"] for r in per_round]
    loads = [
        r["load_average"][side][when][0]
        for r in per_round
        for side in ("bare", "app")
        for when in ("before", "after")
    ]
    median_with_opens = statistics.median(with_opens)
    return {
        "database": kind,
        "tablets": tablets,
        "workers": workers,
        "rounds": rounds,
        "ratio_goal": RATIO_GOAL,
        "ratio_to_bare": spread(ratios),
        "ratio_to_bare_with_opens": spread(with_opens),
        "goal_met": median_with_opens >= RATIO_GOAL,
        "answers_per_s": spread([r["app"]["answers_per_s"] for r in per_round]),
        "answers_per_s_with_opens": spread(
            [r["app"]["answers_per_s_with_opens"] for r in per_round]
        ),
        "bare_answers_per_s": spread([r["bare"]["answers_per_s"] for r in per_round]),
        # the servers' own CPU, which a busy machine changes less than their throughput
        "server_cpu_ms_per_answer": {
            side: spread([r[side]["server_cpu_ms_per_answer"] for r in per_round])
            for side in ("app", "bare")
        },
        # every request of every round, per kind (page, open, answer, submit; bare: answer)
        "latency_ms_by_kind": {
            side: {k: _percentiles_ms(v) for k, v in sorted(pooled[side].items())}
            for side in ("app", "bare")
        },
        "load_average_1min": spread(loads),
        "state_on_open": state_on_open,
        "pool_size": pool_size,
        "ok": all(r["ok"] for r in per_round),
        "bare_ok": all(r["bare_ok"] for r in per_round),
        "per_round": per_round,
    }


def _round_line(kind: str, number: int, rounds: int, result: dict[str, Any]) -> str:
    app, bare = result["app"], result["bare"]
    check = result["database_check"]
    load = result["load_average"]
    return (
        f"{kind} round {number}/{rounds}: app {app['answers_per_s']}/s "
        f"({app['answers_per_s_with_opens']}/s with opens) vs bare {bare['answers_per_s']}/s: "
        f"ratio {result['ratio_to_bare']:.2f}, "
        f"with opens {result['ratio_to_bare_with_opens']:.2f}; "
        f"stored {check['stored']}/{check['acknowledged']} acknowledged, "
        f"lost {check['lost']}, bare {'ok' if result['bare_ok'] else 'NOT A VALID BASELINE'}; "
        f"server CPU/answer {app['server_cpu_ms_per_answer']} vs "
        f"{bare['server_cpu_ms_per_answer']} ms; "
        f"load {load['bare']['before'][0]} -> {load['app']['after'][0]}"
    )


def _print(result: dict[str, Any]) -> None:
    ratio, with_opens = result["ratio_to_bare"], result["ratio_to_bare_with_opens"]
    load = result["load_average_1min"]
    print(
        f"{result['database']:<10} {result['tablets']} tablets, {result['workers']} workers, "
        f"{result['rounds']} rounds (1-min load average {load['min']}-{load['max']}, "
        f"median {load['median']})"
    )
    print(
        f"    answers: app {result['answers_per_s']['median']}/s vs bare "
        f"{result['bare_answers_per_s']['median']}/s (medians); ratio median "
        f"{ratio['median']:.2f} (rounds {ratio['min']:.2f}-{ratio['max']:.2f})"
    )
    print(
        f"    with the page opens in the window: ratio median {with_opens['median']:.2f} "
        f"(rounds {with_opens['min']:.2f}-{with_opens['max']:.2f}); goal >= {RATIO_GOAL}: "
        f"{'met' if result['goal_met'] else 'NOT MET'}"
    )
    cpu = result["server_cpu_ms_per_answer"]
    print(
        f"    server CPU per answer posted (all its requests included): app "
        f"{cpu['app']['median']} ms, bare {cpu['bare']['median']} ms (medians)"
    )
    for side in ("app", "bare"):
        for kind, cut in result["latency_ms_by_kind"][side].items():
            print(f"    {side:<4} {kind:<7} p50/p95/p99 {cut['p50']}/{cut['p95']}/{cut['p99']} ms")
    for r in result["per_round"]:
        check, bare_check = r["database_check"], r["bare_database_check"]
        print(
            f"    round {r['round']}: app {check['acknowledged']} answers acknowledged, "
            f"{check['stored']} stored, lost {check['lost']}, wrong value "
            f"{check['wrong_value']}, duplicated {check['duplicated']}; submits "
            f"{check['submits_acknowledged']} acknowledged, {check['submits_lost']} lost; "
            f"retries {r['app']['retries']}; bare {bare_check['acknowledged']} acknowledged, "
            f"{bare_check['stored']} stored: {'ok' if r['bare_ok'] else 'NOT A VALID BASELINE'}"
        )
        if r["app"]["failures"]:
            print("      failures:", *r["app"]["failures"], sep="\n        ")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="Exit status: 0 when every round stored what it acknowledged (app and bare "
        "alike), 1 otherwise. The ratio goal is reported, not enforced in the exit status.",
    )
    parser.add_argument("--tablets", type=int, default=200, help="simulated tablets (200)")
    parser.add_argument("--workers", type=int, default=2, help="uvicorn workers (2)")
    parser.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="interleaved rounds (bare, app, bare, app, ...) per database; the figures are "
        "their medians, with the lowest and highest round (3)",
    )
    parser.add_argument(
        "--databases", default="sqlite,postgresql", help="comma-separated: sqlite,postgresql"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--state-on-open",
        action="store_true",
        help="each tablet also GETs its state when it opens (the page itself does not)",
    )
    parser.add_argument(
        "--pool-size",
        type=int,
        default=None,
        help="database connections each worker keeps open, app and bare alike (default: the "
        "app's, 20, with 20 more opened and closed again under load)",
    )
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args(argv)
    kinds = [k.strip() for k in args.databases.split(",") if k.strip()]
    bad = [k for k in kinds if k not in ("sqlite", "postgresql")]
    if bad or not kinds:
        parser.error(f"--databases: give sqlite and/or postgresql (not {bad or 'nothing'})")
    for name in ("tablets", "workers", "rounds"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be at least 1")
    work = Path(tempfile.mkdtemp(prefix="load-answers-"))
    results = []

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        for kind in kinds:
            result = bench_database(
                kind,
                rounds=args.rounds,
                tablets=args.tablets,
                workers=args.workers,
                work=work,
                seed=args.seed,
                state_on_open=args.state_on_open,
                pool_size=args.pool_size,
                progress=progress,
            )
            results.append(result)
            if not args.json:
                _print(result)
    finally:
        all_ok = len(results) == len(kinds) and all(r["ok"] and r["bare_ok"] for r in results)
        if all_ok:
            shutil.rmtree(work, ignore_errors=True)
        else:
            print(f"server logs kept in {work}", file=sys.stderr)
    if args.json:
        print(json.dumps({"results": results}, indent=2))
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
