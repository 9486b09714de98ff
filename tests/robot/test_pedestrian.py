"""The simulated person: shoulder turn, waiting instead of walking through, same-side habit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from study_app.robot.sim.pedestrian import Pedestrian, PedestrianSpec, RobotObstacle

RADIUS = 0.27


def walk_past_parked_robot(store, spec: PedestrianSpec, *, lane_m: float, seconds: float = 12.0):
    """A person walks the left aisle past a robot parked at ``lane_m`` (aisle frame) at s = 3."""
    aisle = store.aisle("left")
    rx, ry = aisle.from_frame(3.0, lane_m)
    robot = RobotObstacle(rx, ry, 0.0, 0.0, RADIUS)
    person = Pedestrian(spec=spec, world=store, aisle=aisle, rng=np.random.default_rng(4))
    states, gaps = [], []
    for _ in range(int(seconds / 0.1)):
        states.append(person.step(dt_s=0.1, robot=robot))
        gaps.append(person.clearance_to(robot))
    return person, states, gaps


def test_turns_shoulders_to_pass_a_robot_at_the_wall(store) -> None:
    lane = -(0.475 - RADIUS - 0.04)
    person, states, gaps = walk_past_parked_robot(store, PedestrianSpec(side="left"), lane_m=lane)
    assert max(math.degrees(s.shoulder_turn_rad) for s in states) >= 50.0
    assert min(gaps) > 0.0
    s_end, _ = store.aisle("left").to_frame(states[-1].x_m, states[-1].y_m)
    assert s_end < 3.0 - 0.5  # got past the robot
    assert states[-1].shoulder_turn_rad == pytest.approx(0.0)  # and turned back


def test_no_turn_when_nothing_is_in_the_way(store) -> None:
    aisle = store.aisle("left")
    far = RobotObstacle(*aisle.from_frame(-30.0, 0.0), 0.0, 0.0, RADIUS)
    person = Pedestrian(
        spec=PedestrianSpec(), world=store, aisle=aisle, rng=np.random.default_rng(0)
    )
    states = [person.step(dt_s=0.1, robot=far) for _ in range(60)]
    assert max(abs(s.shoulder_turn_rad) for s in states) == 0.0
    assert max(s.speed_mps for s in states) == pytest.approx(1.2, rel=0.06)


def test_a_person_who_cannot_turn_waits_instead_of_walking_through(store) -> None:
    # a disc-like person (no shoulder turn) cannot fit the 37 cm gap: stops, never touches
    lane = -(0.475 - RADIUS - 0.04)
    spec = PedestrianSpec(side="left", max_shoulder_turn_deg=0.0)
    person, states, gaps = walk_past_parked_robot(store, spec, lane_m=lane, seconds=10.0)
    assert min(gaps) > 0.0
    assert states[-1].speed_mps < 0.05
    s_end, _ = store.aisle("left").to_frame(states[-1].x_m, states[-1].y_m)
    assert s_end > 3.0  # still in front of the robot
    assert person.waited_s > 3.0


def test_same_side_person_blocks_waits_then_passes_on_the_other_side(store) -> None:
    lane = -(0.475 - RADIUS - 0.04)  # the robot stepped to its right
    spec = PedestrianSpec(side="same", same_side_wait_s=1.5)
    person, states, gaps = walk_past_parked_robot(store, spec, lane_m=lane, seconds=14.0)
    behaviours = [s.behaviour for s in states]
    assert "block" in behaviours and "wait" in behaviours and "pass" in behaviours
    first_wait = behaviours.index("wait")
    first_pass = behaviours.index("pass", first_wait)
    assert (first_pass - first_wait) * 0.1 >= 1.5 - 0.11
    aisle = store.aisle("left")
    _, blocked_lateral = aisle.to_frame(states[first_wait].x_m, states[first_wait].y_m)
    assert blocked_lateral < 0.0  # on the robot's side while blocking
    assert min(gaps) > 0.0
    s_end, _ = aisle.to_frame(states[-1].x_m, states[-1].y_m)
    assert s_end < 2.5


def test_deterministic_for_a_seed(store) -> None:
    aisle = store.aisle("left")
    robot = RobotObstacle(*aisle.from_frame(3.0, -0.165), 0.0, 0.0, RADIUS)

    def run(seed: int) -> list:
        person = Pedestrian(
            spec=PedestrianSpec(), world=store, aisle=aisle, rng=np.random.default_rng(seed)
        )
        return [person.step(dt_s=0.1, robot=robot) for _ in range(40)]

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_spec_validates_speed_and_side() -> None:
    with pytest.raises(ValidationError):
        PedestrianSpec(speed_mps=5.0)
    with pytest.raises(ValidationError):
        PedestrianSpec(side="middle")


def test_docstring_values_are_the_code_values() -> None:
    """Every ``name = value`` the module docstring gives for a parameter is its default."""
    import re

    from study_app.robot.sim import pedestrian
    from study_app.robot.sim.pedestrian import PedestrianParams

    doc = pedestrian.__doc__ or ""
    fields = PedestrianParams.model_fields
    found = re.findall(r"``(\w+) = ([0-9.]+)``", doc)
    named = [(name, value) for name, value in found if name in fields]
    assert len(named) >= 20
    for name, value in named:
        assert fields[name].default == pytest.approx(float(value)), name
