"""The step-slide-rotate planner (paper Sec. 4.2-4.3, docs/paper.md §3), updated at 10 Hz.

Two modes:

- **free navigation** - nobody between the robot and its goal: the path is the current pose
  and the current goal (a carrot on the route, or the final goal itself);
- **people avoidance** - a tracked person is between the robot and its goal in the same
  aisle. When they are closer than ``step_start_distance_m`` (4 m) the robot *steps*: it
  first slows down, then moves diagonally to the wall on the side opposite the person,
  facing forward, and commits to that side. Then the *slide-rotate* phase: a temporary goal
  ``slide_lookahead_m`` (0.5 m) ahead along the wall; ``t_cross = d_p / v_r`` and when it
  falls under ``t_cross_threshold_s`` (1.8 s) a 60 degree *open* rotation (towards the
  corridor's centre and the person). After the crossing the robot keeps moving forward,
  turns back and returns to the middle.

The condition switches (paper Sec. 5.2.3), ``PlannerParams.rotation_enabled`` and
``slide_enabled`` (a study condition overrides them): no rotation keeps facing forward;
no slide stops after the step and waits until the person is behind the robot. A person
who walks on the robot's side after the step makes it keep its side and stop in front of them
(``YIELD``) until they move over (paper Sec. 6.1).

This module is the paper's algorithm; ``crowd.py`` decides what the paper does not cover
(no room to cross, people standing, several people, overtakers; issue 9), ``lanes.py`` sorts
the people in an aisle, ``state.py`` holds the state both change. Every number is a
``PlannerParams`` field with its source.

The output is a :class:`Plan`: a path of poses (x, y, theta) whose second pose is the goal
the navigator drives to now, a speed limit, the direction of travel and the current phase.
"""

from __future__ import annotations

import math

from study_app.robot.geometry import wrap_angle
from study_app.robot.params import RobotParams
from study_app.robot.planner.crowd import CROWD_PHASES, CrowdPolicy, braking_distance_m
from study_app.robot.planner.lanes import (
    DEGENERATE_SEGMENT_M,
    LaneFrame,
    lane_for_segment,
    lane_lateral_m,
    scan_lane,
)
from study_app.robot.planner.phases import (
    AVOIDANCE_PHASES,
    HOLD_PHASES,
    Phase,
    Plan,
    RotationState,
)
from study_app.robot.planner.state import Router
from study_app.robot.types import Condition, PersonEstimate, Pose, Twist
from study_app.robot.world import Point, World


def turn_duration_s(angle_rad: float, *, max_speed_radps: float, accel_radps2: float) -> float:
    """Time-optimal rest-to-rest turn by ``angle_rad`` under speed and acceleration limits."""
    angle = abs(angle_rad)
    ramp = max_speed_radps / accel_radps2
    if angle <= max_speed_radps * ramp:  # triangular profile
        return 2.0 * math.sqrt(angle / accel_radps2)
    return 2.0 * ramp + (angle - max_speed_radps * ramp) / max_speed_radps


def crossing_time_s(
    *, robot_x_m: float, robot_y_m: float, robot_velocity: Twist, person: PersonEstimate
) -> tuple[float, float]:
    """``(t_cross_s, closing_speed_mps)`` with ``t_cross = d_p / v_r`` (paper Sec. 4.3).

    ``d_p`` is the robot-person distance and ``v_r`` "the relative speed between the robot
    and the person" - the norm of their relative velocity. Head-on the two are the closing
    speed; as the person comes alongside (a 95 cm aisle keeps them ~0.45 m to the side), the
    distance shrinks more slowly than they approach and ``d_p`` over its own rate of decrease
    would overstate the time left, while ``d_p / |v_rel|`` stays close to it. ``t_cross`` is
    ``inf`` when they are not getting closer (closing speed <= 0).
    """
    rx = person.x_m - robot_x_m
    ry = person.y_m - robot_y_m
    d = math.hypot(rx, ry)
    if d == 0.0:
        return 0.0, 0.0
    rvx = person.vx_mps - robot_velocity.vx_mps
    rvy = person.vy_mps - robot_velocity.vy_mps
    closing = -(rx * rvx + ry * rvy) / d
    relative = math.hypot(rvx, rvy)
    return (d / relative if closing > 0.0 and relative > 0.0 else math.inf), closing


class StepSlideRotatePlanner(CrowdPolicy):
    """Stateful planner; call :meth:`update` once per tick (``1 / rate_hz`` seconds).

    Parameters
    ----------
    world
        The map (aisles give the lane frames).
    params
        All robot parameters; the planner uses ``planner``, ``body`` and ``navigator``.
    condition
        Which of the 2 x 2 behaviours to show; change it with :meth:`set_condition`.
    router
        Routes round an aisle that is blocked (``routing.plan_route``); without it the robot
        reports ``BLOCKED`` instead of taking another way.
    """

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        condition: Condition,
        router: Router | None = None,
    ) -> None:
        super().__init__(world=world, params=params, condition=condition, router=router)
        self.turn_time_s = self._turn_time_s()

    def set_condition(self, condition: Condition) -> None:
        super().set_condition(condition)
        self.turn_time_s = self._turn_time_s()

    def _turn_time_s(self) -> float:
        """How long the open rotation takes with the current parameters."""
        params = self.params
        body = params.body
        return turn_duration_s(
            math.radians(params.planner.rotation_angle_deg),
            max_speed_radps=body.max_angular_speed_radps,
            accel_radps2=body.max_angular_accel_radps2 * params.navigator.angular_decel_fraction,
        )

    # ------------------------------------------------------------------ helpers
    def _carrot(self, x: float, y: float, lookahead_m: float) -> tuple[Point, bool, float, bool]:
        """Point ``lookahead_m`` ahead on the route: (point, is_final, segment heading,
        whether it lies beyond a corner of the route)."""
        route = self._route
        i = self._index
        a, b = route[i - 1], route[i]
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        remaining = lookahead_m
        # project the robot on the current segment, then walk the polyline
        seg_len = math.hypot(b[0] - a[0], b[1] - a[1])
        if seg_len > DEGENERATE_SEGMENT_M:
            t = ((x - a[0]) * (b[0] - a[0]) + (y - a[1]) * (b[1] - a[1])) / seg_len**2
            t = min(1.0, max(0.0, t))
        else:
            t = 1.0
        px, py = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        j = i
        while True:
            bx, by = route[j]
            left = math.hypot(bx - px, by - py)
            if remaining <= left:
                f = remaining / left if left > 0 else 0.0
                return (px + f * (bx - px), py + f * (by - py)), False, heading, j > i
            remaining -= left
            px, py = bx, by
            j += 1
            if j >= len(route):
                return route[-1], True, heading, j - 1 > i

    def _relevant_person(
        self, lane: LaneFrame, s_r: float, s_goal: float, people: tuple[PersonEstimate, ...]
    ) -> tuple[PersonEstimate | None, float, float]:
        """Nearest tracked person to cross in the aisle band between the robot and the goal.

        People walking away in the robot's direction are not crossed (they are followed, or
        let past); once stepped, a person being crossed is watched until well behind.
        """
        planner = self.params.planner
        margin = planner.aisle_entry_margin_m
        band = lane.aisle.width_m / 2 + planner.lane_band_margin_m
        tx, ty = math.cos(lane.heading_rad), math.sin(lane.heading_rad)
        best: PersonEstimate | None = None
        best_s = best_l = 0.0
        best_gap = math.inf
        for person in people:
            s_p, l_p = lane.to_frame(person.x_m, person.y_m)
            if abs(l_p) > band or s_p < -margin or s_p > lane.length_m + margin:
                continue
            if s_p > s_goal + margin:
                continue
            along = person.vx_mps * tx + person.vy_mps * ty
            if along > planner.standing_speed_mps and person.track_id != self._primary_id:
                continue  # walking the robot's way: not someone to cross
            if along > planner.standing_speed_mps and s_p > s_r:
                continue  # the person being crossed turned round and walks away
            gap = s_p - s_r
            # once stepped, keep watching the person until they are well behind
            behind_ok = self.step_side is not None and gap > -planner.watch_behind_m
            if gap <= 0.0 and not behind_ok:
                continue
            if abs(gap) < best_gap:
                best, best_s, best_l, best_gap = person, s_p, l_p, abs(gap)
        return best, best_s, best_l

    # ------------------------------------------------------------------ main update
    def update(
        self, *, t_s: float, pose: Pose, velocity: Twist, people: tuple[PersonEstimate, ...]
    ) -> Plan:
        """Plan for this tick from the localisation pose, odometry and tracked people."""
        planner = self.params.planner
        if self._final is None:
            self.phase = Phase.IDLE
            spot = self._make_way(pose, people) if self._arrived else None
            if spot is not None:  # arrived in an aisle's mouth someone needs: clear it
                aside = Pose(spot[0], spot[1], pose.theta_rad)
                travel = math.atan2(spot[1] - pose.y_m, spot[0] - pose.x_m)
                return Plan(Phase.IDLE, (pose, aside), planner.back_out_speed_mps, travel, True)
            return Plan(Phase.IDLE, (pose, pose), 0.0, pose.theta_rad, True)
        if not self._route:  # no route to the goal (set_unreachable): stay, blocked
            return Plan(self.phase, (pose, pose), 0.0, pose.theta_rad, True, note=self.note)
        x, y = pose.x_m, pose.y_m
        final = self._final
        # advance along the route
        while self._index < len(self._route) - 1 and (
            math.hypot(self._route[self._index][0] - x, self._route[self._index][1] - y)
            < planner.waypoint_tolerance_m
        ):
            self._index += 1
        dist_final = math.hypot(final.x_m - x, final.y_m - y)
        speed = math.hypot(velocity.vx_mps, velocity.vy_mps)
        self._remember_tracks(people, t_s)
        # someone standing on the goal is waited for there, not crossed in the aisle
        occupant = self._goal_occupant(final, people, dist_final)
        if occupant is not None:
            people = tuple(p for p in people if p.track_id != occupant.track_id)
        goal_hold = self._hold_short_of_goal(occupant, x, y, t_s)
        if (
            dist_final < planner.goal_tolerance_m
            and speed < planner.goal_stopped_speed_mps
            and abs(wrap_angle(final.theta_rad - pose.theta_rad))
            < math.radians(planner.goal_heading_tolerance_deg)
            and self.phase not in AVOIDANCE_PHASES
        ):
            self.phase = Phase.IDLE
            self._final = None
            self._arrived = True
            return Plan(Phase.IDLE, (pose, pose), 0.0, pose.theta_rad, True)

        seg_a, seg_b = self._route[self._index - 1], self._route[self._index]
        lane = (
            self._lane
            if self._lane is not None
            else lane_for_segment(self.world, self.params, seg_a, seg_b)
        )
        if self.phase not in AVOIDANCE_PHASES and self.phase != Phase.RETURN:
            self._lane = None
            lane = lane_for_segment(self.world, self.params, seg_a, seg_b)

        person = None
        s_r = l_r = s_p = l_p = 0.0
        t_cross: float | None = None
        if lane is not None:
            s_r, l_r = lane.to_frame(x, y)
            s_goal, _ = lane.to_frame(final.x_m, final.y_m)
            in_range = -planner.aisle_entry_margin_m <= s_r <= lane.length_m
            if in_range or self.phase in AVOIDANCE_PHASES:
                person, s_p, l_p = self._relevant_person(lane, s_r, s_goal, people)
                tx, ty = math.cos(lane.heading_rad), math.sin(lane.heading_rad)
                robot_along = velocity.vx_mps * tx + velocity.vy_mps * ty
                self._robot_along_mps = robot_along
                self._scan = scan_lane(self.params, lane, s_r, l_r, robot_along, people)
            else:
                self._scan = None
            if person is not None:
                tc, _ = crossing_time_s(
                    robot_x_m=x, robot_y_m=y, robot_velocity=velocity, person=person
                )
                if math.hypot(person.x_m - x, person.y_m - y) > planner.people_tracking_range_m:
                    person = None
                else:
                    t_cross = tc if math.isfinite(tc) else None
        if self._stalled(t_s, x, y) and lane is not None:
            self._progress = None
            self.blocked_reason = (
                f"no progress towards the goal for {planner.patience_s:.0f} s: the way is "
                "too tight for the robot or something holds it up"
            )
            self.note = self.blocked_reason
            self._lane = lane
            self._set_phase(Phase.BLOCKED, t_s)
        self._transition(
            t_s=t_s,
            lane=lane,
            person=person,
            s_r=s_r,
            l_r=l_r,
            s_p=s_p,
            l_p=l_p,
            speed=speed,
            t_cross=t_cross,
            pose=pose,
        )
        if lane is None:
            self._scan = None
        # ----------------------------------------------------------- goal for the phase
        phase = self.phase
        heading_free = math.atan2(seg_b[1] - seg_a[1], seg_b[0] - seg_a[0])
        if phase in (Phase.FREE, Phase.APPROACH, Phase.IDLE):
            lookahead = max(planner.slide_lookahead_m, planner.cruise_speed_mps)
            carrot, is_final, heading_free, corner = self._carrot(x, y, lookahead)
            speed_limit = planner.cruise_speed_mps
            if corner and not is_final:
                # a corner of the route is close: slow down and aim closer, so as not to cut
                # the inside corner of a shelf
                lookahead = planner.corner_lookahead_m
                carrot, is_final, heading_free, _ = self._carrot(x, y, lookahead)
                speed_limit = planner.corner_speed_mps
            travel = (
                lane.heading_rad if (lane is not None and phase == Phase.APPROACH) else heading_free
            )
            speed_limit = min(speed_limit, self._follow_speed(lane, s_r))
            if is_final or dist_final <= lookahead:
                goal_xy = (final.x_m, final.y_m)
                stop = True
            else:
                goal_xy = carrot
                stop = False
            if goal_hold is not None and (
                stop or math.hypot(goal_hold[0] - x, goal_hold[1] - y) < dist_final
            ):
                goal_xy = goal_hold
                stop = True
        elif lane is not None:  # avoidance phases only ever start with a lane
            travel = lane.heading_rad
            stop = False
            side = self.step_side or planner.default_step_side
            lane_l = lane_lateral_m(self.params, lane, side)
            if phase == Phase.SLOW_DOWN:
                goal_xy = lane.from_frame(s_r + planner.slide_lookahead_m, l_r)
                speed_limit = planner.step_slowdown_speed_mps
            elif phase == Phase.STEP:
                goal_xy = lane.from_frame(s_r + planner.step_lookahead_m, lane_l)
                speed_limit = planner.step_speed_mps
            elif phase in (Phase.SLIDE, Phase.PASS):
                goal_xy = lane.from_frame(s_r + planner.slide_lookahead_m, lane_l)
                speed_limit = planner.slide_speed_mps
            elif phase in CROWD_PHASES:
                goal_xy, stop, speed_limit = self._crowd_goal(
                    lane=lane, lane_l=lane_l, x=x, y=y, s_r=s_r, l_r=l_r, s_p=s_p, speed=speed
                )
            elif phase in (Phase.WAIT, Phase.YIELD):
                if self._hold is None:
                    # hold where a comfortable stop ends, on the lane, not where we are now
                    brake_m = braking_distance_m(speed, self.params.body.max_linear_accel_mps2)
                    hold_l = lane_l if phase == Phase.WAIT else l_r
                    self._hold = lane.from_frame(s_r + brake_m, hold_l)
                else:
                    hold_s, hold_l = lane.to_frame(*self._hold)
                    if s_r > hold_s:
                        # the base's lag carried it past the hold: it stops where it is and
                        # does not drive back (it reversed 1 cm, at 0.06 m/s, in one crossing)
                        self._hold = lane.from_frame(s_r, hold_l)
                goal_xy = self._hold
                stop = True
                speed_limit = planner.slide_speed_mps
            else:  # RETURN
                goal_xy = lane.from_frame(s_r + planner.step_lookahead_m, 0.0)
                speed_limit = planner.slide_speed_mps
            # never aim past the final goal along the aisle
            s_goal, _ = lane.to_frame(final.x_m, final.y_m)
            gs, gl = lane.to_frame(*goal_xy)
            if gs > s_goal and phase not in HOLD_PHASES:
                goal_xy = lane.from_frame(s_goal, gl)
                stop = True
        else:  # defensive: an avoidance phase without a lane falls back to free navigation
            self._set_phase(Phase.FREE, t_s)
            goal_xy, stop = (final.x_m, final.y_m), True
            speed_limit, travel = planner.cruise_speed_mps, heading_free
        # ----------------------------------------------------------- heading
        heading = travel
        if dist_final < planner.final_heading_distance_m and phase in (Phase.FREE, Phase.IDLE):
            heading = final.theta_rad
        if self.rotation_state in (RotationState.ROTATING, RotationState.ROTATED):
            heading = self._rotation_target_rad
            if abs(wrap_angle(heading - pose.theta_rad)) < math.radians(
                planner.rotation_done_tolerance_deg
            ):
                self.rotation_state = RotationState.ROTATED
        elif self.rotation_state == RotationState.UNWINDING and abs(
            wrap_angle(heading - pose.theta_rad)
        ) < math.radians(planner.rotation_done_tolerance_deg):
            self.rotation_state = RotationState.NONE
        goal_pose = Pose(goal_xy[0], goal_xy[1], heading)
        path = (
            (pose, goal_pose) if (goal_xy == (final.x_m, final.y_m)) else (pose, goal_pose, final)
        )
        return Plan(
            phase=phase,
            path=path,
            speed_limit_mps=speed_limit,
            travel_heading_rad=travel,
            stop_at_goal=stop,
            rotation_state=self.rotation_state,
            t_cross_s=t_cross,
            step_side=self.step_side,
            note=self.note,
        )

    # ------------------------------------------------------------------ phase machine
    def _transition(
        self,
        *,
        t_s: float,
        lane: LaneFrame | None,
        person: PersonEstimate | None,
        s_r: float,
        l_r: float,
        s_p: float,
        l_p: float,
        speed: float,
        t_cross: float | None,
        pose: Pose,
    ) -> None:
        planner = self.params.planner
        body = self.params.body
        phase = self.phase
        scan = self._scan
        if person is None:
            if self._lost_since_s is None:
                self._lost_since_s = t_s
        else:
            self._lost_since_s = None
        lost_for = 0.0 if self._lost_since_s is None else t_s - self._lost_since_s
        standing = person is not None and self._is_standing(person)
        if person is not None and person.speed_mps >= planner.walking_again_factor * (
            planner.standing_speed_mps
        ):
            self._blocked_since_s.pop(person.track_id, None)  # walking on: patience afresh

        if phase in (Phase.FREE, Phase.APPROACH):
            if lane is None or scan is None:
                self._set_phase(Phase.FREE, t_s)
                return
            if self._let_overtaker_pass(t_s=t_s, lane=lane, s_r=s_r, l_r=l_r):
                return
            if person is None or s_p <= s_r:
                self._set_phase(Phase.FREE, t_s)
                return
            self._lane = lane
            d = math.hypot(s_p - s_r, l_p - l_r)
            if self._crowd_entry(
                t_s=t_s,
                lane=lane,
                person=person,
                s_r=s_r,
                s_p=s_p,
                l_p=l_p,
                distance_m=d,
                standing=standing,
            ):
                return
            if d < planner.step_start_distance_m and s_r >= -planner.aisle_entry_margin_m:
                if abs(l_p - l_r) < planner.centred_person_tolerance_m:
                    side = planner.default_step_side
                else:
                    side = "right" if l_p > l_r else "left"
                self._begin_step(lane, side, person, t_s)
            else:
                self._set_phase(Phase.APPROACH, t_s)
                return
            phase = self.phase

        if lane is None or (phase not in AVOIDANCE_PHASES and phase != Phase.RETURN):
            return
        if phase in CROWD_PHASES:
            self._crowd_transition(t_s=t_s, lane=lane, person=person, s_r=s_r, pose=pose)
            return
        lane_l = lane_lateral_m(self.params, lane, self.step_side or planner.default_step_side)
        behind = person is not None and s_p < s_r - planner.person_behind_distance_m
        passed = person is not None and s_p < s_r
        gone = person is None and lost_for >= planner.person_lost_timeout_s
        primary = (
            None if scan is None or self._primary_id is None else scan.by_id.get(self._primary_id)
        )
        turned_back = (
            primary is not None
            and primary.s_m > s_r
            and primary.along_mps > planner.standing_speed_mps
        )
        in_lane = person is not None and (
            abs(l_p - l_r) < body.footprint_radius_m + planner.person_half_width_m
        )
        near = person is not None and math.hypot(s_p - s_r, l_p - l_r) < planner.yield_distance_m
        dwell_ok = t_s - self._phase_since_s >= planner.decision_dwell_s

        # the open rotation, just in time before the crossing: the paper's t_cross rule, or
        # earlier when the turn would not finish before the crossing along the aisle
        if (
            self.params.planner.rotation_enabled
            and self.rotation_state == RotationState.NONE
            and phase in AVOIDANCE_PHASES
            and phase != Phase.APPROACH
            and person is not None
            # someone walking, if slowly (squeezing past)
            and person.speed_mps > planner.rotation_min_person_speed_mps
            and not passed
            and t_cross is not None
            and (
                t_cross < planner.t_cross_threshold_s
                or self._paper_rule_too_late(s_p - s_r, abs(l_p - l_r), t_cross, person, lane, t_s)
            )
        ):
            self.rotation_state = RotationState.ROTATING

        if (
            standing
            and person is not None
            and s_p > s_r
            and phase in (Phase.SLOW_DOWN, Phase.STEP, Phase.SLIDE)
            and not self._room_to_cross(lane, person, l_p)
            and t_s - self._phase_since_s >= planner.decision_dwell_s
        ):
            # the person being crossed stopped and leaves no room: stop where we are
            self._set_phase(Phase.WAIT_STANDING, t_s)
            self.note = "waiting: a standing person leaves no room to pass"
            return
        if turned_back and phase not in (Phase.RETURN,):
            # the person turned round: the avoidance ends at once, unless others are coming
            if not self._next_person(lane, s_r, t_s):
                self._end_crossing(t_s)
            return
        if phase in (Phase.STEP, Phase.SLIDE, Phase.WAIT, Phase.YIELD) and self._give_way(
            t_s=t_s, lane=lane, person=person, s_r=s_r, l_r=l_r, s_p=s_p, l_p=l_p
        ):
            return
        if phase == Phase.SLOW_DOWN:
            if (
                speed <= planner.step_slowdown_speed_mps + planner.step_slowdown_tolerance_mps
                or t_s - self._phase_since_s > planner.step_slowdown_max_s
            ):
                self._set_phase(Phase.STEP, t_s)
        elif phase == Phase.STEP:
            if abs(l_r - lane_l) < planner.lane_tolerance_m:
                self._set_phase(
                    Phase.SLIDE if self.params.planner.slide_enabled else Phase.WAIT, t_s
                )
        elif phase == Phase.SLIDE:
            if passed:
                self._set_phase(Phase.PASS, t_s)
            elif gone:
                if not self._next_person(lane, s_r, t_s):
                    self._end_crossing(t_s)
            elif (
                in_lane
                and near
                and s_p > s_r
                and t_s - self._yield_left_s >= planner.decision_dwell_s
            ):
                # stopping is never delayed, except right after a yield ended (hysteresis)
                self._set_phase(Phase.YIELD, t_s)
        elif phase == Phase.YIELD:
            if passed:
                self._set_phase(Phase.PASS, t_s)
            elif gone or (not in_lane and dwell_ok):
                self._yield_left_s = t_s
                self._set_phase(
                    Phase.SLIDE if self.params.planner.slide_enabled else Phase.WAIT, t_s
                )
            elif (
                standing
                and person is not None
                and self._waited_for_s(person, t_s) > planner.patience_s
            ):
                self._start_back_out(lane, then="reroute", t_s=t_s)
        elif phase in (Phase.WAIT, Phase.PASS):
            if behind or gone:
                if not self._next_person(lane, s_r, t_s):
                    self._end_crossing(t_s)
            elif (
                phase == Phase.WAIT
                and standing
                and person is not None
                and self._waited_for_s(person, t_s) > planner.patience_s
            ):
                # no slide: wait for a walker; someone standing never gets behind the robot
                self._set_phase(Phase.SLIDE, t_s)
        elif phase == Phase.RETURN:
            nxt = scan.oncoming[0] if scan is not None and scan.oncoming else None
            if nxt is not None and nxt.s_m - s_r < planner.step_start_distance_m:
                # someone else is coming while returning: decide afresh (new step)
                self._lane = None
                self.rotation_state = (
                    RotationState.UNWINDING
                    if self.rotation_state != RotationState.NONE
                    else RotationState.NONE
                )
                self._set_phase(Phase.FREE, t_s)
            elif abs(l_r) < planner.lane_tolerance_m:
                self._lane = None
                self._set_phase(Phase.FREE, t_s)

    # ------------------------------------------------------------------ rotation timing
    def _paper_rule_too_late(
        self,
        gap_m: float,
        lateral_m: float,
        t_cross: float,
        person: PersonEstimate,
        lane: LaneFrame,
        t_s: float,
    ) -> bool:
        """Start the turn now: waiting for ``t_cross < 1.8 s`` would end it after the crossing.

        ``t_cross = d / v_r`` counts the whole distance, but the crossing comes when the
        centres are level along the aisle, ``sqrt(d^2 - lateral^2)`` away; for a slow walker
        (about 0.5 m/s with the robot standing) that is less than the turn takes. Only then
        does the robot turn earlier, once the time along the aisle is down to the turn's.
        """
        planner = self.params.planner
        turn = self.turn_time_s + planner.rotation_lead_s
        t_along = self._time_along_s(gap_m, person, lane, self._robot_along_mps, t_s)
        if not math.isfinite(t_along) or not math.isfinite(t_cross) or t_cross <= 0:
            return False
        # the prediction uses the low-passed approach speed (the tracker's is noisy; head-on
        # it is also the relative speed), the trigger the recent top speed
        closing = self._approach_memory[-1][1] + self._robot_along_mps
        if closing <= planner.min_closing_speed_mps:
            return False
        at_rule = planner.t_cross_threshold_s * closing
        along_at_rule = math.sqrt(max(0.0, at_rule * at_rule - lateral_m * lateral_m))
        return along_at_rule / closing < turn and t_along < turn

    def _time_along_s(
        self,
        gap_m: float,
        person: PersonEstimate,
        lane: LaneFrame,
        robot_along_mps: float,
        t_s: float,
    ) -> float:
        """Time to the crossing along the aisle (centres level), for the turn's timing.

        The person's approach speed (low-passed) is the fastest of the last
        ``approach_memory_s``: someone who slows down to squeeze past speeds up again at the
        gap, and a late turn is worse than an early one.
        """
        planner = self.params.planner
        tx, ty = math.cos(lane.heading_rad), math.sin(lane.heading_rad)
        approach = -(person.vx_mps * tx + person.vy_mps * ty)
        memory = self._approach_memory
        if memory:  # low-passed: the tracker's velocity is noisy
            approach = memory[-1][1] + (approach - memory[-1][1]) * planner.approach_smoothing
        memory.append((t_s, approach))
        while memory and memory[0][0] < t_s - planner.approach_memory_s:
            memory.pop(0)
        closing = max(a for _, a in memory) + robot_along_mps
        return gap_m / closing if closing > planner.min_closing_speed_mps else math.inf

    def _begin_step(self, lane: LaneFrame, side: str, person: PersonEstimate, t_s: float) -> None:
        planner = self.params.planner
        self.step_side = side
        self._primary_id = person.track_id
        self._rotation_target_rad = wrap_angle(
            lane.heading_rad
            + (1.0 if side == "right" else -1.0) * math.radians(planner.rotation_angle_deg)
        )
        self._set_phase(Phase.SLOW_DOWN, t_s)
