"""The FastAPI application factory."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from study_app import __version__
from study_app.api import api_router, log_redaction
from study_app.api.auth import install_sessions
from study_app.api.edge import EdgeMiddleware, allowed_hosts
from study_app.api.errors import COMMON_ERROR_RESPONSES, install_error_handlers
from study_app.api.forwarding import ForwardRobotSteps, Ownership
from study_app.api.participant import warm_up as warm_up_participant_pages
from study_app.db import make_engine
from study_app.robot.link.interface import RobotClient
from study_app.services.audit_chain import check_audit_log
from study_app.services.db_lock import hold_for_server
from study_app.services.robot_link import RobotLink, build_robot_client
from study_app.services.sessions import events as session_events
from study_app.settings import Settings, get_settings

WEB_DIR = Path(__file__).resolve().parent / "web"
SHUTDOWN_ROBOT_TIMEOUT_S = 1.5
logger = logging.getLogger(__name__)


def create_app(
    settings: Settings | None = None, *, robot_client: RobotClient | None = None
) -> FastAPI:
    """An app serving ``settings``' database (already migrated: see ``study-app db upgrade``).

    ``robot_client`` replaces the robot the settings name (tests: a simulator in fast mode).
    """
    settings = settings or get_settings()
    engine = make_engine(
        settings.database_url,
        pool_size=settings.db_pool_size,
        sqlite_synchronous=settings.sqlite_synchronous,
    )

    def make_link() -> RobotLink:
        client = robot_client or build_robot_client(settings=settings, engine=engine)
        # The link gets the state machine's callbacks here, so it never imports it.
        return RobotLink(
            client=client,
            engine=engine,
            on_event=session_events.handle_robot_event,
            on_start=session_events.recover_after_restart,
        )

    several_workers = settings.workers > 1

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # Held while serving: `study-app restore` refuses to replace the database under us.
        database_lock = await asyncio.to_thread(hold_for_server, settings.database_url)
        try:
            app.state.audit_log = await asyncio.to_thread(check_audit_log, engine)
            await asyncio.to_thread(warm_up_participant_pages, engine)
            if several_workers:
                # One worker holds the robot link; the others follow it (api/forwarding.py).
                app.state.ownership = Ownership(app, engine=engine, make_link=make_link)
                await app.state.ownership.start()
            else:
                app.state.robot_link = make_link()
                await app.state.robot_link.start()
        except BaseException:
            # A start that fails (audit log unreadable, robot link refused) must not leave the
            # pool's connections open for the garbage collector to find.
            engine.dispose()
            database_lock.release()
            raise
        try:
            yield
        finally:
            # SIGTERM: uvicorn has already cancelled the requests still open after its
            # graceful timeout (long polls, live sockets); the robot link's own tasks stop
            # here, bounded, so a robot that does not answer cannot hold the shutdown.
            closing = (
                app.state.ownership.close() if several_workers else app.state.robot_link.close()
            )
            try:
                await asyncio.wait_for(closing, SHUTDOWN_ROBOT_TIMEOUT_S)
            except TimeoutError:
                logger.warning("the robot link did not close within %s s", SHUTDOWN_ROBOT_TIMEOUT_S)
            engine.dispose()
            database_lock.release()

    app = FastAPI(
        title="study-app",
        version=__version__,
        summary="Run HRI studies of social robot navigation (Senft, Satake & Kanda, HRI '20).",
        lifespan=lifespan,
    )
    app.state.settings = settings
    log_redaction.install()  # uvicorn's access log names every path, tokens included
    app.state.engine = engine
    install_error_handlers(app)
    if several_workers:  # inside the login cookie, so that only logged-in steps are forwarded
        app.add_middleware(ForwardRobotSteps)
    install_sessions(app, settings)
    # Added last, so it is the outermost: nothing behind it sees a refused request.
    app.add_middleware(
        EdgeMiddleware,
        hosts=allowed_hosts(public_base_url=settings.public_base_url, extra=settings.allowed_hosts),
        max_body_bytes=settings.max_body_bytes,
    )
    app.mount("/static", StaticFiles(directory=WEB_DIR / "static"), name="static")
    app.include_router(api_router, responses=COMMON_ERROR_RESPONSES)
    return app
