"""``study-app backup`` / ``restore`` round trips, checksums, and refusals (SQLite, PostgreSQL)."""

from __future__ import annotations

import json
import os
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url
from sqlmodel import Session, SQLModel
from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.db import make_engine
from study_app.services import audit
from study_app.services import questionnaire as service
from tests.faults._harness import questionnaire_links

pytestmark = pytest.mark.slow


def _fill(database_url: str) -> None:
    """Participants, answers (some changed), a submitted questionnaire, audit events."""
    links = questionnaire_links(database_url, 3)
    engine = make_engine(database_url)
    with Session(engine) as db:
        for n, link in enumerate(links):
            response = service.find_by_token(db=db, token=link.token)
            for k, item_id in enumerate(link.item_ids):
                service.save_answer(db=db, response=response, item_id=item_id, value=k % 7 + 1)
            service.save_answer(db=db, response=response, item_id=link.item_ids[0], value=7)
            if n == 0:
                service.submit(db=db, response=response)
            audit.record(db=db, actor="test", action="test.fill", target_type="x", target_id=n)
        db.commit()
    engine.dispose()


def _tables(database_url: str) -> dict[str, list[tuple[Any, ...]]]:
    """Every table's rows (ordered by primary key), values as text."""
    engine = make_engine(database_url)
    out = {}
    with engine.connect() as connection:
        for table in SQLModel.metadata.sorted_tables:
            order = ", ".join(c.name for c in table.primary_key.columns)
            rows = connection.execute(text(f'SELECT * FROM "{table.name}" ORDER BY {order}'))
            out[table.name] = [tuple(str(v) for v in row) for row in rows]
        out["alembic_version"] = [
            tuple(r) for r in connection.execute(text("SELECT version_num FROM alembic_version"))
        ]
    engine.dispose()
    return out


@pytest.fixture
def empty_target(database_url: str, tmp_path: Path) -> Iterator[str]:
    """An empty database of the same engine to restore into."""
    if database_url.startswith("sqlite"):
        yield f"sqlite:///{tmp_path / 'restored.db'}"
        return
    admin_url = os.environ["STUDY_APP_TEST_POSTGRES_URL"]
    name = f"study_restore_{uuid.uuid4().hex[:10]}"
    admin = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield make_url(admin_url).set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as connection:
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def _cli(*args: str) -> Any:
    return CliRunner().invoke(app, list(args))


def test_backup_and_restore_round_trip(
    database_url: str, empty_target: str, tmp_path: Path
) -> None:
    _fill(database_url)
    before = _tables(database_url)
    folder = tmp_path / "backup"
    result = _cli("backup", "--database", database_url, "--out", str(folder), "--json")
    assert result.exit_code == 0, result.output
    meta = json.loads(result.stdout)
    assert meta["kind"] == "backup" and meta["alembic_revision"] == before["alembic_version"][0][0]
    assert meta["studies"][0]["protocol_sha256"] == meta["protocol_sha256"]
    assert len(meta["protocol_sha256"]) == 64
    # The checksum file is the one sha256sum checks.
    check = subprocess.run(["sha256sum", "-c", "SHA256SUMS"], cwd=folder, capture_output=True)
    assert check.returncode == 0, check.stdout

    restored = _cli("restore", str(folder), "--database", empty_target)
    assert restored.exit_code == 0, restored.output
    assert _tables(empty_target) == before
    assert sum(len(rows) for rows in before.values()) > 40  # there was data to compare

    # A second restore onto a database holding a study needs --force.
    again = _cli("restore", str(folder), "--database", empty_target)
    assert again.exit_code == 1 and "--force" in again.output
    forced = _cli("restore", str(folder), "--database", empty_target, "--force")
    assert forced.exit_code == 0, forced.output
    assert _tables(empty_target) == before


def test_a_damaged_backup_is_refused_and_the_target_untouched(
    database_url: str, empty_target: str, tmp_path: Path
) -> None:
    _fill(database_url)
    folder = tmp_path / "backup"
    assert _cli("backup", "--database", database_url, "--out", str(folder)).exit_code == 0
    dump = next(p for p in folder.iterdir() if p.name.startswith("study."))
    data = bytearray(dump.read_bytes())
    data[len(data) // 2] ^= 0xFF
    dump.write_bytes(bytes(data))
    result = _cli("restore", str(folder), "--database", empty_target)
    assert result.exit_code == 1
    assert f"{dump.name}: SHA-256 differs" in result.output
    if empty_target.startswith("sqlite"):
        assert not Path(make_url(empty_target).database or "").exists()
    else:
        engine = make_engine(empty_target)
        with engine.connect() as connection:
            tables = connection.execute(
                text("SELECT count(*) FROM information_schema.tables WHERE table_schema='public'")
            ).scalar()
        engine.dispose()
        assert tables == 0


def test_backup_refuses_an_existing_folder_and_leaves_no_partial(
    sqlite_url: str, tmp_path: Path
) -> None:
    folder = tmp_path / "exists"
    folder.mkdir()
    result = _cli("backup", "--database", sqlite_url, "--out", str(folder))
    assert result.exit_code == 1 and "already exists" in result.output
    missing = _cli(
        "backup", "--database", f"sqlite:///{tmp_path / 'none.db'}", "--out", str(tmp_path / "b")
    )
    assert missing.exit_code == 1 and "no such database file" in missing.output
    assert not (tmp_path / "none.db").exists()
    assert not (tmp_path / "b").exists() and not (tmp_path / "b.partial").exists()
