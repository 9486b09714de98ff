"""counterbalancing orders in permuted blocks: a secret allocation seed per study

Revision ID: 9b4e2d6a1c70
Revises: 5d1f0e7c3b21
Create Date: 2026-12-24 15:45:00.000000

A study made from now on gets a random ``allocation_seed`` (``services/studies.py``): each block
of orders is handed out in a permutation drawn from it, so the enrolment order no longer tells
a blinded experimenter who got which order. Existing studies keep NULL - orders in turn, as
their participants already have them (a block half handed out in turn and half permuted could
use an order twice).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "9b4e2d6a1c70"
down_revision: str | None = "5d1f0e7c3b21"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(sa.Column("allocation_seed", sa.BigInteger(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("allocation_seed")
