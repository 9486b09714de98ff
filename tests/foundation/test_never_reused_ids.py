"""A deleted row's id is never given to another row (issue 23: SQLite reused them).

SQLite picks max(id) + 1 unless a table is AUTOINCREMENT: deleting the participant enrolled
last gave their id, and their sessions' and tasks' ids, to the next one, so the audit log's
events about the deleted participant (and old links, exports) named the new one.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

from alembic import command
from sqlmodel import Session, select

from study_app.db import make_engine
from study_app.migrate import alembic_config, upgrade
from study_app.models import NEVER_REUSED_IDS, Participant, StudySession, Task
from study_app.protocol import load_protocol
from study_app.services import participants
from study_app.services.studies import current_study, ensure_study
from study_app.settings import DEFAULT_PROTOCOL_PATH

BEFORE = "3c8f5a2e9d47"  # the revision before AUTOINCREMENT
REPAIR_BEFORE = "c4d8a2f61e07"  # the revision before the repair of damaged tables


def _ids_of(db: Session, participant_id: int) -> set[tuple[str, int]]:
    sessions = participants.sessions_of(db=db, participant_id=participant_id)
    session_ids = [s.id for s in sessions]
    tasks = db.exec(select(Task).where(Task.session_id.in_(session_ids))).all()  # type: ignore[union-attr]
    return (
        {("participant", participant_id)}
        | {("study_session", s.id or 0) for s in sessions}
        | {("task", t.id or 0) for t in tasks}
    )


def _enrol(db: Session, code: str) -> set[tuple[str, int]]:
    study = current_study(db=db)
    assert study is not None
    participant = participants.enrol(db=db, study=study, code=code)
    db.commit()
    assert participant.id is not None
    return _ids_of(db, participant.id)


def _delete(db: Session, code: str) -> None:
    participant = db.exec(select(Participant).where(Participant.code == code)).one()
    assert participant.id is not None
    participants.delete_participant(db=db, participant_id=participant.id, actor="test")
    db.commit()


def _indexes_and_triggers(path: Path) -> set[str]:
    with sqlite3.connect(path) as raw:
        rows = raw.execute(
            "SELECT name FROM sqlite_master WHERE type IN ('index', 'trigger') "
            "AND name NOT LIKE 'sqlite_autoindex%'"
        )
        return {str(row[0]) for row in rows}


def test_a_deleted_participants_ids_are_never_given_again(db: Session) -> None:
    _enrol(db, "P01")
    gone = _enrol(db, "P02")  # the last one enrolled: SQLite used to hand its ids on
    _delete(db, "P02")
    new = _enrol(db, "P03")
    assert not gone & new, f"ids given again: {sorted(gone & new)}"
    assert db.exec(select(StudySession)).all()  # P01's and P03's sessions are there


def test_the_migration_keeps_ids_the_audit_log_names_from_being_reused(tmp_path: Path) -> None:
    """A database from before the revision whose audit log names participant 7 and session
    30, rows deleted since (their ids free again on the old schema), upgraded: the counters
    start past them, and indexes and triggers survive the copies. Later migrations that copy
    these tables keep AUTOINCREMENT and the counters (the models' ``before_create`` hook and
    ``migrations/env.py``). Down and up again works. Written in SQL: the models follow head."""
    path = tmp_path / "old.db"
    url = f"sqlite:///{path}"
    upgrade(url, BEFORE)
    with sqlite3.connect(path) as raw:
        for target_type, target_id in (("participant", 7), ("study_session", 30)):
            raw.execute(
                "INSERT INTO audit_event (at, actor, action, target_type, target_id, details, "
                "seq) VALUES ('2026-12-24 10:00:00', 'alice', 'participant.delete', ?, ?, '{}', "
                "NULL)",
                (target_type, target_id),
            )
    indexes_before = _indexes_and_triggers(path)
    upgrade(url)
    with sqlite3.connect(path) as raw:
        schema = dict(raw.execute("SELECT name, sql FROM sqlite_master WHERE type = 'table'"))
        counters = dict(raw.execute("SELECT name, seq FROM sqlite_sequence"))
    for table in NEVER_REUSED_IDS:
        assert "AUTOINCREMENT" in schema[table], table
    assert "AUTOINCREMENT" not in schema["audit_event"]
    assert counters["participant"] >= 7 and counters["study_session"] >= 30
    assert _indexes_and_triggers(path) >= indexes_before  # copied with the rows

    engine = make_engine(url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        db.commit()
        first = _enrol(db, "P01")
        assert min(i for kind, i in first if kind == "participant") > 7
        assert min(i for kind, i in first if kind == "study_session") > 30
        _delete(db, "P01")
    engine.dispose()

    command.downgrade(alembic_config(url), BEFORE)
    upgrade(url)
    engine = make_engine(url)
    with Session(engine) as db:
        again = _enrol(db, "P02")
        assert not first & again, f"ids given again: {sorted(first & again)}"
    engine.dispose()


DAMAGED = ("participant", "study_session")  # what the between-groups copy dropped, 2026-12-24


def _strip_autoincrement(path: Path, tables: tuple[str, ...]) -> None:
    """Make ``tables`` what the between-groups revision's copy left for a few minutes on the
    24th: the same table without AUTOINCREMENT and without a counter."""
    with sqlite3.connect(path) as raw:
        raw.execute("PRAGMA writable_schema = ON")
        for table in tables:
            raw.execute(
                "UPDATE sqlite_master SET sql = replace(sql, ' AUTOINCREMENT', '') "
                "WHERE type = 'table' AND name = ?",
                (table,),
            )
            raw.execute("DELETE FROM sqlite_sequence WHERE name = ?", (table,))
        raw.execute("PRAGMA writable_schema = OFF")
    with sqlite3.connect(path) as raw:  # a fresh connection reads the edited schema
        assert raw.execute("PRAGMA integrity_check").fetchone() == ("ok",)


def _schema(path: Path) -> dict[str, str]:
    with sqlite3.connect(path) as raw:
        return dict(raw.execute("SELECT name, sql FROM sqlite_master WHERE type = 'table'"))


def test_the_repair_revision_gives_damaged_tables_autoincrement_back(tmp_path: Path) -> None:
    """A database whose participant and session tables lost AUTOINCREMENT (upgraded on the
    24th while the between-groups copy dropped it) reuses a deleted participant's ids - the
    damage is real - until it is upgraded: then no id the audit log names is given again, a
    deletion frees no id from then on, and indexes and triggers survive the copies."""
    path = tmp_path / "damaged.db"
    url = f"sqlite:///{path}"
    upgrade(url, REPAIR_BEFORE)
    engine = make_engine(url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        db.commit()
        _enrol(db, "P01")
    engine.dispose()
    _strip_autoincrement(path, DAMAGED)
    engine = make_engine(url)
    with Session(engine) as db:
        gone = _enrol(db, "P02")
        _delete(db, "P02")  # the audit log names P02's participant id
        reused = _enrol(db, "P03")
        assert gone & reused, "the stripped schema should reuse ids (the damage the repair fixes)"
        _delete(db, "P03")
    engine.dispose()
    indexes_before = _indexes_and_triggers(path)

    upgrade(url)
    schema = _schema(path)
    for table in NEVER_REUSED_IDS:
        assert "AUTOINCREMENT" in schema[table], table
    assert _indexes_and_triggers(path) >= indexes_before
    engine = make_engine(url)
    with Session(engine) as db:
        after = _enrol(db, "P04")
        # the deleted participants' ids the audit log names are not given again (their
        # sessions' ids, deleted while the table was damaged and named nowhere, may be:
        # the limit the revision states)
        named = {i for kind, i in gone | reused if kind == "participant"}
        assert not named & {i for kind, i in after if kind == "participant"}
        # and from now on a deletion frees no id at all
        _delete(db, "P04")
        again = _enrol(db, "P05")
    engine.dispose()
    assert not after & again, f"ids given again after the repair: {sorted(after & again)}"


def test_the_repair_revision_leaves_an_undamaged_database_as_it_was(tmp_path: Path) -> None:
    path = tmp_path / "sound.db"
    url = f"sqlite:///{path}"
    upgrade(url, REPAIR_BEFORE)
    before = _schema(path)
    upgrade(url)
    assert _schema(path) == before
