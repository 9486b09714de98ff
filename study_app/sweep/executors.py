"""Where a sweep's cells run: in this process, on a local process pool, or as Ray tasks.

Every executor takes the cells and yields :class:`~study_app.sweep.cells.CellOutcome` as
cells finish (in any order); the caller writes and counts them. Cells go out in batches
(:func:`batches`) so that each job or task carries enough work to dwarf its overhead - a
process-pool job costs a pickle round trip, a Ray task ~10 ms or more on a cluster - while
leaving enough batches to keep every worker busy to the end.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Literal

from study_app.sweep.cells import CellOptions, CellOutcome, run_cell, run_cells
from study_app.sweep.spec import Cell

ExecutorName = Literal["local", "ray", "serial"]
# batches per worker: small enough to balance the load at the end of the sweep, large
# enough that a Ray task runs well above its per-task floor (a crossing is ~0.05-0.5 s)
BATCHES_PER_WORKER = 4
MAX_BATCH = 32

__all__ = [
    "ExecutorError",
    "batches",
    "default_workers",
    "require_ray",
    "run_local",
    "run_ray",
    "run_serial",
]


class ExecutorError(RuntimeError):
    """An executor that cannot start (e.g. Ray not installed); the message says why."""


def default_workers() -> int:
    """The CPUs this process may use (the affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def batches(cells: Sequence[Cell], workers: int) -> list[list[Cell]]:
    """Consecutive cells in batches: about ``BATCHES_PER_WORKER`` per worker, at most
    ``MAX_BATCH`` cells each."""
    if not cells:
        return []
    size = max(1, min(MAX_BATCH, math.ceil(len(cells) / (max(1, workers) * BATCHES_PER_WORKER))))
    return [list(cells[i : i + size]) for i in range(0, len(cells), size)]


def run_serial(
    cells: Sequence[Cell], *, options: CellOptions = CellOptions()
) -> Iterator[CellOutcome]:
    """One after another in this process (debugging, profiling, tiny sweeps)."""
    for cell in cells:
        yield run_cell(cell, options)


def run_local(
    cells: Sequence[Cell], *, workers: int, options: CellOptions = CellOptions()
) -> Iterator[CellOutcome]:
    """A pool of ``workers`` processes on this machine."""
    with ProcessPoolExecutor(max_workers=workers) as pool:
        pending: set[Future[list[CellOutcome]]] = {
            pool.submit(run_cells, batch, options) for batch in batches(cells, workers)
        }
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    try:
                        outcomes = future.result()
                    except BrokenProcessPool:  # a worker died (killed, out of memory)
                        raise ExecutorError(
                            "a worker process died (killed, or out of memory?); the finished "
                            "cells are kept: --resume goes on"
                        ) from None
                    yield from outcomes
        finally:
            for future in pending:  # interrupted: drop what has not started
                future.cancel()


def require_ray() -> Any:
    """The ``ray`` module, or :class:`ExecutorError` naming the extra that brings it."""
    try:
        import ray
    except ImportError:
        raise ExecutorError(
            "the Ray executor needs Ray: install the 'ray' extra "
            "(pip install 'study-app[ray]'), or use --executor local"
        ) from None
    return ray


def run_ray(
    cells: Sequence[Cell],
    *,
    address: str | None,
    workers: int | None,
    options: CellOptions = CellOptions(),
) -> Iterator[CellOutcome]:
    """Ray tasks, one per batch: a local Ray instance (``address`` None) or a cluster.

    ``workers`` caps the CPUs of a local instance; on a cluster the batches are sized to
    its CPUs. Every node needs study-app installed (the same version) - see docs/sweep.md.
    """
    ray = require_ray()
    started_here = not ray.is_initialized()
    if started_here:
        settings: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None and workers is not None:
            settings["num_cpus"] = workers
        try:
            ray.init(address=address, **settings)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = address or "a local instance"
            raise ExecutorError(f"cannot start or reach Ray at {where}: {exc}") from None
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        task = ray.remote(num_cpus=1)(run_cells)
        pending = [task.remote(batch, options) for batch in batches(cells, cpus)]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    outcomes = ray.get(ref)
                except ray.exceptions.RayError as exc:  # a node, not a cell: stop, keep
                    raise ExecutorError(
                        f"a Ray task failed ({type(exc).__name__}); is the same study-app "
                        f"installed on every node? {str(exc).splitlines()[0]}"
                    ) from None
                yield from outcomes
    finally:
        if started_here:
            ray.shutdown()
