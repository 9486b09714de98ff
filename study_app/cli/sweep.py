"""``study-app sweep``: a grid of scenarios x robot parameters x seeds, one row per run."""

from __future__ import annotations

import sys
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from study_app.cli._common import EXIT_FAILURE, fail, print_json

if TYPE_CHECKING:
    from study_app.sweep.spec import Sweep

EXIT_INTERRUPTED = 130


class Executor(StrEnum):
    local = "local"
    ray = "ray"
    serial = "serial"


def sweep(
    file: Path = typer.Argument(
        ...,
        help="The sweep file (TOML): scenarios, seeds, axes, fixed (docs/sweep.md).",
        metavar="FILE",
    ),
    out: Path | None = typer.Option(
        None,
        "--out",
        help="Folder for runs.parquet, people.parquet, manifest.json, plots, summary.md.",
        metavar="DIR",
    ),
    executor: Executor = typer.Option(
        Executor.local,
        "--executor",
        help="'local' = a process pool on this machine; 'ray' = Ray tasks (a local Ray, or "
        "the cluster at --address; needs the 'ray' extra); 'serial' = in this process.",
    ),
    workers: int | None = typer.Option(
        None,
        "--workers",
        min=1,
        help="Processes of the local pool (default: the CPUs this "
        "process may use); with --executor ray and no --address, the local Ray's CPUs.",
    ),
    address: str | None = typer.Option(
        None,
        "--address",
        help="Ray cluster to run on (e.g. ray://head:10001 or 'auto'); only with --executor ray.",
        metavar="ADDR",
    ),
    resume: bool = typer.Option(
        False,
        "--resume",
        help="Continue the sweep in DIR: keep the cells that finished, run "
        "the rest (failed cells again).",
    ),
    telemetry: bool = typer.Option(
        False,
        "--telemetry",
        help="Also write DIR/telemetry.parquet (the robot at every 10 Hz tick: pose, velocity, "
        "command, phase, belief) and DIR/telemetry_people.parquet (every person at every "
        "tick); ~150 rows per crossing.",
    ),
    extra: str | None = typer.Option(
        None,
        "--extra",
        help="A Python function MODULE:FUNCTION that takes each run's SimResult (samples, "
        "metrics, world) in the worker and returns a dict of scalars, written as columns "
        "extra.KEY (its module must be importable on every worker).",
        metavar="MODULE:FUNCTION",
    ),
    summary: bool = typer.Option(
        True,
        "--summary/--no-summary",
        help="Write DIR/plots/ and DIR/summary.md after the tables (default: yes).",
    ),
    dry_run: bool = typer.Option(
        False,
        "--dry-run",
        help="Check the file and list its cells without running any (no --out needed); with "
        "--json every cell's hash, scenario, seed, axis values and the document it runs.",
    ),
    json_out: bool = typer.Option(False, "--json", help="Print what was done as one JSON object."),
    progress: bool | None = typer.Option(
        None,
        "--progress/--no-progress",
        help="Progress bar on stderr (default: when stderr is a terminal).",
    ),
) -> None:
    """Run every cell of a sweep file - each scenario, with every combination of the axes'
    values, for every seed - and write one row per cell.

    Each cell is one `study-app simulate` run (its row equals that run's --json, bit for
    bit); a cell that fails is a row with its error, and the sweep goes on. Writes
    DIR/runs.parquet (one row per cell: its hash, scenario, seed, axes, every metric, error),
    DIR/people.parquet (one row per person of scenario cells), DIR/manifest.json (file
    hash, versions, executor, timings), DIR/plots/AXIS.png (each metric against each axis,
    mean and 95% CI) and DIR/summary.md. Exit 0: every cell ran; 1: some cells failed (their
    rows say why); 2: bad input; 130: interrupted (what finished is kept: --resume).
    """
    from study_app.sweep.executors import ExecutorError, default_workers, require_ray
    from study_app.sweep.runner import run_sweep
    from study_app.sweep.spec import SweepError, load_sweep

    if address is not None and executor is not Executor.ray:
        fail("--address is for --executor ray")
    try:
        loaded = load_sweep(file)
    except SweepError as exc:
        fail(str(exc))
    if dry_run:
        _list_cells(loaded, json_out=json_out)
        return
    if out is None:
        fail("--out DIR is required (the folder for the tables), except with --dry-run")
    if extra is not None:
        from study_app.sweep.cells import resolve_extra

        try:
            resolve_extra(extra)
        except ValueError as exc:
            fail(str(exc))
    count = workers or default_workers()
    if executor is Executor.ray:
        try:
            require_ray()
        except ExecutorError as exc:
            fail(f"--executor ray: {exc}")
    try:
        report = run_sweep(
            loaded,
            out,
            executor=executor.value,
            workers=count,
            address=address,
            resume=resume,
            progress=sys.stderr.isatty() if progress is None else progress,
            telemetry=telemetry,
            extra=extra,
            summary=summary,
        )
    except SweepError as exc:
        fail(str(exc))
    except ExecutorError as exc:
        fail(str(exc), code=EXIT_FAILURE)
    except KeyboardInterrupt:
        fail(
            f"interrupted: the finished cells are kept in {out}; --resume goes on",
            code=EXIT_INTERRUPTED,
        )
    except OSError as exc:
        fail(f"cannot write {out}: {exc}", code=EXIT_FAILURE)
    if json_out:
        print_json(report.to_dict())
    else:
        typer.echo(
            f"{report.cells} cells: ran {report.ran}, kept {report.kept}, failed {report.failed}"
            f" ({report.wall_s:.1f} s)"
        )
        for path in report.files:
            typer.echo(f"wrote {path}")
    if report.failed:
        raise typer.Exit(EXIT_FAILURE)


def _list_cells(loaded: Sweep, *, json_out: bool) -> None:
    spec = loaded.spec
    cells = loaded.cells
    combos = len(cells) // max(1, len(spec.scenarios) * len(spec.seed_list))
    if json_out:
        print_json(
            {
                "cells": [
                    {
                        "cell": c.key,
                        "scenario": c.scenario,
                        "seed": c.seed,
                        "values": dict(c.values),
                        "document": c.document,
                    }
                    for c in cells
                ]
            }
        )
        return
    typer.echo(
        f"{len(cells)} cells = {len(spec.scenarios)} scenario(s) x {combos} axis "
        f"combination(s) x {len(spec.seed_list)} seed(s); nothing run (--dry-run)"
    )
    for cell in cells[:20]:
        typer.echo(f"  {cell.key}  {cell.label()}")
    if len(cells) > 20:
        typer.echo(f"  ... {len(cells) - 20} more (--json lists them all)")


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep)


__all__ = ["EXIT_INTERRUPTED", "register", "sweep"]
