"""experimenter accounts that manage the accounts (admins)

Revision ID: e57b0c2a9f14
Revises: e919bcaf9418
Create Date: 2026-12-15 11:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "e57b0c2a9f14"
down_revision: str | None = "e919bcaf9418"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("experimenter", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("is_admin", sa.Boolean(), nullable=False, server_default=sa.false())
        )


def downgrade() -> None:
    with op.batch_alter_table("experimenter", schema=None) as batch_op:
        batch_op.drop_column("is_admin")
