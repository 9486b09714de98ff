"""`Ros2Backend`: the `RobotBackend` of a robot reached through ROS 2 topics.

The same controller (``robot.controller.Controller``: planner + navigator) that runs inside the
simulator runs here on what the robot's sensors say: each tick reads the latest ``/odom`` and
``/scan`` through a `RobotIO`, turns them into a pose on the map, tracked people and contacts
(``perception.ScanPerception``: issue 12's particle filter and scan tracker), plans, and
sends the velocity command back. This module does not import ROS: the node (``node.py``)
implements `RobotIO` with rclpy, tests can implement it with plain Python.

Telemetry follows docs/robot-protocol.md: ``robot_pose`` is the best estimate of the robot;
``person_truth`` is null. When the robot is the simulated base (``study-app sim-base``), its
ground truth (``/study_app/sim/people``) may be fed in for rehearsals and tests: then
``robot_pose`` and ``person_truth`` are the truth and ``localisation`` the estimate, exactly as
in the in-process simulator, so the same crossing metrics measure both.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from study_app.robot.controller import Controller
from study_app.robot.geometry import ellipse_circle_clearance
from study_app.robot.navigator import NavigatorOutput
from study_app.robot.params import RobotParams
from study_app.robot.perception.scan import LaserScan
from study_app.robot.planner import Phase
from study_app.robot.ros2.perception import PerceptionResult, ScanPerception
from study_app.robot.types import (
    Condition,
    PersonEstimate,
    PersonState,
    Pose,
    TelemetrySample,
    Twist,
    VelocityCommand,
)
from study_app.robot.world import World


@dataclass(frozen=True, slots=True)
class Odometry:
    """The latest ``/odom``: pose in the odometry frame, velocity in the body frame.

    ``stamp_s``: when the pose was measured, on the robot's clock (the message's header stamp,
    the same clock as the scans' stamps); None where there is no such clock (in-process tests)."""

    pose: Pose
    velocity_body: Twist
    stamp_s: float | None = None


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """The simulated base's truth (``/study_app/sim/people``), map frame."""

    robot_pose: Pose
    robot_velocity: Twist
    people: tuple[PersonState, ...] = ()


@dataclass(frozen=True, slots=True)
class TickReport:
    """What the node publishes after a tick (pose estimate, state, markers)."""

    t_s: float
    pose: Pose
    position_std_m: float
    heading_std_rad: float
    activity: str
    phase: str
    condition: Condition
    command: VelocityCommand | None
    goal: Pose | None
    people: tuple[PersonEstimate, ...]
    tracking_lost: bool
    footprint_radius_m: float
    # the crossing as the planner sees it (the state topic)
    t_cross_s: float | None = None
    rotation_state: str = "none"
    step_side: str | None = None
    # localisation quality (the filter's fit: share of beams on the map), safety, inputs
    localisation_fit: float | None = None
    localised: bool | None = None
    safety_stop: bool = False
    missing_inputs: tuple[str, ...] = ()


class RobotIO(Protocol):
    """The robot's side of the backend: latest sensor readings in, commands and reports out."""

    def latest_odometry(self) -> Odometry | None: ...

    def latest_scan(self) -> LaserScan | None: ...

    def latest_truth(self) -> GroundTruth | None: ...

    def latest_mocap_person(self) -> PersonState | None:
        """The participant as a motion-capture system sees them (map frame; None: no mocap, or
        nothing fresh): recorded as the telemetry's outside truth, ``person_truth``."""
        ...

    def latest_external_pose(self) -> Pose | None:
        """The newest pose of an outside localisation (Nav2's AMCL, ``/amcl_pose``), in the map
        frame; the same object until a newer one arrives (None: there is none)."""
        ...

    def send_command(self, command: VelocityCommand) -> None: ...

    def report(self, report: TickReport) -> None: ...


@dataclass
class _Task:
    aisle: str
    start_index: int
    start_s: float
    finished: bool = False


@dataclass(frozen=True, slots=True)
class BackendConfig:
    """Timing of the ROS backend (ours)."""

    task_timeout_s: float = 60.0
    # a tracked person counts as behind the robot this far behind it along the aisle
    person_behind_m: float = 1.0
    # after the goal is reached, wait at most this long for the person to get past
    wait_for_person_s: float = 10.0


@dataclass
class Ros2Backend:
    """A `RobotBackend` over a `RobotIO` (see the module docstring)."""

    world: World
    params: RobotParams
    io: RobotIO
    start_pose: Pose
    perception: ScanPerception | None = None
    config: BackendConfig = field(default_factory=BackendConfig)
    # seconds of a steady clock (the node: time.monotonic). With it, the control and telemetry
    # time is the time that passed, not the ticks counted: a loop that runs late under load
    # (or is held up) keeps its timers, the telemetry's durations and the task timeout true.
    # Without it (in-process, stepped with a simulated base) each tick is dt_s.
    clock: Callable[[], float] | None = None
    # ``--localisation external``: the pose comes from an outside localisation (Nav2's AMCL):
    # our filter is set to each new external pose, as to an /initialpose, and only tracks
    # between them (the people tracker needs a pose at every scan)
    external_localisation: bool = False

    def __post_init__(self) -> None:
        self.dt_s = 1.0 / self.params.planner.rate_hz
        self.controller = Controller(world=self.world, params=self.params, condition=Condition())
        if self.perception is None:
            self.perception = ScanPerception(world=self.world, params=self.params)
        self.t_s = 0.0
        self._clock_origin_s = None if self.clock is None else self.clock()
        self.samples: list[TelemetrySample] = []
        self._pose = self.start_pose
        self._pose_pending = True  # re-anchor map -> odom at the next odometry reading
        self._navigating = False
        self._task: _Task | None = None
        self._goal_reached_s: float | None = None
        self._last: PerceptionResult | None = None
        self._external_applied: Pose | None = None
        # the laser is checked against the map once from each known pose, before driving
        self._preflight_at: Pose | None = self.start_pose
        self._preflight_pending = False  # a drive taken before the first scan: check it then
        # (the Controller built the map's routing grid: the first goal does not wait for it)

    # ------------------------------------------------------------------ RobotBackend
    @property
    def robot_pose(self) -> Pose:
        return self._pose

    @property
    def busy(self) -> bool:
        if self._task is not None and not self._task.finished:
            return True
        return self._navigating

    @property
    def task_done(self) -> bool:
        return self._task is not None and self._task.finished

    @property
    def condition(self) -> Condition:
        return self.controller.condition

    def set_condition(self, condition: Condition) -> None:
        self.controller.set_condition(condition)

    def go_to(self, place_name: str) -> None:
        self.go_to_pose(self.world.place(place_name).pose)

    def _preflight(self) -> None:
        """Refuse the first drive from a known pose when the scan does not fit the map there
        (``preflight.py``): a wrong laser mount is found before the robot moves. Without a
        fresh scan yet (a command right after start-up) the drive is taken and the robot holds
        still until one comes (`step`); the check then runs on it."""
        if self._preflight_at is None:
            return
        scan = self.io.latest_scan()
        if scan is None:
            self._preflight_pending = True
            return
        from study_app.robot.ros2.preflight import preflight_problem

        assert self.perception is not None
        problem = preflight_problem(
            scan, self._preflight_at, self.perception.mount, self.perception.field
        )
        if problem is not None:
            raise ValueError(problem)
        self._preflight_at = None
        self._preflight_pending = False

    def go_to_pose(self, goal: Pose) -> None:
        """Free navigation to any pose of the map (``/goal_pose``)."""
        if self._task is not None and not self._task.finished:
            raise ValueError("a task is running; wait until task_done")
        self._preflight()
        self.controller.set_goal(start=self._pose, goal=goal)
        self._navigating = True

    def start_commanded_task(
        self,
        *,
        aisle: str,
        pedestrian: Mapping[str, Any] | None,
        faults: Mapping[str, Any] | None,
    ) -> None:
        # pedestrian and faults describe a simulated person: a robot's people are real
        del pedestrian, faults
        self.start_task(aisle=aisle)

    def start_task(self, *, aisle: str) -> None:
        """Drive ``aisle`` from top to bottom, perceiving whoever comes."""
        if self.busy:
            raise ValueError("the robot is busy; wait until it is idle before starting a task")
        self._preflight()
        lane = self.world.aisle(aisle)
        bottom = f"bottom_of_{lane.name}_aisle"
        if bottom in self.world.place_names:
            goal = self.world.place(bottom).pose
        else:
            x, y = lane.from_frame(lane.length_m + 0.4, 0.0)
            goal = Pose(x, y, lane.heading_rad)
        self._task = _Task(aisle=aisle, start_index=len(self.samples), start_s=self.t_s)
        assert self.perception is not None
        self.perception.new_task()
        self._goal_reached_s = None
        self.controller.set_goal(start=self._pose, goal=goal)
        self._navigating = True

    def stop(self) -> None:
        self.controller.cancel()
        self._navigating = False
        if self._task is not None:
            self._task.finished = True
        self.io.send_command(VelocityCommand())

    def task_samples(self) -> list[TelemetrySample]:
        if self._task is None:
            return []
        return self.samples[self._task.start_index :]

    # ------------------------------------------------------------------ pose
    def set_pose(self, pose: Pose) -> None:
        """The robot is here on the map (``/initialpose``, ``--start-place``)."""
        if self.busy:
            raise ValueError("cannot re-localise while the robot is busy; send stop first")
        self._pose = pose
        self._pose_pending = True
        self._preflight_at = pose
        self.controller.navigator.reset()
        self.controller.reset_pose()

    def _perceive(self) -> PerceptionResult | None:
        odom = self.io.latest_odometry()
        perception = self.perception
        assert perception is not None
        if odom is None:
            return None
        if self._pose_pending:
            perception.reset(map_pose=self._pose, odom_pose=odom.pose)
            self._pose_pending = False
        if self.external_localisation:
            external = self.io.latest_external_pose()
            if external is not None and external is not self._external_applied:
                perception.reset(map_pose=external, odom_pose=odom.pose)
                self._external_applied = external
                if self._preflight_at is not None:
                    # the laser is checked where the outside localisation puts the robot
                    # (AMCL's pose, not the --start-place it corrected)
                    self._preflight_at = external
        result = perception.update(
            dt_s=self.dt_s,
            odom_pose=odom.pose,
            odom_velocity_body=odom.velocity_body,
            scan=self.io.latest_scan(),
            odom_stamp_s=odom.stamp_s,
        )
        self._pose = result.pose
        self._last = result
        return result

    # ------------------------------------------------------------------ ticks
    def idle_tick(self) -> None:
        """Keep the pose and the people up to date while no goal runs (no command sent)."""
        self._tick_starts()
        result = self._perceive()
        self._tick_ends()
        if result is not None:
            self.io.report(
                self._report(result, activity="idle", phase="idle", command=None, goal=None)
            )

    def _tick_starts(self) -> None:
        if self.clock is not None and self._clock_origin_s is not None:
            # strictly increasing, for the telemetry's order
            self.t_s = max(self.t_s + 1e-3, self.clock() - self._clock_origin_s)

    def _tick_ends(self) -> None:
        if self.clock is None:
            self.t_s += self.dt_s

    def missing_inputs(self) -> tuple[str, ...]:
        """The sensors whose readings are missing or stale now (the robot holds still)."""
        missing = []
        if self.io.latest_odometry() is None:
            missing.append("odom")
        if self.io.latest_scan() is None:
            missing.append("scan")
        return tuple(missing)

    def step(self) -> TelemetrySample:
        self._tick_starts()
        result = self._perceive()
        missing = self.missing_inputs()
        if result is None or missing:
            # no odometry, or no (fresh) scan: never drive without perception - hold still
            # and say so in the telemetry (the node logs why: a dead driver, frozen stamps)
            self.io.send_command(VelocityCommand())
            self.controller.navigator.held_still()
            sample = TelemetrySample(
                t_s=round(self.t_s, 6),
                robot_pose=self._pose,
                robot_velocity=Twist() if result is None else result.velocity,
                command=VelocityCommand(),
                phase="wait",  # not "idle": that would read as the goal reached
                people=() if result is None else result.people,
                localisation=None if result is None else result.pose,
                safety_stop=True,
                safety_reason=f"no fresh {' or '.join(missing or ('odom',))}: holding still",
            )
            self.samples.append(sample)
            if result is not None:
                self.io.report(
                    self._report(
                        result,
                        activity="going_to" if self._task is None else "task",
                        phase="wait",
                        command=VelocityCommand(),
                        goal=None,
                        safety_stop=True,
                        missing=missing,
                    )
                )
            self._tick_ends()
            return sample
        if self._preflight_pending:
            try:
                self._preflight()
            except ValueError:
                self.stop()  # the drive ends here: the fault says why
                raise
        out = self.controller.tick(
            t_s=self.t_s,
            localisation=result.pose,
            odometry=result.velocity,
            people=result.people,
            contacts=result.contacts,
        )
        command = out.navigation.command
        self.io.send_command(command)
        plan = out.plan
        truth = self.io.latest_truth()
        sample = self._sample(result, truth, out.navigation, plan)
        self.samples.append(sample)
        activity = "task" if self._task is not None and not self._task.finished else "going_to"
        self.io.report(
            self._report(
                result,
                activity=activity,
                phase=str(plan.phase),
                command=command,
                goal=plan.goal,
                plan=plan,
                safety_stop=out.navigation.safety_stop,
            )
        )
        self._tick_ends()
        if plan.phase == Phase.IDLE and self.controller.planner.goal is None:
            if self._navigating:
                self.io.send_command(VelocityCommand())
            self._navigating = False
        self._update_task(result)
        return sample

    def _sample(
        self,
        result: PerceptionResult,
        truth: GroundTruth | None,
        navigation: NavigatorOutput,
        plan: object,
    ) -> TelemetrySample:
        from study_app.robot.planner import Plan

        assert isinstance(plan, Plan)
        radius = self.params.body.footprint_radius_m
        robot_pose, robot_velocity = result.pose, result.velocity
        person: PersonState | None = None
        people_truth: tuple[PersonState, ...] = ()
        clearance_person: float | None = None
        if truth is not None:
            robot_pose, robot_velocity = truth.robot_pose, truth.robot_velocity
            if truth.people:
                # as the simulator: the first person, and all of them when there are several
                person = truth.people[0]
                people_truth = truth.people if len(truth.people) > 1 else ()
                clearance_person = min(
                    ellipse_circle_clearance(
                        p.x_m,
                        p.y_m,
                        p.heading_rad + math.pi / 2 + p.shoulder_turn_rad,
                        p.breadth_m / 2,
                        p.depth_m / 2,
                        robot_pose.x_m,
                        robot_pose.y_m,
                        radius,
                    )
                    for p in truth.people
                )
            clearance_wall: float | None = (
                self.world.wall_distance(robot_pose.x_m, robot_pose.y_m) - radius
            )
        else:
            clearance_wall = result.clearance_wall_m
            others = [c.clearance_m for c in result.contacts[1:]]
            clearance_person = min(others) if others else None
            # a lab's motion capture: outside truth of the participant, never of the robot
            person = self.io.latest_mocap_person()
        return TelemetrySample(
            t_s=round(self.t_s, 6),
            robot_pose=robot_pose,
            robot_velocity=robot_velocity,
            command=navigation.command,
            **plan.telemetry_fields(),
            people=result.people,
            person_truth=person,
            people_truth=people_truth,
            localisation=result.pose,
            clearance_person_m=clearance_person,
            clearance_wall_m=clearance_wall,
            tracking_lost=result.tracking_lost,
            localisation_jump=result.localisation_jump,
            safety_stop=navigation.safety_stop,
            # why the safety layer changed the command, as the simulator stores it
            safety_reason=navigation.safety_reason,
        )

    def _update_task(self, result: PerceptionResult) -> None:
        task = self._task
        if task is None or task.finished:
            return
        elapsed_s = self.t_s - task.start_s
        # a goal with no route ends the task at once (nothing it could wait for changes the
        # map), once its telemetry has a start and an end: two blocked samples, 0.1 s
        unroutable = self.controller.planner.unreachable and len(self.task_samples()) >= 2
        if elapsed_s > self.config.task_timeout_s or unroutable:
            self._end_task()
            return
        if self._navigating:
            return
        if self._goal_reached_s is None:
            self._goal_reached_s = self.t_s
        lane = self.world.aisle(task.aisle)
        s_r, _ = lane.to_frame(result.pose.x_m, result.pose.y_m)
        ahead = [
            p
            for p in result.people
            if lane.to_frame(p.x_m, p.y_m)[0] >= s_r - self.config.person_behind_m
            and self.world.aisle_containing(p.x_m, p.y_m) is lane
        ]
        if not ahead or self.t_s - self._goal_reached_s > self.config.wait_for_person_s:
            self._end_task()

    def _end_task(self) -> None:
        if self._task is not None:
            self._task.finished = True
        if self._navigating:
            self.controller.cancel()
            self._navigating = False
        self.io.send_command(VelocityCommand())

    def _report(
        self,
        result: PerceptionResult,
        *,
        activity: str,
        phase: str,
        command: VelocityCommand | None,
        goal: Pose | None,
        plan: object = None,
        safety_stop: bool = False,
        missing: tuple[str, ...] = (),
    ) -> TickReport:
        from study_app.robot.planner import Plan

        p = self.params.perception
        belief = result.localisation
        # the filter's own spread when it has one; the protocol's localisation noise else
        std_xy_m = p.localisation_noise_m if belief is None else belief.std_xy_m
        std_theta = (
            math.radians(p.localisation_heading_noise_deg)
            if belief is None
            else belief.std_theta_rad
        )
        planned = plan if isinstance(plan, Plan) else None
        return TickReport(
            t_s=self.t_s,
            pose=result.pose,
            position_std_m=std_xy_m,
            heading_std_rad=std_theta,
            t_cross_s=None if planned is None else planned.t_cross_s,
            rotation_state="none" if planned is None else str(planned.rotation_state),
            step_side=None if planned is None else planned.step_side,
            localisation_fit=None if belief is None else belief.fit,
            localised=None if belief is None else belief.converged,
            safety_stop=safety_stop,
            missing_inputs=missing,
            activity=activity,
            phase=phase,
            condition=self.condition,
            command=command,
            goal=goal,
            people=result.people,
            tracking_lost=result.tracking_lost,
            footprint_radius_m=self.params.body.footprint_radius_m,
        )
