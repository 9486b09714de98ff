"""Aisles seen from the robot: lane frames, and the people in them sorted for the planner."""

from __future__ import annotations

import math
from dataclasses import dataclass

from study_app.robot.geometry import wrap_angle
from study_app.robot.params import RobotParams
from study_app.robot.types import PersonEstimate
from study_app.robot.world import Aisle, Point, World

# a route segment shorter than this has no direction (numerical guard, not behaviour)
DEGENERATE_SEGMENT_M = 1e-6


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

    def standing(self, standing_speed_mps: float) -> bool:
        return self.person.speed_mps < standing_speed_mps


@dataclass(frozen=True, slots=True)
class LaneScan:
    """Everyone in the aisle, sorted by what they mean for the robot this tick."""

    oncoming: tuple[LanePerson, ...]  # ahead, walking towards the robot or standing; nearest first
    overtaker: LanePerson | None  # behind, faster than the robot
    leader: LanePerson | None  # ahead, walking away in the robot's lane (to follow)
    by_id: dict[int, LanePerson]


def lane_for_segment(world: World, params: RobotParams, a: Point, b: Point) -> LaneFrame | None:
    """The aisle a route segment runs along, seen in the segment's direction (or ``None``)."""
    planner = params.planner
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = math.hypot(dx, dy)
    if length < DEGENERATE_SEGMENT_M:
        return None
    for aisle in world._aisles.values():
        ux, uy = aisle.direction
        cos_angle = (dx * ux + dy * uy) / length
        if abs(cos_angle) < math.cos(math.radians(planner.aisle_heading_tolerance_deg)):
            continue
        mid = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
        s, lateral = aisle.to_frame(*mid)
        margin = planner.aisle_entry_margin_m
        if -margin <= s <= aisle.length_m + margin and abs(lateral) <= aisle.width_m / 2:
            return LaneFrame(aisle, cos_angle > 0)
    return None


def lane_lateral_m(params: RobotParams, lane: LaneFrame, side: str) -> float:
    """Lateral offset of the wall lane on ``side`` (footprint and wall clearance off the wall)."""
    body = params.body
    offset = lane.aisle.width_m / 2 - body.footprint_radius_m - params.planner.wall_clearance_m
    offset = max(0.0, offset)
    return offset if side == "left" else -offset


def scan_lane(
    params: RobotParams,
    lane: LaneFrame,
    s_r: float,
    l_r: float,
    robot_along_mps: float,
    people: tuple[PersonEstimate, ...],
) -> LaneScan:
    """Sort the people in the aisle: to cross, overtaking from behind, walking ahead."""
    planner = params.planner
    margin = planner.aisle_entry_margin_m
    band = lane.aisle.width_m / 2 + planner.lane_band_margin_m
    lane_half_width_m = params.body.footprint_radius_m + planner.leader_lane_margin_m
    tx, ty = math.cos(lane.heading_rad), math.sin(lane.heading_rad)
    oncoming: list[LanePerson] = []
    overtaker: LanePerson | None = None
    leader: LanePerson | None = None
    by_id: dict[int, LanePerson] = {}
    for person in people:
        s_p, l_p = lane.to_frame(person.x_m, person.y_m)
        if (
            abs(l_p) > band
            or s_p < -margin - planner.overtaker_entry_margin_m
            or s_p > lane.length_m + margin
        ):
            continue
        lp = LanePerson(person, s_p, l_p, person.vx_mps * tx + person.vy_mps * ty)
        by_id[person.track_id] = lp
        walking_away = lp.along_mps > planner.standing_speed_mps
        if s_p > s_r:
            if not walking_away:
                oncoming.append(lp)
            elif abs(l_p - l_r) < lane_half_width_m and (leader is None or s_p < leader.s_m):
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
