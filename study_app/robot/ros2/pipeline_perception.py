"""`PipelinePerception`: the perception issue's LiDAR pipeline behind `ScanPerception`.

``study_app.robot.perception.lidar.LidarPerception`` (Monte Carlo localisation on a
likelihood field, background subtraction and a Kalman scan tracker) does what
`MapScanPerception` does, with global initialisation and recovery. This adapter feeds it
the node's odometry (as increments, ``OdometryDelta.between``) and scans, and adds the
navigator's contacts from the same scan. ``study-app robot --ros2 --perception pipeline``
uses it; the default stays ``map`` (`MapScanPerception`) until the pipeline is on main.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from study_app.robot.params import RobotParams
from study_app.robot.ros2.scan_perception import (
    PerceptionResult,
    ScanData,
    ScanPerceptionConfig,
    compose,
    nearest_on_segments,
    scan_contacts,
)
from study_app.robot.types import Pose, Twist
from study_app.robot.world import World


def pipeline_available() -> bool:
    """The perception pipeline (``perception/lidar.py``) is part of this build."""
    try:
        import study_app.robot.perception.lidar  # noqa: F401
    except ImportError:
        return False
    return True


class PipelinePerception:
    """`ScanPerception` over ``LidarPerception`` (see the module docstring)."""

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        dt_s: float,
        laser_mount: Pose = Pose(0.0, 0.0, 0.0),  # noqa: B008 - frozen value type
        seed: int = 0,
    ) -> None:
        from study_app.robot.perception.lidar import LidarPerception
        from study_app.robot.perception.likelihood_field import LikelihoodField
        from study_app.robot.perception.scan import SensorMount

        self.world = world
        self.params = params
        self.dt_s = dt_s
        self.laser_mount = laser_mount
        p: Any = params.perception
        field = LikelihoodField.for_world(world, resolution_m=p.mcl_field_resolution_m)
        self.pipeline = LidarPerception(
            field=field,
            params=p,
            mount=SensorMount(laser_mount.x_m, laser_mount.y_m, laser_mount.theta_rad),
            seed=seed,
            tracking_range_m=params.planner.people_tracking_range_m,
            robot_radius_m=params.body.footprint_radius_m,
        )
        self._segments = np.array(
            [(s.x1_m, s.y1_m, s.x2_m, s.y2_m) for s in world.segments], dtype=float
        )
        self._config = ScanPerceptionConfig()
        self._last_odom: Pose | None = None
        self._t_s = 0.0
        self._clock_offset_s: float | None = None

    def reset(self, *, map_pose: Pose, odom_pose: Pose) -> None:
        self.pipeline.set_pose(map_pose)
        self._last_odom = odom_pose

    def new_task(self) -> None:
        self.pipeline.reset_tracks()

    def update(
        self, *, dt_s: float, odom_pose: Pose, odom_velocity_body: Twist, scan: ScanData | None
    ) -> PerceptionResult:
        from study_app.robot.perception.scan import LaserScan, OdometryDelta

        last = self._last_odom or odom_pose
        delta = OdometryDelta.between(last, odom_pose)
        self._last_odom = odom_pose
        self._t_s += dt_s
        laser = None
        if scan is not None:
            # the pipeline predicts people to "now" on the scans' clock
            if self._clock_offset_s is None:
                self._clock_offset_s = scan.t_s - self._t_s
            laser = LaserScan(
                ranges_m=np.asarray(scan.ranges_m, dtype=float),
                angle_min_rad=scan.angle_min_rad,
                angle_increment_rad=scan.angle_increment_rad,
                t_s=scan.t_s,
                range_min_m=scan.range_min_m,
                range_max_m=scan.range_max_m,
            )
        now_s = self._t_s + (self._clock_offset_s or 0.0)
        out = self.pipeline.update(laser, delta, now_s)
        pose = out.pose
        contacts: tuple[Any, ...] = ()
        clearance_wall = None
        if scan is not None:
            sensor = compose(pose, self.laser_mount)
            xs, ys = scan.points_sensor()
            c, s = math.cos(sensor.theta_rad), math.sin(sensor.theta_rad)
            points = np.column_stack((sensor.x_m + c * xs - s * ys, sensor.y_m + s * xs + c * ys))
            if len(points):
                _, wall_d = nearest_on_segments(points, self._segments)
                contacts, clearance_wall = scan_contacts(
                    pose,
                    points,
                    wall_d > self._config.unexplained_m,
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
        )
