"""The simulated participant: a small social-force pedestrian with an elliptical body.

Our own implementation, after these models (parameters and where they come from):

- **Driving force** towards a desired velocity, ``(v0 - v) / tau`` along the walk with the
  relaxation time ``relaxation_time_s = 0.5`` and a speed cap ``max_speed_factor = 1.3``
  times ``v0`` (Helbing & Molnar 1995); across it towards the lateral line the person wants,
  ``lateral_gain_per_s = 2.0`` per metre off it, relaxed in
  ``lateral_relaxation_time_s = 0.25`` and capped at ``max_lateral_speed_mps = 0.6`` (ours:
  that is how people line up with a gap in a narrow aisle).
- **A velocity that changes smoothly**, as a real walker's does (and as a tracker sees it):
  the sidestep speed they intend builds up over about one step
  (``sidestep_ramp_mps2 = 1.0``: 0.6 m/s in 0.6 s, ours) - a new line to walk on used to
  start a 2.4 m/s^2 sidestep within one tick, a jump in acceleration no walker makes (they
  move over by placing their next foot); and the gait's own speed limits (an aperture, a
  crab-walk, below) are desired speeds reached in the relaxation time, not caps on the
  velocity - cut off in one tick, a 1.5 m/s walker lost 0.76 m/s turning sideways
  (7.6 m/s^2). Only the rules that keep bodies apart (the free-distance rule below) cap it.
- **Robot interaction**: the Moussaid et al. 2009 form used by lightsfm / HuNavSim,
  ``f = -A exp(-d/B) [exp(-(n' B theta)^2) t + exp(-(n B theta)^2) n]`` with the interaction
  vector ``D = lambda (v_i - v_j) + e_ij``, ``t = D/|D|``, ``B = gamma |D|``,
  ``interaction_lambda = 2.0``, ``interaction_gamma = 0.35``, ``interaction_n = 2.0``,
  ``interaction_n_prime = 3.0`` (Moussaid et al. 2009) and ``robot_force_mps2 = 2.0`` (ours:
  Moussaid's ``A = 4.5 m/s^2`` between pedestrians pushes people off a robot they have to
  squeeze past); ``d`` is the centre distance, as in the original (contact is handled by the
  rules below, not by this force).
- **Walls** (and the robot's footprint at contact range): an exponential repulsion of the
  body gap ``A_w exp(-d / B_w)``; Helbing & Molnar's ``U0 = 10 m^2/s^2, R = 0.2 m`` would push
  a shopper off shelves they walk 10 cm from in a 95 cm aisle, so ours is short-ranged
  (``wall_force_mps2 = 2.0``, ``wall_range_m = 0.05``).
- **Elliptical body that turns its shoulders** (Yamamoto et al. 2019): shoulder breadth
  ``breadth_m`` (0.45 m), chest depth ``depth_m`` (0.25 m). When the gap beside the robot is
  narrower than the body plus ``pass_margin_m = 0.06`` on each side, the person turns their
  shoulders by the smallest angle that fits (up to ``max_shoulder_turn_deg``, 90 degrees, at
  ``shoulder_turn_rate_degps``, 150 degrees/s), starting ``turn_lead_time_s = 1.4`` before
  reaching the robot and turning back once past it.
- **Cannot walk through the robot**: the speed along the walking direction is limited by the
  free distance ahead, ``(free - stop_margin) / headway`` with ``stop_margin_m = 0.12`` and
  ``headway_s = 0.5`` (a time-headway rule in the spirit of Moussaid et al. 2011); a move
  that would make the bodies touch is not taken. A person who cannot pass therefore slows
  down and waits (standing still: no creeping in the pushes of a robot that stands).
- **Side preference and the "same side" behaviour** the paper saw (Sec. 6.1): the person walks
  on their side; with ``side="same"`` they move over to the side the robot stepped to, stop
  ``block_stop_gap_m = 0.45`` in front of it, wait ``same_side_wait_s`` and then pass on the
  other side.
- **Narrow gaps** (Warren & Whang 1987, "Visual guidance of walking through apertures":
  walkers turn their shoulders when an aperture is narrower than about 1.3 times their
  shoulder width, the critical ratio ``critical_aperture_ratio = 1.3``, and slow down in
  front of narrow ones): below that ratio the person turns (as above) and walks through at
  most ``v0 * max(min_gap_speed_factor, ratio / 1.3)`` with ``min_gap_speed_factor = 0.6``
  (ours), from ``gap_slow_distance_m = 0.5`` before the gap on, and sideways-turned
  bodies at most ``sideways_speed_mps = 0.7`` m/s (ours: a crab-walk is slow; the old
  model kept 81-87 % of its speed fully sideways). Squeezing past a robot that stepped
  aside, the robot's push against their walk is capped at ``squeeze_push_share = 0.25`` of
  their drive from rest (ours): Moussaid's force, made for walkers meeting, held a 0.3 m/s
  walker still in front of a robot standing at the wall, each waiting for the other.
- **Other people**: Helbing & Molnar 1995 repulsion ``(V0 / sigma) exp(-d / sigma)`` on the
  centre distance with ``person_force_v0_m2ps2 = 2.1``, ``person_force_sigma_m = 0.3``,
  weighted ``outside_view_weight = 0.5`` outside a ``field_of_view_deg = 200.0`` view; a
  person ahead in the same lane is followed with the same
  time-headway rule as the robot; bodies never overlap (a move that would is not taken); two
  people meeting head-on both keep to their right (``keep_side_distance_m = 3.0``, ours)
  and, where the aisle is narrower than their two bodies, turn their shoulders to fit.
- **Reacting to the robot standing or moving**: the Moussaid interaction grows with the
  robot's velocity towards the person (it includes ``lambda (v_i - v_j)``), so a robot
  driving at them pushes harder than one standing; a standing robot leaves the gap rule.
- **Scenario behaviours** (issue 9): enter late (``enter_s``: invisible until then), start
  behind the robot (``origin="top"``, walking in its direction), walk on a given
  ``lateral_m``, stop after ``stop_after_m`` for ``stop_for_s`` (half-turned to the shelf by
  ``standing_turn_deg = 45``), or turn round after ``turn_back_after_m`` and leave the way
  they came (a person from the top starts ``top_start_beyond_m = 1.2`` beyond the aisle).

- **Behaviours towards the robot** (``PedestrianSpec.behaviour``), after HuNavSim
  (Pérez-Higueras et al. 2023, "HuNavSim: A ROS 2 Human Navigation Simulator for Benchmarking
  Human-Aware Robot Navigation", RA-L 8(11); its ``AgentManager`` in
  ``hunav_agent_manager/src/agent_manager.cpp``). Each reacts once the robot is in view
  (ahead, within ``reaction_distance_m``; HuNavSim's ``isRobotVisible``) and goes back to
  ``regular`` after its reaction:

  - ``regular``: everything above - the robot is an obstacle to go round;
  - ``impassive``: the robot is not an obstacle to them (HuNavSim: it "does not react to
    the robot"): they walk their line at their speed, no social force, no slowing, no
    side-step, until their body touches it; bodies stay solid, so then they go round it as
    a regular person would;
  - ``surprised``: stop and look at the robot for ``surprised_s`` (HuNavSim
    ``lookAtTheRobot``), then walk on;
  - ``scared``: keep away from it (HuNavSim ``avoidRobot``) for ``scared_s``: at most
    ``scared_speed_factor`` of their speed, an extra repulsion ``scared_force_m2ps2 / gap``
    (HuNavSim's ``factor * sigma / distance``), the far side of the aisle, and they do not
    squeeze past - they wait until the gap beside the robot is ``scared_gap_margin_m`` wider
    than the one a regular person takes;
  - ``curious``: approach it slowly, at ``v0 * d / curious_view_m`` (HuNavSim
    ``approximateRobot``: ``max_vel * dist / max_dist_view``, 10 m) but at least
    ``curious_min_speed_mps``, on its line, stop ``curious_stop_distance_m`` (centres;
    HuNavSim's ``closest_dist``, 1.5 m) from it, look for ``curious_s``, then walk on;
  - ``threatening``: walk at it, on its line, and stand in its way ``threat_gap_m`` from
    its footprint (HuNavSim ``blockRobot``: a goal just in front of the robot), following it
    if it moves, for ``threat_s``; then walk on.

  The durations and distances are ours (HuNavSim leaves them to each scenario's
  ``behavior.duration`` and ``dist``), sized for a 10 m aisle.

Deterministic for a seed: the generator draws the person's exact lateral offset, speed and
reaction distance once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from study_app.robot.geometry import (
    ellipse_circle_clearance,
    ellipse_half_width,
    ellipse_support,
    ellipse_wall_clearance,
    shoulder_turn_for_width,
    wrap_angle,
)
from study_app.robot.types import PersonState
from study_app.robot.world import Aisle, World

# Walls further than this from the body exert no force (2 m/s^2 exp(-0.5 / 0.05) ~ 1e-4 m/s^2)
WALL_FORCE_CUTOFF_M = 0.5
_SIDEWAYS_TURN_RAD = math.radians(60.0)  # beyond it a turned body walks at most sideways speed
_WALL_GAP_M = 0.03  # a walker's line keeps their shoulder this far off the shelf
_ARRIVED_M = 0.05  # a curious or threatening person is where they wanted this close
_TOUCH_GAP_M = 0.005  # a body this close to the robot's touches it (it moves no closer)
_FACING_COS = -0.5  # another person faces me: their heading within 60 degrees of mine reversed
_ROBOT_COMING_MPS = 0.05  # the robot moves towards a person faster than this: it is coming
_SCARED_MIN_GAP_M = 0.1  # the scared push stops growing this close (1 / gap is unbounded)


Behaviour = Literal["regular", "impassive", "surprised", "scared", "curious", "threatening"]
"""How a person reacts to the robot (HuNavSim's behaviours; the module docstring)."""
BEHAVIOURS: tuple[str, ...] = Behaviour.__args__  # type: ignore[attr-defined]


def reversed_aisle(aisle: Aisle) -> Aisle:
    """The same aisle seen from its other end (top and bottom swapped)."""
    return Aisle(aisle.name, aisle.bottom, aisle.top, aisle.width_m, aisle.description)


class PedestrianSpec(BaseModel):
    """Who walks towards the robot in a task: speed, side, body, habits."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    speed_mps: float = Field(1.2, ge=0.3, le=2.0, description="desired speed; shoppers 0.8-1.6")
    side: Literal["left", "right", "same"] = Field(
        "left",
        description=(
            "the person's side as the robot sees them coming; 'same' = moves over to the side "
            "the robot stepped to, then waits, then passes on the other side"
        ),
    )
    lateral_offset_m: float = Field(
        0.12, ge=0, le=0.3, description="ours: how far off the aisle's centre they walk"
    )
    breadth_m: float = Field(0.45, gt=0, description="shoulder (bideltoid) breadth")
    depth_m: float = Field(0.25, gt=0, description="chest depth")
    same_side_wait_s: float = Field(
        1.5, ge=0, description="ours: how long a 'same side' person waits before going round"
    )
    start_delay_s: float = Field(0.0, ge=0, description="time before they start walking")
    start_beyond_aisle_m: float = Field(
        0.6, ge=0, description="ours: they start this far beyond the aisle's far end"
    )
    max_shoulder_turn_deg: float = Field(90.0, ge=0, le=90)
    shoulder_turn_rate_degps: float = Field(150.0, gt=0, description="ours")
    enter_s: float = Field(0.0, ge=0, description="they appear (enter the scene) at this time")
    origin: Literal["bottom", "top"] = Field(
        "bottom",
        description="'bottom': walks towards the robot; 'top': starts behind it, same direction",
    )
    lateral_m: float | None = Field(
        None,
        ge=-0.5,
        le=0.5,
        description=(
            "signed offset of their path from the aisle's centre line, + = the robot's left "
            "(overrides side and lateral_offset_m)"
        ),
    )
    stop_after_m: float | None = Field(
        None, gt=0, description="stop after walking this far (a shopper looking at a shelf)"
    )
    stop_for_s: float | None = Field(None, gt=0, description="... for this long (None: for good)")
    turn_back_after_m: float | None = Field(
        None, gt=0, description="turn round after walking this far and leave the way they came"
    )
    behaviour: Behaviour = Field(
        "regular",
        description="how they react to the robot, after HuNavSim (see the module docstring)",
    )


class PedestrianParams(BaseModel):
    """Social-force constants (sources in the module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    relaxation_time_s: float = Field(0.5, gt=0, description="Helbing & Molnar 1995")
    max_speed_factor: float = Field(1.3, gt=1, description="Helbing & Molnar 1995")
    robot_force_mps2: float = Field(
        2.0, ge=0, description="ours; Moussaid et al. 2009 use A = 4.5 between pedestrians"
    )
    interaction_lambda: float = Field(2.0, ge=0, description="Moussaid et al. 2009")
    interaction_gamma: float = Field(0.35, gt=0, description="Moussaid et al. 2009")
    interaction_n: float = Field(2.0, gt=0, description="Moussaid et al. 2009")
    interaction_n_prime: float = Field(3.0, gt=0, description="Moussaid et al. 2009")
    wall_force_mps2: float = Field(2.0, ge=0, description="ours")
    wall_range_m: float = Field(0.05, gt=0, description="ours")
    lateral_gain_per_s: float = Field(
        2.0, gt=0, description="ours: wanted side-step speed per metre off the wanted line"
    )
    lateral_relaxation_time_s: float = Field(
        0.25, gt=0, description="ours: side-steps respond faster than walking speed"
    )
    max_lateral_speed_mps: float = Field(0.6, gt=0, description="ours")
    sidestep_ramp_mps2: float = Field(
        1.0,
        gt=0,
        description=(
            "ours: the sidestep speed a walker intends builds up at most this fast (0.6 m/s "
            "in 0.6 s, about one step of normal walking, ~110 steps/min)"
        ),
    )
    pass_margin_m: float = Field(
        0.06, ge=0, description="ours: gap kept on each side when squeezing past"
    )
    stop_margin_m: float = Field(0.12, ge=0, description="ours: gap kept when stopping")
    headway_s: float = Field(0.5, gt=0, description="ours: time-headway of the speed limit")
    turn_lead_time_s: float = Field(
        1.4, gt=0, description="ours: start turning this long before reaching the robot"
    )
    block_stop_gap_m: float = Field(
        0.45, gt=0, description="ours: 'same side' person stops with this gap to the robot"
    )
    critical_aperture_ratio: float = Field(
        1.3, gt=1, description="Warren & Whang 1987: shoulders turn below 1.3 x their width"
    )
    min_gap_speed_factor: float = Field(
        0.6, gt=0, le=1, description="ours: slowest share of v0 when squeezing through a gap"
    )
    gap_slow_distance_m: float = Field(
        0.5, gt=0, description="ours: the slow-down starts this far before the gap"
    )
    squeeze_push_share: float = Field(
        0.25,
        ge=0,
        le=1,
        description=(
            "ours: squeezing past a robot that stepped aside, its push against their walk is "
            "at most this share of their drive from rest (it slows them, never holds them: a "
            "0.3 m/s walker stood in its push for good)"
        ),
    )
    sideways_speed_mps: float = Field(
        0.7, gt=0, description="ours: fastest walk with the shoulders turned over 60 degrees"
    )
    person_force_v0_m2ps2: float = Field(2.1, ge=0, description="Helbing & Molnar 1995 V0")
    person_force_sigma_m: float = Field(0.3, gt=0, description="Helbing & Molnar 1995 sigma")
    field_of_view_deg: float = Field(200.0, gt=0, le=360, description="Helbing & Molnar 1995")
    outside_view_weight: float = Field(0.5, ge=0, le=1, description="Helbing & Molnar 1995 c")
    keep_side_distance_m: float = Field(
        3.0, gt=0, description="ours: keep to one's side when someone comes this close head-on"
    )
    standing_turn_deg: float = Field(
        45.0, ge=0, le=90, description="ours: a standing shopper is half-turned to the shelf"
    )
    top_start_beyond_m: float = Field(
        1.2, ge=0, description="ours: a person from the top starts this far beyond the aisle's top"
    )
    substeps: int = Field(2, ge=1, le=20, description="integration steps per tick")
    # ---- behaviours towards the robot (after HuNavSim; the values are ours)
    reaction_distance_m: float = Field(
        4.0, gt=0, description="ours: the robot ahead closer than this (centres) is noticed"
    )
    surprised_s: float = Field(2.0, ge=0, description="ours: a surprised person stops this long")
    scared_speed_factor: float = Field(
        0.6, gt=0, le=1, description="ours: a scared person's share of their speed"
    )
    scared_force_m2ps2: float = Field(
        0.3, ge=0, description="ours: extra repulsion (m^2/s^2) over the body gap, scared"
    )
    scared_s: float = Field(
        8.0,
        ge=0,
        description="ours: how long they keep away before walking past as a regular person",
    )
    scared_gap_margin_m: float = Field(
        0.15,
        ge=0,
        description="ours: a scared person passes only where the gap is this much wider",
    )
    curious_view_m: float = Field(
        10.0, gt=0, description="HuNavSim max_dist_view: the approach slows in proportion"
    )
    curious_min_speed_mps: float = Field(
        0.2, gt=0, description="ours: a curious person approaches at least this fast"
    )
    curious_stop_distance_m: float = Field(
        1.5, gt=0, description="HuNavSim closest_dist: stop this far from the robot (centres)"
    )
    curious_s: float = Field(4.0, ge=0, description="ours: how long they look at the robot")
    threat_gap_m: float = Field(
        0.15, ge=0, description="ours: a threatening person stands this far from the footprint"
    )
    threat_s: float = Field(4.0, ge=0, description="ours: how long they stand in its way")
    make_way_gap_m: float = Field(
        1.0,
        ge=0,
        description="ours: not yet in the aisle, they step back from a robot backing out "
        "at them this close (body gap)",
    )
    make_way_depth_m: float = Field(
        2.0,
        ge=0,
        description="ours: ... if they are at most this far into the aisle (they back out)",
    )
    make_way_speed_mps: float = Field(
        0.4, gt=0, description="ours: stepping back that fast (the robot backs out at 0.3)"
    )


@dataclass(frozen=True, slots=True)
class RobotObstacle:
    """What the pedestrian sees of the robot: a disc and its velocity (world frame)."""

    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    radius_m: float
    theta_rad: float | None = None  # its heading (None: unknown)

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.vx_mps, self.vy_mps)


class Pedestrian:
    """A person walking an aisle from its far end (``bottom``) towards its top and beyond.

    Parameters
    ----------
    spec
        Speed, side, body and habits.
    world, aisle
        Where they walk; the robot waits at the aisle's top.
    rng
        Seeded generator; draws the person's exact offsets once.
    params
        Social-force constants.
    """

    def __init__(
        self,
        *,
        spec: PedestrianSpec,
        world: World,
        aisle: Aisle,
        rng: np.random.Generator,
        params: PedestrianParams | None = None,
        end_beyond_top_m: float = 1.0,
    ) -> None:
        self.spec = spec
        self.params = params or PedestrianParams()
        self.world = world
        # every rule below is written for a walk towards decreasing s: a person from the top
        # walks the same aisle seen from its other end
        self.origin_aisle = aisle
        self.aisle = aisle if spec.origin == "bottom" else reversed_aisle(aisle)
        aisle = self.aisle
        self._a = spec.breadth_m / 2
        self._b = spec.depth_m / 2
        half_room = aisle.width_m / 2 - self._a - 0.03
        offset = min(half_room, max(0.0, spec.lateral_offset_m + float(rng.normal(0.0, 0.02))))
        if spec.lateral_m is not None:
            wanted = spec.lateral_m if spec.origin == "bottom" else -spec.lateral_m
            self._preferred_lateral = max(-half_room, min(half_room, wanted))
        elif spec.side == "left":
            self._preferred_lateral = offset
        elif spec.side == "right":
            self._preferred_lateral = -offset
        else:  # walks a little on the robot's left, then moves over to the robot's side
            self._preferred_lateral = offset
        self._speed = spec.speed_mps * (1.0 + float(rng.normal(0.0, 0.02)))
        self._turn_lead_s = self.params.turn_lead_time_s * (1.0 + float(rng.normal(0.0, 0.05)))
        beyond = (
            spec.start_beyond_aisle_m if spec.origin == "bottom" else self.params.top_start_beyond_m
        )
        self._start_beyond_m = beyond
        s0 = aisle.length_m + beyond
        x0, y0 = aisle.from_frame(s0, self._preferred_lateral)
        ux, uy = aisle.direction
        self._heading = math.atan2(-uy, -ux)  # walking towards the aisle's top
        self._end_s = -end_beyond_top_m
        self.x_m = x0
        self.y_m = y0
        self.vx_mps = 0.0
        self.vy_mps = 0.0
        self.shoulder_turn_rad = 0.0
        self.behaviour = "walk"
        self._pass_side: int = 0  # +1 = pass on the robot's left (aisle lateral > robot's)
        self._wait_since_s: float | None = None
        self._blocked_done = False
        self._elapsed_s = 0.0
        self._robot_away_mps = 0.0  # the robot's speed away from them along their walk (move)
        self._planned_turn = 0.0
        self._squeezing = False  # passing a robot that stepped aside (set by _decide)
        self._want_lat = 0.0  # the sidestep speed they intend (aisle frame, + = left)
        # the gait's own limit this tick (an aperture, set by _decide): a desired speed the
        # walker slows to through the driving force, not a wall their velocity hits
        self._gait_speed_mps = math.inf
        self._wall_cache: tuple[float, float, float] | None = None
        self.waited_s = 0.0
        self._free_runs: dict[tuple[float, float, float], float] = {}
        self.walked_m = 0.0
        self._stand_since_s: float | None = None
        self._stood = False
        self.turned_back = False
        # the behaviour towards the robot: reacting since (None: not yet), reaction over
        self._reaction_since_s: float | None = None
        self._reaction_over = spec.behaviour == "regular"
        self._touched_robot = False
        self._robot_coming = False  # the robot moves towards them along the aisle
        self._looking_since_s: float | None = None  # curious/threatening: arrived at
        self.entered_at_s: float | None = None if spec.enter_s > 0 else 0.0
        self.done_at_s: float | None = None
        self._start_xy = (x0, y0)
        self._cos_half_view = math.cos(math.radians(self.params.field_of_view_deg / 2))
        self._max_turn_rad = math.radians(spec.max_shoulder_turn_deg)
        # (l_r, radius, s_r) -> _gaps of the current tick; dropped at every tick's start
        self._gaps_memo: (
            tuple[tuple[float, float, float], tuple[tuple[float, float], tuple[float, float]]]
            | None
        ) = None

    # ------------------------------------------------------------------ scenario helpers
    @property
    def entered(self) -> bool:
        """In the scene since ``enter_s`` (still so once at the end of their walk)."""
        return self.entered_at_s is not None

    @property
    def present(self) -> bool:
        """In the scene: entered (``enter_s`` passed) and not yet gone."""
        return self.entered_at_s is not None and not self.done

    @property
    def walking_away_lane_sign(self) -> float:
        """+1 when they walk towards the origin aisle's bottom (the robot's direction)."""
        toward_bottom = self.spec.origin == "top"
        return 1.0 if toward_bottom != self.turned_back else -1.0

    def free_walk_time_s(self) -> float:
        """Time the walk from start to end takes alone, at the desired speed."""
        length = self.aisle.length_m + self._start_beyond_m - self._end_s
        if self.spec.turn_back_after_m is not None:
            length = 2.0 * min(self.spec.turn_back_after_m, length)
        extra = 0.0
        if self.spec.stop_after_m is not None:
            extra = math.inf if self.spec.stop_for_s is None else self.spec.stop_for_s
        return length / self._speed + self.params.relaxation_time_s + extra

    def try_enter(self, *, t_s: float, robot: RobotObstacle) -> bool:
        """Appear at the start once ``enter_s`` has passed and the spot is free of the robot."""
        if self.entered_at_s is not None:
            return True
        if t_s + 1e-9 < self.spec.enter_s:
            return False
        if self.clearance_to(robot) < 0.3:
            return False
        self.entered_at_s = t_s
        self._elapsed_s = 0.0
        return True

    # ------------------------------------------------------------------ state
    @property
    def body_angle_rad(self) -> float:
        """World angle of the shoulder line (the ellipse's long axis)."""
        return wrap_angle(self._heading + math.pi / 2 + self.shoulder_turn_rad)

    @property
    def done(self) -> bool:
        """True once they reached the end of their walk."""
        return self.behaviour == "done"

    def state(self) -> PersonState:
        """Ground truth as a :class:`PersonState`."""
        return PersonState(  # positional: built a few times per person and tick
            self.x_m,
            self.y_m,
            self._heading,
            self.vx_mps,
            self.vy_mps,
            self.shoulder_turn_rad,
            self.spec.breadth_m,
            self.spec.depth_m,
            self.behaviour if self.entered_at_s is not None else "absent",
        )

    def _turns_into(self, robot: RobotObstacle, turn_rad: float, near_range_m: float) -> bool:
        """Whether turning the shoulders to ``turn_rad`` where they stand closes their gap to
        the robot below touching."""
        if math.hypot(self.x_m - robot.x_m, self.y_m - robot.y_m) >= near_range_m:
            return False
        angle = wrap_angle(self._heading + math.pi / 2 + turn_rad)
        new_gap = self._gap_to(robot, self.x_m, self.y_m, angle)
        return new_gap < _TOUCH_GAP_M and new_gap < self.clearance_to(robot)

    def _gap_to(self, robot: RobotObstacle, x_m: float, y_m: float, angle_rad: float) -> float:
        """Gap between this body at (x, y), its shoulders at ``angle_rad``, and the robot."""
        return ellipse_circle_clearance(
            x_m, y_m, angle_rad, self._a, self._b, robot.x_m, robot.y_m, robot.radius_m
        )

    def clearance_to(self, robot: RobotObstacle) -> float:
        """Gap between this body and the robot's footprint."""
        return ellipse_circle_clearance(
            self.x_m,
            self.y_m,
            self.body_angle_rad,
            self._a,
            self._b,
            robot.x_m,
            robot.y_m,
            robot.radius_m,
        )

    # ------------------------------------------------------------------ decisions
    def _gaps(
        self, l_r: float, radius: float, s_r: float | None = None
    ) -> tuple[tuple[float, float], tuple[float, float]]:
        """(width, centre) of the free gaps left and right of the robot, aisle frame.

        In the aisle its walls bound them; a robot standing beyond the aisle's end (in the
        corridor across it) is gone round through the free space there.
        """
        half = self.aisle.width_m / 2
        left_edge, right_edge = half, -half
        if s_r is not None and not (0.0 <= s_r <= self.aisle.length_m):
            left_edge = l_r + radius + self._free_run(s_r, l_r + radius, 1.0)
            right_edge = l_r - radius - self._free_run(s_r, l_r - radius, -1.0)
        left_w = left_edge - (l_r + radius)
        right_w = (l_r - radius) - right_edge
        return (left_w, (l_r + radius + left_edge) / 2), (right_w, (l_r - radius + right_edge) / 2)

    def _free_run(self, s_m: float, lateral_m: float, sign: float) -> float:
        """Free distance from (s, lateral) along the aisle's normal (5 cm steps, 2 m at most)."""
        key = (round(s_m, 2), round(lateral_m, 2), sign)
        cached = self._free_runs.get(key)
        if cached is not None:
            return cached
        if len(self._free_runs) > 256:
            self._free_runs.clear()
        run = 0.0
        aisle = self.aisle
        ux, uy = aisle.direction
        # Aisle.from_frame(s_m, lateral) with its s part taken out of the loop (same sums)
        base_x = aisle.top[0] + s_m * ux
        base_y = aisle.top[1] + s_m * uy
        grid = self.world.grid
        while run < 2.0:
            lateral = lateral_m + sign * (run + 0.05)
            if grid.is_occupied(base_x - lateral * uy, base_y + lateral * ux):  # 5 cm grid
                break
            run += 0.05
        self._free_runs[key] = run
        return run

    def _decide(
        self, s_p: float, l_p: float, s_r: float, l_r: float, radius: float
    ) -> tuple[float, float, float]:
        """Lateral target, desired speed and shoulder-turn target for this tick."""
        spec = self.spec
        params = self.params
        ahead = s_p - s_r  # > 0 while the robot is still in front of them
        self._planned_turn = 0.0
        self._squeezing = False
        self._gait_speed_mps = math.inf
        long_half = math.hypot(
            self._a * math.sin(self.shoulder_turn_rad), self._b * math.cos(self.shoulder_turn_rad)
        )
        passed = ahead < -(radius + self._b + 0.05)
        if s_p <= self._end_s:
            self.behaviour = "done"
            return l_p, 0.0, 0.0
        if spec.stop_after_m is not None and not self._stood and self.walked_m >= spec.stop_after_m:
            if self._stand_since_s is None:
                self._stand_since_s = self._elapsed_s
            if spec.stop_for_s is None or self._elapsed_s - self._stand_since_s < spec.stop_for_s:
                self.behaviour = "stand"
                return l_p, 0.0, math.radians(params.standing_turn_deg)
            self._stood = True
        reaction = self._react(s_p, l_p, s_r, l_r, radius, ahead, long_half)
        if reaction is not None:
            return reaction
        if passed:
            self.behaviour = "walk"
            return self._preferred_lateral, self._speed, 0.0
        # the same robot all tick long: its gaps once per tick (both sub-steps ask)
        key = (l_r, radius, s_r)
        if self._gaps_memo is None or self._gaps_memo[0] != key:
            self._gaps_memo = (key, self._gaps(l_r, radius, s_r))
        (left_w, left_c), (right_w, right_c) = self._gaps_memo[1]
        robot_stepped = abs(l_r) > 0.06
        target = self._preferred_lateral
        speed = self._speed
        turn_target = 0.0
        gap_to_robot = ahead - radius - long_half

        if spec.side == "same" and robot_stepped and not self._blocked_done and ahead > 0:
            # move over to the robot's side and stop in front of it
            self.behaviour = "block"
            target = max(
                -(self.aisle.width_m / 2 - self._a - 0.03),
                min(self.aisle.width_m / 2 - self._a - 0.03, l_r),
            )
            stop_gap = gap_to_robot - params.block_stop_gap_m
            speed = min(speed, max(0.0, stop_gap) / params.headway_s)
            if stop_gap < 0.3 and math.hypot(self.vx_mps, self.vy_mps) < 0.1:
                self.behaviour = "wait"
                if self._wait_since_s is None:
                    self._wait_since_s = self._elapsed_s
                if self._elapsed_s - self._wait_since_s >= spec.same_side_wait_s:
                    self._blocked_done = True
                    self._pass_side = 1 if left_w >= right_w else -1
            return target, speed, 0.0

        beside_the_way = not (0.0 <= s_r <= self.aisle.length_m) and (
            abs(l_r - self._preferred_lateral) > radius + self._a + 0.1
        )
        if beside_the_way:
            # a robot waiting beside the aisle's mouth is not in the way: walk on
            self.behaviour = "walk"
            return target, speed, 0.0
        if (
            self._robot_coming
            and s_p > self.aisle.length_m - params.make_way_depth_m
            and ahead > 0.0
            and gap_to_robot < params.make_way_gap_m
        ):
            # (nearly) not yet in the aisle and the robot backs out of it at them: step back
            # out of its way (standing their ground, both waited for good)
            self.behaviour = "make_way"
            return l_p, -params.make_way_speed_mps, 0.0
        if -(radius + self._b + 0.05) < ahead < 8.0:
            if self._pass_side == 0 or not robot_stepped:
                if abs(l_r) < 0.02:
                    self._pass_side = 1 if self._preferred_lateral >= 0 else -1
                else:
                    self._pass_side = 1 if left_w >= right_w else -1
            width, centre = (left_w, left_c) if self._pass_side > 0 else (right_w, right_c)
            self.behaviour = "pass" if robot_stepped else "walk"
            self._squeezing = robot_stepped
            if robot_stepped or (ahead < 3.0 and width < spec.breadth_m + 2 * params.pass_margin_m):
                target = centre
            # (behind a robot going their way they reach it at their speed less its: one
            # overtaking it turned sideways 1.3 m behind and crab-walked there at 0.7 m/s,
            # too slow to be seen overtaking a 0.6 m/s robot)
            closing_mps = self._speed - self._robot_away_mps
            time_to_robot = max(0.0, gap_to_robot) / max(closing_mps, 0.1)
            ratio = width / spec.breadth_m
            if (
                robot_stepped
                and ratio < params.critical_aperture_ratio
                and gap_to_robot < params.gap_slow_distance_m
            ):
                # Warren & Whang 1987: slower through an aperture narrower than 1.3 x the body
                factor = max(params.min_gap_speed_factor, ratio / params.critical_aperture_ratio)
                self._gait_speed_mps = self._speed * factor
            if width < spec.breadth_m + 2 * params.pass_margin_m:
                needed = min(
                    self._max_turn_rad,
                    shoulder_turn_for_width(
                        max(0.0, width / 2 - params.pass_margin_m), self._a, self._b
                    ),
                )
                self._planned_turn = needed
                if time_to_robot < self._turn_lead_s:
                    turn_target = needed
        return target, speed, turn_target

    def _react(
        self,
        s_p: float,
        l_p: float,
        s_r: float,
        l_r: float,
        radius: float,
        ahead: float,
        long_half: float,
    ) -> tuple[float, float, float] | None:
        """This tick's (lateral target, speed, shoulder turn) of a behaviour towards the
        robot (HuNavSim's, see the module docstring); ``None``: behave as a regular person."""
        kind = self.spec.behaviour
        if self._reaction_over:
            return None
        params = self.params
        if kind == "impassive":
            if self._touched_robot:  # bodies are solid: from now on they go round it
                self._reaction_over = True
                return None
            self.behaviour = "impassive"
            return self._preferred_lateral, self._speed, 0.0
        distance = math.hypot(ahead, l_p - l_r)
        if self._reaction_since_s is None:
            if ahead <= 0.0 or distance > params.reaction_distance_m:
                return None  # not noticed yet
            self._reaction_since_s = self._elapsed_s
        if ahead < -(radius + self._b):  # the robot is behind them: the reaction is over
            self._reaction_over = True
            return None
        since = self._elapsed_s - self._reaction_since_s
        room = self.aisle.width_m / 2 - self._a - _WALL_GAP_M
        on_its_line = max(-room, min(room, l_r))
        if kind == "surprised":
            if since >= params.surprised_s:
                self._reaction_over = True
                return None
            self.behaviour = "surprised"
            return l_p, 0.0, 0.0
        if kind == "scared":
            if since >= params.scared_s:  # HuNavSim's behaviours last a while, then pass
                self._reaction_over = True
                return None
            self.behaviour = "scared"
            (left_w, left_c), (right_w, right_c) = self._gaps(l_r, radius, s_r)
            width, centre = (left_w, left_c) if left_w >= right_w else (right_w, right_c)
            speed = self._speed * params.scared_speed_factor
            wide_enough = (
                self.spec.breadth_m + 2 * params.pass_margin_m + params.scared_gap_margin_m
            )
            if width < wide_enough:
                # they will not squeeze past: wait well short of the robot until it moves on
                keep = params.curious_stop_distance_m
                speed = min(speed, max(0.0, distance - keep) / params.headway_s)
            return centre, speed, 0.0
        gap = distance - radius - self._b  # facing it: their chest towards the footprint
        if kind == "curious":
            if self._looking_since_s is None:
                approach = max(
                    params.curious_min_speed_mps, self._speed * distance / params.curious_view_m
                )
                left = distance - params.curious_stop_distance_m
                speed = min(approach, max(0.0, left) / params.headway_s)
                self.behaviour = "curious"
                if left <= _ARRIVED_M:
                    self._looking_since_s = self._elapsed_s
                return on_its_line, speed, 0.0
            if self._elapsed_s - self._looking_since_s >= params.curious_s:
                self._reaction_over = True
                return None
            self.behaviour = "curious"
            return l_p, 0.0, 0.0
        # threatening: walk at it and stand in its way, following it if it moves
        if self._looking_since_s is not None and (
            self._elapsed_s - self._looking_since_s >= params.threat_s
        ):
            self._reaction_over = True
            return None
        left = gap - params.threat_gap_m
        if self._looking_since_s is None and left <= _ARRIVED_M:
            self._looking_since_s = self._elapsed_s
        self.behaviour = "threatening"
        return on_its_line, min(self._speed, max(0.0, left) / params.headway_s), 0.0

    @property
    def ignores_robot(self) -> bool:
        """No social force from the robot and no slowing for it (impassive, untouched)."""
        return self.spec.behaviour == "impassive" and not self._touched_robot

    @property
    def seeks_robot(self) -> bool:
        """Walking at the robot on purpose (curious, threatening): its push does not apply."""
        return (
            self.spec.behaviour in ("curious", "threatening")
            and self._reaction_since_s is not None
            and not self._reaction_over
        )

    # ------------------------------------------------------------------ dynamics
    def _turn_round(self) -> None:
        """Turn round and leave the way they came (the frame flips: still decreasing s)."""
        self.turned_back = True
        self.aisle = reversed_aisle(self.aisle)
        self._heading = wrap_angle(self._heading + math.pi)
        self._end_s = -self._start_beyond_m
        self._preferred_lateral = -self._preferred_lateral
        self._pass_side = 0
        # the shoulders keep their turn (an ellipse turned by pi is the same body); they
        # square up at the usual rate
        self._wall_cache = None
        self._want_lat = -self._want_lat  # the lateral axis flips with the frame

    def step(
        self,
        *,
        dt_s: float,
        robot: RobotObstacle,
        others: Sequence[PersonState] = (),
    ) -> PersonState:
        """Advance by ``dt_s`` (in ``params.substeps`` sub-steps) next to ``robot`` and the
        other people present (their states at the start of the tick); the state after."""
        self.move(dt_s=dt_s, robot=robot, others=others)
        return self.state()

    def move(
        self,
        *,
        dt_s: float,
        robot: RobotObstacle,
        others: Sequence[PersonState] = (),
    ) -> None:
        """:meth:`step` without building the resulting state (the simulator reads it once)."""
        if dt_s <= 0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        if self.entered_at_s is None:
            return
        self._elapsed_s += dt_s
        self._gaps_memo = None
        if self._elapsed_s <= self.spec.start_delay_s or self.done:
            self.vx_mps = self.vy_mps = 0.0
            if self.done and self.done_at_s is None:
                self.done_at_s = self._elapsed_s
            return
        params = self.params
        if (
            self.spec.turn_back_after_m is not None
            and not self.turned_back
            and self.walked_m >= self.spec.turn_back_after_m
        ):
            self._turn_round()
        aisle = self.aisle
        ux, uy = aisle.direction
        nx, ny = aisle.left_normal
        s_r, l_r = aisle.to_frame(robot.x_m, robot.y_m)
        # the robot backing towards them along the aisle: moving their way (their frame walks
        # towards -s) with its back to them (facing where they walk)
        self._robot_coming = (
            robot.vx_mps * ux + robot.vy_mps * uy > _ROBOT_COMING_MPS
            and robot.theta_rad is not None
            and math.cos(wrap_angle(robot.theta_rad - self._heading)) > -_FACING_COS
        )
        h = dt_s / params.substeps
        # the robot walking away ahead of them (same way): they close in only by the difference
        self._robot_away_mps = max(0.0, -(robot.vx_mps * ux + robot.vy_mps * uy))
        robot_standing = robot.speed_mps < 0.05
        # the others stand still during the tick (their states at its start): their aisle
        # frame once, not per sub-step
        seen = [
            (other, *aisle.to_frame(other.x_m, other.y_m), -(other.vx_mps * ux + other.vy_mps * uy))
            for other in others
        ]
        max_turn = math.radians(self.spec.shoulder_turn_rate_degps) * h
        contact_range_m = robot.radius_m + self._a + 0.3
        near_range_m = robot.radius_m + self._a + 0.1
        v_cap = params.max_speed_factor * self._speed
        for _ in range(params.substeps):
            s_p, l_p = aisle.to_frame(self.x_m, self.y_m)
            target_l, speed, turn_target = self._decide(s_p, l_p, s_r, l_r, robot.radius_m)
            if self.done:
                self.vx_mps = self.vy_mps = 0.0
                self.done_at_s = self._elapsed_s
                break
            if others:
                target_l, speed, meet_turn = self._mind_others(s_p, l_p, target_l, speed, seen)
                turn_target = max(turn_target, meet_turn)
            # the gait's limits (an aperture, a crab-walk) are speeds the walker slows to in
            # the relaxation time, as to any desired speed (Helbing & Molnar 1995); they start
            # slowing as they start turning. Applied as a hard cap, a turn past 60 degrees
            # took 0.76 m/s off a 1.5 m/s walker in one tick (7.6 m/s^2), which no walker
            # does and no tracker can follow.
            gait_speed = self._gait_speed_mps
            if max(self.shoulder_turn_rad, turn_target) > _SIDEWAYS_TURN_RAD:
                gait_speed = min(gait_speed, params.sideways_speed_mps)
            # shoulder turn, rate limited
            delta = turn_target - self.shoulder_turn_rad
            turned = self.shoulder_turn_rad + max(-max_turn, min(max_turn, delta))
            if turned != self.shoulder_turn_rad and self._turns_into(robot, turned, near_range_m):
                # bodies are solid to a turn too: a shoulder does not swing into the robot
                # (touching it, they step aside first; the sidestep builds up over a step)
                turned = self.shoulder_turn_rad
            self.shoulder_turn_rad = turned
            # hard speed limit: free distance to the robot along the walking direction
            # the body they will have: someone about to turn their shoulders for a gap walks
            # on at speed towards it rather than braking for their square body
            half_w = min(
                ellipse_half_width(self.shoulder_turn_rad, self._a, self._b),
                ellipse_half_width(self._planned_turn, self._a, self._b),
            )
            long_half = math.hypot(
                self._a * math.sin(self.shoulder_turn_rad),
                self._b * math.cos(self.shoulder_turn_rad),
            )
            ahead = s_p - s_r
            ignoring = self.ignores_robot
            if not ignoring and ahead > 0 and abs(l_p - l_r) < robot.radius_m + half_w:
                free = ahead - robot.radius_m - long_half
                speed = min(speed, max(0.0, free - params.stop_margin_m) / params.headway_s)
            # someone who cannot go on stands still rather than sway in the pushes
            hold = speed < 0.05
            # driving force: along the aisle towards v0, across it towards the wanted line
            v_along = -(self.vx_mps * ux + self.vy_mps * uy)
            v_lat = self.vx_mps * nx + self.vy_mps * ny
            want_lat = params.lateral_gain_per_s * (target_l - l_p)
            want_lat = max(
                -params.max_lateral_speed_mps, min(params.max_lateral_speed_mps, want_lat)
            )
            # the sidestep they intend builds up over a step, it does not jump
            ramp = params.sidestep_ramp_mps2 * h
            want_lat = max(self._want_lat - ramp, min(self._want_lat + ramp, want_lat))
            self._want_lat = want_lat
            desired = min(speed, gait_speed)
            f_along = (desired - v_along) / params.relaxation_time_s
            f_lat = (want_lat - v_lat) / params.lateral_relaxation_time_s
            fx = -f_along * ux + f_lat * nx
            fy = -f_along * uy + f_lat * ny
            # robot interaction (Moussaid 2009), on the body gap
            waiting_for_robot = hold and robot_standing
            # someone waiting for a standing robot is not pushed; nor is someone who ignores
            # it or walks at it on purpose
            # (a shopper standing at a shelf is not pushed off their spot by a robot coming:
            # it is for the robot to wait for them, not for them to make way)
            if not (waiting_for_robot or ignoring or self.seeks_robot or self.behaviour == "stand"):
                rfx, rfy = self._robot_force(robot)
                back = rfx * ux + rfy * uy  # > 0: against their walk (towards +s)
                cap = params.squeeze_push_share * desired / params.relaxation_time_s
                if self._squeezing and back > cap:
                    rfx -= (back - cap) * ux
                    rfy -= (back - cap) * uy
                fx += rfx
                fy += rfy
            if self.behaviour == "scared":
                sfx, sfy = self._scared_force(robot)
                fx += sfx
                fy += sfy
            for other in others:
                pfx, pfy = self._person_force(other)
                fx += pfx
                fy += pfy
            # body contact range: the same short-range push as from a wall, from the robot's
            # footprint, so that a person squeezing past centres between robot and shelf
            cdx = self.x_m - robot.x_m
            cdy = self.y_m - robot.y_m
            cd = math.hypot(cdx, cdy)
            angle = self.body_angle_rad  # the shoulders keep this turn for the sub-step
            body_gap: float | None = None  # this sub-step's gap to the robot, computed once
            if cd < contact_range_m and cd > 0:
                body_gap = self._gap_to(robot, self.x_m, self.y_m, angle)
                mag = params.wall_force_mps2 * math.exp(-max(body_gap, 0.0) / params.wall_range_m)
                fx += mag * cdx / cd
                fy += mag * cdy / cd
            # walls (the gap of the last sub-step's end, or computed afresh)
            if self._wall_cache is None:
                self._wall_cache = ellipse_wall_clearance(
                    self.world,
                    self.x_m,
                    self.y_m,
                    angle,
                    self._a,
                    self._b,
                    cutoff_m=WALL_FORCE_CUTOFF_M,
                )
            gap, wnx, wny = self._wall_cache
            if gap < WALL_FORCE_CUTOFF_M:
                mag = params.wall_force_mps2 * math.exp(-max(gap, 0.0) / params.wall_range_m)
                fx += mag * wnx
                fy += mag * wny
            vx = self.vx_mps + fx * h
            vy = self.vy_mps + fy * h
            if waiting_for_robot:
                # waiting for a standing robot: no creeping back and forth along the walk (a
                # side-step round the robot stays free)
                along_v = vx * ux + vy * uy
                vx -= along_v * ux
                vy -= along_v * uy
            # speed caps: overall (1.3 v0) and along the walk (the free-distance rule: what
            # keeps them off the robot and the person ahead; the gait's limits are not caps)
            v = math.hypot(vx, vy)
            if v > v_cap:
                vx *= v_cap / v
                vy *= v_cap / v
            along = -(vx * ux + vy * uy)
            if along > speed and along > 0:
                excess = along - speed
                vx += excess * ux
                vy += excess * uy
            # lateral speed: a shopper side-steps at most ~0.6 m/s
            lat = vx * nx + vy * ny
            if abs(lat) > params.max_lateral_speed_mps:
                corr = lat - math.copysign(params.max_lateral_speed_mps, lat)
                vx -= corr * nx
                vy -= corr * ny
            new_x = self.x_m + vx * h
            new_y = self.y_m + vy * h
            # never step into the robot
            near = math.hypot(new_x - robot.x_m, new_y - robot.y_m) < near_range_m
            if near:
                old_gap = (
                    body_gap
                    if body_gap is not None
                    else self._gap_to(robot, self.x_m, self.y_m, angle)
                )
                new_gap = self._gap_to(robot, new_x, new_y, angle)
                if new_gap < _TOUCH_GAP_M and new_gap < old_gap:
                    # bodies are solid: they bump into the robot (up to touching) and stop
                    new_x, new_y = self._up_to_touch(robot, angle, old_gap, new_x, new_y)
                    vx = vy = 0.0
                    self._touched_robot = True
            # nor into another person
            for other in others:
                if self._would_touch(other, new_x, new_y, angle):
                    vx = vy = 0.0
                    new_x, new_y = self.x_m, self.y_m
                    break
            # walls are solid: push back out if the body would go through
            # (only gaps under the force's cutoff matter: this one is the next sub-step's)
            wall_gap, wnx, wny = ellipse_wall_clearance(
                self.world, new_x, new_y, angle, self._a, self._b, cutoff_m=WALL_FORCE_CUTOFF_M
            )
            if wall_gap < 0.0:
                new_x -= wall_gap * wnx
                new_y -= wall_gap * wny
                inward = vx * wnx + vy * wny
                if inward < 0:
                    vx -= inward * wnx
                    vy -= inward * wny
                wall_gap = 0.0
            self._wall_cache = (wall_gap, wnx, wny)
            self.x_m, self.y_m = new_x, new_y
            self.vx_mps, self.vy_mps = vx, vy
            self.walked_m += max(0.0, -(vx * ux + vy * uy)) * h
            if math.hypot(vx, vy) < 0.05:
                self.waited_s += h

    def _mind_others(
        self,
        s_p: float,
        l_p: float,
        target_l: float,
        speed: float,
        seen: Sequence[tuple[PersonState, float, float, float]],
    ) -> tuple[float, float, float]:
        """Follow a person ahead in the same lane; keep to one's side for someone coming and,
        where the aisle is narrow, turn the shoulders to pass them (both do).

        ``seen``: each other person with their (s, lateral) in this walker's aisle frame and
        their speed along this walker's direction."""
        params = self.params
        aisle = self.aisle
        my_half = ellipse_half_width(self.shoulder_turn_rad, self._a, self._b)
        turn = 0.0
        for other, s_o, l_o, their_along in seen:  # their_along > 0: my direction
            ahead = s_p - s_o  # > 0: they are in front of me
            if ahead <= 0.0 or ahead > 8.0:
                continue
            other_a = other.breadth_m / 2
            other_b = other.depth_m / 2
            lateral_overlap = abs(l_o - l_p) < my_half + other_a
            # coming towards me, or facing me while held up (two people who stopped nose to
            # nose each took the other for someone standing to wait behind: a knot forever)
            facing_me = math.cos(wrap_angle(other.heading_rad - self._heading)) < _FACING_COS
            oncoming = their_along < -0.2 or (facing_me and their_along <= 0.2)
            if oncoming and ahead < params.keep_side_distance_m:
                # head-on: both keep to their side of the aisle, turned as much as the two
                # bodies need to fit side by side (half the width each, a margin each side)
                share = aisle.width_m / 4 - params.pass_margin_m / 2
                if share < self._a and ahead < 1.5:
                    turn = max(
                        turn,
                        min(
                            self._max_turn_rad,
                            shoulder_turn_for_width(share, self._a, self._b),
                        ),
                    )
                half_after = ellipse_half_width(turn, self._a, self._b)
                # both keep to their own right (+ lateral in every walker's frame, which
                # runs towards decreasing s): one rule for both, so they never pick the same
                target_l = aisle.width_m / 2 - half_after - 0.03
            elif lateral_overlap:
                free = ahead - self._b - other_b
                speed = min(speed, max(0.0, free - params.stop_margin_m) / params.headway_s)
        return target_l, speed, turn

    def _person_force(self, other: PersonState) -> tuple[float, float]:
        """Helbing & Molnar 1995 repulsion from another person, weaker behind one's back."""
        params = self.params
        dx = self.x_m - other.x_m
        dy = self.y_m - other.y_m
        dist = math.hypot(dx, dy)
        if dist < 1e-9 or dist > 3.0:
            return 0.0, 0.0
        mag = (
            params.person_force_v0_m2ps2
            / params.person_force_sigma_m
            * math.exp(-dist / params.person_force_sigma_m)
        )
        facing = math.cos(wrap_angle(math.atan2(-dy, -dx) - self._heading))
        if facing < self._cos_half_view:
            mag *= params.outside_view_weight
        return mag * dx / dist, mag * dy / dist

    def _would_touch(self, other: PersonState, new_x: float, new_y: float, angle: float) -> bool:
        """True when moving to (new_x, new_y) brings the two bodies into contact, closer."""
        if math.hypot(other.x_m - new_x, other.y_m - new_y) > 1.0:
            return False  # the gap is then the centre distance: far from touching
        other_angle = other.heading_rad + math.pi / 2 + other.shoulder_turn_rad

        def gap(x: float, y: float) -> float:
            d = math.hypot(other.x_m - x, other.y_m - y)
            if d > 1.0:
                return d
            direction = math.atan2(other.y_m - y, other.x_m - x)
            mine = ellipse_support(angle, self._a, self._b, direction)
            theirs = ellipse_support(other_angle, other.breadth_m / 2, other.depth_m / 2, direction)
            return d - mine - theirs

        new_gap = gap(new_x, new_y)
        return new_gap < 0.01 and new_gap < gap(self.x_m, self.y_m)

    def _up_to_touch(
        self, robot: RobotObstacle, angle: float, old_gap: float, new_x: float, new_y: float
    ) -> tuple[float, float]:
        """Where a move towards (new_x, new_y) first touches the robot (bisection on the
        share of the move; the gap then is under 1 cm, as close as a bump comes)."""
        if old_gap < _TOUCH_GAP_M:
            return self.x_m, self.y_m  # touching already: no closer
        low, high = 0.0, 1.0  # gap(low) >= touch, gap(high) < touch
        for _ in range(8):
            mid = 0.5 * (low + high)
            x = self.x_m + mid * (new_x - self.x_m)
            y = self.y_m + mid * (new_y - self.y_m)
            if self._gap_to(robot, x, y, angle) >= _TOUCH_GAP_M:
                low = mid
            else:
                high = mid
        return self.x_m + low * (new_x - self.x_m), self.y_m + low * (new_y - self.y_m)

    def _scared_force(self, robot: RobotObstacle) -> tuple[float, float]:
        """HuNavSim's extra push of a scared person from the robot: ``k / gap``, away."""
        dx = self.x_m - robot.x_m
        dy = self.y_m - robot.y_m
        dist = math.hypot(dx, dy)
        if dist < 1e-9:
            return 0.0, 0.0
        gap = max(dist - robot.radius_m - self._a, _SCARED_MIN_GAP_M)
        mag = self.params.scared_force_m2ps2 / gap
        return mag * dx / dist, mag * dy / dist

    def _robot_force(self, robot: RobotObstacle) -> tuple[float, float]:
        params = self.params
        if params.robot_force_mps2 == 0.0:
            return 0.0, 0.0
        dx = robot.x_m - self.x_m
        dy = robot.y_m - self.y_m
        dist = math.hypot(dx, dy)
        if dist < 1e-9 or dist > 6.0:
            return 0.0, 0.0
        eij_x, eij_y = dx / dist, dy / dist
        # interaction vector D = lambda (v_i - v_j) + e_ij
        lam = params.interaction_lambda
        d_x = lam * (self.vx_mps - robot.vx_mps) + eij_x
        d_y = lam * (self.vy_mps - robot.vy_mps) + eij_y
        d_norm = math.hypot(d_x, d_y)
        if d_norm < 1e-9:
            return 0.0, 0.0
        tx, ty = d_x / d_norm, d_y / d_norm
        theta = wrap_angle(math.atan2(eij_y, eij_x) - math.atan2(ty, tx))
        b_range = params.interaction_gamma * d_norm
        base = -params.robot_force_mps2 * math.exp(-dist / b_range)
        # n is the normal of t pointing to the left; the sign of theta picks the side
        n_x, n_y = -ty, tx
        sign = 1.0 if theta > 0 else -1.0
        k_t = math.exp(-((params.interaction_n_prime * b_range * theta) ** 2))
        k_n = math.exp(-((params.interaction_n * b_range * theta) ** 2))
        fx = base * (k_t * tx + k_n * sign * n_x)
        fy = base * (k_t * ty + k_n * sign * n_y)
        return fx, fy
