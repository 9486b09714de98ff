"""The laser's mount from a TF transform (``study_app/robot/ros2/tf_mount.py``): quaternions
written here from their definition, not by the code under test."""

from __future__ import annotations

import importlib.util
import math

import pytest

from study_app.robot.ros2.tf_mount import mount_from_transform, read_mount_from_tf


def quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation yaw about z, then pitch about y, then roll about x (ROS's
    fixed-axis RPY), from the half-angle formulas."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0, 180.0])
def test_a_level_laser_gives_its_planar_mount(yaw_deg: float) -> None:
    mount = mount_from_transform(0.18, -0.05, *quaternion(0.0, 0.0, math.radians(yaw_deg)))
    assert (mount.x_m, mount.y_m) == (0.18, -0.05)
    assert math.remainder(mount.theta_rad - math.radians(yaw_deg), 2 * math.pi) == pytest.approx(
        0.0, abs=1e-9
    )


def test_a_slightly_tilted_laser_is_accepted_and_an_unnormalised_quaternion_too() -> None:
    x, y, z, w = quaternion(math.radians(2.0), math.radians(-2.0), math.radians(30.0))
    mount = mount_from_transform(0.1, 0.0, 3 * x, 3 * y, 3 * z, 3 * w)
    assert math.degrees(mount.theta_rad) == pytest.approx(30.0, abs=0.2)


@pytest.mark.parametrize(
    ("rpy_deg", "message"),
    [
        ((180.0, 0.0, 0.0), "upside down"),
        ((0.0, 180.0, 45.0), "upside down"),
        ((10.0, 0.0, 0.0), "tilted 10.0 degrees"),
        ((0.0, -20.0, 0.0), "tilted 20.0 degrees"),
    ],
)
def test_a_laser_not_scanning_the_floor_plane_is_refused(
    rpy_deg: tuple[float, float, float], message: str
) -> None:
    q = quaternion(*(math.radians(a) for a in rpy_deg))
    with pytest.raises(ValueError, match=message):
        mount_from_transform(0.0, 0.0, *q)
    with pytest.raises(ValueError, match="zero quaternion"):
        mount_from_transform(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.skipif(
    importlib.util.find_spec("tf2_ros") is not None, reason="tf2_ros is importable here"
)
def test_without_tf2_ros_the_parameters_are_used_and_the_log_says_so() -> None:
    said: list[str] = []
    mount = read_mount_from_tf(
        object(), base_frame="base_link", laser_frame="base_laser", timeout_s=0.1, log=said.append
    )
    assert mount is None
    assert said == ["tf2_ros is not importable: the laser mount comes from the laser_* parameters"]
