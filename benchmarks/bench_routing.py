"""Benchmark of route planning (``study_app.robot.routing``, issue 13 item 2).

A route is planned in the robot's event loop: for every ``go_to`` (the command handler) and
for a re-route round a blocked aisle (inside a 10 Hz control tick). Neither may hold the loop
for a good part of the 100 ms tick. Measured, on this machine:

1. **start-up and first plan**, each in a fresh Python process (median over ``--processes``):
   building the robot's ``Controller`` for the study's store (the map's routing grid is built
   there since issue 13), then its first ``set_goal`` - the ``go_to`` to the top of the left
   aisle that starts every session;
2. **plans of a session's legs**, warm (median over ``--repeats``): each drive of the study
   between aisle ends, with A*'s memo of earlier answers cleared before every plan (what a
   leg costs the first time from a given cell), and the same legs repeated (memo kept: what
   a study's next session costs);
3. **re-route** round a blocked aisle (the planner's way round, inside a tick), memo cleared.

Run: ``.venv/bin/python benchmarks/bench_routing.py [--processes N] [--repeats N] [--json]``.
Run it with another checkout first on ``PYTHONPATH`` to compare (items the older code lacks
are measured the way it plans). Figures depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any

WORLD = "senft2020_store"
LEGS = [
    ("top_of_left_aisle", "bottom_of_left_aisle"),
    ("bottom_of_left_aisle", "top_of_right_aisle"),
    ("top_of_right_aisle", "bottom_of_right_aisle"),
    ("bottom_of_right_aisle", "top_of_left_aisle"),
]
REROUTE = ("top_of_left_aisle", "bottom_of_left_aisle", "left")


def _cold() -> dict[str, float]:
    """Run in a fresh process: the Controller's construction, then its first plan."""
    t0 = time.perf_counter()
    from study_app.robot.controller import Controller
    from study_app.robot.params import RobotParams
    from study_app.robot.types import Condition
    from study_app.robot.world import load_world

    world = load_world(WORLD)
    t1 = time.perf_counter()
    controller = Controller(world=world, params=RobotParams(), condition=Condition())
    t2 = time.perf_counter()
    here = world.place("bottom_of_right_aisle").pose
    controller.set_goal(start=here, goal=world.place("top_of_left_aisle").pose)
    t3 = time.perf_counter()
    return {"import_and_load_s": t1 - t0, "controller_s": t2 - t1, "first_plan_s": t3 - t2}


def _clear_memo(world: Any) -> None:
    for grid in world.__dict__.get("_route_grids", {}).values():
        grid.chains.clear()


def _warm(repeats: int) -> dict[str, float]:
    from study_app.robot.params import RobotParams
    from study_app.robot.routing import plan_route
    from study_app.robot.world import load_world

    world = load_world(WORLD)
    params = RobotParams()
    inflation = params.body.footprint_radius_m + params.planner.route_clearance_m

    def xy(name: str) -> tuple[float, float]:
        pose = world.place(name).pose
        return (pose.x_m, pose.y_m)

    def plan(a: str, b: str, avoid: frozenset[str] = frozenset()) -> float:
        t = time.perf_counter()
        plan_route(world=world, start=xy(a), goal=xy(b), inflation_m=inflation, avoid_aisles=avoid)
        return time.perf_counter() - t

    for a, b in LEGS:  # build every grid and import everything first
        plan(a, b)
    plan(REROUTE[0], REROUTE[1], frozenset({REROUTE[2]}))
    out: dict[str, float] = {}
    fresh: list[float] = []
    repeated: list[float] = []
    reroute: list[float] = []
    for _ in range(repeats):
        for a, b in LEGS:
            _clear_memo(world)
            fresh.append(plan(a, b))
            repeated.append(plan(a, b))
        _clear_memo(world)
        reroute.append(plan(REROUTE[0], REROUTE[1], frozenset({REROUTE[2]})))
    out["leg_plan_median_s"] = statistics.median(fresh)
    out["leg_plan_max_s"] = max(fresh)
    out["leg_plan_repeated_median_s"] = statistics.median(repeated)
    out["reroute_plan_median_s"] = statistics.median(reroute)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--processes", type=int, default=7, help="fresh processes (default 7)")
    parser.add_argument("--repeats", type=int, default=15, help="warm repeats (default 15)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--cold-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.cold_child:
        print(json.dumps(_cold()))
        return 0
    if args.processes < 1 or args.repeats < 1:
        parser.error("--processes and --repeats must be >= 1")
    colds: list[dict[str, float]] = []
    for i in range(args.processes):
        done = subprocess.run(
            [sys.executable, __file__, "--cold-child"],
            capture_output=True,
            text=True,
            check=True,
            env=os.environ,
        )
        colds.append(json.loads(done.stdout.strip().splitlines()[-1]))
        if not args.json:
            print(f"fresh process {i + 1}/{args.processes} done", file=sys.stderr)
    figures: dict[str, float] = {
        f"{key}_median": statistics.median(c[key] for c in colds) for key in colds[0]
    }
    figures.update(_warm(args.repeats))
    figures["load_average_1min"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        for key, value in figures.items():
            unit = " ms" if key.endswith(("_s", "_s_median")) else ""
            shown = value * 1e3 if unit else value
            print(f"{key:36s} {shown:9.2f}{unit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
