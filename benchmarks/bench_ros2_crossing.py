"""Crossings over ROS 2 (Fast DDS) against the same crossings in-process (issue 13).

Starts ``study-app sim-base --ros2`` and ``study-app robot --ros2`` as two processes on a fresh
ROS_DOMAIN_ID for each cell of a small grid (4 conditions x person sides), runs one task per
cell through the WebSocket link as the app does, and prints the crossing properties next to
those of ``sim.run.simulate`` in one process for the same person; also the ``/cmd_vel`` rate,
and the median time of one tick of the ROS backend's scan perception + control (in process).
Needs the ``[ros2]`` extra. Real time: about 25 s per cell.

Run: ``.venv/bin/python benchmarks/bench_ros2_crossing.py [--sides left,right,same] [--json]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from study_app.robot.params import RobotParams  # noqa: E402
from study_app.robot.sim.pedestrian import PedestrianSpec  # noqa: E402
from study_app.robot.sim.run import SimRun, simulate  # noqa: E402
from study_app.robot.types import Condition, CrossingMetrics  # noqa: E402
from study_app.robot.world import load_world  # noqa: E402

CONDITIONS = [
    Condition.from_switches(rotation=True, slide=True),
    Condition.from_switches(rotation=True, slide=False),
    Condition.from_switches(rotation=False, slide=True),
    Condition.from_switches(rotation=False, slide=False),
]
KEYS = (
    "step_start_distance_m",
    "rotation_start_t_cross_s",
    "heading_at_crossing_deg",
    "rotation_done_before_crossing_s",
    "robot_speed_at_crossing_mps",
    "robot_stopped_s",
    "min_clearance_m",
    "person_waited_s",
    "time_to_goal_s",
    "tracking_lost_s",
)


def dds_cell(condition: Condition, side: str, speed: float) -> tuple[CrossingMetrics, float]:
    from geometry_msgs.msg import Twist

    from tests.ros2._harness import RosGraph
    from tests.ros2.test_crossing_over_dds import run_task

    graph = RosGraph(base_args=["--person-speed", str(speed), "--person-side", side]).start()
    try:
        assert graph.probe is not None
        graph.probe.record(Twist, "/cmd_vel")
        done = asyncio.run(run_task(graph.url, condition))
        commands = graph.probe.messages("/cmd_vel")
        moving = [
            i for i, (_, c) in enumerate(commands) if abs(c.linear.x) + abs(c.linear.y) > 1e-3
        ]
        task = commands[moving[0] : moving[-1] + 1]
        rate_hz = (len(task) - 1) / (task[-1][0] - task[0][0])
        return CrossingMetrics.from_dict(done["metrics"]), rate_hz
    finally:
        graph.stop()


def backend_tick_ms() -> float:
    """Median wall time of Ros2Backend.step (scan perception + planner + navigator)."""
    from study_app.robot.ros2.backend import Ros2Backend
    from study_app.robot.ros2.sim_base import SimulatedBase
    from tests.ros2.test_core import InMemoryIO

    store = load_world("senft2020_store")
    params = RobotParams()
    base = SimulatedBase(
        world=store, params=params, start_pose=store.place("top_of_left_aisle").pose
    )
    io = InMemoryIO(base)
    backend = Ros2Backend(world=store, params=params, io=io, start_pose=base.start_pose)
    backend.set_condition(Condition())
    base.step()  # the base's first scan, for the node's preflight check of the laser
    backend.start_task(aisle="left")
    times = []
    while backend.busy and len(times) < 600:
        scan = io.latest_scan()  # the scan is the base's work, not the controller's
        io.latest_scan = lambda scan=scan: scan  # type: ignore[method-assign]
        t0 = time.perf_counter()
        backend.step()
        times.append((time.perf_counter() - t0) * 1000)
        del io.latest_scan
        base.step()
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sides", default="left,right", help="person sides, comma-separated")
    parser.add_argument("--speed", type=float, default=1.2, help="person speed, m/s")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args()
    store = load_world("senft2020_store")
    rows = []
    for side in args.sides.split(","):
        for condition in CONDITIONS:
            dds, rate = dds_cell(condition, side, args.speed)
            local = simulate(
                SimRun(
                    world=store,
                    condition=condition,
                    walker=PedestrianSpec(speed_mps=args.speed, side=side),
                    seed=0,  # type: ignore[arg-type]
                )
            ).metrics
            rows.append(
                {
                    "condition": condition.label,
                    "side": side,
                    "cmd_vel_hz": round(rate, 2),
                    "dds": {k: getattr(dds, k) for k in KEYS} | {"collision": dds.collision},
                    "in_process": {k: getattr(local, k) for k in KEYS}
                    | {"collision": local.collision},
                }
            )
            if not args.json:
                print(f"{condition.label:>24} {side:>5}  cmd_vel {rate:5.2f} Hz", file=sys.stderr)
    tick = backend_tick_ms()
    if args.json:
        print(json.dumps({"cells": rows, "backend_tick_median_ms": round(tick, 3)}))
        return

    def fmt(v: object) -> str:
        return "-" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))

    header = ["condition", "side", "where", *[k.replace("_", " ") for k in KEYS]]
    print(" | ".join(header))
    for row in rows:
        for where in ("dds", "in_process"):
            print(
                " | ".join(
                    [row["condition"], row["side"], where, *[fmt(row[where][k]) for k in KEYS]]
                )
            )
    print(f"ROS backend tick (scan perception + control), median: {tick:.2f} ms")


if __name__ == "__main__":
    main()
