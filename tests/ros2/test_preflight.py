"""Before the first drive, the laser's scan is checked against the map at the start pose: a
laser mounted 0.2 m ahead but left at the default mount is refused, naming the mount that
fits; the right mount drives (issue 20). ROS-free: the node's backend and the simulated base
in one process, as tests/ros2/test_core.py."""

from __future__ import annotations

import pytest

from study_app.robot.params import RobotParams
from study_app.robot.ros2.backend import Ros2Backend
from study_app.robot.ros2.perception import ScanPerception
from study_app.robot.ros2.sim_base import SimulatedBase
from study_app.robot.types import Pose, VelocityCommand
from study_app.robot.world import load_world
from tests.ros2.test_core import InMemoryIO

STORE = load_world("senft2020_store")


def _robot(laser_ahead_m: float, told_m: float) -> tuple[Ros2Backend, SimulatedBase]:
    default = RobotParams()
    mounted = default.perception.model_copy(update={"lidar_mount_x_m": laser_ahead_m})
    base_params = default.model_copy(update={"perception": mounted})
    start = STORE.place("top_of_left_aisle").pose
    base = SimulatedBase(world=STORE, params=base_params, start_pose=start, people=False)
    params = RobotParams()
    backend = Ros2Backend(
        world=STORE,
        params=params,
        io=InMemoryIO(base),
        start_pose=start,
        perception=ScanPerception(world=STORE, params=params, laser_mount=Pose(told_m, 0.0, 0.0)),
    )
    for _ in range(3):
        base.step()
        backend.idle_tick()
    return backend, base


def test_a_laser_mount_left_unset_is_refused_before_driving() -> None:
    backend, _ = _robot(laser_ahead_m=0.2, told_m=0.0)
    with pytest.raises(ValueError, match=r"does not fit the map .* laser_x_m=0\.00") as refused:
        backend.start_task(aisle="left")
    assert "it fits with laser_x_m=0.20, laser_y_m=0.00, laser_yaw_rad=0.00" in str(refused.value)
    assert not backend.busy
    with pytest.raises(ValueError, match="does not fit the map"):
        backend.go_to("top_of_right_aisle")


def test_the_right_mount_drives() -> None:
    backend, base = _robot(laser_ahead_m=0.2, told_m=0.2)
    backend.start_task(aisle="left")
    assert backend.busy
    backend.step()
    base.step()


def test_a_drive_before_the_first_scan_waits_for_it_then_is_checked() -> None:
    """A command right after start-up (no scan yet) is taken; the robot holds still until the
    first scan, and the check on it ends the drive with the reason."""
    default = RobotParams()
    mounted = default.perception.model_copy(update={"lidar_mount_x_m": 0.2})
    start = STORE.place("top_of_left_aisle").pose
    base = SimulatedBase(
        world=STORE,
        params=default.model_copy(update={"perception": mounted}),
        start_pose=start,
        people=False,
    )
    io = InMemoryIO(base)
    backend = Ros2Backend(world=STORE, params=default, io=io, start_pose=start)
    backend.go_to("top_of_right_aisle")  # before any scan: taken
    assert backend.busy
    sample = backend.step()
    assert sample.safety_stop and io.commands[-1] == VelocityCommand()
    base.step()  # the first scan
    with pytest.raises(ValueError, match="it fits with laser_x_m=0.20"):
        backend.step()
    assert not backend.busy and io.commands[-1] == VelocityCommand()
