"""The audit log's hash chain: tampering through SQL is named by `study-app audit verify`, on
SQLite and PostgreSQL; the app's own PostgreSQL role cannot alter the audit table at all."""

from __future__ import annotations

import json
import os
import sqlite3
import threading
from typing import Any

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError
from sqlmodel import Session
from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.db import make_engine
from study_app.migrate import upgrade
from study_app.services import audit, audit_chain
from study_app.services.db_roles import grant_app_role

APP_ROLE_ENV = "STUDY_APP_TEST_POSTGRES_APP_ROLE"


def _record(url: str, count: int, actor: str = "alice") -> None:
    engine = make_engine(url)
    with Session(engine) as db:
        for n in range(count):
            audit.record(
                db=db,
                actor=actor,
                action="test.event",
                target_type="x",
                target_id=n,
                details={"n": n, "pair": (1, 2), "text": "Ünïcode"},
            )
            db.commit()
    engine.dispose()


def _verify(url: str) -> dict[str, Any]:
    result = CliRunner().invoke(app, ["audit", "verify", "--database", url, "--json"])
    report: dict[str, Any] = json.loads(result.stdout)
    assert result.exit_code == (0 if report["ok"] else 1)
    return report


def _sql(url: str, *statements: str) -> None:
    engine = make_engine(url)
    with engine.begin() as connection:
        for statement in statements:
            connection.execute(text(statement))
    engine.dispose()


def _lift_guard(url: str) -> str:
    if url.startswith("sqlite"):
        return "DROP TRIGGER audit_event_no_update"
    return "ALTER TABLE audit_event DISABLE TRIGGER audit_event_no_change"


def test_an_intact_log_verifies(database_url: str) -> None:
    _record(database_url, 5)
    report = _verify(database_url)
    assert report["ok"] and report["events"] == 5 and report["head_seq"] == 5


def test_a_changed_event_is_named_as_the_first_broken_link(database_url: str) -> None:
    _record(database_url, 5)
    guard = _lift_guard(database_url)
    _sql(database_url, guard, "UPDATE audit_event SET actor = 'mallory' WHERE seq = 3")
    report = _verify(database_url)
    assert report["broken"]["seq"] == 3 and "do not match its hash" in report["broken"]["problem"]
    assert "missing or disabled" in report["missing_trigger"]


def test_deleted_events_are_named_even_under_a_valid_tail(database_url: str) -> None:
    _record(database_url, 5)
    guard = "DROP TRIGGER audit_event_no_delete" if database_url.startswith("sqlite") else None
    lift = _lift_guard(database_url)
    _sql(database_url, *(s for s in (guard, lift) if s), "DELETE FROM audit_event WHERE seq = 2")
    assert _verify(database_url)["broken"]["problem"].startswith("event(s) seq 2..2 are missing")

    _sql(database_url, "DELETE FROM audit_event")
    _record(database_url, 3)  # a fresh, valid tail cannot hide the deletion: seq 6..8
    assert _verify(database_url)["broken"]["problem"].startswith("event(s) seq 1..5 are missing")


def test_the_last_event_deleted_or_an_event_added_by_sql(database_url: str) -> None:
    _record(database_url, 3)
    guard = "DROP TRIGGER audit_event_no_delete" if database_url.startswith("sqlite") else None
    _sql(database_url, *(s for s in (guard, _lift_guard(database_url)) if s))
    _sql(database_url, "DELETE FROM audit_event WHERE seq = 3")
    report = _verify(database_url)
    assert (
        report["broken"]["seq"] == 3 and "last event(s) were deleted" in report["broken"]["problem"]
    )


def test_an_event_inserted_by_sql_is_outside_the_chain(database_url: str) -> None:
    _record(database_url, 2)
    _sql(
        database_url,
        "INSERT INTO audit_event (at, actor, action, target_type, details, prev_hash, hash) "
        "VALUES ('2026-12-24 10:00:00+00', 'alice', 'x', 'y', '{}', '', '')",
    )
    report = _verify(database_url)
    assert report["broken"]["seq"] is None and "outside the chain" in report["broken"]["problem"]


def test_sqlite_insert_or_replace_is_refused(sqlite_url: str) -> None:
    _record(sqlite_url, 3)
    connection = sqlite3.connect(make_url(sqlite_url).database or "")
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        connection.execute(
            "INSERT OR REPLACE INTO audit_event "
            "(id, seq, at, actor, action, target_type, details, prev_hash, hash) "
            "SELECT id, seq, at, 'mallory', action, target_type, details, prev_hash, hash "
            "FROM audit_event WHERE seq = 2"
        )
    connection.close()
    assert _verify(sqlite_url)["ok"]


def test_concurrent_writers_keep_one_chain(database_url: str) -> None:
    threads = [
        threading.Thread(target=_record, args=(database_url, 8, f"writer{n}")) for n in range(4)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    report = _verify(database_url)
    assert report["ok"] and report["events"] == 32


def test_the_migration_chains_events_written_before_it(tmp_path: Any) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "e57b0c2a9f14")
    _sql(
        url,
        *(
            "INSERT INTO audit_event (at, actor, action, target_type, target_id, details) "
            f"VALUES ('2026-12-1{n} 10:00:00.000001', 'bob', 'old.event', 'x', {n}, "
            f"'{{\"n\": {n}}}')"
            for n in range(4)
        ),
    )
    upgrade(url)
    _record(url, 2)
    report = _verify(url)
    assert report["ok"] and report["events"] == 6


def test_the_start_up_check_reports_a_broken_chain(sqlite_url: str) -> None:
    _record(sqlite_url, 2)
    engine = make_engine(sqlite_url)
    assert audit_chain.check_audit_log(engine) == "ok"
    _sql(sqlite_url, _lift_guard(sqlite_url), "UPDATE audit_event SET action = 'x' WHERE seq = 1")
    assert audit_chain.check_audit_log(engine).startswith("audit log broken at seq 1")
    engine.dispose()


def test_the_apps_postgres_role_cannot_alter_the_audit_table(postgres_url: str) -> None:
    """The owner migrated and granted; the app's role appends events and can do nothing else
    to them: no UPDATE, DELETE, TRUNCATE, no disabling or dropping the triggers."""
    role = os.environ.get(APP_ROLE_ENV)
    if not role:
        if os.environ.get("CI"):
            pytest.fail(f"{APP_ROLE_ENV} is not set; scripts/start-postgres.sh creates the role")
        pytest.skip(f"{APP_ROLE_ENV} not set (run scripts/start-postgres.sh)")
    owner = make_engine(postgres_url)
    with owner.begin() as connection:
        grant_app_role(connection, role)
    owner.dispose()
    app_url = make_url(postgres_url).set(username=role, password=role)
    app_text = app_url.render_as_string(hide_password=False)
    _record(app_text, 3)  # the app's own work goes on
    engine = create_engine(app_text)
    for statement in (
        "UPDATE audit_event SET actor = 'mallory'",
        "DELETE FROM audit_event",
        "TRUNCATE audit_event",
        "ALTER TABLE audit_event DISABLE TRIGGER ALL",
        "DROP TRIGGER audit_event_no_change ON audit_event",
        "DROP TABLE audit_event",
    ):
        with engine.begin() as connection, pytest.raises(DBAPIError) as refused:
            connection.execute(text(statement))
        assert "permission denied" in str(refused.value) or "must be owner" in str(refused.value)
    engine.dispose()
    for url, expected in ((app_text, "ok"), (postgres_url, "ok; the app's database role owns")):
        checked = make_engine(url)
        try:  # connected as the owner, the start-up check warns
            assert audit_chain.check_audit_log(checked).startswith(expected)
        finally:
            checked.dispose()
    assert _verify(postgres_url)["events"] == 3
