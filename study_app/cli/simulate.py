"""``study-app simulate``: one headless, deterministic crossing in the store."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

import typer

from study_app.cli._common import EXIT_BAD_INPUT, fail, print_json


class OnOff(StrEnum):
    on = "on"
    off = "off"


class Side(StrEnum):
    left = "left"
    right = "right"
    same = "same"


class PerceptionMode(StrEnum):
    lidar = "lidar"
    model = "model"
    ground_truth = "ground_truth"


class InitialPose(StrEnum):
    known = "known"
    unknown = "unknown"


class SensorsProfile(StrEnum):
    nominal = "nominal"
    pessimistic = "pessimistic"


# with --scenario: the flags that override the file's value (flag -> scenario key), and the
# ones that cannot apply (the file gives its people, map and faults)
_SCENARIO_OVERRIDES = {
    "rotation": "rotation",
    "slide": "slide",
    "seed": "seed",
    "aisle": "aisle",
    "perception": "perception",
}
_SCENARIO_REFUSED = (
    "condition_label",
    "human_speed",
    "human_side",
    "map_ref",
    "protocol",
    "initial_pose",
    "sensor_fault",
    "tracking_dropout_s",
    "localisation_jump_m",
)


def simulate(
    ctx: typer.Context,
    rotation: OnOff = typer.Option(
        OnOff.on, "--rotation", help="Rotation factor: 'on' = 60 degree open rotation just in time."
    ),
    slide: OnOff = typer.Option(
        OnOff.on,
        "--slide",
        help="Slide factor: 'on' = keep moving along the wall; 'off' = stop after the step "
        "and wait until the person is behind the robot.",
    ),
    human_speed: float = typer.Option(
        1.2, "--human-speed", help="Desired walking speed of the simulated person, m/s (0.3-2.0)."
    ),
    human_side: Side = typer.Option(
        Side.left,
        "--human-side",
        help="The person's side as the robot sees them coming; 'same' = they move over to the "
        "side the robot stepped to, wait, then pass on the other side.",
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed: same seed, same run."),
    aisle: str = typer.Option("left", "--aisle", help="Aisle of the map to cross in."),
    map_ref: str | None = typer.Option(
        None,
        "--map",
        help="Bundled map name or path to a map TOML (default: the protocol's map, or "
        "senft2020_store).",
    ),
    protocol: Path | None = typer.Option(
        None, "--protocol", help="Study protocol whose robot section (map, parameters) to use."
    ),
    condition_label: str | None = typer.Option(
        None,
        "--condition",
        help="A condition of the protocol's design, as its label (speed=fast,rotation=on; "
        "with between factors their levels too, any order): the robot runs with the "
        "overrides its levels set. Replaces --rotation/--slide; the protocol is --protocol "
        "or STUDY_APP_PROTOCOL_PATH (default: the paper's).",
        metavar="LABEL",
    ),
    perception: PerceptionMode | None = typer.Option(
        None,
        "--perception",
        help="'lidar' = simulated LiDAR and odometry through the real pipeline (particle-filter "
        "localisation, people tracking from the scan); 'model' = truth plus noise (fast); "
        "'ground_truth' = perfect. Default: the protocol's perception.level (lidar).",
    ),
    initial_pose: InitialPose = typer.Option(
        InitialPose.known,
        "--initial-pose",
        help="'unknown' = the robot starts lost (lidar: particles over the whole store) and "
        "must localise itself; adds localisation_converged_s.",
    ),
    sensor_fault: list[str] = typer.Option(
        [],
        "--sensor-fault",
        help="Inject a fault, KIND[:LEVEL], repeatable. Kinds (default level): dropout (0.3 "
        "of the beams), delay (0.3 s), frozen (2 s), slip (0.3 m), occlusion (1 s), "
        "tracking-dropout (2 s), localisation-jump (0.3 m). The first five need lidar.",
    ),
    tracking_dropout_s: float = typer.Option(
        0.0, "--tracking-dropout-s", min=0.0, help="Inject a people-tracking dropout this long."
    ),
    localisation_jump_m: float = typer.Option(
        0.0, "--localisation-jump-m", min=0.0, help="Inject a sideways localisation jump."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print the metrics as one JSON object."),
    plot: Path | None = typer.Option(
        None,
        "--plot",
        help="Write a PNG: trajectories with phases, heading/speed/distance; with lidar "
        "perception also FILE-perception.png, the estimated and true paths side by side.",
    ),
    animate: Path | None = typer.Option(
        None,
        "--animate",
        help="Write the crossing as an animation (.gif or .html); with lidar perception it "
        "shows the scan points (red) and the particles (green).",
    ),
    scenario: str | None = typer.Option(
        None,
        "--scenario",
        help="Run a scenario file (TOML: any number of people, see docs/robot-controller.md) "
        "or a bundled example by name (e.g. standing_shopper); the file sets the aisle, "
        "condition, seed and people; --rotation/--slide/--seed/--aisle/--perception/--sensors "
        "given as well override the file's values, the flags that cannot apply to a file's "
        "people (--human-*, --map, --protocol, faults, --initial-pose) are refused.",
    ),
    sensors: SensorsProfile | None = typer.Option(
        None,
        "--sensors",
        help="How honest the range finders, base and localisation are: 'pessimistic' = 1 cm "
        "range noise, 0.1 s old readings, 0.15 s base latency, 3 cm localisation error "
        "(docs/robot-controller.md). Default: nominal (a scenario: its [sensors] table).",
    ),
) -> None:
    """Simulate one crossing of the step-slide-rotate robot and a person in an aisle.

    The robot waits at the top of the aisle and drives to its bottom; the person walks the
    aisle towards it. Prints the crossing metrics (times in s from the start, SI units); the
    same metrics the study app stores for every task. With --scenario, any number of people
    as a scenario file gives them; the metrics add collision, blocked and one entry per
    person under "people".
    """
    from pydantic import ValidationError

    from study_app.robot.params import PerceptionParams, RobotParams
    from study_app.robot.perception import SensorFaults
    from study_app.robot.perception.faults import parse_sensor_faults
    from study_app.robot.sim import run as sim_run
    from study_app.robot.sim.pedestrian import PedestrianSpec
    from study_app.robot.sim.sensor_profile import SensorProfile
    from study_app.robot.types import Condition
    from study_app.robot.world import load_world

    given = {
        name
        for name in ctx.params
        if getattr(ctx.get_parameter_source(name), "name", None) == "COMMANDLINE"
    }
    if condition_label is not None and {"rotation", "slide"} & given:
        fail("--condition gives the robot's overrides: --rotation/--slide cannot apply")
    if plot is not None and plot.suffix.lower() != ".png":
        fail(f"--plot must name a .png file, got {plot.name!r}")
    if animate is not None and animate.suffix.lower() not in (".gif", ".html"):
        fail(f"--animate must name a .gif or .html file, got {animate.name!r}")
    if scenario is not None:
        refused = [name for name in _SCENARIO_REFUSED if name in given]
        if refused:
            flags = ", ".join(_flag(ctx, name) for name in refused)
            fail(f"--scenario gives its own people, map and faults: {flags} cannot apply")
        overrides: dict[str, object] = {
            key: _plain(ctx.params[name])
            for name, key in _SCENARIO_OVERRIDES.items()
            if name in given
        }
        _run_scenario(
            scenario,
            json_out=json_out,
            plot=plot,
            animate=animate,
            overrides=overrides,
            sensors=None if sensors is None else sensors.value,
        )
        return
    params = RobotParams()
    world_ref: str | Path = "senft2020_store"
    design_condition = None
    if condition_label is not None and protocol is None:
        from study_app.settings import get_settings

        protocol = get_settings().protocol_path
    if protocol is not None:
        from study_app.design import Design, ProtocolError, load_protocol

        try:
            loaded = load_protocol(protocol).protocol
        except ProtocolError as exc:
            fail(str(exc))
        section = loaded.robot
        if condition_label is not None:
            design = Design.from_protocol(loaded)
            try:
                levels = design.levels_of_label(condition_label)
            except ValueError as exc:
                fail(f"--condition: {exc}")
            design_condition = Condition(
                label=design.full_label(levels),
                overrides=tuple(design.overrides_for(levels).items()),
            )
        params = RobotParams(
            body=section.body,
            planner=section.planner,
            navigator=section.navigator,
            perception=getattr(section, "perception", PerceptionParams()),
        )
        world_ref = section.map
    if map_ref is not None:
        world_ref = map_ref
    try:
        world = load_world(world_ref)
        world.aisle(aisle)
    except ValueError as exc:
        fail(str(exc))
    try:
        pedestrian = PedestrianSpec(speed_mps=human_speed, side=human_side.value)
    except ValidationError as exc:
        problems = "; ".join(
            f"--human-{'speed' if e['loc'][0] == 'speed_mps' else 'side'}: {e['msg']}"
            for e in exc.errors(include_url=False)
        )
        fail(problems)
    try:
        faults = parse_sensor_faults(sensor_fault)
    except ValueError as exc:
        fail(f"--sensor-fault: {exc}")
    if tracking_dropout_s > 0 or localisation_jump_m > 0:
        faults = (faults or SensorFaults()).model_copy(
            update={
                "tracking_dropout_s": tracking_dropout_s,
                "localisation_jump_m": localisation_jump_m,
            }
        )
    level = perception.value if perception is not None else params.perception.level
    if faults is not None and faults.lidar_faults and level != "lidar":
        fail("--sensor-fault dropout/delay/frozen/slip/occlusion need --perception lidar")
    if initial_pose is InitialPose.unknown and level != "lidar":
        fail("--initial-pose unknown needs --perception lidar")
    condition = design_condition or Condition.from_switches(
        rotation=rotation is OnOff.on, slide=slide is OnOff.on
    )
    result = sim_run.simulate(
        sim_run.SimRun(
            world=world,
            params=params,
            condition=condition,
            walker=pedestrian,
            seed=seed,
            faults=faults,
            aisle=aisle,
            perception=level,
            initial_pose=initial_pose.value,
            record_perception=animate is not None and level == "lidar",
            sensors=None if sensors is None else SensorProfile(profile=sensors.value),
        )
    )
    metrics = result.metrics
    written = []
    try:
        if plot is not None:
            from study_app.robot.plotting import plot_crossing

            plot_crossing(
                result.samples,
                metrics,
                world=world,
                aisle=aisle,
                path=plot,
                robot_radius_m=params.body.footprint_radius_m,
                title=(
                    f"{condition.label}; person {human_speed:.2f} m/s, side {human_side.value}, "
                    f"seed {seed}"
                ),
            )
            written.append(str(plot))
            if level == "lidar":
                from study_app.robot.plotting import plot_perception

                beliefs = plot.with_name(f"{plot.stem}-perception.png")
                plot_perception(
                    result.samples,
                    world=world,
                    path=beliefs,
                    title=f"perception (lidar): {condition.label}, seed {seed}",
                )
                written.append(str(beliefs))
        if animate is not None:
            from study_app.robot.plotting import animate_crossing

            animate_crossing(
                result.samples,
                world=world,
                aisle=aisle,
                path=animate,
                robot_radius_m=params.body.footprint_radius_m,
                perception_frames=result.perception_frames,
            )
            written.append(str(animate))
    except OSError as exc:
        fail(f"cannot write output: {exc}", code=1)
    report = result.report()
    if json_out:
        print_json(report)
        return
    for key, value in report.items():
        shown = (
            value
            if not isinstance(value, dict)
            else ", ".join(f"{k}={v}" for k, v in value.items())
        )
        typer.echo(f"{key:34s} {shown}")
    for path in written:
        typer.echo(f"wrote {path}")


def _plain(value: object) -> object:
    return value.value if isinstance(value, StrEnum) else value


def _flag(ctx: typer.Context, name: str) -> str:
    option = next(p for p in ctx.command.params if p.name == name)
    return max(option.opts, key=len)


def _run_scenario(
    ref: str,
    *,
    json_out: bool,
    plot: Path | None,
    animate: Path | None,
    overrides: dict[str, object],
    sensors: str | None,
) -> None:
    from dataclasses import replace

    from study_app.robot.sim import run as sim_run
    from study_app.robot.sim.scenario import ScenarioError, load_scenario, validate_scenario

    try:
        loaded = load_scenario(ref)
        if overrides or sensors is not None:
            # the command line over the file, validated as the file is
            data = loaded.scenario.model_dump(by_alias=True, exclude_unset=True)
            data.update(overrides)
            if sensors is not None:
                data["sensors"] = {**data.get("sensors", {}), "profile": sensors}
            loaded = replace(loaded, scenario=validate_scenario(data, source=loaded.source))
        result = sim_run.simulate(sim_run.scenario_run(loaded))
    except ScenarioError as exc:
        fail(str(exc))
    metrics = result.metrics
    written = []
    radius = result.run.params.body.footprint_radius_m
    try:
        if plot is not None:
            from study_app.robot.plotting import plot_scenario

            sc = loaded.scenario
            plot_scenario(
                result.samples,
                metrics,
                world=result.world,
                path=plot,
                robot_radius_m=radius,
                title=(
                    f"{Path(loaded.source).stem}: {sc.description or ''} "
                    f"({sc.condition.label}, seed {sc.seed})"
                ),
            )
            written.append(str(plot))
        if animate is not None:
            from study_app.robot.plotting import animate_scenario

            animate_scenario(
                result.samples, world=result.world, path=animate, robot_radius_m=radius
            )
            written.append(str(animate))
    except OSError as exc:
        fail(f"cannot write output: {exc}", code=1)
    data = metrics.to_dict()
    if json_out:
        print_json(data)
        return
    for key, value in data.items():
        if key == "people":
            continue
        shown = (
            value
            if not isinstance(value, dict)
            else ", ".join(f"{k}={v}" for k, v in value.items())
        )
        typer.echo(f"{key:34s} {shown}")
    for person in data["people"]:
        typer.echo(
            f"person {person['index'] + 1}: "
            + ", ".join(f"{k}={v}" for k, v in person.items() if k != "index")
        )
    for path in written:
        typer.echo(f"wrote {path}")


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate)


__all__ = ["EXIT_BAD_INPUT", "register", "simulate"]
