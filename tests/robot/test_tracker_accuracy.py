"""The LiDAR tracker's velocity over whole crossings (issue 21, item 3): <= 0.10 m/s RMS
against the simulator's truth, also for a 1.5 m/s walker with slide off.

Its causes are tested one by one: the walker's velocity is physically smooth (no jump a
tracker could not follow), and the body centre found from the visible arc of an elliptical
body is right at every shoulder angle (against a ray-cast written here, not the simulator's).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from study_app.robot.params import PerceptionParams
from study_app.robot.perception.evaluation import perception_accuracy
from study_app.robot.perception.scan_tracker import detect_people
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.types import Condition, Pose

VELOCITY_RMS_BOUND_MPS = 0.10
SIDES = ("left", "right", "same")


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


@pytest.mark.parametrize("speed_mps", [0.5, 1.5])
def test_a_walkers_velocity_changes_smoothly(speed_mps: float) -> None:
    """No tick-to-tick jump a tracker could not follow: under 3.5 m/s^2 in every crossing
    (a turn past 60 degrees used to take 0.76 m/s off a 1.5 m/s walker in one tick)."""
    worst = 0.0
    # the walker does not see the robot's rotation: both slides, every side
    for slide, side in itertools.product((True, False), SIDES):
        run = SimRun(
            condition=Condition.from_switches(rotation=True, slide=slide),
            walker=PedestrianSpec(speed_mps=speed_mps, side=side),
            seed=3,
            perception="model",
        )
        result = simulate(run)
        # in the aisles, where the tracker is judged (at the end of their walk they vanish)
        truth = [
            s
            for s in result.samples
            if s.person_truth is not None
            and result.world.aisle_containing(s.person_truth.x_m, s.person_truth.y_m)
        ]
        for before, after in itertools.pairwise(truth):
            p, q = before.person_truth, after.person_truth
            assert p is not None and q is not None
            dt = after.t_s - before.t_s
            accel = math.hypot(q.vx_mps - p.vx_mps, q.vy_mps - p.vy_mps) / dt
            worst = max(worst, accel)
    assert worst < 3.5, f"{worst:.2f} m/s^2"


def _velocity_rms(condition: Condition, speed_mps: float, side: str, seed: int) -> float:
    result = simulate(
        SimRun(
            condition=condition,
            walker=PedestrianSpec(speed_mps=speed_mps, side=side),
            seed=seed,
            perception="lidar",
        )
    )
    rms = perception_accuracy(result.samples, world=result.world).tracking_velocity_rmse_mps
    assert rms is not None
    return rms


@pytest.mark.slow
@pytest.mark.parametrize("rotation", [True, False], ids=["rot_on", "rot_off"])
def test_tracker_velocity_of_a_fast_walker_with_slide_off(rotation: bool) -> None:
    condition = Condition.from_switches(rotation=rotation, slide=False)
    # a seed of its own for each side: three seeds per condition
    rms = {
        (side, seed): _velocity_rms(condition, 1.5, side, seed)
        for side, seed in zip(SIDES, (4, 5, 6), strict=True)
    }
    assert max(rms.values()) <= VELOCITY_RMS_BOUND_MPS, rms


@pytest.mark.slow
@pytest.mark.parametrize(
    ("rotation", "slide"),
    [(True, True), (False, False)],
    ids=["rot_on-slide_on", "rot_off-slide_off"],
)
def test_tracker_velocity_of_a_slow_walker(rotation: bool, slide: bool) -> None:
    condition = Condition.from_switches(rotation=rotation, slide=slide)
    side = "left" if slide else "right"
    rms = {side: _velocity_rms(condition, 0.6, side, 7)}
    assert max(rms.values()) <= VELOCITY_RMS_BOUND_MPS, rms
