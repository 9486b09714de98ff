"""Benchmark of the robot controller and the store simulator (issue 3).

Measures, on this machine:

1. the median time of one 10 Hz tick of planner + navigator (the part that runs on the
   robot), over the ticks of recorded crossings - goal: under 0.5 ms, 0.5% of the 100 ms
   budget;
2. the simulator's real-time factor for whole crossings (simulated seconds per wall-clock
   second, including the pedestrian, the sensing model and the metrics) - goal: at least 500x.

Run: ``.venv/bin/python benchmarks/bench_controller.py [--repeats N] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from study_app.robot.controller import Controller
from study_app.robot.params import RobotParams
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.simulator import simulate_crossing
from study_app.robot.types import Condition
from study_app.robot.world import load_world

CONDITIONS = [
    Condition(rotation=True, slide=True),
    Condition(rotation=True, slide=False),
    Condition(rotation=False, slide=True),
    Condition(rotation=False, slide=False),
]
TICK_GOAL_MS = 0.5
RTF_GOAL = 500.0


def tick_times_ms(world, params: RobotParams, repeats: int) -> list[float]:
    """Replay recorded crossings through a fresh planner + navigator, timing each tick."""
    times: list[float] = []
    for seed in range(repeats):
        for condition in CONDITIONS:
            recorded = simulate_crossing(
                world=world,
                params=params,
                condition=condition,
                pedestrian=PedestrianSpec(speed_mps=1.2, side="left"),
                seed=seed,
            ).samples
            controller = Controller(world=world, params=params, condition=condition)
            controller.set_goal(
                start=recorded[0].robot_pose, goal=world.place("bottom_of_left_aisle").pose
            )
            for sample in recorded:
                if sample.localisation is None:
                    continue
                start = time.perf_counter()
                controller.tick(
                    t_s=sample.t_s,
                    localisation=sample.localisation,
                    odometry=sample.robot_velocity,
                    people=sample.people,
                )
                times.append((time.perf_counter() - start) * 1000.0)
    return times


def real_time_factors(world, params: RobotParams, repeats: int) -> list[float]:
    factors = []
    for seed in range(repeats):
        for condition in CONDITIONS:
            start = time.perf_counter()
            result = simulate_crossing(
                world=world,
                params=params,
                condition=condition,
                pedestrian=PedestrianSpec(speed_mps=1.2, side="left"),
                seed=seed,
            )
            wall = time.perf_counter() - start
            simulated = result.samples[-1].t_s - result.samples[0].t_s + 0.1
            factors.append(simulated / wall)
    return factors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="seeds per condition")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    world = load_world("senft2020_store")
    params = RobotParams()
    simulate_crossing(  # warm up imports and caches
        world=world, params=params, condition=CONDITIONS[0], pedestrian=PedestrianSpec(), seed=0
    )
    ticks = tick_times_ms(world, params, args.repeats)
    factors = real_time_factors(world, params, args.repeats)
    tick_median = statistics.median(ticks)
    rtf_median = statistics.median(factors)
    report = {
        "ticks_timed": len(ticks),
        "tick_median_ms": round(tick_median, 4),
        "tick_p95_ms": round(sorted(ticks)[int(0.95 * (len(ticks) - 1))], 4),
        "tick_share_of_100ms_budget_pct": round(tick_median / 100.0 * 100.0, 3),
        "tick_goal_ms": TICK_GOAL_MS,
        "crossings_simulated": len(factors),
        "real_time_factor_median": round(rtf_median, 1),
        "real_time_factor_min": round(min(factors), 1),
        "real_time_factor_goal": RTF_GOAL,
        "goals_met": tick_median < TICK_GOAL_MS and rtf_median >= RTF_GOAL,
    }
    if args.json:
        print(json.dumps(report))
        return
    for key, value in report.items():
        print(f"{key:34s} {value}")


if __name__ == "__main__":
    main()
