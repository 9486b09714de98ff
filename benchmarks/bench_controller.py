"""Benchmark of the robot controller and the store simulator (issues 3 and 9).

Measures, on this machine:

1. the median time of one 10 Hz tick of planner + navigator + safety layer (the part that
   runs on the robot), over the ticks of recorded crossings - goal: under 0.5 ms, 0.5% of
   the 100 ms budget;
2. the same with **3 people tracked**: the ticks of a recorded 3-person scenario
   (``three_people``) - goal: under 0.5 ms;
3. the simulator's real-time factor for whole crossings (simulated seconds per wall-clock
   second, and per CPU second of this process, including the pedestrian, the sensing
   model, the base and the metrics);
4. the real-time factor of the 3-person scenario - goal: at least 300x (judged on CPU
   time: on a machine shared with other jobs the wall clock counts their work too).

Run: ``.venv/bin/python benchmarks/bench_controller.py [--repeats N] [--json]``. The figures
depend on the machine's load (the CPU time of this process is reported too).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from study_app.robot.controller import Controller
from study_app.robot.params import RobotParams
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, scenario_run, simulate
from study_app.robot.sim.scenario import load_scenario
from study_app.robot.types import Condition, TelemetrySample
from study_app.robot.world import World, load_world

CONDITIONS = [
    Condition.from_switches(rotation=True, slide=True),
    Condition.from_switches(rotation=True, slide=False),
    Condition.from_switches(rotation=False, slide=True),
    Condition.from_switches(rotation=False, slide=False),
]
TICK_GOAL_MS = 0.5
RTF_GOAL = 300.0


def replay_ms(
    world: World, params: RobotParams, condition: Condition, recorded: list[TelemetrySample]
) -> list[float]:
    """Replay recorded ticks through a fresh controller, timing each tick."""
    controller = Controller(world=world, params=params, condition=condition)
    controller.set_goal(start=recorded[0].robot_pose, goal=world.place("bottom_of_left_aisle").pose)
    times: list[float] = []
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="seeds per condition")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--perception",
        choices=("model", "lidar", "ground_truth"),
        default="model",
        help="the simulated sensing (default model, as the issue-3 figures; lidar runs the "
        "scan pipeline)",
    )
    args = parser.parse_args()
    world = load_world("senft2020_store")
    params = RobotParams()
    simulate(
        SimRun(  # warm up imports and caches
            world=world,
            params=params,
            condition=CONDITIONS[0],
            walker=PedestrianSpec(),
            seed=0,
            perception=args.perception,
        )
    )
    cpu0 = time.process_time()
    ticks: list[float] = []
    factors: list[float] = []
    cpu_factors: list[float] = []
    cpu_factors3: list[float] = []
    for seed in range(args.repeats):
        for condition in CONDITIONS:
            start = time.perf_counter()
            cpu_start = time.process_time()
            result = simulate(
                SimRun(
                    world=world,
                    params=params,
                    condition=condition,
                    walker=PedestrianSpec(speed_mps=1.2, side="left"),
                    seed=seed,
                    perception=args.perception,
                )
            )
            wall = time.perf_counter() - start
            cpu_run = max(time.process_time() - cpu_start, 1e-6)
            simulated = result.samples[-1].t_s - result.samples[0].t_s + 0.1
            factors.append(simulated / wall)
            cpu_factors.append(simulated / cpu_run)
            ticks += replay_ms(world, params, condition, result.samples)
    loaded = load_scenario("three_people")
    ticks3: list[float] = []
    factors3: list[float] = []
    tracked3 = 0
    for seed in range(args.repeats):
        for rotation, slide in (("on", "on"), ("on", "off"), ("off", "on"), ("off", "off")):
            scenario = loaded.scenario.model_copy(
                update={
                    "seed": seed,
                    "rotation": rotation,
                    "slide": slide,
                    "perception": args.perception,
                }
            )
            start = time.perf_counter()
            cpu_start = time.process_time()
            result = simulate(scenario_run(scenario, world=world))  # the map loaded once, as above
            wall = time.perf_counter() - start
            cpu_run = max(time.process_time() - cpu_start, 1e-6)
            simulated = result.samples[-1].t_s - result.samples[0].t_s + 0.1
            factors3.append(simulated / wall)
            cpu_factors3.append(simulated / cpu_run)
            three = [s for s in result.samples if len(s.people) >= 3]
            tracked3 += len(three)
            all_ticks = replay_ms(world, params, scenario.condition, result.samples)
            # keep the ticks with all three people tracked
            kept = [
                t
                for t, s in zip(
                    all_ticks,
                    [s for s in result.samples if s.localisation is not None],
                    strict=False,
                )
                if len(s.people) >= 3
            ]
            ticks3 += kept
    cpu = time.process_time() - cpu0
    tick_median = statistics.median(ticks)
    tick3_median = statistics.median(ticks3) if ticks3 else float("nan")
    rtf3 = statistics.median(factors3)
    report = {
        "perception": args.perception,
        "ticks_timed": len(ticks),
        "tick_median_ms": round(tick_median, 4),
        "tick_p95_ms": round(sorted(ticks)[int(0.95 * (len(ticks) - 1))], 4),
        "ticks_timed_3_people": len(ticks3),
        "tick_median_3_people_ms": round(tick3_median, 4),
        "tick_p95_3_people_ms": round(sorted(ticks3)[int(0.95 * (len(ticks3) - 1))], 4)
        if ticks3
        else None,
        "tick_goal_ms": TICK_GOAL_MS,
        "crossings_simulated": len(factors),
        "real_time_factor_median": round(statistics.median(factors), 1),
        "real_time_factor_min": round(min(factors), 1),
        "scenarios_simulated_3_people": len(factors3),
        "real_time_factor_3_people_median": round(rtf3, 1),
        "real_time_factor_3_people_min": round(min(factors3), 1),
        "real_time_factor_cpu_median": round(statistics.median(cpu_factors), 1),
        "real_time_factor_3_people_cpu_median": round(statistics.median(cpu_factors3), 1),
        "real_time_factor_goal": RTF_GOAL,
        "cpu_s": round(cpu, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        # on a shared machine the wall clock counts other jobs: the goal is judged on the
        # process's CPU time (simulated seconds per CPU second)
        "goals_met": tick3_median < TICK_GOAL_MS
        and tick_median < TICK_GOAL_MS
        and statistics.median(cpu_factors3) >= RTF_GOAL,
    }
    if args.json:
        print(json.dumps(report))
        return
    for key, value in report.items():
        print(f"{key:36s} {value}")


if __name__ == "__main__":
    main()
