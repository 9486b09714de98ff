"""An omni base the project did not write, built from docs/ros2.md ("Running the controller on
a lab's omni base") alone - it imports nothing of ``study_app``.

What a lab's robot provides: ``/cmd_vel`` (geometry_msgs/Twist, body frame) taken by a
holonomic base that stops when commands stop; ``/odom`` (nav_msgs/Odometry, pose in ``odom``,
twist in the body, ``child_frame_id`` base_link) and a 360-degree planar LiDAR on ``/scan``
(sensor_msgs/LaserScan, frame base_laser, mounted 0.10 m ahead of the base's centre) - both
published best effort, as many drivers do. The store comes from the map file (data, not code),
the base's own ray cast sees its walls and shelves, and one scripted person: they wait at the
far end of the left aisle, walk up it at 1.2 m/s once the robot has entered it, and leave the
store past its top. No ground truth is published: a real robot has none.

Run: ``python -m tests.ros2.outside_base`` (prints "outside base ready" when its topics are up).
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np

MAP_FILE = Path(__file__).parents[2] / "study_app" / "robot" / "maps" / "senft2020_store.toml"
LASER_X_M = 0.10  # the LiDAR's mount, ahead of base_link
BEAMS = 720  # 0.5 degrees: at 1 degree a slim person at 4 m is 4 returns and seen late
RANGE_MAX_M = 12.0
RANGE_NOISE_M = 0.01
PERSON_RADIUS_M = 0.14  # the torso at the LiDAR's height, shoulders turned to pass
PERSON_SPEED_MPS = 1.2
MAX_ACCEL_MPS2 = 0.8  # the base's own limits
MAX_ALPHA_RADPS2 = 2.0
COMMAND_TIMEOUT_S = 0.5
BASE_HZ = 50.0
SENSOR_HZ = 10.0


def _segments() -> np.ndarray:
    """Every wall and shelf edge of the map file: (n, 4) rows x0, y0, x1, y1."""
    data = tomllib.loads(MAP_FILE.read_text(encoding="utf-8"))
    polygons = [data["boundary"]["points"]] + [s["points"] for s in data.get("shelves", [])]
    rows = []
    for points in polygons:
        for a, b in zip(points, points[1:] + points[:1], strict=True):
            rows.append((a[0], a[1], b[0], b[1]))
    return np.array(rows, dtype=float)


def _place(name: str) -> tuple[float, float, float]:
    data = tomllib.loads(MAP_FILE.read_text(encoding="utf-8"))
    p = data["places"][name]
    return float(p["x_m"]), float(p["y_m"]), math.radians(float(p.get("heading_deg", 0.0)))


def ray_cast(
    origin: tuple[float, float],
    angles: np.ndarray,
    walls: np.ndarray,
    person: tuple[float, float] | None,
) -> np.ndarray:
    """Range along each world-frame angle from ``origin`` to the nearest wall or the person."""
    ox, oy = origin
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    x0, y0, x1, y1 = (walls[:, k][None, :] for k in range(4))
    ex, ey = x1 - x0, y1 - y0
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((x0 - ox) * ey - (y0 - oy) * ex) / denom  # along the ray
        u = ((x0 - ox) * dy - (y0 - oy) * dx) / denom  # along the wall
    hit = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    ranges = np.where(hit, t, np.inf).min(axis=1)
    if person is not None:
        px, py = person[0] - ox, person[1] - oy
        along = px * dx[:, 0] + py * dy[:, 0]
        miss2 = px * px + py * py - along * along
        inside = miss2 <= PERSON_RADIUS_M**2
        t_person = along - np.sqrt(np.maximum(0.0, PERSON_RADIUS_M**2 - miss2))
        ranges = np.where(inside & (t_person > 0), np.minimum(ranges, t_person), ranges)
    return ranges


class OutsideBase:
    """The base's state; the node callbacks and timers below drive it."""

    def __init__(self) -> None:
        self.walls = _segments()
        self.x, self.y, self.theta = _place("top_of_left_aisle")
        self.start = (self.x, self.y, self.theta)
        self.vx = self.vy = self.w = 0.0  # world frame
        self.command = (0.0, 0.0, 0.0)  # body frame
        self.command_at = -math.inf
        self.lock = threading.Lock()
        aisle_top = _place("top_of_left_aisle")
        aisle_bottom = _place("bottom_of_left_aisle")
        # the person walks close to the robot's left shelf (east, seen travelling south)
        self.person_x = aisle_top[0] + 0.31
        self.person_y = aisle_bottom[1] + 0.6
        self.walking = False
        self.person_gone = False
        self.rng = np.random.default_rng(7)

    def move(self, dt: float) -> None:
        with self.lock:
            bx, by, bw = self.command
            if time.monotonic() - self.command_at > COMMAND_TIMEOUT_S:
                bx = by = bw = 0.0  # no commands: stop, as base drivers do
            c, s = math.cos(self.theta), math.sin(self.theta)
            tx, ty = c * bx - s * by, s * bx + c * by
            dvx, dvy = tx - self.vx, ty - self.vy
            dv = math.hypot(dvx, dvy)
            if dv > MAX_ACCEL_MPS2 * dt:
                dvx, dvy = dvx * MAX_ACCEL_MPS2 * dt / dv, dvy * MAX_ACCEL_MPS2 * dt / dv
            self.vx += dvx
            self.vy += dvy
            self.w += max(-MAX_ALPHA_RADPS2 * dt, min(MAX_ALPHA_RADPS2 * dt, bw - self.w))
            self.x += self.vx * dt
            self.y += self.vy * dt
            self.theta = math.atan2(
                math.sin(self.theta + self.w * dt), math.cos(self.theta + self.w * dt)
            )
            # the person: starts once the robot is in the aisle, leaves past the top corridor
            if not self.walking and not self.person_gone and self.y < self.start[1] - 0.6:
                self.walking = True
            if self.walking:
                self.person_y += PERSON_SPEED_MPS * dt
                if self.person_y > 8.6:
                    self.walking, self.person_gone = False, True

    def odometry(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Pose in odom (the start is its origin) and velocity in the body frame."""
        with self.lock:
            sx, sy, st = self.start
            c, s = math.cos(-st), math.sin(-st)
            ox = c * (self.x - sx) - s * (self.y - sy)
            oy = s * (self.x - sx) + c * (self.y - sy)
            otheta = math.atan2(math.sin(self.theta - st), math.cos(self.theta - st))
            cb, sb = math.cos(self.theta), math.sin(self.theta)
            body = (cb * self.vx + sb * self.vy, -sb * self.vx + cb * self.vy, self.w)
            return (ox, oy, otheta), body

    def scan(self) -> np.ndarray:
        with self.lock:
            lx = self.x + LASER_X_M * math.cos(self.theta)
            ly = self.y + LASER_X_M * math.sin(self.theta)
            angles = self.theta + np.linspace(-math.pi, math.pi, BEAMS, endpoint=False)
            person = None if self.person_gone else (self.person_x, self.person_y)
            ranges = ray_cast((lx, ly), angles, self.walls, person)
        ranges = ranges + self.rng.normal(0.0, RANGE_NOISE_M, BEAMS)
        return np.where(ranges > RANGE_MAX_M, np.inf, ranges)


def _quaternion(msg: object, yaw: float) -> None:
    msg.z = math.sin(yaw / 2)  # type: ignore[attr-defined]
    msg.w = math.cos(yaw / 2)  # type: ignore[attr-defined]


def main() -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan

    rclpy.init()
    node = rclpy.create_node("outside_omni_base")
    base = OutsideBase()

    def on_cmd(msg: Twist) -> None:
        with base.lock:
            base.command = (msg.linear.x, msg.linear.y, msg.angular.z)
            base.command_at = time.monotonic()

    node.create_subscription(Twist, "cmd_vel", on_cmd, 10)
    odom_pub = node.create_publisher(Odometry, "odom", qos_profile_sensor_data)
    scan_pub = node.create_publisher(LaserScan, "scan", qos_profile_sensor_data)

    def publish() -> None:
        stamp = node.get_clock().now().to_msg()
        (ox, oy, ot), (bvx, bvy, bw) = base.odometry()
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = "odom"
        odom.child_frame_id = "base_link"
        odom.pose.pose.position.x, odom.pose.pose.position.y = ox, oy
        _quaternion(odom.pose.pose.orientation, ot)
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = bvx, bvy
        odom.twist.twist.angular.z = bw
        odom_pub.publish(odom)
        scan = LaserScan()
        scan.header.stamp = stamp
        scan.header.frame_id = "base_laser"
        scan.angle_min = -math.pi
        scan.angle_increment = 2 * math.pi / BEAMS
        scan.angle_max = scan.angle_min + scan.angle_increment * (BEAMS - 1)
        scan.range_min, scan.range_max = 0.05, RANGE_MAX_M
        scan.ranges = [float(r) for r in base.scan()]
        scan_pub.publish(scan)

    node.create_timer(1.0 / BASE_HZ, lambda: base.move(1.0 / BASE_HZ))
    node.create_timer(1.0 / SENSOR_HZ, publish)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print("outside base ready", flush=True)
    while not stop.is_set():
        rclpy.spin_once(node, timeout_sec=0.02)
    node.destroy_node()
    rclpy.try_shutdown()
    sys.exit(0)


if __name__ == "__main__":
    main()
