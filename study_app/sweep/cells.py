"""One cell of a sweep -> one simulated run -> one flat row: a pure function of the cell.

:func:`run_cell` never raises for a cell that fails: the outcome carries the error (its
type, message and where it happened) and the sweep goes on. :func:`cell_run` is the
:class:`~study_app.robot.sim.run.SimRun` of a cell - the very run ``study-app simulate``
makes for the same scenario, options and seed, which is why a row equals its ``--json``.
"""

from __future__ import annotations

import functools
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from study_app.robot.metric_rows import Scalar, metric_row, person_rows
from study_app.robot.sim.run import SimRun, scenario_run, simulate
from study_app.robot.sim.scenario import LoadedScenario, Scenario, scenario_world
from study_app.robot.world import World, load_world
from study_app.sweep.spec import Cell, CrossingDocument, validate_document
from study_app.sweep.telemetry import Columns, telemetry_columns

__all__ = ["CellOutcome", "cell_inputs", "cell_run", "run_cell", "run_cells"]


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
    return {"rotation": condition.rotation, "slide": condition.slide, "perception": level}


def run_cell(cell: Cell, telemetry: bool = False) -> CellOutcome:
    """Simulate one cell; a failure becomes an outcome with the error, never an exception."""
    start = time.perf_counter()
    try:
        result = simulate(cell_run(cell))
        report = result.report()
        row, people = metric_row(report), person_rows(report)
        ticks = telemetry_columns(cell.key, result.samples) if telemetry else None
    except Exception as exc:  # a failing cell is a row with its error, the sweep goes on
        frame = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" (at {Path(frame.filename).name}:{frame.lineno})" if frame else ""
        message = f"{type(exc).__name__}: {exc}{where}"
        return CellOutcome(cell.key, None, [], message, time.perf_counter() - start)
    return CellOutcome(cell.key, row, people, None, time.perf_counter() - start, ticks)


def run_cells(cells: Sequence[Cell], telemetry: bool = False) -> list[CellOutcome]:
    """A batch of cells in one task (a process-pool job or one Ray task)."""
    return [run_cell(cell, telemetry) for cell in cells]
