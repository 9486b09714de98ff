"""One cell of a sweep -> one simulated run -> one flat row: a pure function of the cell.

:func:`run_cell` never raises for a cell that fails: the outcome carries the error (its
type, message and where it happened) and the sweep goes on. :func:`cell_run` is the
:class:`~study_app.robot.sim.run.SimRun` of a cell - the very run ``study-app simulate``
makes for the same scenario, options and seed, which is why a row equals its ``--json``.
"""

from __future__ import annotations

import functools
import importlib
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from study_app.robot.metric_rows import Scalar, metric_row, person_rows
from study_app.robot.sim.run import SimResult, SimRun, scenario_run, simulate
from study_app.robot.sim.scenario import LoadedScenario, Scenario, scenario_world
from study_app.robot.world import World, load_world
from study_app.sweep.spec import Cell, CrossingDocument, validate_document
from study_app.sweep.telemetry import Columns, telemetry_columns

__all__ = [
    "CellOptions",
    "CellOutcome",
    "cell_inputs",
    "cell_run",
    "resolve_extra",
    "run_cell",
    "run_cells",
]

EXTRA_PREFIX = "extra."
Extra = Callable[[SimResult], Mapping[str, Any]]


@dataclass(frozen=True)
class CellOptions:
    """What a worker adds to each row: ``telemetry`` (every tick) and ``extra``, a function
    named ``"module:function"`` that takes the run's
    :class:`~study_app.robot.sim.run.SimResult` (samples, metrics, world) and returns scalars,
    stored as columns ``extra.<key>`` - computed where the samples are, in the worker."""

    telemetry: bool = False
    extra: str | None = None


@dataclass(frozen=True)
class CellOutcome:
    """What a cell gave: its metric row and people rows, or the error it failed with;
    with ``telemetry`` also the robot's and the people's telemetry columns."""

    key: str
    row: dict[str, Scalar] | None
    people: list[dict[str, Scalar]]
    error: str | None
    wall_s: float
    telemetry: tuple[Columns, Columns] | None = None
    extra: dict[str, Scalar] | None = None


@functools.lru_cache(maxsize=32)
def _map(ref: str) -> World:
    """Maps are loaded once per process (a worker runs many cells on the same map)."""
    return load_world(ref)


@functools.lru_cache(maxsize=32)
def _scenario_world(
    map_ref: str | None, aisle_width_m: float | None, aisle: str, base_dir: str | None
) -> World:
    probe = Scenario.model_validate(
        {"map": map_ref, "aisle_width_m": aisle_width_m, "aisle": aisle, "people": [{}]}
    )
    loaded = LoadedScenario(probe, "<sweep cell>", None if base_dir is None else Path(base_dir))
    return scenario_world(loaded)


def cell_run(cell: Cell) -> SimRun:
    """The run a cell describes (its document validated again: workers trust nothing)."""
    source = f"(cell {cell.key}: {cell.label()})"
    model = validate_document(cell.kind, cell.document, source=source)
    if isinstance(model, CrossingDocument):
        faults = model.faults if model.faults.any else None
        return SimRun(
            condition=model.condition,
            world=_map(model.map),
            aisle=model.aisle,
            params=model.robot,
            seed=model.seed,
            walker=model.walker,
            faults=faults,
            perception=model.perception,
            initial_pose=model.initial_pose,
            base=model.base,
            sensors=model.sensors,
        )
    world = _scenario_world(model.map, model.aisle_width_m, model.aisle, cell.base_dir)
    return scenario_run(model, world=world)


def cell_inputs(cell: Cell) -> dict[str, Scalar]:
    """The condition and perception a cell asks for (what a failed cell's row still says)."""
    try:
        model = validate_document(cell.kind, cell.document, source=f"(cell {cell.key})")
    except ValueError:
        return {}
    condition = model.condition
    if isinstance(model, CrossingDocument):
        level = model.perception or model.robot.perception.level
    else:
        level = model.perception
    return {
        "condition_label": condition.label,
        "rotation": condition.rotation,
        "slide": condition.slide,
        "perception": level,
    }


@functools.lru_cache(maxsize=8)
def resolve_extra(name: str) -> Extra:
    """The function ``"package.module:function"`` names; ``ValueError`` saying what is wrong."""
    module_name, _, attribute = name.partition(":")
    if not module_name or not attribute:
        raise ValueError(f"--extra {name!r}: give MODULE:FUNCTION, e.g. mylab.metrics:extra")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"--extra {name!r}: cannot import {module_name!r} ({exc})") from None
    function = getattr(module, attribute, None)
    if not callable(function):
        raise ValueError(f"--extra {name!r}: {module_name} has no function {attribute!r}")
    return function


def _extra_columns(name: str, result: SimResult) -> dict[str, Scalar]:
    values = resolve_extra(name)(result)
    out: dict[str, Scalar] = {}
    for key, value in dict(values).items():
        if value is not None and not isinstance(value, bool | int | float | str):
            raise TypeError(f"{name} gave {key!r} = {value!r}: columns take scalars only")
        out[f"{EXTRA_PREFIX}{key}"] = value
    return out


def run_cell(cell: Cell, options: CellOptions = CellOptions()) -> CellOutcome:
    """Simulate one cell; a failure becomes an outcome with the error, never an exception."""
    start = time.perf_counter()
    try:
        result = simulate(cell_run(cell))
        report = result.report()
        row, people = metric_row(report), person_rows(report)
        ticks = telemetry_columns(cell.key, result.samples) if options.telemetry else None
        extra = None if options.extra is None else _extra_columns(options.extra, result)
    except Exception as exc:  # a failing cell is a row with its error, the sweep goes on
        frame = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" (at {Path(frame.filename).name}:{frame.lineno})" if frame else ""
        message = f"{type(exc).__name__}: {exc}{where}"
        return CellOutcome(cell.key, None, [], message, time.perf_counter() - start)
    wall_s = time.perf_counter() - start
    return CellOutcome(cell.key, row, people, None, wall_s, ticks, extra)


def run_cells(cells: Sequence[Cell], options: CellOptions = CellOptions()) -> list[CellOutcome]:
    """A batch of cells in one task (a process-pool job or one Ray task)."""
    return [run_cell(cell, options) for cell in cells]
