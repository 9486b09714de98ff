"""``study-app serve``: the web app, on its embedded defaults."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import typer

from study_app.cli._common import fail

GRACEFUL_SHUTDOWN_S = 2


def serve(
    host: str | None = typer.Option(None, help="Address to bind (default 127.0.0.1)."),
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

    Defaults: a SQLite file ./study.db, the simulated robot, the paper's study
    (protocols/senft2020.toml), at http://127.0.0.1:8000. Settings come from STUDY_APP_*
    environment variables (see README).
    """
    import uvicorn

    from study_app.protocol import ProtocolError
    from study_app.services.bootstrap import prepare_database
    from study_app.services.studies import StudyConflictError
    from study_app.settings import get_settings

    settings = get_settings()
    try:
        prepare_database(
            database_url=settings.database_url, protocol_path=protocol or settings.protocol_path
        )
    except (ProtocolError, StudyConflictError) as exc:
        fail(str(exc))
    n_workers = workers or settings.workers
    if n_workers > 1 and reload:
        fail("--reload runs one process; drop --workers or --reload", code=2)
    # The workers read the same STUDY_APP_* environment; they must know they are several.
    os.environ["STUDY_APP_WORKERS"] = str(n_workers)
    uvicorn.run(
        "study_app.app:create_app",
        factory=True,
        host=host or settings.host,
        port=port or settings.port,
        reload=reload,
        workers=n_workers if n_workers > 1 else None,
        # SIGTERM: stop accepting, let requests finish for this long, then cancel what is
        # still open (long polls, live-view sockets) so the process ends within 5 s.
        timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
    )
    if n_workers > 1:
        # The supervisor has stopped its workers and holds nothing to save; its interpreter
        # teardown alone took 1.7 s here, which would push SIGTERM past 5 s.
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


def register(app: typer.Typer) -> None:
    app.command("serve")(serve)
