"""A simulated planar LiDAR: ray casting against the map's walls and people's bodies.

What the simulated base publishes on ``/scan`` (sensor_msgs/LaserScan). Beams are in the
sensor frame, counter-clockwise from its forward axis (ROS REP 103); a beam that hits nothing
within ``range_max_m`` is ``inf``, as the LaserScan convention asks. People are ellipses of
their shoulder breadth and chest depth (``PersonState``), approximated by a 16-gon.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from study_app.robot.types import PersonState, Pose
from study_app.robot.world import World


@dataclass(frozen=True, slots=True)
class LidarSpec:
    """Geometry and noise of the simulated scanner (ours: a 360 degree, 0.5 degree LiDAR)."""

    angle_min_rad: float = -math.pi
    angle_increment_rad: float = math.radians(0.5)
    beams: int = 720
    range_min_m: float = 0.05
    range_max_m: float = 20.0
    range_noise_std_m: float = 0.01
    # where the scanner sits on the body (x forward of the centre), metres
    mount_x_m: float = 0.0

    def __post_init__(self) -> None:
        if self.beams < 1 or not self.angle_increment_rad > 0:
            raise ValueError("LidarSpec: need at least one beam and an increment > 0")
        if not 0 <= self.range_min_m < self.range_max_m:
            raise ValueError("LidarSpec: need 0 <= range_min_m < range_max_m")

    @property
    def angle_max_rad(self) -> float:
        return self.angle_min_rad + self.angle_increment_rad * (self.beams - 1)

    def angles_rad(self) -> np.ndarray:
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.beams)


def _world_segments(world: World) -> np.ndarray:
    return np.array([(s.x1_m, s.y1_m, s.x2_m, s.y2_m) for s in world.segments], dtype=float)


def _person_segments(people: Sequence[PersonState], sides: int = 16) -> np.ndarray:
    rows = []
    for p in people:
        body = p.heading_rad + p.shoulder_turn_rad
        # chest depth along the walking direction, shoulders across it
        a, b = p.depth_m / 2, p.breadth_m / 2
        c, s = math.cos(body), math.sin(body)
        pts = []
        for k in range(sides):
            u = 2 * math.pi * k / sides
            ex, ey = a * math.cos(u), b * math.sin(u)
            pts.append((p.x_m + c * ex - s * ey, p.y_m + s * ex + c * ey))
        for k in range(sides):
            (x1, y1), (x2, y2) = pts[k], pts[(k + 1) % sides]
            rows.append((x1, y1, x2, y2))
    return np.array(rows, dtype=float).reshape(-1, 4)


def cast_rays(
    origin_x_m: float,
    origin_y_m: float,
    angles_rad: np.ndarray,
    segments: np.ndarray,
    range_max_m: float,
) -> np.ndarray:
    """Distance along each world-frame ray to the nearest segment (``inf`` beyond range)."""
    dx = np.cos(angles_rad)[:, None]
    dy = np.sin(angles_rad)[:, None]
    x1, y1, x2, y2 = (segments[:, i][None, :] for i in range(4))
    ex, ey = x2 - x1, y2 - y1
    # origin + t d = p1 + u e  ->  solve for t (along the ray) and u (along the segment)
    denom = dx * ey - dy * ex
    qx, qy = x1 - origin_x_m, y1 - origin_y_m
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qx * ey - qy * ex) / denom
        u = (qx * dy - qy * dx) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    t = np.where(hit, t, np.inf)
    ranges = t.min(axis=1)
    ranges[ranges > range_max_m] = np.inf
    return ranges


class SimulatedLidar:
    """Scans of a world for a robot pose and the people around it."""

    def __init__(
        self, *, world: World, spec: LidarSpec | None = None, rng: np.random.Generator | None = None
    ) -> None:
        self.world = world
        self.spec = spec or LidarSpec()
        self.rng = rng or np.random.default_rng(0)
        self._walls = _world_segments(world)
        self._angles = self.spec.angles_rad()

    def scan(self, robot: Pose, people: Sequence[PersonState] = ()) -> np.ndarray:
        """Ranges (m) of one scan taken at ``robot``; ``inf`` where nothing is in range."""
        spec = self.spec
        c, s = math.cos(robot.theta_rad), math.sin(robot.theta_rad)
        ox, oy = robot.x_m + c * spec.mount_x_m, robot.y_m + s * spec.mount_x_m
        segments = self._walls
        if people:
            segments = np.vstack((segments, _person_segments(people)))
        ranges = cast_rays(ox, oy, self._angles + robot.theta_rad, segments, spec.range_max_m)
        if spec.range_noise_std_m > 0:
            finite = np.isfinite(ranges)
            ranges[finite] += self.rng.normal(0.0, spec.range_noise_std_m, int(finite.sum()))
        ranges[ranges < spec.range_min_m] = spec.range_min_m
        return ranges
