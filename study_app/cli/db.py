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


def register(app: typer.Typer) -> None:
    app.add_typer(db_app, name="db")
