"""between-participant factors: each participant's group; longer condition labels

Revision ID: c4d8a2f61e07
Revises: 6e1a9c4b2f83
Create Date: 2026-12-24 18:20:00.000000

A protocol's between factors put every participant in one group (``study_app.design``); the
group's levels are stored with the participant, ``{}`` for studies without between factors
(every participant so far). Condition labels are now ``factor=level`` pairs joined by commas
(``speed=normal,rotation=on``), so the session's label may be longer than the 40 characters
of the old ``R+S-`` labels.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "c4d8a2f61e07"
down_revision: str | None = "6e1a9c4b2f83"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("group_levels", sa.JSON(), nullable=False, server_default=sa.text("'{}'"))
        )
    with op.batch_alter_table("study_session", schema=None) as batch_op:
        batch_op.alter_column(
            "condition_label",
            existing_type=sa.String(length=40),
            type_=sa.String(length=300),
            existing_nullable=False,
        )


def downgrade() -> None:
    with op.batch_alter_table("study_session", schema=None) as batch_op:
        batch_op.alter_column(
            "condition_label",
            existing_type=sa.String(length=300),
            type_=sa.String(length=40),
            existing_nullable=False,
        )
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.drop_column("group_levels")
