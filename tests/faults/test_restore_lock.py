"""``restore`` refuses while a server uses the database, and a server does not start while a
restore runs: the server's lock (services/db_lock.py), on SQLite and PostgreSQL.

Without it ``restore --force`` "succeeded" under a running server that kept the old file, and
every enrolment it had answered 201 was lost.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlmodel import Session
from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.db import make_engine
from study_app.protocol import load_protocol
from study_app.rehearsal.server import serve_in_background
from study_app.services import accounts
from study_app.services.db_lock import DatabaseInUseError, exclusive, hold_for_server
from study_app.services.studies import ensure_study
from study_app.settings import DEFAULT_PROTOCOL_PATH, Settings
from tests.dashboard.conftest import PASSWORD, fast_robot

pytestmark = pytest.mark.slow


def _cli(*args: str) -> Any:
    return CliRunner().invoke(app, list(args))


def _codes(client: httpx.Client) -> list[str]:
    return [p["code"] for p in client.get("/api/participants").json()]


def test_restore_is_refused_while_a_server_uses_the_database(
    database_url: str, tmp_path: Path
) -> None:
    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        accounts.create_user(db=db, username="alice", password=PASSWORD, role="experimenter")
        db.commit()
    engine.dispose()
    key = ("--key-file", str(tmp_path / "study.secret_key"))
    folder = tmp_path / "backup"
    assert _cli("backup", "--database", database_url, "--out", str(folder), *key).exit_code == 0
    settings = Settings(database_url=database_url, secret_key="restore-lock-secret-0123456789")

    with (
        serve_in_background(settings, robot_client=fast_robot()) as base_url,
        httpx.Client(base_url=base_url, timeout=30) as client,
    ):
        login = client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
        headers = {"X-CSRF-Token": login.json()["csrf_token"]}
        enrolled = client.post(
            "/api/participants", json={"code": "P01", "age": 30}, headers=headers
        )
        assert enrolled.status_code == 201, enrolled.text
        refused = _cli("restore", str(folder), "--database", database_url, "--force", *key)
        assert refused.exit_code == 1, refused.output
        assert "a server is using" in refused.output
        assert "stop the server first" in refused.output
        # The server's data stays: the enrolment it answered 201 is still there.
        assert _codes(client) == ["P01"]
        again = client.post("/api/participants", json={"code": "P02", "age": 31}, headers=headers)
        assert again.status_code == 201
        assert _codes(client) == ["P01", "P02"]

    # The server stopped: its lock is gone, the restore goes through (back to no participant).
    restored = _cli("restore", str(folder), "--database", database_url, "--force", *key)
    assert restored.exit_code == 0, restored.output
    with exclusive(database_url), pytest.raises(DatabaseInUseError, match="a restore is"):
        hold_for_server(database_url)
    held = hold_for_server(database_url)  # free again once the restore is done
    held.release()
