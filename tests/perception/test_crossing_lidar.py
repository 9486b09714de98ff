"""Every crossing property of tests/robot/test_crossing_grid.py, with LiDAR perception.

The controller acts on what the particle filter and the scan tracker report; a reduced grid
(4 conditions x 3 speeds x 3 sides x 2 seeds) of whole crossings.
"""

from __future__ import annotations

import itertools

import pytest

from study_app.robot.perception.evaluation import perception_accuracy
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.simulator import simulate_crossing
from study_app.robot.types import Condition

CONDITIONS = [
    Condition(rotation=True, slide=True),
    Condition(rotation=True, slide=False),
    Condition(rotation=False, slide=True),
    Condition(rotation=False, slide=False),
]
SPEEDS = (0.8, 1.2, 1.6)
SIDES = ("left", "right", "same")
SEEDS = (11, 12)
TRACKING_TOLERANCE_M = 0.05

GRID = [
    pytest.param(c, v, side, seed, id=f"rot{int(c.rotation)}-slide{int(c.slide)}-{v}-{side}-{seed}")
    for c, v, side, seed in itertools.product(CONDITIONS, SPEEDS, SIDES, SEEDS)
]


@pytest.mark.slow
@pytest.mark.parametrize(("condition", "speed", "side", "seed"), GRID)
def test_crossing_properties_with_lidar(store, condition, speed, side, seed) -> None:
    result = simulate_crossing(
        world=store,
        condition=condition,
        pedestrian=PedestrianSpec(speed_mps=speed, side=side),
        seed=seed,
        perception="lidar",
    )
    m = result.metrics
    # the perception held: the robot acted on a good estimate of itself and of the person
    accuracy = perception_accuracy(result.samples, world=store)
    assert accuracy.localisation_rmse_m is not None and accuracy.localisation_rmse_m < 0.03
    assert accuracy.localisation_heading_rmse_deg is not None
    assert accuracy.localisation_heading_rmse_deg < 1.0
    assert accuracy.tracking_position_rmse_m is not None
    assert accuracy.tracking_position_rmse_m < 0.08
    assert m.tracking_lost_s == 0.0 and m.localisation_jumps == 0
    # nobody collides, with the person or the shelves
    assert not m.collision
    assert m.min_clearance_m is not None and m.min_clearance_m > 0.0
    assert m.min_wall_clearance_m is not None and m.min_wall_clearance_m > 0.0
    # the step, in every condition, starts between 3.5 and 4 m
    assert m.step_start_distance_m is not None
    assert 3.5 <= m.step_start_distance_m <= 4.0 + TRACKING_TOLERANCE_M
    assert m.returned_to_middle and m.reached_goal
    assert m.person_got_past
    if condition.rotation:
        assert m.rotation_start_t_cross_s is not None and m.rotation_start_t_cross_s <= 1.8
    else:
        assert m.max_heading_deg < 5.0
    if side == "same":
        assert m.robot_stopped_s >= 0.5
        assert m.person_waited_s > 0.0
        return
    if condition.rotation:
        assert m.heading_at_crossing_deg is not None
        assert 55.0 <= m.heading_at_crossing_deg <= 65.0
        assert m.rotation_done_before_crossing_s is not None
        assert m.rotation_done_before_crossing_s > 0.0
    if condition.slide:
        assert m.robot_speed_at_crossing_mps is not None and m.robot_speed_at_crossing_mps > 0.2
        assert m.robot_stopped_s == 0.0
    else:
        samples = result.samples
        t0 = samples[0].t_s
        waiting = [s for s in samples if s.phase == "wait"]
        assert waiting
        settled = [s for s in waiting if s.t_s - waiting[0].t_s >= 0.6]
        assert settled and max(s.robot_velocity.speed_mps for s in settled) < 0.05
        assert m.crossing_s is not None and waiting[-1].t_s - t0 > m.crossing_s
        after = samples[samples.index(waiting[-1]) + 1]
        aisle = store.aisle("left")
        s_robot, _ = aisle.to_frame(after.robot_pose.x_m, after.robot_pose.y_m)
        s_person, _ = aisle.to_frame(after.person_truth.x_m, after.person_truth.y_m)
        assert s_person < s_robot - 0.45
    assert m.lateral_jitter_m < 0.005
