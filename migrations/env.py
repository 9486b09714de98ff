"""Alembic environment: migrates the database the settings (or the caller) name."""

from __future__ import annotations

from typing import Any

from alembic import context
from sqlmodel import SQLModel

import study_app.models  # noqa: F401  (registers every table on SQLModel.metadata)
from study_app.db import make_engine
from study_app.settings import get_settings

config = context.config
target_metadata = SQLModel.metadata


def _database_url() -> str:
    return config.get_main_option("sqlalchemy.url") or get_settings().database_url


def run_migrations_offline() -> None:
    url = _database_url()
    context.configure(
        url=url,
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=url.startswith("sqlite"),
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    connection = config.attributes.get("connection")
    if connection is not None:
        _run_with(connection)
        return
    engine = make_engine(_database_url())
    with engine.connect() as new_connection:
        _run_with(new_connection)
    engine.dispose()


def _run_with(connection: Any) -> None:
    sqlite = connection.dialect.name == "sqlite"
    if sqlite:
        # Batch mode copies a table and drops the old one, which SQLite refuses while rows of
        # other tables refer to it and foreign keys are enforced (the app's connections turn
        # them on). Off for the migrations - the pragma only works outside a transaction - and
        # every reference checked once they are done.
        connection.exec_driver_sql("PRAGMA foreign_keys=OFF")
        connection.commit()
    highest: dict[str, int] = _id_counters(connection) if sqlite else {}

    def keep_id_counters(**_kw: Any) -> None:
        # after every revision: a batch copy of a table started its counter again at the
        # highest id it copied, and the ids of the rows deleted last would be given again
        _keep_id_counters(connection, highest)
        highest.update(_id_counters(connection))

    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        # SQLite cannot ALTER most things in place; batch mode copies the table instead.
        render_as_batch=sqlite,
        compare_type=True,
        on_version_apply=keep_id_counters if sqlite else (),
    )
    with context.begin_transaction():
        context.run_migrations()
    if sqlite:
        broken = connection.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
        connection.exec_driver_sql("PRAGMA foreign_keys=ON")
        connection.commit()
        if broken:
            raise RuntimeError(f"the migrations left rows with broken references: {broken[:5]}")


def _id_counters(connection: Any) -> dict[str, int]:
    """SQLite's AUTOINCREMENT counters (``sqlite_sequence``; none before the first such table)."""
    exists = connection.exec_driver_sql(
        "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'sqlite_sequence'"
    ).first()
    if exists is None:
        return {}
    rows = connection.exec_driver_sql("SELECT name, seq FROM sqlite_sequence").fetchall()
    return {str(name): int(seq) for name, seq in rows}


def _keep_id_counters(connection: Any, before: dict[str, int]) -> None:
    """A batch copy of a table starts its counter at the highest id it copied: the ids of the
    rows deleted last (the deleted participant's) would be given again. Put the old counter
    back wherever it was higher."""
    for name, seq in before.items():
        connection.exec_driver_sql(
            "UPDATE sqlite_sequence SET seq = ? WHERE name = ? AND seq < ?", (seq, name, seq)
        )


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
