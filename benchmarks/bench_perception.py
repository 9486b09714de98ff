"""Benchmark of the LiDAR perception pipeline (issue 12).

Measures, on this machine:

1. the median time of one localisation update (Monte Carlo localisation, a fixed 500
   particles, ``mcl_beams`` = 60 of the 720 beams, evenly subsampled - see
   ``docs/perception.md`` for why more beams add time, not accuracy) and of one people-tracking
   update (background subtraction of all 720 returns, clustering, Kalman tracks), replaying
   the scans and odometry recorded in simulated crossings - goal: both together under 5 ms;
2. the real-time factor of whole crossings with ``perception="lidar"`` (simulated seconds per
   wall-clock second: ray-cast LiDAR, odometry, the pipeline, controller, pedestrian,
   metrics) - goal: at least 50x; the ``model`` level's factor for comparison.

Run: ``.venv/bin/python benchmarks/bench_perception.py [--repeats N] [--json]``. The load
average is printed with the figures: the machine is shared, so read them against it.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from typing import Any

from study_app.robot.params import PerceptionParams, RobotParams
from study_app.robot.perception import LaserScan, LidarPerception, OdometryDelta
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.sim.simulator import StoreSimulation
from study_app.robot.types import Condition, Pose
from study_app.robot.world import World, load_world

UPDATE_GOAL_MS = 5.0
RTF_GOAL = 50.0
CONDITIONS = [
    Condition.from_switches(rotation=True, slide=True),
    Condition.from_switches(rotation=True, slide=False),
    Condition.from_switches(rotation=False, slide=True),
    Condition.from_switches(rotation=False, slide=False),
]


def record_crossing(
    world: World, seed: int, condition: Condition
) -> tuple[Pose, list[tuple[LaserScan | None, OdometryDelta, float]]]:
    """Scans and odometry increments the pipeline got in one simulated crossing."""
    sim = StoreSimulation(world=world, seed=seed, perception="lidar")
    sim.place_robot("top_of_left_aisle")
    sim.set_condition(condition)
    start = sim.robot_pose
    assert sim.lidar is not None
    pipeline = sim.lidar.perception
    original = pipeline.update
    recorded: list[tuple[LaserScan | None, OdometryDelta, float]] = []

    def spy(scan: LaserScan | None, odom: OdometryDelta, t_s: float, **kwargs: Any) -> Any:
        recorded.append((scan, odom, t_s))
        return original(scan, odom, t_s, **kwargs)

    pipeline.update = spy  # type: ignore[method-assign]
    sim.start_task(aisle="left", pedestrian=PedestrianSpec(speed_mps=1.2, side="left"))
    sim.run_task()
    return start, recorded


def update_times_ms(world: World, repeats: int) -> tuple[list[float], list[float]]:
    """Replay recorded crossings through a fresh pipeline with 500 fixed particles."""
    params = PerceptionParams(mcl_kld=False, mcl_particles=500)
    loc_ms: list[float] = []
    track_ms: list[float] = []
    for seed in range(repeats):
        for condition in CONDITIONS:
            start, recorded = record_crossing(world, seed, condition)
            pipeline = LidarPerception.for_world(world, params=params, seed=seed)
            pipeline.set_pose(start)
            for scan, odom, t_s in recorded:
                if scan is None:
                    continue
                t0 = time.perf_counter()
                estimate = pipeline.mcl.update(scan=scan, odom=odom)
                t1 = time.perf_counter()
                pipeline.tracker.update(
                    scan=scan,
                    sensor=pipeline.mount.sensor_pose(estimate.pose),
                    field=pipeline.field,
                    t_s=t_s,
                )
                t2 = time.perf_counter()
                loc_ms.append((t1 - t0) * 1000)
                track_ms.append((t2 - t1) * 1000)
    return loc_ms, track_ms


def real_time_factors(
    world: World, repeats: int, perception: str
) -> tuple[list[float], list[float]]:
    """Per crossing: simulated s per wall-clock s, and per s of this process's CPU time (on
    a shared machine the second is what one free core would give)."""
    factors, cpu_factors = [], []
    for seed in range(repeats):
        for condition in CONDITIONS:
            t0 = time.perf_counter()
            c0 = time.process_time()
            result = simulate(
                SimRun(
                    world=world,
                    params=RobotParams(),
                    condition=condition,
                    walker=PedestrianSpec(speed_mps=1.2, side="left"),
                    seed=seed,
                    perception=perception,  # type: ignore[arg-type]
                )
            )
            wall = time.perf_counter() - t0
            cpu = time.process_time() - c0
            simulated = result.samples[-1].t_s - result.samples[0].t_s
            factors.append(simulated / wall)
            cpu_factors.append(simulated / cpu)
    return factors, cpu_factors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="seeds per condition")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    world = load_world("senft2020_store")
    load_before = os.getloadavg()[0]
    loc_ms, track_ms = update_times_ms(world, args.repeats)
    lidar_rtf, lidar_cpu_rtf = real_time_factors(world, args.repeats, "lidar")
    model_rtf, model_cpu_rtf = real_time_factors(world, args.repeats, "model")
    loc = statistics.median(loc_ms)
    track = statistics.median(track_ms)
    result = {
        "localisation_update_median_ms": round(loc, 3),
        "localisation_update_p95_ms": round(sorted(loc_ms)[int(0.95 * len(loc_ms))], 3),
        "tracking_update_median_ms": round(track, 3),
        "tracking_update_p95_ms": round(sorted(track_ms)[int(0.95 * len(track_ms))], 3),
        "perception_update_median_ms": round(loc + track, 3),
        "update_goal_ms": UPDATE_GOAL_MS,
        "updates_timed": len(loc_ms),
        "lidar_crossing_rtf_median": round(statistics.median(lidar_rtf), 1),
        "lidar_crossing_rtf_min": round(min(lidar_rtf), 1),
        "lidar_crossing_cpu_rtf_median": round(statistics.median(lidar_cpu_rtf), 1),
        "model_crossing_rtf_median": round(statistics.median(model_rtf), 1),
        "model_crossing_cpu_rtf_median": round(statistics.median(model_cpu_rtf), 1),
        "rtf_goal": RTF_GOAL,
        "crossings": len(lidar_rtf),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(result))
        return
    ok_update = "meets" if loc + track < UPDATE_GOAL_MS else "MISSES"
    ok_rtf = "meets" if result["lidar_crossing_rtf_median"] >= RTF_GOAL else "MISSES"
    print(
        f"localisation update (500 particles, 60 beams): median {loc:.3f} ms, "
        f"p95 {result['localisation_update_p95_ms']} ms"
    )
    print(
        f"tracking update (720 returns): median {track:.3f} ms, "
        f"p95 {result['tracking_update_p95_ms']} ms"
    )
    print(f"together: {loc + track:.3f} ms ({ok_update} the {UPDATE_GOAL_MS} ms goal)")
    print(
        f"whole crossings, lidar: median {result['lidar_crossing_rtf_median']}x real time "
        f"(min {result['lidar_crossing_rtf_min']}x; {ok_rtf} the {RTF_GOAL:.0f}x goal); "
        f"model: {result['model_crossing_rtf_median']}x"
    )
    print(
        f"per second of CPU time: lidar {result['lidar_crossing_cpu_rtf_median']}x, "
        f"model {result['model_crossing_cpu_rtf_median']}x"
    )
    print(f"load average {result['load_average_1min']} on {result['cpus']} CPUs")


if __name__ == "__main__":
    main()
