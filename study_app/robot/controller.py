"""The control loop: perception -> planner -> navigator at 10 Hz (paper Fig. 3).

:class:`Controller` does one tick from what the sensors report (localisation, odometry,
tracked people, range-finder contacts) and returns the plan and the velocity command; it
does not know whether the robot is simulated. The clock decides the pace:
:class:`SimulatedClock` advances as fast as the CPU goes, :class:`RealTimeClock` sleeps to
keep ticks ``1 / rate_hz`` apart in wall-clock time. :func:`run_ticks` drives any tick
function with either.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol, TypeVar

from study_app.robot.geometry import wrap_angle
from study_app.robot.navigator import Contact, Navigator, NavigatorOutput
from study_app.robot.params import RobotParams
from study_app.robot.planner import Plan, StepSlideRotatePlanner
from study_app.robot.robot_model import world_to_body
from study_app.robot.routing import NoRouteError, plan_route, prepare_routes
from study_app.robot.safety import SafetyLayer
from study_app.robot.types import Condition, PersonEstimate, Pose, Twist
from study_app.robot.world import World

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """Plan and command of one tick."""

    plan: Plan
    navigation: NavigatorOutput


class Controller:
    """One robot's planner and navigator, ticked at ``params.planner.rate_hz``."""

    def __init__(self, *, world: World, params: RobotParams, condition: Condition) -> None:
        self.world = world
        self.base_params = params  # the robot's own; a condition's overrides apply to these
        self.params = params = condition.params(params)
        self.dt_s = 1.0 / params.planner.rate_hz
        self.planner = StepSlideRotatePlanner(
            world=world, params=self.base_params, condition=condition, router=self._route_avoiding
        )
        self.navigator = Navigator(params=params, dt_s=self.dt_s)
        self.safety = SafetyLayer(world=world, params=params)
        self._fused: Pose | None = None
        # the map's routing grid now (a distance field, once per world), not in the first
        # go_to: that runs in the robot's event loop and would hold up its 10 Hz ticks
        prepare_routes(world, inflation_m=self._route_inflation_m(), fit_m=self._aisle_fit_m())

    def _route_inflation_m(self) -> float:
        return self.params.body.footprint_radius_m + self.params.planner.route_clearance_m

    def _aisle_fit_m(self) -> float:
        """Wall clearance at which the robot still fits on an aisle's centre line."""
        return self.params.body.footprint_radius_m + self.params.planner.wall_clearance_m

    @property
    def condition(self) -> Condition:
        return self.planner.condition

    def set_condition(self, condition: Condition) -> None:
        """Switch the condition: the robot's own parameters with its overrides applied drive
        the planner, the navigator and the safety layer from now on."""
        self.planner.set_condition(condition)
        self.params = params = self.planner.params
        self.dt_s = 1.0 / params.planner.rate_hz
        self.navigator.params = params
        self.navigator.dt_s = self.dt_s
        self.safety.params = params

    def set_goal(self, *, start: Pose, goal: Pose) -> list[tuple[float, float]]:
        """Route from ``start`` to ``goal`` through the map and drive it; returns the route.

        A goal the map leaves no way to (e.g. aisles too narrow for the footprint) is not an
        error of the caller's: the robot stays where it is and reports itself blocked with the
        reason (``planner.gave_up``), on a real robot as in the simulator; the route is empty."""
        try:
            route = plan_route(
                world=self.world,
                start=(start.x_m, start.y_m),
                goal=(goal.x_m, goal.y_m),
                inflation_m=self._route_inflation_m(),
                fit_m=self._aisle_fit_m(),
            )
        except NoRouteError as exc:
            self.planner.set_unreachable(goal, reason=f"no route to the goal ({exc})")
            return []
        self.planner.set_goal(goal, route=route)
        return route

    def _route_avoiding(
        self, start: tuple[float, float], goal: tuple[float, float], avoid: frozenset[str]
    ) -> list[tuple[float, float]]:
        """A route that keeps out of the named aisles (the planner's way round a block)."""
        return plan_route(
            world=self.world,
            start=start,
            goal=goal,
            inflation_m=self._route_inflation_m(),
            avoid_aisles=avoid,
            fit_m=self._aisle_fit_m(),
        )

    def cancel(self) -> None:
        """Drop the goal; the navigator brakes to a stop."""
        self.planner.cancel()

    def tick(
        self,
        *,
        t_s: float,
        localisation: Pose,
        odometry: Twist,
        people: tuple[PersonEstimate, ...],
        contacts: tuple[Contact, ...] = (),
    ) -> ControlOutput:
        """Plan and command for this tick."""
        pose = self.fuse_pose(localisation, odometry)
        plan = self.planner.update(t_s=t_s, pose=pose, velocity=odometry, people=people)
        nav = self.navigator.compute(
            pose=pose, velocity=odometry, plan=plan, people=people, contacts=contacts
        )
        return ControlOutput(plan, self._guard(pose, plan, nav, people, contacts))

    def _guard(
        self,
        pose: Pose,
        plan: Plan,
        nav: NavigatorOutput,
        people: tuple[PersonEstimate, ...],
        contacts: tuple[Contact, ...],
    ) -> NavigatorOutput:
        """The safety layer between navigator and base (``study_app.robot.safety``)."""
        v = nav.world_velocity
        verdict = self.safety.check(
            pose=pose, vx_mps=v.vx_mps, vy_mps=v.vy_mps, people=people, contacts=contacts
        )
        if verdict.reason is None:
            if nav.safety_stop:
                return replace(nav, safety_reason="slow: navigator guard")
            return nav
        self.navigator.apply_override(verdict.vx_mps, verdict.vy_mps, plan.travel_heading_rad)
        return NavigatorOutput(
            command=world_to_body(
                verdict.vx_mps,
                verdict.vy_mps,
                v.omega_radps,
                self.navigator.command_heading_rad(pose, v.omega_radps),
            ),
            world_velocity=Twist(verdict.vx_mps, verdict.vy_mps, v.omega_radps),
            safety_stop=True,
            safety_reason=verdict.reason,
        )

    def fuse_pose(self, localisation: Pose, odometry: Twist) -> Pose:
        """Complementary filter: odometry-predicted pose pulled towards the localisation.

        With ``pose_fusion_time_s = 0`` the localisation is used as is. A correction larger
        than 0.5 m (a re-localisation) is taken at once.
        """
        tau = self.params.perception.pose_fusion_time_s
        last = self._fused
        if tau <= 0 or last is None:
            self._fused = localisation
            return localisation
        dt = self.dt_s
        px = last.x_m + odometry.vx_mps * dt
        py = last.y_m + odometry.vy_mps * dt
        pth = last.theta_rad + odometry.omega_radps * dt
        if math.hypot(localisation.x_m - px, localisation.y_m - py) > 0.5:
            self._fused = localisation
            return localisation
        k = dt / (tau + dt)
        fused = Pose(
            px + k * (localisation.x_m - px),
            py + k * (localisation.y_m - py),
            wrap_angle(pth + k * wrap_angle(localisation.theta_rad - pth)),
        )
        self._fused = fused
        return fused

    def reset_pose(self) -> None:
        """Forget the fused pose (after the robot was moved by hand)."""
        self._fused = None


class Clock(Protocol):
    """Something that paces ticks."""

    dt_s: float

    def now_s(self) -> float: ...

    def wait_next_tick(self) -> None: ...


class SimulatedClock:
    """Simulated time: each tick advances ``dt_s`` at once."""

    def __init__(self, *, dt_s: float, start_s: float = 0.0) -> None:
        self.dt_s = dt_s
        self._now = start_s

    def now_s(self) -> float:
        return self._now

    def wait_next_tick(self) -> None:
        self._now += self.dt_s


class RealTimeClock:
    """Wall-clock time: :meth:`wait_next_tick` sleeps until the next tick boundary.

    A tick that overran is not made up for: the next one starts at once and the schedule is
    re-anchored, so the loop never bursts.
    """

    def __init__(
        self,
        *,
        dt_s: float,
        monotonic: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.dt_s = dt_s
        self._monotonic = monotonic
        self._sleep = sleep
        self._start = monotonic()
        self._next = self._start + dt_s
        self.overruns = 0

    def now_s(self) -> float:
        return self._monotonic() - self._start

    def wait_next_tick(self) -> None:
        now = self._monotonic()
        if now < self._next:
            self._sleep(self._next - now)
            self._next += self.dt_s
        else:
            self.overruns += 1
            self._next = now + self.dt_s


def run_ticks(
    tick: Callable[[], T],
    *,
    clock: Clock,
    until: Callable[[T], bool],
    max_ticks: int,
) -> list[T]:
    """Call ``tick`` once per clock tick until ``until(result)`` or ``max_ticks``."""
    results: list[T] = []
    for _ in range(max_ticks):
        result = tick()
        results.append(result)
        if until(result):
            break
        clock.wait_next_tick()
    return results
