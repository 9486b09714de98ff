"""``study-app map check``: is a map (the paper's store, a lab's TOML or SLAM map) usable?"""

from __future__ import annotations

from pathlib import Path

import typer

from study_app.cli._common import EXIT_BAD_INPUT, print_json

map_app = typer.Typer(
    help="Check a map before a study runs on it (a map TOML, or a ROS map_server map).",
    no_args_is_help=True,
)


@map_app.command("check")
def check_command(
    path: Path = typer.Argument(
        ...,
        help="A map TOML (polygons), an aisles file over a map_server map (occupancy_map = "
        "...), or the map_server YAML itself (its aisles file is then NAME.aisles.toml beside "
        "it, or --aisles).",
    ),
    aisles: Path | None = typer.Option(
        None, "--aisles", help="With a map_server YAML: the aisles file naming aisles and places."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the result as one JSON object."),
) -> None:
    """Say whether the study can run on a map, and if not, everything that is missing.

    Checked: each aisle's centre line lies in free space and leaves room for the robot plus
    its wall margin, width_m is what the walls leave, each aisle has its waypoints
    top_of_<aisle>_aisle (where the robot waits) and bottom_of_<aisle>_aisle (its goal), every
    place is free and reachable from the robot's first place. Exit code 0 when usable, 2 with
    every problem (each naming the aisle, place or key) when not. docs/maps.md describes the
    files.
    """
    from study_app.robot.map_check import check_map

    report = check_map(path, aisles_file=aisles)
    if as_json:
        print_json(report.to_dict())
    elif report.ok:
        typer.echo(f"{report.source}: ok ({report.kind} map {report.name!r})")
        if report.size_m is not None:
            cells = f", {report.resolution_m * 100:.1f} cm cells" if report.resolution_m else ""
            typer.echo(f"  size    {report.size_m[0]:.2f} x {report.size_m[1]:.2f} m{cells}")
        for name, a in report.aisles.items():
            typer.echo(
                f"  aisle   {name}: {a['length_m']:.2f} m long, {a['free_width_middle_m']:.2f} m "
                f"wide in the middle, narrowest {a['narrowest_m']:.2f} m"
            )
        typer.echo(f"  places  {', '.join(report.places)}")
    else:
        typer.echo(f"{report.source}: {len(report.problems)} problem(s)", err=True)
        for problem in report.problems:
            typer.echo(f"  - {problem}", err=True)
    if not report.ok:
        raise typer.Exit(EXIT_BAD_INPUT)


def register(app: typer.Typer) -> None:
    app.add_typer(map_app, name="map")
