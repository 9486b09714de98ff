"""The store simulator as a robot base: velocity commands in, odometry, scans and truth out.

`SimulatedBase` is what ``study-app sim-base --ros2`` puts on ROS 2 topics (``sim_base_node``):
the omni base of ``robot_model`` (hardware limits included), the store's walls, the
perception issue's simulated LiDAR and wheel odometry (``sim.sensors.SimulatedSensors``:
``params.perception``'s beams, range noise, odometry error and the ``--sensor-fault`` faults)
and the social-force pedestrian of ``sim.pedestrian``. No ROS import here.

People come as in the in-process simulator's tasks: when the robot sets off from the top of
an aisle (it stood within ``trigger_radius_m`` of ``top_of_<aisle>_aisle`` and now moves down
the aisle), a person starts walking that aisle towards it from beyond its far end (or a
scenario's people, ``sim.scenario``, each entering ``enter_s`` after the departure). Each
departure brings a new person (seeded); one who finished their walk stands where they stopped
until the robot has come to rest (its task is over). ``people=False`` keeps the store empty.

Odometry is the wheel odometry's increments (with their noise, scale error and drift)
integrated since start-up in the ``odom`` frame that coincides with the robot's start pose
(REP 105); it drifts from the truth as a real base's does, and the controller's localisation
on the scan corrects it. Scans come at ``lidar_rate_hz``; a delayed scan keeps the time it was
taken (``scan_age_s``), which the node stamps so that the controller matches it where the
robot was then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from study_app.robot.params import RobotParams
from study_app.robot.perception.faults import SensorFaults
from study_app.robot.perception.scan import LaserScan
from study_app.robot.robot_model import RobotState, world_to_body
from study_app.robot.sim.base import BaseParams
from study_app.robot.sim.base import SimulatedBase as BaseMotion
from study_app.robot.sim.pedestrian import Pedestrian, PedestrianSpec, RobotObstacle
from study_app.robot.sim.sensors import SimulatedSensors
from study_app.robot.types import PersonState, Pose, Twist, VelocityCommand
from study_app.robot.world import World


@dataclass
class _Walker:
    aisle: str
    person: Pedestrian
    spawned_s: float


@dataclass
class SimulatedBase:
    """An omni base in the simulated store (see the module docstring)."""

    world: World
    params: RobotParams
    start_pose: Pose
    seed: int = 0
    people: bool = True
    # who walks towards the robot at each departure: the study's one walker by default, or a
    # scenario's [[people]] (each with its enter_s counted from the departure)
    pedestrians: tuple[PedestrianSpec, ...] = (PedestrianSpec(),)
    # the sensor faults of every task (a task starts at each departure), as --sensor-fault
    faults: SensorFaults | None = None
    # a command older than this is dropped (the base stops), as real base drivers do
    command_timeout_s: float = 0.5
    trigger_radius_m: float = 0.5
    # a person who finished their walk leaves once the robot has stood still this long (its
    # task is over), as the in-process simulator's person goes with its task
    done_person_leaves_after_rest_s: float = 1.0

    def __post_init__(self) -> None:
        self.dt_s = 1.0 / self.params.planner.rate_hz
        root = np.random.SeedSequence(self.seed)
        sensor_seed, self._people_seeds = root.spawn(2)
        rng_lidar, rng_odometry, rng_fault = sensor_seed.spawn(3)
        self.sensors = SimulatedSensors(
            world=self.world,
            params=self.params,
            rng_lidar=np.random.default_rng(rng_lidar),
            rng_odometry=np.random.default_rng(rng_odometry),
            rng_fault=np.random.default_rng(rng_fault),
            start_pose=self.start_pose,
        )
        self.sensors.start_task(self.faults)
        self._scan: LaserScan | None = None
        self.faults_active: tuple[str, ...] = ()
        self.state = RobotState(self.start_pose, Twist())
        # The motion of a real base (command latency, acceleration and jerk limits), as in the
        # in-process simulator: the controller is tuned for it (NavigatorParams.base_lag_s).
        self._motion = BaseMotion(
            state=self.state,
            body=self.params.body,
            dt_s=self.dt_s,
            rng=np.random.default_rng(np.random.SeedSequence([self.seed, 1])),
            params=BaseParams(),
        )
        self.t_s = 0.0
        self._command = VelocityCommand()
        self._command_s = -math.inf
        self._walkers: list[_Walker] = []
        self._armed: str | None = None  # aisle whose top the robot stands at
        self._odom_pose = Pose(0.0, 0.0, 0.0)
        self._rest_s = 0.0
        self.spawned = 0
        self._maybe_spawn()  # standing at the top of an aisle at start-up arms it

    # ------------------------------------------------------------------ inputs
    def command(self, command: VelocityCommand) -> None:
        """A velocity command (body frame) arrived now."""
        self._command = command
        self._command_s = self.t_s

    # ------------------------------------------------------------------ outputs
    @property
    def odom_pose(self) -> Pose:
        """Pose in the ``odom`` frame (the start pose is its origin)."""
        return self._odom_pose

    @property
    def odom_velocity_body(self) -> Twist:
        v = self.state.velocity
        body = world_to_body(v.vx_mps, v.vy_mps, v.omega_radps, self.state.pose.theta_rad)
        return Twist(body.vx_mps, body.vy_mps, body.omega_radps)

    def take_scan(self) -> LaserScan | None:
        """The scan that reached the driver this tick (``None``: none did), once."""
        scan, self._scan = self._scan, None
        return scan

    def scan_age_s(self, scan: LaserScan) -> float:
        """How long ago (simulated seconds) ``scan`` was taken."""
        return max(0.0, self.t_s - scan.t_s)

    def people_states(self) -> tuple[PersonState, ...]:
        """Everyone in the scene (entered; finished ones until they leave)."""
        return tuple(w.person.state() for w in self._walkers if w.person.entered)

    def truth(self) -> dict[str, object]:
        """The ground truth published on ``/study_app/sim/people`` (JSON-able)."""
        return {
            "t_s": round(self.t_s, 6),
            "frame": "map",
            "robot": {
                "pose": self.state.pose.to_dict(),
                "velocity": self.state.velocity.to_dict(),
                "command": self._command.to_dict(),
            },
            "faults_active": list(self.faults_active),
            "people": [
                {**w.person.state().to_dict(), "aisle": w.aisle}
                for w in self._walkers
                if w.person.entered
            ],
        }

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """Advance one tick (``dt_s``)."""
        command = self._command
        if self.t_s - self._command_s > self.command_timeout_s:
            command = VelocityCommand()
        before = self.state
        obstacle = RobotObstacle(
            before.pose.x_m,
            before.pose.y_m,
            before.velocity.vx_mps,
            before.velocity.vy_mps,
            self.params.body.footprint_radius_m,
        )
        self.state = self._motion.step(command)
        for walker in self._walkers:
            walker.person.try_enter(t_s=self.t_s - walker.spawned_s, robot=obstacle)
        walking = [w.person for w in self._walkers if w.person.entered and not w.person.done]
        states = [p.state() for p in walking]
        for i, person in enumerate(walking):
            person.step(dt_s=self.dt_s, robot=obstacle, others=states[:i] + states[i + 1 :])
        self._rest_s = self._rest_s + self.dt_s if self.state.velocity.speed_mps < 0.05 else 0.0
        if self._rest_s >= self.done_person_leaves_after_rest_s:
            self._walkers = [w for w in self._walkers if not w.person.done]
        self.t_s += self.dt_s
        self._sense()
        self._maybe_spawn()

    def _sense(self) -> None:
        reading = self.sensors.measure(
            t_s=self.t_s, truth=self.state.pose, people=self.people_states()
        )
        self._odom_pose = reading.odometry.apply(self._odom_pose)
        if reading.scan is not None:
            self._scan = reading.scan
        self.faults_active = reading.faults_active

    def _maybe_spawn(self) -> None:
        pose, v = self.state.pose, self.state.velocity
        if self._armed is None:
            if v.speed_mps > 0.05:
                return
            for name in self.world.aisle_names:
                top_name = f"top_of_{name}_aisle"
                if top_name in self.world.place_names and (
                    self.world.place(top_name).pose.distance_to(pose) <= self.trigger_radius_m
                ):
                    self._armed = name
            return
        lane = self.world.aisle(self._armed)
        top = self.world.place(f"top_of_{lane.name}_aisle").pose
        along = v.vx_mps * math.cos(lane.heading_rad) + v.vy_mps * math.sin(lane.heading_rad)
        if top.distance_to(pose) > 2 * self.trigger_radius_m:
            self._armed = None  # left some other way
        elif along > 0.05:
            self._armed = None
            if self.people:
                self._spawn(lane.name)

    def _spawn(self, aisle: str) -> None:
        self.sensors.start_task(self.faults)  # a new task: its faults start afresh
        # whoever finished their walk and is still standing there goes now
        self._walkers = [w for w in self._walkers if not w.person.done]
        for spec in self.pedestrians:
            rng = np.random.default_rng(self._people_seeds.spawn(1)[0])
            person = Pedestrian(spec=spec, world=self.world, aisle=self.world.aisle(aisle), rng=rng)
            self._walkers.append(_Walker(aisle=aisle, person=person, spawned_s=self.t_s))
            self.spawned += 1
