"""Free-navigation routes through the store: A* on the inflated occupancy grid.

The planner's free-navigation mode drives straight at its current goal (paper Sec. 4.3); in
a store that goal must be reachable in a straight line, so a route to a named place is a
short list of waypoints: A* over the 5 cm grid (8-connected) with the walls inflated by the
footprint radius plus a margin, then shortened by keeping only the waypoints that break the
line of sight.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from study_app.robot.world import Point, World


def _free_mask(
    world: World, inflation_m: float, avoid_aisles: frozenset[str] = frozenset()
) -> np.ndarray:
    cache = world.__dict__.setdefault("_route_masks", {})
    key = (round(inflation_m, 4), avoid_aisles)
    if key not in cache:
        distance = world.grid.distance_field_m()
        mask = distance >= inflation_m + world.grid.resolution_m * 0.5
        if avoid_aisles:
            mask = mask.copy()
            grid = world.grid
            rows, cols = mask.shape
            for name in avoid_aisles:
                aisle = world.aisle(name)
                # close the aisle's middle part (its ends stay open to reach places there)
                for row in range(rows):
                    for col in range(cols):
                        if not mask[row, col]:
                            continue
                        s, lateral = aisle.to_frame(*grid.centre_of(row, col))
                        if 0.5 <= s <= aisle.length_m - 0.5 and abs(lateral) <= aisle.width_m:
                            mask[row, col] = False
        cache[key] = mask
    return cache[key]


def _line_is_free(mask: np.ndarray, world: World, a: Point, b: Point) -> bool:
    grid = world.grid
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    steps = max(2, int(length / (grid.resolution_m * 0.5)) + 1)
    rows, cols = mask.shape
    for i in range(steps + 1):
        t = i / steps
        row, col = grid.cell_of(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        if not (0 <= row < rows and 0 <= col < cols) or not mask[row, col]:
            return False
    return True


def _nearest_free_cell(mask: np.ndarray, row: int, col: int) -> tuple[int, int] | None:
    free_rows, free_cols = np.nonzero(mask)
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
) -> list[Point]:
    """Waypoints from ``start`` to ``goal`` (both included) keeping ``inflation_m`` to walls.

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
        world=world, start=start, goal=goal, inflation_m=inflation_m, avoid=avoid_aisles
    )
    keys = [start]
    for aisle_name, entry_top in _aisles_crossed(world, raw):
        aisle = world.aisle(aisle_name)
        ends = [aisle.from_frame(-0.4, 0.0), aisle.from_frame(aisle.length_m + 0.4, 0.0)]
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
    mask = _free_mask(world, inflation_m, avoid_aisles)
    route = [keys[0]]
    for a, b in zip(keys, keys[1:], strict=False):
        if _line_is_free(mask, world, a, b):
            route.append(b)
        else:
            route.extend(
                _grid_route(
                    world=world, start=a, goal=b, inflation_m=inflation_m, avoid=avoid_aisles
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
) -> list[Point]:
    mask = _free_mask(world, inflation_m, avoid)
    if _line_is_free(mask, world, start, goal):
        return [start, goal]
    grid = world.grid
    rows, cols = mask.shape
    cells = []
    for point in (start, goal):
        row, col = grid.cell_of(*point)
        if not (0 <= row < rows and 0 <= col < cols and mask[row, col]):
            nearest = _nearest_free_cell(mask, row, col)
            if nearest is None:
                raise ValueError(f"no free space in map {world.name!r} for a route")
            row, col = nearest
        cells.append((row, col))
    (sr, sc), (gr, gc) = cells
    moves = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0)] + [
        (dr, dc, math.sqrt(2.0)) for dr in (-1, 1) for dc in (-1, 1)
    ]
    g_cost = {(sr, sc): 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    frontier = [(math.hypot(gr - sr, gc - sc), 0.0, sr, sc)]
    closed = set()
    while frontier:
        _, cost, r, c = heapq.heappop(frontier)
        if (r, c) in closed:
            continue
        if (r, c) == (gr, gc):
            break
        closed.add((r, c))
        for dr, dc, step in moves:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or not mask[nr, nc]:
                continue
            new_cost = cost + step
            if new_cost < g_cost.get((nr, nc), math.inf):
                g_cost[(nr, nc)] = new_cost
                parent[(nr, nc)] = (r, c)
                heapq.heappush(
                    frontier, (new_cost + math.hypot(gr - nr, gc - nc), new_cost, nr, nc)
                )
    else:
        raise ValueError(f"no route from {start} to {goal} in map {world.name!r}")
    if (gr, gc) not in parent and (gr, gc) != (sr, sc):
        raise ValueError(f"no route from {start} to {goal} in map {world.name!r}")
    chain = [(gr, gc)]
    while chain[-1] != (sr, sc):
        chain.append(parent[chain[-1]])
    chain.reverse()
    points = [start] + [grid.centre_of(r, c) for r, c in chain] + [goal]
    # keep only the waypoints that break the line of sight
    route = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not _line_is_free(mask, world, points[i], points[j]):
            j -= 1
        route.append(points[j])
        i = j
    return route
