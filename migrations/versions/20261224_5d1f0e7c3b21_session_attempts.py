"""a session can be run again: attempts of one position (an aborted session's rerun)

Revision ID: 5d1f0e7c3b21
Revises: b7e3c91d04a2
Create Date: 2026-12-24 15:30:00.000000

``study_session`` gets ``attempt`` (1 for every existing session) and ``rerun_of_id`` (the
aborted attempt a rerun replaces); (participant_id, position) stops being unique, (participant_id,
position, attempt) is. SQLite's unnamed constraint is dropped through a naming convention while
the table is copied; PostgreSQL's by the name the database gave it.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "5d1f0e7c3b21"
down_revision: str | None = "b7e3c91d04a2"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

NEW = "uq_study_session_participant_position_attempt"
SQLITE_NAMES = {"uq": "uq_%(table_name)s_%(column_0_name)s_%(column_1_name)s"}
SQLITE_OLD = "uq_study_session_participant_id_position"


def _old_name() -> str | None:
    for constraint in sa.inspect(op.get_bind()).get_unique_constraints("study_session"):
        if constraint["column_names"] == ["participant_id", "position"]:
            return constraint["name"]
    return None


def upgrade() -> None:
    sqlite = op.get_bind().dialect.name == "sqlite"
    old = SQLITE_OLD if sqlite else _old_name()
    with op.batch_alter_table(
        "study_session", naming_convention=SQLITE_NAMES if sqlite else None
    ) as batch_op:
        batch_op.add_column(
            sa.Column("attempt", sa.Integer(), nullable=False, server_default=sa.text("1"))
        )
        batch_op.add_column(sa.Column("rerun_of_id", sa.Integer(), nullable=True))
        batch_op.create_foreign_key(
            "fk_study_session_rerun_of_id", "study_session", ["rerun_of_id"], ["id"]
        )
        if old is not None:
            batch_op.drop_constraint(old, type_="unique")
        batch_op.create_unique_constraint(NEW, ["participant_id", "position", "attempt"])


def downgrade() -> None:
    with op.batch_alter_table("study_session") as batch_op:
        batch_op.drop_constraint(NEW, type_="unique")
        batch_op.drop_constraint("fk_study_session_rerun_of_id", type_="foreignkey")
        batch_op.drop_column("rerun_of_id")
        batch_op.drop_column("attempt")
        batch_op.create_unique_constraint(
            "uq_study_session_participant_id_position", ["participant_id", "position"]
        )
