"""What the planner reports: its phases, the body rotation's state, and one plan per tick."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TypedDict

from study_app.robot.types import Pose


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


GOAL_OCCUPIED_NOTE = "goal occupied"
"""The planner's note (prefix) while someone stands on its goal (read by the metrics)."""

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
# moving towards the goal: no progress here for the patience is a stall, not a wait
PROGRESS_PHASES = frozenset(
    {
        Phase.FREE,
        Phase.APPROACH,
        Phase.SLOW_DOWN,
        Phase.STEP,
        Phase.SLIDE,
        Phase.PASS,
        Phase.RETURN,
    }
)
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


class RotationState(StrEnum):
    """Body rotation of the slide-rotate phase."""

    NONE = "none"
    ROTATING = "rotating"
    ROTATED = "rotated"
    UNWINDING = "unwinding"


class PlanTelemetry(TypedDict):
    """The fields of a ``TelemetrySample`` that come from the plan."""

    phase: str
    rotation_state: str
    goal: Pose
    t_cross_s: float | None
    step_side: str | None
    planner_note: str | None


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

    def telemetry_fields(self) -> PlanTelemetry:
        """What a telemetry sample records of this plan: the same fields from the simulator
        and a real robot's backend, so the condition check and the metrics (``blocked_reason``,
        ``goal_occupied``) read a real robot's telemetry as they read the simulator's."""
        return PlanTelemetry(
            phase=str(self.phase),
            rotation_state=str(self.rotation_state),
            goal=self.goal,
            t_cross_s=self.t_cross_s,
            step_side=self.step_side,
            planner_note=self.note,
        )
