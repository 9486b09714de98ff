"""A sweep's output folder: runs.parquet, people.parquet, manifest.json, and checkpoints.

``runs.parquet`` has one row per cell: ``cell`` (its hash), ``scenario``, ``seed``, one
column per axis (named by its key; ``condition``, ``rotation``, ``slide`` and ``perception``
are also metric columns, filled even for a failing cell), every column of
:data:`~study_app.robot.metric_rows.RUN_COLUMNS`, then ``error`` (``None`` for a run that
finished) and ``wall_s`` (the cell's time). ``people.parquet``: one row per person of a
scenario cell (``cell``, ``scenario``, ``seed``, the axes, then ``PERSON_COLUMNS``).

While a sweep runs, finished cells are flushed to ``DIR/.checkpoint/`` every
``FLUSH_EVERY`` cells or ``FLUSH_S`` seconds, so an interrupted sweep loses little; the final
tables are written to temporary files and renamed into place, then the checkpoints go.
``--resume`` keeps the rows of cells that finished (from the tables and the checkpoints)
and runs the rest again, failed cells included.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute
import pyarrow.parquet as pq

from study_app.robot.metric_rows import PERSON_COLUMNS, RUN_COLUMNS, Column, Scalar
from study_app.sweep.cells import EXTRA_PREFIX, CellOutcome, cell_inputs
from study_app.sweep.spec import REPORTED_INPUTS, Cell, Sweep, SweepError
from study_app.sweep.telemetry import PEOPLE_COLUMNS as TELEMETRY_PEOPLE_COLUMNS
from study_app.sweep.telemetry import ROBOT_COLUMNS, Columns

RUNS = "runs.parquet"
PEOPLE = "people.parquet"
TELEMETRY = "telemetry.parquet"
TELEMETRY_PEOPLE = "telemetry_people.parquet"
MANIFEST = "manifest.json"
CHECKPOINT = ".checkpoint"
FLUSH_EVERY = 50
FLUSH_S = 30.0
IDENTITY = ("cell", "scenario", "seed")
TRAILER = ("error", "wall_s")

_ARROW = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string()}

__all__ = ["OutputFolder", "SweepTables", "axis_columns"]


def axis_columns(sweep: Sweep) -> tuple[Column, ...]:
    """One column per axis, typed by its values; axes the metrics report add none."""
    metric_names = {c.name for c in RUN_COLUMNS}
    columns = []
    for key, values in sweep.spec.axes.items():
        if key in REPORTED_INPUTS:
            continue
        if key in ("rotation", "slide"):
            raise SweepError(f"axes.{key}: sweep the condition as 'condition' (see docs/sweep.md)")
        if key in metric_names or key in IDENTITY or key in TRAILER:
            raise SweepError(f"axes.{key}: has the name of an output column; give its full key")
        if all(isinstance(v, bool) for v in values):
            kind = "bool"
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            kind = "int"
        elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            kind = "float"
        else:
            kind = "str"
        columns.append(Column(key, kind))  # type: ignore[arg-type]
    return tuple(columns)


def _schema(columns: Iterable[Column]) -> pa.Schema:
    return pa.schema([pa.field(c.name, _ARROW[c.kind]) for c in columns])


@dataclass
class SweepTables:
    """The schemas of a sweep's two tables and how a cell's outcome becomes their rows."""

    sweep: Sweep
    axes: tuple[Column, ...] = ()
    runs_schema: pa.Schema = field(init=False)
    people_schema: pa.Schema = field(init=False)

    def __post_init__(self) -> None:
        self.axes = axis_columns(self.sweep)
        identity = (Column("cell", "str"), Column("scenario", "str"), Column("seed", "int"))
        trailer = (Column("error", "str"), Column("wall_s", "float"))
        self.runs_schema = _schema((*identity, *self.axes, *RUN_COLUMNS, *trailer))
        self.people_schema = _schema((*identity, *self.axes, *PERSON_COLUMNS))

    def _identity(self, cell: Cell) -> dict[str, Scalar]:
        values = dict(cell.values)
        out: dict[str, Scalar] = {"cell": cell.key, "scenario": cell.scenario, "seed": cell.seed}
        for column in self.axes:
            value = values[column.name]
            out[column.name] = float(value) if column.kind == "float" else value
        return out

    def run_row(self, cell: Cell, outcome: CellOutcome) -> dict[str, Scalar]:
        row = self._identity(cell)
        if outcome.row is not None:
            row.update(outcome.row)
        else:
            row.update({c.name: None for c in RUN_COLUMNS})
            row.update(cell_inputs(cell))
        row["error"] = outcome.error
        row["wall_s"] = outcome.wall_s
        row.update(outcome.extra or {})
        return row

    def people_rows(self, cell: Cell, outcome: CellOutcome) -> list[dict[str, Scalar]]:
        identity = self._identity(cell)
        return [{**identity, **person} for person in outcome.people]


def _read_rows(path: Path, schema: pa.Schema) -> list[dict[str, Any]]:
    """Rows of an earlier table, in today's columns (a column added since reads as None),
    with their ``extra.*`` columns."""
    table = pq.read_table(path)
    extras = [n for n in table.column_names if n.startswith(EXTRA_PREFIX)]
    names = set(table.column_names)
    rows = table.to_pylist()
    wanted = [*schema.names, *extras]
    return [{n: row.get(n) if n in names else None for n in wanted} for row in rows]


def _table(rows: Sequence[Mapping[str, Any]], schema: pa.Schema) -> pa.Table:
    """The rows in ``schema``, then any ``extra.*`` columns, typed by their values."""
    extras = list(dict.fromkeys(k for row in rows for k in row if k.startswith(EXTRA_PREFIX)))
    fields = list(schema)
    for name in extras:
        kind = pa.array([row.get(name) for row in rows]).type
        fields.append(pa.field(name, pa.string() if pa.types.is_null(kind) else kind))
    return pa.Table.from_pylist(list(rows), schema=pa.schema(fields))


def _write_atomic(rows: Sequence[Mapping[str, Any]], schema: pa.Schema, path: Path) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    pq.write_table(_table(rows, schema), temporary)
    os.replace(temporary, path)


class _Telemetry:
    """One telemetry table: Arrow tables kept from earlier, columns still to flush, parts.

    Unlike the small run tables, telemetry (~150 rows per crossing) is never rewritten: each
    flush adds a part file of the cells since the last one, and the end joins the parts."""

    def __init__(self, name: str, columns: Sequence[Column], checkpoint: Path) -> None:
        self.name = name
        self.schema = _schema(columns)
        self.checkpoint = checkpoint
        self.kept: list[pa.Table] = []
        self.pending: Columns = {n: [] for n in self.schema.names}
        self.parts: list[Path] = []

    def part_paths(self) -> list[Path]:
        return sorted(self.checkpoint.glob(f"{self.name}-*.parquet"))

    def keep(self, folder: Path, cells: set[str]) -> None:
        """From an earlier run: the final table and the parts, rows of ``cells`` only."""
        sources = [folder / f"{self.name}.parquet", *self.part_paths()]
        for path in sources:
            if path.exists():
                table = pq.read_table(path)
                mask = pa.compute.is_in(table["cell"], value_set=pa.array(sorted(cells)))
                self.kept.append(table.filter(mask).select(self.schema.names).cast(self.schema))

    def add(self, columns: Columns) -> None:
        for name, values in columns.items():
            self.pending[name].extend(values)

    def flush(self, number: int) -> None:
        if not self.pending["cell"]:
            return
        path = self.checkpoint / f"{self.name}-{number:05d}.parquet"
        temporary = path.with_name(f".{path.name}.tmp")
        pq.write_table(pa.Table.from_pydict(self.pending, schema=self.schema), temporary)
        os.replace(temporary, path)
        self.kept.append(pq.read_table(path))
        self.pending = {n: [] for n in self.schema.names}

    def write(self, path: Path, order: Mapping[str, int]) -> None:
        tables = [*self.kept, pa.Table.from_pydict(self.pending, schema=self.schema)]
        table = pa.concat_tables(tables)
        rank = pa.array([order[c] for c in table["cell"].to_pylist()], type=pa.int64())
        table = table.append_column("_order", rank).sort_by(
            [("_order", "ascending"), ("t_s", "ascending")]
        )
        temporary = path.with_name(f".{path.name}.tmp")
        pq.write_table(table.drop_columns(["_order"]), temporary)
        os.replace(temporary, path)


class OutputFolder:
    """``--out DIR``: what an earlier run left there, checkpoints, the final tables.

    ``telemetry``: also the robot's and the people's telemetry of every cell it runs."""

    def __init__(self, path: Path, tables: SweepTables, *, telemetry: bool = False) -> None:
        self.path = path
        self.tables = tables
        self.telemetry = telemetry
        checkpoint = path / CHECKPOINT
        self._ticks = _Telemetry(TELEMETRY.removesuffix(".parquet"), ROBOT_COLUMNS, checkpoint)
        self._people_ticks = _Telemetry(
            TELEMETRY_PEOPLE.removesuffix(".parquet"), TELEMETRY_PEOPLE_COLUMNS, checkpoint
        )
        self._checkpoint = path / CHECKPOINT
        self._runs: list[dict[str, Any]] = []
        self._people: list[dict[str, Any]] = []
        self._flushed_at = time.monotonic()
        self._parts = 0
        self._since_flush = 0
        self.kept = 0

    def has_output(self) -> bool:
        return (self.path / RUNS).exists() or self._checkpoint.exists()

    def prepare(self, *, resume: bool) -> set[str]:
        """Create the folder; with ``resume``, keep what finished and return those cells."""
        # number new checkpoint parts after any an interrupted run left (never overwrite)
        self._parts = max(
            (int(p.stem.rsplit("-", 1)[-1]) for p in self._checkpoint.glob("*-*.parquet")),
            default=0,
        )
        if self.has_output() and not resume:
            raise SweepError(
                f"{self.path} already holds a sweep's output: add --resume to continue it, "
                "or choose another --out"
            )
        self.path.mkdir(parents=True, exist_ok=True)
        if not resume:
            return set()
        wanted = {cell.key for cell in self.tables.sweep.cells}
        runs: dict[str, dict[str, Any]] = {}
        people: dict[str, list[dict[str, Any]]] = {}
        sources = [(self.path / RUNS, self.path / PEOPLE)]
        sources += [
            (part, part.with_name(part.name.replace("runs-", "people-")))
            for part in sorted(self._checkpoint.glob("runs-*.parquet"))
        ]
        for runs_path, people_path in sources:
            if not runs_path.exists():
                continue
            for row in _read_rows(runs_path, self.tables.runs_schema):
                if row["cell"] in wanted and row["error"] is None:
                    runs[row["cell"]] = row
                    people[row["cell"]] = []
            if people_path.exists():
                for row in _read_rows(people_path, self.tables.people_schema):
                    if row["cell"] in runs and row["cell"] in people:
                        people[row["cell"]].append(row)
        self._runs = list(runs.values())
        self._people = [row for key in runs for row in people[key]]
        self.kept = len(self._runs)
        if self.telemetry:
            for table in (self._ticks, self._people_ticks):
                table.keep(self.path, set(runs))
        return set(runs)

    def add(self, cell: Cell, outcome: CellOutcome) -> None:
        self._runs.append(self.tables.run_row(cell, outcome))
        self._people.extend(self.tables.people_rows(cell, outcome))
        if self.telemetry and outcome.telemetry is not None:
            robot, people = outcome.telemetry
            self._ticks.add(robot)
            self._people_ticks.add(people)
        self._since_flush += 1
        if self._since_flush >= FLUSH_EVERY or time.monotonic() - self._flushed_at > FLUSH_S:
            self.flush()

    def flush(self) -> None:
        """Everything so far to a checkpoint (replacing the previous one)."""
        if not self._runs:
            return
        self._checkpoint.mkdir(exist_ok=True)
        self._parts += 1
        runs = self._checkpoint / f"runs-{self._parts:05d}.parquet"
        people = self._checkpoint / f"people-{self._parts:05d}.parquet"
        _write_atomic(self._people, self.tables.people_schema, people)
        _write_atomic(self._runs, self.tables.runs_schema, runs)
        for pattern in ("runs-*.parquet", "people-*.parquet"):
            for old in self._checkpoint.glob(pattern):
                if old not in (runs, people):
                    old.unlink()
        if self.telemetry:  # parts after the run tables: a part's cells are in them
            self._ticks.flush(self._parts)
            self._people_ticks.flush(self._parts)
        self._flushed_at = time.monotonic()
        self._since_flush = 0

    def finish(self, manifest: Mapping[str, Any]) -> None:
        """The final tables in the sweep's cell order, the manifest; checkpoints removed."""
        order = {cell.key: i for i, cell in enumerate(self.tables.sweep.cells)}
        runs = sorted(self._runs, key=lambda r: order[r["cell"]])
        people = sorted(self._people, key=lambda r: (order[r["cell"]], r["index"]))
        _write_atomic(people, self.tables.people_schema, self.path / PEOPLE)
        _write_atomic(runs, self.tables.runs_schema, self.path / RUNS)
        if self.telemetry:
            self._ticks.write(self.path / TELEMETRY, order)
            self._people_ticks.write(self.path / TELEMETRY_PEOPLE, order)
        temporary = self.path / f".{MANIFEST}.tmp"
        temporary.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
        os.replace(temporary, self.path / MANIFEST)
        shutil.rmtree(self._checkpoint, ignore_errors=True)

    @property
    def runs(self) -> list[dict[str, Any]]:
        return self._runs
