"""The sweep file: scenarios x axes x seeds, validated, expanded into cells.

A sweep file (TOML; docs/sweep.md)::

    description = "step distance against t_cross"
    scenarios = ["two_people", "my/aisle_cart.toml", "crossing"]
    seeds = { from = 1, count = 20 }        # or a list: [1, 2, 3]
    [axes]                                  # every combination of these values
    "planner.step_start_distance_m" = [3.0, 4.0, 5.0]
    condition = ["rotation=on,slide=on", "rotation=off,slide=off"]
    [fixed]                                 # the same in every cell
    perception = "lidar"

``scenarios``: bundled scenario names, scenario files (relative to the sweep file), or
``"crossing"``: the study's one scripted walker, as ``study-app simulate`` without
``--scenario`` (``walker.speed_mps``, ``walker.side`` and the rest of its options).

Keys of ``axes`` and ``fixed`` address the cell's scenario document:

- ``condition``: ``"rotation=on|off,slide=on|off"`` (sets ``rotation`` and ``slide``);
- ``<section>.<name>`` for a section of the robot's parameters (``body``, ``planner``,
  ``navigator``, ``perception``, ``safety``): that parameter (``robot.<section>.<name>``
  works too);
- ``people.<name>``: that key of every ``[[people]]`` entry; ``people[i].<name>`` of the
  i-th (from 0) - scenario files only;
- ``walker.<name>``: the crossing's walker (``speed_mps``, ``side``, ...) - ``crossing`` only;
- anything else: a key of the scenario document itself (``perception``, ``max_s``,
  ``aisle_width_m``, ``base.latency_s``, ...).

Every cell is validated as the scenario it becomes before anything runs, so a bad key or
value is reported with the sweep key that set it. A cell's hash is the SHA-256 of its kind,
scenario and resolved document (seed included): the same cell has the same hash in every
run, on every machine, which is what ``--resume`` goes by.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from study_app.robot.params import RobotParams
from study_app.robot.perception import SensorFaults
from study_app.robot.sim.base import BaseParams
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.scenario import (
    Scenario,
    ScenarioError,
    describe_problems,
    read_scenario_text,
    validate_scenario,
)
from study_app.robot.sim.sensor_profile import SensorProfile
from study_app.robot.types import Condition

CROSSING = "crossing"
Scalar = bool | int | float | str
CellKind = Literal["scenario", "crossing"]
ROBOT_SECTIONS = tuple(RobotParams.model_fields)
# an axis whose value the metric row reports itself (so it adds no column of its own)
REPORTED_INPUTS = ("perception",)
HASH_CHARS = 16

__all__ = [
    "CROSSING",
    "Cell",
    "CrossingDocument",
    "Sweep",
    "SweepError",
    "load_sweep",
    "parse_sweep",
]


class SweepError(ValueError):
    """A sweep file that cannot be run; the message names the key at fault."""


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)


class SeedRange(_Model):
    start: int = Field(alias="from", ge=0)
    count: int = Field(ge=1, le=1_000_000)


class SweepFile(_Model):
    """The validated content of a sweep file (before expansion)."""

    description: str = ""
    scenarios: tuple[str, ...] = Field(min_length=1)
    seeds: SeedRange | tuple[int, ...]
    axes: dict[str, tuple[Scalar, ...]] = {}
    fixed: dict[str, Scalar] = {}

    @model_validator(mode="after")
    def _sound(self) -> SweepFile:
        if isinstance(self.seeds, tuple):
            if not self.seeds:
                raise ValueError("seeds: give at least one seed")
            if any(s < 0 for s in self.seeds):
                raise ValueError("seeds: seeds are >= 0")
            if len(set(self.seeds)) != len(self.seeds):
                raise ValueError("seeds: a seed is listed twice")
        if len(set(self.scenarios)) != len(self.scenarios):
            raise ValueError("scenarios: a scenario is listed twice")
        for key, values in self.axes.items():
            if not values:
                raise ValueError(f"axes.{key}: give at least one value")
            if len({json.dumps(v) for v in values}) != len(values):
                raise ValueError(f"axes.{key}: a value is listed twice")
            kinds = {_value_kind(v) for v in values}
            if len(kinds) > 1:
                raise ValueError(f"axes.{key}: values of one axis are of one type, got {kinds}")
        both = set(self.axes) & set(self.fixed)
        if both:
            raise ValueError(f"{sorted(both)}: a key is either an axis or fixed, not both")
        return self

    @property
    def seed_list(self) -> tuple[int, ...]:
        if isinstance(self.seeds, SeedRange):
            return tuple(range(self.seeds.start, self.seeds.start + self.seeds.count))
        return self.seeds


def _value_kind(value: Scalar) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int | float):
        return "number"
    return "str"


class CrossingDocument(_Model):
    """The study's scripted crossing as a document: ``study-app simulate``'s options."""

    map: str = Field("senft2020_store", description="bundled map or path (from the sweep file)")
    aisle: str = "left"
    rotation: Literal["on", "off"] = "on"
    slide: Literal["on", "off"] = "on"
    seed: int = Field(0, ge=0)
    perception: Literal["lidar", "model", "ground_truth"] | None = Field(
        None, description="default: robot.perception.level"
    )
    initial_pose: Literal["known", "unknown"] = "known"
    walker: PedestrianSpec = PedestrianSpec()
    faults: SensorFaults = SensorFaults()
    base: BaseParams = BaseParams()
    sensors: SensorProfile | None = Field(
        None, description="how honest the range finders, base, localisation (--sensors)"
    )
    robot: RobotParams = RobotParams()

    @model_validator(mode="after")
    def _needs_lidar(self) -> CrossingDocument:
        level = self.perception or self.robot.perception.level
        if self.faults.lidar_faults and level != "lidar":
            raise ValueError("faults of the LiDAR or odometry need perception 'lidar'")
        if self.initial_pose == "unknown" and level != "lidar":
            raise ValueError("initial_pose 'unknown' needs perception 'lidar'")
        return self

    @property
    def condition(self) -> Condition:
        return Condition.from_switches(rotation=self.rotation == "on", slide=self.slide == "on")


@dataclass(frozen=True)
class Cell:
    """One run of a sweep: a scenario document (overrides applied, seed set) and its hash.

    ``base_dir``: where the scenario file's own relative paths start (``None`` for a bundled
    scenario and the crossing); a ``map`` the sweep file sets is already absolute."""

    key: str
    scenario: str
    kind: CellKind
    seed: int
    values: tuple[tuple[str, Scalar], ...]
    document: Mapping[str, Any]
    base_dir: str | None

    def label(self) -> str:
        parts = [self.scenario, *(f"{k}={v}" for k, v in self.values), f"seed {self.seed}"]
        return ", ".join(parts)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: its file, its text's hash, and every cell in a stable order."""

    source: str
    text_sha256: str
    spec: SweepFile
    cells: tuple[Cell, ...]

    @property
    def axis_keys(self) -> tuple[str, ...]:
        return tuple(self.spec.axes)


# --------------------------------------------------------------------------- keys
_PERSON_INDEX = re.compile(r"^people\[(\d+)\]$")


def _apply(document: dict[str, Any], key: str, value: Scalar, kind: CellKind) -> None:
    """Set sweep ``key`` to ``value`` in a scenario ``document`` (a parsed TOML table)."""
    if key == "condition":
        document.update(_parse_condition(value))
        return
    if key == "seed":
        raise SweepError("seed: the seeds of a sweep are given by 'seeds', not as a key")
    parts = key.split(".")
    if any(not p for p in parts):
        raise SweepError(f"{key}: not a key (empty part)")
    head = parts[0]
    if head in ROBOT_SECTIONS and len(parts) > 1:
        parts = ["robot", *parts]
        head = "robot"
    people = _PERSON_INDEX.match(head)
    if head == "people" or people:
        if kind == CROSSING:
            raise SweepError(f"{key}: the crossing has no [[people]]; its person is walker.*")
        persons = document.get("people")
        if not isinstance(persons, list) or len(parts) < 2:
            raise SweepError(f"{key}: needs people.<key> and a scenario with [[people]]")
        chosen = persons
        if people:
            index = int(people.group(1))
            if index >= len(persons):
                raise SweepError(f"{key}: the scenario has {len(persons)} people (from 0)")
            chosen = [persons[index]]
        for person in chosen:
            _set(person, parts[1:], value, key)
        return
    if head == "walker" and kind != CROSSING:
        raise SweepError(f"{key}: walker.* is the crossing's person; scenarios have people.*")
    _set(document, parts, value, key)


def _set(table: dict[str, Any], parts: Sequence[str], value: Scalar, key: str) -> None:
    for part in parts[:-1]:
        inner = table.setdefault(part, {})
        if not isinstance(inner, dict):
            raise SweepError(f"{key}: {part!r} is a value, not a table")
        table = inner
    table[parts[-1]] = value


def _parse_condition(value: Scalar) -> dict[str, str]:
    problem = (
        f"condition: {value!r} is not 'rotation=on|off,slide=on|off' (e.g. 'rotation=on,slide=off')"
    )
    if not isinstance(value, str):
        raise SweepError(problem)
    found: dict[str, str] = {}
    for part in value.split(","):
        name, _, setting = part.strip().partition("=")
        name, setting = name.strip(), setting.strip()
        if name not in ("rotation", "slide") or setting not in ("on", "off") or name in found:
            raise SweepError(problem)
        found[name] = setting
    if set(found) != {"rotation", "slide"}:
        raise SweepError(problem)
    return found


# --------------------------------------------------------------------------- cells
def validate_document(
    kind: CellKind, document: Mapping[str, Any], *, source: str
) -> Scenario | CrossingDocument:
    """The scenario a cell's document describes; :class:`SweepError` names what is wrong."""
    if kind == CROSSING:
        try:
            return CrossingDocument.model_validate(document)
        except ValidationError as exc:
            problems = describe_problems(exc, unknown="unknown key (not an option of the crossing)")
            raise SweepError(f"invalid crossing {source}:\n{problems}") from None
    try:
        return validate_scenario(dict(document), source=source)
    except ScenarioError as exc:
        raise SweepError(str(exc)) from None


def cell_hash(kind: CellKind, scenario: str, document: Mapping[str, Any]) -> str:
    """Stable across runs and machines: the SHA-256 of the canonical JSON of the cell."""
    canonical = json.dumps(
        {"kind": kind, "scenario": scenario, "document": document},
        sort_keys=True,
        separators=(",", ":"),
        ensure_ascii=True,
    )
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:HASH_CHARS]


def _base_document(ref: str, sweep_dir: Path) -> tuple[CellKind, dict[str, Any], str | None]:
    if ref == CROSSING:
        return "crossing", {}, None
    path = Path(ref)
    target: str | Path = ref
    if path.suffix == ".toml" or (sweep_dir / path).exists():
        target = path if path.is_absolute() else sweep_dir / path
    try:
        found = read_scenario_text(target)
        document = tomllib.loads(found.text)
    except ScenarioError as exc:
        raise SweepError(f"scenarios: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"scenarios: {ref}: not valid TOML ({exc})") from None
    return "scenario", document, None if found.base_dir is None else str(found.base_dir)


def _sweep_relative_map(document: dict[str, Any], sweep_dir: Path) -> dict[str, Any]:
    """A ``map`` the sweep file sets is a path relative to the sweep file (or a bundled name):
    the document to run gets it absolute; the cell's hash keeps it as written, so that it
    does not depend on where the sweep's folder is."""
    ref = document.get("map")
    if not isinstance(ref, str):
        return document
    candidate = sweep_dir / ref
    if ref.endswith(".toml") or candidate.exists():
        return {**document, "map": str(candidate.resolve())}
    return document


def expand(spec: SweepFile, *, sweep_dir: Path, source: str) -> tuple[Cell, ...]:
    """Every cell: scenarios x the product of the axes x seeds, in that nesting order."""
    cells: list[Cell] = []
    keys = list(spec.axes)
    combos = list(itertools.product(*(spec.axes[k] for k in keys)))
    for ref in spec.scenarios:
        kind, base, base_dir = _base_document(ref, sweep_dir)
        for combo in combos:
            document = copy.deepcopy(base)
            values = tuple(zip(keys, combo, strict=True))
            for key, value in [*spec.fixed.items(), *values]:
                try:
                    _apply(document, key, value, kind)
                except SweepError as exc:
                    table = "axes" if key in spec.axes else "fixed"
                    raise SweepError(f"invalid sweep {source}: {table}.{exc}") from None
            sets_map = "map" in spec.fixed or "map" in spec.axes
            for seed in spec.seed_list:
                seeded = {**document, "seed": seed}
                runs = _sweep_relative_map(seeded, sweep_dir) if sets_map else seeded
                label = ", ".join([ref, *(f"{k}={v}" for k, v in values), f"seed {seed}"])
                validate_document(kind, runs, source=f"{source} (cell {label})")
                cells.append(
                    Cell(
                        key=cell_hash(kind, ref, seeded),
                        scenario=ref,
                        kind=kind,
                        seed=seed,
                        values=values,
                        document=runs,
                        base_dir=base_dir,
                    )
                )
    return tuple(cells)


# --------------------------------------------------------------------------- loading
def parse_sweep(text: str, *, source: str = "<sweep>", sweep_dir: Path | None = None) -> Sweep:
    """Validate and expand sweep TOML text; :class:`SweepError` names every bad key."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"invalid sweep {source}: not valid TOML ({exc})") from None
    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as exc:
        unknown = "unknown key (a sweep file has description, scenarios, seeds, axes, fixed)"
        raise SweepError(
            f"invalid sweep {source}:\n{describe_problems(exc, unknown=unknown)}"
        ) from None
    cells = expand(spec, sweep_dir=sweep_dir or Path.cwd(), source=source)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return Sweep(source=source, text_sha256=digest, spec=spec, cells=cells)


def load_sweep(path: str | Path) -> Sweep:
    """Read and expand a sweep file (scenario files and maps relative to it)."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file not found: {path}")
    text = path.read_text(encoding="utf-8")
    return parse_sweep(text, source=str(path), sweep_dir=path.resolve().parent)
