"""The LiDAR perception pipeline in one object: scan + odometry in, pose + people out.

This is the seam a robot uses, simulated or real. Per scan (10 Hz)::

    perception = LidarPerception.for_world(world, params=params.perception, seed=0)
    perception.set_pose(start_pose)          # or perception.set_unknown()
    out = perception.update(scan, odom_delta, t_s)
    out.pose, out.people                     # -> Controller.tick(localisation=..., people=...)

A ROS 2 node fills :class:`~.scan.LaserScan` from ``/scan`` and
:class:`~.scan.OdometryDelta` from two ``/odom`` poses (``OdometryDelta.between``), and builds
the field from the map server's grid with ``LikelihoodField.from_occupancy``. Nothing here
imports the simulator.

Visible symptoms (what the study app's condition check reads from telemetry):
``tracking_lost`` (a followed person unseen for > 0.3 s, or dropped) and
``localisation_jump`` (the estimate moved ``localisation_jump_threshold_m`` more than the
odometry explains in one update). A scan whose time stamp does not advance (a frozen driver)
is not matched again: the filter dead-reckons and the tracker coasts. A late scan (its stamp
older than ``t_s``) is matched where the robot was when it was taken, from the odometry of
the last seconds, as ROS does with the transform at the scan's stamp.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from study_app.robot.params import PerceptionParams
from study_app.robot.perception.likelihood_field import LikelihoodField
from study_app.robot.perception.mcl import LocalisationEstimate, MonteCarloLocalisation
from study_app.robot.perception.scan import LaserScan, OdometryDelta, SensorMount
from study_app.robot.perception.scan_tracker import ScanPeopleTracker
from study_app.robot.types import PersonEstimate, Pose
from study_app.robot.world import World

# odometry poses kept for late scans (10 Hz: 5 s)
_ODOM_HISTORY = 50


@dataclass(frozen=True, slots=True)
class PerceptionOutput:
    """What one update of the pipeline gives the controller.

    Unpacks as ``pose, people = output`` for the common case.
    """

    pose: Pose
    people: tuple[PersonEstimate, ...]
    localisation: LocalisationEstimate | None
    tracking_lost: bool
    localisation_jump: bool
    scan_stale: bool

    def __iter__(self) -> Iterator[Any]:
        yield self.pose
        yield self.people


def mount_from_params(params: PerceptionParams) -> SensorMount:
    """The LiDAR mount the parameters describe."""
    return SensorMount(
        params.lidar_mount_x_m, params.lidar_mount_y_m, math.radians(params.lidar_mount_yaw_deg)
    )


class LidarPerception:
    """Localisation (:class:`MonteCarloLocalisation`) and people tracking on one LiDAR.

    Parameters
    ----------
    field
        The map as a likelihood field.
    params
        Perception parameters (the ``mcl_*`` and ``scan_*`` keys).
    mount
        The sensor's place on the robot (default: from ``params``).
    seed
        Seed of the particle filter.
    tracking_range_m
        People further than this are not reported (paper: 20 m).
    robot_radius_m
        Keeps global initialisation's particles off the walls.
    """

    def __init__(
        self,
        *,
        field: LikelihoodField,
        params: PerceptionParams,
        mount: SensorMount | None = None,
        seed: int | np.random.SeedSequence = 0,
        tracking_range_m: float = 20.0,
        robot_radius_m: float = 0.27,
    ) -> None:
        self.field = field
        self.params = params
        self.mount = mount or mount_from_params(params)
        self.mcl = MonteCarloLocalisation(
            field=field,
            params=params,
            mount=self.mount,
            rng=np.random.default_rng(seed),
            clearance_m=0.8 * robot_radius_m,
        )
        self.tracker = ScanPeopleTracker(params=params, range_m=tracking_range_m)
        self._last_scan_t_s: float | None = None
        self._last_pose: Pose | None = None
        # odometry poses of the last seconds, to place a late scan where it was taken
        self._odom_pose = Pose(0.0, 0.0, 0.0)
        self._odom_history: deque[tuple[float, Pose]] = deque(maxlen=_ODOM_HISTORY)

    @classmethod
    def for_world(
        cls,
        world: World,
        *,
        params: PerceptionParams,
        seed: int | np.random.SeedSequence = 0,
        tracking_range_m: float = 20.0,
        robot_radius_m: float = 0.27,
    ) -> LidarPerception:
        """The pipeline on a store map (its likelihood field built here)."""
        field = LikelihoodField.for_world(world, resolution_m=params.mcl_field_resolution_m)
        return cls(
            field=field,
            params=params,
            seed=seed,
            tracking_range_m=tracking_range_m,
            robot_radius_m=robot_radius_m,
        )

    def set_pose(self, pose: Pose) -> None:
        """The robot is known to be here (start of a run, an operator's "2D pose estimate")."""
        self.mcl.set_pose(pose)
        self._last_pose = pose

    def set_unknown(self) -> None:
        """The robot is lost: the next scans localise it globally."""
        self.mcl.set_unknown()
        self._last_pose = None

    def reset_tracks(self) -> None:
        """Forget the tracked people (e.g. a new task)."""
        self.tracker.reset()

    def _offset_since(self, scan_t_s: float, t_s: float) -> OdometryDelta | None:
        """Odometry from now back to ``scan_t_s`` (None for a scan of this very tick)."""
        if scan_t_s >= t_s - 1e-6:
            return None
        return OdometryDelta.between(self._odom_pose, self._odom_pose_at(scan_t_s))

    def _odom_pose_at(self, stamp_s: float) -> Pose:
        """The odometry pose at ``stamp_s``, interpolated between the two recorded poses around
        it: a scan stamped between two odometry readings (a ROS scan arrives on its own clock)
        is matched at its instant, not at the previous reading - turning at 1 rad/s, one 0.1 s
        reading off is 6 deg of heading."""
        before_t_s, before = self._odom_history[0]
        if stamp_s <= before_t_s:
            return before
        for after_t_s, after in self._odom_history:
            if after_t_s >= stamp_s:
                span_s = after_t_s - before_t_s
                if span_s <= 1e-9:
                    return after
                share = (stamp_s - before_t_s) / span_s
                turn_rad = math.remainder(after.theta_rad - before.theta_rad, math.tau)
                return Pose(
                    before.x_m + share * (after.x_m - before.x_m),
                    before.y_m + share * (after.y_m - before.y_m),
                    before.theta_rad + share * turn_rad,
                )
            before_t_s, before = after_t_s, after
        return before

    @property
    def localised(self) -> bool:
        est = self.mcl.estimate
        return est is not None and est.converged

    def update(
        self,
        scan: LaserScan | None,
        odom_delta: OdometryDelta,
        t_s: float,
        *,
        suppress_people: bool = False,
    ) -> PerceptionOutput:
        """One perception cycle.

        Parameters
        ----------
        scan
            The newest scan, or ``None`` when none arrived since the last call.
        odom_delta
            The odometry increment since the last call (body frame).
        t_s
            Now; people are reported predicted to this time (a late scan is extrapolated).
        suppress_people
            Ignore this scan's people (an injected tracking dropout, simulation only).
        """
        stale = scan is not None and (
            self._last_scan_t_s is not None and scan.t_s <= self._last_scan_t_s
        )
        fresh = None if scan is None or stale else scan
        self._odom_pose = odom_delta.apply(self._odom_pose)
        self._odom_history.append((t_s, self._odom_pose))
        offset = None
        if fresh is not None:
            self._last_scan_t_s = fresh.t_s
            offset = self._offset_since(fresh.t_s, t_s)
        estimate = self.mcl.update(scan=fresh, odom=odom_delta, scan_offset=offset)
        pose = estimate.pose
        sensor = self.mount.sensor_pose(pose if offset is None else offset.apply(pose))
        if fresh is not None:
            people = self.tracker.update(
                scan=fresh, sensor=sensor, field=self.field, t_s=t_s, suppress=suppress_people
            )
        else:
            # no new scan: the tracks coast to now (and may be dropped)
            people = self.tracker.step(
                detections=[], scan_t_s=t_s, sensor=sensor, t_s=t_s, field=self.field
            )
        jumped = False
        if self._last_pose is not None:
            predicted = odom_delta.apply(self._last_pose)
            jumped = (
                math.hypot(pose.x_m - predicted.x_m, pose.y_m - predicted.y_m)
                > self.params.localisation_jump_threshold_m
            )
        self._last_pose = pose
        return PerceptionOutput(
            pose=pose,
            people=tuple(people),
            localisation=estimate,
            tracking_lost=self.tracker.tracking_lost,
            localisation_jump=jumped,
            scan_stale=stale,
        )
