"""Benchmark of ``study-app sweep``'s executors (issue 25).

Runs the same 40 cells - the study's crossing with LiDAR perception, 4 conditions x 2 sides x
5 seeds, each a whole task through the real perception pipeline - on:

1. the serial executor (this process, one cell after another);
2. the local process pool with 2 workers - goal: at least 1.7x the serial speed on this
   2-core machine;
3. Ray (a local instance with 2 CPUs), started once outside the timing: its overhead per
   cell against the local pool, ``(ray_s - local_s) / 40``, and the start-up time of the
   instance on its own.

Each executor runs ``--repeats`` times; the medians are reported, and the ratio of the
medians. The machine is shared with other jobs, so the CPU time of this process and its pool
workers (Ray's workers are not its children: not counted) and the load average are reported
too: with more runnable processes than cores, no pool reaches 2x. "Cells at once" (the cells'
own wall times over the executor's) tells the pool's bookkeeping from the machine's load: ~2
with 2 workers means both were busy all along, and a shortfall in speed is each cell running
slower (its median time is printed), not the pool waiting.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--repeats N] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable, Iterable

from study_app.sweep.cells import CellOutcome
from study_app.sweep.executors import run_local, run_ray, run_serial
from study_app.sweep.spec import Cell, parse_sweep

SWEEP = """
description = "bench: 40 crossings on the LiDAR pipeline"
scenarios = ["crossing"]
seeds = { from = 1, count = 5 }
[axes]
condition = ["rotation=on,slide=on", "rotation=on,slide=off",
             "rotation=off,slide=on", "rotation=off,slide=off"]
"walker.side" = ["left", "right"]
[fixed]
perception = "lidar"
"""
SPEEDUP_GOAL = 1.7
WORKERS = 2


def timed(run: Callable[[], Iterable[CellOutcome]]) -> tuple[float, float, list[CellOutcome]]:
    """Wall and CPU seconds (this process and its finished children) of one executor run."""
    cpu0 = os.times()
    start = time.perf_counter()
    outcomes = list(run())
    wall = time.perf_counter() - start
    cpu1 = os.times()
    cpu = (cpu1.user + cpu1.system + cpu1.children_user + cpu1.children_system) - (
        cpu0.user + cpu0.system + cpu0.children_user + cpu0.children_system
    )
    return wall, cpu, outcomes


def rows(outcomes: list[CellOutcome]) -> dict[str, object]:
    return {o.key: o.row for o in outcomes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs of each executor")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray executor")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    cells: list[Cell] = list(parse_sweep(SWEEP).cells)
    assert len(cells) == 40
    run_serial(cells[:1]).__next__()  # warm up imports and the map cache
    results: dict[str, dict[str, float]] = {}
    reference = None

    def measure(name: str, run: Callable[[], Iterable[CellOutcome]]) -> None:
        nonlocal reference
        walls, cpus, busy = [], [], []
        for _ in range(args.repeats):
            wall, cpu, outcomes = timed(run)
            busy.append(sum(o.wall_s for o in outcomes) / wall)  # cells running at once
            failed = [o.error for o in outcomes if o.error]
            assert not failed, failed
            got = rows(outcomes)
            reference = reference or got
            assert got == reference, f"{name}: rows differ from the serial executor's"
            walls.append(wall)
            cpus.append(cpu)
        results[name] = {
            "wall_s": round(statistics.median(walls), 3),
            "cpu_s": round(statistics.median(cpus), 3),
            "per_cell_ms": round(1000 * statistics.median(walls) / len(cells), 1),
            # the cells' own wall times over the executor's: ~workers when none waits for work
            "cells_running_at_once": round(statistics.median(busy), 2),
            "median_cell_s": round(statistics.median(o.wall_s for o in outcomes), 3),
        }

    measure("serial", lambda: run_serial(cells))
    measure("local", lambda: run_local(cells, workers=WORKERS))
    out: dict[str, object] = {"cells": len(cells), "workers": WORKERS, "executors": results}
    # other jobs' load: with more runnable processes than cores no pool can reach 2x
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    out["cpus"] = os.cpu_count()
    speedup = results["serial"]["wall_s"] / results["local"]["wall_s"]
    out["local_speedup"] = round(speedup, 2)
    out["local_speedup_goal"] = SPEEDUP_GOAL
    out["local_speedup_met"] = speedup >= SPEEDUP_GOAL
    if not args.no_ray:
        import ray

        start = time.perf_counter()
        ray.init(num_cpus=WORKERS, include_dashboard=False, log_to_driver=False)
        out["ray_start_s"] = round(time.perf_counter() - start, 2)
        try:
            measure("ray", lambda: run_ray(cells, address=None, workers=WORKERS))
        finally:
            ray.shutdown()
        overhead = (results["ray"]["wall_s"] - results["local"]["wall_s"]) / len(cells)
        out["ray_overhead_per_cell_ms"] = round(1000 * overhead, 1)
    if args.json:
        print(json.dumps(out))
        return
    print(f"{len(cells)} cells (crossings on the LiDAR pipeline), {args.repeats} runs each")
    for name, figures in results.items():
        print(
            f"  {name:7s} {figures['wall_s']:7.2f} s wall  {figures['cpu_s']:7.2f} s CPU  "
            f"{figures['per_cell_ms']:6.1f} ms per cell  {figures['cells_running_at_once']:.2f} "
            f"cells at once, each {figures['median_cell_s'] * 1000:.0f} ms (median)"
        )
    print(f"load average {out['load_average_1min']} on {out['cpus']} CPUs (other jobs count)")
    verdict = "met" if out["local_speedup_met"] else "NOT met"
    print(
        f"local pool ({WORKERS} workers) / serial: {speedup:.2f}x "
        f"(goal >= {SPEEDUP_GOAL}x: {verdict})"
    )
    if "ray_overhead_per_cell_ms" in out:
        print(
            f"Ray: start-up {out['ray_start_s']} s (once); overhead against the local pool "
            f"{out['ray_overhead_per_cell_ms']} ms per cell"
        )


if __name__ == "__main__":
    main()
