"""Crossing metrics on hand-made telemetry with known answers."""

from __future__ import annotations

import math

import pytest

from study_app.robot.metrics import crossing_metrics
from study_app.robot.types import (
    Condition,
    CrossingMetrics,
    PersonState,
    Pose,
    TelemetrySample,
    Twist,
    VelocityCommand,
)

DOWN = -math.pi / 2


def synthetic(
    store, *, wobble_m: float = 0.0, rotate: bool = True, max_yaw_deg: float = 60.0
) -> list[TelemetrySample]:
    """Robot down the left aisle at 0.4 m/s on the right lane, person up at 1.0 m/s.

    Step from t = 1.0 to 1.5 s, rotation from 2.0 s reaching 60 deg linearly at 3.5 s,
    crossing when s_robot = s_person.
    """
    aisle = store.aisle("left")
    samples = []
    for k in range(80):
        t = 0.1 * k
        s_r = 0.4 * t
        lateral = -0.165 if t >= 1.5 else (-0.165 * max(0.0, t - 1.0) / 0.5)
        lateral += wobble_m * math.sin(2 * math.pi * 2.0 * t)  # 2 Hz wobble
        x, y = aisle.from_frame(s_r, lateral)
        yaw = 0.0
        if rotate and t >= 2.0:
            yaw = math.radians(min(max_yaw_deg, 40.0 * (t - 2.0)))
        phase = "free" if t < 1.0 else ("step" if t < 1.5 else "slide")
        s_p = 5.0 - 1.0 * t
        px, py = aisle.from_frame(s_p, 0.29)
        person = PersonState(px, py, math.pi / 2, 0.0, 1.0, 1.2, 0.45, 0.25, "pass")
        samples.append(
            TelemetrySample(
                t_s=10.0 + t,  # metrics count from the first sample
                robot_pose=Pose(x, y, DOWN + yaw),
                robot_velocity=Twist(0.0, -0.4, 0.0),
                command=VelocityCommand(0.4, 0.0, 0.0),
                phase=phase,
                rotation_state="rotating" if rotate and t >= 2.0 else "none",
                t_cross_s=1.75 if rotate and abs(t - 2.0) < 1e-9 else None,
                step_side="right" if t >= 1.0 else None,
                person_truth=person,
                clearance_wall_m=0.475 - 0.27 + lateral if lateral < 0 else 0.2,
            )
        )
    return samples


def test_times_distances_and_angles(store) -> None:
    m = crossing_metrics(synthetic(store), world=store, aisle="left", condition=Condition())
    assert m.step_start_s == pytest.approx(1.0)
    assert m.step_end_s == pytest.approx(1.5)
    assert m.step_side == "right"
    # distance at the step: along 5.0 - 1.0 - 0.4 = 3.6, across 0.29 - 0
    assert m.step_start_distance_m == pytest.approx(math.hypot(3.6, 0.29), abs=1e-3)
    # crossing: 0.4 t = 5 - t -> t = 3.571 s
    assert m.crossing_s == pytest.approx(5.0 / 1.4, abs=1e-3)
    assert m.rotation_start_s == pytest.approx(2.0)
    assert m.rotation_start_t_cross_s == pytest.approx(1.75)
    assert m.heading_at_crossing_deg == pytest.approx(60.0)
    assert m.max_heading_deg == pytest.approx(60.0)
    # 95% of 60 deg = 57 deg at t = 2 + 57/40 = 3.425 s
    assert m.rotation_done_before_crossing_s == pytest.approx(5.0 / 1.4 - 3.425, abs=1e-3)
    assert m.robot_speed_at_crossing_mps == pytest.approx(0.4)
    assert m.slide_distance_m == pytest.approx(0.4 * (5.0 / 1.4 - 1.5), abs=1e-3)
    assert m.robot_stopped_s == 0.0
    assert m.person_got_past
    assert not m.collision and m.min_clearance_m is not None and m.min_clearance_m > 0
    assert not m.reached_goal and m.time_to_goal_s is None
    assert not m.returned_to_middle
    assert CrossingMetrics.from_dict(m.to_dict()) == m


def test_lateral_jitter_measures_wobble(store) -> None:
    smooth = crossing_metrics(synthetic(store), world=store, aisle="left", condition=Condition())
    wobbly = crossing_metrics(
        synthetic(store, wobble_m=0.05), world=store, aisle="left", condition=Condition()
    )
    assert smooth.lateral_jitter_m < 1e-3
    # a 2 Hz sine of 5 cm amplitude averages out over 1 s: the residual RMS is 5 cm / sqrt(2)
    assert wobbly.lateral_jitter_m == pytest.approx(0.05 / math.sqrt(2), rel=0.15)


def test_heading_sign_follows_the_open_side(store) -> None:
    samples = synthetic(store)
    # the same turn after a step to the LEFT is a closed rotation: negative
    flipped = [
        TelemetrySample.from_dict({**s.to_dict(), "step_side": "left" if s.step_side else None})
        for s in samples
    ]
    m = crossing_metrics(flipped, world=store, aisle="left", condition=Condition())
    assert m.heading_at_crossing_deg == pytest.approx(-60.0)


def test_bad_input(store) -> None:
    with pytest.raises(ValueError, match="at least 2 samples"):
        crossing_metrics([], world=store, aisle="left", condition=Condition())
    with pytest.raises(ValueError, match="unknown aisle"):
        crossing_metrics(synthetic(store), world=store, aisle="x", condition=Condition())


def beside(store, *, robot_speed_mps: float, gap_m: float, behaviour: str, ticks: int = 30):
    """The robot on the aisle's centre line, a person square to it ``gap_m`` ahead of its
    footprint (chest towards it), the robot moving along the aisle at ``robot_speed_mps``."""
    aisle = store.aisle("left")
    samples = []
    for k in range(ticks):
        s_r = 3.0 + robot_speed_mps * 0.1 * k
        x, y = aisle.from_frame(s_r, 0.0)
        px, py = aisle.from_frame(s_r + 0.27 + 0.125 + gap_m, 0.0)
        person = PersonState(
            px, py, aisle.heading_rad + math.pi, 0.0, 0.0, 0.0, 0.45, 0.25, behaviour
        )
        samples.append(
            TelemetrySample(
                t_s=0.1 * k,
                robot_pose=Pose(x, y, aisle.heading_rad),
                robot_velocity=Twist(*[robot_speed_mps * c for c in aisle.direction], 0.0),
                command=VelocityCommand(robot_speed_mps, 0.0, 0.0),
                phase="slide",
                person_truth=person,
            )
        )
    return samples


def test_a_contact_while_the_robot_moves_is_a_moving_contact(store) -> None:
    moving = crossing_metrics(
        beside(store, robot_speed_mps=0.2, gap_m=0.005, behaviour="walk"),
        world=store,
        aisle="left",
        condition=Condition(),
    )
    assert (moving.contacts, moving.moving_contacts) == (1, 1)  # one episode, not 30 ticks
    assert moving.contact_robot_speeds_mps == pytest.approx((0.2,))
    standing = crossing_metrics(
        beside(store, robot_speed_mps=0.0, gap_m=0.005, behaviour="walk"),
        world=store,
        aisle="left",
        condition=Condition(),
    )
    assert (standing.contacts, standing.moving_contacts) == (1, 0)
    apart = crossing_metrics(
        beside(store, robot_speed_mps=0.2, gap_m=0.03, behaviour="walk"),
        world=store,
        aisle="left",
        condition=Condition(),
    )
    assert apart.contacts == 0
    back = CrossingMetrics.from_dict(moving.to_dict())
    assert back == moving


def test_people_who_have_left_are_nobodys_neighbour(store) -> None:
    # regression (issue 21): someone whose walk is over counted into personal and intimate
    # space, and as a contact, for as long as the robot stood beside where they ended
    gone = crossing_metrics(
        beside(store, robot_speed_mps=0.0, gap_m=0.005, behaviour="done"),
        world=store,
        aisle="left",
        condition=Condition(),
    )
    assert gone.personal_space_s == gone.intimate_space_s == 0.0
    assert gone.contacts == 0
    here = crossing_metrics(
        beside(store, robot_speed_mps=0.0, gap_m=0.005, behaviour="walk"),
        world=store,
        aisle="left",
        condition=Condition(),
    )
    assert here.personal_space_s == pytest.approx(3.0)


@pytest.mark.parametrize("max_yaw_deg", [1.7, 20.0, 45.0])
def test_a_rotation_that_never_reached_its_angle_is_not_in_time(store, max_yaw_deg) -> None:
    # regression (issue 21): "done" meant 95 % of however far the turn got, so a turn cut off
    # at 1.7-45 deg was "in time"; and the condition check counted it as shown
    from study_app.robot.condition_check import check_condition

    samples = synthetic(store, max_yaw_deg=max_yaw_deg)
    condition = Condition.from_switches(rotation=True, slide=True)
    m = crossing_metrics(samples, world=store, aisle="left", condition=condition)
    assert m.rotation_timing is not None and m.rotation_timing.startswith("not reached")
    assert m.rotation_done_before_crossing_s is None
    check = check_condition(condition=condition, metrics=m, samples=samples)
    assert not check.shown
    assert any("rotation on" in r for r in check.reasons)
    full = crossing_metrics(synthetic(store), world=store, aisle="left", condition=condition)
    assert full.rotation_timing == "in time"


def test_the_late_rotation_is_judged_against_the_conditions_angle() -> None:
    from study_app.robot.metrics import TURN_60_DEG_S, _turn_s

    assert _turn_s(60.0) == TURN_60_DEG_S  # the paper's figure, unchanged
    # 1 rad/s, 2 rad/s^2: 30 deg is a triangular profile (2 sqrt(a / 2)), 90 deg trapezoidal
    assert _turn_s(30.0) == pytest.approx(TURN_60_DEG_S * 1.0234 / 1.5472, rel=1e-3)
    assert _turn_s(90.0) == pytest.approx(TURN_60_DEG_S * 2.0708 / 1.5472, rel=1e-3)
