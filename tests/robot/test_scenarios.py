"""Scenarios beyond the scripted crossing (issue 9): single runs looked at closely.

The grid of every situation in all four conditions and several seeds is a sweep file
(tests/sweeps/scenarios.toml; the situations are the files in tests/sweeps/scenarios/),
checked cell by cell by tests/sweep/test_project_grids.py. Invariants: nobody is touched, no
wall is touched, everybody who walks towards or overtakes the robot gets past, and the robot
reaches its goal or reports ``blocked`` with a reason - never a silent timeout.
"""

from __future__ import annotations

from pathlib import Path

from study_app.robot.params import RobotParams
from study_app.robot.sim.run import SimResult, scenario_run, simulate
from study_app.robot.sim.scenario import Scenario, ScenarioPerson, load_scenario

CONDITIONS = [("on", "on"), ("on", "off"), ("off", "on"), ("off", "off")]


def person(**kwargs) -> ScenarioPerson:
    return ScenarioPerson.model_validate(kwargs)


SITUATIONS = Path(__file__).resolve().parents[1] / "sweeps" / "scenarios"


def run(situation: str, rotation: str, slide: str, seed: int) -> SimResult:
    """One situation of the scenario suite (its file in tests/sweeps/scenarios/)."""
    scenario = load_scenario(SITUATIONS / f"{situation}.toml").scenario
    changed = scenario.model_copy(update={"rotation": rotation, "slide": slide, "seed": seed})
    return simulate(scenario_run(changed))


def assert_safe_and_sensible(result: SimResult) -> None:
    m = result.metrics
    assert not m.collision, "contact with a person or a wall"
    assert m.min_clearance_m is not None and m.min_clearance_m > 0.0
    # never inside the safety layer's contact margin to a wall or shelf
    assert m.min_wall_clearance_m is not None
    assert m.min_wall_clearance_m >= RobotParams().safety.wall_margin_m
    for p, passes in zip(m.people, result.run.people_pass, strict=True):
        assert not p.collision
        if passes:
            assert p.got_past, f"person {p.index + 1} did not get past"
    if m.reached_goal:
        assert not m.deadlock
    else:
        assert m.blocked and m.blocked_reason, "neither at the goal nor reporting blocked"


def test_two_people_stay_stepped_until_both_passed() -> None:
    result = run("two_people_1_5_s_apart", "on", "on", 0)
    phases = [s.phase for s in result.samples]
    first_return = phases.index("return")
    # by the time the robot returns to the middle, both people are behind it
    sample = result.samples[first_return]
    aisle = result.world.aisle("left")
    s_robot = aisle.to_frame(sample.robot_pose.x_m, sample.robot_pose.y_m)[0]
    for p in sample.all_people():
        if p.behaviour not in ("absent", "done"):
            assert aisle.to_frame(p.x_m, p.y_m)[0] < s_robot
    assert_safe_and_sensible(result)


def test_decisions_change_at_most_once_per_second() -> None:
    for situation in ("corridor_0_80_m", "standing_for_a_while", "three_people"):
        result = run(situation, "on", "on", 1)
        changes = [
            s.t_s
            for a, s in zip(result.samples, result.samples[1:], strict=False)
            if a.phase != s.phase and {a.phase, s.phase} <= {"slide", "yield", "wait"}
        ]
        for t0, t1 in zip(changes, changes[1:], strict=False):
            assert t1 - t0 >= 0.99, f"{situation}: yield/slide flip within {t1 - t0:.1f} s"


def test_blocked_with_a_reason_when_there_is_no_other_way(store) -> None:
    # a map with one corridor only: a standing person cannot be gone round
    from study_app.robot.world import World, WorldSpec

    spec = WorldSpec.model_validate(
        {
            "name": "one_corridor",
            "boundary": {"points": [[0, 0], [0.95, 0], [0.95, 8], [0, 8]]},
            "aisles": [
                {"name": "left", "top": [0.475, 7.0], "bottom": [0.475, 1.0], "width_m": 0.95}
            ],
            "places": {
                "top_of_left_aisle": {
                    "x_m": 0.475,
                    "y_m": 7.4,
                    "heading_deg": -90,
                    "kind": "robot",
                },
                "bottom_of_left_aisle": {"x_m": 0.475, "y_m": 0.6, "heading_deg": -90},
            },
        }
    )
    world = World(spec)
    scenario = Scenario(
        seed=0,
        max_s=40.0,
        people=(person(offset_m=0.0, speed_mps=1.0, stop_after_m=2.0),),
    )
    result = simulate(scenario_run(scenario, world=world))
    m = result.metrics
    assert not m.collision
    assert not m.reached_goal and m.blocked
    assert m.blocked_reason is not None and "blocked" in m.blocked_reason
    assert "blocked" in [s.phase for s in result.samples]
    # it gave up after waiting its patience and backing out, not at once
    phases = [s.phase for s in result.samples]
    assert phases.index("blocked") > phases.index("back_out") > phases.index("wait_standing")


def test_slow_walker_no_slide_rotation_finishes_before_the_crossing() -> None:
    """Issue 9 item 4: at 0.5 m/s the paper's t_cross rule alone starts too late."""
    for seed in range(6):
        scenario = Scenario(
            rotation="on", slide="off", seed=seed, people=(person(offset_m=0.12, speed_mps=0.5),)
        )
        m = simulate(scenario_run(scenario)).metrics
        assert m.rotation_done_before_crossing_s is not None
        assert m.rotation_done_before_crossing_s > 0.0, m.rotation_timing
        assert m.rotation_timing == "in time"


def test_more_people_than_listed_random_scenarios() -> None:
    """Scenarios the issue does not list: random mixes of people, all invariants hold."""
    import random

    rng = random.Random(2026)
    for k in range(12):
        people = []
        # up to three people entering at least 2 s apart: the pedestrian model cannot untie
        # a knot of four people meeting head-on in a 95 cm aisle (a limit of the model of
        # the people, not of the robot, which waits safely; docs/robot-controller.md)
        enter = 0.0
        for _ in range(rng.randint(1, 3)):
            kind = rng.choice(["walk", "walk", "stand", "turn", "top"])
            enter += round(rng.uniform(2.0, 4.0), 1)
            kwargs = {
                "enter_s": enter,
                "offset_m": round(rng.uniform(-0.2, 0.2), 2),
                "speed_mps": round(rng.uniform(0.6, 1.6), 2),
            }
            if kind == "stand":
                kwargs.update(stop_after_m=round(rng.uniform(1.0, 4.0), 1), stop_for_s=5.0)
            elif kind == "turn":
                kwargs["turn_back_after_m"] = round(rng.uniform(1.0, 4.0), 1)
            elif kind == "top":
                kwargs.update(origin="top", speed_mps=round(rng.uniform(1.1, 1.5), 2))
            people.append(person(**kwargs))
        rotation, slide = CONDITIONS[k % 4]
        scenario = Scenario(
            rotation=rotation, slide=slide, seed=k, max_s=120.0, people=tuple(people)
        )
        result = simulate(scenario_run(scenario))
        try:
            assert_safe_and_sensible(result)
        except AssertionError as exc:
            raise AssertionError(
                f"random scenario {k}: {rotation=} {slide=} "
                f"people={[p.model_dump() for p in people]}"
            ) from exc
