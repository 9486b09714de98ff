"""Properties of whole simulated crossings over 4 conditions x speeds x sides x seeds.

The issue's acceptance properties (docs/paper.md §3-4), checked on every cell of the grid with
the full system: noisy perception, Kalman tracking, social-force pedestrian. On every cell the
app's verdict from the telemetry without ``person_truth`` (what a real robot sends: its tracked
``people[]``) is the verdict with it (issue 20: 240 of 240 cells agree).
"""

from __future__ import annotations

import itertools

import pytest

from study_app.robot.params import RobotParams
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimResult, SimRun, simulate
from study_app.robot.types import Condition
from tests.robot._verdicts import judge, without_truth

CONDITIONS = [
    Condition(rotation=True, slide=True),
    Condition(rotation=True, slide=False),
    Condition(rotation=False, slide=True),
    Condition(rotation=False, slide=False),
]
SPEEDS = (0.8, 1.0, 1.2, 1.4, 1.6)
SIDES = ("left", "right", "same")
SEEDS = (0, 1, 2, 3)
# the tracker's estimate triggers the step; the true distance may exceed 4 m by its error
TRACKING_TOLERANCE_M = 0.05
PLANNER = RobotParams().planner
MIN_WALL_CLEARANCE_M = PLANNER.wall_clearance_m - PLANNER.lane_tolerance_m

GRID = [
    pytest.param(c, v, side, seed, id=f"rot{int(c.rotation)}-slide{int(c.slide)}-{v}-{side}-{seed}")
    for c, v, side, seed in itertools.product(CONDITIONS, SPEEDS, SIDES, SEEDS)
]


def run(store, condition, speed, side, seed) -> SimResult:
    return simulate(
        SimRun(
            world=store,
            condition=condition,
            walker=PedestrianSpec(speed_mps=speed, side=side),
            seed=seed,
        )
    )


@pytest.mark.slow
@pytest.mark.parametrize(("condition", "speed", "side", "seed"), GRID)
def test_crossing_properties(store, condition, speed, side, seed) -> None:
    result = run(store, condition, speed, side, seed)
    assert_crossing_properties(result, condition, side, store)
    assert_same_verdict_without_truth(result, condition, store)


def assert_same_verdict_without_truth(result, condition, store) -> None:
    """The tracked people alone decide the task as the ground truth does."""
    truth, with_truth, _ = judge(result.samples, world=store, aisle="left", condition=condition)
    tracked, from_tracks, check = judge(
        without_truth(result.samples), world=store, aisle="left", condition=condition
    )
    assert with_truth.person_source == "truth" and from_tracks.person_source == "tracked"
    assert tracked == truth, check.reasons
    assert from_tracks.crossing_undecided is None
    # the clearance to a tracked person (a 0.25 m circle) finds no contact the truth does not
    assert from_tracks.collision == with_truth.collision
    # the crossing itself within a tick of the truth's (the tracker's error over the speed)
    assert abs(from_tracks.crossing_s - with_truth.crossing_s) < 0.1


def assert_crossing_properties(result, condition, side, store) -> None:
    """The paper's crossing, checked on one simulated run (also used by the lidar grid)."""
    m = result.metrics
    # nobody collides, with the person or the shelves
    assert not m.collision
    assert m.min_clearance_m is not None and m.min_clearance_m > 0.0
    # stepped aside it keeps its lane off the shelf: the planned clearance, less at most the
    # lane tolerance (the range finders bound it; on the late base it once came 5.5 mm close)
    assert m.min_wall_clearance_m is not None
    assert m.min_wall_clearance_m >= MIN_WALL_CLEARANCE_M
    # the step, in every condition, starts between 3.5 and 4 m
    assert m.step_start_distance_m is not None
    assert 3.5 <= m.step_start_distance_m <= 4.0 + TRACKING_TOLERANCE_M
    # the robot gets back to the middle and to its goal, and the person gets past
    assert m.returned_to_middle and m.reached_goal
    assert m.person_got_past
    if condition.rotation:
        assert m.rotation_start_t_cross_s is not None and m.rotation_start_t_cross_s <= 1.8
    else:
        assert m.max_heading_deg < 5.0
    if side == "same":
        # keeps its side and stops in front of the person, who waits and then goes round
        assert m.robot_stopped_s >= 0.5
        assert m.person_waited_s > 0.0
        return
    if condition.rotation:
        # 60 +/- 5 degrees towards the open side, reached before the crossing
        assert m.heading_at_crossing_deg is not None
        assert 55.0 <= m.heading_at_crossing_deg <= 65.0
        assert m.rotation_done_before_crossing_s is not None
        assert m.rotation_done_before_crossing_s > 0.0
    if condition.slide:
        assert m.robot_speed_at_crossing_mps is not None and m.robot_speed_at_crossing_mps > 0.2
        assert m.robot_stopped_s == 0.0
    else:
        # stands still from the end of the step until the person is behind it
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
        assert s_person < s_robot - 0.45  # the person is behind the robot
    # no lateral wobble people could feel (the paper: 5 cm is felt)
    assert m.lateral_jitter_m < 0.005
