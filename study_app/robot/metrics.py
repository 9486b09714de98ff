"""Crossing metrics from a task's telemetry: the one function the CLI and the app both use.

``crossing_metrics(samples, world=..., aisle=..., condition=...)`` works on any list of
:class:`~study_app.robot.types.TelemetrySample` of one task in one aisle - simulated or a
real robot's - and returns :class:`~study_app.robot.types.CrossingMetrics`.

Definitions (times in seconds from the first sample):

- *direction of travel*: along the aisle, in the direction the robot moved through it;
  *yaw*: body heading relative to it, positive towards the open side (away from the wall
  the robot stepped to);
- *crossing*: the moment the person's centre passes the robot's centre along the aisle
  (interpolated between samples);
- clearances are gaps between the robot's disc and the person's ellipse (or the walls),
  re-evaluated at 5 sub-steps between samples when the two are close;
- ``lateral_jitter_m``: RMS of the lateral position about its 1 s centred moving average,
  over the free-navigation, approach, slide, pass and wait parts (windows that contain a
  step or a return to the middle are left out).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from study_app.robot.geometry import ellipse_circle_clearance, wrap_angle
from study_app.robot.types import Condition, CrossingMetrics, PersonState, TelemetrySample
from study_app.robot.world import World

STEP_PHASES = ("slow_down", "step")
JITTER_PHASES = ("free", "approach", "slide", "pass", "wait")


def _interp(t0: float, v0: float, t1: float, v1: float, t: float) -> float:
    return v0 if t1 == t0 else v0 + (v1 - v0) * (t - t0) / (t1 - t0)


def _person_clearance(person: PersonState, x: float, y: float, radius_m: float) -> float:
    angle = person.heading_rad + math.pi / 2 + person.shoulder_turn_rad
    return ellipse_circle_clearance(
        person.x_m, person.y_m, angle, person.breadth_m / 2, person.depth_m / 2, x, y, radius_m
    )


def _fine_min_clearance(samples: Sequence[TelemetrySample], radius_m: float) -> float | None:
    best: float | None = None
    previous: TelemetrySample | None = None
    for sample in samples:
        person = sample.person_truth
        if person is None:
            previous = None
            continue
        c = sample.clearance_person_m
        if c is None:
            c = _person_clearance(person, sample.robot_pose.x_m, sample.robot_pose.y_m, radius_m)
        best = c if best is None else min(best, c)
        if previous is not None and previous.person_truth is not None and c < 1.0:
            p0, p1 = previous.person_truth, person
            r0, r1 = previous.robot_pose, sample.robot_pose
            for k in range(1, 5):
                f = k / 5
                mid = PersonState(
                    x_m=p0.x_m + f * (p1.x_m - p0.x_m),
                    y_m=p0.y_m + f * (p1.y_m - p0.y_m),
                    heading_rad=p0.heading_rad + f * wrap_angle(p1.heading_rad - p0.heading_rad),
                    vx_mps=0.0,
                    vy_mps=0.0,
                    shoulder_turn_rad=p0.shoulder_turn_rad
                    + f * (p1.shoulder_turn_rad - p0.shoulder_turn_rad),
                    breadth_m=p1.breadth_m,
                    depth_m=p1.depth_m,
                )
                x = r0.x_m + f * (r1.x_m - r0.x_m)
                y = r0.y_m + f * (r1.y_m - r0.y_m)
                best = min(best, _person_clearance(mid, x, y, radius_m))
        previous = sample
    return best


def crossing_metrics(
    samples: Sequence[TelemetrySample],
    *,
    world: World,
    aisle: str,
    condition: Condition,
    robot_radius_m: float = 0.27,
    collision_clearance_m: float = 0.0,
    stopped_speed_mps: float = 0.05,
    middle_tolerance_m: float = 0.03,
) -> CrossingMetrics:
    """Measure one crossing task.

    Parameters
    ----------
    samples
        The task's telemetry, in time order (at least two samples).
    world, aisle
        The map and the name of the aisle the crossing happened in.
    condition
        The 2 x 2 cell the robot ran (reported back as ``condition``).
    robot_radius_m
        Footprint radius, for clearances the samples do not carry.
    collision_clearance_m
        A gap at or below this counts as a collision (0 = touching).
    stopped_speed_mps
        Below this the robot counts as stopped.
    middle_tolerance_m
        "Returned to the middle" means within this of the aisle's centre line.

    Raises
    ------
    ValueError
        Fewer than two samples, or an unknown aisle.
    """
    if len(samples) < 2:
        raise ValueError(f"crossing_metrics needs at least 2 samples, got {len(samples)}")
    lane = world.aisle(aisle)
    t0 = samples[0].t_s
    dt = samples[1].t_s - samples[0].t_s
    times = [s.t_s - t0 for s in samples]
    frames = [lane.to_frame(s.robot_pose.x_m, s.robot_pose.y_m) for s in samples]
    forward = frames[-1][0] >= frames[0][0]
    sign_s = 1.0 if forward else -1.0
    travel_heading = lane.heading_rad if forward else wrap_angle(lane.heading_rad + math.pi)
    s_robot = [sign_s * f[0] for f in frames]
    l_robot = [sign_s * f[1] for f in frames]
    speeds = [s.robot_velocity.speed_mps for s in samples]

    # ---- step
    step_i = next((i for i, s in enumerate(samples) if s.phase in STEP_PHASES), None)
    step_start_s = step_side = step_distance = step_end_s = None
    step_end_i = None
    if step_i is not None:
        step_start_s = times[step_i]
        step_side = samples[step_i].step_side
        person = samples[step_i].person_truth
        if person is not None:
            pose = samples[step_i].robot_pose
            step_distance = math.hypot(person.x_m - pose.x_m, person.y_m - pose.y_m)
        step_end_i = next(
            (i for i in range(step_i, len(samples)) if samples[i].phase not in STEP_PHASES), None
        )
        if step_end_i is not None:
            step_end_s = times[step_end_i]
    open_sign = -1.0 if step_side == "left" else 1.0
    yaw = [
        open_sign * math.degrees(wrap_angle(s.robot_pose.theta_rad - travel_heading))
        for s in samples
    ]

    # ---- crossing
    crossing_s = heading_at_crossing = speed_at_crossing = None
    crossing_i = None
    person_s: list[float | None] = []
    for s in samples:
        p = s.person_truth
        person_s.append(None if p is None else sign_s * lane.to_frame(p.x_m, p.y_m)[0])
    for i in range(1, len(samples)):
        a, b = person_s[i - 1], person_s[i]
        if a is None or b is None:
            continue
        gap0 = a - s_robot[i - 1]
        gap1 = b - s_robot[i]
        if gap0 > 0 >= gap1:
            f = gap0 / (gap0 - gap1)
            crossing_s = times[i - 1] + f * (times[i] - times[i - 1])
            heading_at_crossing = yaw[i - 1] + f * (yaw[i] - yaw[i - 1])
            speed_at_crossing = speeds[i - 1] + f * (speeds[i] - speeds[i - 1])
            crossing_i = i
            break
    person_got_past = False
    if crossing_i is not None:
        person_got_past = any(
            ps is not None and ps < s_robot[j] - 0.5
            for j, ps in enumerate(person_s[crossing_i:], start=crossing_i)
        )

    # ---- rotation
    rot_i = next((i for i, s in enumerate(samples) if s.rotation_state == "rotating"), None)
    rotation_start_s = rotation_t_cross = rotation_done_before = None
    if rot_i is not None:
        rotation_start_s = times[rot_i]
        rotation_t_cross = samples[rot_i].t_cross_s
        end_i = next(
            (
                i
                for i in range(rot_i, len(samples))
                if samples[i].rotation_state in ("unwinding", "none")
            ),
            len(samples),
        )
        final_angle = max(yaw[rot_i:end_i]) if end_i > rot_i else yaw[rot_i]
        target = 0.95 * final_angle
        reach_s = None
        for i in range(max(rot_i, 1), end_i):
            if yaw[i] >= target:
                reach_s = _interp(yaw[i - 1], times[i - 1], yaw[i], times[i], target)
                break
        if reach_s is not None and crossing_s is not None:
            rotation_done_before = crossing_s - reach_s

    # ---- slide, stops, goal
    slide_distance = None
    if step_end_i is not None and crossing_i is not None and crossing_s is not None:
        s_cross = _interp(
            times[crossing_i - 1],
            s_robot[crossing_i - 1],
            times[crossing_i],
            s_robot[crossing_i],
            crossing_s,
        )
        slide_distance = s_cross - s_robot[step_end_i]
    goal_i = next((i for i in range(1, len(samples)) if samples[i].phase == "idle"), None)
    reached_goal = goal_i is not None
    time_to_goal = times[goal_i] if goal_i is not None else None
    stop_end = goal_i if goal_i is not None else len(samples)
    if goal_i is not None:
        # the last ticks of braking onto the goal are arriving, not stopping (the planner
        # declares "idle" from the measured speed, which may lag the true one by a tick)
        rest = samples[goal_i].robot_pose
        while stop_end > 0 and samples[stop_end - 1].robot_pose.distance_to(rest) < 0.05:
            stop_end -= 1
    robot_stopped = 0.0
    if step_i is not None:
        robot_stopped = dt * sum(
            1 for i in range(step_i, stop_end) if speeds[i] < stopped_speed_mps
        )
    after = crossing_i if crossing_i is not None else step_end_i
    returned = False
    if after is not None:
        returned = any(abs(l_robot[i]) <= middle_tolerance_m for i in range(after, len(samples)))

    # ---- lateral jitter about a 1 s centred moving average
    half = max(1, round(0.5 / dt)) if dt > 0 else 5
    residuals = []
    in_scope = [s.phase in JITTER_PHASES for s in samples]
    for i in range(half, len(samples) - half):
        # only where the whole window is steady motion: a deliberate step or return is not
        # wobble
        if not all(in_scope[i - half : i + half + 1]):
            continue
        window = l_robot[i - half : i + half + 1]
        residuals.append(l_robot[i] - sum(window) / len(window))
    jitter = math.sqrt(sum(r * r for r in residuals) / len(residuals)) if residuals else 0.0

    # ---- the person
    person_speeds = [
        (i, s.person_truth.speed_mps) for i, s in enumerate(samples) if s.person_truth is not None
    ]
    person_min_speed = None
    person_waited = 0.0
    max_turn = None
    if person_speeds:
        cruise = 0.8 * max(v for _, v in person_speeds)
        started = next((k for k, (_, v) in enumerate(person_speeds) if v >= cruise), None)
        if started is not None:
            end_t = (crossing_s + 1.0) if crossing_s is not None else math.inf
            window_speeds = [v for i, v in person_speeds[started:] if times[i] <= end_t]
            person_min_speed = min(window_speeds) if window_speeds else None
            person_waited = dt * sum(
                1
                for i, v in person_speeds[started:]
                if v < stopped_speed_mps
                and getattr(samples[i].person_truth, "behaviour", "") != "done"
            )
        max_turn = max(
            math.degrees(abs(s.person_truth.shoulder_turn_rad))
            for s in samples
            if s.person_truth is not None
        )

    clearances_wall = [s.clearance_wall_m for s in samples if s.clearance_wall_m is not None]
    min_wall = min(clearances_wall) if clearances_wall else None
    min_clearance = _fine_min_clearance(samples, robot_radius_m)
    collision = (min_clearance is not None and min_clearance <= collision_clearance_m) or (
        min_wall is not None and min_wall <= collision_clearance_m
    )

    def r(value: float | None, digits: int = 3) -> float | None:
        return None if value is None else round(float(value), digits)

    return CrossingMetrics(
        condition=condition,
        collision=bool(collision),
        min_clearance_m=r(min_clearance, 4),
        min_wall_clearance_m=r(min_wall, 4),
        step_start_s=r(step_start_s),
        step_start_distance_m=r(step_distance),
        step_side=step_side,
        step_end_s=r(step_end_s),
        rotation_start_s=r(rotation_start_s),
        rotation_start_t_cross_s=r(rotation_t_cross),
        crossing_s=r(crossing_s),
        heading_at_crossing_deg=r(heading_at_crossing, 2),
        max_heading_deg=round(max(abs(v) for v in yaw), 2),
        rotation_done_before_crossing_s=r(rotation_done_before),
        robot_speed_at_crossing_mps=r(speed_at_crossing),
        slide_distance_m=r(slide_distance),
        robot_stopped_s=round(robot_stopped, 2),
        lateral_jitter_m=round(jitter, 5),
        returned_to_middle=bool(returned),
        reached_goal=bool(reached_goal),
        time_to_goal_s=r(time_to_goal, 2),
        person_min_speed_mps=r(person_min_speed),
        person_waited_s=round(person_waited, 2),
        person_max_shoulder_turn_deg=r(max_turn, 1),
        person_got_past=bool(person_got_past),
        tracking_lost_s=round(dt * sum(1 for s in samples if s.tracking_lost), 2),
        localisation_jumps=sum(
            1
            for i, s in enumerate(samples)
            if s.localisation_jump and (i == 0 or not samples[i - 1].localisation_jump)
        ),
        safety_stops_s=round(dt * sum(1 for s in samples if s.safety_stop), 2),
    )
