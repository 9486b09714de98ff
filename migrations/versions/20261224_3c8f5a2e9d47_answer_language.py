"""each answer keeps the language its item was shown in

``item_answer.language``: a participant may switch the questionnaire's language midway, so the
response's (current) language does not say in which one an earlier item was read. Answers
stored before this revision get their response's language, the best that is known of them.

Revision ID: 3c8f5a2e9d47
Revises: 9b4e2d6a1c70
Create Date: 2026-12-24 18:20:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "3c8f5a2e9d47"
down_revision: str | None = "9b4e2d6a1c70"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("item_answer") as batch_op:
        batch_op.add_column(sa.Column("language", sa.String(length=8), nullable=True))
    op.execute(
        "UPDATE item_answer SET language = (SELECT questionnaire_response.language "
        "FROM questionnaire_response WHERE questionnaire_response.id = item_answer.response_id)"
    )


def downgrade() -> None:
    with op.batch_alter_table("item_answer") as batch_op:
        batch_op.drop_column("language")
