"""Scenarios beyond the scripted crossing (issue 9), in all four conditions and several seeds.

Invariants checked on every run, with the full system (noisy tracking, social-force people):
nobody is touched, no wall is touched, everybody who walks towards or overtakes the robot
gets past, and the robot reaches its goal or reports ``blocked`` with a reason - never a
silent timeout. Situation-specific properties are checked on top.
"""

from __future__ import annotations

import itertools

import pytest

from study_app.robot.params import RobotParams
from study_app.robot.sim.run import SimResult, scenario_run, simulate
from study_app.robot.sim.scenario import Scenario, ScenarioPerson

CONDITIONS = [("on", "on"), ("on", "off"), ("off", "on"), ("off", "off")]
SEEDS = (0, 1, 2)


def person(**kwargs) -> ScenarioPerson:
    return ScenarioPerson.model_validate(kwargs)


SITUATIONS: dict[str, dict] = {
    "standing_for_good": {"people": [person(offset_m=0.1, speed_mps=1.0, stop_after_m=3.0)]},
    "standing_for_a_while": {
        "people": [person(offset_m=-0.1, speed_mps=1.1, stop_after_m=2.5, stop_for_s=6.0)]
    },
    "two_people_1_5_s_apart": {
        "people": [person(offset_m=0.12), person(enter_s=1.5, offset_m=0.12)]
    },
    "two_people_4_s_apart": {
        "people": [person(offset_m=0.1, speed_mps=1.2), person(enter_s=4.0, offset_m=-0.12)]
    },
    "three_people": {
        "people": [
            person(offset_m=0.1, speed_mps=1.3),
            person(enter_s=1.0, offset_m=-0.12, speed_mps=1.0),
            person(enter_s=5.0, offset_m=0.15, speed_mps=1.2),
        ]
    },
    "turning_back": {"people": [person(offset_m=0.12, speed_mps=1.1, turn_back_after_m=2.0)]},
    "overtaking": {"people": [person(enter_s=1.0, origin="top", offset_m=0.1, speed_mps=1.3)]},
    "corridor_0_80_m": {"aisle_width_m": 0.80, "people": [person(offset_m=0.0, speed_mps=1.1)]},
    "corridor_1_5_m": {"aisle_width_m": 1.5, "people": [person(offset_m=0.2, speed_mps=1.2)]},
    "late_entry": {"people": [person(enter_s=5.0, offset_m=0.12)]},
}


def run(situation: str, rotation: str, slide: str, seed: int) -> SimResult:
    spec = dict(SITUATIONS[situation])
    people = spec.pop("people")
    scenario = Scenario(
        rotation=rotation, slide=slide, seed=seed, max_s=90.0, people=tuple(people), **spec
    )
    return simulate(scenario_run(scenario))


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


GRID = [
    pytest.param(sit, rot, slide, seed, id=f"{sit}-rot_{rot}-slide_{slide}-{seed}")
    for sit, (rot, slide), seed in itertools.product(SITUATIONS, CONDITIONS, SEEDS)
]


@pytest.mark.slow
@pytest.mark.parametrize(("situation", "rotation", "slide", "seed"), GRID)
def test_scenario_grid(situation: str, rotation: str, slide: str, seed: int) -> None:
    result = run(situation, rotation, slide, seed)
    assert_safe_and_sensible(result)
    m = result.metrics
    phases = [s.phase for s in result.samples]
    if situation == "standing_for_good":
        # waits, then backs out and takes the other aisle (the store is a loop)
        assert "wait_standing" in phases or "yield" in phases
        assert "back_out" in phases and m.reached_goal
        # the patience in total, whatever phases the wait went through (a phase change
        # used to restart it: 20 s without slide)
        # (plus, at most, the time it takes to see that they stand: standing_window_s)
        waited = sum(1 for p in phases if p in ("wait", "wait_standing", "yield")) * 0.1
        planner = RobotParams().planner
        assert planner.patience_s - 1.5 <= waited <= planner.patience_s + planner.standing_window_s
    if situation == "corridor_0_80_m":
        # never enters while the person is in the aisle: yields at its end
        assert "yield_outside" in phases
        assert not any(p in phases for p in ("step", "slide"))
    if situation.startswith("two_people") or situation == "three_people":
        assert all(p.got_past for p in m.people)
    if situation == "overtaking":
        assert "let_pass" in phases
        assert m.people[0].delay_s is not None and m.people[0].delay_s < 4.0
    if situation == "turning_back":
        # the avoidance ends at once: no slide or rotation at the back of someone leaving
        turned = next(
            i
            for i, s in enumerate(result.samples)
            if s.person_truth
            and s.person_truth.vx_mps**2 + s.person_truth.vy_mps**2 > 0.04
            and _walks_away(s)
        )
        late = [s.rotation_state for s in result.samples[turned + 15 :]]
        assert "rotated" not in late and "rotating" not in late
        assert "slide" not in phases[turned + 15 :]


def _walks_away(sample) -> bool:
    # the left aisle runs south: walking away from the robot = south, vy < 0
    return sample.person_truth.vy_mps < -0.2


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
