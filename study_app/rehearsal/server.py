"""A study-app server on 127.0.0.1 in a background thread, its simulated robot in fast mode."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import uvicorn

from study_app.app import create_app
from study_app.robot.link.interface import RobotClient
from study_app.settings import Settings


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@contextmanager
def serve_in_background(
    settings: Settings,
    *,
    realtime_robot: bool = False,
    robot_client: RobotClient | None = None,
    start_timeout_s: float = 30.0,
    perception_level: str | None = None,
) -> Iterator[str]:
    """Serve the app on a free loopback port; yields its base URL, stops it on exit.

    The robot is ``robot_client`` or else the in-process simulator; ``realtime_robot=False``
    runs its 10 Hz loop as fast as the CPU allows, so a session takes seconds, not minutes.
    ``perception_level`` overrides the protocol's sensing level of the simulated robot.
    """
    from study_app.db import make_engine
    from study_app.services.robot_link import build_robot_client

    robot = robot_client
    if robot is None:
        engine = make_engine(settings.database_url)
        try:
            robot = build_robot_client(
                settings=settings,
                engine=engine,
                realtime=realtime_robot,
                perception_level=perception_level,
            )
        finally:
            engine.dispose()
    port = free_port()
    config = uvicorn.Config(
        create_app(settings, robot_client=robot),
        host="127.0.0.1",
        port=port,
        log_level="warning",
        lifespan="on",
        ws="websockets-sansio",  # the live view's WebSocket, without the legacy implementation
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="study-app-rehearsal", daemon=True)
    thread.start()
    deadline = time.monotonic() + start_timeout_s
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("the rehearsal server did not start")
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=15)
