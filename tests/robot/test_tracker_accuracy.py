"""The LiDAR tracker's accuracy (issue 21, item 3): the body centre found from the visible
arc of an elliptical body is right at every shoulder angle - against a ray-cast written
here, not the simulator's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from study_app.robot.params import PerceptionParams
from study_app.robot.perception.scan_tracker import detect_people
from study_app.robot.types import Pose


def _near_side_returns(
    centre: tuple[float, float], angle_rad: float, a: float, b: float, beam_rad: float
) -> np.ndarray:
    """Where beams from the origin, ``beam_rad`` apart, first hit an ellipse (semi-axes a, b,
    long axis at ``angle_rad``): the ray-ellipse quadratic solved for each beam."""
    cx, cy = centre
    bearing = math.atan2(cy, cx)
    reach = math.asin(min(1.0, a / math.hypot(cx, cy)))
    angles = np.arange(bearing - reach, bearing + reach, beam_rad)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    points = []
    for t in angles:
        dx, dy = math.cos(t), math.sin(t)
        # the ray r (dx, dy) in the ellipse's frame: u = r du - u0, v = r dv - v0
        du, dv = dx * c + dy * s, -dx * s + dy * c
        u0, v0 = cx * c + cy * s, -cx * s + cy * c
        qa = (du / a) ** 2 + (dv / b) ** 2
        qb = -2 * (du * u0 / a**2 + dv * v0 / b**2)
        qc = (u0 / a) ** 2 + (v0 / b) ** 2 - 1
        disc = qb * qb - 4 * qa * qc
        if disc < 0:
            continue
        r = (-qb - math.sqrt(disc)) / (2 * qa)
        points.append((r * dx, r * dy))
    return np.array(points)


@pytest.mark.parametrize("range_m", [1.0, 2.5, 5.0])
@pytest.mark.parametrize("shoulders_deg", [0, 20, 40, 50, 60, 75, 90])
def test_the_body_centre_is_found_behind_the_visible_arc(
    range_m: float, shoulders_deg: float
) -> None:
    """Shoulders at any angle to the line of sight: the centre's depth within 1 cm from
    2.5 m on (the old correction put it up to 2.2 cm too deep at 40-60 degrees); closer, the
    sensor sees less than the near half of the body (1.6 cm at 1 m). Across the line of
    sight the beams' spacing alone moves it (0.5 degrees: 4 cm between returns at 5 m)."""
    params = PerceptionParams()
    a, b = params.scan_person_breadth_m / 2, params.scan_person_depth_m / 2
    beam_rad = 2 * math.pi / params.lidar_beams
    sight = math.radians(30.0)  # the person off the sensor's axis: nothing special about x
    ux, uy = math.cos(sight), math.sin(sight)
    centre = (range_m * ux, range_m * uy)
    # the shoulder line at this angle to the across-the-line-of-sight direction
    angle = sight + math.pi / 2 + math.radians(shoulders_deg)
    points = _near_side_returns(centre, angle, a, b, beam_rad)
    assert len(points) >= params.scan_person_min_points
    found = detect_people(points, [np.arange(len(points))], Pose(0.0, 0.0, 0.0), params)
    assert len(found) == 1
    ex, ey = found[0].x_m - centre[0], found[0].y_m - centre[1]
    depth_m = ex * ux + ey * uy
    assert abs(depth_m) < (0.01 if range_m >= 2.5 else 0.02), f"{100 * depth_m:+.1f} cm deep"
    assert math.hypot(ex, ey) < 0.02
