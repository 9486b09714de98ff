"""Perception of the ROS 2 node from ``/scan`` and ``/odom``: pose on the map, people, contacts.

The node's controller needs what the simulator hands its controller each tick: a pose
estimate on the protocol's map, tracked people and the nearest obstacles. On a robot these
come from the LiDAR and the wheel odometry:

- **Pose**: odometry composed with a ``map -> odom`` correction (what AMCL publishes as a
  transform), set from the initial pose and then nudged each scan by a point-to-line match of
  the scan's wall returns against the map's walls (damped least squares, a fraction of the
  correction per scan so a bad match cannot throw the pose).
- **People**: returns that the map does not explain (further than ``unexplained_m`` from any
  wall), clustered by beam order, human-sized clusters as detections, into the same
  constant-velocity Kalman tracker the simulator uses (``perception.tracking``).
- **Contacts**: the nearest map return and the nearest other return, as the navigator's
  range-finder contacts.

`ScanPerception` is the seam: the perception pipeline of ``study_app.robot.perception`` can
stand behind it instead of `MapScanPerception`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from study_app.robot.geometry import wrap_angle
from study_app.robot.navigator import Contact
from study_app.robot.params import RobotParams
from study_app.robot.perception import JumpDetector, PeopleTracker
from study_app.robot.perception.tracking import Detection
from study_app.robot.types import PersonEstimate, Pose, Twist
from study_app.robot.world import World


@dataclass(frozen=True)
class ScanData:
    """One planar scan in the sensor frame (a LaserScan without its header)."""

    ranges_m: np.ndarray
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float = 0.05
    range_max_m: float = 30.0
    t_s: float = 0.0

    def points_sensor(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the valid returns in the sensor frame, in beam order."""
        r = np.asarray(self.ranges_m, dtype=float)
        angles = self.angle_min_rad + self.angle_increment_rad * np.arange(r.size)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r >= self.range_min_m) & (r <= self.range_max_m)
        return r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])


@dataclass(frozen=True, slots=True)
class PerceptionResult:
    """What one scan tells the controller."""

    pose: Pose
    velocity: Twist
    people: tuple[PersonEstimate, ...]
    contacts: tuple[Contact, ...]
    tracking_lost: bool
    localisation_jump: bool
    clearance_wall_m: float | None


class ScanPerception(Protocol):
    """Pose, people and contacts from odometry and scans."""

    def reset(self, *, map_pose: Pose, odom_pose: Pose) -> None:
        """The robot is at ``map_pose`` on the map while odometry reads ``odom_pose``."""
        ...

    def new_task(self) -> None:
        """A task starts: forget the people of the last one (tracks and the lost flag)."""
        ...

    def update(
        self, *, dt_s: float, odom_pose: Pose, odom_velocity_body: Twist, scan: ScanData | None
    ) -> PerceptionResult:
        """One tick: the latest odometry and the latest scan (None before the first)."""
        ...


def compose(a: Pose, b: Pose) -> Pose:
    """``a * b``: pose ``b`` given in frame ``a``, expressed in ``a``'s parent frame."""
    c, s = math.cos(a.theta_rad), math.sin(a.theta_rad)
    return Pose(
        a.x_m + c * b.x_m - s * b.y_m,
        a.y_m + s * b.x_m + c * b.y_m,
        wrap_angle(a.theta_rad + b.theta_rad),
    )


def inverse(a: Pose) -> Pose:
    c, s = math.cos(a.theta_rad), math.sin(a.theta_rad)
    return Pose(-c * a.x_m - s * a.y_m, s * a.x_m - c * a.y_m, wrap_angle(-a.theta_rad))


def nearest_on_segments(points: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (N, 2) points: the nearest point on any of the (M, 4) segments, and its distance."""
    px, py = points[:, 0:1], points[:, 1:2]
    x1, y1 = segments[None, :, 0], segments[None, :, 1]
    ex, ey = segments[None, :, 2] - x1, segments[None, :, 3] - y1
    length2 = np.maximum(ex * ex + ey * ey, 1e-12)
    t = np.clip(((px - x1) * ex + (py - y1) * ey) / length2, 0.0, 1.0)
    cx, cy = x1 + t * ex, y1 + t * ey
    d = np.hypot(px - cx, py - cy)
    best = np.argmin(d, axis=1)
    rows = np.arange(points.shape[0])
    nearest = np.column_stack((cx[rows, best], cy[rows, best]))
    return nearest, d[rows, best]


@dataclass(frozen=True, slots=True)
class ScanPerceptionConfig:
    """Thresholds of `MapScanPerception` (ours)."""

    # a return further than this from every wall is not explained by the map
    unexplained_m: float = 0.15
    # returns this close (in beam order) belong to one cluster
    cluster_gap_m: float = 0.2
    min_cluster_points: int = 3
    max_cluster_extent_m: float = 0.9
    # a detection is the cluster's centroid pushed this far away from the sensor (the scan
    # sees the near side of a body: about half a chest depth)
    body_offset_m: float = 0.1
    # a track updated this recently means the person is being followed
    fresh_track_s: float = 0.3
    # scan matching: wall returns within this of the map are used, this fraction of the
    # correction is applied per scan, and corrections above the limit are refused
    matching: bool = True
    match_inlier_m: float = 0.25
    match_gain: float = 0.3
    match_max_correction_m: float = 0.3
    match_every_n_points: int = 3


class MapScanPerception:
    """`ScanPerception` on the protocol's map (see the module docstring)."""

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        dt_s: float,
        laser_mount: Pose = Pose(0.0, 0.0, 0.0),  # noqa: B008 - frozen value type
        config: ScanPerceptionConfig | None = None,
    ) -> None:
        self.world = world
        self.params = params
        self.config = config or ScanPerceptionConfig()
        self.laser_mount = laser_mount
        self._segments = np.array(
            [(s.x1_m, s.y1_m, s.x2_m, s.y2_m) for s in world.segments], dtype=float
        )
        p = params.perception
        self._tracker = self._new_tracker()
        self._jumps = JumpDetector(threshold_m=p.localisation_jump_threshold_m, dt_s=dt_s)
        self.map_from_odom = Pose(0.0, 0.0, 0.0)
        self.last_detections: list[Detection] = []

    def _new_tracker(self) -> PeopleTracker:
        p = self.params.perception
        return PeopleTracker(
            measurement_std_m=p.tracking_position_noise_m,
            accel_noise_mps2=p.tracker_accel_noise_mps2,
            max_coast_s=p.tracker_max_coast_s,
            gate_m=p.tracker_gate_m,
        )

    def new_task(self) -> None:
        self._tracker = self._new_tracker()

    def reset(self, *, map_pose: Pose, odom_pose: Pose) -> None:
        self.map_from_odom = compose(map_pose, inverse(odom_pose))

    def update(
        self, *, dt_s: float, odom_pose: Pose, odom_velocity_body: Twist, scan: ScanData | None
    ) -> PerceptionResult:
        pose = compose(self.map_from_odom, odom_pose)
        people: tuple[PersonEstimate, ...] = ()
        contacts: tuple[Contact, ...] = ()
        clearance_wall: float | None = None
        points = None
        if scan is not None:
            sensor = compose(pose, self.laser_mount)
            xs, ys = scan.points_sensor()
            c, s = math.cos(sensor.theta_rad), math.sin(sensor.theta_rad)
            points = np.column_stack((sensor.x_m + c * xs - s * ys, sensor.y_m + s * xs + c * ys))
        if points is not None and len(points):
            nearest, wall_d = nearest_on_segments(points, self._segments)
            if self.config.matching:
                pose = self._match(pose, odom_pose, points, nearest, wall_d)
                sensor = compose(pose, self.laser_mount)
                xs, ys = scan.points_sensor() if scan is not None else (xs, ys)
                c, s = math.cos(sensor.theta_rad), math.sin(sensor.theta_rad)
                points = np.column_stack(
                    (sensor.x_m + c * xs - s * ys, sensor.y_m + s * xs + c * ys)
                )
                nearest, wall_d = nearest_on_segments(points, self._segments)
            unexplained = wall_d > self.config.unexplained_m
            detections = self._detect(points, unexplained, sensor)
            self.last_detections = detections
            people = self._tracker.update(dt_s=dt_s, detections=detections)
            contacts, clearance_wall = scan_contacts(
                pose,
                points,
                unexplained,
                radius_m=self.params.body.footprint_radius_m,
                people=people,
                world=self.world,
            )
        else:
            people = self._tracker.update(dt_s=dt_s, detections=[])
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        v = odom_velocity_body
        velocity = Twist(c * v.vx_mps - s * v.vy_mps, s * v.vx_mps + c * v.vy_mps, v.omega_radps)
        jumped = self._jumps.check(pose, velocity)
        # Real scans make short-lived second tracks on one body (a split cluster); dropping
        # such a track is not losing the person while a fresh track is being followed.
        fresh = any(p.time_since_detection_s <= self.config.fresh_track_s for p in people)
        return PerceptionResult(
            pose=pose,
            velocity=velocity,
            people=people,
            contacts=contacts,
            tracking_lost=self._tracker.tracking_lost and not fresh,
            localisation_jump=jumped,
            clearance_wall_m=clearance_wall,
        )

    # ------------------------------------------------------------------ localisation
    def _match(
        self,
        pose: Pose,
        odom_pose: Pose,
        points: np.ndarray,
        nearest: np.ndarray,
        wall_d: np.ndarray,
    ) -> Pose:
        """One damped Gauss-Newton step of point-to-line matching; returns the nudged pose."""
        cfg = self.config
        use = (wall_d < cfg.match_inlier_m) & (wall_d > 1e-9)
        idx = np.flatnonzero(use)[:: cfg.match_every_n_points]
        if idx.size < 10:
            return pose
        p = points[idx]
        q = nearest[idx]
        n = (p - q) / wall_d[idx, None]  # unit normals of the walls, towards the returns
        r = np.einsum("ij,ij->i", n, p - q)  # signed residuals
        # d residual / d (tx, ty, theta) for a rotation about the robot's position
        rx, ry = p[:, 0] - pose.x_m, p[:, 1] - pose.y_m
        jac = np.column_stack((n[:, 0], n[:, 1], n[:, 0] * -ry + n[:, 1] * rx))
        damping = np.diag([1.0, 1.0, 4.0])  # directions the walls do not see stay put
        try:
            delta = -np.linalg.solve(jac.T @ jac + damping, jac.T @ r)
        except np.linalg.LinAlgError:
            return pose
        if math.hypot(delta[0], delta[1]) > cfg.match_max_correction_m:
            return pose
        k = cfg.match_gain
        corrected = Pose(
            pose.x_m + k * float(delta[0]),
            pose.y_m + k * float(delta[1]),
            wrap_angle(pose.theta_rad + k * float(delta[2])),
        )
        self.map_from_odom = compose(corrected, inverse(odom_pose))
        return corrected

    # ------------------------------------------------------------------ people and contacts
    def _detect(self, points: np.ndarray, unexplained: np.ndarray, sensor: Pose) -> list[Detection]:
        cfg = self.config
        range_m = self.params.planner.people_tracking_range_m
        detections: list[Detection] = []
        cluster: list[np.ndarray] = []

        def close() -> None:
            if len(cluster) >= cfg.min_cluster_points:
                pts = np.array(cluster)
                extent = float(np.hypot(*(pts.max(axis=0) - pts.min(axis=0))))
                if extent <= cfg.max_cluster_extent_m:
                    cx, cy = pts.mean(axis=0)
                    dx, dy = cx - sensor.x_m, cy - sensor.y_m
                    d = math.hypot(dx, dy)
                    if 0 < d <= range_m:
                        k = (d + cfg.body_offset_m) / d
                        detections.append(Detection(sensor.x_m + k * dx, sensor.y_m + k * dy))
            cluster.clear()

        last: np.ndarray | None = None
        for point, free in zip(points, unexplained, strict=True):
            if not free:
                close()
                last = None
                continue
            if last is not None and math.hypot(*(point - last)) > cfg.cluster_gap_m:
                close()
            cluster.append(point)
            last = point
        close()
        return detections


def scan_contacts(
    pose: Pose,
    points: np.ndarray,
    unexplained: np.ndarray,
    *,
    radius_m: float,
    people: tuple[PersonEstimate, ...] = (),
    person_match_m: float = 0.5,
    world: World | None = None,
) -> tuple[tuple[Contact, ...], float | None]:
    """The navigator's contacts from a scan's world points: the nearest map return first,
    then the nearest other return; and the gap to the nearest map return (wall clearance).

    The gap is the scan's; a contact on a tracked person points at the person's centre, as
    the simulator's range contacts do (the nearest return of a body beside the robot can sit
    at its front edge, and a direction there would read as "ahead" and brake the slide). With
    ``world``, the wall contact points along the map's wall normal: the direction to the
    nearest of a few returns 0.5 degrees apart is off the normal by a few degrees, and sliding
    at 0.4 m/s 3.5 cm from a shelf that reads as moving into it."""
    d = np.hypot(points[:, 0] - pose.x_m, points[:, 1] - pose.y_m)
    contacts = []
    clearance_wall = None
    for is_wall, mask in ((True, ~unexplained), (False, unexplained)):
        if not mask.any():
            continue
        i = int(np.flatnonzero(mask)[np.argmin(d[mask])])
        if d[i] <= 0:
            continue
        gap = float(d[i]) - radius_m
        tx, ty = float(points[i, 0]), float(points[i, 1])
        if is_wall and world is not None:
            tx, ty = world.nearest_wall_point(pose.x_m, pose.y_m)
        if not is_wall and people:
            near = min(people, key=lambda p: math.hypot(p.x_m - tx, p.y_m - ty))
            if math.hypot(near.x_m - tx, near.y_m - ty) <= person_match_m:
                tx, ty = near.x_m, near.y_m
        dist = math.hypot(tx - pose.x_m, ty - pose.y_m)
        if dist <= 0:
            continue
        contacts.append(Contact(gap, (tx - pose.x_m) / dist, (ty - pose.y_m) / dist))
        if is_wall:
            clearance_wall = gap
    return tuple(contacts), clearance_wall
