"""The store as geometry: free-space boundary, shelves, aisles, named places, occupancy grid.

A world is described by a TOML map file (see ``maps/senft2020_store.toml``, the store of the
paper's Sec. 5.2.2 with the numbers of docs/paper.md §6) and validated into a frozen
:class:`WorldSpec`; :func:`load_world` turns it into a :class:`World` with wall segments, a
5 cm occupancy grid and the aisle frames the planner and the metrics work in.

Example
-------
>>> world = load_world("senft2020_store")
>>> world.aisle_names
('left', 'right')
>>> round(world.aisle("left").width_m, 2)
0.95
>>> world.place("top_of_left_aisle").pose.y_m
7.9
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from study_app.robot.types import Pose

Point = tuple[float, float]
# A wall segment's numbers, computed once per world for the hot loops (pedestrians, the safety
# layer, the metrics ask for wall gaps tens of thousands of times per simulated task):
# (x1, y1, x2, y2, dx, dy, length2, length, ux, uy) with (dx, dy) = (x2 - x1, y2 - y1),
# length2 = dx^2 + dy^2, length = hypot(dx, dy) (metres) and (ux, uy) = (dx, dy) / length
# (0, 0 for a degenerate segment).
SegmentData = tuple[float, float, float, float, float, float, float, float, float, float]


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class PolygonSpec(_Spec):
    """A simple polygon, vertices in metres (either winding)."""

    name: str = ""
    points: tuple[Point, ...] = Field(min_length=3)


class AisleSpec(_Spec):
    """A straight aisle: centre line from ``top`` (where the robot waits) to ``bottom``."""

    name: str = Field(min_length=1)
    top: Point
    bottom: Point
    width_m: float = Field(gt=0)
    description: str = ""


class CorridorSpec(_Spec):
    """A connecting corridor, for the record (crossings happen in aisles)."""

    name: str = Field(min_length=1)
    width_m: float = Field(gt=0)
    description: str = ""


class PlaceSpec(_Spec):
    """A named spot: where the robot waits, aisle ends, products."""

    x_m: float
    y_m: float
    heading_deg: float = 0.0
    kind: Literal["robot", "aisle_end", "product", "other"] = "other"
    description: str = ""


class WorldSpec(_Spec):
    """The validated content of a map file."""

    name: str = Field(min_length=1)
    description: str = ""
    grid_resolution_m: float = Field(0.05, gt=0, le=0.5)
    boundary: PolygonSpec
    shelves: tuple[PolygonSpec, ...] = ()
    aisles: tuple[AisleSpec, ...] = Field(min_length=1)
    corridors: tuple[CorridorSpec, ...] = ()
    places: dict[str, PlaceSpec] = Field(default_factory=dict)

    @field_validator("aisles")
    @classmethod
    def _unique_aisles(cls, aisles: tuple[AisleSpec, ...]) -> tuple[AisleSpec, ...]:
        names = [a.name for a in aisles]
        if len(set(names)) != len(names):
            raise ValueError(f"aisle names must be unique, got {names}")
        return aisles


@dataclass(frozen=True, slots=True)
class Segment:
    """A wall or shelf face from (x1, y1) to (x2, y2)."""

    x1_m: float
    y1_m: float
    x2_m: float
    y2_m: float

    def distance_to(self, x_m: float, y_m: float) -> float:
        """Distance from a point to the segment, in metres."""
        dx = self.x2_m - self.x1_m
        dy = self.y2_m - self.y1_m
        length2 = dx * dx + dy * dy
        t = 0.0 if length2 == 0.0 else ((x_m - self.x1_m) * dx + (y_m - self.y1_m) * dy) / length2
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        return math.hypot(x_m - (self.x1_m + t * dx), y_m - (self.y1_m + t * dy))

    def closest_point(self, x_m: float, y_m: float) -> Point:
        """The point of the segment nearest to (x, y)."""
        dx = self.x2_m - self.x1_m
        dy = self.y2_m - self.y1_m
        length2 = dx * dx + dy * dy
        t = 0.0 if length2 == 0.0 else ((x_m - self.x1_m) * dx + (y_m - self.y1_m) * dy) / length2
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        return (self.x1_m + t * dx, self.y1_m + t * dy)


@dataclass(frozen=True, slots=True)
class Place:
    """A named pose of the map."""

    name: str
    pose: Pose
    kind: str
    description: str


@dataclass(frozen=True, slots=True)
class Aisle:
    """A straight aisle and its frame.

    ``s`` runs along the centre line from ``top`` (s = 0) towards ``bottom`` (s = length);
    ``lateral`` is positive to the *left* of a robot travelling from top to bottom.
    """

    name: str
    top: Point
    bottom: Point
    width_m: float
    description: str
    length_m: float = field(init=False)
    direction: Point = field(init=False)
    left_normal: Point = field(init=False)
    heading_rad: float = field(init=False)

    def __post_init__(self) -> None:
        dx = self.bottom[0] - self.top[0]
        dy = self.bottom[1] - self.top[1]
        length = math.hypot(dx, dy)
        ux, uy = (dx / length, dy / length) if length > 0 else (1.0, 0.0)
        # cached geometry: the frame is used many times per control tick
        object.__setattr__(self, "length_m", length)
        object.__setattr__(self, "direction", (ux, uy))
        object.__setattr__(self, "left_normal", (-uy, ux))
        object.__setattr__(self, "heading_rad", math.atan2(uy, ux))

    def to_frame(self, x_m: float, y_m: float) -> Point:
        """World (x, y) -> aisle (s, lateral)."""
        ux, uy = self.direction
        dx = x_m - self.top[0]
        dy = y_m - self.top[1]
        return (dx * ux + dy * uy, -dx * uy + dy * ux)

    def from_frame(self, s_m: float, lateral_m: float) -> Point:
        """Aisle (s, lateral) -> world (x, y)."""
        ux, uy = self.direction
        return (self.top[0] + s_m * ux - lateral_m * uy, self.top[1] + s_m * uy + lateral_m * ux)


@dataclass(frozen=True)
class OccupancyGrid:
    """Occupied cells (shelves, walls, outside) of a regular grid.

    ``occupied[row, col]`` covers x in ``origin_x_m + col * resolution_m`` and y in
    ``origin_y_m + row * resolution_m`` (cell centres at +resolution/2).
    """

    resolution_m: float
    origin_x_m: float
    origin_y_m: float
    occupied: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.occupied.shape[0]), int(self.occupied.shape[1]))

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(row, col) of the cell containing a point (may be outside the grid)."""
        return (
            int(math.floor((y_m - self.origin_y_m) / self.resolution_m)),
            int(math.floor((x_m - self.origin_x_m) / self.resolution_m)),
        )

    def centre_of(self, row: int, col: int) -> Point:
        """World coordinates of a cell centre."""
        return (
            self.origin_x_m + (col + 0.5) * self.resolution_m,
            self.origin_y_m + (row + 0.5) * self.resolution_m,
        )

    def is_occupied(self, x_m: float, y_m: float) -> bool:
        """True for occupied cells and anything outside the grid."""
        row = math.floor((y_m - self.origin_y_m) / self.resolution_m)
        col = math.floor((x_m - self.origin_x_m) / self.resolution_m)
        rows, cols, cells = self._cells
        if not (0 <= row < rows and 0 <= col < cols):
            return True
        return cells[row * cols + col]

    @cached_property
    def _cells(self) -> tuple[int, int, tuple[bool, ...]]:
        """(rows, cols, row-major cells) as Python values: a cell lookup without numpy's
        per-call overhead (pedestrians look ahead cell by cell)."""
        rows, cols = self.shape
        return rows, cols, tuple(bool(v) for v in self.occupied.ravel())

    def distance_field_m(self) -> np.ndarray:
        """Distance from every cell centre to the nearest occupied cell, in metres."""
        from scipy.ndimage import distance_transform_edt

        return np.asarray(distance_transform_edt(~self.occupied)) * self.resolution_m


def _points_in_polygon(xs: np.ndarray, ys: np.ndarray, polygon: tuple[Point, ...]) -> np.ndarray:
    """Even-odd rule, vectorised over many points."""
    inside = np.zeros(xs.shape, dtype=bool)
    count = len(polygon)
    for i in range(count):
        x1, y1 = polygon[i]
        x2, y2 = polygon[(i + 1) % count]
        crosses = (y1 > ys) != (y2 > ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x1 + (ys - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (xs < x_at)
    return inside


def _point_in_polygon(x_m: float, y_m: float, polygon: tuple[Point, ...]) -> bool:
    return bool(_points_in_polygon(np.array([x_m]), np.array([y_m]), polygon)[0])


class World:
    """A loaded map: geometry queries for the planner, the pedestrians and the metrics.

    Build with :func:`load_world` (or ``World(spec)`` from an already validated spec).
    """

    _bucket_m = 0.5
    _bucket_reach_m = 1.5
    # True for a map read from an occupancy grid (study_app.robot.grid_world)
    is_grid_map = False

    def __init__(self, spec: WorldSpec) -> None:
        self.spec = spec
        self.segments: tuple[Segment, ...] = self._wall_segments()
        xs = [p[0] for p in spec.boundary.points]
        ys = [p[1] for p in spec.boundary.points]
        self.bounds: tuple[float, float, float, float] = (min(xs), min(ys), max(xs), max(ys))
        self._aisles = {
            a.name: Aisle(a.name, a.top, a.bottom, a.width_m, a.description) for a in spec.aisles
        }
        self._places = {
            name: Place(
                name,
                Pose(p.x_m, p.y_m, math.radians(p.heading_deg)),
                p.kind,
                p.description,
            )
            for name, p in spec.places.items()
        }
        self._buckets = self._build_buckets()
        data = {seg: _segment_data(seg) for seg in self.segments}
        self._all_segment_data: tuple[SegmentData, ...] = tuple(data[s] for s in self.segments)
        self._bucket_data: dict[tuple[int, int], tuple[SegmentData, ...]] = {
            key: tuple(data[s] for s in segs) for key, segs in self._buckets.items()
        }

    def _wall_segments(self) -> tuple[Segment, ...]:
        """The walls: every edge of the boundary and of the shelves (a grid map: cell edges)."""
        segments: list[Segment] = []
        for polygon in (self.spec.boundary, *self.spec.shelves):
            pts = polygon.points
            for i in range(len(pts)):
                (x1, y1), (x2, y2) = pts[i], pts[(i + 1) % len(pts)]
                segments.append(Segment(x1, y1, x2, y2))
        return tuple(segments)

    # ----------------------------------------------------------------- names and lookups
    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def aisle_names(self) -> tuple[str, ...]:
        return tuple(self._aisles)

    @property
    def place_names(self) -> tuple[str, ...]:
        return tuple(self._places)

    @property
    def polygons(self) -> tuple[PolygonSpec, ...]:
        """The free-space boundary first, then the shelves."""
        return (self.spec.boundary, *self.spec.shelves)

    def aisle(self, name: str) -> Aisle:
        """The aisle of that name; ``ValueError`` listing the known ones otherwise."""
        try:
            return self._aisles[name]
        except KeyError:
            raise ValueError(
                f"unknown aisle {name!r} in map {self.name!r}; known: {list(self._aisles)}"
            ) from None

    def place(self, name: str) -> Place:
        """The place of that name; ``ValueError`` listing the known ones otherwise."""
        try:
            return self._places[name]
        except KeyError:
            raise ValueError(
                f"unknown place {name!r} in map {self.name!r}; known: {list(self._places)}"
            ) from None

    def aisle_containing(self, x_m: float, y_m: float) -> Aisle | None:
        """The aisle whose rectangle contains the point, if any."""
        for aisle in self._aisles.values():
            s, lateral = aisle.to_frame(x_m, y_m)
            if 0.0 <= s <= aisle.length_m and abs(lateral) <= aisle.width_m / 2:
                return aisle
        return None

    # ----------------------------------------------------------------- geometry queries
    def is_free(self, x_m: float, y_m: float, radius_m: float = 0.0) -> bool:
        """True when a disc of ``radius_m`` at (x, y) is inside free space."""
        if not self.free_mask(np.array([x_m]), np.array([y_m]))[0]:
            return False
        return radius_m <= 0.0 or self.wall_distance(x_m, y_m) >= radius_m

    def free_mask(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """For many points at once: inside the boundary and in no shelf."""
        free = _points_in_polygon(xs, ys, self.spec.boundary.points)
        for shelf in self.spec.shelves:
            free &= ~_points_in_polygon(xs, ys, shelf.points)
        return free

    def nearby_segments(self, x_m: float, y_m: float) -> tuple[Segment, ...]:
        """Segments that may be within ~1 m of the point (all of them far outside the map)."""
        key = (math.floor(x_m / self._bucket_m), math.floor(y_m / self._bucket_m))
        return self._buckets.get(key, self.segments)

    def nearby_segment_data(self, x_m: float, y_m: float) -> tuple[SegmentData, ...]:
        """:meth:`nearby_segments` as precomputed :data:`SegmentData` (same order)."""
        key = (math.floor(x_m / self._bucket_m), math.floor(y_m / self._bucket_m))
        return self._bucket_data.get(key, self._all_segment_data)

    def wall_distance(self, x_m: float, y_m: float) -> float:
        """Distance from a point to the nearest wall or shelf face, in metres."""
        # Segment.distance_to inlined on the precomputed numbers (the same arithmetic, so
        # the same result to the bit): the safety layer calls this ~10 times per tick
        best = math.inf
        key = (math.floor(x_m / self._bucket_m), math.floor(y_m / self._bucket_m))
        for x1, y1, _, _, dx, dy, length2, _, _, _ in self._bucket_data.get(
            key, self._all_segment_data
        ):
            t = 0.0 if length2 == 0.0 else ((x_m - x1) * dx + (y_m - y1) * dy) / length2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            d = math.hypot(x_m - (x1 + t * dx), y_m - (y1 + t * dy))
            if d < best:
                best = d
        return best

    def nearest_wall_point(self, x_m: float, y_m: float) -> Point:
        """The closest point on any wall or shelf face."""
        best = math.inf
        point: Point = (x_m, y_m)
        for x1, y1, _, _, dx, dy, length2, _, _, _ in self.nearby_segment_data(x_m, y_m):
            t = 0.0 if length2 == 0.0 else ((x_m - x1) * dx + (y_m - y1) * dy) / length2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            px = x1 + t * dx
            py = y1 + t * dy
            d = math.hypot(x_m - px, y_m - py)
            if d < best:
                best = d
                point = (px, py)
        return point

    @cached_property
    def grid(self) -> OccupancyGrid:
        """Occupancy grid at ``spec.grid_resolution_m`` (5 cm by default)."""
        res = self.spec.grid_resolution_m
        x0, y0, x1, y1 = self.bounds
        cols = max(1, math.ceil((x1 - x0) / res))
        rows = max(1, math.ceil((y1 - y0) / res))
        cx = x0 + (np.arange(cols) + 0.5) * res
        cy = y0 + (np.arange(rows) + 0.5) * res
        gx, gy = np.meshgrid(cx, cy)
        return OccupancyGrid(res, x0, y0, ~self.free_mask(gx, gy))

    def _build_buckets(self) -> dict[tuple[int, int], tuple[Segment, ...]]:
        x0, y0, x1, y1 = self.bounds
        size = self._bucket_m
        reach = self._bucket_reach_m
        # all segments against one bucket centre at a time, vectorised: a SLAM map has
        # thousands of wall segments (cell edges)
        segs = np.array([(s.x1_m, s.y1_m, s.x2_m, s.y2_m) for s in self.segments], dtype=float)
        p1 = segs[:, :2]
        d = segs[:, 2:] - p1
        length2 = (d * d).sum(axis=1)
        safe2 = np.where(length2 == 0.0, 1.0, length2)
        buckets: dict[tuple[int, int], tuple[Segment, ...]] = {}
        for i in range(math.floor(x0 / size) - 1, math.floor(x1 / size) + 2):
            for j in range(math.floor(y0 / size) - 1, math.floor(y1 / size) + 2):
                cx, cy = (i + 0.5) * size, (j + 0.5) * size
                t = ((cx - p1[:, 0]) * d[:, 0] + (cy - p1[:, 1]) * d[:, 1]) / safe2
                t = np.where(length2 == 0.0, 0.0, np.clip(t, 0.0, 1.0))
                dist = np.hypot(cx - (p1[:, 0] + t * d[:, 0]), cy - (p1[:, 1] + t * d[:, 1]))
                # a little slack over the scalar test: a superset of candidates is harmless
                near_i = np.flatnonzero(dist <= reach + size * 0.75 + 1e-9)
                near = tuple(self.segments[k] for k in near_i)
                buckets[(i, j)] = near if near else self.segments
        return buckets


def _segment_data(seg: Segment) -> SegmentData:
    dx = seg.x2_m - seg.x1_m
    dy = seg.y2_m - seg.y1_m
    length = math.hypot(dx, dy)
    ux, uy = (dx / length, dy / length) if length > 0.0 else (0.0, 0.0)
    return (seg.x1_m, seg.y1_m, seg.x2_m, seg.y2_m, dx, dy, dx * dx + dy * dy, length, ux, uy)


# --------------------------------------------------------------------------- loading
def _format_validation_error(exc: ValidationError, source: str) -> str:
    parts = []
    for err in exc.errors():
        key = ".".join(str(p) for p in err["loc"]) or "(top level)"
        parts.append(f"{key}: {err['msg']}")
    return f"invalid map {source}: " + "; ".join(parts)


def _check_geometry(world: World, source: str) -> None:
    spec = world.spec
    boundary_edges = world.segments[: len(spec.boundary.points)]
    for shelf_index, shelf in enumerate(spec.shelves):
        for x, y in shelf.points:
            on_edge = any(seg.distance_to(x, y) < 1e-6 for seg in boundary_edges)
            if not on_edge and not _point_in_polygon(x, y, spec.boundary.points):
                raise ValueError(
                    f"invalid map {source}: shelves.{shelf_index}.points: vertex ({x}, {y}) "
                    "is outside the boundary"
                )
    for aisle in world._aisles.values():
        key = f"aisles.{aisle.name}"
        if aisle.length_m <= 0:
            raise ValueError(f"invalid map {source}: {key}: top and bottom are the same point")
        sx, sy = aisle.from_frame(aisle.length_m / 2, 0.0)
        if not world.is_free(sx, sy):
            raise ValueError(
                f"invalid map {source}: {key}: the middle of the aisle is not in free space"
            )
        nx, ny = aisle.left_normal
        free_width = _free_extent(world, sx, sy, nx, ny) + _free_extent(world, sx, sy, -nx, -ny)
        # a grid map knows its walls only to a cell
        tolerance_m = max(0.02, spec.grid_resolution_m if world.is_grid_map else 0.0)
        if abs(free_width - aisle.width_m) > tolerance_m:
            raise ValueError(
                f"invalid map {source}: {key}.width_m: the map's walls leave {free_width:.3f} m "
                f"across the aisle's middle, not {aisle.width_m:.3f} m"
            )
    for name, place in spec.places.items():
        if not world.is_free(place.x_m, place.y_m):
            raise ValueError(
                f"invalid map {source}: places.{name}: ({place.x_m}, {place.y_m}) is inside a "
                "shelf or outside the boundary"
            )


def _free_extent(world: World, x: float, y: float, dx: float, dy: float) -> float:
    """Distance from a free point to the first wall along a direction (ray cast)."""
    best = math.inf
    for seg in world.segments:
        ex, ey = seg.x2_m - seg.x1_m, seg.y2_m - seg.y1_m
        denom = dx * ey - dy * ex
        if abs(denom) < 1e-12:
            continue
        wx, wy = seg.x1_m - x, seg.y1_m - y
        t = (wx * ey - wy * ex) / denom
        u = (wx * dy - wy * dx) / denom
        if t >= 0 and -1e-9 <= u <= 1 + 1e-9:
            best = min(best, t)
    return best


def bundled_map_names() -> tuple[str, ...]:
    """Names of the maps shipped with the package (``study_app/robot/maps/*.toml``)."""
    folder = resources.files("study_app.robot") / "maps"
    return tuple(
        sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))
    )


def _read_map_toml(ref: str | Path) -> tuple[dict[str, object], str]:
    """The TOML of a map (a bundled name or a path) and how to name it in messages."""
    ref_str = str(ref)
    path = Path(ref_str)
    if path.suffix in (".yaml", ".yml"):
        raise ValueError(
            f"{path} is a map_server map: the study needs an aisles file (TOML) naming its "
            "aisles and places and pointing to it with occupancy_map = ...; "
            "`study-app map check` says what is missing"
        )
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ValueError(f"map file not found: {path}")
        text = path.read_text(encoding="utf-8")
        source = str(path)
    else:
        names = bundled_map_names()
        if ref_str not in names:
            raise ValueError(f"unknown map {ref_str!r}: not a file, and bundled maps are {names}")
        resource = resources.files("study_app.robot") / "maps" / f"{ref_str}.toml"
        text = resource.read_text(encoding="utf-8")
        source = f"{ref_str!r}"
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"invalid map {source}: not valid TOML ({exc})") from None


def load_world_spec(ref: str | Path) -> WorldSpec:
    """Read and validate a map: a bundled map name or a path to a TOML file.

    Raises
    ------
    ValueError
        The file is missing or not TOML, or a key is wrong (the message names it).
    """
    data, source = _read_map_toml(ref)
    try:
        return WorldSpec.model_validate(data)
    except ValidationError as exc:
        raise ValueError(_format_validation_error(exc, source)) from None


def load_world(ref: str | Path) -> World:
    """Load a world from a bundled map name (e.g. ``"senft2020_store"``) or a TOML path: a
    map of polygons, or an aisles file over a ROS map_server map (``occupancy_map = ...``,
    ``study_app.robot.grid_world``; docs/maps.md).

    The geometry is checked too: shelves inside the boundary, each aisle's ``width_m`` equal
    (within 2 cm, or a cell of a grid map) to the free width the walls leave across its
    middle, places in free space. ``study-app map check`` lists every problem at once.

    Raises
    ------
    ValueError
        With a message naming the offending key, e.g. ``aisles.left.width_m``.
    """
    data, _ = _read_map_toml(ref)
    if "occupancy_map" in data:
        # an aisles file over a ROS map_server map (a lab's SLAM map)
        from study_app.robot.grid_world import load_grid_world

        return load_grid_world(ref)
    spec = load_world_spec(ref)
    world = World(spec)
    _check_geometry(world, str(ref))
    return world
