"""``study-app robot``: the simulated robot controller as a separate process, on a WebSocket."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from typer.core import TyperGroup

from study_app.cli._common import fail
from study_app.cli._ros_args import PARAM_HELP, PARAMS_FILE_HELP, REMAP_HELP, ros_arguments


def robot(
    ctx: typer.Context,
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
    map_ref: str | None = typer.Option(
        None,
        "--map",
        help="The store: a bundled map name, a map TOML, or an aisles file over a ROS "
        "map_server map (docs/maps.md; `study-app map check FILE` first). Default: the "
        "protocol's [robot] map. The app measures the crossings on the protocol's map: for a "
        "study, set the same map there.",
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
    token: str | None = typer.Option(
        None,
        "--token",
        envvar="STUDY_APP_ROBOT_TOKEN",
        help="Shared secret a client must send in hello (the app's STUDY_APP_ROBOT_TOKEN). "
        "Without one only clients on this machine are served.",
        show_default=False,
    ),
    ros2: bool = typer.Option(
        False,
        "--ros2",
        help="Run the controller as the ROS 2 node study_app_controller on a real or simulated "
        "base (/scan, /odom in; /cmd_vel out) instead of the built-in simulator; arguments "
        "after --ros-args go to ROS (e.g. --ros-args -p rotation:=false). docs/ros2.md.",
    ),
    start_place: str | None = typer.Option(
        None,
        "--start-place",
        help="With --ros2: the named place of the map where the robot stands at start-up "
        "(default: the map's first robot place; /initialpose re-localises).",
    ),
    localisation: str = typer.Option(
        "internal",
        "--localisation",
        help="With --ros2: 'internal' (our particle filter on the scans, default) or "
        "'external': take the pose from Nav2's AMCL (/amcl_pose, the node's "
        "external_pose_topic) and only track between its updates.",
    ),
    ground_truth_topic: str = typer.Option(
        "",
        "--ground-truth-topic",
        help="With --ros2 on the simulated base: record its truth (e.g. /study_app/sim/people) "
        "in the telemetry, as the in-process simulator does. Leave empty on a real robot.",
    ),
    ros_param: list[str] | None = typer.Option(
        None, "--param", help=PARAM_HELP + " With --ros2.", metavar="NAME:=VALUE"
    ),
    ros_remap: list[str] | None = typer.Option(
        None, "--remap", help=REMAP_HELP + " With --ros2.", metavar="FROM:=TO"
    ),
    ros_params_file: str | None = typer.Option(
        None, "--params-file", help=PARAMS_FILE_HELP + " With --ros2.", metavar="FILE"
    ),
) -> None:
    """Run the robot controller with its store simulator, speaking the robot protocol.

    The study app connects to it when STUDY_APP_ROBOT_URL=ws://HOST:PORT is set. One client at
    a time; a task keeps running if the client drops, and the client gets the events it missed
    when it comes back. The messages are documented in docs/robot-protocol.md. Prints one line
    'listening on ws://HOST:PORT' on stdout when ready; stops on Ctrl-C or SIGTERM.

    `study-app robot schema` prints the JSON Schema of every message instead.
    """
    if ctx.invoked_subcommand is not None:
        return
    import asyncio
    import logging
    import signal

    from study_app.protocol import ProtocolError, load_protocol
    from study_app.robot.link.command_controller import ControllerConfig
    from study_app.robot.link.server import ControllerServer, ServerConfig
    from study_app.robot.link.transports.in_process import simulated_controller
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
        world = load_world(map_ref or section.map)
    except (ValueError, OSError) as exc:
        fail(f"map {map_ref!r}: {exc}" if map_ref else f"map {section.map!r} of {path}: {exc}")
    params = section.params()
    if token is not None and not token.strip():
        fail("--token must not be empty")
    if token is None and host not in ("127.0.0.1", "localhost", "::1"):
        typer.echo(
            f"study-app robot: no --token: clients from other machines will be refused "
            f"(listening on {host} anyway)",
            err=True,
        )
    if perception is not None:
        if perception not in ("lidar", "model", "ground_truth"):
            fail(f"--perception must be lidar, model or ground_truth, got {perception!r}")
        level = params.perception.model_validate(
            {**params.perception.model_dump(), "level": perception}
        )
        params = params.model_copy(update={"perception": level})

    if ros2:
        if not realtime:
            fail("--fast is for the built-in simulator; a ROS 2 robot runs in real time")
        _run_ros2(
            world=world,
            params=params,
            host=host,
            port=port,
            start_place=start_place,
            ground_truth_topic=ground_truth_topic,
            localisation=localisation,
            token=token or None,
            ros_args=ros_arguments(
                params=ros_param,
                remaps=ros_remap,
                params_file=ros_params_file,
                extra=list(ctx.args),
            ),
        )
        return
    if ctx.args:
        fail(f"unexpected arguments {' '.join(ctx.args)!r} (ROS arguments need --ros2)")

    async def main() -> None:
        controller = simulated_controller(
            world=world, params=params, seed=seed, config=ControllerConfig(realtime=realtime)
        )
        server = ControllerServer(controller, config=ServerConfig(token=token or None))
        try:
            bound = await server.start(host, port)
        except OSError as exc:
            fail(f"cannot listen on {host}:{port}: {exc}", code=1)
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for signum in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(signum, stop.set)
        mode = "real time" if realtime else "fast"
        auth = "token" if token else "loopback only"
        typer.echo(
            f"listening on ws://{host}:{bound} (store {world.name!r}, {mode}, {auth}, "
            f"perception {params.perception.level})"
        )
        try:
            await stop.wait()
        finally:
            await server.close()

    asyncio.run(main())


def _run_ros2(
    *,
    world: Any,
    params: Any,
    host: str,
    port: int,
    start_place: str | None,
    ground_truth_topic: str,
    localisation: str,
    token: str | None,
    ros_args: list[str],
) -> None:
    """``--ros2``: the node study_app_controller plus the WebSocket link on ``port``."""
    import asyncio
    import signal

    from study_app.robot.ros2 import Ros2UnavailableError, require_ros2

    try:
        require_ros2()
    except Ros2UnavailableError as exc:
        fail(str(exc), code=1)
    from study_app.robot.ros2.node import NodeSettings, run_controller_node

    if start_place is None:
        robots = [n for n in world.place_names if world.place(n).kind == "robot"]
        start_place = robots[0] if robots else world.place_names[0]
    if start_place not in world.place_names:
        fail(
            f"--start-place: unknown place {start_place!r}; the map has "
            f"{', '.join(world.place_names)}"
        )
    start_pose = world.place(start_place).pose
    if localisation not in ("internal", "external"):
        fail(f"--localisation must be internal or external, got {localisation!r}")
    settings = NodeSettings(ground_truth_topic=ground_truth_topic, localisation=localisation)

    async def main() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for signum in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(signum, stop.set)

        def ready(bound: int) -> None:
            typer.echo(
                f"listening on ws://{host}:{bound} (ROS 2 node study_app_controller, store "
                f"{world.name!r}, start {start_place})"
            )

        try:
            await run_controller_node(
                world=world,
                params=params,
                start_pose=start_pose,
                settings=settings,
                host=host,
                port=port,
                ros_args=ros_args,
                token=token,
                ready=ready,
                stop=stop,
            )
        except OSError as exc:
            fail(f"cannot listen on {host}:{port}: {exc}", code=1)
        except ValueError as exc:  # a ROS parameter the node cannot use
            fail(str(exc))

    asyncio.run(main())


def schema(
    out: Path | None = typer.Option(
        None,
        "--out",
        help="Write one NAME.schema.json file per message into this directory instead of "
        "printing them all as one JSON object.",
    ),
) -> None:
    """Print the JSON Schema (draft 2020-12) of every message of the robot protocol.

    Names are command.<type>, ack.<type>, ack.error and event.<kind>; the committed copies are
    in docs/robot-protocol/schemas/.
    """
    import json

    from study_app.robot.link.messages import protocol_schemas

    schemas = protocol_schemas()
    if out is None:
        typer.echo(json.dumps(schemas, indent=2, sort_keys=True))
        return
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, body in schemas.items():
            (out / f"{name}.schema.json").write_text(
                json.dumps(body, indent=2, sort_keys=True) + "\n", encoding="utf-8"
            )
    except OSError as exc:
        fail(f"cannot write the schemas to {out}: {exc}", code=1)
    typer.echo(f"wrote {len(schemas)} schemas to {out}")


class _RobotGroup(TyperGroup):
    """``study-app robot`` with its ``schema`` subcommand: everything from ``--ros-args`` on is
    ROS's (``study-app robot --ros2 --ros-args -p rotation:=false``), never a subcommand."""

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:  # typer's click Context
        if "--ros-args" not in args:
            return super().parse_args(ctx, args)
        cut = args.index("--ros-args")
        super().parse_args(ctx, args[:cut])
        ctx.args = [*ctx.args, *args[cut:]]
        return ctx.args


def register(app: typer.Typer) -> None:
    group = typer.Typer(invoke_without_command=True, no_args_is_help=False, cls=_RobotGroup)
    group.callback(context_settings={"allow_extra_args": True, "ignore_unknown_options": True})(
        robot
    )
    group.command("schema")(schema)
    app.add_typer(group, name="robot")
