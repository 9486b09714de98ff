"""Before the first drive from a known pose: does the laser's scan fit the map there with the
mount the node was given? (issue 20)

A laser whose mount is unknown or wrong puts the walls where they are not: a 0.2 m forward
laser left at the default mount gave no warning, a phantom person and an 11 cm drive into a
shelf. At the start pose (``--start-place`` or ``/initialpose``, where the robot stands) the
scan's returns are placed on the map with the configured mount and with a grid of other mounts
(``CANDIDATE_*``); the drive is refused when the configured one fits badly and another fits
clearly better (or none fits: the pose or the map is wrong), saying which mount fits.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from study_app.robot.perception.likelihood_field import LikelihoodField
from study_app.robot.perception.scan import LaserScan, SensorMount
from study_app.robot.types import Pose

# Ours: a return within this of the map is on it (range noise and map error are ~2-5 cm).
ON_MAP_M = 0.08
# Ours: the share of returns on the map that a right mount reaches with people in view ...
MIN_FIT = 0.7
# ... and how much better another mount must fit to call the configured one wrong.
BETTER_BY = 0.15
# Too few returns say nothing (an open space, a blinded sensor): no verdict.
MIN_RETURNS = 30
CANDIDATE_X_M = tuple(round(-0.4 + 0.05 * k, 2) for k in range(17))
CANDIDATE_Y_M = (-0.2, -0.1, 0.0, 0.1, 0.2)
CANDIDATE_YAW_RAD = (0.0, math.pi / 2, math.pi, -math.pi / 2)


def mount_fit(scan: LaserScan, pose: Pose, mount: SensorMount, field: LikelihoodField) -> float:
    """The share of the scan's returns within ``ON_MAP_M`` of the map, the robot at ``pose``."""
    points = scan.points_world(mount.sensor_pose(pose))
    if len(points) == 0:
        return 0.0
    distance = field.distance_at(points[:, 0], points[:, 1])
    return float(np.mean(distance <= ON_MAP_M))


def preflight_problem(
    scan: LaserScan | None, pose: Pose, mount: SensorMount, field: LikelihoodField
) -> str | None:
    """Why the robot must not drive from ``pose`` with this laser ``mount`` (None: it may)."""
    if scan is None:
        return "no fresh scan to check the laser against the map before driving"
    if len(scan.points_sensor()[0]) < MIN_RETURNS:
        return None
    fit = mount_fit(scan, pose, mount, field)
    if fit >= MIN_FIT + BETTER_BY:
        return None  # fits well: no search needed
    best, best_fit = mount, fit
    for x, y, yaw in itertools.product(CANDIDATE_X_M, CANDIDATE_Y_M, CANDIDATE_YAW_RAD):
        candidate = SensorMount(x, y, yaw)
        f = mount_fit(scan, pose, candidate, field)
        if f > best_fit:
            best, best_fit = candidate, f
    configured = (
        f"laser_x_m={mount.x_m:.2f}, laser_y_m={mount.y_m:.2f}, laser_yaw_rad={mount.yaw_rad:.2f}"
    )
    if best_fit - fit >= BETTER_BY and best_fit >= MIN_FIT:
        return (
            f"the laser's scan does not fit the map at the start pose with {configured} "
            f"({fit:.0%} of the returns on the map); it fits with laser_x_m={best.x_m:.2f}, "
            f"laser_y_m={best.y_m:.2f}, laser_yaw_rad={best.yaw_rad:.2f} ({best_fit:.0%}): "
            "set the laser's mount (or its TF) and restart"
        )
    if fit < MIN_FIT and best_fit < MIN_FIT:
        return (
            f"the laser's scan does not fit the map at the start pose ({fit:.0%} of the returns "
            "on the map, with any mount): is the robot where --start-place or /initialpose "
            "says, and is the map the lab's?"
        )
    return None
