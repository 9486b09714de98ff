"""The planner's state and its bookkeeping, shared by the paper's core and the crowd policy.

:class:`PlannerState` holds what the step-slide-rotate core (``step_slide_rotate.py``) and the
multi-person policy (``crowd.py``) both read and change during a crossing: the phase and when it
began, the side stepped to, the body rotation, the held stop goal, the person being crossed, the
route. It owns the changes of phase, so every phase change resets the same things.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

from study_app.robot.params import RobotParams
from study_app.robot.planner.lanes import LaneFrame, LaneScan
from study_app.robot.planner.phases import (
    PROGRESS_PHASES,
    UNWIND_PHASES,
    Phase,
    RotationState,
)
from study_app.robot.types import Condition, PersonEstimate, Pose
from study_app.robot.world import Point, World

Router = Callable[[Point, Point, frozenset[str]], list[Point]]
"""Route from a point to a point avoiding the named aisles (``routing.plan_route``)."""


class PlannerState:
    """Goal, route and crossing state of the planner, and the commands that set them."""

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        condition: Condition,
        router: Router | None = None,
    ) -> None:
        self.world = world
        self.base_params = params  # the robot's own; a condition's overrides apply to these
        self.params = condition.params(params)
        self.condition = condition
        self.router = router
        self.note: str | None = None
        self.blocked_reason: str | None = None
        self._route: list[Point] = []
        self._final: Pose | None = None
        self._index = 1
        self._avoided_aisles: set[str] = set()
        self._goal_hold: Point | None = None  # waiting short of someone on the goal
        self._goal_free_since_s: float | None = None
        self._make_way_spot: Point | None = None  # arrived in a mouth: clearing it
        self._arrived = False  # reached the last goal (not cancelled): may make way
        self._progress: tuple[float, float, float] | None = None  # (t, x, y) last progress
        # each track's recent positions (t, x, y), to tell a slow walker from someone standing
        self._track_history: dict[int, deque[tuple[float, float, float]]] = {}
        # where each track was first seen: whether someone has kept one line all along
        self._track_origin: dict[int, tuple[float, float]] = {}
        self._reset_crossing()
        self.phase = Phase.IDLE

    # ------------------------------------------------------------------ commands
    def set_condition(self, condition: Condition) -> None:
        """Switch the condition (takes effect at the next crossing): ``params`` become the
        robot's own parameters with the condition's overrides applied."""
        self.condition = condition
        self.params = condition.params(self.base_params)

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
        self._avoided_aisles = set()
        self._goal_hold = None
        self._goal_free_since_s = None
        self._make_way_spot = None
        self._arrived = False

    def set_unreachable(self, goal: Pose, *, reason: str) -> None:
        """A goal with no route (``routing.plan_route`` found none): the robot stays where it
        is and reports itself blocked for ``reason`` from the start, rather than set off."""
        self._route = []
        self._final = goal
        self._index = 1
        self._reset_crossing()
        self.phase = Phase.BLOCKED
        self.blocked_reason = reason
        self.note = reason
        self._avoided_aisles = set()
        self._goal_hold = None
        self._make_way_spot = None
        self._arrived = False

    def cancel(self) -> None:
        """Drop the goal; the robot stops (and stays: no making way after a cancel)."""
        self._final = None
        self._route = []
        self._arrived = False
        self._make_way_spot = None
        self._reset_crossing()
        self.phase = Phase.IDLE

    @property
    def goal(self) -> Pose | None:
        return self._final

    @property
    def gave_up(self) -> bool:
        """The robot stopped for good: no room in the aisle and no other route."""
        return self.phase == Phase.BLOCKED

    @property
    def unreachable(self) -> bool:
        """The goal has no route at all (``set_unreachable``): nothing the robot waits for
        can change that, unlike a blocked aisle that may clear."""
        return self._final is not None and not self._route

    # ------------------------------------------------------------------ bookkeeping
    def _reset_crossing(self) -> None:
        self.step_side: str | None = None
        self.rotation_state = RotationState.NONE
        self._hold: Point | None = None
        self._lane: LaneFrame | None = None
        self._rotation_target_rad = 0.0
        self._phase_since_s = 0.0
        self._lost_since_s: float | None = None
        self._primary_id: int | None = None
        self._yield_left_s = -math.inf
        self._robot_along_mps = 0.0
        self._approach_memory: list[tuple[float, float]] = []
        self._wait_since_s: float | None = None
        # when the robot began waiting for each standing person (track id): its patience
        # with them runs across phase changes, not afresh from each
        self._blocked_since_s: dict[int, float] = {}
        self._clear_since_s: float | None = None
        self._back_out_target: Point | None = None
        self._after_back_out: str = "yield"
        self._back_out_speed_mps = self.params.planner.back_out_speed_mps
        self._given_way_until_s = -math.inf  # a walker given way to is out of the aisle then
        self._scan: LaneScan | None = None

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

    def _end_crossing(self, t_s: float) -> None:
        """The person (or the last of several) is crossed: unwind and return to the middle."""
        self._primary_id = None
        self._wait_since_s = None
        if self.rotation_state != RotationState.NONE:
            self.rotation_state = RotationState.UNWINDING
        self._set_phase(Phase.RETURN, t_s)

    def _stalled(self, t_s: float, x: float, y: float) -> bool:
        """Moving towards the goal but no ``stall_distance_m`` covered in ``patience_s``."""
        planner = self.params.planner
        if self.phase not in PROGRESS_PHASES or self._goal_hold is not None:
            self._progress = None  # waiting on purpose (or for someone on the goal)
            return False
        if (
            self._progress is None
            or math.hypot(x - self._progress[1], y - self._progress[2]) >= planner.stall_distance_m
        ):
            self._progress = (t_s, x, y)
            return False
        return t_s - self._progress[0] > planner.patience_s

    def _remember_tracks(self, people: tuple[PersonEstimate, ...], t_s: float) -> None:
        window = self.params.planner.standing_window_s
        seen = set()
        for person in people:
            seen.add(person.track_id)
            self._track_origin.setdefault(person.track_id, (person.x_m, person.y_m))
            history = self._track_history.setdefault(person.track_id, deque())
            history.append((t_s, person.x_m, person.y_m))
            while history and history[0][0] < t_s - window:
                history.popleft()
        for track_id in [k for k in self._track_history if k not in seen]:
            del self._track_history[track_id]
            self._track_origin.pop(track_id, None)

    def _is_standing(self, person: PersonEstimate) -> bool:
        """Slower than ``standing_speed_mps`` now and, over the last ``standing_window_s``,
        moved less than half of what that speed covers (a slow walker keeps going)."""
        planner = self.params.planner
        if person.speed_mps >= planner.standing_speed_mps:
            return False
        history = self._track_history.get(person.track_id)
        if (
            not history
            or history[-1][0] - history[0][0] < planner.standing_window_s - 1.0 / planner.rate_hz
        ):
            return True  # too new to tell: its speed says standing
        t0, x0, y0 = history[0]
        moved = math.hypot(person.x_m - x0, person.y_m - y0)
        return moved < 0.5 * planner.standing_speed_mps * planner.standing_window_s

    def _waited_s(self, t_s: float) -> float:
        if self._wait_since_s is None:
            self._wait_since_s = t_s
        return t_s - self._wait_since_s

    def _waited_for_s(self, person: PersonEstimate, t_s: float) -> float:
        """How long the robot has been held up by this standing person, whatever phases it
        went through meanwhile (a phase change does not restart the patience)."""
        since = self._blocked_since_s.setdefault(person.track_id, t_s)
        return t_s - since
