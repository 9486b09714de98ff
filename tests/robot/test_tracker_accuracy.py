"""The LiDAR tracker's accuracy (issue 21, item 3): the body centre found from the visible
arc of an elliptical body is right at every shoulder angle - against a ray-cast written
here, not the simulator's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from study_app.robot.params import PerceptionParams
from study_app.robot.perception.likelihood_field import LikelihoodField
from study_app.robot.perception.scan import LaserScan
from study_app.robot.perception.scan_tracker import detect_in_scan, detect_people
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


# --------------------------------------------------------------------------- beside a shelf
SHELF_FIELD_RES_M = 0.02
# the sensor in the aisle, this far off the shelf's face (the robot in a 1.1 m aisle)
SENSOR_OFF_SHELF_M = 0.55


def _shelf_field() -> LikelihoodField:
    """The map: a shelf whose face is the line y = 0 (the shelf at y < 0), the aisle's other
    side at y = 1.1 m and an end wall at x = 11.5 m."""
    res = SHELF_FIELD_RES_M
    xs = np.arange(-1.0, 12.0, res) + res / 2
    ys = np.arange(-1.0, 2.0, res) + res / 2
    gx, gy = np.meshgrid(xs, ys)
    occupied = (gy < 0.0) | (gy > 1.1) | (gx > 11.5)
    return LikelihoodField.from_occupancy(
        occupied=occupied, resolution_m=res, origin_x_m=-1.0, origin_y_m=-1.0
    )


_SHELF_FIELD = _shelf_field()


def _scan_beside_shelf(
    sensor: tuple[float, float],
    centre: tuple[float, float],
    angle_rad: float,
    a: float,
    b: float,
    beams: int,
    noise_m: float,
    rng: np.random.Generator,
) -> LaserScan:
    """A whole scan from ``sensor`` of that map and an elliptical body: every beam's first
    hit of the shelf face, the far side, the end wall or the body, plus range noise."""
    inc = 2 * math.pi / beams
    bearings = -math.pi + np.arange(beams) * inc
    dx, dy = np.cos(bearings), np.sin(bearings)
    sx, sy = sensor
    with np.errstate(divide="ignore", invalid="ignore"):
        hits = np.minimum.reduce(
            [
                np.where(dy < 0, -sy / dy, np.inf),
                np.where(dy > 0, (1.1 - sy) / dy, np.inf),
                np.where(dx > 0, (11.5 - sx) / dx, np.inf),
            ]
        )
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    u0, v0 = (
        (sx - centre[0]) * c + (sy - centre[1]) * s,
        -(sx - centre[0]) * s + (sy - centre[1]) * c,
    )
    du, dv = dx * c + dy * s, -dx * s + dy * c
    qa = (du / a) ** 2 + (dv / b) ** 2
    qb = 2 * (u0 * du / a**2 + v0 * dv / b**2)
    qc = (u0 / a) ** 2 + (v0 / b) ** 2 - 1
    disc = qb * qb - 4 * qa * qc
    body = np.where(disc >= 0, (-qb - np.sqrt(np.maximum(disc, 0.0))) / (2 * qa), np.inf)
    ranges = np.minimum(hits, np.where(body > 0, body, np.inf))
    ranges = ranges + rng.normal(0.0, noise_m, beams)
    return LaserScan(ranges_m=ranges, angle_min_rad=-math.pi, angle_increment_rad=inc)


def _off_shelf_errors(
    range_m: float, noise_m: float, gaps_m: tuple[float, ...]
) -> tuple[list[float], int]:
    """The detected centre's errors away from the shelf (m; + = towards the aisle's middle,
    where the robot is) for a person walking along it, their shelf-side edge ``gap`` off
    its face, at every shoulder turn 0-90 degrees; and how many scans found nobody there."""
    params = PerceptionParams()
    a, b = params.scan_person_breadth_m / 2, params.scan_person_depth_m / 2
    field = _SHELF_FIELD
    rng = np.random.default_rng(21)
    sensor = (0.0, SENSOR_OFF_SHELF_M)
    errors, missed = [], 0
    for turn_deg in range(0, 91, 15):
        # walking along x: the shoulder line across the aisle, turned by turn_deg
        angle = math.pi / 2 + math.radians(turn_deg)
        half_across_y = math.hypot(a * math.sin(angle), b * math.cos(angle))
        for gap in gaps_m:
            centre = (range_m, gap + half_across_y)
            for _ in range(4 if noise_m > 0 else 1):
                scan = _scan_beside_shelf(
                    sensor, centre, angle, a, b, params.lidar_beams, noise_m, rng
                )
                found = detect_in_scan(scan, Pose(*sensor, 0.0), field, params)
                near = [d for d in found if math.hypot(d.x_m - centre[0], d.y_m - centre[1]) < 0.5]
                assert len(near) <= 1, found
                if near:
                    errors.append(near[0].y_m - centre[1])
                else:
                    missed += 1
    return errors, missed


@pytest.mark.parametrize("noise_m", [0.0, 0.015], ids=["exact", "noise_1.5cm"])
@pytest.mark.parametrize("range_m", [1.5, 2.5, 4.0])
def test_a_person_beside_a_shelf_is_not_pulled_off_it(range_m: float, noise_m: float) -> None:
    """A shoulder 0-10 cm off the shelf is within its background margin (12 cm + 1.5 cm per
    m) and those returns are dropped as map; the centroid of the rest was up to 6 cm (at
    2.5 m; 8 cm at 4 m) off the shelf, towards the robot's lane, 3 cm on average (3.5 cm in
    issue 21's crossing where the robot then stopped for a person not in its lane). Placed
    by the uncut end: no bias, and no shoulder angle far off (a short arc fits several
    angles nearly as well: that, and the beams' spacing, is the spread left)."""
    errors, missed = _off_shelf_errors(range_m, noise_m, (0.0, 0.03, 0.06, 0.10))
    bias_m = float(np.mean(errors))
    assert abs(bias_m) < 0.005, f"{100 * bias_m:+.1f} cm"
    # the beams' spacing (3.5 cm at 4 m) moves the grazing ray, and with it the centre
    assert float(np.mean(np.abs(errors))) < (0.01 if range_m < 3.0 else 0.015)
    worst_m = float(np.max(np.abs(errors)))
    assert worst_m < (0.02 if range_m < 2.0 else 0.045), f"{100 * worst_m:.1f} cm"
    # at 4 m, turned sideways against the shelf, only 7 cm of the body is outside the
    # margin's 18 cm: narrower than the narrowest person cluster (8 cm); nowhere else
    assert missed <= (2 * (4 if noise_m else 1) if range_m >= 4.0 else 0)


def test_a_person_clear_of_the_shelf_is_found_as_in_open_space() -> None:
    """20 cm off the shelf nothing of the body is dropped: the cut-off rule changes nothing
    there: within 1.5 cm, and 2 cm at 4 m where the beams are 3.5 cm apart."""
    for range_m in (1.5, 2.5, 4.0):
        errors, missed = _off_shelf_errors(range_m, 0.0, (0.2,))
        assert missed == 0
        assert max(abs(e) for e in errors) < (0.015 if range_m < 3.0 else 0.02), errors


@settings(max_examples=40, deadline=None)
@given(
    range_m=st.floats(1.2, 3.5),
    turn_deg=st.floats(0.0, 90.0),
    gap_m=st.floats(0.0, 0.10),
    sensor_off_shelf_m=st.floats(0.35, 0.75),
    seed=st.integers(0, 2**16),
)
def test_beside_a_shelf_anywhere_the_centre_stays_close(
    range_m: float, turn_deg: float, gap_m: float, sensor_off_shelf_m: float, seed: int
) -> None:
    """Places the grid above does not list: any range, shoulder turn, gap and sensor offset,
    with range noise. Over 2000 such scans the error was 0.6 cm median, 3.4 cm at the 99th
    percentile and 5.4 cm at worst (over 10 000: 5.9 cm; Hypothesis, searching, found 6.2:
    shoulders near 50 degrees at 2.5-3.5 m, where a short arc leaves the angle open); the
    centroid was up to 9 cm off in the grid above, all of it towards the aisle. Bounded here
    at 8 cm (7 across the shelf): no gross failure anywhere."""
    params = PerceptionParams()
    a, b = params.scan_person_breadth_m / 2, params.scan_person_depth_m / 2
    angle = math.pi / 2 + math.radians(turn_deg)
    centre = (range_m, gap_m + math.hypot(a * math.sin(angle), b * math.cos(angle)))
    sensor = (0.0, sensor_off_shelf_m)
    scan = _scan_beside_shelf(
        sensor, centre, angle, a, b, params.lidar_beams, 0.015, np.random.default_rng(seed)
    )
    found = detect_in_scan(scan, Pose(*sensor, 0.0), _SHELF_FIELD, params)
    near = [d for d in found if math.hypot(d.x_m - centre[0], d.y_m - centre[1]) < 0.5]
    assume(near)  # too little of the body outside the margin to be a person cluster
    assert math.hypot(near[0].x_m - centre[0], near[0].y_m - centre[1]) < 0.08
    assert abs(near[0].y_m - centre[1]) < 0.07
