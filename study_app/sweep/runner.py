"""Run a sweep into an output folder: pick the executor, count, checkpoint, summarise."""

from __future__ import annotations

import importlib.metadata
import platform
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from study_app.sweep.cells import CellOptions, CellOutcome
from study_app.sweep.executors import ExecutorName, batches, run_local, run_ray, run_serial
from study_app.sweep.spec import Sweep
from study_app.sweep.store import (
    PEOPLE,
    RUNS,
    TELEMETRY,
    TELEMETRY_PEOPLE,
    OutputFolder,
    SweepTables,
)

__all__ = ["SweepProgress", "SweepReport", "run_sweep"]


class SweepProgress:
    """One line on stderr, redrawn: cells done of all, failures, time spent and left."""

    def __init__(self, *, total: int, enabled: bool, width: int = 28) -> None:
        self.total = total
        self.enabled = enabled
        self.width = width
        self.done = 0
        self.failed = 0
        self._start = time.monotonic()
        self._last = 0.0

    @staticmethod
    def _clock(seconds: float) -> str:
        seconds = int(round(seconds))
        return f"{seconds // 60}m{seconds % 60:02d}s"

    def line(self) -> str:
        spent = time.monotonic() - self._start
        share = self.done / max(self.total, 1)
        filled = int(self.width * share)
        left = spent / self.done * (self.total - self.done) if self.done else None
        return (
            f"sweep  [{'#' * filled}{'-' * (self.width - filled)}] {self.done}/{self.total} "
            f"cells  {self.failed} failed  {self._clock(spent)} spent  "
            + (f"~{self._clock(left)} left" if left is not None else "")
        )

    def update(self, outcome: CellOutcome) -> None:
        self.done += 1
        self.failed += outcome.error is not None
        now = time.monotonic()
        if self.enabled and (self.done == self.total or now - self._last > 0.2):
            self._last = now
            sys.stderr.write("\r" + self.line().ljust(self.width + 70))
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


@dataclass(frozen=True)
class SweepReport:
    """What a finished sweep did (``--json`` prints it)."""

    out: Path
    cells: int
    ran: int
    kept: int
    failed: int
    wall_s: float
    files: tuple[Path, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "out": str(self.out),
            "cells": self.cells,
            "ran": self.ran,
            "kept": self.kept,
            "failed": self.failed,
            "wall_s": round(self.wall_s, 3),
            "files": [str(p) for p in self.files],
        }


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def _outcomes(
    executor: ExecutorName,
    cells: list[Any],
    *,
    workers: int,
    address: str | None,
    options: CellOptions,
) -> Iterator[CellOutcome]:
    if executor == "serial":
        return run_serial(cells, options=options)
    if executor == "ray":
        return run_ray(cells, address=address, workers=workers, options=options)
    return run_local(cells, workers=workers, options=options)


def run_sweep(
    sweep: Sweep,
    out: Path,
    *,
    executor: ExecutorName = "local",
    workers: int,
    address: str | None = None,
    resume: bool = False,
    progress: bool = False,
    telemetry: bool = False,
    extra: str | None = None,
    summary: bool = True,
) -> SweepReport:
    """Run every cell not already finished in ``out``; write the tables, manifest, summary.

    ``extra``: ``"module:function"`` adding columns ``extra.<key>`` to each row
    (:class:`~study_app.sweep.cells.CellOptions`). ``summary``: also the plots and
    summary.md. Interrupted (Ctrl-C), what finished is flushed to the checkpoint first, so
    ``resume`` goes on from there.
    :class:`~study_app.sweep.spec.SweepError` for an ``out`` that holds an earlier sweep
    without ``resume``; ``ExecutorError`` for an executor that cannot start.
    """
    started = time.monotonic()
    started_utc = datetime.now(UTC)
    tables = SweepTables(sweep)
    folder = OutputFolder(out, tables, telemetry=telemetry)
    finished = folder.prepare(resume=resume)
    todo = [cell for cell in sweep.cells if cell.key not in finished]
    by_key = {cell.key: cell for cell in todo}
    bar = SweepProgress(total=len(todo), enabled=progress)
    cell_s = 0.0
    try:
        if todo:
            outcomes = _outcomes(
                executor,
                todo,
                workers=workers,
                address=address,
                options=CellOptions(telemetry=telemetry, extra=extra),
            )
            for outcome in outcomes:
                folder.add(by_key[outcome.key], outcome)
                cell_s += outcome.wall_s
                bar.update(outcome)
    except BaseException:
        bar.close()
        folder.flush()
        raise
    bar.close()
    wall_s = time.monotonic() - started
    failed = sum(1 for row in folder.runs if row["error"] is not None)
    spec = sweep.spec
    manifest = {
        "sweep_file": sweep.source,
        "sweep_sha256": sweep.text_sha256,
        "description": spec.description,
        "scenarios": list(spec.scenarios),
        "axes": {k: list(v) for k, v in spec.axes.items()},
        "fixed": dict(spec.fixed),
        "seeds": list(spec.seed_list),
        "cells": len(sweep.cells),
        "ran": len(todo),
        "kept_from_earlier_run": folder.kept,
        "failed": failed,
        "executor": executor,
        "extra": extra,
        "workers": workers,
        "address": address,
        # a cluster sizes its batches to its own CPUs (unknown here)
        "batches": (
            len(todo)
            if executor == "serial"
            else None
            if executor == "ray" and address is not None
            else len(batches(todo, workers))
        ),
        "started_utc": started_utc.isoformat(timespec="seconds"),
        "finished_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "wall_s": round(wall_s, 3),
        "cell_s_total": round(cell_s, 3),
        "cell_s_mean": round(cell_s / len(todo), 4) if todo else None,
        "versions": {
            "study-app": _version("study-app"),
            "python": platform.python_version(),
            "numpy": _version("numpy"),
            "pydantic": _version("pydantic"),
            "pyarrow": _version("pyarrow"),
            "ray": _version("ray") if executor == "ray" else None,
        },
        "platform": platform.platform(),
        "tables": {"runs": RUNS, "people": PEOPLE}
        | ({"telemetry": TELEMETRY, "telemetry_people": TELEMETRY_PEOPLE} if telemetry else {}),
    }
    folder.finish(manifest)
    tables_written = [out / RUNS, out / PEOPLE]
    if telemetry:
        tables_written += [out / TELEMETRY, out / TELEMETRY_PEOPLE]
    report = SweepReport(
        out,
        len(sweep.cells),
        len(todo),
        folder.kept,
        failed,
        wall_s,
        (*tables_written, out / "manifest.json"),
    )
    if not summary:
        return report
    import pandas as pd

    from study_app.sweep.summary import write_summary

    runs = pd.read_parquet(out / RUNS)
    header = [
        f"Sweep file `{sweep.source}` ({spec.description or 'no description'}): "
        f"{len(sweep.cells)} cells = {len(spec.scenarios)} scenario(s) x "
        f"{len(sweep.cells) // max(1, len(spec.scenarios) * len(spec.seed_list))} axis "
        f"combination(s) x {len(spec.seed_list)} seed(s).",
        f"Ran {len(todo)} on the {executor} executor ({workers} workers) in {wall_s:.1f} s"
        + (f", kept {folder.kept} from an earlier run" if folder.kept else "")
        + f"; {failed} failed.",
    ]
    written = write_summary(out, runs, axes=dict(spec.axes), header=header)
    return replace(report, files=(*report.files, *written))
