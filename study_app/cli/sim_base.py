"""``study-app sim-base --ros2``: the store simulator as a ROS 2 robot base."""

from __future__ import annotations

from pathlib import Path

import typer

from study_app.cli._common import fail
from study_app.cli._ros_args import PARAM_HELP, PARAMS_FILE_HELP, REMAP_HELP, ros_arguments


def sim_base(
    ctx: typer.Context,
    ros2: bool = typer.Option(
        False, "--ros2", help="Required: run as the ROS 2 node study_app_sim_base."
    ),
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="Study protocol whose robot section (map, body limits) to use; default: the "
        "paper's protocol (or STUDY_APP_PROTOCOL_PATH).",
    ),
    start_place: str | None = typer.Option(
        None,
        "--start-place",
        help="Named place where the robot starts (default: the map's first robot place).",
    ),
    no_person: bool = typer.Option(
        False, "--no-person", help="An empty store: nobody walks the aisles."
    ),
    person_speed: float = typer.Option(
        1.2, min=0.3, max=2.0, help="Walking speed of the simulated people, m/s."
    ),
    person_side: str = typer.Option(
        "left", help="Side the person walks on as the robot sees them: left, right or same."
    ),
    scenario: str | None = typer.Option(
        None,
        "--scenario",
        help="A scenario file (or a bundled scenario's name, e.g. two_people): its people "
        "walk at each departure instead of the one person; its map must be the protocol's. Set "
        "the controller's rotation/slide to the scenario's (docs/robot-controller.md).",
        metavar="FILE",
    ),
    seed: int = typer.Option(0, min=0, help="Seed of the people and the LiDAR noise."),
    sensor_fault: list[str] | None = typer.Option(
        None,
        "--sensor-fault",
        help="Inject a fault into /scan or /odom in every task (repeatable): dropout[:P], "
        "delay[:S], frozen[:S], slip[:M], occlusion[:S] - the in-process simulator's faults "
        "(docs/perception.md).",
        metavar="KIND[:LEVEL]",
    ),
    ros_param: list[str] | None = typer.Option(
        None, "--param", help=PARAM_HELP, metavar="NAME:=VALUE"
    ),
    ros_remap: list[str] | None = typer.Option(
        None, "--remap", help=REMAP_HELP, metavar="FROM:=TO"
    ),
    ros_params_file: str | None = typer.Option(
        None, "--params-file", help=PARAMS_FILE_HELP, metavar="FILE"
    ),
) -> None:
    """Run the simulated store as a ROS 2 base: /cmd_vel in, /odom, /scan and the simulated
    people's truth (/study_app/sim/people, JSON) out at 10 Hz in wall-clock time.

    A person starts walking an aisle towards the robot each time the robot sets off from the
    top of that aisle (as a task of the study does). Arguments after --ros-args go to ROS.
    Prints 'sim-base ready' on stdout when publishing; stops on Ctrl-C or SIGTERM.
    """
    if not ros2:
        fail("sim-base needs --ros2 (the only way it runs)")
    from pydantic import ValidationError

    from study_app.protocol import ProtocolError, load_protocol
    from study_app.robot.ros2 import Ros2UnavailableError, require_ros2
    from study_app.robot.sim.pedestrian import PedestrianSpec
    from study_app.robot.world import load_world
    from study_app.settings import get_settings

    try:
        require_ros2()
    except Ros2UnavailableError as exc:
        fail(str(exc), code=1)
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
    from study_app.robot.perception.faults import parse_sensor_faults

    try:
        faults = parse_sensor_faults(sensor_fault or [])
    except ValueError as exc:
        fail(f"--sensor-fault: {exc}")
    if faults is not None and (faults.tracking_dropout_s > 0 or faults.localisation_jump_m > 0):
        # these act on the perception's output, which runs in the controller, not the base
        fail(
            "--sensor-fault: tracking-dropout and localisation-jump are faults of the "
            "perception model, not of the sensors; the base injects dropout, delay, frozen, "
            "slip and occlusion"
        )
    pedestrians: tuple[PedestrianSpec, ...] | None = None
    if scenario is not None:
        from study_app.robot.sim.scenario import ScenarioError, load_scenario, scenario_world

        try:
            loaded_scenario = load_scenario(scenario)
            scenario_store = scenario_world(loaded_scenario)
        except ScenarioError as exc:
            fail(f"--scenario: {exc}")
        if scenario_store.name != world.name:
            fail(
                f"--scenario: its store {scenario_store.name!r} is not the protocol's map "
                f"{world.name!r}; the controller would localise on another map"
            )
        pedestrians = tuple(p.pedestrian_spec() for p in loaded_scenario.scenario.people)
        seed = loaded_scenario.scenario.seed
        if start_place is None:
            start_place = f"top_of_{loaded_scenario.scenario.aisle}_aisle"
    if start_place is None:
        robots = [n for n in world.place_names if world.place(n).kind == "robot"]
        start_place = robots[0] if robots else world.place_names[0]
    if start_place not in world.place_names:
        fail(
            f"--start-place: unknown place {start_place!r}; the map has "
            f"{', '.join(world.place_names)}"
        )
    if pedestrians is None:
        try:
            pedestrians = (PedestrianSpec(speed_mps=person_speed, side=person_side),)
        except ValidationError as exc:
            fail(f"--person-side: {exc.errors(include_url=False)[0]['msg']}")
    _run(
        world=world,
        params=params,
        start_place=start_place,
        people=not no_person,
        pedestrians=pedestrians,
        seed=seed,
        faults=faults,
        ros_args=ros_arguments(
            params=ros_param, remaps=ros_remap, params_file=ros_params_file, extra=list(ctx.args)
        ),
    )


def _run(
    *,
    world: object,
    params: object,
    start_place: str,
    people: bool,
    pedestrians: tuple[object, ...],
    seed: int,
    faults: object,
    ros_args: list[str],
) -> None:
    import signal
    import threading

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from study_app.robot.params import RobotParams
    from study_app.robot.perception.faults import SensorFaults
    from study_app.robot.ros2.sim_base import SimulatedBase
    from study_app.robot.ros2.sim_base_node import BaseFrames, SimBaseNode
    from study_app.robot.sim.pedestrian import PedestrianSpec
    from study_app.robot.world import World

    assert isinstance(world, World) and isinstance(params, RobotParams)
    assert faults is None or isinstance(faults, SensorFaults)
    specs = tuple(p for p in pedestrians if isinstance(p, PedestrianSpec))
    rclpy.init(args=["study-app", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    base = SimulatedBase(
        world=world,
        params=params,
        start_pose=world.place(start_place).pose,
        seed=seed,
        people=people,
        pedestrians=specs,
        faults=faults,
    )
    node = SimBaseNode(base=base, frames=BaseFrames())
    executor = SingleThreadedExecutor()
    executor.add_node(node.node)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    typer.echo(
        f"sim-base ready (ROS 2 node study_app_sim_base, store {world.name!r}, start "
        f"{start_place}, {'people' if people else 'no person'})"
    )
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.node.destroy_node()
        rclpy.try_shutdown()


def register(app: typer.Typer) -> None:
    app.command(
        "sim-base", context_settings={"allow_extra_args": True, "ignore_unknown_options": True}
    )(sim_base)
