"""SQLite never gives an id to a second row (AUTOINCREMENT); PostgreSQL already does not

SQLite picks max(id) + 1 for a new row unless the table is AUTOINCREMENT, so deleting the
participant enrolled last gave its id, and its sessions' and answers' ids, to the next one: the
audit log's events about the deleted participant, a bookmark or an export named the new one.
Each table of ``models.NEVER_REUSED_IDS`` is copied into an AUTOINCREMENT table, and its counter
starts past the highest id it holds *or the audit log names* (a row deleted before this
revision keeps its id too). Nothing happens on PostgreSQL: its sequences never go back.

Revision ID: 6e1a9c4b2f83
Revises: 3c8f5a2e9d47
Create Date: 2026-12-24 18:30:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "6e1a9c4b2f83"
down_revision: str | None = "3c8f5a2e9d47"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# models.NEVER_REUSED_IDS as of this revision (a migration does not follow later code).
TABLES = (
    "study",
    "participant",
    "study_session",
    "task",
    "robot_command",
    "telemetry_sample",
    "crossing_metrics",
    "questionnaire_response",
    "item_answer",
    "interview_note",
    "experimenter",
    "observed_crossing",
    "flag_review",
)


def _highest_id_ever(bind: sa.Connection, table: str) -> int:
    """The highest id the table holds or the audit log names for it."""
    held = bind.execute(sa.text(f"SELECT coalesce(max(id), 0) FROM {table}")).scalar_one()
    named = bind.execute(
        sa.text(
            "SELECT coalesce(max(target_id), 0) FROM audit_event WHERE target_type = :table"
        ),
        {"table": table},
    ).scalar_one()
    return max(int(held), int(named))


def _recreate(table: str, *, autoincrement: bool) -> None:
    with op.batch_alter_table(
        table, recreate="always", table_kwargs={"sqlite_autoincrement": autoincrement}
    ):
        pass


def upgrade() -> None:
    bind = op.get_bind()
    if bind.dialect.name != "sqlite":
        return
    for table in TABLES:
        _recreate(table, autoincrement=True)
        highest = _highest_id_ever(bind, table)
        # The copy's inserts set the counter to the highest id held; raise it to the highest
        # one the audit log names.
        bind.execute(sa.text("DELETE FROM sqlite_sequence WHERE name = :table"), {"table": table})
        bind.execute(
            sa.text("INSERT INTO sqlite_sequence (name, seq) VALUES (:table, :seq)"),
            {"table": table, "seq": highest},
        )


def downgrade() -> None:
    if op.get_bind().dialect.name != "sqlite":
        return
    for table in TABLES:
        _recreate(table, autoincrement=False)
