"""The LiDAR tracker's velocity over whole crossings (issue 21, item 3): <= 0.10 m/s RMS
against the simulator's truth, also for a 1.5 m/s walker with slide off.

Its main cause is tested on its own: the walker's velocity is physically smooth (no jump a
tracker could not follow).
"""

from __future__ import annotations

import itertools
import math

import pytest

from study_app.robot.perception.evaluation import perception_accuracy
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.types import Condition

VELOCITY_RMS_BOUND_MPS = 0.10
SIDES = ("left", "right", "same")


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
    """The issue's case: 1.5 m/s, slide off, every side, two seeds each (over 60 such runs,
    2 rotations x 3 sides x seeds 11-20, the worst read 0.078 and the mean 0.070)."""
    condition = Condition.from_switches(rotation=rotation, slide=False)
    rms = {
        (side, seed): _velocity_rms(condition, 1.5, side, seed) for side in SIDES for seed in (4, 5)
    }
    assert max(rms.values()) <= VELOCITY_RMS_BOUND_MPS, rms


@pytest.mark.slow
@pytest.mark.parametrize(
    ("rotation", "slide", "side"),
    [(True, True, "left"), (False, False, "right"), (True, False, "same")],
    ids=["rot_on-slide_on-left", "rot_off-slide_off-right", "rot_on-slide_off-same"],
)
def test_tracker_velocity_of_a_slow_walker(rotation: bool, slide: bool, side: str) -> None:
    """0.6 m/s: slower, so longer in view and closer to the robot while it steps."""
    rms = _velocity_rms(Condition.from_switches(rotation=rotation, slide=slide), 0.6, side, 7)
    assert rms <= VELOCITY_RMS_BOUND_MPS, rms
