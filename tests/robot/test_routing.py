"""Route planning (``robot.routing``): the fast paths give the answers of the plain ones.

Issue 13 made planning fast enough for the robot's event loop (a grid built once per world,
vectorised line-of-sight checks, A*'s answers remembered); these tests hold the fast parts to
the straightforward definitions they replace.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from study_app.robot import routing
from study_app.robot.controller import Controller
from study_app.robot.params import RobotParams
from study_app.robot.types import Condition
from study_app.robot.world import OccupancyGrid, World, load_world

PARAMS = RobotParams()
INFLATION_M = PARAMS.body.footprint_radius_m + PARAMS.planner.route_clearance_m


@pytest.fixture
def store() -> World:
    return load_world("senft2020_store")


def _xy(world: World, place: str) -> tuple[float, float]:
    pose = world.place(place).pose
    return (pose.x_m, pose.y_m)


def _line_free_point_by_point(
    mask: np.ndarray, world: World, a: tuple[float, float], b: tuple[float, float]
) -> bool:
    grid = world.grid
    steps = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (grid.resolution_m * 0.5)) + 1)
    rows, cols = mask.shape
    for i in range(steps + 1):
        t = i / steps
        row, col = grid.cell_of(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        if not (0 <= row < rows and 0 <= col < cols) or not mask[row, col]:
            return False
    return True


def test_line_checks_agree_with_sampling_point_by_point(store: World) -> None:
    mask = routing._free_mask(store, INFLATION_M)
    x0, y0, x1, y1 = store.bounds
    rng = random.Random(7)
    starts = [(rng.uniform(x0 - 0.5, x1 + 0.5), rng.uniform(y0 - 0.5, y1 + 0.5)) for _ in range(40)]
    free_seen = blocked_seen = 0
    for a in starts:
        ends = [(rng.uniform(x0, x1), rng.uniform(y0, y1)) for _ in range(30)]
        # short lines too: the point-by-point branch of _line_is_free
        ends += [(a[0] + rng.uniform(-0.3, 0.3), a[1] + rng.uniform(-0.3, 0.3)) for _ in range(10)]
        expected = [_line_free_point_by_point(mask, store, a, b) for b in ends]
        assert [routing._line_is_free(mask, store, a, b) for b in ends] == expected
        assert routing._lines_free_at(mask, store, a, ends, stride=1).tolist() == expected
        coarse = routing._lines_free_at(mask, store, a, ends, stride=8).tolist()
        # the coarse check is necessary: it never closes a line that is free
        assert all(c for c, e in zip(coarse, expected, strict=True) if e)
        free_seen += sum(expected)
        blocked_seen += len(expected) - sum(expected)
    # both answers were exercised (the outer walls' inflation leaves ~40 of 1600 free)
    assert free_seen > 25 and blocked_seen > 50


def test_closing_an_aisle_closes_exactly_its_middle(store: World) -> None:
    open_mask = routing._free_mask(store, INFLATION_M)
    grid = store.grid
    for name in store.aisle_names:
        closed = routing._free_mask(store, INFLATION_M, frozenset({name}))
        aisle = store.aisle(name)
        expected = open_mask.copy()
        for row, col in zip(*np.nonzero(open_mask), strict=True):
            s, lateral = aisle.to_frame(*grid.centre_of(int(row), int(col)))
            if 0.5 <= s <= aisle.length_m - 0.5 and abs(lateral) <= aisle.width_m:
                expected[row, col] = False
        assert np.array_equal(closed, expected)
        assert closed.sum() < open_mask.sum()


def test_a_remembered_route_is_the_route_planned_afresh(store: World) -> None:
    legs = [
        ("top_of_left_aisle", "bottom_of_left_aisle", frozenset()),
        ("bottom_of_left_aisle", "top_of_right_aisle", frozenset()),
        ("bottom_of_right_aisle", "top_of_left_aisle", frozenset()),
        ("top_of_left_aisle", "bottom_of_left_aisle", frozenset({"left"})),
    ]
    first = [
        routing.plan_route(
            world=store,
            start=_xy(store, a),
            goal=_xy(store, b),
            inflation_m=INFLATION_M,
            avoid_aisles=avoid,
        )
        for a, b, avoid in legs
    ]
    again = [
        routing.plan_route(
            world=store,
            start=_xy(store, a),
            goal=_xy(store, b),
            inflation_m=INFLATION_M,
            avoid_aisles=avoid,
        )
        for a, b, avoid in legs
    ]
    assert again == first
    fresh = load_world("senft2020_store")  # nothing remembered
    assert [
        routing.plan_route(
            world=fresh,
            start=_xy(fresh, a),
            goal=_xy(fresh, b),
            inflation_m=INFLATION_M,
            avoid_aisles=avoid,
        )
        for a, b, avoid in legs
    ] == first
    # a route round the closed left aisle goes by the right one
    round_route = first[3]
    right = store.aisle("right")
    assert any(abs(right.to_frame(*p)[1]) < 0.2 for p in round_route[1:-1])


def test_the_controller_builds_the_routing_grid_before_the_first_goal(
    store: World, monkeypatch: pytest.MonkeyPatch
) -> None:
    controller = Controller(world=store, params=PARAMS, condition=Condition())

    def no_distance_field(self: OccupancyGrid) -> np.ndarray:
        raise AssertionError("the first goal computed the map's distance field")

    monkeypatch.setattr(OccupancyGrid, "distance_field_m", no_distance_field)
    route = controller.set_goal(
        start=store.place("bottom_of_right_aisle").pose,
        goal=store.place("top_of_left_aisle").pose,
    )
    assert route[0] == _xy(store, "bottom_of_right_aisle")
    assert route[-1] == _xy(store, "top_of_left_aisle")


def test_no_route_is_an_error_that_says_so(store: World) -> None:
    with pytest.raises(ValueError, match="no route|no free space"):
        # an inflation wider than any aisle or corridor leaves no way between the aisle ends
        routing.plan_route(
            world=store,
            start=_xy(store, "top_of_left_aisle"),
            goal=_xy(store, "bottom_of_right_aisle"),
            inflation_m=5.0,
        )


FIT_M = PARAMS.body.footprint_radius_m + PARAMS.planner.wall_clearance_m


def test_the_distance_field_counts_the_outer_walls(store: World) -> None:
    # regression (issue 21): the grid ends at the store's boundary, and without a closed
    # border its corner cell read 1.78 m from any wall. Oracle: the exact distance from each
    # cell centre to the map's wall segments (the field measures to occupied cell centres,
    # half a cell inside a wall; the grid's staircase adds at most another cell)
    field = routing.bordered_distance_field_m(store)
    grid = store.grid
    rng = random.Random(4)
    rows, cols = field.shape
    cells = [(0, 0), (rows - 1, cols - 1), (0, cols - 1), (rows - 1, 0)]
    cells += [(rng.randrange(rows), rng.randrange(cols)) for _ in range(300)]
    for row, col in cells:
        if grid.occupied[row, col]:
            continue
        x, y = grid.centre_of(row, col)
        exact = store.wall_distance(x, y)
        assert abs(field[row, col] - (exact + grid.resolution_m / 2)) <= grid.resolution_m, (
            row,
            col,
        )


def _two_aisle_store(left_m: float, right_m: float) -> World:
    from study_app.robot.sim.scenario import store_with_aisle_width
    from study_app.robot.world import WorldSpec

    spec = store_with_aisle_width(0.95).spec.model_dump()
    block, total = 2.0, 2 * 0.95 + 2.0
    # the central shelf between a left aisle left_m wide and a right one right_m wide
    spec["name"] = f"aisles_{round(left_m * 100)}_{round(right_m * 100)}"
    spec["boundary"]["points"] = [
        [0.0, 0.0],
        [left_m + block + right_m, 0.0],
        [left_m + block + right_m, 9.0],
        [0.0, 9.0],
    ]
    spec["shelves"][0]["points"] = [
        [left_m, 1.5],
        [left_m + block, 1.5],
        [left_m + block, 7.5],
        [left_m, 7.5],
    ]
    right_x = left_m + block + right_m / 2
    spec["aisles"] = [
        {"name": "left", "top": [left_m / 2, 7.5], "bottom": [left_m / 2, 1.5], "width_m": left_m},
        {"name": "right", "top": [right_x, 7.5], "bottom": [right_x, 1.5], "width_m": right_m},
    ]
    for name, x in (("left", left_m / 2), ("right", right_x)):
        spec["places"][f"top_of_{name}_aisle"]["x_m"] = x
        spec["places"][f"bottom_of_{name}_aisle"]["x_m"] = x
    assert total > 0
    return World(WorldSpec.model_validate(spec))


@pytest.mark.parametrize("width_m", [0.60, 0.62, 0.66, 0.70, 0.80])
def test_a_narrow_aisle_has_a_route_on_its_centre_line_if_the_robot_fits(width_m) -> None:
    # both aisles of the store width_m wide, each bounded by an outer wall: with the border
    # closed they are narrower than twice the inflation; the centre line is open where the
    # footprint and the planner's wall clearance fit (0.31 m each side), else no route
    from study_app.robot.sim.scenario import store_with_aisle_width

    world = store_with_aisle_width(width_m)
    top, bottom = _xy(world, "top_of_left_aisle"), _xy(world, "bottom_of_left_aisle")
    fits = width_m / 2 >= FIT_M
    for avoid in (frozenset(), frozenset({"left"})):
        if not fits:
            with pytest.raises(ValueError, match="no route"):
                routing.plan_route(
                    world=world,
                    start=top,
                    goal=bottom,
                    inflation_m=INFLATION_M,
                    fit_m=FIT_M,
                    avoid_aisles=avoid,
                )
            continue
        route = routing.plan_route(
            world=world,
            start=top,
            goal=bottom,
            inflation_m=INFLATION_M,
            fit_m=FIT_M,
            avoid_aisles=avoid,
        )
        # every leg keeps the footprint and its clearance off every wall (exact distances)
        for a, b in zip(route, route[1:], strict=False):
            n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / 0.02))
            for k in range(n + 1):
                x = a[0] + (b[0] - a[0]) * k / n
                y = a[1] + (b[1] - a[1]) * k / n
                assert world.wall_distance(x, y) >= FIT_M - 1e-6, (width_m, avoid, x, y)
        if not avoid:
            assert route == [top, bottom]  # straight down the centre line


def test_a_loop_whose_other_aisle_is_too_narrow_has_no_way_round() -> None:
    world = _two_aisle_store(0.95, 0.58)
    top, bottom = _xy(world, "top_of_left_aisle"), _xy(world, "bottom_of_left_aisle")
    assert routing.plan_route(
        world=world, start=top, goal=bottom, inflation_m=INFLATION_M, fit_m=FIT_M
    ) == [top, bottom]
    with pytest.raises(ValueError, match="no route"):
        routing.plan_route(
            world=world,
            start=top,
            goal=bottom,
            inflation_m=INFLATION_M,
            fit_m=FIT_M,
            avoid_aisles=frozenset({"left"}),
        )
    # a right aisle the robot fits: the way round goes down its centre line
    wide = _two_aisle_store(0.95, 0.70)
    route = routing.plan_route(
        world=wide,
        start=top,
        goal=bottom,
        inflation_m=INFLATION_M,
        fit_m=FIT_M,
        avoid_aisles=frozenset({"left"}),
    )
    right_x = 0.95 + 2.0 + 0.35
    assert any(abs(x - right_x) < 1e-6 and y < 3.0 for x, y in route)
