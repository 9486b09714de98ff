"""``study_app_sim_base``: the simulated store base on ROS 2 (``study-app sim-base --ros2``).

Subscribes ``cmd_vel`` (geometry_msgs/Twist, body frame); publishes ``odom``
(nav_msgs/Odometry, ``odom`` -> ``base_link``), ``scan`` (sensor_msgs/LaserScan in
``base_laser``) and the simulated truth on ``study_app/sim/people`` (std_msgs/String, JSON:
the robot's true pose and every person's ``PersonState``) at the control rate, in wall-clock
time. The simulation steps in the rclpy timer callback; commands are taken in the same
single-threaded executor, so nothing here needs a lock.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from study_app.robot.perception.scan import LaserScan
from study_app.robot.ros2 import conversions as conv
from study_app.robot.ros2.sim_base import SimulatedBase

NODE_NAME = "study_app_sim_base"


@dataclass(frozen=True, slots=True)
class BaseFrames:
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    laser_frame: str = "base_laser"


class SimBaseNode:
    """The rclpy wrapper of a `SimulatedBase`."""

    def __init__(self, *, base: SimulatedBase, frames: BaseFrames) -> None:
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import String

        self.base = base
        self.node = Node(NODE_NAME)
        node = self.node
        self.odom_frame = str(node.declare_parameter("odom_frame", frames.odom_frame).value)
        self.base_frame = str(node.declare_parameter("base_frame", frames.base_frame).value)
        self.laser_frame = str(node.declare_parameter("laser_frame", frames.laser_frame).value)
        self.odom_pub = node.create_publisher(Odometry, "odom", 10)
        self.scan_pub = node.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        self.truth_pub = node.create_publisher(String, "study_app/sim/people", 10)
        node.create_subscription(Twist, "cmd_vel", self._on_cmd_vel, 10)
        self.ticks = 0
        self.timer = node.create_timer(base.dt_s, self._tick)

    def _on_cmd_vel(self, msg: Any) -> None:
        self.base.command(conv.command_from_msg(msg))

    def _tick(self) -> None:
        self.base.step()
        self.ticks += 1
        stamp = self.node.get_clock().now().to_msg()
        self.odom_pub.publish(self._odometry(stamp))
        scan = self.base.take_scan()
        if scan is not None:
            self.scan_pub.publish(self._scan(scan))
        from std_msgs.msg import String

        truth = String()
        truth.data = json.dumps(self.base.truth())
        self.truth_pub.publish(truth)

    def _odometry(self, stamp: Any) -> Any:
        from nav_msgs.msg import Odometry

        msg = Odometry()
        msg.header.stamp = stamp
        msg.header.frame_id = self.odom_frame
        msg.child_frame_id = self.base_frame
        conv.fill_pose(msg.pose.pose, self.base.odom_pose)
        v = self.base.odom_velocity_body
        msg.twist.twist.linear.x = v.vx_mps
        msg.twist.twist.linear.y = v.vy_mps
        msg.twist.twist.angular.z = v.omega_radps
        return msg

    def _scan(self, scan: LaserScan) -> Any:
        from rclpy.duration import Duration
        from sensor_msgs.msg import LaserScan as LaserScanMsg

        # stamped when it was taken: a delayed scan arrives with its old stamp, as a driver's
        taken = self.node.get_clock().now() - Duration(seconds=self.base.scan_age_s(scan))
        msg = LaserScanMsg()
        msg.header.stamp = taken.to_msg()
        msg.header.frame_id = self.laser_frame
        msg.angle_min = scan.angle_min_rad
        msg.angle_max = scan.angle_min_rad + scan.angle_increment_rad * (scan.ranges_m.size - 1)
        msg.angle_increment = scan.angle_increment_rad
        msg.scan_time = self.base.sensors.scan_period_s
        msg.time_increment = 0.0
        msg.range_min = scan.range_min_m
        msg.range_max = scan.range_max_m
        msg.ranges = [float(r) if math.isfinite(r) else math.inf for r in scan.ranges_m]
        return msg
