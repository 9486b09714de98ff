"""``study-app backup`` / ``restore`` round trips, checksums, and refusals (SQLite, PostgreSQL)."""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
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


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    """The study's secret key file (created by the first backup, mode 0600)."""
    return tmp_path / "study.secret_key"


def _cli(*args: str) -> Any:
    return CliRunner().invoke(app, list(args))


def test_backup_and_restore_round_trip(
    database_url: str, empty_target: str, tmp_path: Path, key_file: Path
) -> None:
    _fill(database_url)
    before = _tables(database_url)
    folder = tmp_path / "backup"
    key = ("--key-file", str(key_file))
    result = _cli("backup", "--database", database_url, "--out", str(folder), "--json", *key)
    assert result.exit_code == 0, result.output
    meta = json.loads(result.stdout)
    assert meta["kind"] == "backup" and meta["alembic_revision"] == before["alembic_version"][0][0]
    assert meta["studies"][0]["protocol_sha256"] == meta["protocol_sha256"]
    assert len(meta["protocol_sha256"]) == 64
    # The checksum file is the one sha256sum checks.
    check = subprocess.run(["sha256sum", "-c", "SHA256SUMS"], cwd=folder, capture_output=True)
    assert check.returncode == 0, check.stdout

    assert meta["signature"]["algorithm"] == "HMAC-SHA256"
    assert meta["audit_chain"]["ok"] and meta["audit_chain"]["head_seq"] >= 4

    restored = _cli("restore", str(folder), "--database", empty_target, *key)
    assert restored.exit_code == 0, restored.output
    assert _tables(empty_target) == before
    assert sum(len(rows) for rows in before.values()) > 40  # there was data to compare

    # A second restore onto a database holding a study needs --force.
    again = _cli("restore", str(folder), "--database", empty_target, *key)
    assert again.exit_code == 1 and "--force" in again.output
    forced = _cli("restore", str(folder), "--database", empty_target, "--force", *key)
    assert forced.exit_code == 0, forced.output
    assert _tables(empty_target) == before


def _assert_untouched(empty_target: str) -> None:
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


def test_a_damaged_backup_is_refused_and_the_target_untouched(
    database_url: str, empty_target: str, tmp_path: Path, key_file: Path
) -> None:
    _fill(database_url)
    folder = tmp_path / "backup"
    key = ("--key-file", str(key_file))
    assert _cli("backup", "--database", database_url, "--out", str(folder), *key).exit_code == 0
    dump = next(p for p in folder.iterdir() if p.name.startswith("study."))
    data = bytearray(dump.read_bytes())
    data[len(data) // 2] ^= 0xFF
    dump.write_bytes(bytes(data))
    result = _cli("restore", str(folder), "--database", empty_target, *key)
    assert result.exit_code == 1
    assert f"{dump.name}: SHA-256 differs" in result.output
    _assert_untouched(empty_target)


def _rewrite_checksums(folder: Path, *, sums: bool = True) -> None:
    """What an attacker without the key does after editing a file: recompute its checksums."""
    path = folder / "manifest.json"
    meta = json.loads(path.read_text())
    for name in meta["files"]:
        meta["files"][name] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
    path.write_text(json.dumps(meta))
    if sums:
        lines = "".join(f"{digest}  {name}\n" for name, digest in meta["files"].items())
        (folder / "SHA256SUMS").write_text(lines)


def test_an_edited_database_with_recomputed_checksums_is_refused(
    sqlite_url: str, tmp_path: Path, key_file: Path
) -> None:
    """The issue's attack: an admin added to the backup's database, its hash recomputed in
    manifest.json and SHA256SUMS. Without the key the signature cannot follow."""
    _fill(sqlite_url)
    folder = tmp_path / "backup"
    key = ("--key-file", str(key_file))
    assert _cli("backup", "--database", sqlite_url, "--out", str(folder), *key).exit_code == 0
    copy = sqlite3.connect(folder / "study.sqlite")
    copy.execute(
        "INSERT INTO experimenter (username, password_hash, role, is_admin, active, created_at) "
        "VALUES ('mallory', 'x', 'experimenter', 1, 1, '2026-12-24 00:00:00')"
    )
    copy.execute("DROP TRIGGER audit_event_no_update")
    copy.commit()
    copy.close()
    _rewrite_checksums(folder)
    target = f"sqlite:///{tmp_path / 'restored.db'}"
    result = _cli("restore", str(folder), "--database", target, *key)
    assert result.exit_code == 1
    assert "signature does not match" in result.output
    _assert_untouched(target)


def test_every_checksum_and_the_signature_are_checked(
    sqlite_url: str, tmp_path: Path, key_file: Path
) -> None:
    _fill(sqlite_url)
    key = ("--key-file", str(key_file))
    folder = tmp_path / "backup"
    assert _cli("backup", "--database", sqlite_url, "--out", str(folder), *key).exit_code == 0
    target = f"sqlite:///{tmp_path / 'restored.db'}"
    pristine = {p.name: p.read_bytes() for p in folder.iterdir()}

    def reset() -> None:
        for name, data in pristine.items():
            (folder / name).write_bytes(data)

    # SHA256SUMS edited alone (sha256sum -c would pass a swapped dump): refused.
    sums = folder / "SHA256SUMS"
    sums.write_text(sums.read_text().replace(sums.read_text()[:8], "00000000"))
    result = _cli("restore", str(folder), "--database", target, *key)
    assert result.exit_code == 1 and "SHA256SUMS: does not list" in result.output
    reset()
    sums.unlink()
    result = _cli("restore", str(folder), "--database", target, *key)
    assert result.exit_code == 1 and "SHA256SUMS: missing" in result.output
    reset()
    # An unsigned manifest: refused.
    meta = json.loads((folder / "manifest.json").read_text())
    del meta["signature"]
    (folder / "manifest.json").write_text(json.dumps(meta))
    result = _cli("restore", str(folder), "--database", target, *key)
    assert result.exit_code == 1 and "not signed" in result.output
    reset()
    # Another study's key: refused, and the message says so.
    other = tmp_path / "other.secret_key"
    result = _cli("restore", str(folder), "--database", target, "--key-file", str(other))
    assert result.exit_code == 1 and "no secret key at" in result.output
    other.write_text("another-study-key-0123456789abcdef\n")
    other.chmod(0o600)
    result = _cli("restore", str(folder), "--database", target, "--key-file", str(other))
    assert result.exit_code == 1 and "another study's key" in result.output
    _assert_untouched(target)
    # The pristine backup restores.
    reset()
    assert _cli("restore", str(folder), "--database", target, *key).exit_code == 0


def test_backup_of_a_broken_audit_log_says_so_and_the_chain_is_checked_against_it(
    sqlite_url: str, tmp_path: Path, key_file: Path
) -> None:
    _fill(sqlite_url)
    key = ("--key-file", str(key_file))
    good = tmp_path / "good"
    assert _cli("backup", "--database", sqlite_url, "--out", str(good), *key).exit_code == 0
    path = make_url(sqlite_url).database or ""
    # Someone holding the database file rewrites the second event and recomputes every link
    # after it (and the head): the chain alone cannot tell...
    connection = sqlite3.connect(path)
    connection.execute("DROP TRIGGER audit_event_no_update")
    connection.execute("UPDATE audit_event SET actor = 'mallory' WHERE seq = 2")
    _rechain(connection)
    connection.commit()
    assert _cli("audit", "verify", "--database", sqlite_url).exit_code == 1  # trigger gone
    connection.execute(
        "CREATE TRIGGER audit_event_no_update BEFORE UPDATE ON audit_event "
        "BEGIN SELECT RAISE(ABORT, 'append-only'); END"
    )
    connection.commit()
    connection.close()
    assert _cli("audit", "verify", "--database", sqlite_url).exit_code == 0
    # ... but the signed backup taken before holds the old head.
    result = _cli("audit", "verify", "--database", sqlite_url, "--backup", str(good), *key)
    assert result.exit_code == 1 and "chain rewritten" in result.output
    # A backup of a broken chain is written, exits 1 and names the link.
    connection = sqlite3.connect(path)
    connection.execute("DROP TRIGGER audit_event_no_update")
    connection.execute("UPDATE audit_event SET actor = 'eve' WHERE seq = 3")
    connection.commit()
    connection.close()
    broken = tmp_path / "broken"
    result = _cli("backup", "--database", sqlite_url, "--out", str(broken), "--json", *key)
    assert result.exit_code == 1 and "broken at seq 3" in result.output
    assert json.loads((broken / "manifest.json").read_text())["audit_chain"]["ok"] is False


def _rechain(connection: sqlite3.Connection) -> None:
    from study_app.services.audit_chain import GENESIS_HASH, link_hash

    prev = GENESIS_HASH
    rows = connection.execute(
        "SELECT id, seq, study_id, at, actor, action, target_type, target_id, details "
        "FROM audit_event ORDER BY seq"
    ).fetchall()
    for row in rows:
        digest = link_hash(
            seq=row[1],
            prev_hash=prev,
            study_id=row[2],
            at=row[3],
            actor=row[4],
            action=row[5],
            target_type=row[6],
            target_id=row[7],
            details=json.loads(row[8]),
        )
        connection.execute(
            "UPDATE audit_event SET prev_hash = ?, hash = ? WHERE id = ?", (prev, digest, row[0])
        )
        prev = digest
    connection.execute("UPDATE audit_chain_head SET last_hash = ?", (prev,))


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
