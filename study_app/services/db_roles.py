"""PostgreSQL: the app's own role, which cannot alter the audit log.

The migrations run as the *owner* role, which owns every table. The app serves with another
role that `grant_app_role` gives what serving needs and no more: reading and writing the
study's tables, only ``SELECT`` and ``INSERT`` on ``audit_event`` and only reading
``alembic_version``. Not owning ``audit_event``, it cannot ``DROP`` or ``DISABLE`` its
append-only triggers, ``UPDATE``, ``DELETE`` or ``TRUNCATE`` it. Run again after every
migration (new tables get the same grants).
"""

from __future__ import annotations

import re

from sqlalchemy import Connection, text

_ROLE_NAME = re.compile(r"^[a-z_][a-z0-9_]{0,62}$")
READ_ONLY_TABLES = ("alembic_version",)
APPEND_ONLY_TABLES = ("audit_event",)


class RoleError(ValueError):
    """A role name that is not a plain PostgreSQL identifier, or a database that is not ours."""


def grant_app_role(connection: Connection, role: str) -> list[str]:
    """Grant ``role`` what the app needs (see the module docstring); the statements run."""
    if connection.dialect.name != "postgresql":
        raise RoleError("database roles exist on PostgreSQL only")
    if not _ROLE_NAME.match(role):
        raise RoleError(f"{role!r} is not a plain role name (lower case letters, digits, _)")
    database = connection.execute(text("SELECT current_database()")).scalar()
    statements = [
        f'GRANT CONNECT ON DATABASE "{database}" TO {role}',
        f"GRANT USAGE ON SCHEMA public TO {role}",
        f"GRANT SELECT, INSERT, UPDATE, DELETE ON ALL TABLES IN SCHEMA public TO {role}",
        f"GRANT USAGE, SELECT ON ALL SEQUENCES IN SCHEMA public TO {role}",
    ]
    for table in READ_ONLY_TABLES:
        statements.append(f"REVOKE INSERT, UPDATE, DELETE, TRUNCATE ON {table} FROM {role}")
    for table in APPEND_ONLY_TABLES:
        statements.append(f"REVOKE UPDATE, DELETE, TRUNCATE ON {table} FROM {role}")
    for statement in statements:
        connection.execute(text(statement))
    return statements
