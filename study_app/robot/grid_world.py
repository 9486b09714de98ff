"""A world from a lab's own map: a ROS map_server occupancy grid plus an aisles file.

The aisles file is a small TOML beside the map (``docs/maps.md``)::

    name = "our_lab_store"
    occupancy_map = "lab_store.yaml"     # the map_server YAML, relative to this file

    [[aisles]]
    name = "left"
    top = [0.475, 7.5]                   # centre line, from where the robot waits ...
    bottom = [0.475, 1.5]                # ... to the far end
    width_m = 0.95

    [places.top_of_left_aisle]           # where the robot waits (kind "robot") ...
    x_m = 0.475
    y_m = 7.9
    heading_deg = -90.0
    kind = "robot"
    [places.bottom_of_left_aisle]        # ... and its goal at the far end
    ...

The walls are the edges between free and not-free cells (unknown counts as a wall), so the
simulator's LiDAR, the particle filter, the routing and the metrics all see the map as the
lab's SLAM saw the store.
"""

from __future__ import annotations

import tomllib
from functools import cached_property
from pathlib import Path

import numpy as np
from pydantic import Field, ValidationError

from study_app.robot.map_server import MapServerMap, read_map_server_yaml
from study_app.robot.world import (
    AisleSpec,
    CorridorSpec,
    OccupancyGrid,
    PlaceSpec,
    PolygonSpec,
    Segment,
    World,
    WorldSpec,
    _check_geometry,
    _format_validation_error,
    _Spec,
)


class AislesFileSpec(_Spec):
    """The validated content of an aisles file: what the study uses of a lab's map."""

    name: str = Field(min_length=1)
    description: str = ""
    occupancy_map: str = Field(min_length=1, description="map_server YAML, relative to this file")
    aisles: tuple[AisleSpec, ...] = Field(min_length=1)
    corridors: tuple[CorridorSpec, ...] = ()
    places: dict[str, PlaceSpec] = Field(default_factory=dict)


class GridWorld(World):
    """A :class:`World` whose walls and free space come from an occupancy grid."""

    is_grid_map = True

    def __init__(self, spec: WorldSpec, occupancy: MapServerMap) -> None:
        self.occupancy = occupancy
        super().__init__(spec)

    def _wall_segments(self) -> tuple[Segment, ...]:
        return wall_segments(self.occupancy.free, self._grid_origin(), self.occupancy.resolution_m)

    def _grid_origin(self) -> tuple[float, float]:
        return (self.occupancy.origin_x_m, self.occupancy.origin_y_m)

    def free_mask(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Free cells of the map; anything outside it is not free."""
        m = self.occupancy
        rows, cols = m.free.shape
        c = np.floor((np.asarray(xs) - m.origin_x_m) / m.resolution_m).astype(np.intp)
        r = np.floor((np.asarray(ys) - m.origin_y_m) / m.resolution_m).astype(np.intp)
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        out = np.zeros(np.shape(xs), dtype=bool)
        out[inside] = m.free[r[inside], c[inside]]
        return out

    @cached_property
    def grid(self) -> OccupancyGrid:
        """The map's own cells (its resolution, not ``grid_resolution_m`` resampled)."""
        return self.occupancy.occupancy_grid()

    @property
    def polygons(self) -> tuple[PolygonSpec, ...]:
        """The map's extent, then its not-free cells merged into rectangles (for drawing)."""
        return self._drawn_cells

    @cached_property
    def _drawn_cells(self) -> tuple[PolygonSpec, ...]:
        x0, y0, x1, y1 = self.bounds
        extent = PolygonSpec(name="map extent", points=((x0, y0), (x1, y0), (x1, y1), (x0, y1)))
        res = self.occupancy.resolution_m
        ox, oy = self._grid_origin()
        rects = [
            PolygonSpec(
                name="occupied",
                points=(
                    (ox + c0 * res, oy + r0 * res),
                    (ox + c1 * res, oy + r0 * res),
                    (ox + c1 * res, oy + r1 * res),
                    (ox + c0 * res, oy + r1 * res),
                ),
            )
            for r0, r1, c0, c1 in _rectangles(~self.occupancy.free)
        ]
        return (extent, *rects)


def wall_segments(
    free: np.ndarray, origin: tuple[float, float], resolution_m: float
) -> tuple[Segment, ...]:
    """The edges between free and not-free cells (outside the grid is not free), runs along
    a row or a column merged into one segment."""
    ox, oy = origin
    rows, cols = free.shape
    padded = np.zeros((rows + 2, cols + 2), dtype=bool)
    padded[1:-1, 1:-1] = free
    segments: list[Segment] = []
    # horizontal edges at y = oy + k * res, k = 0..rows: between padded rows k and k+1
    horizontal = padded[:-1, 1:-1] != padded[1:, 1:-1]
    for k in range(rows + 1):
        y = oy + k * resolution_m
        for c0, c1 in _runs(horizontal[k]):
            segments.append(Segment(ox + c0 * resolution_m, y, ox + c1 * resolution_m, y))
    vertical = padded[1:-1, :-1] != padded[1:-1, 1:]
    for k in range(cols + 1):
        x = ox + k * resolution_m
        for r0, r1 in _runs(vertical[:, k]):
            segments.append(Segment(x, oy + r0 * resolution_m, x, oy + r1 * resolution_m))
    return tuple(segments)


def _runs(line: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of every run of True."""
    edges = np.diff(np.concatenate(([0], line.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _rectangles(cells: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the True cells with rectangles (row0, row1, col0, col1; ends exclusive): runs
    along each row, merged with the identical run of the rows above."""
    open_runs: dict[tuple[int, int], int] = {}
    done: list[tuple[int, int, int, int]] = []
    for r in range(cells.shape[0] + 1):
        runs = set(_runs(cells[r])) if r < cells.shape[0] else set()
        for run in list(open_runs):
            if run not in runs:
                done.append((open_runs.pop(run), r, run[0], run[1]))
        for run in runs:
            open_runs.setdefault(run, r)
    return done


def load_aisles_file(path: Path) -> tuple[AislesFileSpec, MapServerMap]:
    """Read an aisles file and the map_server map it names (errors name file and key)."""
    source = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"map file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"invalid map {source}: not valid TOML ({exc})") from None
    try:
        spec = AislesFileSpec.model_validate(data)
    except ValidationError as exc:
        raise ValueError(_format_validation_error(exc, source)) from None
    yaml_path = Path(spec.occupancy_map)
    if not yaml_path.is_absolute():
        yaml_path = path.parent / yaml_path
    return spec, read_map_server_yaml(yaml_path)


def grid_world(spec: AislesFileSpec, occupancy: MapServerMap) -> GridWorld:
    """The world of an aisles file over its map (not yet checked)."""
    width_m, height_m = occupancy.size_m
    x0, y0 = occupancy.origin_x_m, occupancy.origin_y_m
    world_spec = WorldSpec(
        name=spec.name,
        description=spec.description,
        grid_resolution_m=min(0.5, occupancy.resolution_m),
        boundary=PolygonSpec(
            name="map extent",
            points=(
                (x0, y0),
                (x0 + width_m, y0),
                (x0 + width_m, y0 + height_m),
                (x0, y0 + height_m),
            ),
        ),
        aisles=spec.aisles,
        corridors=spec.corridors,
        places=spec.places,
    )
    return GridWorld(world_spec, occupancy)


def load_grid_world(ref: str | Path) -> GridWorld:
    """Load an aisles file and its map; checked as a TOML map is (aisles, places).

    Raises
    ------
    ValueError
        Naming the file and key; ``study-app map check`` lists every problem at once.
    """
    path = Path(ref)
    spec, occupancy = load_aisles_file(path)
    world = grid_world(spec, occupancy)
    _check_geometry(world, str(path))
    return world
