"""A headless, deterministic simulation of the store: robot, controller, sensors, one person.

This is the in-process simulated robot the study app wraps. It steps at the controller rate
(10 Hz) as fast as the CPU goes; pace it with :class:`~study_app.robot.controller.RealTimeClock`
for a live view.

Usage
-----
>>> from study_app.robot import simulator as s
>>> sim = s.StoreSimulation(world="senft2020_store", params=s.RobotParams(), seed=3)
>>> sim.set_condition(s.Condition.from_switches(rotation=True, slide=True))
>>> sim.start_task(aisle="left", pedestrian=s.PedestrianSpec(speed_mps=1.2, side="left"))
>>> while sim.busy:
...     sample = sim.step()          # one 0.1 s tick -> TelemetrySample
>>> sim.task_done
True
>>> metrics = s.crossing_metrics(sim.task_samples(), world=sim.world, aisle="left",
...                              condition=sim.condition)
>>> metrics.collision
False

API
---
``StoreSimulation(*, world="senft2020_store", params=RobotParams(), seed=0,
start_place=None, perception=None, initial_pose="known", base=None)``
    ``base`` (``sim/base.py``) defaults to the honest base - 20 ms command latency, a velocity
    loop, jerk limits, noisy odometry - that the controller is tuned for;
    ``BaseParams(ideal=True)`` executes commands exactly (for unit tests of the algorithms).
    ``world`` is a :class:`~study_app.robot.world.World`, a bundled map name or a TOML path.
    The robot starts at ``start_place`` (default: the first place of kind ``"robot"``).
    ``perception`` (default ``params.perception.level``): ``"lidar"`` simulates the LiDAR and
    odometry and runs the real pipeline on them (``sim.sensors``), ``"model"`` the light
    sensing model, ``"ground_truth"`` perfect sensing. ``initial_pose="unknown"`` starts the
    lidar localisation lost (uniform particles).
``set_condition(condition)``
    The 2 x 2 cell used from the next task (or free navigation) on.
``go_to(place_name)``
    Free navigation to a named place (routed around the shelves), nobody else in the store.
    ``ValueError`` for an unknown place or while a task runs.
``start_task(*, aisle, pedestrian, faults=None, goal_place=None)``
    The robot waits at the top of ``aisle`` (it must be within 0.5 m of that place; use
    ``go_to`` or ``place_robot`` first) and goes to the aisle's bottom (or ``goal_place``),
    crossing the simulated person who walks the aisle towards it. ``faults`` injects
    :class:`~study_app.robot.perception.SensorFaults`.
``step() -> TelemetrySample``
    Advance one tick (``1 / rate_hz`` s) and return what happened during it.
``busy`` / ``task_done``
    ``busy``: a navigation goal or a task is running. ``task_done``: the last task ended
    (robot at its goal and the person past it, or the task timed out).
``stop()``
    Drop the goal (the robot brakes to a stop) and end the running task.
``task_samples()`` / ``samples``
    Telemetry of the current/last task; of everything since creation.
``place_robot(place_name)`` / ``place_robot_at(pose)``
    Teleport the robot (simulation only), e.g. to reset between rehearsals.

One whole headless task (set up, run, measured) is :func:`study_app.robot.sim.run.simulate`.

Real time (a live view): pace the same ``step`` with the controller's clock::

    from study_app.robot.controller import RealTimeClock, run_ticks
    run_ticks(sim.step, clock=RealTimeClock(dt_s=sim.dt_s), until=lambda _: not sim.busy,
              max_ticks=3000)
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from study_app.robot.controller import Controller
from study_app.robot.geometry import ellipse_circle_clearance, wrap_angle
from study_app.robot.metrics import crossing_metrics
from study_app.robot.navigator import Contact
from study_app.robot.params import RobotParams
from study_app.robot.perception import (
    Detection,
    JumpDetector,
    LocalisationModel,
    PeopleTracker,
    SensorFaults,
    detect_people,
)
from study_app.robot.planner import Phase
from study_app.robot.robot_model import RobotState
from study_app.robot.sim.base import BaseParams, SimulatedBase
from study_app.robot.sim.pedestrian import Pedestrian, PedestrianSpec, RobotObstacle
from study_app.robot.sim.range_finders import RangeFinderParams, SimulatedRangeFinders
from study_app.robot.sim.sensor_profile import SensorProfile, apply_sensor_profile
from study_app.robot.sim.sensors import SimulatedLidarSensing
from study_app.robot.sim.task_inputs import simulation_inputs
from study_app.robot.types import (
    Condition,
    PersonEstimate,
    PersonState,
    Pose,
    TelemetrySample,
    Twist,
)
from study_app.robot.world import Aisle, World, load_world

PerceptionLevel = Literal["lidar", "model", "ground_truth"]

__all__ = [
    "Condition",
    "PedestrianSpec",
    "RobotParams",
    "SensorFaults",
    "StoreSimulation",
    "crossing_metrics",
]


@dataclass
class _Task:
    aisle: Aisle
    pedestrians: list[Pedestrian]
    faults: SensorFaults
    start_index: int
    start_s: float
    timeout_s: float
    dropout_window: tuple[float, float] | None = None
    jump_window: tuple[float, float] | None = None
    jump_offset: tuple[float, float] = (0.0, 0.0)
    finished: bool = False
    study_walker: bool = True  # the study's one scripted walker (not a scenario's people)

    @property
    def pedestrian(self) -> Pedestrian:
        return self.pedestrians[0]


def _resolve_world(world: World | str | Path) -> World:
    return world if isinstance(world, World) else load_world(world)


# parameters the simulator reads once, when it builds its base, sensors and clock
BUILT_IN_PREFIXES = ("body.", "perception.", "planner.rate_hz", "planner.people_tracking_range_m")


def _leaf(params: RobotParams, key: str) -> object:
    section, name = key.split(".", 1)
    return getattr(getattr(params, section), name)


class StoreSimulation:
    """The simulated store and robot (see the module docstring for the API)."""

    task_timeout_s = 60.0

    def __init__(
        self,
        *,
        world: World | str | Path = "senft2020_store",
        params: RobotParams | None = None,
        seed: int = 0,
        start_place: str | None = None,
        perception: PerceptionLevel | None = None,
        initial_pose: Literal["known", "unknown"] = "known",
        record_perception: bool = False,
        base: BaseParams | None = None,
        sensors: SensorProfile | None = None,
    ) -> None:
        # an honest sensor profile changes the base and what the robot knows of it
        honest = apply_sensor_profile(
            sensors, params=params or RobotParams(), base=base if base is not None else BaseParams()
        )
        self.params = honest.params
        perception = perception or self.params.perception.level
        if perception not in ("lidar", "model", "ground_truth"):
            raise ValueError(
                f"perception must be 'lidar', 'model' or 'ground_truth', got {perception!r}"
            )
        if initial_pose not in ("known", "unknown"):
            raise ValueError(f"initial_pose must be 'known' or 'unknown', got {initial_pose!r}")
        self.world = _resolve_world(world)
        self.seed = seed
        self.perception: PerceptionLevel = perception
        self.dt_s = 1.0 / self.params.planner.rate_hz
        root = np.random.SeedSequence(seed)
        rng_loc, rng_track, self._ped_seeds = root.spawn(3)
        self._rng_track = np.random.default_rng(rng_track)
        self._ped_seed_seq = self._ped_seeds
        if start_place is None:
            robots = [p for p in self.world.place_names if self.world.place(p).kind == "robot"]
            if not robots:
                raise ValueError(f"map {self.world.name!r} has no place of kind 'robot'")
            start_place = robots[0]
        start = self.world.place(start_place).pose
        # a base that behaves like a real one (late, jerk-limited, noisy odometry) unless a
        # caller asks for exact execution
        self._base = SimulatedBase(
            state=RobotState(start, Twist()),
            body=self.params.body,
            dt_s=self.dt_s,
            rng=np.random.default_rng(root.spawn(1)[0]),
            params=honest.base,
        )
        self.controller = Controller(world=self.world, params=self.params, condition=Condition())
        perception_params = self.params.perception
        self._localisation = LocalisationModel(
            params=perception_params, dt_s=self.dt_s, rng=np.random.default_rng(rng_loc)
        )
        self._jumps = JumpDetector(
            threshold_m=perception_params.localisation_jump_threshold_m, dt_s=self.dt_s
        )
        self._tracker = self._new_tracker()
        self._delay_queue: deque[list[Detection]] = deque()
        # perception "lidar": simulated LiDAR + odometry and the real pipeline (one seam)
        self.lidar: SimulatedLidarSensing | None = None
        if perception == "lidar":
            self.lidar = SimulatedLidarSensing(
                world=self.world,
                params=self.params,
                seed=root.spawn(1)[0],
                start_pose=start,
                known_start=initial_pose == "known",
                record_frames=record_perception,
            )
        # seeded last, and only when used: runs without a sensor profile keep their streams
        self._range_finders: SimulatedRangeFinders | None = None
        if honest.range_finders != RangeFinderParams():
            self._range_finders = SimulatedRangeFinders(
                params=honest.range_finders,
                dt_s=self.dt_s,
                rng=np.random.default_rng(root.spawn(1)[0]),
            )
        self._pose_error: LocalisationModel | None = None
        if honest.localisation_error_m > 0.0:
            error = perception_params.model_copy(
                update={"localisation_noise_m": honest.localisation_error_m}
            )
            self._pose_error = LocalisationModel(
                params=error, dt_s=self.dt_s, rng=np.random.default_rng(root.spawn(1)[0])
            )
        self.t_s = 0.0
        self.samples: list[TelemetrySample] = []
        self._task: _Task | None = None
        self._navigating = False
        self._task_count = 0

    # ------------------------------------------------------------------ properties
    @property
    def _robot(self) -> RobotState:
        """True state of the base (``sim/base.py``)."""
        return self._base.state

    @property
    def condition(self) -> Condition:
        return self.controller.condition

    @property
    def robot_pose(self) -> Pose:
        """True pose of the robot."""
        return self._robot.pose

    @property
    def busy(self) -> bool:
        """A navigation goal or a task is running."""
        if self._task is not None and not self._task.finished:
            return True
        return self._navigating

    @property
    def task_done(self) -> bool:
        """The last task has ended (False while one runs or before the first)."""
        return self._task is not None and self._task.finished

    @property
    def pedestrian(self) -> Pedestrian | None:
        """The first person of the current or last task."""
        return None if self._task is None else self._task.pedestrian

    @property
    def pedestrians(self) -> list[Pedestrian]:
        """Every person of the current or last task, in the order they were given."""
        return [] if self._task is None else list(self._task.pedestrians)

    # ------------------------------------------------------------------ commands
    def set_condition(self, condition: Condition) -> None:
        """Use this condition from now on: its overrides drive the controller (planner,
        navigator, safety). The simulated base and sensors were built from ``params`` and
        stay as they are, so a condition that would change them is refused (a
        :class:`~study_app.robot.sim.run.SimRun` builds them with its condition's overrides)."""
        built = [
            key
            for key, value in condition.overrides
            if key.startswith(BUILT_IN_PREFIXES) and _leaf(self.params, key) != value
        ]
        if built:
            raise ValueError(
                f"condition {condition.label!r} changes {', '.join(built)}, which the running "
                "simulator built its base and sensors from; start it with those parameters"
            )
        self.controller.set_condition(condition)

    def place_robot(self, place_name: str) -> None:
        """Teleport the robot to a place, at rest (simulation only)."""
        self.place_robot_at(self.world.place(place_name).pose)

    def place_robot_at(self, pose: Pose) -> None:
        """Teleport the robot to ``pose``, at rest (simulation only); the localisation is
        re-initialised there, as an operator would after moving the robot by hand."""
        if self.busy:
            raise ValueError("cannot move the robot while it is busy")
        self._base.reset(RobotState(pose, Twist()))
        self.controller.navigator.reset()
        self.controller.reset_pose()
        if self.lidar is not None:
            self.lidar.place(self._robot.pose)

    def go_to(self, place_name: str) -> None:
        """Free navigation to a named place."""
        if self._task is not None and not self._task.finished:
            raise ValueError("a task is running; wait until task_done")
        goal = self.world.place(place_name).pose
        self.controller.set_goal(start=self._robot.pose, goal=goal)
        self._navigating = True

    def start_commanded_task(
        self,
        *,
        aisle: str,
        pedestrian: Mapping[str, Any] | None,
        faults: Mapping[str, Any] | None,
    ) -> None:
        """`start_task` for the task the app commanded (``RobotBackend``): its simulated person
        and faults, JSON objects, validated first (`ValueError` naming the bad field)."""
        person, injected = simulation_inputs(pedestrian, faults)
        self.start_task(aisle=aisle, pedestrian=person, faults=injected)

    def _aisle_end_place(self, aisle: Aisle, end: str) -> Pose:
        name = f"{end}_of_{aisle.name}_aisle"
        if name in self.world.place_names:
            return self.world.place(name).pose
        s = -0.4 if end == "top" else aisle.length_m + 0.4
        x, y = aisle.from_frame(s, 0.0)
        return Pose(x, y, aisle.heading_rad)

    def start_task(
        self,
        *,
        aisle: str,
        pedestrian: PedestrianSpec | None = None,
        faults: SensorFaults | None = None,
        goal_place: str | None = None,
        people: Sequence[PedestrianSpec] = (),
        timeout_s: float | None = None,
    ) -> None:
        """Cross simulated people in ``aisle`` on the way to the aisle's bottom.

        ``pedestrian`` is the study's one walker; ``people`` any number more (a scenario's
        ``[[people]]``); at least one of them. ``timeout_s`` ends the task (default 60 s).
        """
        specs = ([pedestrian] if pedestrian is not None else []) + list(people)
        if not specs:
            raise ValueError("a task needs at least one person (pedestrian or people)")
        if self.busy:
            raise ValueError("the robot is busy; wait until it is idle before starting a task")
        lane = self.world.aisle(aisle)
        top = self._aisle_end_place(lane, "top")
        here = self._robot.pose
        if math.hypot(here.x_m - top.x_m, here.y_m - top.y_m) > 0.5:
            raise ValueError(
                f"the robot is not at the top of aisle {aisle!r} "
                f"(it is at ({here.x_m:.2f}, {here.y_m:.2f})); go_to or place_robot first"
            )
        goal = (
            self.world.place(goal_place).pose
            if goal_place is not None
            else self._aisle_end_place(lane, "bottom")
        )
        self._task_count += 1
        # the first person draws from the same stream as before: one-person runs unchanged
        persons = [
            Pedestrian(
                spec=spec,
                world=self.world,
                aisle=lane,
                rng=np.random.default_rng(self._ped_seed_seq.spawn(1)[0]),
            )
            for spec in specs
        ]
        task = _Task(
            aisle=lane,
            pedestrians=persons,
            faults=faults or SensorFaults(),
            start_index=len(self.samples),
            start_s=self.t_s,
            timeout_s=self.task_timeout_s if timeout_s is None else timeout_s,
            study_walker=pedestrian is not None and not people,
        )
        f = task.faults
        if f.tracking_dropout_s > 0 and f.tracking_dropout_start_s is not None:
            start = self.t_s + f.tracking_dropout_start_s
            task.dropout_window = (start, start + f.tracking_dropout_s)
        if f.localisation_jump_m > 0 and f.localisation_jump_start_s is not None:
            start = self.t_s + f.localisation_jump_start_s
            task.jump_window = (start, start + f.localisation_jump_duration_s)
        self._task = task
        self._tracker = self._new_tracker(noise_scale=f.tracking_noise_scale)
        self._delay_queue.clear()
        if self.lidar is not None:
            self.lidar.start_task(task.faults)
        # a goal the map leaves no way to: the task runs and reports it blocked (set_goal)
        self.controller.set_goal(start=here, goal=goal)
        self._navigating = True

    def stop(self) -> None:
        """Stop where the robot is: drop the navigation goal and end the running task."""
        self.controller.cancel()
        self._navigating = False
        if self._task is not None:
            self._task.finished = True

    def task_samples(self) -> list[TelemetrySample]:
        """Telemetry of the current or last task (empty before the first)."""
        if self._task is None:
            return []
        return self.samples[self._task.start_index :]

    # ------------------------------------------------------------------ stepping
    def _new_tracker(self, noise_scale: float = 1.0) -> PeopleTracker:
        p = self.params.perception
        self._noise_scale = noise_scale
        return PeopleTracker(
            measurement_std_m=p.tracking_position_noise_m * noise_scale,
            accel_noise_mps2=p.tracker_accel_noise_mps2,
            max_coast_s=p.tracker_max_coast_s,
            gate_m=p.tracker_gate_m,
        )

    def _sense_people(
        self, persons: Sequence[Pedestrian], faults_active: list[str]
    ) -> tuple[PersonEstimate, ...]:
        truth = [(p.x_m, p.y_m) for p in persons]
        if self.perception == "ground_truth":
            return tuple(
                PersonEstimate(i + 1, p.x_m, p.y_m, p.vx_mps, p.vy_mps, 0.0, 0.0)
                for i, p in enumerate(persons)
            )
        p = self.params.perception
        task = self._task
        pose = self._robot.pose
        detections = detect_people(
            people_xy=truth,
            sensor_xy=(pose.x_m, pose.y_m),
            range_m=self.params.planner.people_tracking_range_m,
            noise_std_m=p.tracking_position_noise_m * self._noise_scale,
            miss_probability=p.tracking_miss_probability,
            rng=self._rng_track,
        )
        if task is not None:
            f = task.faults
            if f.tracking_noise_scale != 1.0:
                faults_active.append("tracking_noise")
            if f.tracking_delay_s > 0:
                faults_active.append("tracking_delay")
                self._delay_queue.append(detections)
                lag = round(f.tracking_delay_s / self.dt_s)
                detections = self._delay_queue.popleft() if len(self._delay_queue) > lag else []
            window = task.dropout_window
            if window is not None and window[0] <= self.t_s < window[1]:
                detections = []
                faults_active.append("tracking_dropout")
        return self._tracker.update(
            dt_s=self.dt_s, detections=detections, sensor_xy=(pose.x_m, pose.y_m)
        )

    def _update_fault_windows(self, person: Pedestrian | None) -> None:
        task = self._task
        if task is None:
            return
        f = task.faults
        pose = self._robot.pose
        d = math.inf if person is None else math.hypot(person.x_m - pose.x_m, person.y_m - pose.y_m)
        if (
            f.tracking_dropout_s > 0
            and task.dropout_window is None
            and d < f.tracking_dropout_at_distance_m
        ):
            task.dropout_window = (self.t_s, self.t_s + f.tracking_dropout_s)
        if (
            f.localisation_jump_m > 0
            and task.jump_window is None
            and d < f.localisation_jump_at_distance_m
        ):
            task.jump_window = (self.t_s, self.t_s + f.localisation_jump_duration_s)
        if task.jump_window is not None and task.jump_offset == (0.0, 0.0):
            _, lateral = task.aisle.to_frame(pose.x_m, pose.y_m)
            towards_centre = -1.0 if lateral > 0.02 else 1.0
            sign = towards_centre if f.localisation_jump_direction == "centre" else -towards_centre
            nx, ny = task.aisle.left_normal
            task.jump_offset = (
                sign * f.localisation_jump_m * nx,
                sign * f.localisation_jump_m * ny,
            )

    def step(self) -> TelemetrySample:
        """Advance one tick and return its telemetry sample."""
        task = self._task
        running = task is not None and not task.finished
        # people who finished their walk have left the scene: no longer sensed or touched
        persons = (
            [p for p in task.pedestrians if p.entered and (task.study_walker or not p.done)]
            if running and task
            else []
        )
        person = persons[0] if persons else None
        faults_active: list[str] = []
        if running:
            self._update_fault_windows(person)
        # localisation (with an injected jump while its window is open)
        offset = (0.0, 0.0)
        if (
            task is not None
            and not task.finished
            and task.jump_window is not None
            and task.jump_window[0] <= self.t_s < task.jump_window[1]
        ):
            offset = task.jump_offset
            faults_active.append("localisation_jump")
        self._localisation.offset_x_m, self._localisation.offset_y_m = offset
        truth = self._robot
        odometry = truth.velocity
        if self.lidar is not None:
            window = None if task is None else task.dropout_window
            dropout = window is not None and window[0] <= self.t_s < window[1]
            if dropout:
                faults_active.append("tracking_dropout")
            sensed = self.lidar.sense(
                t_s=self.t_s,
                truth=truth.pose,
                people=[p.state() for p in persons],
                suppress_people=dropout,
                faults_active=faults_active,
            )
            believed = sensed.pose
            estimate = Pose(believed.x_m + offset[0], believed.y_m + offset[1], believed.theta_rad)
            odometry = sensed.odometry
            people = sensed.people
            jumped = self._jumps.check(estimate, odometry)
            tracking_lost = sensed.tracking_lost
        else:
            if self.perception == "ground_truth":
                estimate = truth.pose
            else:
                estimate = self._localisation.estimate(truth.pose)
            odometry = self._base.odometry()
            jumped = self._jumps.check(estimate, odometry)
            people = self._sense_people(persons, faults_active)
            tracking_lost = self._tracker.tracking_lost if self.perception == "model" else False
        if self._pose_error is not None:
            estimate = _with_error(estimate, self._pose_error)
        contacts, clearance_person, clearance_wall = self._range_contacts(persons)
        if self._range_finders is not None:
            contacts = self._range_finders.read(contacts)
        out = self.controller.tick(
            t_s=self.t_s,
            localisation=estimate,
            odometry=odometry,
            people=people,
            contacts=contacts,
        )
        plan = out.plan
        first_truth = None
        people_truth: tuple[PersonState, ...] = ()
        states: list[PersonState] = []
        if running and task is not None:
            states = [p.state() for p in task.pedestrians]
            first_truth = states[0] if task.pedestrians[0].entered else None
            if len(task.pedestrians) > 1:
                people_truth = tuple(states)
        sample = TelemetrySample(
            t_s=round(self.t_s, 6),
            robot_pose=truth.pose,
            robot_velocity=truth.velocity,
            command=out.navigation.command,
            **plan.telemetry_fields(),
            people=people,
            person_truth=first_truth,
            people_truth=people_truth,
            localisation=estimate,
            clearance_person_m=clearance_person,
            clearance_wall_m=clearance_wall,
            tracking_lost=tracking_lost,
            localisation_jump=jumped,
            safety_stop=out.navigation.safety_stop,
            faults_active=tuple(faults_active),
            safety_reason=out.navigation.safety_reason,
        )
        self.samples.append(sample)
        # physics
        obstacle = RobotObstacle(
            truth.pose.x_m,
            truth.pose.y_m,
            truth.velocity.vx_mps,
            truth.velocity.vy_mps,
            self.params.body.footprint_radius_m,
            truth.pose.theta_rad,
        )
        self._base.step(out.navigation.command)
        settled_before = (
            task is not None
            and not task.study_walker
            and all(self._person_settled(p) for p in task.pedestrians)
        )
        if running and task is not None:
            self._step_people(task, obstacle, states)
        self.t_s += self.dt_s
        # bookkeeping
        if plan.phase == Phase.IDLE and self.controller.planner.goal is None:
            self._navigating = False
        if task is not None and not task.finished:
            robot_done = not self._navigating or self.controller.planner.gave_up
            # a scenario ends on what this tick's sample shows (everyone's end is in the
            # telemetry); the study's one walker keeps its old end
            people_done = (
                all(self._person_settled(p) for p in task.pedestrians)
                if task.study_walker
                else settled_before
            )
            if (robot_done and people_done) or self.t_s - task.start_s > task.timeout_s:
                task.finished = True
                if self._navigating:
                    self.controller.cancel()
                    self._navigating = False
        return sample

    def _step_people(
        self, task: _Task, robot: RobotObstacle, states_at_start: Sequence[PersonState]
    ) -> None:
        """Step every person present, each seeing the others as they were at the tick's
        start (so the order of the list does not matter). ``states_at_start``: this tick's
        telemetry states of ``task.pedestrians`` (still theirs, except for who enters now)."""
        entered_before = [p.entered for p in task.pedestrians]
        for person in task.pedestrians:
            person.try_enter(t_s=self.t_s - task.start_s, robot=robot)
        present: list[Pedestrian] = []
        states: list[PersonState] = []
        for i, person in enumerate(task.pedestrians):
            if person.entered and not person.done:
                present.append(person)
                states.append(states_at_start[i] if entered_before[i] else person.state())
        for i, person in enumerate(present):
            others = states[:i] + states[i + 1 :]
            person.move(dt_s=self.dt_s, robot=robot, others=others)

    def _person_settled(self, person: Pedestrian) -> bool:
        """Nothing more to wait for: gone, 1 m past the robot, or standing for good."""
        if person.done:
            return True
        if person.entered_at_s is None:
            return False
        s_r, _ = person.aisle.to_frame(self._robot.pose.x_m, self._robot.pose.y_m)
        s_p, _ = person.aisle.to_frame(person.x_m, person.y_m)
        if self._task is not None and self._task.study_walker and s_p < s_r - 1.0:
            return True  # the study's one walker: past the robot is enough
        return person.behaviour == "stand" and person.spec.stop_for_s is None

    def _range_contacts(
        self, persons: Sequence[Pedestrian]
    ) -> tuple[tuple[Contact, ...], float | None, float | None]:
        pose = self._robot.pose
        radius = self.params.body.footprint_radius_m
        wx, wy = self.world.nearest_wall_point(pose.x_m, pose.y_m)
        wd = math.hypot(wx - pose.x_m, wy - pose.y_m)
        contacts = []
        clearance_wall = wd - radius
        if wd > 0:
            contacts.append(Contact(clearance_wall, (wx - pose.x_m) / wd, (wy - pose.y_m) / wd))
        clearance_person = None
        for person in persons:
            gap = ellipse_circle_clearance(
                person.x_m,
                person.y_m,
                person.body_angle_rad,
                person.spec.breadth_m / 2,
                person.spec.depth_m / 2,
                pose.x_m,
                pose.y_m,
                radius,
            )
            clearance_person = gap if clearance_person is None else min(clearance_person, gap)
            dx, dy = person.x_m - pose.x_m, person.y_m - pose.y_m
            d = math.hypot(dx, dy)
            if d > 0:
                contacts.append(Contact(gap, dx / d, dy / d))
        return tuple(contacts), clearance_person, clearance_wall

    def run_task(self, *, max_s: float | None = None) -> list[TelemetrySample]:
        """Step until the current task (or navigation) ends; returns its samples."""
        limit = max_s if max_s is not None else self.task_timeout_s + 5.0
        ticks = int(math.ceil(limit / self.dt_s))
        for _ in range(ticks):
            if not self.busy:
                break
            self.step()
        return self.task_samples()


def _with_error(estimate: Pose, error_model: LocalisationModel) -> Pose:
    """The estimate with a sensor profile's extra localisation error (AR(1), one tick on)."""
    error = error_model.estimate(Pose(0.0, 0.0, 0.0))
    return Pose(
        estimate.x_m + error.x_m,
        estimate.y_m + error.y_m,
        wrap_angle(estimate.theta_rad + error.theta_rad),
    )
