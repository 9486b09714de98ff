"""Data safety: migrations carry existing data to head; the audit log cannot be changed.

* A database at the initial revision, holding a study, a participant with sessions and tasks, a
  questionnaire with answers, a note and audit events, is upgraded to head: every row is still
  there and the app's services read it (the link opens, the answers are the same).
* ``audit_event`` refuses UPDATE and DELETE in the database itself (a trigger, on SQLite and
  PostgreSQL): whatever route or script asks, the database answers with an error.
"""

from __future__ import annotations

import json

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.exc import DBAPIError
from sqlmodel import Session

from study_app.db import make_engine
from study_app.migrate import upgrade
from study_app.protocol import load_protocol
from study_app.services import questionnaire as service
from study_app.settings import DEFAULT_PROTOCOL_PATH

INITIAL_REVISION = "8d8a08059108"
NOW = "2026-12-01 10:00:00+00:00"
TOKEN = "migration-test-token-0123456789abcdef"


def _fresh_empty(database_url: str) -> str:
    """Empty the migrated test database so it can be built from the initial revision."""
    engine = create_engine(database_url)
    with engine.begin() as connection:
        if engine.dialect.name == "postgresql":
            connection.execute(text("DROP SCHEMA public CASCADE"))
            connection.execute(text("CREATE SCHEMA public"))
        else:
            # SQLite's own tables (sqlite_sequence, kept for AUTOINCREMENT) cannot be dropped;
            # the counters are emptied so the rebuilt tables start afresh.
            tables = connection.execute(
                text(
                    "SELECT name FROM sqlite_master WHERE type='table' AND name NOT LIKE 'sqlite_%'"
                )
            ).scalars()
            for name in list(tables):
                connection.execute(text(f'DROP TABLE "{name}"'))
            if connection.execute(
                text("SELECT count(*) FROM sqlite_master WHERE name = 'sqlite_sequence'")
            ).scalar():
                connection.execute(text("DELETE FROM sqlite_sequence"))
    engine.dispose()
    return database_url


def _insert_initial_data(database_url: str) -> dict[str, int]:
    """Rows written with the initial schema's columns (plain SQL: the models may have moved)."""
    loaded = load_protocol(DEFAULT_PROTOCOL_PATH)
    engine = create_engine(database_url)
    rows = {
        "study": dict(
            id=1,
            name=loaded.protocol.study.name,
            title="t",
            protocol_text=loaded.text,
            protocol_sha256=loaded.sha256,
            protocol_source="senft2020.toml",
            created_at=NOW,
        ),
        "participant": dict(
            id=1,
            study_id=1,
            code="P01",
            age=30,
            gender=None,
            enrolment_index=0,
            order_slot=0,
            order_index=0,
            condition_order=json.dumps(["C1", "C2", "C3", "C4"]),
            status="active",
            exclusion_reason=None,
            created_at=NOW,
            completed_at=None,
            excluded_at=None,
        ),
        "study_session": dict(
            id=1,
            participant_id=1,
            position=1,
            condition_label="C1",
            condition_levels=json.dumps({"rotation": "on", "slide": "on"}),
            status="questionnaire",
            robot_ack_at=NOW,
            started_at=NOW,
            ended_at=None,
            flag_reason=None,
        ),
        "task": dict(
            id=1,
            session_id=1,
            number=1,
            aisle="left",
            status="done",
            started_at=NOW,
            ended_at=NOW,
            condition_shown=True,
            flag_reason=None,
            check=json.dumps({"sensing_ok": True}),
        ),
        "questionnaire_response": dict(
            id=1,
            session_id=1,
            token=TOKEN,
            item_order_seed=7,
            language="en",
            status="open",
            created_at=NOW,
            opened_at=NOW,
            submitted_at=None,
        ),
        "interview_note": dict(
            id=1,
            participant_id=1,
            session_id=1,
            kind="session",
            text="liked the rotation",
            author="alice",
            created_at=NOW,
            updated_at=NOW,
        ),
        "audit_event": dict(
            id=1,
            study_id=1,
            at=NOW,
            actor="alice",
            action="session.start",
            target_type="study_session",
            target_id=1,
            details=json.dumps({"position": 1}),
        ),
    }
    with engine.begin() as connection:
        for table, values in rows.items():
            columns = ", ".join(f'"{c}"' for c in values)
            marks = ", ".join(f":{c}" for c in values)
            connection.execute(text(f'INSERT INTO "{table}" ({columns}) VALUES ({marks})'), values)
            if engine.dialect.name == "postgresql":  # explicit ids do not move the sequences
                connection.execute(
                    text(f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), 1)")
                )
    engine.dispose()
    return {table: 1 for table in rows}


def test_upgrade_from_the_initial_revision_keeps_the_data(database_url: str) -> None:
    url = _fresh_empty(database_url)
    upgrade(url, INITIAL_REVISION)
    counts = _insert_initial_data(url)
    # Answers to the plan's items (seed 7, as stored), written with the initial schema too.
    protocol = load_protocol(DEFAULT_PROTOCOL_PATH).protocol
    item_ids = [item.id for item in service.plan_questionnaire(protocol=protocol, seed=7).items]
    engine = create_engine(url)
    with engine.begin() as connection:
        for k, item_id in enumerate(item_ids):
            connection.execute(
                text(
                    "INSERT INTO item_answer (response_id, instrument_id, subscale_id, item_id, "
                    "value, answered_at, elapsed_ms, changes) "
                    "VALUES (1, 'x', 'y', :item, :value, :at, :ms, 0)"
                ),
                {"item": item_id, "value": k % 7 + 1, "at": NOW, "ms": 1000 * k},
            )
    engine.dispose()

    upgrade(url)  # initial -> head, with the data in it

    engine = make_engine(url)
    with engine.connect() as connection:
        for table, n in counts.items():
            assert connection.execute(text(f'SELECT count(*) FROM "{table}"')).scalar() == n
    with Session(engine) as db:
        response = service.find_by_token(db=db, token=TOKEN)
        answers = {a.item_id: a.value for a in service.answers_of(db=db, response_id=1)}
        assert answers == {item_id: k % 7 + 1 for k, item_id in enumerate(item_ids)}
        service.submit(db=db, response=response)  # the migrated questionnaire still works
        db.commit()
    engine.dispose()


@pytest.mark.parametrize(
    "statement",
    [
        "UPDATE audit_event SET actor = 'mallory'",
        "DELETE FROM audit_event",
    ],
)
def test_the_database_refuses_to_change_the_audit_log(database_url: str, statement: str) -> None:
    engine = make_engine(database_url)
    with engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO audit_event (at, actor, action, target_type, details) "
                "VALUES (:at, 'alice', 'x.y', 'z', '{}')"
            ),
            {"at": NOW},
        )
    with pytest.raises(DBAPIError, match="append-only"), engine.begin() as connection:
        connection.execute(text(statement))
    with engine.connect() as connection:
        assert connection.execute(text("SELECT actor FROM audit_event")).scalars().all() == [
            "alice"
        ]
    engine.dispose()


def test_postgres_refuses_truncate_of_the_audit_log(postgres_url: str) -> None:
    engine = make_engine(postgres_url)
    with pytest.raises(DBAPIError, match="append-only"), engine.begin() as connection:
        connection.execute(text("TRUNCATE audit_event"))
    engine.dispose()
