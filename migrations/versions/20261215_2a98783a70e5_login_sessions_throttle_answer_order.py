"""login sessions, login throttle, server-side answer order

Server-side login sessions (logout, password change and deactivation revoke them at once), the
login throttle's counters (one row per client IP and per IP + account, updated in single
statements so parallel attempts all count), and the per-response answer sequence that decides
which of two answers to an item is kept.

Revision ID: 2a98783a70e5
Revises: 8d8a08059108
Create Date: 2026-12-15 09:45:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
import sqlmodel
from alembic import op

revision: str = "2a98783a70e5"
down_revision: str | None = "8d8a08059108"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "login_session",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("token_sha256", sqlmodel.sql.sqltypes.AutoString(length=64), nullable=False),
        sa.Column("experimenter_id", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("expires_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("revoked_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("client_ip", sqlmodel.sql.sqltypes.AutoString(length=64), nullable=True),
        sa.ForeignKeyConstraint(["experimenter_id"], ["experimenter.id"]),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("login_session", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_login_session_token_sha256"), ["token_sha256"], unique=True
        )
        batch_op.create_index(
            batch_op.f("ix_login_session_experimenter_id"), ["experimenter_id"], unique=False
        )
    op.create_table(
        "login_throttle",
        sa.Column("key", sqlmodel.sql.sqltypes.AutoString(length=200), nullable=False),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("delay_s", sa.Float(), nullable=False),
        sa.Column("next_allowed_at_s", sa.Float(), nullable=False),
        sa.Column("last_attempt_at_s", sa.Float(), nullable=False),
        sa.PrimaryKeyConstraint("key"),
    )
    with op.batch_alter_table("questionnaire_response", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("answer_seq", sa.Integer(), nullable=False, server_default="0")
        )
    with op.batch_alter_table("item_answer", schema=None) as batch_op:
        batch_op.add_column(sa.Column("seq", sa.Integer(), nullable=False, server_default="0"))
        batch_op.add_column(
            sa.Column("client_id", sqlmodel.sql.sqltypes.AutoString(length=40), nullable=True)
        )
        batch_op.add_column(sa.Column("client_seq", sa.Integer(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("item_answer", schema=None) as batch_op:
        batch_op.drop_column("client_seq")
        batch_op.drop_column("client_id")
        batch_op.drop_column("seq")
    with op.batch_alter_table("questionnaire_response", schema=None) as batch_op:
        batch_op.drop_column("answer_seq")
    op.drop_table("login_throttle")
    with op.batch_alter_table("login_session", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_login_session_experimenter_id"))
        batch_op.drop_index(batch_op.f("ix_login_session_token_sha256"))
    op.drop_table("login_session")
