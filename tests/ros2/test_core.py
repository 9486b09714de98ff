"""The ROS-free core of the ROS 2 package: the base's sensors, scan perception, the
backend's loop against the simulated base (in one process, no DDS), conversions, and the
missing-extra message."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from study_app.robot.metrics import crossing_metrics
from study_app.robot.params import RobotParams
from study_app.robot.perception import LaserScan, LikelihoodField, OdometryDelta, SensorFaults
from study_app.robot.perception.lidar import mount_from_params
from study_app.robot.ros2 import conversions as conv
from study_app.robot.ros2.backend import GroundTruth, Odometry, Ros2Backend, TickReport
from study_app.robot.ros2.perception import ScanPerception
from study_app.robot.ros2.sim_base import SimulatedBase
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.sensors import SimulatedLidar
from study_app.robot.types import Condition, PersonState, Pose, Twist, VelocityCommand
from study_app.robot.world import load_world

STORE = load_world("senft2020_store")


def _lidar(seed: int, params: RobotParams | None = None) -> SimulatedLidar:
    """The simulated base's LiDAR (issue 12's, ``sim/sensors.py``) with the protocol's specs."""
    p = (params or RobotParams()).perception
    return SimulatedLidar(
        world=STORE,
        beams=p.lidar_beams,
        range_m=p.lidar_range_m,
        noise_m=p.lidar_range_noise_m,
        mount=mount_from_params(p),
        rng=np.random.default_rng(seed),
    )


def test_the_base_publishes_the_perception_issues_lidar_and_odometry() -> None:
    """/scan of the simulated base is sim/sensors' scan (walls where the map has them) and
    /odom its noisy wheel odometry, not the truth."""
    start = STORE.place("top_of_left_aisle").pose
    base = SimulatedBase(world=STORE, params=RobotParams(), start_pose=start, people=False)
    base.command(VelocityCommand(0.5, 0.0, 0.0))
    scans = []
    for _ in range(30):
        base.step()
        base.command(VelocityCommand(0.5, 0.0, 0.0))
        scan = base.take_scan()
        assert scan is not None and base.take_scan() is None  # each scan is handed out once
        scans.append(scan)
    assert isinstance(base.sensors.lidar, SimulatedLidar)
    truth = base.state.pose
    last = scans[-1]
    sensor = base.sensors.mount.sensor_pose(truth)
    points = last.points_world(sensor)
    field = LikelihoodField.for_world(STORE, resolution_m=0.02)
    # the returns lie on the map's walls (range noise and the field's cells apart)
    assert float(np.median(field.distance_at(points[:, 0], points[:, 1]))) < 0.03
    odom_in_map = OdometryDelta(base.odom_pose.x_m, base.odom_pose.y_m, base.odom_pose.theta_rad)
    believed = odom_in_map.apply(start)
    off_m = math.hypot(believed.x_m - truth.x_m, believed.y_m - truth.y_m)
    assert 0.0 < off_m < 0.1  # odometry errs, a little


def test_a_sensor_fault_reaches_the_published_scan() -> None:
    """--sensor-fault on the base: heavy beam dropout empties most of /scan."""
    start = STORE.place("top_of_left_aisle").pose
    faults = SensorFaults(beam_dropout_probability=0.8)
    base = SimulatedBase(
        world=STORE, params=RobotParams(), start_pose=start, people=False, faults=faults
    )
    base.step()
    scan = base.take_scan()
    assert scan is not None and "beam_dropout" in base.faults_active
    assert 0.1 < float(scan.valid.mean()) < 0.3


def test_quaternions_round_trip() -> None:
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        assert conv.quaternion_to_yaw(*conv.yaw_to_quaternion(yaw)) == pytest.approx(yaw)


def _scan(
    lidar: SimulatedLidar, pose: Pose, t_s: float, people: tuple[PersonState, ...] = ()
) -> LaserScan:
    return lidar.scan(robot=pose, people=people, t_s=t_s)


def test_localisation_pulls_a_wrong_pose_back_to_the_walls() -> None:
    perception = ScanPerception(world=STORE, params=RobotParams())
    lidar = _lidar(1)
    truth = Pose(0.475, 4.0, -math.pi / 2)
    # believed 12 cm off sideways and 3 degrees off: the walls of the aisle disagree
    perception.reset(
        map_pose=Pose(0.595, 4.0, -math.pi / 2 + math.radians(3)), odom_pose=Pose(0.0, 0.0, 0.0)
    )
    for k in range(40):
        result = perception.update(
            dt_s=0.1,
            odom_pose=Pose(0.0, 0.0, 0.0),
            odom_velocity_body=Twist(),
            scan=_scan(lidar, truth, 0.1 * (k + 1)),
        )
    assert abs(result.pose.x_m - truth.x_m) < 0.03
    assert abs(result.pose.theta_rad - truth.theta_rad) < math.radians(1.0)


def test_people_are_tracked_from_the_scan_and_walls_are_not_people() -> None:
    perception = ScanPerception(world=STORE, params=RobotParams())
    lidar = _lidar(2)
    robot = Pose(0.475, 7.0, -math.pi / 2)
    perception.reset(map_pose=robot, odom_pose=Pose(0.0, 0.0, 0.0))
    empty = perception.update(
        dt_s=0.1,
        odom_pose=Pose(0.0, 0.0, 0.0),
        odom_velocity_body=Twist(),
        scan=_scan(lidar, robot, 0.1),
    )
    assert empty.people == ()
    # the walls are contacts, nothing else is: no foreground return in an empty aisle
    assert len(empty.contacts) == 1 and empty.clearance_wall_m is not None
    y = 2.0
    for k in range(20):  # walking north at 1 m/s
        y += 0.1
        person = PersonState(0.6, y, math.pi / 2, 0.0, 1.0)
        result = perception.update(
            dt_s=0.1,
            odom_pose=Pose(0.0, 0.0, 0.0),
            odom_velocity_body=Twist(),
            scan=_scan(lidar, robot, 0.1 * (k + 2), (person,)),
        )
    assert len(result.people) == 1
    track = result.people[0]
    assert math.hypot(track.x_m - 0.6, track.y_m - y) < 0.15
    assert track.vy_mps == pytest.approx(1.0, abs=0.3)
    assert not result.tracking_lost
    assert len(result.contacts) == 2  # the wall and the person


@dataclass
class InMemoryIO:
    """`RobotIO` wired straight to a `SimulatedBase` (what DDS does between two processes)."""

    base: SimulatedBase
    commands: list[VelocityCommand] = field(default_factory=list)
    reports: list[TickReport] = field(default_factory=list)
    scan: LaserScan | None = None

    def latest_odometry(self) -> Odometry:
        return Odometry(self.base.odom_pose, self.base.odom_velocity_body)

    def latest_scan(self) -> LaserScan | None:
        # as the node: the newest scan received, until a newer one arrives
        scan = self.base.take_scan()
        if scan is not None:
            self.scan = scan
        return self.scan

    def latest_truth(self) -> GroundTruth:
        s = self.base.state
        return GroundTruth(s.pose, s.velocity, self.base.people_states())

    def latest_external_pose(self) -> Pose | None:
        return None  # no AMCL beside it

    def latest_mocap_person(self) -> PersonState | None:
        return None  # no motion capture

    def send_command(self, command: VelocityCommand) -> None:
        self.commands.append(command)
        self.base.command(command)

    def report(self, report: TickReport) -> None:
        self.reports.append(report)


GRID = [
    pytest.param(c, side, seed, id=f"rot{int(c.rotation)}-slide{int(c.slide)}-{side}-{seed}")
    for c in (
        Condition.from_switches(rotation=True, slide=True),
        Condition.from_switches(rotation=True, slide=False),
        Condition.from_switches(rotation=False, slide=True),
        Condition.from_switches(rotation=False, slide=False),
    )
    for side in ("left", "right", "same")
    for seed in (0, 3)
]


@pytest.mark.slow
@pytest.mark.parametrize(("condition", "side", "seed"), GRID)
def test_backend_and_base_cross_like_the_simulator(
    condition: Condition, side: str, seed: int
) -> None:
    """The node's loop (scan perception + control) against the simulated base, in one process
    (what DDS carries between them), passing the in-process grid's crossing properties."""
    from tests.ros2.test_crossing_over_dds import assert_crossing_properties

    params = RobotParams()
    base = SimulatedBase(
        world=STORE,
        params=params,
        start_pose=STORE.place("top_of_left_aisle").pose,
        pedestrians=(PedestrianSpec(speed_mps=1.2, side=side),),  # type: ignore[arg-type]
        seed=seed,
    )
    io = InMemoryIO(base)
    backend = Ros2Backend(world=STORE, params=params, io=io, start_pose=base.start_pose)
    backend.set_condition(condition)
    base.step()  # the base's first scan: the node checks the laser against the map with it
    backend.idle_tick()
    backend.start_task(aisle="left")
    assert base.spawned == 0  # the person comes when the robot sets off
    for _ in range(900):
        if not backend.busy:
            break
        backend.step()
        base.step()
    assert backend.task_done and base.spawned == 1
    m = crossing_metrics(backend.task_samples(), world=STORE, aisle="left", condition=condition)
    assert_crossing_properties(m, condition, side)
    assert m.tracking_lost_s <= 0.5
    body = params.body
    assert all(math.hypot(c.vx_mps, c.vy_mps) <= body.max_linear_speed_mps for c in io.commands)
    assert io.commands[-1] == VelocityCommand()  # the base is left standing still


def test_a_stale_command_stops_the_base() -> None:
    base = SimulatedBase(
        world=STORE,
        params=RobotParams(),
        start_pose=STORE.place("top_of_left_aisle").pose,
        people=False,
    )
    base.command(VelocityCommand(0.5, 0.0, 0.0))
    for _ in range(30):
        base.step()
    assert base.state.velocity.speed_mps < 1e-9  # nobody re-sent the command for 3 s
    assert base.spawned == 0


def test_the_command_line_names_the_extra_when_ros_is_missing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import builtins

    from study_app.robot.ros2 import Ros2UnavailableError, require_ros2

    real_import = builtins.__import__

    def no_rclpy(name: str, *args: object, **kwargs: object) -> object:
        if name.split(".")[0] == "rclpy":
            raise ImportError("No module named 'rclpy'")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", no_rclpy)
    with pytest.raises(Ros2UnavailableError, match=r"pip install -e '\.\[ros2\]'"):
        require_ros2()


def test_nothing_outside_the_ros2_nodes_imports_ros() -> None:
    """The app, the command line and the ROS-free core load without rclpy being imported."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import study_app.app, study_app.cli.main\n"
        "import study_app.robot.ros2.backend, study_app.robot.ros2.controller\n"
        "import study_app.robot.ros2.conversions, study_app.robot.ros2.sim_base\n"
        "import study_app.services.mcap_export, study_app.api.mcap\n"
        "loaded = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'geometry_msgs', 'sensor_msgs', 'nav_msgs', 'std_msgs', 'visualization_msgs'))\n"
        "print(loaded)\n"
        "sys.exit(1 if loaded else 0)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize("scan_late_s", [0.1, 0.3])
def test_a_late_scan_is_matched_where_the_robot_was_on_the_robots_clock(
    scan_late_s: float,
) -> None:
    """Turning at 1 rad/s with every scan arriving late (stamped when taken, as a driver or DDS
    delivers it): with the odometry's stamps the pose keeps its heading. Counting ticks from
    the first scan's stamp took that first delay for a clock offset, matched every later scan
    at the wrong instant and was 6 degrees off at 0.1 s, 17 at 0.3 s."""
    params = RobotParams()
    start = STORE.place("top_of_left_aisle").pose
    base = SimulatedBase(
        world=STORE,
        params=params,
        start_pose=start,
        people=False,
        faults=SensorFaults(scan_delay_s=scan_late_s),
    )
    perception = ScanPerception(world=STORE, params=params)
    perception.reset(map_pose=start, odom_pose=base.odom_pose)
    latest: LaserScan | None = None
    errors_deg = []
    for _ in range(80):
        base.command(VelocityCommand(0.0, 0.0, 1.0))
        base.step()
        latest = base.take_scan() or latest
        result = perception.update(
            dt_s=base.dt_s,
            odom_pose=base.odom_pose,
            odom_velocity_body=base.odom_velocity_body,
            scan=latest,
            odom_stamp_s=base.t_s,  # the /odom header stamp, on the scans' clock
        )
        error = math.remainder(result.pose.theta_rad - base.state.pose.theta_rad, math.tau)
        errors_deg.append(abs(math.degrees(error)))
    assert base.state.velocity.omega_radps > 0.9  # it was turning fast
    assert max(errors_deg[10:]) < 1.5


def test_the_backends_time_is_its_clocks_not_its_tick_count() -> None:
    """Ticks that come late (a loaded machine) keep their true spacing in the telemetry and in
    the controller's timers: the node gives the backend a steady clock."""
    params = RobotParams()
    base = SimulatedBase(
        world=STORE, params=params, start_pose=STORE.place("top_of_left_aisle").pose, people=False
    )
    now = [100.0]
    backend = Ros2Backend(
        world=STORE,
        params=params,
        io=InMemoryIO(base),
        start_pose=base.start_pose,
        clock=lambda: now[0],
    )
    backend.set_condition(Condition())
    base.step()  # the base's first scan, for the preflight
    backend.start_task(aisle="left")
    gaps_s = [0.1, 0.1, 0.35, 0.1, 0.6, 0.1]
    for gap in gaps_s:
        now[0] += gap
        backend.step()
        base.step()
    times = [s.t_s for s in backend.task_samples()]
    assert times == pytest.approx(list(np.cumsum(gaps_s)))


def test_a_task_with_no_route_ends_at_once_and_says_blocked_on_a_robot_too() -> None:
    """A real robot's backend in an aisle too narrow for its footprint (0.60 m): the task is
    taken, not refused with an exception, the robot does not move, and the task ends on its
    first tick reporting blocked with the reason - what the simulator's task reports
    (tests/robot/test_open_world.py), not a 60 s wait for the task timeout."""
    from study_app.robot.sim.scenario import store_with_aisle_width

    world = store_with_aisle_width(0.60)
    params = RobotParams()
    start = world.place("top_of_left_aisle").pose
    base = SimulatedBase(world=world, params=params, start_pose=start, people=False)
    io = InMemoryIO(base)
    backend = Ros2Backend(world=world, params=params, io=io, start_pose=start)
    base.step()
    backend.idle_tick()
    backend.start_task(aisle="left")
    for _ in range(20):
        if backend.task_done:
            break
        backend.step()
        base.step()
    assert backend.task_done and not backend.busy
    samples = backend.task_samples()
    assert len(samples) == 2
    m = crossing_metrics(samples, world=world, aisle="left", condition=Condition())
    assert m.blocked and m.blocked_reason is not None and "no route" in m.blocked_reason
    assert all(c == VelocityCommand() for c in io.commands)
    moved_m = math.hypot(base.state.pose.x_m - start.x_m, base.state.pose.y_m - start.y_m)
    assert moved_m < 0.01
