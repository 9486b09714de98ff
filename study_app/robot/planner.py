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

The condition switches (paper Sec. 5.2.3): ``rotation=False`` keeps facing forward;
``slide=False`` stops after the step and waits until the person is behind the robot. A person
who walks on the robot's side after the step makes it keep its side and stop in front of them
(``YIELD``) until they move over (paper Sec. 6.1).

The output is a :class:`Plan`: a path of poses (x, y, theta) whose second pose is the goal
the navigator drives to now, a speed limit, the direction of travel and the current phase.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

from study_app.robot.geometry import wrap_angle
from study_app.robot.params import RobotParams
from study_app.robot.types import Condition, PersonEstimate, Pose, Twist
from study_app.robot.world import Aisle, Point, World


class Phase(StrEnum):
    """Planner phases, as recorded in telemetry."""

    IDLE = "idle"  # no goal, or goal reached
    FREE = "free"  # free navigation
    APPROACH = "approach"  # people avoidance, person still further than the step distance
    SLOW_DOWN = "slow_down"  # step, first part: slowing down
    STEP = "step"  # step, second part: diagonal to the wall
    SLIDE = "slide"  # slide(-rotate) along the wall
    WAIT = "wait"  # no-slide condition: stopped after the step until the person is behind
    YIELD = "yield"  # same side: stopped in front of the person until they move over
    PASS = "pass"  # person alongside/just behind: keep moving forward along the wall
    RETURN = "return"  # back to the middle of the aisle
    LET_PASS = "let_pass"  # stepped aside and slow: someone faster from behind goes by
    WAIT_STANDING = "wait_standing"  # stopped behind a standing person there is no room to pass
    YIELD_OUTSIDE = "yield_outside"  # waiting beside the aisle's mouth until the aisle is free
    BACK_OUT = "back_out"  # reversing out of the aisle (to yield, or to take another route)
    BLOCKED = "blocked"  # gave up: no room and no other route; stays stopped


AVOIDANCE_PHASES = frozenset(
    {
        Phase.APPROACH,
        Phase.SLOW_DOWN,
        Phase.STEP,
        Phase.SLIDE,
        Phase.WAIT,
        Phase.YIELD,
        Phase.PASS,
        Phase.LET_PASS,
        Phase.WAIT_STANDING,
        Phase.YIELD_OUTSIDE,
        Phase.BACK_OUT,
        Phase.BLOCKED,
    }
)
HOLD_PHASES = frozenset({Phase.WAIT, Phase.YIELD, Phase.WAIT_STANDING, Phase.BLOCKED})
# no open rotation towards someone the robot is not about to cross
UNWIND_PHASES = frozenset(
    {
        Phase.FREE,
        Phase.WAIT_STANDING,
        Phase.YIELD_OUTSIDE,
        Phase.BACK_OUT,
        Phase.BLOCKED,
        Phase.LET_PASS,
    }
)
STEP_PHASES = frozenset({Phase.SLOW_DOWN, Phase.STEP})


class RotationState(StrEnum):
    """Body rotation of the slide-rotate phase."""

    NONE = "none"
    ROTATING = "rotating"
    ROTATED = "rotated"
    UNWINDING = "unwinding"


@dataclass(frozen=True, slots=True)
class Plan:
    """One planner output.

    ``path[0]`` is the current pose, ``path[1]`` the goal the navigator drives to now (a
    temporary goal while stepping or sliding), further poses the rest of the way.
    ``stop_at_goal`` asks the navigator to come to rest at ``path[1]``.
    """

    phase: Phase
    path: tuple[Pose, ...]
    speed_limit_mps: float
    travel_heading_rad: float
    stop_at_goal: bool
    rotation_state: RotationState = RotationState.NONE
    t_cross_s: float | None = None
    step_side: str | None = None
    note: str | None = None

    @property
    def goal(self) -> Pose:
        return self.path[1] if len(self.path) > 1 else self.path[0]


@dataclass(frozen=True, slots=True)
class LaneFrame:
    """An aisle seen in the direction the robot travels through it.

    ``s`` grows along the direction of travel from the aisle's entry end; ``lateral`` is
    positive to the robot's left.
    """

    aisle: Aisle
    forward: bool

    @property
    def length_m(self) -> float:
        return self.aisle.length_m

    @property
    def heading_rad(self) -> float:
        h = self.aisle.heading_rad
        return h if self.forward else wrap_angle(h + math.pi)

    def to_frame(self, x_m: float, y_m: float) -> Point:
        s, lateral = self.aisle.to_frame(x_m, y_m)
        return (s, lateral) if self.forward else (self.aisle.length_m - s, -lateral)

    def from_frame(self, s_m: float, lateral_m: float) -> Point:
        if self.forward:
            return self.aisle.from_frame(s_m, lateral_m)
        return self.aisle.from_frame(self.aisle.length_m - s_m, -lateral_m)


@dataclass(frozen=True, slots=True)
class LanePerson:
    """A tracked person in the lane frame of the robot's aisle."""

    person: PersonEstimate
    s_m: float
    lateral_m: float
    along_mps: float  # velocity along the robot's direction of travel (+ = same way)

    @property
    def standing(self) -> bool:
        return self.person.speed_mps < 0.2


@dataclass(frozen=True, slots=True)
class LaneScan:
    """Everyone in the aisle, sorted by what they mean for the robot this tick."""

    oncoming: tuple[LanePerson, ...]  # ahead, walking towards the robot or standing; nearest first
    overtaker: LanePerson | None  # behind, faster than the robot
    leader: LanePerson | None  # ahead, walking away in the robot's lane (to follow)
    by_id: dict[int, LanePerson]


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


class StepSlideRotatePlanner:
    """Stateful planner; call :meth:`update` once per tick (``1 / rate_hz`` seconds).

    Parameters
    ----------
    world
        The map (aisles give the lane frames).
    params
        All robot parameters; the planner uses ``planner`` and ``body``.
    condition
        Which of the 2 x 2 behaviours to show; change it with :meth:`set_condition`.
    """

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        condition: Condition,
        router: Router | None = None,
    ) -> None:
        self.world = world
        self.params = params
        self.condition = condition
        self.router = router
        body = params.body
        self.turn_time_s = turn_duration_s(
            math.radians(params.planner.rotation_angle_deg),
            max_speed_radps=body.max_angular_speed_radps,
            accel_radps2=body.max_angular_accel_radps2 * params.navigator.angular_decel_fraction,
        )
        self.note: str | None = None
        self.blocked_reason: str | None = None
        self._route: list[Point] = []
        self._final: Pose | None = None
        self._index = 1
        self._reset_crossing()
        self.phase = Phase.IDLE

    # ------------------------------------------------------------------ commands
    def set_condition(self, condition: Condition) -> None:
        """Switch the 2 x 2 condition (takes effect at the next crossing)."""
        self.condition = condition

    def set_goal(self, goal: Pose, *, route: list[Point]) -> None:
        """Drive to ``goal`` along ``route`` (waypoints from the current position to the goal)."""
        if len(route) < 2:
            raise ValueError("a route needs at least a start and a goal point")
        self._route = list(route)
        self._final = goal
        self._index = 1
        self._reset_crossing()
        self.phase = Phase.FREE
        self.note = None
        self.blocked_reason = None
        self._avoided_aisles: set[str] = set()

    def cancel(self) -> None:
        """Drop the goal; the robot stops."""
        self._final = None
        self._route = []
        self._reset_crossing()
        self.phase = Phase.IDLE

    @property
    def goal(self) -> Pose | None:
        return self._final

    @property
    def gave_up(self) -> bool:
        """The robot stopped for good: no room in the aisle and no other route."""
        return self.phase == Phase.BLOCKED

    def _reset_crossing(self) -> None:
        self.step_side: str | None = None
        self.rotation_state = RotationState.NONE
        self._hold: Point | None = None
        self._lane: LaneFrame | None = None
        self._rotation_target_rad = 0.0
        self._phase_since_s = 0.0
        self._lost_since_s: float | None = None
        self._crossed_people_s: float | None = None
        self._primary_id: int | None = None
        self._yield_left_s = -math.inf
        self._robot_along_mps = 0.0
        self._approach_memory: list[tuple[float, float]] = []
        self._decided_s: dict[int, float] = {}
        self._wait_since_s: float | None = None
        self._clear_since_s: float | None = None
        self._back_out_target: Point | None = None
        self._after_back_out: str = "yield"
        self._scan: LaneScan | None = None

    # ------------------------------------------------------------------ helpers
    def _lane_for_segment(self, a: Point, b: Point) -> LaneFrame | None:
        dx, dy = b[0] - a[0], b[1] - a[1]
        length = math.hypot(dx, dy)
        if length < 1e-6:
            return None
        for aisle in self.world._aisles.values():
            ux, uy = aisle.direction
            cos_angle = (dx * ux + dy * uy) / length
            if abs(cos_angle) < math.cos(math.radians(20.0)):
                continue
            mid = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
            s, lateral = aisle.to_frame(*mid)
            margin = self.params.planner.aisle_entry_margin_m
            if -margin <= s <= aisle.length_m + margin and abs(lateral) <= aisle.width_m / 2:
                return LaneFrame(aisle, cos_angle > 0)
        return None

    def _lane_lateral_m(self, lane: LaneFrame, side: str) -> float:
        body = self.params.body
        offset = (
            lane.aisle.width_m / 2 - body.footprint_radius_m - self.params.planner.wall_clearance_m
        )
        offset = max(0.0, offset)
        return offset if side == "left" else -offset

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
        if seg_len > 1e-9:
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

    def _scan_lane(
        self,
        lane: LaneFrame,
        s_r: float,
        l_r: float,
        robot_along_mps: float,
        people: tuple[PersonEstimate, ...],
    ) -> LaneScan:
        """Sort the people in the aisle: to cross, overtaking from behind, walking ahead."""
        planner = self.params.planner
        margin = planner.aisle_entry_margin_m
        band = lane.aisle.width_m / 2 + 0.3
        tx, ty = math.cos(lane.heading_rad), math.sin(lane.heading_rad)
        oncoming: list[LanePerson] = []
        overtaker: LanePerson | None = None
        leader: LanePerson | None = None
        by_id: dict[int, LanePerson] = {}
        for person in people:
            s_p, l_p = lane.to_frame(person.x_m, person.y_m)
            if abs(l_p) > band or s_p < -margin - 1.0 or s_p > lane.length_m + margin:
                continue
            lp = LanePerson(person, s_p, l_p, person.vx_mps * tx + person.vy_mps * ty)
            by_id[person.track_id] = lp
            walking_away = lp.along_mps > planner.standing_speed_mps
            if s_p > s_r:
                if not walking_away:
                    oncoming.append(lp)
                elif abs(l_p - l_r) < self.params.body.footprint_radius_m + 0.3 and (
                    leader is None or s_p < leader.s_m
                ):
                    leader = lp
            elif (
                walking_away
                and s_r - s_p < planner.overtake_detect_m
                and lp.along_mps > robot_along_mps + planner.overtake_speed_margin_mps
                and (overtaker is None or s_p > overtaker.s_m)
            ):
                overtaker = lp
        oncoming.sort(key=lambda lp: lp.s_m)
        return LaneScan(tuple(oncoming), overtaker, leader, by_id)

    def _relevant_person(
        self, lane: LaneFrame, s_r: float, s_goal: float, people: tuple[PersonEstimate, ...]
    ) -> tuple[PersonEstimate | None, float, float]:
        """Nearest tracked person to cross in the aisle band between the robot and the goal.

        People walking away in the robot's direction are not crossed (they are followed, or
        let past); once stepped, a person being crossed is watched until well behind.
        """
        planner = self.params.planner
        margin = planner.aisle_entry_margin_m
        band = lane.aisle.width_m / 2 + 0.3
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
            behind_ok = self.step_side is not None and gap > -3.0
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
            return Plan(Phase.IDLE, (pose, pose), 0.0, pose.theta_rad, True)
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
        if (
            dist_final < planner.goal_tolerance_m
            and speed < 0.05
            and abs(wrap_angle(final.theta_rad - pose.theta_rad)) < math.radians(3.0)
            and self.phase not in AVOIDANCE_PHASES
        ):
            self.phase = Phase.IDLE
            self._final = None
            return Plan(Phase.IDLE, (pose, pose), 0.0, pose.theta_rad, True)

        seg_a, seg_b = self._route[self._index - 1], self._route[self._index]
        lane = self._lane if self._lane is not None else self._lane_for_segment(seg_a, seg_b)
        if self.phase not in AVOIDANCE_PHASES and self.phase != Phase.RETURN:
            self._lane = None
            lane = self._lane_for_segment(seg_a, seg_b)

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
                self._scan = self._scan_lane(lane, s_r, l_r, robot_along, people)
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
        elif lane is not None:  # avoidance phases only ever start with a lane
            travel = lane.heading_rad
            stop = False
            side = self.step_side or planner.default_step_side
            lane_l = self._lane_lateral_m(lane, side)
            if phase == Phase.SLOW_DOWN:
                goal_xy = lane.from_frame(s_r + planner.slide_lookahead_m, l_r)
                speed_limit = planner.step_slowdown_speed_mps
            elif phase == Phase.STEP:
                goal_xy = lane.from_frame(s_r + planner.step_lookahead_m, lane_l)
                speed_limit = planner.step_speed_mps
            elif phase in (Phase.SLIDE, Phase.PASS):
                goal_xy = lane.from_frame(s_r + planner.slide_lookahead_m, lane_l)
                speed_limit = planner.slide_speed_mps
            elif phase == Phase.LET_PASS:
                # step aside (a short diagonal) and stand there until they are by: creeping
                # on could take the robot into the aisle's mouth, in their way
                if self._hold is None:
                    brake_m = speed * speed / (2.0 * self.params.body.max_linear_accel_mps2)
                    self._hold = lane.from_frame(
                        s_r + max(brake_m, planner.step_lookahead_m), lane_l
                    )
                goal_xy = self._hold
                stop = True
                speed_limit = max(planner.let_pass_speed_mps, planner.step_speed_mps)
            elif phase == Phase.WAIT_STANDING:
                if self._hold is None:
                    brake_m = speed * speed / (2.0 * self.params.body.max_linear_accel_mps2)
                    s_hold = min(s_r + brake_m, s_p - planner.standing_wait_distance_m)
                    self._hold = lane.from_frame(max(s_hold, s_r - 0.05), l_r)
                goal_xy = self._hold
                stop = True
                speed_limit = planner.slide_speed_mps
            elif phase in (Phase.YIELD_OUTSIDE, Phase.BACK_OUT):
                if self._back_out_target is None:
                    self._back_out_target = self._yield_spot(lane)
                goal_xy = self._back_out_target
                s_spot, l_spot = lane.to_frame(*goal_xy)
                room = lane.aisle.width_m / 2 - self.params.body.footprint_radius_m
                if s_r > s_spot + 0.05 and abs(l_spot) > room:
                    # out of the aisle first, straight back, then sideways to the spot (a
                    # diagonal would cut the shelf's corner)
                    goal_xy = lane.from_frame(s_spot, max(-room, min(room, l_r)) * 0.5)
                stop = True
                speed_limit = planner.back_out_speed_mps
            elif phase == Phase.BLOCKED:
                if self._hold is None:
                    self._hold = (x, y)
                goal_xy = self._hold
                stop = True
                speed_limit = planner.slide_speed_mps
            elif phase in (Phase.WAIT, Phase.YIELD):
                if self._hold is None:
                    # hold where a comfortable stop ends, on the lane, not where we are now
                    brake_m = speed * speed / (2.0 * self.params.body.max_linear_accel_mps2)
                    hold_l = lane_l if phase == Phase.WAIT else l_r
                    self._hold = lane.from_frame(s_r + brake_m, hold_l)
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
        if dist_final < 0.6 and phase in (Phase.FREE, Phase.IDLE):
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

    def _follow_speed(self, lane: LaneFrame | None, s_r: float) -> float:
        """Speed limit behind a slower person walking ahead in the robot's lane."""
        scan = self._scan
        if lane is None or scan is None or scan.leader is None:
            return math.inf
        leader = scan.leader
        gap = leader.s_m - s_r
        if gap > 3.0:
            return math.inf
        return max(0.0, leader.along_mps + 0.8 * (gap - self.params.planner.follow_gap_m))

    # ------------------------------------------------------------------ phase machine
    def _set_phase(self, phase: Phase, t_s: float) -> None:
        if phase != self.phase:
            self.phase = phase
            self._phase_since_s = t_s
            self._hold = None
            self._wait_since_s = None
            if phase in UNWIND_PHASES and self.rotation_state in (
                RotationState.ROTATING,
                RotationState.ROTATED,
            ):
                self.rotation_state = RotationState.UNWINDING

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
        lost_timeout_s = 2.0
        if person is None:
            if self._lost_since_s is None:
                self._lost_since_s = t_s
        else:
            self._lost_since_s = None
        lost_for = 0.0 if self._lost_since_s is None else t_s - self._lost_since_s
        standing = person is not None and person.speed_mps < planner.standing_speed_mps

        if phase in (Phase.FREE, Phase.APPROACH):
            if lane is None or scan is None:
                self._set_phase(Phase.FREE, t_s)
                return
            in_aisle = -planner.aisle_entry_margin_m <= s_r <= lane.length_m
            if scan.overtaker is not None and in_aisle and s_r >= 0.0:
                # someone faster from behind: step aside (to the side they are not on), slow
                side = "right" if scan.overtaker.lateral_m > l_r else "left"
                self._lane = lane
                self.step_side = side
                self._primary_id = scan.overtaker.person.track_id
                self._set_phase(Phase.LET_PASS, t_s)
                return
            if person is None or s_p <= s_r:
                self._set_phase(Phase.FREE, t_s)
                return
            self._lane = lane
            d = math.hypot(s_p - s_r, l_p - l_r)
            in_aisle_person = -planner.aisle_entry_margin_m <= s_p <= lane.length_m + 0.3
            if in_aisle_person and not self._room_to_cross(lane, person, l_p):
                if standing:
                    if d < planner.step_start_distance_m:
                        self._primary_id = person.track_id
                        self._set_phase(Phase.WAIT_STANDING, t_s)
                        self.note = "waiting: a standing person leaves no room to pass"
                    else:
                        self._set_phase(Phase.APPROACH, t_s)
                    return
                # a walker and the robot do not both fit: never enter, or back out
                self._primary_id = person.track_id
                if s_r < 0.3:
                    self._back_out_target = self._yield_spot(lane)
                    self._set_phase(Phase.YIELD_OUTSIDE, t_s)
                else:
                    self._start_back_out(lane, then="yield", t_s=t_s)
                self.note = "yielding: the aisle is too narrow to cross this person"
                return
            if d < planner.step_start_distance_m and s_r >= -planner.aisle_entry_margin_m:
                if abs(l_p - l_r) < 1e-3:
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
        if phase in (
            Phase.LET_PASS,
            Phase.WAIT_STANDING,
            Phase.YIELD_OUTSIDE,
            Phase.BACK_OUT,
            Phase.BLOCKED,
        ):
            self._special_transition(t_s=t_s, lane=lane, person=person, s_r=s_r, pose=pose)
            return
        lane_l = self._lane_lateral_m(lane, self.step_side or planner.default_step_side)
        behind = person is not None and s_p < s_r - planner.person_behind_distance_m
        passed = person is not None and s_p < s_r
        gone = person is None and lost_for >= lost_timeout_s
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
            self.condition.rotation
            and self.rotation_state == RotationState.NONE
            and phase in AVOIDANCE_PHASES
            and phase != Phase.APPROACH
            and person is not None
            and person.speed_mps > 0.1  # someone walking, if slowly (squeezing past)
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
        if phase == Phase.SLOW_DOWN:
            if speed <= planner.step_slowdown_speed_mps + 0.05 or t_s - self._phase_since_s > 1.0:
                self._set_phase(Phase.STEP, t_s)
        elif phase == Phase.STEP:
            if abs(l_r - lane_l) < planner.lane_tolerance_m:
                self._set_phase(Phase.SLIDE if self.condition.slide else Phase.WAIT, t_s)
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
                self._set_phase(Phase.SLIDE if self.condition.slide else Phase.WAIT, t_s)
            elif standing and self._waited_s(t_s) > planner.patience_s:
                self._start_back_out(lane, then="reroute", t_s=t_s)
        elif phase in (Phase.WAIT, Phase.PASS):
            if behind or gone:
                if not self._next_person(lane, s_r, t_s):
                    self._end_crossing(t_s)
            elif phase == Phase.WAIT and standing and self._waited_s(t_s) > planner.patience_s:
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

    # ------------------------------------------------------------------ decisions (issue 9)
    def _room_to_cross(self, lane: LaneFrame, person: PersonEstimate, l_p: float) -> bool:
        """Whether the robot and this person fit side by side in the aisle."""
        planner = self.params.planner
        width = lane.aisle.width_m
        robot_w = 2.0 * self.params.body.footprint_radius_m + planner.wall_clearance_m
        if person.speed_mps >= planner.standing_speed_mps:
            return width >= robot_w + planner.person_min_passing_width_m
        # a standing person: the wider gap beside them must take the robot with a margin
        gap = width / 2 + abs(l_p) - planner.standing_person_half_width_m
        return gap >= robot_w + planner.passing_clearance_m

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
        if closing <= 0.05:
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

        The person's approach speed (low-passed) is the fastest of the last 2 s: someone who
        slows down to squeeze past speeds up again at the gap, and a late turn is worse than
        an early one.
        """
        tx, ty = math.cos(lane.heading_rad), math.sin(lane.heading_rad)
        approach = -(person.vx_mps * tx + person.vy_mps * ty)
        memory = self._approach_memory
        if memory:  # low-passed (0.5 s): the tracker's velocity is noisy
            approach = memory[-1][1] + (approach - memory[-1][1]) * 0.2
        memory.append((t_s, approach))
        while memory and memory[0][0] < t_s - 2.0:
            memory.pop(0)
        closing = max(a for _, a in memory) + robot_along_mps
        return gap_m / closing if closing > 0.05 else math.inf

    def _begin_step(self, lane: LaneFrame, side: str, person: PersonEstimate, t_s: float) -> None:
        planner = self.params.planner
        self.step_side = side
        self._primary_id = person.track_id
        self._rotation_target_rad = wrap_angle(
            lane.heading_rad
            + (1.0 if side == "right" else -1.0) * math.radians(planner.rotation_angle_deg)
        )
        self._set_phase(Phase.SLOW_DOWN, t_s)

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
            self._set_phase(Phase.SLIDE if self.condition.slide else Phase.WAIT, t_s)
            return True
        return False

    def _waited_s(self, t_s: float) -> float:
        if self._wait_since_s is None:
            self._wait_since_s = t_s
        return t_s - self._wait_since_s

    def _yield_spot(self, lane: LaneFrame) -> Point:
        """Where to wait outside the aisle without standing in the way of people leaving it."""
        radius = self.params.body.footprint_radius_m
        half = lane.aisle.width_m / 2
        for s in (-(radius + 0.3), -(radius + 0.5), -(radius + 0.8)):
            for lateral in (half + radius + 0.15, -(half + radius + 0.15)):
                x, y = lane.from_frame(s, lateral)
                if self.world.is_free(x, y, radius + 0.08):
                    return (x, y)
        return lane.from_frame(-(radius + 1.0), 0.0)

    def _start_back_out(self, lane: LaneFrame, *, then: str, t_s: float) -> None:
        self._after_back_out = then
        self._back_out_target = (
            self._yield_spot(lane) if then == "yield" else lane.from_frame(-0.45, 0.0)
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
        return any(-0.3 <= lp.s_m <= lane.length_m + 0.3 for lp in scan.oncoming)

    def _special_transition(
        self,
        *,
        t_s: float,
        lane: LaneFrame,
        person: PersonEstimate | None,
        s_r: float,
        pose: Pose,
    ) -> None:
        planner = self.params.planner
        scan = self._scan
        phase = self.phase
        if phase == Phase.LET_PASS:
            over = (
                None
                if scan is None or self._primary_id is None
                else scan.by_id.get(self._primary_id)
            )
            if over is None or over.s_m > s_r + 0.6:
                if t_s - self._phase_since_s >= planner.decision_dwell_s:
                    self._end_crossing(t_s)
            elif t_s - self._phase_since_s > planner.patience_s:
                self._end_crossing(t_s)  # they are not passing after all: carry on
        elif phase == Phase.WAIT_STANDING:
            # hysteresis on the tracked speed: walking again means clearly faster than the
            # standing threshold (a tracked standing person's speed is noisy)
            still = person is not None and person.speed_mps < 2.0 * planner.standing_speed_mps
            if not still and t_s - self._phase_since_s >= planner.decision_dwell_s:
                self._wait_since_s = None
                self.note = None
                if self.step_side is not None and person is not None:
                    # they walk on: carry on with the crossing on the side already taken
                    self._set_phase(Phase.SLIDE if self.condition.slide else Phase.WAIT, t_s)
                else:
                    self._lane = None
                    self._set_phase(Phase.FREE, t_s)
            elif still and self._waited_s(t_s) > planner.patience_s:
                self._start_back_out(lane, then="reroute", t_s=t_s)
        elif phase == Phase.YIELD_OUTSIDE:
            if self._aisle_busy(lane, s_r):
                self._clear_since_s = None
                if self._waited_s(t_s) > max(planner.patience_s, 30.0) and self._only_standing():
                    self._reroute(lane, t_s)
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
            if target is None or math.hypot(target[0] - pose.x_m, target[1] - pose.y_m) < 0.06:
                if self._after_back_out == "yield":
                    self._wait_since_s = None
                    self._set_phase(Phase.YIELD_OUTSIDE, t_s)
                else:
                    self._reroute(lane, t_s)
        elif (
            phase == Phase.BLOCKED
            and not self._aisle_busy(lane, s_r)
            and t_s - self._phase_since_s >= 2.0
        ):
            # the way cleared after all: carry on (the metrics keep the report)
            self._lane = None
            self._resume_route(pose)
            self._set_phase(Phase.FREE, t_s)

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

    def _only_standing(self) -> bool:
        scan = self._scan
        return scan is not None and all(lp.standing for lp in scan.oncoming)

    def _reroute(self, lane: LaneFrame, t_s: float) -> None:
        """Take another way round the store, avoiding this aisle, or give up."""
        final = self._final
        self._wait_since_s = None
        self.rotation_state = RotationState.NONE
        if final is not None and self.router is not None:
            avoided = frozenset(self._avoided_aisles | {lane.aisle.name})
            here = self._back_out_target or lane.from_frame(-0.45, 0.0)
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

    def _end_crossing(self, t_s: float) -> None:
        self._crossed_people_s = t_s
        self._primary_id = None
        self._wait_since_s = None
        if self.rotation_state != RotationState.NONE:
            self.rotation_state = RotationState.UNWINDING
        self._set_phase(Phase.RETURN, t_s)


Router = Callable[[Point, Point, frozenset[str]], list[Point]]
"""Route from a point to a point avoiding the named aisles (``routing.plan_route``)."""
