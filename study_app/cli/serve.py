"""``study-app serve``: the web app, on its embedded defaults, with a start-up summary."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import typer

from study_app.cli._common import fail

GRACEFUL_SHUTDOWN_S = 2


def serve(
    host: str | None = typer.Option(
        None,
        help="Address to listen on (default 127.0.0.1: this computer only). Use 0.0.0.0 so "
        "tablets on the lab network can open the questionnaire.",
    ),
    port: int | None = typer.Option(None, help="Port (default 8000)."),
    protocol: Path | None = typer.Option(
        None, "--protocol", help="Protocol to load if the database has no study yet."
    ),
    reload: bool = typer.Option(False, help="Restart on code changes (development)."),
    workers: int | None = typer.Option(
        None,
        min=1,
        max=32,
        help="Worker processes (default STUDY_APP_WORKERS or 1); see README 'Several workers'.",
    ),
) -> None:
    """Migrate the database, load the study protocol and serve the app.

    Defaults: a SQLite file ./study.db, the simulated robot, the paper's study (the
    senft2020 protocol shipped with the package), at http://127.0.0.1:8000. Settings come from
    STUDY_APP_* environment variables (see README); STUDY_APP_PUBLIC_BASE_URL is the address
    the participants' tablets use for the questionnaire links and QR codes. At start-up it
    prints which database, protocol and robot it uses, the public URL, and whether an account
    exists yet.
    """
    import uvicorn

    from study_app.protocol import ProtocolError
    from study_app.services.bootstrap import prepare_database
    from study_app.services.studies import StudyConflictError
    from study_app.settings import get_settings

    settings = get_settings()
    bind_host = host or settings.host
    bind_port = port or settings.port
    protocol_path = protocol or settings.protocol_path
    try:
        study = prepare_database(
            database_url=settings.database_url,
            protocol_path=protocol_path,
            keep_existing_study=protocol is None and not settings.protocol_path_named,
        )
    except (ProtocolError, StudyConflictError) as exc:
        fail(str(exc))
    n_workers = workers or settings.workers
    if n_workers > 1 and reload:
        fail("--reload runs one process; drop --workers or --reload", code=2)
    # The workers read the same STUDY_APP_* environment; they must know they are several.
    os.environ["STUDY_APP_WORKERS"] = str(n_workers)
    for line in startup_summary(
        database_url=settings.database_url,
        study_name=study.name,
        study_title=study.title,
        protocol_source=study.protocol_source or str(protocol_path),
        protocol_sha256=study.protocol_sha256,
        robot_url=settings.robot_url,
        host=bind_host,
        port=bind_port,
        public_base_url=settings.public_base_url,
        accounts=_count_accounts(settings.database_url),
        blind_forced=settings.blind_mode,
    ):
        typer.echo(line, err=True)
    # The app reads its settings again: tell it where it listens (for the tablet warning).
    os.environ["STUDY_APP_HOST"] = bind_host
    os.environ["STUDY_APP_PORT"] = str(bind_port)
    get_settings.cache_clear()
    uvicorn.run(
        "study_app.app:create_app",
        factory=True,
        host=bind_host,
        port=bind_port,
        reload=reload,
        workers=n_workers if n_workers > 1 else None,
        # SIGTERM: stop accepting, let requests finish for this long, then cancel what is
        # still open (long polls, live-view sockets) so the process ends within 5 s.
        timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
        # uvicorn believes X-Forwarded-For from 127.0.0.1 by default: any local process could
        # then pick a new "client address" for every guess and never meet the login throttle.
        proxy_headers=bool(settings.trusted_proxies),
        forwarded_allow_ips=",".join(settings.trusted_proxies) or None,
    )
    if n_workers > 1:
        # The supervisor has stopped its workers and holds nothing to save; its interpreter
        # teardown alone took 1.7 s here, which would push SIGTERM past 5 s.
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


def _count_accounts(database_url: str) -> tuple[int, int]:
    """How many accounts are active, and how many of them are admins."""
    from sqlmodel import Session, col, func, select

    from study_app.db import make_engine
    from study_app.models import Experimenter

    engine = make_engine(database_url)
    try:
        with Session(engine) as db:
            active = select(func.count()).where(col(Experimenter.active).is_(True))
            admins = active.where(col(Experimenter.is_admin).is_(True))
            return (
                int(db.exec(active.select_from(Experimenter)).one()),
                int(db.exec(admins.select_from(Experimenter)).one()),
            )
    finally:
        engine.dispose()


def startup_summary(
    *,
    database_url: str,
    study_name: str,
    study_title: str,
    protocol_source: str,
    protocol_sha256: str,
    robot_url: str | None,
    host: str,
    port: int,
    public_base_url: str | None,
    accounts: tuple[int, int],
    blind_forced: bool = False,
) -> list[str]:
    """The lines ``serve`` prints before it starts: what it serves, and what is still missing."""
    from sqlalchemy.engine import make_url

    from study_app.services.tablets import is_loopback, link_warning, suggested_base_url

    url = make_url(database_url)
    database = url.render_as_string(hide_password=True)
    if url.get_backend_name() == "sqlite" and url.database:
        database += f" (file {Path(url.database).resolve()})"
    robot = (
        f"remote controller at {robot_url}"
        if robot_url
        else "the simulated robot, inside the app (STUDY_APP_ROBOT_URL for a real one)"
    )
    everywhere = host in ("0.0.0.0", "::")
    listening = f"http://{host}:{port}" + (
        " (every network interface)"
        if everywhere
        else " (this computer only)"
        if is_loopback(host)
        else ""
    )
    dashboard = (
        f"http://127.0.0.1:{port}" if everywhere or is_loopback(host) else f"http://{host}:{port}"
    )
    lines = [
        "study-app serve",
        f"  database   {database}",
        f"  study      {study_name}: {study_title}",
        f"  protocol   {protocol_source} (sha256 {protocol_sha256[:12]}...)",
        f"  robot      {robot}",
        f"  listening  {listening}",
        f"  dashboard  {dashboard}",
    ]
    if public_base_url:
        lines.append(f"  tablets    questionnaire links start with {public_base_url}")
        warning = link_warning(base_url=public_base_url, bound_host=host, port=port)
    else:
        lines.append(
            "  tablets    questionnaire links use the address the dashboard is opened with; "
            f"set STUDY_APP_PUBLIC_BASE_URL={suggested_base_url(port)} for tablets"
        )
        warning = (
            link_warning(base_url=f"http://{host}:{port}", bound_host=host, port=port)
            if is_loopback(host)
            else None
        )
    if warning:
        lines.append(f"  warning    {warning}")
    n_accounts, n_admins = accounts
    if n_accounts and n_admins:
        lines.append(f"  accounts   {n_accounts} active, {n_admins} of them admin")
    elif n_accounts:
        lines.append(
            f"  accounts   {n_accounts} active, none an admin (nobody can manage the accounts): "
            "`study-app user promote NAME --to admin`"
        )
    else:
        lines.append(
            "  accounts   none yet: make yours with `study-app user add NAME` "
            "(the first experimenter is the admin), then log in"
        )
    if blind_forced:
        lines.append(
            "  blind      forced (STUDY_APP_BLIND_MODE): every login is blind and nobody can "
            "switch it off"
        )
    return lines


def register(app: typer.Typer) -> None:
    app.command("serve")(serve)
