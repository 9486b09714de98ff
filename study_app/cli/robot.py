"""``study-app robot``: the simulated robot controller as a separate process, on a WebSocket."""

from __future__ import annotations

from pathlib import Path

import typer

from study_app.cli._common import fail


def robot(
    port: int = typer.Option(
        8765, min=0, max=65535, help="TCP port to listen on (0 = any free port, printed)."
    ),
    host: str = typer.Option("127.0.0.1", help="Address to bind; 0.0.0.0 for other machines."),
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="Study protocol whose robot section (map, planner, navigator, body) to use; "
        "default: the paper's protocol (protocols/senft2020.toml or STUDY_APP_PROTOCOL_PATH).",
    ),
    realtime: bool = typer.Option(
        True,
        "--realtime/--fast",
        help="Run the 10 Hz loop in wall-clock time (default, for the live view) or as fast "
        "as possible (rehearsals, tests).",
    ),
    seed: int = typer.Option(0, min=0, help="Seed of the simulation (sensor noise, people)."),
    perception: str | None = typer.Option(
        None,
        "--perception",
        help="Sensing of the simulated robot: 'lidar' (simulated LiDAR and odometry through "
        "the particle filter and the scan tracker), 'model' (truth plus noise, fast) or "
        "'ground_truth'. Default: the protocol's perception.level (lidar).",
    ),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log every command on stderr."),
) -> None:
    """Run the robot controller with its store simulator, speaking the robot protocol.

    The study app connects to it when STUDY_APP_ROBOT_URL=ws://HOST:PORT is set. One client at
    a time; a task keeps running if the client drops, and the client gets the events it missed
    when it comes back. The messages are documented in docs/robot-protocol.md. Prints one line
    'listening on ws://HOST:PORT' on stdout when ready; stops on Ctrl-C or SIGTERM.
    """
    import asyncio
    import logging
    import signal

    from study_app.protocol import ProtocolError, load_protocol
    from study_app.robot.link.server import ControllerServer
    from study_app.robot.sim.controller import ControllerConfig, SimulatedController
    from study_app.robot.world import load_world
    from study_app.settings import get_settings

    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING,
        format="study-app robot: %(message)s",
    )
    path = protocol or get_settings().protocol_path
    try:
        loaded = load_protocol(path)
    except ProtocolError as exc:
        fail(str(exc))
    section = loaded.protocol.robot
    try:
        world = load_world(section.map)
    except (ValueError, OSError) as exc:
        fail(f"map {section.map!r} of {path}: {exc}")
    params = section.params()
    if perception is not None:
        if perception not in ("lidar", "model", "ground_truth"):
            fail(f"--perception must be lidar, model or ground_truth, got {perception!r}")
        level = params.perception.model_validate(
            {**params.perception.model_dump(), "level": perception}
        )
        params = params.model_copy(update={"perception": level})

    async def main() -> None:
        controller = SimulatedController(
            world=world, params=params, seed=seed, config=ControllerConfig(realtime=realtime)
        )
        server = ControllerServer(controller)
        try:
            bound = await server.start(host, port)
        except OSError as exc:
            fail(f"cannot listen on {host}:{port}: {exc}", code=1)
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for signum in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(signum, stop.set)
        mode = "real time" if realtime else "fast"
        typer.echo(
            f"listening on ws://{host}:{bound} (store {world.name!r}, {mode}, "
            f"perception {params.perception.level})"
        )
        try:
            await stop.wait()
        finally:
            await server.close()

    asyncio.run(main())


def register(app: typer.Typer) -> None:
    app.command("robot")(robot)
