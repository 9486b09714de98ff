"""The node's perception from ``/scan`` and ``/odom``: issue 12's LiDAR pipeline, plus contacts.

The controller needs what the simulator hands its controller each tick: a pose estimate on
the protocol's map, tracked people and the nearest obstacles. `ScanPerception` gets the first
two from :class:`~study_app.robot.perception.lidar.LidarPerception` - the same object the
in-process simulation runs (Monte Carlo localisation on the map's likelihood field, background
subtraction and the Kalman scan tracker) - fed with the odometry as increments
(``OdometryDelta.between`` of two ``/odom`` poses) and the scans. The navigator's range
contacts come from the same scan, split into background and foreground by the tracker's own
background rule (``scan_tracker.foreground_points``).

No ROS import here: the node converts messages (``conversions``) and calls `ScanPerception`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from study_app.robot.navigator import Contact
from study_app.robot.params import RobotParams
from study_app.robot.perception.lidar import LidarPerception
from study_app.robot.perception.likelihood_field import LikelihoodField
from study_app.robot.perception.mcl import LocalisationEstimate
from study_app.robot.perception.scan import LaserScan, OdometryDelta, SensorMount
from study_app.robot.perception.scan_tracker import foreground_points
from study_app.robot.types import PersonEstimate, Pose, Twist
from study_app.robot.world import World


@dataclass(frozen=True, slots=True)
class PerceptionResult:
    """What one tick of perception tells the controller."""

    pose: Pose
    velocity: Twist
    people: tuple[PersonEstimate, ...]
    contacts: tuple[Contact, ...]
    tracking_lost: bool
    localisation_jump: bool
    clearance_wall_m: float | None
    # the particle filter's belief (spread, fit): the pose's real covariance and its quality
    localisation: LocalisationEstimate | None = None


class ScanPerception:
    """Pose, people and contacts from odometry and scans (see the module docstring)."""

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        laser_mount: Pose = Pose(0.0, 0.0, 0.0),  # noqa: B008 - frozen value type
        seed: int = 0,
        field: LikelihoodField | None = None,
    ) -> None:
        self.world = world
        self.params = params
        p = params.perception
        self.field = field or LikelihoodField.for_world(
            world, resolution_m=p.mcl_field_resolution_m
        )
        self.mount = SensorMount(laser_mount.x_m, laser_mount.y_m, laser_mount.theta_rad)
        self.pipeline = LidarPerception(
            field=self.field,
            params=p,
            mount=self.mount,
            seed=seed,
            tracking_range_m=params.planner.people_tracking_range_m,
            robot_radius_m=params.body.footprint_radius_m,
        )
        self._last_odom: Pose | None = None
        self._t_s = 0.0
        # the pipeline predicts people to "now" on the scans' clock; ticks count control time
        self._clock_offset_s: float | None = None
        self._now_s = -math.inf

    def reset(self, *, map_pose: Pose, odom_pose: Pose) -> None:
        """The robot is at ``map_pose`` on the map while odometry reads ``odom_pose``."""
        self.pipeline.set_pose(map_pose)
        self._last_odom = odom_pose

    def set_unknown(self) -> None:
        """Nobody says where the robot is: localise globally from the scans."""
        self.pipeline.set_unknown()

    def new_task(self) -> None:
        """A task starts: forget the people of the last one (tracks and the lost flag)."""
        self.pipeline.reset_tracks()

    def update(
        self,
        *,
        dt_s: float,
        odom_pose: Pose,
        odom_velocity_body: Twist,
        scan: LaserScan | None,
        odom_stamp_s: float | None = None,
    ) -> PerceptionResult:
        """One tick: the latest odometry and the latest scan (None before the first).

        ``odom_stamp_s``: when the odometry was measured, on the scans' clock (the ``/odom``
        header stamp). The pipeline matches a scan where the robot was when it was taken, from
        the odometry history, so both must be on one clock: with the stamp they are, whatever
        the node's ticks do. Without it the ticks count the time (``dt_s`` each, anchored on
        the first scan's stamp) - exact in a simulation that steps with the ticks, but a node
        whose ticks run late drifts from the base's clock (a tenth of a second is 6 degrees
        of a 1 rad/s turn: scans matched at the wrong heading, walls seen as people)."""
        last = self._last_odom or odom_pose
        delta = OdometryDelta.between(last, odom_pose)
        self._last_odom = odom_pose
        self._t_s += dt_s
        if odom_stamp_s is not None:
            # never backwards (a reordered message): the pipeline's clock only advances
            now_s = max(odom_stamp_s, self._now_s)
        else:
            if scan is not None and self._clock_offset_s is None:
                self._clock_offset_s = scan.t_s - self._t_s
            now_s = self._t_s + (self._clock_offset_s or 0.0)
        self._now_s = now_s
        out = self.pipeline.update(scan, delta, now_s)
        pose = out.pose
        contacts: tuple[Contact, ...] = ()
        clearance_wall = None
        if scan is not None:
            sensor = self.mount.sensor_pose(pose)
            points = scan.points_world(sensor)
            if len(points):
                _, _, beams = scan.points_sensor()
                _, foreground_beams = foreground_points(
                    scan, sensor, self.field, self.params.perception
                )
                contacts, clearance_wall = scan_contacts(
                    pose,
                    points,
                    np.isin(beams, foreground_beams),
                    radius_m=self.params.body.footprint_radius_m,
                    people=out.people,
                    world=self.world,
                )
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        v = odom_velocity_body
        velocity = Twist(c * v.vx_mps - s * v.vy_mps, s * v.vx_mps + c * v.vy_mps, v.omega_radps)
        return PerceptionResult(
            pose=pose,
            velocity=velocity,
            people=out.people,
            contacts=contacts,
            tracking_lost=out.tracking_lost,
            localisation_jump=out.localisation_jump,
            clearance_wall_m=clearance_wall,
            localisation=out.localisation,
        )


def scan_contacts(
    pose: Pose,
    points: np.ndarray,
    foreground: np.ndarray,
    *,
    radius_m: float,
    people: tuple[PersonEstimate, ...] = (),
    person_match_m: float = 0.5,
    world: World | None = None,
    wall_beams_each_side: int = 4,
) -> tuple[tuple[Contact, ...], float | None]:
    """The navigator's contacts from a scan's world points: the nearest map return first,
    then the nearest foreground return; and the gap to the nearest map return (wall clearance).

    The gap is the scan's; a contact on a tracked person points at the person's centre, as
    the simulator's range contacts do (the nearest return of a body beside the robot can sit
    at its front edge, and a direction there would read as "ahead" and brake the slide). With
    ``world``, the wall contact points along the map's wall normal: the direction to the
    nearest of a few returns 0.5 degrees apart is off the normal by a few degrees, and sliding
    at 0.4 m/s 3.5 cm from a shelf that reads as moving into it.

    The wall gap is the mean over the nearest return and its ``wall_beams_each_side``
    neighbours in beam order, not the single nearest return: the minimum of the hundred
    noisy returns of a shelf beside the robot reads about 2.5 range-noise sigmas (4 cm at
    1.5 cm noise) short, which is the whole 3.5 cm gap of a slide, and the navigator would
    brake for a shelf it is not approaching. The neighbours are picked by beam, not by range,
    so their noise averages out; a few degrees off the wall normal they are longer by well
    under a millimetre at these distances."""
    d = np.hypot(points[:, 0] - pose.x_m, points[:, 1] - pose.y_m)
    contacts = []
    clearance_wall = None
    for is_wall, mask in ((True, ~foreground), (False, foreground)):
        if not mask.any():
            continue
        i = int(np.flatnonzero(mask)[np.argmin(d[mask])])
        if d[i] <= 0:
            continue
        if is_wall:
            k = wall_beams_each_side
            beside = np.arange(max(0, i - k), min(len(d), i + k + 1))
            beside = beside[mask[beside]]
            gap = float(d[beside].mean()) - radius_m
        else:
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
