"""``study-app db``: migrate the database and load a study protocol."""

from __future__ import annotations

from pathlib import Path

import typer

from study_app.cli._common import fail

db_app = typer.Typer(help="Create and migrate the study database.", no_args_is_help=True)


@db_app.command("upgrade")
def upgrade_command(
    revision: str = typer.Argument("head", help="Alembic revision to migrate to."),
) -> None:
    """Apply the migrations to STUDY_APP_DATABASE_URL (default sqlite:///./study.db)."""
    from study_app.migrate import upgrade
    from study_app.settings import get_settings

    url = get_settings().database_url
    upgrade(url, revision)
    typer.echo(f"database at {url} is at revision {revision}", err=True)


@db_app.command("init")
def init_command(
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="Protocol TOML to load (default: the paper's, senft2020, unless the database "
        "already holds a study: then that study, with the protocol it stored).",
    ),
) -> None:
    """Migrate the database and load the protocol as a study (nothing changes if it is there)."""
    from study_app.protocol import ProtocolError
    from study_app.services.bootstrap import prepare_database
    from study_app.services.studies import StudyConflictError
    from study_app.settings import get_settings

    settings = get_settings()
    try:
        study = prepare_database(
            database_url=settings.database_url,
            protocol_path=protocol or settings.protocol_path,
            keep_existing_study=protocol is None and not settings.protocol_path_named,
        )
    except (ProtocolError, StudyConflictError) as exc:
        fail(str(exc))
    typer.echo(f"study '{study.name}' ready (protocol {study.protocol_sha256[:12]})", err=True)


@db_app.command("grant")
def grant_command(
    role: str = typer.Argument(..., help="The role the app serves with (not the owner)."),
) -> None:
    """PostgreSQL: give the app's role what serving needs, and no power over the audit log.

    Run as the owner role that ran 'db upgrade' (STUDY_APP_DATABASE_URL naming it), again
    after every upgrade. The role may then read and write the study's tables but only read and
    append to audit_event: it cannot change, delete or truncate events, nor drop or disable
    the triggers (docs/security.md).
    """
    from study_app.db import make_engine
    from study_app.services.db_roles import RoleError, grant_app_role
    from study_app.settings import get_settings

    engine = make_engine(get_settings().database_url)
    try:
        with engine.begin() as connection:
            statements = grant_app_role(connection, role)
    except RoleError as error:
        fail(str(error))
    finally:
        engine.dispose()
    typer.echo(
        f"granted {role}: {len(statements)} statements; audit_event: SELECT, INSERT", err=True
    )


def register(app: typer.Typer) -> None:
    app.add_typer(db_app, name="db")
