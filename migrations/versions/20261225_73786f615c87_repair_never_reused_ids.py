"""repair: SQLite tables that lost AUTOINCREMENT get it back (ids never reused)

Revision ID: 73786f615c87
Revises: c4d8a2f61e07
Create Date: 2026-12-25 00:50:00

For a few minutes on 2026-12-24 the between-groups revision (``c4d8a2f61e07``) copied
``participant`` and ``study_session`` into tables without AUTOINCREMENT (fixed since by the
models' ``before_create`` hook); a SQLite database upgraded then would give a deleted
participant's ids to the next one again. This revision finds every table of
``models.NEVER_REUSED_IDS`` whose schema is not AUTOINCREMENT, copies it into one that is,
and starts its counter past the highest id it holds *or the audit log names*. A database that
was never damaged is left exactly as it is (nothing is copied). It cannot undo what happened
while a table was damaged: ids already given twice stay so, and the ids of rows deleted then
that the audit log does not name (a deleted participant's sessions: its event names only the
participant) may be given once more. Nothing happens on PostgreSQL.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "73786f615c87"
down_revision: str | None = "c4d8a2f61e07"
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


def _is_autoincrement(bind: sa.Connection, table: str) -> bool:
    sql = bind.execute(
        sa.text("SELECT sql FROM sqlite_master WHERE type = 'table' AND name = :table"),
        {"table": table},
    ).scalar_one()
    return "AUTOINCREMENT" in str(sql).upper()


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


def upgrade() -> None:
    bind = op.get_bind()
    if bind.dialect.name != "sqlite":
        return
    for table in TABLES:
        if _is_autoincrement(bind, table):
            continue
        with op.batch_alter_table(
            table, recreate="always", table_kwargs={"sqlite_autoincrement": True}
        ):
            pass
        bind.execute(sa.text("DELETE FROM sqlite_sequence WHERE name = :table"), {"table": table})
        bind.execute(
            sa.text("INSERT INTO sqlite_sequence (name, seq) VALUES (:table, :seq)"),
            {"table": table, "seq": _highest_id_ever(bind, table)},
        )


def downgrade() -> None:
    # The schema before this revision is the same when nothing was damaged; a repaired table
    # stays AUTOINCREMENT (taking the protection away again would serve nobody).
    pass
