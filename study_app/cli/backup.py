"""``study-app backup`` / ``study-app restore``: the whole database, checksummed, while it serves.

A backup is a folder::

    backup-20261215-101500/
        study.sqlite      SQLite's online backup (a consistent copy taken while the app writes)
     or study.pgdump      pg_dump's custom format (one consistent snapshot), for pg_restore
        manifest.json     kind, source database, Alembic revision, protocol SHA-256 of every
                          study, the app version, the SHA-256 of the dump, the audit chain's
                          head, signed (HMAC-SHA256 with a key derived from the study's key)
        SHA256SUMS        the same checksum for ``sha256sum -c``

``backup`` verifies the audit log's hash chain of what it copied and records its head (a
broken chain is still backed up, and said so: exit 1). ``restore`` checks the signature and
every checksum (``SHA256SUMS`` too) first and refuses a damaged, edited or unsigned backup,
or one signed with another key (``--key-file`` names the key of the study it came from); it
refuses a target that already holds a study unless ``--force``, and any target while a server
uses it (the server's lock, ``services/db_lock.py``); and it never leaves a half-restored
database: SQLite is restored into a temporary file that replaces the target in one rename,
PostgreSQL in one transaction (``pg_restore --single-transaction``). Restoring into a different
engine than the backup's is refused (use ``study-app export`` for moving data).
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import typer

from study_app.cli._common import EXIT_FAILURE, fail, print_json

KEY_FILE_OPTION = typer.Option(
    None,
    "--key-file",
    help="The study's secret key file (default: STUDY_APP_SECRET_KEY, or the key file the app "
    "uses for the database). Backups are signed, and checked on restore, with a key derived "
    "from it.",
    metavar="FILE",
)
SQLITE_DUMP = "study.sqlite"
POSTGRES_DUMP = "study.pgdump"


class BackupError(RuntimeError):
    """A backup or restore that could not be done; the message says why."""


# ----------------------------------------------------------------------------- databases


def _sqlite_path(url: str) -> Path:
    from sqlalchemy.engine import make_url

    database = make_url(url).database
    if not database or database == ":memory:":
        raise BackupError(f"{url}: an in-memory SQLite database cannot be backed up")
    return Path(database)


def _libpq(url: str) -> tuple[str, dict[str, str]]:
    """A libpq URI without the password for pg_dump/pg_restore, and the environment with it."""
    from sqlalchemy.engine import make_url

    parsed = make_url(url)
    env = dict(os.environ)
    if parsed.password:
        env["PGPASSWORD"] = str(parsed.password)
    plain = parsed.set(drivername="postgresql", password=None)
    return plain.render_as_string(hide_password=False), env


def _tool(name: str) -> str:
    found = shutil.which(name)
    if found is None:
        raise BackupError(f"{name} is not installed (Debian: apt-get install postgresql-client)")
    return found


def _run(command: list[str], env: dict[str, str]) -> None:
    result = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise BackupError(f"{Path(command[0]).name} failed: {result.stderr.strip()[-2000:]}")


def _describe(url: str) -> dict[str, Any]:
    """Alembic revision and the studies' protocol hashes of the database at ``url``."""
    from sqlalchemy import text
    from sqlalchemy.exc import SQLAlchemyError

    from study_app.db import make_engine

    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            revision = connection.execute(text("SELECT version_num FROM alembic_version")).scalar()
            studies = connection.execute(
                text("SELECT name, protocol_sha256 FROM study ORDER BY id")
            ).all()
    except SQLAlchemyError as error:
        raise BackupError(f"cannot read the database: {type(error).__name__}: {error}") from error
    finally:
        engine.dispose()
    return {
        "alembic_revision": revision,
        "studies": [{"name": name, "protocol_sha256": sha} for name, sha in studies],
    }


def _signing_key(database_url: str, key_file: Path | None, *, create: bool) -> bytes:
    """The manifest key of the study at ``database_url``: from its secret key (the setting, or
    ``key_file``, or the key file the app uses for that database)."""
    from study_app.secret_key import (
        SecretKeyError,
        check_secret_key,
        default_key_file,
        load_or_create_key_file,
    )
    from study_app.services.manifest import signing_key
    from study_app.settings import get_settings

    settings = get_settings()
    try:
        if key_file is None and settings.secret_key:
            return signing_key(check_secret_key(settings.secret_key))
        path = key_file or settings.secret_key_file or default_key_file(database_url)
        if not create and not path.is_file():
            raise BackupError(
                f"no secret key at {path} to check the backup's signature: name the key file "
                "of the study it was taken from with --key-file (or set STUDY_APP_SECRET_KEY)"
            )
        return signing_key(load_or_create_key_file(path))
    except (SecretKeyError, OSError) as error:
        raise BackupError(str(error)) from error


def signed_manifest(
    folder: Path, *, database_url: str, key_file: Path | None = None
) -> dict[str, Any]:
    """The manifest of the backup ``folder`` once its signature and every checksum hold."""
    from study_app.services import manifest

    key = _signing_key(database_url, key_file, create=False)
    try:
        meta = manifest.verify(folder, key=key)
    except manifest.ManifestError as error:
        raise BackupError(str(error)) from error
    if meta.get("kind") != "backup":
        raise BackupError(f"{folder} is a {meta.get('kind')}, not a backup")
    return meta


def _chain_of(url: str) -> dict[str, Any]:
    """The audit chain's report of the database at ``url`` (`audit_chain.verify`)."""
    from sqlalchemy.exc import SQLAlchemyError

    from study_app.db import make_engine
    from study_app.services import audit_chain

    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            report = audit_chain.verify(connection)
    except SQLAlchemyError as error:
        raise BackupError(f"cannot read the audit log: {type(error).__name__}: {error}") from error
    finally:
        engine.dispose()
    return {**audit_chain.anchor(report), "report": report.describe()}


def _public(url: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


# ----------------------------------------------------------------------------- backup


def make_backup(*, database_url: str, out: Path, key_file: Path | None = None) -> dict[str, Any]:
    """Write a signed backup folder ``out`` (must not exist yet); its manifest."""
    from study_app.services import manifest

    key = _signing_key(database_url, key_file, create=True)
    if out.exists():
        raise BackupError(f"{out} already exists; name a new folder")
    if database_url.startswith("sqlite") and not _sqlite_path(database_url).is_file():
        raise BackupError(f"{_sqlite_path(database_url)}: no such database file")
    described = _describe(database_url)
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    try:
        if database_url.startswith("sqlite"):
            engine_kind = "sqlite"
            source = sqlite3.connect(_sqlite_path(database_url))
            target = sqlite3.connect(partial / SQLITE_DUMP)
            try:
                with target:
                    source.backup(target)  # online: pages copied while others keep writing
            finally:
                target.close()
                source.close()
            chain = _chain_of(f"sqlite:///{partial / SQLITE_DUMP}")  # exactly what was copied
        elif database_url.startswith("postgresql"):
            engine_kind = "postgresql"
            chain = _chain_of(database_url)  # just before the snapshot: its head is in the dump
            uri, env = _libpq(database_url)
            _run(
                [
                    _tool("pg_dump"),
                    "--format=custom",
                    f"--file={partial / POSTGRES_DUMP}",
                    "--no-owner",
                    "--no-privileges",
                    f"--dbname={uri}",
                ],
                env,
            )
        else:
            raise BackupError(f"{_public(database_url)}: only SQLite and PostgreSQL are supported")
        written = manifest.write(
            partial,
            kind="backup",
            protocol_sha256=[s["protocol_sha256"] for s in described["studies"]],
            details={
                "engine": engine_kind,
                "source": _public(database_url),
                **described,
                "audit_chain": chain,
            },
            key=key,
        )
        partial.rename(out)  # the folder appears only when complete
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return written


# ----------------------------------------------------------------------------- restore


def _target_has_study(url: str) -> bool:
    from sqlalchemy import inspect

    from study_app.db import make_engine

    engine = make_engine(url)
    try:
        if "study" not in inspect(engine).get_table_names():
            return False
        with engine.connect() as connection:
            from sqlalchemy import text

            return bool(connection.execute(text("SELECT count(*) FROM study")).scalar())
    finally:
        engine.dispose()


def restore_backup(
    *, folder: Path, database_url: str, force: bool = False, key_file: Path | None = None
) -> dict[str, Any]:
    """Restore the signed backup ``folder`` into ``database_url``; the backup's manifest.

    Refused (`BackupError`) while a server uses the database: it holds the database's lock
    (``services.db_lock``), which the restore takes alone for as long as it works.
    """
    from study_app.services.db_lock import DatabaseInUseError, exclusive

    meta = signed_manifest(folder, database_url=database_url, key_file=key_file)
    try:
        with exclusive(database_url):
            return _restore(folder=folder, database_url=database_url, force=force, meta=meta)
    except DatabaseInUseError as exc:
        raise BackupError(str(exc)) from exc


def _restore(
    *, folder: Path, database_url: str, force: bool, meta: dict[str, Any]
) -> dict[str, Any]:
    kind = meta.get("engine")
    wanted = "sqlite" if database_url.startswith("sqlite") else "postgresql"
    if kind != wanted:
        raise BackupError(f"the backup is of a {kind} database; the target is {wanted}")
    if kind == "sqlite":
        target = _sqlite_path(database_url)
        if target.exists() and _target_has_study(database_url) and not force:
            raise BackupError(f"{target} already holds a study; --force replaces it")
        temporary = target.with_name(target.name + ".restoring")
        temporary.unlink(missing_ok=True)
        try:
            source = sqlite3.connect(folder / SQLITE_DUMP)
            copy = sqlite3.connect(temporary)
            try:
                with copy:
                    source.backup(copy)
            finally:
                copy.close()
                source.close()
            _check_restored_chain(f"sqlite:///{temporary}", meta)
            for suffix in ("-wal", "-shm"):  # an old WAL must not be replayed onto the copy
                target.with_name(target.name + suffix).unlink(missing_ok=True)
            os.replace(temporary, target)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
    else:
        if _target_has_study(database_url) and not force:
            raise BackupError(f"{_public(database_url)} already holds a study; --force replaces it")
        uri, env = _libpq(database_url)
        _run(
            [
                _tool("pg_restore"),
                "--clean",
                "--if-exists",
                "--no-owner",
                "--no-privileges",
                "--single-transaction",
                "--exit-on-error",
                f"--dbname={uri}",
                str(folder / POSTGRES_DUMP),
            ],
            env,
        )
    return meta


def _check_restored_chain(url: str, meta: dict[str, Any]) -> None:
    """Refuse a copy whose audit chain is not the one the signed manifest recorded."""
    recorded = meta.get("audit_chain") or {}
    found = _chain_of(url)
    if recorded and (
        found["head_hash"] != recorded.get("head_hash") or found["ok"] != recorded.get("ok")
    ):
        raise BackupError(
            f"the backup's audit log is not the one its manifest recorded: {found['report']}"
        )


# ----------------------------------------------------------------------------- commands


def _database(database_url: str | None) -> str:
    from study_app.settings import get_settings

    return database_url or get_settings().database_url


def backup_command(
    out: Path | None = typer.Option(
        None,
        "--out",
        "-o",
        help="Backup folder to create (default backup-YYYYmmdd-HHMMSS).",
        metavar="DIR",
    ),
    database_url: str | None = typer.Option(
        None, "--database", help="Database URL (default: STUDY_APP_DATABASE_URL)."
    ),
    key_file: Path | None = KEY_FILE_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print the manifest as one JSON object."),
) -> None:
    """Back up the whole database while the app keeps serving; signed, audit log verified.

    SQLite: the online backup API; PostgreSQL: pg_dump (custom format). The folder holds the
    dump, manifest.json (protocol SHA-256, Alembic revision, checksums, the audit chain's head,
    an HMAC signature with the study's key) and SHA256SUMS. Exit 1 when the audit log's chain
    is broken (the backup is written all the same, and its manifest says so).
    """
    folder = out or Path(f"backup-{datetime.now(UTC).strftime('%Y%m%d-%H%M%S')}")
    try:
        meta = make_backup(database_url=_database(database_url), out=folder, key_file=key_file)
    except BackupError as error:
        fail(str(error), code=EXIT_FAILURE)
    chain = meta["audit_chain"]
    if as_json:
        print_json({"out": str(folder), **meta})
    else:
        typer.echo(str(folder))
        typer.echo(
            f"backup of {meta['source']} at revision {meta['alembic_revision']}, "
            f"{len(meta['studies'])} study(ies), signed; checksums in {folder / 'SHA256SUMS'}; "
            f"{chain['report']}",
            err=True,
        )
    if not chain["ok"]:
        fail(f"backup written, but {chain['report']}", code=EXIT_FAILURE)


def restore_command(
    folder: Path = typer.Argument(..., help="A folder written by 'study-app backup'."),
    database_url: str | None = typer.Option(
        None, "--database", help="Database URL to restore into (default: STUDY_APP_DATABASE_URL)."
    ),
    force: bool = typer.Option(False, "--force", help="Replace a database that holds a study."),
    key_file: Path | None = KEY_FILE_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print the backup's manifest as JSON."),
) -> None:
    """Restore a backup after checking its signature and checksums; all or nothing.

    Stop the app first: a restore is refused while a server uses the database (exit 1, naming
    its process). A damaged, edited or unsigned backup, or one signed with another
    study's key, is refused (exit 1), and so is a target
    database that already holds a study, unless --force. Then run 'study-app db upgrade' if
    the backup is of an older version.
    """
    if not folder.is_dir():
        fail(f"{folder} is not a folder")
    target = _database(database_url)
    try:
        meta = restore_backup(folder=folder, database_url=target, force=force, key_file=key_file)
    except BackupError as error:
        fail(str(error), code=EXIT_FAILURE)
    if as_json:
        print_json({"restored_into": _public(target), **meta})
        return
    typer.echo(
        f"restored {folder} (revision {meta['alembic_revision']}, taken {meta['created_at']}) "
        f"into {_public(target)}",
        err=True,
    )


def register(app: typer.Typer) -> None:
    app.command("backup")(backup_command)
    app.command("restore")(restore_command)
