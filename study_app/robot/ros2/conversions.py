"""Between our types (``robot.types``) and ROS 2 messages, REP 103 conventions.

Angles: yaw about +z, as a unit quaternion (x, y, z, w) in messages. Velocities on
``/cmd_vel`` and in ``/odom``'s twist are in the body frame (x forward, y left); our
``VelocityCommand`` is already body frame. The pure functions need no ROS; the ``*_msg``
builders import the message packages when called.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from study_app.robot.perception.scan import LaserScan
from study_app.robot.ros2.backend import GroundTruth, Odometry
from study_app.robot.types import PersonState, Pose, Twist, VelocityCommand


def yaw_to_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw_rad`` about +z."""
    return (0.0, 0.0, math.sin(yaw_rad / 2), math.cos(yaw_rad / 2))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rad) of a quaternion, ignoring roll and pitch."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def stamp_to_s(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


# ------------------------------------------------------------------------- messages in
def pose_from_msg(pose: Any) -> Pose:
    """geometry_msgs/Pose -> Pose."""
    q = pose.orientation
    return Pose(
        float(pose.position.x), float(pose.position.y), quaternion_to_yaw(q.x, q.y, q.z, q.w)
    )


def odometry_from_msg(msg: Any) -> Odometry:
    """nav_msgs/Odometry -> Odometry (twist is in ``child_frame_id``, the body)."""
    t = msg.twist.twist
    return Odometry(
        pose=pose_from_msg(msg.pose.pose),
        velocity_body=Twist(float(t.linear.x), float(t.linear.y), float(t.angular.z)),
        # an unstamped message (zero) says nothing about when: the node's tick clock is used
        stamp_s=stamp_to_s(msg.header.stamp) or None,
    )


def scan_from_msg(msg: Any) -> LaserScan:
    """sensor_msgs/LaserScan -> the perception pipeline's LaserScan."""
    return LaserScan(
        ranges_m=np.asarray(msg.ranges, dtype=float),
        angle_min_rad=float(msg.angle_min),
        angle_increment_rad=float(msg.angle_increment),
        range_min_m=float(msg.range_min),
        range_max_m=float(msg.range_max),
        t_s=stamp_to_s(msg.header.stamp),
    )


def command_from_msg(msg: Any) -> VelocityCommand:
    """geometry_msgs/Twist -> VelocityCommand (body frame)."""
    return VelocityCommand(float(msg.linear.x), float(msg.linear.y), float(msg.angular.z))


def truth_from_json(text: str) -> GroundTruth:
    """The simulated base's ``/study_app/sim/people`` JSON -> GroundTruth."""
    data = json.loads(text)
    robot = data["robot"]
    return GroundTruth(
        robot_pose=Pose.from_dict(robot["pose"]),
        robot_velocity=Twist.from_dict(robot["velocity"]),
        people=tuple(PersonState.from_dict(p) for p in data["people"]),
    )


# ------------------------------------------------------------------------ messages out
def fill_pose(target: Any, pose: Pose, z_m: float = 0.0) -> None:
    """Write ``pose`` into a geometry_msgs/Pose."""
    target.position.x = float(pose.x_m)
    target.position.y = float(pose.y_m)
    target.position.z = float(z_m)
    qx, qy, qz, qw = yaw_to_quaternion(pose.theta_rad)
    target.orientation.x, target.orientation.y = qx, qy
    target.orientation.z, target.orientation.w = qz, qw


def twist_msg(command: VelocityCommand) -> Any:
    from geometry_msgs.msg import Twist as TwistMsg

    msg = TwistMsg()
    msg.linear.x = float(command.vx_mps)
    msg.linear.y = float(command.vy_mps)
    msg.angular.z = float(command.omega_radps)
    return msg
