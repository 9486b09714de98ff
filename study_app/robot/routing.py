"""Free-navigation routes through the store: A* on the inflated occupancy grid.

The planner's free-navigation mode drives straight at its current goal (paper Sec. 4.3); in
a store that goal must be reachable in a straight line, so a route to a named place is a
short list of waypoints: A* over the 5 cm grid (8-connected) with the walls inflated by the
footprint radius plus a margin, then shortened by keeping only the waypoints that break the
line of sight.

The distance field counts the store's outer walls: the grid ends at the boundary, so it is
padded with a closed border first (without it a corner cell read 1.78 m from any wall, and
routes cut along the outer walls closer than the inflation). An aisle narrower than twice
the inflation (a 0.60-0.70 m aisle beside an outer wall) would then have no route at all;
its centre line is opened explicitly where the footprint still fits (``fit_m``: the
footprint's radius and the planner's wall clearance), so a route through it follows the
centre line, and an aisle too narrow for even that has none (the robot takes the other way
or is told there is no route, instead of stalling at a wall).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from study_app.robot.world import Point, World

# A* moves on the 8-connected grid: (row step, column step, cost in cells)
_MOVES = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0)] + [
    (dr, dc, math.sqrt(2.0)) for dr in (-1, 1) for dc in (-1, 1)
]


class NoRouteError(ValueError):
    """The map leaves the robot's footprint no way from the start to the goal (or no free
    space at all): a fact about the map and the robot, not a bad argument."""


@dataclass(frozen=True)
class _RouteGrid:
    """One free mask of a world (an inflation, some aisles closed) and A*'s view of it.

    Built once per world and key, then shared by every plan (the map does not change): the
    mask padded with a closed border and flattened, so a neighbour is one index offset and
    needs no bounds check; each padded index's row and column; the free cells, for joining a
    start or goal that lies in the inflated zone.
    """

    mask: np.ndarray  # (rows, cols), True = free
    free: list[bool]  # padded flat mask: (rows + 2) x (cols + 2), border closed
    row_of: list[int]  # row of the mask of each padded index (-1 on the border)
    col_of: list[int]
    width: int  # cols + 2
    moves: tuple[tuple[int, float], ...]  # padded flat offset and cost of each move
    free_rows: np.ndarray
    free_cols: np.ndarray
    # A*'s answers by (start cell, goal cell): a study drives the same few legs again and again
    chains: dict[tuple[int, int], list[tuple[int, int]] | None]

    @classmethod
    def of(cls, mask: np.ndarray) -> _RouteGrid:
        rows, cols = mask.shape
        padded = np.zeros((rows + 2, cols + 2), dtype=bool)
        padded[1:-1, 1:-1] = mask
        pad_rows, pad_cols = np.indices(padded.shape)
        width = cols + 2
        free_rows, free_cols = np.nonzero(mask)
        return cls(
            mask=mask,
            free=padded.ravel().tolist(),
            row_of=(pad_rows - 1).ravel().tolist(),
            col_of=(pad_cols - 1).ravel().tolist(),
            width=width,
            moves=tuple((dr * width + dc, step) for dr, dc, step in _MOVES),
            free_rows=free_rows,
            free_cols=free_cols,
            chains={},
        )

    def index(self, row: int, col: int) -> int:
        return (row + 1) * self.width + col + 1


_AISLE_END_M = 0.4  # a route through an aisle runs from this far before it to this far after


def prepare_routes(world: World, *, inflation_m: float, fit_m: float | None = None) -> None:
    """Build what routing needs of ``world`` now (the distance field, the free grid), so the
    first plan does not pay for it inside a control tick or a command handler. Idempotent;
    the grids with aisles closed are built on first use (a few milliseconds)."""
    _route_grid(world, inflation_m, fit_m=fit_m)


def _route_grid(
    world: World,
    inflation_m: float,
    avoid_aisles: frozenset[str] = frozenset(),
    *,
    fit_m: float | None = None,
) -> _RouteGrid:
    cache = world.__dict__.setdefault("_route_grids", {})
    key = (round(inflation_m, 4), _fit_key(inflation_m, fit_m), avoid_aisles)
    if key not in cache:
        cache[key] = _RouteGrid.of(_free_mask(world, inflation_m, avoid_aisles, fit_m=fit_m))
    grid: _RouteGrid = cache[key]
    return grid


def _fit_key(inflation_m: float, fit_m: float | None) -> float:
    return round(inflation_m if fit_m is None else min(fit_m, inflation_m), 4)


def bordered_distance_field_m(world: World) -> np.ndarray:
    """Distance from every cell centre to the nearest occupied cell centre, in metres,
    with everything beyond the grid's edge occupied (the store's outer walls)."""
    from scipy.ndimage import distance_transform_edt

    cache = world.__dict__.setdefault("_route_masks", {})
    distance = cache.get("distance_field")
    if distance is None:
        grid = world.grid
        occupied = np.pad(grid.occupied, 1, constant_values=True)
        field = np.asarray(distance_transform_edt(~occupied)) * grid.resolution_m
        distance = cache["distance_field"] = field[1:-1, 1:-1]
    result: np.ndarray = distance
    return result


def _aisle_frames(world: World, name: str, shape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """(along, lateral) of every cell centre in the named aisle's frame
    (``Aisle.to_frame`` on all cells at once, the same arithmetic)."""
    grid = world.grid
    rows, cols = shape
    xs = grid.origin_x_m + (np.arange(cols) + 0.5) * grid.resolution_m
    ys = grid.origin_y_m + (np.arange(rows) + 0.5) * grid.resolution_m
    gx, gy = np.meshgrid(xs, ys)
    aisle = world.aisle(name)
    ux, uy = aisle.direction
    dx, dy = gx - aisle.top[0], gy - aisle.top[1]
    return dx * ux + dy * uy, -dx * uy + dy * ux


def _centre_line_fits(world: World, name: str, fit_m: float) -> bool:
    """Does the aisle's centre line, from ``_AISLE_END_M`` before it to as far after, keep
    ``fit_m`` from every wall? Exact wall distances every 2.5 cm (the grid's cells would
    misjudge an aisle by up to half a cell)."""
    aisle = world.aisle(name)
    span_m = aisle.length_m + 2 * _AISLE_END_M
    steps = max(1, math.ceil(span_m / 0.025))
    return all(
        world.wall_distance(*aisle.from_frame(-_AISLE_END_M + span_m * k / steps, 0.0)) >= fit_m
        for k in range(steps + 1)
    )


def _free_mask(
    world: World,
    inflation_m: float,
    avoid_aisles: frozenset[str] = frozenset(),
    *,
    fit_m: float | None = None,
) -> np.ndarray:
    cache = world.__dict__.setdefault("_route_masks", {})
    key = (round(inflation_m, 4), _fit_key(inflation_m, fit_m), avoid_aisles)
    if key not in cache:
        half_cell = world.grid.resolution_m * 0.5
        mask = bordered_distance_field_m(world) >= inflation_m + half_cell
        fit = inflation_m if fit_m is None else min(fit_m, inflation_m)
        for name in world.aisle_names:
            aisle = world.aisle(name)
            s, lateral = _aisle_frames(world, name, mask.shape)
            if name in avoid_aisles:
                # close the aisle's middle part (its ends stay open to reach places there)
                mask = mask & ~(
                    (s >= 0.5) & (s <= aisle.length_m - 0.5) & (np.abs(lateral) <= aisle.width_m)
                )
            elif fit < inflation_m and _centre_line_fits(world, name, fit):
                # open its centre line, a cell either side of it
                band = (
                    (np.abs(lateral) <= world.grid.resolution_m)
                    & (s >= -_AISLE_END_M - 2 * half_cell)
                    & (s <= aisle.length_m + _AISLE_END_M + 2 * half_cell)
                )
                mask = mask | band
        cache[key] = mask
    result: np.ndarray = cache[key]
    return result


# below this many samples a line is checked point by point (stopping at the first closed
# cell); above, all its samples at once with numpy (a long line costs as much as a short one)
_VECTOR_LINE_SAMPLES = 24


def _line_is_free(mask: np.ndarray, world: World, a: Point, b: Point) -> bool:
    """Is the straight line a -> b free? Sampled every half cell, both ends included."""
    grid = world.grid
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    steps = max(2, int(length / (grid.resolution_m * 0.5)) + 1)
    rows, cols = mask.shape
    if steps < _VECTOR_LINE_SAMPLES:
        for i in range(steps + 1):
            t = i / steps
            row, col = grid.cell_of(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
            if not (0 <= row < rows and 0 <= col < cols) or not mask[row, col]:
                return False
        return True
    # the same samples and the same arithmetic as the loop above, as arrays
    t_all = np.arange(steps + 1) / steps
    r = np.floor((a[1] + t_all * (b[1] - a[1]) - grid.origin_y_m) / grid.resolution_m)
    c = np.floor((a[0] + t_all * (b[0] - a[0]) - grid.origin_x_m) / grid.resolution_m)
    r_i, c_i = r.astype(np.int64), c.astype(np.int64)
    if r_i.min() < 0 or r_i.max() >= rows or c_i.min() < 0 or c_i.max() >= cols:
        return False
    return bool(mask[r_i, c_i].all())


def _lines_free_at(
    mask: np.ndarray, world: World, a: Point, ends: list[Point], *, stride: int
) -> np.ndarray:
    """For each end b: are the samples of the line a -> b that ``_line_is_free`` takes at
    every ``stride``-th step (and at b) all free? Necessary for the line to be free; with
    ``stride=1`` the same answer as ``_line_is_free``. All lines in one numpy pass."""
    grid = world.grid
    dx = np.array([b[0] - a[0] for b in ends], dtype=float)
    dy = np.array([b[1] - a[1] for b in ends], dtype=float)
    lengths = [math.hypot(b[0] - a[0], b[1] - a[1]) for b in ends]
    steps = np.array([max(2, int(n / (grid.resolution_m * 0.5)) + 1) for n in lengths])
    counts = steps // stride + 1 + (steps % stride != 0)  # k = 0, stride, 2 stride, ..., steps
    line = np.repeat(np.arange(len(ends)), counts)
    first = np.cumsum(counts) - counts
    k = np.minimum((np.arange(int(counts.sum())) - first[line]) * stride, steps[line])
    t = k / steps[line]
    rows = np.floor((a[1] + t * dy[line] - grid.origin_y_m) / grid.resolution_m).astype(np.int64)
    cols = np.floor((a[0] + t * dx[line] - grid.origin_x_m) / grid.resolution_m).astype(np.int64)
    n_rows, n_cols = mask.shape
    ok = (rows >= 0) & (rows < n_rows) & (cols >= 0) & (cols < n_cols)
    ok[ok] = mask[rows[ok], cols[ok]]
    free: np.ndarray = np.bincount(line[~ok], minlength=len(ends)) == 0
    return free


def _nearest_free_cell(grid: _RouteGrid, row: int, col: int) -> tuple[int, int] | None:
    free_rows, free_cols = grid.free_rows, grid.free_cols
    if free_rows.size == 0:
        return None
    k = int(np.argmin((free_rows - row) ** 2 + (free_cols - col) ** 2))
    return int(free_rows[k]), int(free_cols[k])


def plan_route(
    *,
    world: World,
    start: Point,
    goal: Point,
    inflation_m: float,
    avoid_aisles: frozenset[str] = frozenset(),
    fit_m: float | None = None,
) -> list[Point]:
    """Waypoints from ``start`` to ``goal`` (both included) keeping ``inflation_m`` to walls
    (the outer walls too), and ``fit_m`` on an aisle's centre line (``None``: ``inflation_m``).

    Where the route runs through an aisle it follows the aisle's centre line, from one end to
    the other (0.4 m beyond each end), as a shop robot should: a straight line cut across a
    95 cm aisle would look like drifting. A start or goal inside the inflated zone (e.g. a
    place close to a shelf) is joined to the nearest free cell.

    Raises
    ------
    ValueError
        When no route exists.

    ``avoid_aisles`` closes those aisles (their middle part): the way round when one is
    blocked.
    """
    raw = _grid_route(
        world=world,
        start=start,
        goal=goal,
        inflation_m=inflation_m,
        avoid=avoid_aisles,
        fit_m=fit_m,
    )
    keys = [start]
    for aisle_name, entry_top in _aisles_crossed(world, raw):
        aisle = world.aisle(aisle_name)
        ends = [
            aisle.from_frame(-_AISLE_END_M, 0.0),
            aisle.from_frame(aisle.length_m + _AISLE_END_M, 0.0),
        ]
        if not entry_top:
            ends.reverse()
        for point in ends:
            if math.hypot(point[0] - keys[-1][0], point[1] - keys[-1][1]) > 0.05:
                keys.append(point)
    if math.hypot(goal[0] - keys[-1][0], goal[1] - keys[-1][1]) > 0.05 or len(keys) == 1:
        keys.append(goal)
    else:
        keys[-1] = goal
    if len(keys) == 2:
        return raw
    mask = _free_mask(world, inflation_m, avoid_aisles, fit_m=fit_m)
    route = [keys[0]]
    for a, b in zip(keys, keys[1:], strict=False):
        if _line_is_free(mask, world, a, b):
            route.append(b)
        else:
            route.extend(
                _grid_route(
                    world=world,
                    start=a,
                    goal=b,
                    inflation_m=inflation_m,
                    avoid=avoid_aisles,
                    fit_m=fit_m,
                )[1:]
            )
    return route


def _aisles_crossed(world: World, route: list[Point]) -> list[tuple[str, bool]]:
    """Aisles a route runs through from end to end, in order; True if entered at the top."""
    crossed: list[tuple[str, bool]] = []
    samples: list[Point] = []
    for a, b in zip(route, route[1:], strict=False):
        steps = max(1, int(math.hypot(b[0] - a[0], b[1] - a[1]) / 0.1))
        samples.extend(
            (a[0] + (b[0] - a[0]) * k / steps, a[1] + (b[1] - a[1]) * k / steps)
            for k in range(steps)
        )
    samples.append(route[-1])
    for name in world.aisle_names:
        aisle = world.aisle(name)
        inside = [
            s
            for s, lateral in (aisle.to_frame(*p) for p in samples)
            if 0.0 <= s <= aisle.length_m and abs(lateral) <= aisle.width_m / 2
        ]
        if inside and max(inside) - min(inside) > 0.8 * aisle.length_m:
            first_index = next(
                i
                for i, p in enumerate(samples)
                if 0.0 <= aisle.to_frame(*p)[0] <= aisle.length_m
                and abs(aisle.to_frame(*p)[1]) <= aisle.width_m / 2
            )
            crossed.append((name, aisle.to_frame(*samples[first_index])[0] < aisle.length_m / 2))
    crossed.sort(key=lambda item: _first_visit(world, samples, item[0]))
    return crossed


def _first_visit(world: World, samples: list[Point], name: str) -> int:
    aisle = world.aisle(name)
    for i, p in enumerate(samples):
        s, lateral = aisle.to_frame(*p)
        if 0.0 <= s <= aisle.length_m and abs(lateral) <= aisle.width_m / 2:
            return i
    return len(samples)


def _grid_route(
    *,
    world: World,
    start: Point,
    goal: Point,
    inflation_m: float,
    avoid: frozenset[str] = frozenset(),
    fit_m: float | None = None,
) -> list[Point]:
    route_grid = _route_grid(world, inflation_m, avoid, fit_m=fit_m)
    mask = route_grid.mask
    if _line_is_free(mask, world, start, goal):
        return [start, goal]
    grid = world.grid
    rows, cols = mask.shape
    cells = []
    for point in (start, goal):
        row, col = grid.cell_of(*point)
        if not (0 <= row < rows and 0 <= col < cols and mask[row, col]):
            nearest = _nearest_free_cell(route_grid, row, col)
            if nearest is None:
                raise NoRouteError(f"no free space in map {world.name!r} for a route")
            row, col = nearest
        cells.append((row, col))
    (sr, sc), (gr, gc) = cells
    chain = _cached_astar(route_grid, (sr, sc), (gr, gc))
    if chain is None:
        raise NoRouteError(f"no route from {start} to {goal} in map {world.name!r}")
    points = [start] + [grid.centre_of(r, c) for r, c in chain] + [goal]
    # keep only the waypoints that break the line of sight: from each kept point the furthest
    # one in sight. Every candidate's line is first checked on every 8th of its samples, all
    # lines in one pass (a closed sample there closes the line); only the furthest lines that
    # pass are then checked on all their samples - the answer of checking each in full
    route = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = i + 1
        if len(points) - 1 > i + 1:
            ends = points[i + 2 :]
            maybe = np.flatnonzero(_lines_free_at(mask, world, points[i], ends, stride=8))
            for k in maybe[::-1]:
                if _line_is_free(mask, world, points[i], ends[int(k)]):
                    j = i + 2 + int(k)
                    break
        route.append(points[j])
        i = j
    return route


_MAX_CACHED_CHAINS = 1024


def _cached_astar(
    grid: _RouteGrid, start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]] | None:
    key = (grid.index(*start), grid.index(*goal))
    if key not in grid.chains:
        if len(grid.chains) >= _MAX_CACHED_CHAINS:
            grid.chains.clear()
        grid.chains[key] = _astar(grid, start, goal)
    chain = grid.chains[key]
    return None if chain is None else list(chain)


def _astar(
    grid: _RouteGrid, start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]] | None:
    """Cells of the cheapest 8-connected path (both ends included), None if there is none.

    Frontier entries are (f, g, index) with the index growing with (row, col), so ties break
    as they would on (f, g, row, col)."""
    (sr, sc), (gr, gc) = start, goal
    free, row_of, col_of, moves = grid.free, grid.row_of, grid.col_of, grid.moves
    source, target = grid.index(sr, sc), grid.index(gr, gc)
    inf = math.inf
    g_cost = [inf] * len(free)
    g_cost[source] = 0.0
    parent = [-1] * len(free)
    closed = bytearray(len(free))
    frontier = [(math.hypot(gr - sr, gc - sc), 0.0, source)]
    hypot, push, pop = math.hypot, heapq.heappush, heapq.heappop
    while frontier:
        _, cost, here = pop(frontier)
        if closed[here]:
            continue
        if here == target:
            break
        closed[here] = 1
        for offset, step in moves:
            there = here + offset
            if not free[there]:
                continue
            new_cost = cost + step
            if new_cost < g_cost[there]:
                g_cost[there] = new_cost
                parent[there] = here
                push(
                    frontier,
                    (new_cost + hypot(gr - row_of[there], gc - col_of[there]), new_cost, there),
                )
    else:
        return None
    if parent[target] < 0 and target != source:
        return None
    chain = [target]
    while chain[-1] != source:
        chain.append(parent[chain[-1]])
    chain.reverse()
    return [(row_of[n], col_of[n]) for n in chain]
