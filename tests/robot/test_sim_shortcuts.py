"""The simulator's shortcuts give the very numbers of the plain computations they replace.

The pedestrian, the metrics and the world skip exact ellipse gaps that a cheap bound shows
cannot matter, and read precomputed segment and grid data; each test below recomputes the
same quantity the plain way and asks for equality to the bit (``==``, not ``approx``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from study_app.robot.geometry import ellipse_circle_clearance, ellipse_wall_clearance, wrap_angle
from study_app.robot.metrics import _fine_min_clearance, _person_track
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, scenario_run, simulate
from study_app.robot.sim.scenario import load_scenario
from study_app.robot.types import Condition, PersonState, TelemetrySample
from study_app.robot.world import World

RADIUS_M = 0.27


def _plain_fine_min_clearance(
    samples: list[TelemetrySample], persons: list[PersonState | None], carried: bool
) -> float | None:
    """Every sample, and 4 sub-steps between samples closer than 1 m, all evaluated."""
    best: float | None = None
    previous: int | None = None
    for i, (sample, person) in enumerate(zip(samples, persons, strict=True)):
        if person is None or person.behaviour == "done":
            previous = None
            continue
        pose = sample.robot_pose
        c = sample.clearance_person_m if carried else None
        if c is None:
            angle = person.heading_rad + math.pi / 2 + person.shoulder_turn_rad
            c = ellipse_circle_clearance(
                person.x_m,
                person.y_m,
                angle,
                person.breadth_m / 2,
                person.depth_m / 2,
                pose.x_m,
                pose.y_m,
                RADIUS_M,
            )
        best = c if best is None else min(best, c)
        if previous is not None and c < 1.0:
            p0, p1 = persons[previous], person
            assert p0 is not None
            r0, r1 = samples[previous].robot_pose, pose
            body0 = p0.heading_rad + p0.shoulder_turn_rad
            delta = wrap_angle(2.0 * (p1.heading_rad + p1.shoulder_turn_rad - body0)) / 2.0
            for k in range(1, 5):
                f = k / 5
                best = min(
                    best,
                    ellipse_circle_clearance(
                        p0.x_m + f * (p1.x_m - p0.x_m),
                        p0.y_m + f * (p1.y_m - p0.y_m),
                        (body0 + f * delta) + math.pi / 2 + 0.0,
                        p1.breadth_m / 2,
                        p1.depth_m / 2,
                        r0.x_m + f * (r1.x_m - r0.x_m),
                        r0.y_m + f * (r1.y_m - r0.y_m),
                        RADIUS_M,
                    ),
                )
        previous = i
    return best


@pytest.mark.parametrize("name", ["three_people", "overtaking", "standing_shopper"])
def test_fine_min_clearance_equals_the_plain_minimum(name: str) -> None:
    loaded = load_scenario(name)
    for seed in (0, 1):
        result = simulate(scenario_run(loaded.scenario.model_copy(update={"seed": seed})))
        samples = result.samples
        count = max(len(s.all_people()) for s in samples)
        for k in range(count):
            track = _person_track(samples, k)
            fast = _fine_min_clearance(samples, RADIUS_M, track)
            assert fast == _plain_fine_min_clearance(samples, track, carried=False)
            assert fast is not None


def test_fine_min_clearance_with_carried_clearances_equals_the_plain_minimum(store) -> None:
    for seed, side in ((0, "left"), (1, "same")):
        samples = simulate(
            SimRun(
                world=store,
                condition=Condition.from_switches(rotation=True, slide=True),
                walker=PedestrianSpec(side=side),
                seed=seed,
                perception="model",
            )
        ).samples
        persons = [s.person_truth for s in samples]
        fast = _fine_min_clearance(samples, RADIUS_M)
        assert fast is not None
        assert fast == _plain_fine_min_clearance(samples, persons, carried=True)


def test_fine_min_clearance_of_nobody_is_none() -> None:
    assert _fine_min_clearance([], RADIUS_M, []) is None


def _random_points(store: World, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = store.bounds
    return rng.uniform(x0 - 1.0, x1 + 1.0, count), rng.uniform(y0 - 1.0, y1 + 1.0, count)


def test_wall_distance_and_nearest_point_equal_the_segment_loop(store: World) -> None:
    xs, ys = _random_points(store, 2000, seed=3)
    for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
        segments = store.nearby_segments(x, y)
        distances = [seg.distance_to(x, y) for seg in segments]
        assert store.wall_distance(x, y) == min(distances)
        nearest = segments[distances.index(min(distances))]
        assert store.nearest_wall_point(x, y) == nearest.closest_point(x, y)


def test_grid_lookup_equals_the_occupancy_array(store: World) -> None:
    grid = store.grid
    rows, cols = grid.shape
    xs, ys = _random_points(store, 5000, seed=4)
    for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
        row, col = grid.cell_of(x, y)
        inside = 0 <= row < rows and 0 <= col < cols
        expected = bool(grid.occupied[row, col]) if inside else True
        assert grid.is_occupied(x, y) is expected


def test_wall_clearance_cutoff_changes_nothing_below_it(store: World) -> None:
    rng = np.random.default_rng(5)
    xs, ys = _random_points(store, 3000, seed=6)
    below = 0
    for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
        angle = float(rng.uniform(-math.pi, math.pi))
        full = ellipse_wall_clearance(store, x, y, angle, 0.225, 0.125)
        cut = ellipse_wall_clearance(store, x, y, angle, 0.225, 0.125, cutoff_m=0.5)
        if full[0] < 0.5:
            below += 1
            assert cut == full
        else:
            assert cut[0] >= 0.5
    assert below > 300  # the check saw many walls within range
