"""People with behaviours towards the robot (after HuNavSim) and the robot's passive safety.

Each behaviour is checked twice: the person alone in front of a parked robot does what its
docstring says (an oracle that is the behaviour's definition, not the code's output), and in
whole scenarios over the four conditions the robot is never the one moving into contact.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from study_app.robot.contacts import MOVING_SPEED_MPS
from study_app.robot.sim.pedestrian import (
    BEHAVIOURS,
    Pedestrian,
    PedestrianParams,
    PedestrianSpec,
    RobotObstacle,
)
from study_app.robot.sim.run import scenario_run, simulate
from study_app.robot.sim.scenario import parse_scenario

RADIUS = 0.27
PARAMS = PedestrianParams()
PARKED_S = 4.0  # the parked robot's place along the aisle (the person starts at ~10.6 m)


def in_front_of_parked_robot(store, spec: PedestrianSpec, *, lane_m: float, seconds: float):
    """A person walks the left aisle towards a robot parked at (PARKED_S, lane_m)."""
    aisle = store.aisle("left")
    robot = RobotObstacle(*aisle.from_frame(PARKED_S, lane_m), 0.0, 0.0, RADIUS)
    person = Pedestrian(spec=spec, world=store, aisle=aisle, rng=np.random.default_rng(2))
    rows = []
    for k in range(int(seconds / 0.1)):
        state = person.step(dt_s=0.1, robot=robot)
        s_p, l_p = aisle.to_frame(state.x_m, state.y_m)
        centre = math.hypot(state.x_m - robot.x_m, state.y_m - robot.y_m)
        rows.append((k * 0.1, state, s_p, l_p, person.clearance_to(robot), centre))
    return rows


def test_every_behaviour_is_accepted_and_regular_is_the_default() -> None:
    assert set(BEHAVIOURS) == {
        "regular",
        "impassive",
        "surprised",
        "scared",
        "curious",
        "threatening",
    }
    assert PedestrianSpec().behaviour == "regular"
    with pytest.raises(ValueError, match="behaviour"):
        PedestrianSpec(behaviour="angry")  # type: ignore[arg-type]


def test_impassive_walks_its_line_into_the_robot_where_a_regular_person_does_not(store) -> None:
    # the robot parked in the middle leaves no room: a regular walker stops short of it
    regular = in_front_of_parked_robot(store, PedestrianSpec(lateral_m=0.1), lane_m=0.0, seconds=12)
    assert min(r[4] for r in regular) > 0.01
    impassive = in_front_of_parked_robot(
        store, PedestrianSpec(lateral_m=0.1, behaviour="impassive"), lane_m=0.0, seconds=12
    )
    touch = next(i for i, r in enumerate(impassive) if r[4] <= 0.01)
    before = impassive[:touch]
    # on their line and at their speed right up to the robot (no slowing, no side-step)
    assert max(abs(r[3] - 0.1) for r in before) < 0.03
    assert min(r[1].speed_mps for r in before[15:]) > 0.9 * 1.2  # after 1.5 s of speeding up
    assert min(r[4] for r in impassive) > 0.0  # bodies are solid: a bump, no overlap


def test_impassive_goes_round_a_robot_at_the_wall_after_bumping_into_it(store) -> None:
    rows = in_front_of_parked_robot(
        store, PedestrianSpec(lateral_m=0.12, behaviour="impassive"), lane_m=-0.165, seconds=14
    )
    assert min(r[4] for r in rows) <= 0.01  # they bumped into it
    assert rows[-1][2] < PARKED_S - 1.0  # and got past


def test_threatening_walks_at_the_robot_stands_in_its_way_then_walks_on(store) -> None:
    lane = -0.165  # the robot stepped to its right; they come along its line
    rows = in_front_of_parked_robot(
        store, PedestrianSpec(lateral_m=0.15, behaviour="threatening"), lane_m=lane, seconds=20
    )
    blocking = [r for r in rows if r[1].behaviour == "threatening" and r[1].speed_mps < 0.05]
    assert blocking, "never stood in the robot's way"
    stood_s = len(blocking) * 0.1
    assert stood_s == pytest.approx(PARAMS.threat_s, abs=0.5)
    for _, _, s_p, l_p, gap, _ in blocking:
        assert s_p > PARKED_S  # in front of it
        assert abs(l_p - lane) < 0.06  # on its line
        assert PARAMS.threat_gap_m - 0.03 <= gap <= PARAMS.threat_gap_m + 0.06
    assert rows[-1][2] < PARKED_S - 1.0  # and then went past


def test_surprised_stops_on_seeing_the_robot_for_a_while(store) -> None:
    rows = in_front_of_parked_robot(
        store, PedestrianSpec(behaviour="surprised"), lane_m=-0.165, seconds=20
    )
    surprised = [r for r in rows if r[1].behaviour == "surprised"]
    noticed_at = surprised[0][5]
    assert noticed_at <= PARAMS.reaction_distance_m + 0.05
    assert len(surprised) * 0.1 == pytest.approx(PARAMS.surprised_s, abs=0.15)
    assert min(r[1].speed_mps for r in surprised) < 0.05  # they stopped
    assert rows[-1][2] < PARKED_S - 1.0


def test_scared_keeps_further_away_slower_and_waits_rather_than_squeeze(store) -> None:
    lane = -0.165
    regular = in_front_of_parked_robot(store, PedestrianSpec(), lane_m=lane, seconds=20)
    scared = in_front_of_parked_robot(
        store, PedestrianSpec(behaviour="scared"), lane_m=lane, seconds=20
    )
    # the 37 cm gap beside a robot at the wall is too narrow for them: they stop short of it
    reacting = [r for r in scared if r[1].behaviour == "scared"]
    assert min(r[5] for r in reacting) > PARAMS.curious_stop_distance_m - 0.1
    assert min(r[5] for r in regular) < 0.6
    assert len(reacting) * 0.1 <= PARAMS.scared_s + 0.1  # for a while, then they walk past
    assert scared[-1][2] < PARKED_S - 1.0
    assert max(r[1].speed_mps for r in reacting) <= 1.2 * 1.04 * PARAMS.scared_speed_factor + 0.05


def test_curious_comes_to_look_from_a_distance_then_walks_on(store) -> None:
    rows = in_front_of_parked_robot(
        store, PedestrianSpec(behaviour="curious"), lane_m=-0.165, seconds=30
    )
    looking = [r for r in rows if r[1].behaviour == "curious" and r[1].speed_mps < 0.05]
    assert len(looking) * 0.1 >= PARAMS.curious_s - 0.2
    for r in looking:
        assert r[5] == pytest.approx(PARAMS.curious_stop_distance_m, abs=0.15)
    approaching = [r for r in rows if r[1].behaviour == "curious" and r[1].speed_mps >= 0.05]
    # slowly: HuNavSim's v0 * d / 10 m, at most 0.4 of v0 from 4 m
    assert max(r[1].speed_mps for r in approaching) < 0.5 * 1.2
    assert rows[-1][2] < PARKED_S - 1.0


def scenario(
    behaviour: str,
    *,
    speed: float,
    offset: float,
    rotation: str,
    slide: str,
    seed=0,
    extra: str = "",
    person: str = "",
) -> str:
    return f"""
seed = {seed}
rotation = "{rotation}"
slide = "{slide}"
max_s = 60
{extra}
[[people]]
speed_mps = {speed}
offset_m = {offset}
behaviour = "{behaviour}"
{person}
"""


def run_scenario_text(scenario):
    return simulate(scenario_run(scenario))


CONDITIONS = list(itertools.product(("on", "off"), ("on", "off")))


@pytest.mark.parametrize("behaviour", BEHAVIOURS)
@pytest.mark.parametrize(("rotation", "slide"), CONDITIONS)
def test_the_robot_never_moves_into_anyone(behaviour, rotation, slide) -> None:
    for speed, offset in itertools.product((0.8, 1.6), (0.12, -0.12, 0.0)):
        result = run_scenario_text(
            parse_scenario(
                scenario(behaviour, speed=speed, offset=offset, rotation=rotation, slide=slide)
            )
        )
        m = result.metrics
        label = f"{behaviour} {speed} m/s on {offset} m"
        assert m.moving_contacts == 0, (label, m.contact_robot_speeds_mps)
        assert all(v <= MOVING_SPEED_MPS for v in m.contact_robot_speeds_mps)
        assert m.reached_goal, label
        assert not m.deadlock, label


@pytest.mark.parametrize("behaviour", ["impassive", "threatening"])
@pytest.mark.parametrize(("rotation", "slide"), CONDITIONS)
def test_passive_safety_with_people_who_do_not_avoid_it(behaviour, rotation, slide) -> None:
    """From ahead and from behind, several seeds, and under the pessimistic sensors."""
    for seed, origin, profile in itertools.product(
        (1, 2), ("bottom", "top"), ("nominal", "pessimistic")
    ):
        text = scenario(
            behaviour,
            speed=1.4,
            offset=0.05,
            rotation=rotation,
            slide=slide,
            seed=seed,
            extra=f'[sensors]\nprofile = "{profile}"',
            person=f'from = "{origin}"',
        )
        m = run_scenario_text(parse_scenario(text)).metrics
        assert m.moving_contacts == 0, (seed, origin, profile, m.contact_robot_speeds_mps)
        assert m.reached_goal and not m.deadlock, (seed, origin, profile)


@pytest.mark.parametrize(("rotation", "slide"), CONDITIONS)
def test_the_robot_backs_out_of_the_way_of_someone_who_keeps_coming(rotation, slide) -> None:
    """Issue 21: stepped aside, the robot was bumped standing by an impassive walker whose
    line leaves it no room; where it can be out of the aisle before they arrive, it backs
    out instead (a slow walker: the robot reverses faster than they close in)."""
    for speed, offset in itertools.product((0.3, 0.45), (0.0, 0.12)):
        result = run_scenario_text(
            parse_scenario(
                scenario("impassive", speed=speed, offset=offset, rotation=rotation, slide=slide)
            )
        )
        m = result.metrics
        label = f"{speed} m/s on {offset} m"
        assert any((s.planner_note or "").startswith("giving way") for s in result.samples), label
        assert "back_out" in {s.phase for s in result.samples}, label
        assert m.contacts == 0, (label, m.contact_robot_speeds_mps)
        # out of their way with room to spare, not just short of a touch
        clearance = m.min_clearance_m
        assert clearance is not None and clearance > 0.05, (label, clearance)
        assert m.reached_goal and not m.deadlock, label


@pytest.mark.parametrize(("rotation", "slide"), CONDITIONS)
def test_people_who_move_over_are_not_given_way(rotation, slide) -> None:
    # regular walkers squeeze past the robot at the wall (the paper's crossing): it must not
    # take them for someone who keeps coming and back out of the aisle
    for speed, offset in itertools.product((0.4, 1.2), (0.0, 0.12)):
        result = run_scenario_text(
            parse_scenario(
                scenario("regular", speed=speed, offset=offset, rotation=rotation, slide=slide)
            )
        )
        assert "back_out" not in {s.phase for s in result.samples}, (speed, offset)
        assert result.metrics.contacts == 0, (speed, offset)


def test_giving_way_with_lidar_waits_until_the_walker_is_out_of_the_aisle() -> None:
    # from beside the aisle's mouth the shelf hides the aisle: under the pessimistic profile
    # the LiDAR lost the slow walker given way to, the robot took the aisle for free, went
    # back in, met them nose to nose, waited 10 s and looped the store (goal not reached)
    text = scenario(
        "impassive",
        speed=0.3,
        offset=0.12,
        rotation="on",
        slide="on",
        extra='perception = "lidar"\n[sensors]\nprofile = "pessimistic"',
    )
    result = run_scenario_text(parse_scenario(text))
    m = result.metrics
    assert any((s.planner_note or "").startswith("giving way") for s in result.samples)
    assert "yield" not in {s.phase for s in result.samples}  # not back in front of them
    assert m.contacts == 0 and m.reached_goal and not m.deadlock
