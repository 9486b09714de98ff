"""The step-slide-rotate planner, phase by phase, on hand-made inputs (docs/paper.md §3)."""

from __future__ import annotations

import math

import pytest

from study_app.robot.params import RobotParams
from study_app.robot.planner import Phase, RotationState, StepSlideRotatePlanner, crossing_time_s
from study_app.robot.types import Condition, PersonEstimate, Pose, Twist

PARAMS = RobotParams()
DOWN = -math.pi / 2  # the left aisle runs south; lateral + is east (the robot's left)


def make_planner(store, condition: Condition = Condition()) -> StepSlideRotatePlanner:
    planner = StepSlideRotatePlanner(world=store, params=PARAMS, condition=condition)
    top = store.place("top_of_left_aisle").pose
    goal = store.place("bottom_of_left_aisle").pose
    planner.set_goal(goal, route=[(top.x_m, top.y_m), (goal.x_m, goal.y_m)])
    return planner


def person_at(store, s_m: float, lateral_m: float, speed_mps: float = 1.2) -> PersonEstimate:
    x, y = store.aisle("left").from_frame(s_m, lateral_m)
    return PersonEstimate(1, x, y, 0.0, speed_mps, 0.02)  # walking north, towards the robot


def robot_at(store, s_m: float, lateral_m: float = 0.0) -> Pose:
    x, y = store.aisle("left").from_frame(s_m, lateral_m)
    return Pose(x, y, DOWN)


CRUISE = Twist(0.0, -0.6, 0.0)


def test_free_navigation_path_is_current_pose_and_goal(store) -> None:
    planner = make_planner(store)
    pose = robot_at(store, 1.0)
    plan = planner.update(t_s=0.0, pose=pose, velocity=CRUISE, people=())
    assert plan.phase == Phase.FREE
    assert plan.path[0] == pose
    assert plan.goal.y_m < pose.y_m  # heading down the aisle
    assert plan.goal.theta_rad == pytest.approx(DOWN)
    assert plan.speed_limit_mps == PARAMS.planner.cruise_speed_mps


def test_person_far_ahead_is_approach_then_step_under_4_m(store) -> None:
    planner = make_planner(store)
    plan = planner.update(
        t_s=0.0, pose=robot_at(store, 1.0), velocity=CRUISE, people=(person_at(store, 5.5, 0.1),)
    )
    assert plan.phase == Phase.APPROACH
    plan = planner.update(
        t_s=0.1, pose=robot_at(store, 1.0), velocity=CRUISE, people=(person_at(store, 4.9, 0.1),)
    )
    assert plan.phase == Phase.SLOW_DOWN
    assert plan.step_side == "right"  # person on the robot's left -> step to the right
    assert plan.speed_limit_mps == PARAMS.planner.step_slowdown_speed_mps


@pytest.mark.parametrize(("lateral", "side"), [(0.15, "right"), (-0.15, "left")])
def test_step_side_is_opposite_the_person_and_committed(store, lateral: float, side: str) -> None:
    planner = make_planner(store)
    people = (person_at(store, 4.5, lateral),)
    planner.update(t_s=0.0, pose=robot_at(store, 1.0), velocity=CRUISE, people=people)
    assert planner.step_side == side
    # the person moves over to the other side: the robot keeps its side
    moved = (person_at(store, 4.3, -lateral),)
    plan = planner.update(t_s=0.1, pose=robot_at(store, 1.05), velocity=CRUISE, people=moved)
    assert plan.step_side == side


def test_step_moves_diagonally_to_the_wall_lane_facing_forward(store) -> None:
    planner = make_planner(store)
    people = (person_at(store, 4.5, 0.15),)
    planner.update(t_s=0.0, pose=robot_at(store, 1.0), velocity=CRUISE, people=people)
    slow = Twist(0.0, -0.3, 0.0)
    plan = planner.update(t_s=0.1, pose=robot_at(store, 1.05), velocity=slow, people=people)
    assert plan.phase == Phase.STEP
    s, lateral = store.aisle("left").to_frame(plan.goal.x_m, plan.goal.y_m)
    lane = -(0.475 - PARAMS.body.footprint_radius_m - PARAMS.planner.wall_clearance_m)
    assert lateral == pytest.approx(lane)  # to the right wall
    assert s == pytest.approx(1.05 + PARAMS.planner.step_lookahead_m)  # diagonal, ahead
    assert plan.goal.theta_rad == pytest.approx(DOWN)  # facing forward


def _stepped(store, condition: Condition) -> tuple[StepSlideRotatePlanner, float]:
    planner = make_planner(store, condition)
    lane = -(0.475 - PARAMS.body.footprint_radius_m - PARAMS.planner.wall_clearance_m)
    people = (person_at(store, 4.5, 0.15),)
    planner.update(t_s=0.0, pose=robot_at(store, 1.0), velocity=CRUISE, people=people)
    slow = Twist(0.0, -0.3, 0.0)
    planner.update(t_s=0.1, pose=robot_at(store, 1.05), velocity=slow, people=people)
    planner.update(t_s=0.2, pose=robot_at(store, 1.2, lane), velocity=slow, people=people)
    return planner, lane


def test_slide_goal_is_half_a_metre_ahead_along_the_wall(store) -> None:
    planner, lane = _stepped(store, Condition.from_switches(rotation=False, slide=True))
    people = (person_at(store, 4.0, 0.2),)
    plan = planner.update(t_s=0.3, pose=robot_at(store, 1.3, lane), velocity=CRUISE, people=people)
    assert plan.phase == Phase.SLIDE
    s, lateral = store.aisle("left").to_frame(plan.goal.x_m, plan.goal.y_m)
    assert s == pytest.approx(1.3 + 0.5)
    assert lateral == pytest.approx(lane)
    assert plan.speed_limit_mps == PARAMS.planner.slide_speed_mps


def test_slide_off_waits_after_the_step_until_the_person_is_behind(store) -> None:
    planner, lane = _stepped(store, Condition.from_switches(rotation=False, slide=False))
    assert planner.phase == Phase.WAIT
    pose = robot_at(store, 1.2, lane)
    still = Twist()
    for i, s_person in enumerate((3.0, 2.0, 1.2, 0.9)):  # alongside, then just past
        plan = planner.update(
            t_s=0.3 + 0.1 * i, pose=pose, velocity=still, people=(person_at(store, s_person, 0.3),)
        )
        assert plan.phase == Phase.WAIT
        assert plan.stop_at_goal
    plan = planner.update(t_s=1.0, pose=pose, velocity=still, people=(person_at(store, 0.6, 0.2),))
    assert plan.phase == Phase.RETURN
    _, lateral = store.aisle("left").to_frame(plan.goal.x_m, plan.goal.y_m)
    assert lateral == pytest.approx(0.0)  # back to the middle


def test_rotation_starts_when_t_cross_falls_under_1_8_s_and_opens(store) -> None:
    planner, lane = _stepped(store, Condition.from_switches(rotation=True, slide=True))
    pose = robot_at(store, 1.3, lane)
    slide = Twist(0.0, -0.4, 0.0)
    # relative speed 1.6 m/s: 3.2 m -> t_cross about 2 s, no rotation yet
    plan = planner.update(t_s=0.3, pose=pose, velocity=slide, people=(person_at(store, 4.5, 0.3),))
    assert plan.rotation_state == RotationState.NONE
    assert plan.t_cross_s == pytest.approx(math.hypot(3.2, 0.3 - lane) / 1.6, rel=1e-6)
    plan = planner.update(t_s=0.4, pose=pose, velocity=slide, people=(person_at(store, 4.1, 0.3),))
    assert plan.t_cross_s is not None and plan.t_cross_s < 1.8
    assert plan.rotation_state == RotationState.ROTATING
    # stepped right -> open rotation towards the left (the corridor's centre): +60 deg
    assert math.degrees(plan.goal.theta_rad - DOWN) == pytest.approx(60.0)


def test_rotation_off_keeps_facing_forward(store) -> None:
    planner, lane = _stepped(store, Condition.from_switches(rotation=False, slide=True))
    plan = planner.update(
        t_s=0.3,
        pose=robot_at(store, 1.3, lane),
        velocity=Twist(0.0, -0.4, 0.0),
        people=(person_at(store, 2.0, 0.3),),
    )
    assert plan.t_cross_s is not None and plan.t_cross_s < 1.8
    assert plan.rotation_state == RotationState.NONE
    assert plan.goal.theta_rad == pytest.approx(DOWN)


def test_same_side_person_makes_the_robot_yield_and_keep_its_side(store) -> None:
    planner, lane = _stepped(store, Condition.from_switches(rotation=False, slide=True))
    pose = robot_at(store, 1.3, lane)
    plan = planner.update(
        t_s=0.3, pose=pose, velocity=Twist(0.0, -0.4, 0.0), people=(person_at(store, 2.3, lane),)
    )
    assert plan.phase == Phase.YIELD
    assert plan.stop_at_goal
    assert plan.step_side == "right"
    # the person moves over to the free side: the robot slides on, on its side - after the
    # 1 s hysteresis (at most one change of decision per person per second)
    plan = planner.update(
        t_s=0.4, pose=pose, velocity=Twist(), people=(person_at(store, 2.2, 0.3),)
    )
    assert plan.phase == Phase.YIELD
    plan = planner.update(
        t_s=1.3, pose=pose, velocity=Twist(), people=(person_at(store, 2.2, 0.3),)
    )
    assert plan.phase == Phase.SLIDE
    _, lateral = store.aisle("left").to_frame(plan.goal.x_m, plan.goal.y_m)
    assert lateral == pytest.approx(lane)


def test_crossing_time_is_distance_over_relative_speed() -> None:
    person = PersonEstimate(1, 0.0, 3.0, 0.0, -1.0, 0.0)
    t, closing = crossing_time_s(
        robot_x_m=0.0, robot_y_m=0.0, robot_velocity=Twist(0.0, 0.5, 0.0), person=person
    )
    assert t == pytest.approx(2.0)
    assert closing == pytest.approx(1.5)
    receding = PersonEstimate(1, 0.0, 3.0, 0.0, 1.0, 0.0)
    t, _ = crossing_time_s(robot_x_m=0.0, robot_y_m=0.0, robot_velocity=Twist(), person=receding)
    assert math.isinf(t)


def test_goal_reached_is_idle(store) -> None:
    planner = make_planner(store)
    goal = store.place("bottom_of_left_aisle").pose
    plan = planner.update(t_s=0.0, pose=goal, velocity=Twist(), people=())
    assert plan.phase == Phase.IDLE
    assert planner.goal is None


def test_every_planner_phase_is_a_phase_the_robot_link_accepts() -> None:
    from study_app.robot.link.messages import PHASES

    assert {str(p) for p in Phase} <= set(PHASES)
