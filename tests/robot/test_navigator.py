"""The PID navigator's limits (docs/paper.md §2 and §5) and the base's kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study_app.robot.navigator import Contact, Navigator
from study_app.robot.params import RobotParams
from study_app.robot.planner import Phase, Plan
from study_app.robot.robot_model import RobotState, body_to_world, step_robot, world_to_body
from study_app.robot.sim.base import BaseParams, SimulatedBase
from study_app.robot.types import PersonEstimate, Pose, Twist, VelocityCommand

PARAMS = RobotParams()
DT = 0.1


def drive(plan_for, *, ticks: int, start: Pose = Pose(0.0, 0.0, 0.0), people=(), contacts=()):
    """Run navigator + base; ``plan_for(pose)`` gives the plan each tick."""
    nav = Navigator(params=PARAMS, dt_s=DT)
    state = RobotState(start, Twist())
    states = [state]
    outputs = []
    for _ in range(ticks):
        out = nav.compute(
            pose=state.pose,
            velocity=state.velocity,
            plan=plan_for(state.pose),
            people=people,
            contacts=contacts,
        )
        outputs.append(out)
        state = step_robot(state, out.command, dt_s=DT, body=PARAMS.body)
        states.append(state)
    return states, outputs


def goal_plan(goal: Pose, *, speed: float = 1.5, stop: bool = True, travel: float = 0.0):
    def plan_for(pose: Pose) -> Plan:
        return Plan(Phase.FREE, (pose, goal), speed, travel, stop)

    return plan_for


def test_speed_is_limited_as_a_vector_and_the_line_is_straight() -> None:
    goal = Pose(3.0, 3.0, 0.0)
    states, _ = drive(goal_plan(goal, speed=0.6, travel=math.pi / 4), ticks=80)
    speeds = [s.velocity.speed_mps for s in states]
    assert max(speeds) == pytest.approx(0.6, abs=1e-6)  # per-axis limits would give 0.85
    # a straight line at the goal: x == y all the way
    assert max(abs(s.pose.x_m - s.pose.y_m) for s in states) < 1e-6


def test_acceleration_limits_and_stop_at_the_goal() -> None:
    goal = Pose(2.0, 0.0, 0.0)
    states, _ = drive(goal_plan(goal, speed=0.6), ticks=80)
    accels = [
        math.hypot(b.velocity.vx_mps - a.velocity.vx_mps, b.velocity.vy_mps - a.velocity.vy_mps)
        / DT
        for a, b in zip(states, states[1:], strict=False)
    ]
    assert max(accels) <= PARAMS.body.max_linear_accel_mps2 + 1e-6
    end = states[-1]
    assert end.pose.x_m == pytest.approx(2.0, abs=0.03)
    assert end.pose.x_m <= 2.0 + 0.005  # no overshoot
    assert end.velocity.speed_mps < 0.01


def test_sixty_degree_turn_takes_about_1_55_s_within_the_angular_limits() -> None:
    target = math.radians(60.0)
    states, _ = drive(goal_plan(Pose(0.0, 0.0, target), speed=0.0), ticks=30)
    omegas = [s.velocity.omega_radps for s in states]
    assert max(abs(w) for w in omegas) <= PARAMS.body.max_angular_speed_radps + 1e-9
    alphas = [abs(b - a) / DT for a, b in zip(omegas, omegas[1:], strict=False)]
    assert max(alphas) <= PARAMS.body.max_angular_accel_radps2 + 1e-6
    reached = next(i for i, s in enumerate(states) if s.pose.theta_rad >= 0.95 * target) * DT
    assert 1.1 <= reached <= 1.6  # inside the paper's 1.8 s window
    assert max(s.pose.theta_rad for s in states) <= target + math.radians(2.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("turn_deg", [60.0, -60.0, 30.0])
def test_turn_on_a_late_jerk_limited_base_does_not_overshoot(turn_deg: float, seed: int) -> None:
    # the honest base (sim/base.py): 20 ms latency, velocity loop, jerk limit, noisy odometry
    target = math.radians(turn_deg)
    base = SimulatedBase(
        state=RobotState(Pose(0.0, 0.0, 0.0), Twist()),
        body=PARAMS.body,
        dt_s=DT,
        rng=np.random.default_rng(seed),
        params=BaseParams(),
    )
    nav = Navigator(params=PARAMS, dt_s=DT)
    headings = []
    for _ in range(40):
        out = nav.compute(
            pose=base.state.pose,
            velocity=base.odometry(),
            plan=goal_plan(Pose(0.0, 0.0, target), speed=0.0)(base.state.pose),
        )
        base.step(out.command)
        headings.append(base.state.pose.theta_rad)
    sign = math.copysign(1.0, target)
    overshoot_deg = math.degrees(max(sign * (h - target) for h in headings))
    assert overshoot_deg <= 2.0  # tuned for the exact base it was ~6.5 degrees at 60
    reached = next(i for i, h in enumerate(headings) if sign * h >= 0.95 * abs(target)) * DT
    assert reached <= 1.7  # still inside the paper's 1.8 s window
    # settled: no ringing around the goal
    assert max(abs(h - target) for h in headings[-15:]) <= math.radians(0.5)


def test_lateral_step_is_smooth_and_does_not_overshoot() -> None:
    # travel along +x, goal 0.4 m ahead on a lane 0.165 m to the right (a step)
    def plan_for(pose: Pose) -> Plan:
        return Plan(Phase.STEP, (pose, Pose(pose.x_m + 0.4, -0.165, 0.0)), 0.4, 0.0, False)

    states, _ = drive(plan_for, ticks=40)
    ys = [s.pose.y_m for s in states]
    assert min(ys) >= -0.165 - 0.005
    assert ys[-1] == pytest.approx(-0.165, abs=0.005)
    vys = [s.velocity.vy_mps for s in states]
    lateral_accels = [abs(b - a) / DT for a, b in zip(vys, vys[1:], strict=False)]
    assert max(lateral_accels) <= PARAMS.navigator.max_lateral_accel_mps2 + 1e-6
    assert max(abs(v) for v in vys) <= PARAMS.navigator.max_lateral_speed_mps + 1e-6


def test_safety_stop_in_front_of_a_person_in_the_path() -> None:
    person = PersonEstimate(1, 2.0, 0.0, 0.0, 0.0, 0.02)
    goal = Pose(5.0, 0.0, 0.0)
    states, outputs = drive(goal_plan(goal, speed=0.6, stop=False), ticks=60, people=(person,))
    front = max(s.pose.x_m for s in states)
    reach = PARAMS.body.footprint_radius_m + PARAMS.navigator.people_safety_radius_m
    assert front <= 2.0 - reach
    assert states[-1].velocity.speed_mps < 0.02
    assert any(o.safety_stop for o in outputs)


def test_person_passing_alongside_does_not_stop_the_robot() -> None:
    person = PersonEstimate(1, 1.0, 0.45, -1.0, 0.0, 0.02)  # beside the robot's path
    states, outputs = drive(
        goal_plan(Pose(5.0, 0.0, 0.0), speed=0.4, stop=False), ticks=20, people=(person,)
    )
    assert states[-1].velocity.speed_mps == pytest.approx(0.4)
    assert not any(o.safety_stop for o in outputs)


def test_contact_guard_removes_motion_into_an_obstacle() -> None:
    nav = Navigator(params=PARAMS, dt_s=DT)
    pose = Pose(0.0, 0.0, 0.0)
    plan = Plan(Phase.FREE, (pose, Pose(0.0, -1.0, 0.0)), 0.6, 0.0, False)
    wall = Contact(clearance_m=0.01, direction_x=0.0, direction_y=-1.0)  # wall to the right
    out = nav.compute(pose=pose, velocity=Twist(), plan=plan, contacts=(wall,))
    assert out.world_velocity.vy_mps >= -1e-9
    assert out.safety_stop


def test_base_clamps_to_hardware_limits_and_frames_round_trip() -> None:
    state = RobotState(Pose(0.0, 0.0, 0.3), Twist())
    out = step_robot(state, VelocityCommand(5.0, 0.0, 5.0), dt_s=DT, body=PARAMS.body)
    assert out.velocity.speed_mps == pytest.approx(PARAMS.body.max_linear_accel_mps2 * DT)
    assert out.velocity.omega_radps == pytest.approx(PARAMS.body.max_angular_accel_radps2 * DT)
    cmd = VelocityCommand(0.3, -0.2, 0.1)
    world = body_to_world(cmd, 1.1)
    back = world_to_body(world.vx_mps, world.vy_mps, world.omega_radps, 1.1)
    assert (back.vx_mps, back.vy_mps) == pytest.approx((0.3, -0.2))
    with pytest.raises(ValueError, match="dt_s"):
        step_robot(state, cmd, dt_s=0.0, body=PARAMS.body)


def honest_drive(
    plan_for, *, ticks: int, seed: int, contacts_for=lambda pose: (), base_params=BaseParams()
):
    """Run navigator + the honest base (latency, velocity loop, jerk limit, noisy odometry)."""
    base = SimulatedBase(
        state=RobotState(Pose(0.0, 0.0, 0.0), Twist()),
        body=PARAMS.body,
        dt_s=DT,
        rng=np.random.default_rng(seed),
        params=base_params,
    )
    nav = Navigator(params=PARAMS, dt_s=DT)
    states = [base.state]
    for _ in range(ticks):
        pose = base.state.pose
        out = nav.compute(
            pose=pose, velocity=base.odometry(), plan=plan_for(pose), contacts=contacts_for(pose)
        )
        base.step(out.command)
        states.append(base.state)
    return states


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lateral_step_on_a_late_base_stops_on_the_lane(seed: int) -> None:
    # the base moves on for ~0.1 s after each command: braking for it keeps the step from
    # ending past the lane, towards the shelf (it ended ~1.3 cm past it)
    lane_y = -0.165

    def plan_for(pose: Pose) -> Plan:
        return Plan(Phase.STEP, (pose, Pose(pose.x_m + 0.25, lane_y, 0.0)), 0.4, 0.0, False)

    states = honest_drive(plan_for, ticks=40, seed=seed)
    assert min(s.pose.y_m for s in states) >= lane_y - 0.004
    assert states[-1].pose.y_m == pytest.approx(lane_y, abs=0.005)


@pytest.mark.parametrize("latency_s", [0.02, 0.07, 0.12])
def test_stop_at_the_goal_on_a_base_later_than_the_navigator_knows(latency_s: float) -> None:
    # over DDS under load a command can reach the base one tick (0.1 s) later than on the
    # nominal base (latency 0.02 s): the goal braking leaves room for what the base still
    # does during its lag, so the robot neither runs past the goal nor backs up onto it
    # (before: 1.9 / 4.7 / 7.5 cm past, backing up at up to 0.21 m/s; the crossing metrics
    # counted the reversal as a stop)
    goal = Pose(3.0, 0.0, 0.0)
    states = honest_drive(
        goal_plan(goal, speed=0.6), ticks=90, seed=0, base_params=BaseParams(latency_s=latency_s)
    )
    assert max(s.pose.x_m for s in states) <= goal.x_m + 0.005
    reversing = [s for s in states[10:] if s.velocity.vx_mps < -0.01]
    assert not reversing
    assert states[-1].pose.x_m == pytest.approx(goal.x_m, abs=0.02)


@pytest.mark.parametrize("turn_deg", [60.0, -60.0])
def test_sliding_while_turning_keeps_the_lane_on_a_late_base(turn_deg: float) -> None:
    # slide along +x at 0.4 m/s and turn 60 degrees: a body-frame command resolved at the
    # heading of its tick would be executed while the base turns on, i.e. sideways drift
    target = math.radians(turn_deg)

    def plan_for(pose: Pose) -> Plan:
        return Plan(Phase.SLIDE, (pose, Pose(pose.x_m + 0.5, 0.0, target)), 0.4, 0.0, False)

    states = honest_drive(plan_for, ticks=40, seed=0)
    assert max(abs(s.pose.y_m) for s in states) <= 0.004


def wall_on_the_right(wall_y_m: float):
    """The bottom range finders' nearest point of a wall along y = ``wall_y_m`` (< 0)."""

    def contacts_for(pose: Pose) -> tuple[Contact, ...]:
        gap = pose.y_m - wall_y_m - PARAMS.body.footprint_radius_m
        return (Contact(clearance_m=gap, direction_x=0.0, direction_y=-1.0),)

    return contacts_for


def test_range_finders_bound_the_lane_on_the_step_side() -> None:
    # the estimate puts the lane 2.5 cm too close to the shelf (a localisation bias): the
    # robot still stops at the clearance the range finders measure
    clearance = PARAMS.planner.wall_clearance_m
    wall_y = -(PARAMS.body.footprint_radius_m + 0.2)  # the lane is at y = -0.2 + clearance
    biased_lane_y = -0.2 + clearance - 0.025

    def plan_for(pose: Pose) -> Plan:
        goal = Pose(pose.x_m + 0.5, biased_lane_y, 0.0)
        return Plan(Phase.SLIDE, (pose, goal), 0.4, 0.0, False, step_side="right")

    states, _ = drive(plan_for, ticks=40, contacts=())
    assert states[-1].pose.y_m == pytest.approx(biased_lane_y, abs=0.003)  # no sensor: no bound
    contacts_for = wall_on_the_right(wall_y)
    states = honest_drive(plan_for, ticks=40, seed=0, contacts_for=contacts_for)
    gaps = [contacts_for(s.pose)[0].clearance_m for s in states]
    assert min(gaps) >= clearance - 0.004
    assert gaps[-1] == pytest.approx(clearance, abs=0.004)


def test_held_robot_too_close_to_the_shelf_moves_off_only_beyond_the_lane_tolerance() -> None:
    nav_params = PARAMS.planner
    pose = Pose(0.0, 0.0, 0.0)
    plan = Plan(Phase.WAIT, (pose, pose), 0.4, 0.0, True, step_side="right")
    for gap, moves in (
        (nav_params.wall_clearance_m - 0.5 * nav_params.lane_tolerance_m, False),
        (nav_params.wall_clearance_m - 2.0 * nav_params.lane_tolerance_m, True),
    ):
        nav = Navigator(params=PARAMS, dt_s=DT)
        wall = Contact(clearance_m=gap, direction_x=0.0, direction_y=-1.0)
        outs = [nav.compute(pose=pose, velocity=Twist(), plan=plan, contacts=(wall,))]
        outs += [nav.compute(pose=pose, velocity=Twist(), plan=plan, contacts=(wall,))]
        vy = outs[-1].world_velocity.vy_mps
        assert (vy > 0.005) if moves else (abs(vy) < 1e-9)
