"""The multi-person policy around the paper's crossing (issue 9; all ours, not the paper's).

The paper (Sec. 4.3) crosses one person in an aisle wide enough for both. In a store the robot
also meets people it cannot cross side by side, someone standing where it must pass, several
people in a row, someone faster from behind and a slower person ahead. :class:`CrowdPolicy`
decides those:

- **no room** (``_room_to_cross``): a walker and the robot do not fit side by side - it does not
  enter, or backs out, and waits beside the aisle's mouth (``YIELD_OUTSIDE``); someone standing
  where there is no room to pass - it waits behind them (``WAIT_STANDING``) and after
  ``patience_s`` backs out and takes another route (``BACK_OUT`` -> ``_reroute``) or reports
  ``BLOCKED``;
- **several people** (``_next_person``): stay stepped and cross the next one;
- **overtaken** (``LET_PASS``): step aside and stand until the faster person is by;
- **following** (``_follow_speed``): keep a gap to a slower person walking ahead.

The numbers are ``PlannerParams`` fields; the state is :class:`~.state.PlannerState`'s.
"""

from __future__ import annotations

import math

from study_app.robot.planner.lanes import LaneFrame
from study_app.robot.planner.phases import GOAL_OCCUPIED_NOTE, Phase, RotationState
from study_app.robot.planner.state import PlannerState
from study_app.robot.types import PersonEstimate, Pose
from study_app.robot.world import Point

CROWD_PHASES = frozenset(
    {
        Phase.LET_PASS,
        Phase.WAIT_STANDING,
        Phase.YIELD_OUTSIDE,
        Phase.BACK_OUT,
        Phase.BLOCKED,
    }
)
"""Phases the crowd policy runs from start to end (the paper's phases are the core's)."""


def braking_distance_m(speed_mps: float, decel_mps2: float) -> float:
    """Distance to stop from ``speed_mps`` at a constant deceleration."""
    return speed_mps * speed_mps / (2.0 * decel_mps2)


def _trapezoid_s(distance_m: float, top_speed_mps: float, accel_mps2: float) -> float:
    """Time to cover ``distance_m`` from rest to rest, at most ``top_speed_mps``."""
    if distance_m <= 0.0:
        return 0.0
    if distance_m >= top_speed_mps * top_speed_mps / accel_mps2:
        return distance_m / top_speed_mps + top_speed_mps / accel_mps2
    return 2.0 * math.sqrt(distance_m / accel_mps2)


class CrowdPolicy(PlannerState):
    """Decisions about people the paper's single crossing does not cover."""

    # ------------------------------------------------------------------ entering an aisle
    def _crowd_entry(
        self,
        *,
        t_s: float,
        lane: LaneFrame,
        person: PersonEstimate,
        s_r: float,
        s_p: float,
        l_p: float,
        distance_m: float,
        standing: bool,
    ) -> bool:
        """Before a step: someone the robot cannot cross side by side. ``True`` if decided."""
        planner = self.params.planner
        in_aisle_person = (
            -planner.aisle_entry_margin_m <= s_p <= lane.length_m + planner.lane_band_margin_m
        )
        if not in_aisle_person or self._room_to_cross(lane, person, l_p):
            return False
        if standing:
            if distance_m < planner.step_start_distance_m:
                self._primary_id = person.track_id
                self._set_phase(Phase.WAIT_STANDING, t_s)
                self.note = "waiting: a standing person leaves no room to pass"
            else:
                self._set_phase(Phase.APPROACH, t_s)
            return True
        # a walker and the robot do not both fit: never enter, or back out
        self._primary_id = person.track_id
        if s_r < planner.aisle_mouth_depth_m:
            self._back_out_target = self._yield_spot(lane)
            self._set_phase(Phase.YIELD_OUTSIDE, t_s)
        else:
            self._start_back_out(lane, then="yield", t_s=t_s)
        self.note = "yielding: the aisle is too narrow to cross this person"
        return True

    def _let_overtaker_pass(self, *, t_s: float, lane: LaneFrame, s_r: float, l_r: float) -> bool:
        """Someone faster from behind: step aside (to the side they are not on) and slow."""
        scan = self._scan
        planner = self.params.planner
        in_aisle = -planner.aisle_entry_margin_m <= s_r <= lane.length_m
        if scan is None or scan.overtaker is None or not in_aisle or s_r < 0.0:
            return False
        side = "right" if scan.overtaker.lateral_m > l_r else "left"
        self._lane = lane
        self.step_side = side
        self._primary_id = scan.overtaker.person.track_id
        self._set_phase(Phase.LET_PASS, t_s)
        return True

    def _give_way(
        self,
        *,
        t_s: float,
        lane: LaneFrame,
        person: PersonEstimate | None,
        s_r: float,
        l_r: float,
        s_p: float,
        l_p: float,
    ) -> bool:
        """Someone walking at the robot who does not move over: back out of their way.

        Stepped aside, the robot leaves a walker room; a regular person moves over as soon
        as it steps, about 3 m out. An impassive or threatening one (HuNavSim) keeps a line within
        ``give_way_lateral_m`` of the robot (a sidestep under way counted as done) closer than
        ``give_way_distance_m``. Then the robot reverses out of the aisle to the spot beside
        its mouth if it can be out of their line ``give_way_time_margin_s`` before they
        reach it (:meth:`_give_way_time_s` against :meth:`_give_way_deadline_s`); if not,
        it stands at the wall (the safety layer keeps it at rest: touched, if at all,
        standing). ``True`` if it backs out.
        """
        planner = self.params.planner
        if person is None or s_p <= s_r or self._is_standing(person):
            return False
        tx, ty = math.cos(lane.heading_rad), math.sin(lane.heading_rad)
        approach = -(person.vx_mps * tx + person.vy_mps * ty)
        lateral_v = -person.vx_mps * ty + person.vy_mps * tx
        gap = s_p - s_r
        if approach < planner.standing_speed_mps or gap > planner.give_way_distance_m:
            return False
        # credit a sidestep under way (moving away from the robot's line), never blame a
        # drift towards it: that is the tracker's noise as often as not
        away = 1.0 if l_p >= l_r else -1.0
        l_at_robot = l_p + away * max(0.0, away * lateral_v) * gap / approach
        if abs(l_at_robot - l_r) >= planner.give_way_lateral_m or not self._on_a_steady_line(
            lane, person
        ):
            return False
        if self._give_way_time_s(lane, s_r, l_r, l_p) + planner.give_way_time_margin_s > (
            self._give_way_deadline_s(s_p, approach)
        ):
            return False  # they would catch it on the way: stand at the wall
        self._primary_id = person.track_id
        self._start_back_out(lane, then="yield", t_s=t_s)
        self._back_out_speed_mps = planner.give_way_speed_mps
        # when they will be out of the aisle, at their pace: from beside its mouth the shelf
        # hides the aisle, so "nobody seen in it" does not mean they are out
        self._given_way_until_s = t_s + (s_p + self._reach_m()) / approach
        self.note = f"giving way: person {person.track_id} keeps coming on the robot's line"
        return True

    def _on_a_steady_line(self, lane: LaneFrame, person: PersonEstimate) -> bool:
        """Walked one line since first seen (lateral spread of that point and the last
        ``standing_window_s`` under ``give_way_steady_line_m``): someone ignoring the robot.
        A person who moved over to its side reacts to it (the paper's "same side" walker
        stops in front: the robot yields in place, Sec. 6.1)."""
        history = self._track_history.get(person.track_id)
        origin = self._track_origin.get(person.track_id)
        if not history or origin is None:
            return False
        laterals = [lane.to_frame(x, y)[1] for x, y in (origin, *((x, y) for _, x, y in history))]
        return max(laterals) - min(laterals) < self.params.planner.give_way_steady_line_m

    def _give_way_time_s(self, lane: LaneFrame, s_r: float, l_r: float, l_p: float) -> float:
        """How long backing out of a walker's way takes: stop (from the current speed into
        the aisle), reverse to the waiting spot's depth, then sideways until the walker's
        line is a body's reach away (trapezoidal profiles at the body's acceleration)."""
        planner = self.params.planner
        accel = self.params.body.max_linear_accel_mps2
        nav = self.params.navigator
        forward = max(0.0, self._robot_along_mps)
        spot_s, spot_l = lane.to_frame(*self._yield_spot(lane))
        back_m = s_r + braking_distance_m(forward, accel) - spot_s
        room = lane.aisle.width_m / 2 - self.params.body.footprint_radius_m
        backing_l = max(-room, min(room, l_r)) * 0.5  # where _crowd_goal backs out
        # towards the spot, past their line if it is on the way, until a reach from it
        towards = 1.0 if spot_l >= backing_l else -1.0
        sideways_m = max(0.0, self._reach_m() + towards * (l_p - backing_l))
        return (
            forward / accel
            + _trapezoid_s(back_m, planner.give_way_speed_mps, accel)
            + _trapezoid_s(sideways_m, nav.max_lateral_speed_mps, nav.max_lateral_accel_mps2)
        )

    def _give_way_deadline_s(self, s_p: float, approach_mps: float) -> float:
        """When a walker coming at ``approach_mps`` reaches the robot's backing-out spot
        (outside the aisle) to within a body's reach."""
        planner = self.params.planner
        spot_depth_m = self.params.body.footprint_radius_m + planner.yield_spot_back_m[0]
        return (s_p + spot_depth_m - self._reach_m()) / approach_mps

    def _reach_m(self) -> float:
        """Centre distance at which a walker (turned to pass) touches the robot."""
        return self.params.body.footprint_radius_m + self.params.safety.walking_person_radius_m

    # ------------------------------------------------------------------ decisions
    def _room_to_cross(self, lane: LaneFrame, person: PersonEstimate, l_p: float) -> bool:
        """Whether the robot and this person fit side by side in the aisle."""
        planner = self.params.planner
        width = lane.aisle.width_m
        robot_w = 2.0 * self.params.body.footprint_radius_m + planner.wall_clearance_m
        if not self._is_standing(person):
            return width >= robot_w + planner.person_min_passing_width_m
        # a standing person: the wider gap beside them must take the robot with a margin
        gap = width / 2 + abs(l_p) - planner.standing_person_half_width_m
        return gap >= robot_w + planner.passing_clearance_m

    def _next_person(self, lane: LaneFrame, s_r: float, t_s: float) -> bool:
        """Someone else is still to pass: stay stepped and cross them next."""
        scan = self._scan
        planner = self.params.planner
        if scan is None:
            return False
        for lp in scan.oncoming:
            if lp.person.track_id == self._primary_id:
                continue
            if lp.s_m - s_r >= planner.step_start_distance_m:
                break
            if not self._room_to_cross(lane, lp.person, lp.lateral_m):
                return False
            self._primary_id = lp.person.track_id
            self._lost_since_s = None
            if self.rotation_state in (RotationState.ROTATING, RotationState.ROTATED):
                self.rotation_state = RotationState.ROTATED
            self._set_phase(Phase.SLIDE if self.params.planner.slide_enabled else Phase.WAIT, t_s)
            return True
        return False

    def _yield_spot(self, lane: LaneFrame) -> Point:
        """Where to wait outside the aisle without standing in the way of people leaving it."""
        planner = self.params.planner
        radius = self.params.body.footprint_radius_m
        half = lane.aisle.width_m / 2
        beside = half + radius + planner.yield_spot_side_gap_m
        for back_m in planner.yield_spot_back_m:
            for lateral in (beside, -beside):
                x, y = lane.from_frame(-(radius + back_m), lateral)
                if self.world.is_free(x, y, radius + planner.yield_spot_clearance_m):
                    return (x, y)
        return lane.from_frame(-(radius + planner.yield_spot_fallback_back_m), 0.0)

    def _start_back_out(self, lane: LaneFrame, *, then: str, t_s: float) -> None:
        self._after_back_out = then
        self._back_out_speed_mps = self.params.planner.back_out_speed_mps
        self._back_out_target = (
            self._yield_spot(lane)
            if then == "yield"
            else lane.from_frame(-self.params.planner.back_out_distance_m, 0.0)
        )
        self.rotation_state = (
            RotationState.UNWINDING
            if self.rotation_state != RotationState.NONE
            else RotationState.NONE
        )
        self.note = (
            "backing out to wait outside the aisle"
            if then == "yield"
            else f"backing out after {self.params.planner.patience_s:.0f} s: the way is blocked"
        )
        self._set_phase(Phase.BACK_OUT, t_s)

    def _aisle_busy(self, lane: LaneFrame, s_r: float) -> bool:
        """Someone in the aisle who walks towards the robot or stands."""
        scan = self._scan
        if scan is None:
            return False
        margin = self.params.planner.aisle_busy_margin_m
        return any(-margin <= lp.s_m <= lane.length_m + margin for lp in scan.oncoming)

    def _only_standing(self) -> bool:
        scan = self._scan
        standing_speed = self.params.planner.standing_speed_mps
        return scan is not None and all(lp.standing(standing_speed) for lp in scan.oncoming)

    def _follow_speed(self, lane: LaneFrame | None, s_r: float) -> float:
        """Speed limit behind a slower person walking ahead in the robot's lane."""
        scan = self._scan
        if lane is None or scan is None or scan.leader is None:
            return math.inf
        planner = self.params.planner
        leader = scan.leader
        gap = leader.s_m - s_r
        if gap > planner.follow_range_m:
            return math.inf
        return max(0.0, leader.along_mps + planner.follow_gain_per_s * (gap - planner.follow_gap_m))

    # ------------------------------------------------------------------ phases
    def _crowd_transition(
        self,
        *,
        t_s: float,
        lane: LaneFrame,
        person: PersonEstimate | None,
        s_r: float,
        pose: Pose,
    ) -> None:
        """One tick of the phases in :data:`CROWD_PHASES`."""
        planner = self.params.planner
        scan = self._scan
        phase = self.phase
        if phase == Phase.LET_PASS:
            over = (
                None
                if scan is None or self._primary_id is None
                else scan.by_id.get(self._primary_id)
            )
            if over is None or over.s_m > s_r + planner.let_pass_clear_m:
                if t_s - self._phase_since_s >= planner.decision_dwell_s:
                    self._end_crossing(t_s)
            elif t_s - self._phase_since_s > planner.patience_s:
                self._end_crossing(t_s)  # they are not passing after all: carry on
        elif phase == Phase.WAIT_STANDING:
            # hysteresis on the tracked speed: walking again means clearly faster than the
            # standing threshold (a tracked standing person's speed is noisy)
            still = (
                person is not None
                and person.speed_mps < planner.walking_again_factor * planner.standing_speed_mps
            )
            if not still and t_s - self._phase_since_s >= planner.decision_dwell_s:
                self._wait_since_s = None
                self.note = None
                if self.step_side is not None and person is not None:
                    # they walk on: carry on with the crossing on the side already taken
                    self._set_phase(
                        Phase.SLIDE if self.params.planner.slide_enabled else Phase.WAIT, t_s
                    )
                else:
                    self._lane = None
                    self._set_phase(Phase.FREE, t_s)
            elif (
                still
                and person is not None
                and self._waited_for_s(person, t_s) > planner.patience_s
            ):
                self._start_back_out(lane, then="reroute", t_s=t_s)
        elif phase == Phase.YIELD_OUTSIDE:
            if self._aisle_busy(lane, s_r):
                self._clear_since_s = None
                if (
                    self._waited_s(t_s) > max(planner.patience_s, planner.yield_outside_patience_s)
                    and self._only_standing()
                ):
                    self._reroute(lane, t_s)
            elif t_s < self._given_way_until_s:
                self._clear_since_s = None  # the walker given way to is not out yet
            else:
                if self._clear_since_s is None:
                    self._clear_since_s = t_s
                if t_s - self._clear_since_s >= planner.decision_dwell_s:
                    self._lane = None
                    self._wait_since_s = None
                    self.note = None
                    self._resume_route(pose)
                    self._set_phase(Phase.FREE, t_s)
        elif phase == Phase.BACK_OUT:
            target = self._back_out_target
            if (
                target is None
                or math.hypot(target[0] - pose.x_m, target[1] - pose.y_m)
                < planner.back_out_tolerance_m
            ):
                if self._after_back_out == "yield":
                    self._wait_since_s = None
                    self._set_phase(Phase.YIELD_OUTSIDE, t_s)
                else:
                    self._reroute(lane, t_s)
        elif (
            phase == Phase.BLOCKED
            and not self._aisle_busy(lane, s_r)
            and t_s - self._phase_since_s >= planner.blocked_recheck_s
        ):
            # the way cleared after all: carry on (the metrics keep the report)
            self._lane = None
            self._resume_route(pose)
            self._set_phase(Phase.FREE, t_s)

    def _crowd_goal(
        self,
        *,
        lane: LaneFrame,
        lane_l: float,
        x: float,
        y: float,
        s_r: float,
        l_r: float,
        s_p: float,
        speed: float,
    ) -> tuple[Point, bool, float]:
        """``(goal, stop_at_goal, speed_limit_mps)`` for a phase in :data:`CROWD_PHASES`."""
        planner = self.params.planner
        decel = self.params.body.max_linear_accel_mps2
        phase = self.phase
        if phase == Phase.LET_PASS:
            # step aside (a short diagonal) and stand there until they are by: creeping
            # on could take the robot into the aisle's mouth, in their way
            if self._hold is None:
                brake_m = braking_distance_m(speed, decel)
                self._hold = lane.from_frame(s_r + max(brake_m, planner.step_lookahead_m), lane_l)
            else:
                hold_s, hold_l = lane.to_frame(*self._hold)
                if s_r > hold_s:
                    # the base's lag carried it past the spot: it stands where it is. Driving
                    # back is driving at the person overtaking from behind (it reversed 6 cm
                    # at 0.1 m/s towards one, who stepped back out of its way: 1-2 s lost)
                    self._hold = lane.from_frame(s_r, hold_l)
            return self._hold, True, max(planner.let_pass_speed_mps, planner.step_speed_mps)
        if phase == Phase.WAIT_STANDING:
            if self._hold is None:
                brake_m = braking_distance_m(speed, decel)
                s_hold = min(s_r + brake_m, s_p - planner.standing_wait_distance_m)
                self._hold = lane.from_frame(max(s_hold, s_r - planner.hold_back_max_m), l_r)
            return self._hold, True, planner.slide_speed_mps
        if phase in (Phase.YIELD_OUTSIDE, Phase.BACK_OUT):
            if self._back_out_target is None:
                self._back_out_target = self._yield_spot(lane)
            goal_xy = self._back_out_target
            s_spot, l_spot = lane.to_frame(*goal_xy)
            room = lane.aisle.width_m / 2 - self.params.body.footprint_radius_m
            if s_r > s_spot + planner.back_out_corner_margin_m and abs(l_spot) > room:
                # out of the aisle first, straight back, then sideways to the spot (a
                # diagonal would cut the shelf's corner); half-way to the middle, clear of
                # the shelf ends
                goal_xy = lane.from_frame(s_spot, max(-room, min(room, l_r)) * 0.5)
            return goal_xy, True, self._back_out_speed_mps
        # BLOCKED
        if self._hold is None:
            self._hold = (x, y)
        return self._hold, True, planner.slide_speed_mps

    # ------------------------------------------------------------------ the goal
    def _goal_occupant(
        self, final: Pose, people: tuple[PersonEstimate, ...], distance_to_goal_m: float
    ) -> PersonEstimate | None:
        """Someone standing where the robot would touch them at its goal (nearest first),
        once the robot is within the paper's reaction distance of it (a walker who has not
        yet started on the far side of the goal is not in its way)."""
        planner = self.params.planner
        reach = self.params.body.footprint_radius_m + planner.standing_person_half_width_m
        if distance_to_goal_m > planner.step_start_distance_m + reach + planner.goal_occupied_gap_m:
            return None
        best: PersonEstimate | None = None
        best_d = reach
        for person in people:
            if person.speed_mps >= planner.standing_speed_mps:
                continue
            d = math.hypot(person.x_m - final.x_m, person.y_m - final.y_m)
            if d < best_d:
                best, best_d = person, d
        return best

    def _hold_short_of_goal(
        self, occupant: PersonEstimate | None, x: float, y: float, t_s: float
    ) -> Point | None:
        """Where to wait while someone stands on the goal (``None``: nobody does). The spot is
        kept while they stand there, and given up only after the goal has been free for
        ``decision_dwell_s`` (a track missing for a tick, or a standing person's noisy speed,
        must not send the robot on to the goal and back)."""
        if occupant is not None:
            self._goal_free_since_s = None
            if self._goal_hold is None:
                self._goal_hold = self._short_of(occupant, x, y)
            self.note = f"{GOAL_OCCUPIED_NOTE}: waiting for person {occupant.track_id} to leave it"
            return self._goal_hold
        if self._goal_hold is None:
            return None
        if self._goal_free_since_s is None:
            self._goal_free_since_s = t_s
        if t_s - self._goal_free_since_s < self.params.planner.decision_dwell_s:
            return self._goal_hold
        self._goal_hold = None
        if self.note is not None and self.note.startswith(GOAL_OCCUPIED_NOTE):
            self.note = None
        return None

    def _short_of(self, occupant: PersonEstimate, x: float, y: float) -> Point:
        """Where to wait for someone on the goal: ``goal_occupied_gap_m`` from their body,
        on the robot's side of them (where it is, if it is that close already)."""
        planner = self.params.planner
        keep = (  # the gap kept against their tracked position's error too
            self.params.body.footprint_radius_m
            + planner.standing_person_half_width_m
            + planner.goal_occupied_gap_m
            + self.params.safety.tracking_margin_m
        )
        dx, dy = x - occupant.x_m, y - occupant.y_m
        d = math.hypot(dx, dy)
        if d <= keep or d == 0.0:
            return (x, y)
        return (occupant.x_m + dx / d * keep, occupant.y_m + dy / d * keep)

    # ------------------------------------------------------------------ after arriving
    def _make_way(self, pose: Pose, people: tuple[PersonEstimate, ...]) -> Point | None:
        """Arrived in an aisle's mouth while someone is in that aisle: the spot beside the
        mouth to clear it for them (``None``: the robot is in nobody's way). Kept until
        reached, so the robot does not turn back half-way."""
        planner = self.params.planner
        x, y = pose.x_m, pose.y_m
        if self._make_way_spot is not None:
            sx, sy = self._make_way_spot
            if math.hypot(sx - x, sy - y) < planner.back_out_tolerance_m:
                self._make_way_spot = None
            return self._make_way_spot
        for aisle in self.world._aisles.values():
            band = aisle.width_m / 2 + planner.lane_band_margin_m
            for lane in (LaneFrame(aisle, True), LaneFrame(aisle, False)):
                s_r, l_r = lane.to_frame(x, y)
                in_mouth = (
                    -planner.aisle_entry_margin_m <= s_r <= planner.aisle_mouth_depth_m
                    and abs(l_r) <= band
                )
                if not in_mouth:
                    continue
                for person in people:
                    s_p, l_p = lane.to_frame(person.x_m, person.y_m)
                    if 0.0 <= s_p <= lane.length_m and abs(l_p) <= band:
                        self._make_way_spot = self._yield_spot(lane)
                        return self._make_way_spot
        return None

    # ------------------------------------------------------------------ other routes
    def _resume_route(self, pose: Pose) -> None:
        """A fresh route from where the robot waited (off its old route, beside a corner)."""
        final = self._final
        if final is None or self.router is None:
            return
        try:
            route = self.router(
                (pose.x_m, pose.y_m), (final.x_m, final.y_m), frozenset(self._avoided_aisles)
            )
        except ValueError:
            return
        if len(route) >= 2:
            self._route = list(route)
            self._index = 1

    def _reroute(self, lane: LaneFrame, t_s: float) -> None:
        """Take another way round the store, avoiding this aisle, or give up."""
        final = self._final
        self._wait_since_s = None
        self.rotation_state = RotationState.NONE
        if final is not None and self.router is not None:
            avoided = frozenset(self._avoided_aisles | {lane.aisle.name})
            here = self._back_out_target or lane.from_frame(
                -self.params.planner.back_out_distance_m, 0.0
            )
            try:
                route = self.router(here, (final.x_m, final.y_m), avoided)
            except ValueError:
                route = []
            if len(route) >= 2:
                self._avoided_aisles = set(avoided)
                self._route = list(route)
                self._index = 1
                self._lane = None
                self.step_side = None
                self.note = f"re-routed round aisle {lane.aisle.name!r}: it is blocked"
                self._set_phase(Phase.FREE, t_s)
                return
        self.blocked_reason = (
            f"aisle {lane.aisle.name!r} blocked by a standing person for more than "
            f"{self.params.planner.patience_s:.0f} s and no other route"
        )
        self.note = self.blocked_reason
        self._set_phase(Phase.BLOCKED, t_s)
