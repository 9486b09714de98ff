"""A real ``study-app serve`` process for the fault tests: start, wait until healthy, kill.

The server runs as the CLI runs it (uvicorn, its signal handling, its workers), on 127.0.0.1 at
a free port, on a database the test made. Output goes to a log file the failure message shows.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
from sqlmodel import Session

from study_app.db import make_engine
from study_app.services import accounts
from study_app.services.seeding import OpenLink, open_questionnaire_links

ROOT = Path(__file__).resolve().parents[2]
PASSWORD = "correct horse battery staple"
SECRET_KEY = "fault-tests-secret-key-0123456789abcdef0123456789abcdef"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def add_user(database_url: str, username: str, role: str = "experimenter") -> None:
    engine = make_engine(database_url)
    with Session(engine) as db:
        accounts.create_user(db=db, username=username, password=PASSWORD, role=role)
        db.commit()
    engine.dispose()


def server_env(database_url: str, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("STUDY_APP_")}
    env.update(
        PYTHONPATH=str(ROOT),
        STUDY_APP_DATABASE_URL=database_url,
        STUDY_APP_SECRET_KEY=SECRET_KEY,
        STUDY_APP_PROTOCOL_PATH=str(ROOT / "protocols" / "senft2020.toml"),
    )
    env.update(extra)
    return env


@dataclass
class Server:
    """One ``study-app serve`` process."""

    database_url: str
    workdir: Path
    env_extra: dict[str, str] = field(default_factory=dict)
    workers: int = 1
    port: int = field(default_factory=free_port)
    process: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def log_path(self) -> Path:
        return self.workdir / f"server-{self.port}.log"

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def start(self, *, timeout_s: float = 60.0) -> Server:
        command = [sys.executable, "-m", "study_app.cli.main", "serve", "--port", str(self.port)]
        if self.workers > 1:
            command += ["--workers", str(self.workers)]
        with self.log_path.open("ab") as log:
            self.process = subprocess.Popen(
                command,
                cwd=self.workdir,
                env=server_env(self.database_url, **self.env_extra),
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise AssertionError(f"the server exited at start:\n{self.log()}")
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(self.url + "/healthz", timeout=2).status_code == 200:
                    return self
            time.sleep(0.2)
        self.kill()
        raise AssertionError(f"the server did not become healthy:\n{self.log()}")

    def signal(self, sig: signal.Signals) -> None:
        assert self.process is not None
        self.process.send_signal(sig)

    def wait(self, timeout_s: float) -> int | None:
        assert self.process is not None
        try:
            return self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def kill(self) -> None:
        """SIGKILL the server and its workers (its own process group only)."""
        if self.process is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(10)

    def __enter__(self) -> Server:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.kill()


def login(client: httpx.Client, username: str) -> dict[str, str]:
    """Log ``client`` in; the headers its changing requests need."""
    response = client.post("/api/auth/login", json={"username": username, "password": PASSWORD})
    assert response.status_code == 200, response.text
    return {"X-CSRF-Token": response.json()["csrf_token"]}


def enrol(client: httpx.Client, headers: dict[str, str], code: str) -> dict[str, Any]:
    response = client.post("/api/participants", json={"code": code, "age": 30}, headers=headers)
    assert response.status_code == 201, response.text
    result: dict[str, Any] = response.json()
    return result


@contextlib.contextmanager
def running(database_url: str, workdir: Path, **kwargs: Any) -> Iterator[Server]:
    server = Server(database_url=database_url, workdir=workdir, **kwargs)
    with server:
        yield server


def load_study(database_url: str) -> None:
    """The paper's study in the database (what ``serve`` would load at its start)."""
    from study_app.protocol import load_protocol
    from study_app.services.studies import ensure_study
    from study_app.settings import DEFAULT_PROTOCOL_PATH

    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        db.commit()
    engine.dispose()


Link = OpenLink


def questionnaire_links(database_url: str, n: int, *, prefix: str = "Q") -> list[Link]:
    """``n`` participants, each with the questionnaire link of their first session."""
    load_study(database_url)
    engine = make_engine(database_url)
    with Session(engine) as db:
        links = open_questionnaire_links(db=db, n=n, code_prefix=prefix)
        db.commit()
    engine.dispose()
    return links


def stored_answers(database_url: str, response_ids: list[int]) -> dict[tuple[int, str], int]:
    """(response id, item id) -> stored value."""
    from sqlmodel import col, select

    from study_app.models import ItemAnswer

    engine = make_engine(database_url)
    with Session(engine) as db:
        rows = db.exec(select(ItemAnswer).where(col(ItemAnswer.response_id).in_(response_ids)))
        out = {(r.response_id, r.item_id): r.value for r in rows}
    engine.dispose()
    return out
