"""``study-app audit verify``: walk the audit log's hash chain and name its first broken link."""

from __future__ import annotations

from pathlib import Path

import typer

from study_app.cli._common import EXIT_FAILURE, fail, print_json

audit_app = typer.Typer(help="Check the audit log.", no_args_is_help=True)


@audit_app.command("verify")
def verify_command(
    database_url: str | None = typer.Option(
        None, "--database", help="Database URL (default: STUDY_APP_DATABASE_URL)."
    ),
    backup: Path | None = typer.Option(
        None,
        "--backup",
        help="Also check that the chain still holds the head recorded by this signed backup "
        "(catches a chain rewritten after the backup was taken).",
        metavar="DIR",
    ),
    key_file: Path | None = typer.Option(
        None,
        "--key-file",
        help="The study's secret key file, to check the backup's signature (default: as "
        "'study-app restore').",
        metavar="FILE",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the report as one JSON object."),
) -> None:
    """Recompute every audit event's hash and check the chain from the first event to its head.

    Exit 0 when the log is intact, 1 when a link is broken (the report names the first one:
    an event changed, deleted or added by SQL, a deleted last event, a dropped trigger).
    """
    from sqlalchemy.exc import SQLAlchemyError

    from study_app.db import make_engine
    from study_app.services.audit_chain import verify, verify_against_anchor
    from study_app.settings import get_settings

    url = database_url or get_settings().database_url
    anchor = None
    if backup is not None:
        from study_app.cli.backup import BackupError, signed_manifest

        try:
            anchor = signed_manifest(backup, database_url=url, key_file=key_file).get("audit_chain")
        except BackupError as error:
            fail(str(error), code=EXIT_FAILURE)
        if not anchor:
            fail(f"{backup} records no audit chain head (taken before the chain existed)")
    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            report = verify(connection)
            anchor_problem = verify_against_anchor(connection, anchor) if anchor else None
    except SQLAlchemyError as error:
        fail(f"cannot read the audit log: {type(error).__name__}: {error}", code=EXIT_FAILURE)
    finally:
        engine.dispose()
    if as_json:
        checked = anchor_problem or ("ok" if anchor else None)
        print_json({**report.as_dict(), "backup_anchor": checked})
    else:
        typer.echo(report.describe())
        if anchor:
            typer.echo(anchor_problem or f"the chain still holds the head of {backup}")
    if not report.ok or anchor_problem:
        raise typer.Exit(EXIT_FAILURE)


def register(app: typer.Typer) -> None:
    app.add_typer(audit_app, name="audit")
