"""The stall detector (``planner.stall_distance_m`` in ``patience_s``) on the path a real robot
takes: a `Controller` ticked from localisation and odometry alone, no simulator and no truth.

A base that does not move although it is commanded to (its emergency stop pressed, a wheel
caught on a pallet, motors off) is what the detector is for: the robot must not stand
there silently "driving", it must report itself blocked with the reason, and only after the
patience - not at the first slow tick.
"""

from __future__ import annotations

import math

import pytest

from study_app.robot.controller import Controller
from study_app.robot.params import RobotParams
from study_app.robot.planner.phases import Phase
from study_app.robot.types import Condition, Pose, Twist
from study_app.robot.world import load_world

STORE = load_world("senft2020_store")


def _tick_held(controller: Controller, pose: Pose, seconds: float, creep_mps: float) -> list:
    """Tick the controller ``seconds`` with the base held where it is (creeping at most
    ``creep_mps`` along the aisle, as a slipping wheel would): returns each tick's plan."""
    plans = []
    lane = STORE.aisle("left")
    dt_s = controller.dt_s
    for i in range(round(seconds / dt_s)):
        t_s = i * dt_s
        x, y = lane.from_frame(lane.to_frame(pose.x_m, pose.y_m)[0] + creep_mps * t_s, 0.0)
        here = Pose(x, y, pose.theta_rad)
        velocity = Twist(creep_mps, 0.0, 0.0)
        out = controller.tick(t_s=t_s, localisation=here, odometry=velocity, people=())
        plans.append(out.plan)
    return plans


@pytest.mark.parametrize("creep_mps", [0.0, 0.005])
def test_a_base_that_does_not_move_is_reported_blocked_after_the_patience(
    creep_mps: float,
) -> None:
    params = RobotParams()
    controller = Controller(world=STORE, params=params, condition=Condition())
    start = STORE.place("top_of_left_aisle").pose
    goal = STORE.place("bottom_of_left_aisle").pose
    assert len(controller.set_goal(start=start, goal=goal)) >= 2
    plans = _tick_held(controller, start, params.planner.patience_s + 2.0, creep_mps)
    phases = [p.phase for p in plans]
    first_blocked = phases.index(Phase.BLOCKED) if Phase.BLOCKED in phases else None
    assert first_blocked is not None, "a base held for longer than the patience must say blocked"
    blocked_at_s = first_blocked * controller.dt_s
    # not before the patience has run out, and not long after it
    assert params.planner.patience_s <= blocked_at_s <= params.planner.patience_s + 0.5
    # it was driving (commanding motion) until then, not waiting on purpose
    assert all(p.phase == Phase.FREE for p in plans[:first_blocked])
    assert all(p.speed_limit_mps > 0 for p in plans[:first_blocked])
    note = plans[first_blocked].note
    assert note is not None and "no progress" in note
    assert controller.planner.gave_up


def test_a_slow_but_moving_base_is_not_taken_for_a_stall() -> None:
    # 0.02 m/s covers stall_distance_m (0.1 m) in 5 s, inside the 10 s patience: no report
    params = RobotParams()
    controller = Controller(world=STORE, params=params, condition=Condition())
    start = STORE.place("top_of_left_aisle").pose
    goal = STORE.place("bottom_of_left_aisle").pose
    controller.set_goal(start=start, goal=goal)
    creep_mps = 2.0 * params.planner.stall_distance_m / params.planner.patience_s
    plans = _tick_held(controller, start, 2.5 * params.planner.patience_s, creep_mps)
    assert all(p.phase != Phase.BLOCKED for p in plans)
    assert math.isclose(creep_mps, 0.02)
