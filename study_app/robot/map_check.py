"""``study-app map check``: is a map usable for the study, and if not, what is missing.

Takes a map TOML (the paper's store or a lab's polygon map), an aisles file over a ROS
map_server map (``study_app.robot.grid_world``), or the map_server YAML itself (then the
aisles file is looked for beside it as ``<name>.aisles.toml``). Every problem is listed at
once, each naming the aisle, place or key it is about:

- an aisle whose centre line leaves free space;
- an aisle narrower than the robot plus its wall margin on each side (the robot could not
  drive it, let alone step aside), or whose ``width_m`` is not what the map's walls leave;
- a waypoint the study needs that the map does not define: each aisle's
  ``top_of_<aisle>_aisle`` (where the robot waits) and ``bottom_of_<aisle>_aisle`` (its goal);
- a place inside a wall, too close to one for the robot, or not reachable from where the
  robot starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from study_app.robot.params import RobotParams
from study_app.robot.world import World, _free_extent


@dataclass(slots=True)
class MapCheck:
    """What ``map check`` found: ``problems`` empty means usable."""

    source: str
    kind: str = ""  # "toml" (polygons) or "map_server" (occupancy grid + aisles file)
    name: str = ""
    resolution_m: float | None = None
    size_m: tuple[float, float] | None = None
    aisles: dict[str, dict[str, float]] = field(default_factory=dict)
    places: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, object]:
        return {
            "source": self.source,
            "ok": self.ok,
            "kind": self.kind,
            "name": self.name,
            "resolution_m": self.resolution_m,
            "size_m": list(self.size_m) if self.size_m else None,
            "aisles": self.aisles,
            "places": self.places,
            "problems": self.problems,
        }


def check_map(
    path: str | Path, *, aisles_file: str | Path | None = None, params: RobotParams | None = None
) -> MapCheck:
    """Check a map file; never raises for a bad map (the problems say what is wrong)."""
    params = params or RobotParams()
    path = Path(path)
    report = MapCheck(source=str(path))
    world = _load_unchecked(path, aisles_file, report)
    if world is None:
        return report
    report.name = world.name
    x0, y0, x1, y1 = world.bounds
    report.size_m = (round(x1 - x0, 3), round(y1 - y0, 3))
    if world.is_grid_map:
        report.resolution_m = world.grid.resolution_m
    _check_aisles(world, params, report)
    _check_places(world, params, report)
    return report


def _load_unchecked(path: Path, aisles_file: str | Path | None, report: MapCheck) -> World | None:
    """The world without load_world's first-error checks (they are re-done here, all of
    them); None with the problem noted when it cannot be read at all."""
    import tomllib

    from study_app.robot.grid_world import grid_world, load_aisles_file
    from study_app.robot.world import load_world_spec

    if path.suffix in (".yaml", ".yml"):
        report.kind = "map_server"
        aisles = Path(aisles_file) if aisles_file else path.with_suffix(".aisles.toml")
        if not aisles.is_file():
            # the map itself may still be unreadable: say that first
            from study_app.robot.map_server import read_map_server_yaml

            try:
                read_map_server_yaml(path)
            except ValueError as exc:
                report.problems.append(str(exc))
                return None
            report.problems.append(
                f"no aisles file {aisles}: write one naming the study's aisles (centre line "
                f"top/bottom, width_m) and places, with occupancy_map = {path.name!r} "
                "(docs/maps.md), or give it with --aisles"
            )
            return None
        path = aisles
    elif aisles_file is not None:
        report.problems.append("--aisles goes with a map_server YAML, not with a TOML map")
        return None
    try:
        if path.suffix == ".toml" and path.is_file():
            data = tomllib.loads(path.read_text(encoding="utf-8"))
            if "occupancy_map" in data:
                report.kind = "map_server"
                spec, occupancy = load_aisles_file(path)
                return grid_world(spec, occupancy)
        report.kind = "toml"
        return World(load_world_spec(path))
    except (ValueError, OSError, tomllib.TOMLDecodeError) as exc:
        report.problems.append(str(exc))
        return None


def _check_aisles(world: World, params: RobotParams, report: MapCheck) -> None:
    radius = params.body.footprint_radius_m
    margin = params.safety.wall_margin_m
    needed_width = 2.0 * (radius + margin)
    tolerance = max(0.02, world.spec.grid_resolution_m if world.is_grid_map else 0.0)
    for aisle in world.spec.aisles:
        lane = world.aisle(aisle.name)
        where = f"aisle {aisle.name!r}"
        for end, role in (("top", "where the robot waits"), ("bottom", "the robot's goal")):
            name = f"{end}_of_{aisle.name}_aisle"
            if name not in world.spec.places:
                report.problems.append(
                    f"unknown waypoint {name!r}: aisle {aisle.name!r} needs it ({role}); "
                    f"define [places.{name}]"
                )
        if lane.length_m <= 0:
            report.problems.append(f"{where}: top and bottom are the same point")
            continue
        # points along the centre line at most half a cell (and 5 cm) apart
        count = max(1, math.ceil(lane.length_m / min(0.05, world.spec.grid_resolution_m / 2)))
        stations = [lane.length_m * k / count for k in range(count + 1)]
        outside = []
        narrowest: tuple[float, float] | None = None  # (clearance, s)
        for s in stations:
            x, y = lane.from_frame(s, 0.0)
            if not world.is_free(x, y):
                outside.append(s)
                continue
            clearance = world.wall_distance(x, y)
            if narrowest is None or clearance < narrowest[0]:
                narrowest = (clearance, s)
        if outside:
            x, y = lane.from_frame(outside[0], 0.0)
            report.problems.append(
                f"{where}: its centre line leaves free space at ({x:.2f}, {y:.2f}), "
                f"{outside[0]:.2f} m from its top ({len(outside)} of {len(stations)} points "
                "along it are in a wall or outside the map)"
            )
            continue
        assert narrowest is not None
        s_min = narrowest[1]
        x, y = lane.from_frame(s_min, 0.0)
        nx, ny = lane.left_normal
        width_min = _free_extent(world, x, y, nx, ny) + _free_extent(world, x, y, -nx, -ny)
        mx, my = lane.from_frame(lane.length_m / 2, 0.0)
        width_mid = _free_extent(world, mx, my, nx, ny) + _free_extent(world, mx, my, -nx, -ny)
        report.aisles[aisle.name] = {
            "length_m": round(lane.length_m, 3),
            "width_m": aisle.width_m,
            "free_width_middle_m": round(width_mid, 3),
            "narrowest_m": round(width_min, 3),
            "narrowest_at_m": round(s_min, 3),
        }
        if narrowest[0] < radius + margin:
            report.problems.append(
                f"{where}: {width_min:.2f} m wide at ({x:.2f}, {y:.2f}), {s_min:.2f} m from its "
                f"top, with {narrowest[0]:.2f} m from its centre line to a wall: narrower than "
                f"the robot ({2 * radius:.2f} m) plus its wall margin on each side "
                f"({needed_width:.2f} m in all)"
            )
        if abs(width_mid - aisle.width_m) > tolerance:
            report.problems.append(
                f"{where}: width_m is {aisle.width_m:.3f} m but the map's walls leave "
                f"{width_mid:.3f} m across its middle"
            )


def _check_places(world: World, params: RobotParams, report: MapCheck) -> None:
    from study_app.robot.routing import plan_route

    radius = params.body.footprint_radius_m
    report.places = list(world.spec.places)
    robot_places = [n for n, p in world.spec.places.items() if p.kind == "robot"]
    if not robot_places:
        report.problems.append(
            "no place of kind 'robot': the robot needs one to start from "
            '(e.g. [places.top_of_<aisle>_aisle] with kind = "robot")'
        )
    usable = []
    for name, place in world.spec.places.items():
        where = f"place {name!r} at ({place.x_m}, {place.y_m})"
        if not world.is_free(place.x_m, place.y_m):
            report.problems.append(f"{where} is in a wall or outside the map")
        elif world.wall_distance(place.x_m, place.y_m) < radius:
            report.problems.append(
                f"{where} is {world.wall_distance(place.x_m, place.y_m):.2f} m from a wall: "
                f"the robot ({radius:.2f} m radius) cannot stand there"
            )
        else:
            usable.append(name)
    if not robot_places or robot_places[0] not in usable:
        return
    start = world.place(robot_places[0]).pose
    for name in usable:
        if name == robot_places[0]:
            continue
        goal = world.place(name).pose
        try:
            plan_route(
                world=world,
                start=(start.x_m, start.y_m),
                goal=(goal.x_m, goal.y_m),
                inflation_m=radius + params.planner.route_clearance_m,
            )
        except ValueError:
            report.problems.append(
                f"place {name!r} cannot be reached from {robot_places[0]!r} "
                f"keeping {radius + params.planner.route_clearance_m:.2f} m to the walls"
            )
