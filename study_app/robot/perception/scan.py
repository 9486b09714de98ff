"""What the LiDAR pipeline takes in: a planar scan, an odometry increment, the sensor's mount.

These are the types a ROS 2 node fills from ``sensor_msgs/LaserScan`` and two consecutive
``nav_msgs/Odometry`` poses, and what the simulator's sensors produce; nothing here knows the
simulator.

Frames and conventions (those of ROS REP 103/105)
-------------------------------------------------
- A scan's angles are in the *sensor* frame, counter-clockwise from the sensor's forward axis;
  beam ``i`` points at ``angle_min_rad + i * angle_increment_rad``. A beam without a return is
  ``inf`` or ``nan`` (or outside ``[range_min_m, range_max_m]``).
- :class:`OdometryDelta` is the motion between two odometry poses expressed in the robot's
  *body* frame at the first one (x forward, y left), i.e. ``inverse(previous) * current``.
- :class:`SensorMount` places the sensor in the body frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from study_app.robot.geometry import wrap_angle
from study_app.robot.types import Pose


@dataclass(frozen=True, slots=True)
class SensorMount:
    """Where the LiDAR sits on the robot, in the body frame (x forward, y left)."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0

    def sensor_pose(self, robot: Pose) -> Pose:
        """World pose of the sensor for a robot pose."""
        c, s = math.cos(robot.theta_rad), math.sin(robot.theta_rad)
        return Pose(
            robot.x_m + c * self.x_m - s * self.y_m,
            robot.y_m + s * self.x_m + c * self.y_m,
            wrap_angle(robot.theta_rad + self.yaw_rad),
        )


@dataclass(frozen=True)
class LaserScan:
    """One planar scan (a ``sensor_msgs/LaserScan`` without the header).

    Examples
    --------
    >>> scan = LaserScan(ranges_m=np.array([1.0, np.inf, 2.0]), angle_min_rad=0.0,
    ...                  angle_increment_rad=math.pi / 2, t_s=0.1)
    >>> scan.valid.tolist()
    [True, False, True]
    """

    ranges_m: np.ndarray
    angle_min_rad: float
    angle_increment_rad: float
    t_s: float = 0.0
    range_min_m: float = 0.05
    range_max_m: float = 30.0
    _angles: np.ndarray = field(init=False, repr=False, compare=False)
    _points: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(
        default=None, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        ranges = np.asarray(self.ranges_m, dtype=float)
        if ranges.ndim != 1 or ranges.size == 0:
            raise ValueError(
                f"LaserScan.ranges_m must be a non-empty 1-d array, got {ranges.shape}"
            )
        if not self.angle_increment_rad > 0:
            raise ValueError(
                f"LaserScan.angle_increment_rad must be > 0, got {self.angle_increment_rad}"
            )
        if not 0 <= self.range_min_m < self.range_max_m:
            raise ValueError("LaserScan: need 0 <= range_min_m < range_max_m")
        object.__setattr__(self, "ranges_m", ranges)
        angles = self.angle_min_rad + self.angle_increment_rad * np.arange(ranges.size)
        object.__setattr__(self, "_angles", angles)

    @property
    def angles_rad(self) -> np.ndarray:
        """Angle of every beam in the sensor frame."""
        return self._angles

    @property
    def valid(self) -> np.ndarray:
        """Mask of beams with a return inside the sensor's range."""
        r = self.ranges_m
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min_m) & (r <= self.range_max_m)

    def points_sensor(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, index) of the valid returns in the sensor frame, in beam order (cached)."""
        if self._points is None:
            idx = np.flatnonzero(self.valid)
            r = self.ranges_m[idx]
            a = self._angles[idx]
            object.__setattr__(self, "_points", (r * np.cos(a), r * np.sin(a), idx))
        assert self._points is not None
        return self._points

    def points_world(self, sensor: Pose) -> np.ndarray:
        """The valid returns as an (N, 2) array in the world frame, in beam order."""
        x, y, _ = self.points_sensor()
        c, s = math.cos(sensor.theta_rad), math.sin(sensor.theta_rad)
        return np.column_stack((sensor.x_m + c * x - s * y, sensor.y_m + s * x + c * y))


@dataclass(frozen=True, slots=True)
class OdometryDelta:
    """Motion since the last update, in the body frame at the previous pose."""

    dx_m: float = 0.0
    dy_m: float = 0.0
    dtheta_rad: float = 0.0

    @property
    def translation_m(self) -> float:
        return math.hypot(self.dx_m, self.dy_m)

    @classmethod
    def between(cls, previous: Pose, current: Pose) -> OdometryDelta:
        """The increment from two poses of the odometry frame (e.g. two ``/odom`` messages)."""
        dx = current.x_m - previous.x_m
        dy = current.y_m - previous.y_m
        c, s = math.cos(previous.theta_rad), math.sin(previous.theta_rad)
        return cls(
            c * dx + s * dy, -s * dx + c * dy, wrap_angle(current.theta_rad - previous.theta_rad)
        )

    def apply(self, pose: Pose) -> Pose:
        """``pose`` moved by this increment (composition in the body frame)."""
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        return Pose(
            pose.x_m + c * self.dx_m - s * self.dy_m,
            pose.y_m + s * self.dx_m + c * self.dy_m,
            wrap_angle(pose.theta_rad + self.dtheta_rad),
        )
