"""Scenario files: any number of people in an aisle, beyond the study's one scripted walker.

A scenario is a small TOML file (format in ``docs/robot-controller.md``; examples bundled in
``study_app/robot/scenarios/``)::

    map = "senft2020_store"     # bundled name, or a path relative to this file
    aisle = "left"              # the robot starts at the aisle's top, drives to its bottom
    rotation = "on"             # on | off
    slide = "on"                # on | off
    seed = 7
    max_s = 90                  # simulated seconds at most
    aisle_width_m = 0.80        # optional: the store with aisles this wide instead of a map
    [[people]]
    enter_s = 0.0               # when they appear
    from = "bottom"             # "bottom": towards the robot; "top": behind it, same way
    offset_m = 0.15             # lateral offset of their path, + = the robot's left
    speed_mps = 1.2
    stop_after_m = 3.0          # optional: stop after walking this far ...
    stop_for_s = 20.0           # ... for this long (default: for good)
    turn_back_after_m = 2.0     # optional: turn round after walking this far
    [robot.planner]             # optional: any robot parameter, as in a protocol file
    patience_s = 10.0
    [base]                      # optional: the simulated base (sim/base.py)
    latency_s = 0.02

:func:`load_scenario` validates it (every bad key named, like protocol files);
``simulate(scenario_run(loaded))`` (``sim/run.py``) simulates it and returns the telemetry
and the metrics, whose ``people`` list has one entry per ``[[people]]`` table, in order.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from study_app.robot.params import RobotParams
from study_app.robot.sim.base import BaseParams
from study_app.robot.sim.pedestrian import Behaviour, PedestrianSpec
from study_app.robot.sim.sensor_profile import SensorProfile
from study_app.robot.types import Condition
from study_app.robot.world import World, WorldSpec, load_world


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names every problem."""


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)


class ScenarioPerson(_Model):
    """One ``[[people]]`` entry."""

    enter_s: float = Field(0.0, ge=0, description="when they appear")
    origin: Literal["bottom", "top"] = Field(
        "bottom",
        alias="from",
        description="'bottom': walks towards the robot; 'top': starts behind it, same direction",
    )
    offset_m: float = Field(
        0.12, ge=-0.5, le=0.5, description="lateral offset of their path, + = the robot's left"
    )
    speed_mps: float = Field(1.2, ge=0.3, le=2.0, description="desired walking speed")
    stop_after_m: float | None = Field(None, gt=0, description="stop after walking this far")
    stop_for_s: float | None = Field(None, gt=0, description="... for this long (default: good)")
    turn_back_after_m: float | None = Field(
        None, gt=0, description="turn round after walking this far and leave the way they came"
    )
    breadth_m: float = Field(0.45, gt=0.2, le=0.7, description="shoulder breadth")
    depth_m: float = Field(0.25, gt=0.1, le=0.5, description="chest depth")
    behaviour: Behaviour = Field(
        "regular",
        description=(
            "how they react to the robot, after HuNavSim: regular, impassive (ignores it), "
            "surprised (stops), scared (keeps away), curious (comes to look), threatening "
            "(walks at it and blocks its way); see sim/pedestrian.py"
        ),
    )

    @model_validator(mode="after")
    def _stop_needs_a_distance(self) -> ScenarioPerson:
        if self.stop_for_s is not None and self.stop_after_m is None:
            raise ValueError("stop_for_s needs stop_after_m (where they stop)")
        return self

    @model_validator(mode="after")
    def _makes_a_walker(self) -> ScenarioPerson:
        # every value the file accepts must make a simulated person: refused here, with the
        # key named, rather than a crash when the run starts (offset_m 0.6 once did)
        try:
            self.pedestrian_spec()
        except ValidationError as exc:
            problems = "; ".join(
                f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}" for e in exc.errors()
            )
            raise ValueError(f"not a person the simulation can walk ({problems})") from None
        return self

    def pedestrian_spec(self) -> PedestrianSpec:
        return PedestrianSpec(
            speed_mps=self.speed_mps,
            enter_s=self.enter_s,
            origin=self.origin,
            lateral_m=self.offset_m,
            stop_after_m=self.stop_after_m,
            stop_for_s=self.stop_for_s,
            turn_back_after_m=self.turn_back_after_m,
            breadth_m=self.breadth_m,
            depth_m=self.depth_m,
            behaviour=self.behaviour,
        )

    @property
    def passes_the_robot(self) -> bool:
        """Walks towards or overtakes the robot all the way (no stop for good, no turn)."""
        stops_for_good = self.stop_after_m is not None and self.stop_for_s is None
        return not stops_for_good and self.turn_back_after_m is None


class Scenario(_Model):
    """The validated content of a scenario file."""

    map: str | None = Field(None, description="bundled map name or path (relative to the file)")
    aisle: str = "left"
    rotation: Literal["on", "off"] = "on"
    slide: Literal["on", "off"] = "on"
    seed: int = Field(0, ge=0)
    max_s: float = Field(90.0, gt=0, le=1800)
    aisle_width_m: float | None = Field(
        None, ge=0.6, le=3.0, description="the paper's store with aisles this wide (no map)"
    )
    perception: Literal["lidar", "model", "ground_truth"] = Field(
        "model",
        description=(
            "the robot's sensing: 'model' (truth plus noise, Kalman tracking; fast, the default "
            "for scenarios), 'lidar' (simulated scan through the real pipeline), 'ground_truth'"
        ),
    )
    base: BaseParams = Field(
        BaseParams(), description="the simulated base: latency, jerk, odometry noise"
    )
    sensors: SensorProfile = Field(
        SensorProfile(),
        description=(
            "how honest the range finders, base and localisation are: profile = "
            "'nominal' | 'pessimistic' and single values (sim/sensor_profile.py)"
        ),
    )
    description: str = ""
    people: tuple[ScenarioPerson, ...] = Field(min_length=1)
    robot: RobotParams = RobotParams()

    @model_validator(mode="after")
    def _one_map(self) -> Scenario:
        if self.map is not None and self.aisle_width_m is not None:
            raise ValueError("give either map or aisle_width_m, not both")
        return self

    @property
    def condition(self) -> Condition:
        return Condition.from_switches(rotation=self.rotation == "on", slide=self.slide == "on")


@dataclass(frozen=True)
class LoadedScenario:
    """A scenario and where it came from (relative map paths resolve against ``base_dir``)."""

    scenario: Scenario
    source: str
    base_dir: Path | None


# --------------------------------------------------------------------------- loading
def _format_location(location: tuple[int | str, ...]) -> str:
    parts: list[str] = []
    for item in location:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts) or "(top level)"


def describe_problems(
    error: ValidationError, *, unknown: str = "unknown key (not part of the scenario format)"
) -> str:
    """One line per problem of a TOML document: its key (``people[0].speed_mps``), then what
    is wrong; ``unknown`` is said of a key the format does not have."""
    lines = []
    problems = error.errors(include_url=False)
    failed = [tuple(p["loc"]) for p in problems]
    for problem in problems:
        loc = tuple(problem["loc"])
        if problem["type"] == "too_short" and any(
            len(other) > len(loc) and other[: len(loc)] == loc for other in failed
        ):
            continue  # "at least 1 item" only because its bad items were dropped: said above
        key = _format_location(loc)
        message = str(problem["msg"]).removeprefix("Value error, ")
        if problem["type"] == "extra_forbidden":
            message = unknown
        elif problem["type"] == "missing":
            message = "required key is missing"
        lines.append(f"  {key}: {message}")
    return "\n".join(lines)


def bundled_scenario_names() -> tuple[str, ...]:
    """Names of the example scenarios shipped in ``study_app/robot/scenarios``."""
    folder = resources.files("study_app.robot") / "scenarios"
    return tuple(
        sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))
    )


def parse_scenario(text: str, *, source: str = "<scenario>") -> Scenario:
    """Validate scenario TOML text; :class:`ScenarioError` names every bad key."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"invalid scenario {source}: not valid TOML ({exc})") from None
    return validate_scenario(data, source=source)


def validate_scenario(data: dict[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Validate a scenario's parsed TOML (e.g. with a sweep's overrides applied)."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(f"invalid scenario {source}:\n{describe_problems(exc)}") from None


@dataclass(frozen=True)
class ScenarioText:
    """A scenario file's text, what to call it in errors, and where relative paths start."""

    text: str
    source: str
    label: str
    base_dir: Path | None


def read_scenario_text(ref: str | Path) -> ScenarioText:
    """The text of a scenario file, or of a bundled example by name (``"standing_shopper"``)."""
    path = Path(str(ref))
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"scenario file not found: {path}")
        return ScenarioText(path.read_text(encoding="utf-8"), str(path), str(path), path.parent)
    names = bundled_scenario_names()
    if str(ref) not in names:
        raise ScenarioError(f"unknown scenario {str(ref)!r}: not a file; bundled: {names}")
    resource = resources.files("study_app.robot") / "scenarios" / f"{ref}.toml"
    return ScenarioText(resource.read_text(encoding="utf-8"), str(ref), repr(str(ref)), None)


def load_scenario(ref: str | Path) -> LoadedScenario:
    """Read a scenario file, or a bundled example by name (``"standing_shopper"``)."""
    found = read_scenario_text(ref)
    scenario = parse_scenario(found.text, source=found.label)
    return LoadedScenario(scenario, found.source, found.base_dir)


def store_with_aisle_width(aisle_width_m: float) -> World:
    """The paper's store (docs/paper.md §6) with both aisles ``aisle_width_m`` wide."""
    w = aisle_width_m
    block = 2.0  # the central shelves, as in the bundled map
    right_x = w + block + w / 2
    spec = WorldSpec.model_validate(
        {
            "name": f"senft2020_store_aisles_{round(w * 100)}cm",
            "description": f"the paper's store with {w:.2f} m aisles",
            "boundary": {
                "name": "outer shelves",
                "points": [[0.0, 0.0], [2 * w + block, 0.0], [2 * w + block, 9.0], [0.0, 9.0]],
            },
            "shelves": [
                {
                    "name": "central shelves",
                    "points": [[w, 1.5], [w + block, 1.5], [w + block, 7.5], [w, 7.5]],
                }
            ],
            "aisles": [
                {"name": "left", "top": [w / 2, 7.5], "bottom": [w / 2, 1.5], "width_m": w},
                {"name": "right", "top": [right_x, 7.5], "bottom": [right_x, 1.5], "width_m": w},
            ],
            "places": {
                "top_of_left_aisle": {
                    "x_m": w / 2,
                    "y_m": 7.9,
                    "heading_deg": -90.0,
                    "kind": "robot",
                },
                "bottom_of_left_aisle": {
                    "x_m": w / 2,
                    "y_m": 1.1,
                    "heading_deg": -90.0,
                    "kind": "aisle_end",
                },
                "top_of_right_aisle": {
                    "x_m": right_x,
                    "y_m": 7.9,
                    "heading_deg": -90.0,
                    "kind": "robot",
                },
                "bottom_of_right_aisle": {
                    "x_m": right_x,
                    "y_m": 1.1,
                    "heading_deg": -90.0,
                    "kind": "aisle_end",
                },
            },
        }
    )
    return World(spec)


def scenario_world(loaded: LoadedScenario) -> World:
    """The world a scenario runs in (its map, its aisle width, or the default store)."""
    scenario = loaded.scenario
    if scenario.aisle_width_m is not None:
        world = store_with_aisle_width(scenario.aisle_width_m)
    elif scenario.map is None:
        world = load_world("senft2020_store")
    else:
        ref: str | Path = scenario.map
        if loaded.base_dir is not None and (
            scenario.map.endswith(".toml") or (loaded.base_dir / scenario.map).exists()
        ):
            ref = loaded.base_dir / scenario.map
        try:
            world = load_world(ref)
        except ValueError as exc:
            raise ScenarioError(f"invalid scenario {loaded.source}:\n  map: {exc}") from None
    try:
        world.aisle(scenario.aisle)
    except ValueError as exc:
        raise ScenarioError(f"invalid scenario {loaded.source}:\n  aisle: {exc}") from None
    return world
