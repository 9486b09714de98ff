"""What the node takes as a fresh reading (issue 20): a zero or non-advancing header stamp,
or a message in another frame than the parameters say, is not one; without fresh scans the
backend holds the robot still. ROS-free (the node's helpers and the backend in process)."""

from __future__ import annotations

import math
import time

import pytest

from study_app.robot.params import RobotParams
from study_app.robot.ros2.backend import Ros2Backend
from study_app.robot.ros2.node import SENSOR_TIMEOUT_S, _Freshness, _wrong_frame
from study_app.robot.ros2.sim_base import SimulatedBase
from study_app.robot.types import PersonState, Pose, VelocityCommand
from study_app.robot.world import load_world
from tests.ros2.test_core import InMemoryIO

STORE = load_world("senft2020_store")


def test_zero_and_frozen_stamps_are_not_fresh() -> None:
    scan = _Freshness("scan")
    assert not scan.saw(0.0) and scan.problem == "scan messages have a zero header stamp"
    assert scan.saw(12.3) and scan.fresh() and scan.problem is None
    assert not scan.saw(12.3)
    assert scan.problem == "scan stamps do not advance (12.300 s after 12.300 s)"
    time.sleep(SENSOR_TIMEOUT_S + 0.1)
    assert not scan.fresh()  # frozen for longer than the timeout: stale


def test_a_message_in_another_frame_is_refused_naming_the_parameter() -> None:
    assert _wrong_frame("scan", "", "base_laser", "laser_frame") is None
    assert _wrong_frame("scan", "/base_laser", "base_laser", "laser_frame") is None
    wrong = _wrong_frame("scan", "front_laser", "base_laser", "laser_frame")
    assert wrong is not None and "frame 'front_laser' but laser_frame is 'base_laser'" in wrong


class NoScanIO(InMemoryIO):
    """The base's driver stopped sending scans (or their stamps froze)."""

    def latest_scan(self) -> None:
        return None


def test_without_a_fresh_scan_the_robot_holds_still() -> None:
    start = STORE.place("top_of_left_aisle").pose
    base = SimulatedBase(world=STORE, params=RobotParams(), start_pose=start, people=False)
    io = InMemoryIO(base)
    backend = Ros2Backend(world=STORE, params=RobotParams(), io=io, start_pose=start)
    base.step()
    backend.idle_tick()
    backend.go_to("top_of_right_aisle")
    for _ in range(5):
        base.step()
        backend.step()
    assert any(c != VelocityCommand() for c in io.commands)  # it drove
    io.__class__ = NoScanIO  # the scans stop
    sample = backend.step()
    assert io.commands[-1] == VelocityCommand()
    assert sample.safety_stop and sample.safety_reason == "no fresh scan: holding still"
    assert sample.phase == "wait"  # not "idle": that would read as the goal reached


class AmclIO(InMemoryIO):
    """Nav2's AMCL beside the node says where the robot is (``external``)."""

    external: Pose | None = None

    def latest_external_pose(self) -> Pose | None:
        return self.external


def _localised(external_localisation: bool) -> tuple[Ros2Backend, Pose]:
    start = STORE.place("top_of_left_aisle").pose
    base = SimulatedBase(world=STORE, params=RobotParams(), start_pose=start, people=False)
    io = AmclIO(base)
    backend = Ros2Backend(
        world=STORE,
        params=RobotParams(),
        io=io,
        start_pose=start,
        external_localisation=external_localisation,
    )
    for _ in range(3):
        base.step()
        backend.idle_tick()
    # AMCL puts the robot 0.3 m east of where our filter has it
    io.external = Pose(start.x_m + 0.3, start.y_m, start.theta_rad)
    base.step()
    backend.idle_tick()
    return backend, io.external


def test_localisation_external_takes_the_pose_from_amcl() -> None:
    backend, amcl = _localised(external_localisation=True)
    assert backend.robot_pose.distance_to(amcl) < 0.05


def test_our_filter_keeps_its_own_pose_by_default() -> None:
    backend, amcl = _localised(external_localisation=False)
    assert backend.robot_pose.distance_to(amcl) > 0.25


def test_a_mocap_pose_is_the_participants_outside_truth() -> None:
    from study_app.robot.ros2.node import mocap_person

    first = mocap_person(Pose(0.7, 2.0, 1.0), 10.0, None)
    assert (first.vx_mps, first.vy_mps) == (0.0, 0.0) and first.heading_rad == 1.0
    walking = mocap_person(Pose(0.7, 2.12, 2.57), 10.1, (10.0, Pose(0.7, 2.0, 1.0)))
    assert walking.vy_mps == pytest.approx(1.2)
    assert walking.heading_rad == pytest.approx(math.pi / 2)
    assert walking.shoulder_turn_rad == pytest.approx(2.57 - math.pi / 2)


class MocapIO(InMemoryIO):
    def latest_mocap_person(self) -> PersonState | None:
        return PersonState(0.7, 3.0, math.pi / 2, 0.0, 1.2, behaviour="mocap")


def test_the_mocap_person_goes_into_the_telemetry_as_person_truth() -> None:
    start = STORE.place("top_of_left_aisle").pose
    base = SimulatedBase(world=STORE, params=RobotParams(), start_pose=start, people=False)
    io = MocapIO(base)
    io.latest_truth = lambda: None  # type: ignore[method-assign]  # a real robot: no sim truth
    backend = Ros2Backend(world=STORE, params=RobotParams(), io=io, start_pose=start)
    base.step()
    backend.idle_tick()
    backend.go_to("top_of_right_aisle")
    base.step()
    sample = backend.step()
    assert sample.person_truth is not None and sample.person_truth.behaviour == "mocap"
    assert sample.robot_pose == sample.localisation  # the robot's pose stays its estimate
