"""Every crossing property of tests/robot/test_crossing_grid.py, with LiDAR perception.

The controller acts on what the particle filter and the scan tracker report; a reduced grid
(4 conditions x 3 speeds x 3 sides x 2 seeds) of whole crossings.
"""

from __future__ import annotations

import itertools

import pytest

from study_app.robot.perception.evaluation import perception_accuracy
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.types import Condition
from tests.robot.test_crossing_grid import assert_crossing_properties

CONDITIONS = [
    Condition(rotation=True, slide=True),
    Condition(rotation=True, slide=False),
    Condition(rotation=False, slide=True),
    Condition(rotation=False, slide=False),
]
SPEEDS = (0.8, 1.2, 1.6)
SIDES = ("left", "right", "same")
SEEDS = (11, 12)

GRID = [
    pytest.param(c, v, side, seed, id=f"rot{int(c.rotation)}-slide{int(c.slide)}-{v}-{side}-{seed}")
    for c, v, side, seed in itertools.product(CONDITIONS, SPEEDS, SIDES, SEEDS)
]


@pytest.mark.slow
@pytest.mark.parametrize(("condition", "speed", "side", "seed"), GRID)
def test_crossing_properties_with_lidar(store, condition, speed, side, seed) -> None:
    result = simulate(
        SimRun(
            world=store,
            condition=condition,
            walker=PedestrianSpec(speed_mps=speed, side=side),
            seed=seed,
            perception="lidar",
        )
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
    assert_crossing_properties(result, condition, side, store)
