"""audit log hash chain: seq, prev_hash and hash on every event, the chain's head, no REPLACE

Every existing event is chained in id order (``services/audit_chain.py`` computes the hashes),
then ``audit_chain_head`` holds the last link. On SQLite a ``BEFORE INSERT`` trigger refuses an
insert with the id or place of an existing event: ``INSERT OR REPLACE`` would otherwise delete
and rewrite an event without firing the DELETE trigger.

Revision ID: b7e3c91d04a2
Revises: e57b0c2a9f14
Create Date: 2026-12-24 15:10:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from study_app.services.audit_chain import GENESIS_HASH, link_hash

revision: str = "b7e3c91d04a2"
down_revision: str | None = "e57b0c2a9f14"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

REPLACE_MESSAGE = "audit_event is append-only: an event with this id or seq exists"


def _backfill(bind: sa.Connection) -> tuple[int, str]:
    table = sa.table(
        "audit_event",
        sa.column("id", sa.Integer),
        sa.column("study_id", sa.Integer),
        sa.column("at", sa.DateTime(timezone=True)),
        sa.column("actor", sa.String),
        sa.column("action", sa.String),
        sa.column("target_type", sa.String),
        sa.column("target_id", sa.Integer),
        sa.column("details", sa.JSON),
        sa.column("seq", sa.Integer),
        sa.column("prev_hash", sa.String),
        sa.column("hash", sa.String),
    )
    rows = bind.execute(sa.select(table).order_by(table.c.id)).all()
    prev_hash, seq = GENESIS_HASH, 0
    for row in rows:
        seq += 1
        digest = link_hash(
            seq=seq,
            prev_hash=prev_hash,
            study_id=row.study_id,
            at=row.at,
            actor=row.actor,
            action=row.action,
            target_type=row.target_type,
            target_id=row.target_id,
            details=row.details,
        )
        bind.execute(
            table.update()
            .where(table.c.id == row.id)
            .values(seq=seq, prev_hash=prev_hash, hash=digest)
        )
        prev_hash = digest
    return seq, prev_hash


def upgrade() -> None:
    bind = op.get_bind()
    postgres = bind.dialect.name == "postgresql"
    op.add_column("audit_event", sa.Column("seq", sa.Integer(), nullable=True))
    op.add_column(
        "audit_event", sa.Column("prev_hash", sa.String(64), nullable=False, server_default="")
    )
    op.add_column(
        "audit_event", sa.Column("hash", sa.String(64), nullable=False, server_default="")
    )
    op.create_table(
        "audit_chain_head",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("seq", sa.Integer(), nullable=False),
        sa.Column("last_hash", sa.String(64), nullable=False),
    )
    # The append-only triggers refuse the backfill's UPDATEs: lift them for it, in this
    # transaction only.
    if postgres:
        op.execute("ALTER TABLE audit_event DISABLE TRIGGER audit_event_no_change")
    else:
        op.execute("DROP TRIGGER IF EXISTS audit_event_no_update")
    seq, last_hash = _backfill(bind)
    if postgres:
        op.execute("ALTER TABLE audit_event ENABLE TRIGGER audit_event_no_change")
    else:
        op.execute(
            "CREATE TRIGGER audit_event_no_update BEFORE UPDATE ON audit_event BEGIN SELECT "
            "RAISE(ABORT, 'audit_event is append-only: audit events cannot be changed or "
            "deleted'); END"
        )
        op.execute(
            "CREATE TRIGGER audit_event_no_replace BEFORE INSERT ON audit_event "
            "WHEN EXISTS (SELECT 1 FROM audit_event WHERE id = NEW.id OR seq = NEW.seq) "
            f"BEGIN SELECT RAISE(ABORT, '{REPLACE_MESSAGE}'); END"
        )
    op.create_index("ix_audit_event_seq", "audit_event", ["seq"], unique=True)
    op.execute(
        sa.text(
            "INSERT INTO audit_chain_head (id, seq, last_hash) VALUES (1, :seq, :hash)"
        ).bindparams(seq=seq, hash=last_hash)
    )


def downgrade() -> None:
    bind = op.get_bind()
    if bind.dialect.name != "postgresql":
        op.execute("DROP TRIGGER IF EXISTS audit_event_no_replace")
    op.drop_index("ix_audit_event_seq", table_name="audit_event")
    op.drop_table("audit_chain_head")
    for column in ("hash", "prev_hash", "seq"):  # SQLite >= 3.35 drops columns in place
        op.execute(f"ALTER TABLE audit_event DROP COLUMN {column}")
