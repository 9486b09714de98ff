"""The map as the LiDAR pipeline uses it: a distance field and per-cell beam likelihoods.

The likelihood-field ("end-point") sensor model (Thrun, Burgard & Fox, *Probabilistic
Robotics*, Sec. 6.4; the paper's "map-matching using an end point model", Sec. 4.4) scores a
beam by how far its end point falls from the nearest mapped obstacle. Those distances are
precomputed once with a Euclidean distance transform of the occupancy grid, so scoring a
particle is one array gather per beam. The same field does the background subtraction of
the people tracker (a return close to the map is the map).

Build it from any occupancy grid (a ROS ``nav_msgs/OccupancyGrid``, a PGM map) with
:meth:`LikelihoodField.from_occupancy`, or from a bundled store with
:meth:`LikelihoodField.for_world`, which rasterises the map's polygons finer than the
planner's 5 cm grid (2 cm by default: the field's resolution bounds the accuracy).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import distance_transform_edt

from study_app.robot.world import World

_FIELDS: weakref.WeakKeyDictionary[World, dict[tuple[float, float], LikelihoodField]] = (
    weakref.WeakKeyDictionary()
)


def clamp(index: np.ndarray, highest: int) -> np.ndarray:
    """Clamp integer indices to [0, highest] in place (``np.clip`` costs more per call)."""
    np.maximum(index, 0, out=index)
    np.minimum(index, highest, out=index)
    return index


@dataclass(frozen=True)
class LikelihoodField:
    """Distance to the nearest obstacle for every cell of a regular grid.

    ``distance_m[row, col]`` is for the cell centred at ``origin + (col + 0.5, row + 0.5) *
    resolution_m``: the distance to the nearest obstacle surface, from either side.
    ``free[row, col]`` marks cells where the robot may be (known free space), used to spread
    particles when the robot is lost. Points outside the grid are ``max_distance_m`` from
    everything.
    """

    resolution_m: float
    origin_x_m: float
    origin_y_m: float
    distance_m: np.ndarray
    free: np.ndarray
    max_distance_m: float = 2.0
    _log_tables: dict[float, np.ndarray] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    @classmethod
    def from_occupancy(
        cls,
        *,
        occupied: np.ndarray,
        resolution_m: float,
        origin_x_m: float,
        origin_y_m: float,
        free: np.ndarray | None = None,
        max_distance_m: float = 2.0,
    ) -> LikelihoodField:
        """From a boolean occupancy grid (``True`` = obstacle), row 0 at ``origin_y_m``.

        ``free`` defaults to every unoccupied cell; pass it when the grid has unknown cells.
        The distance of a cell is measured to the *edge* of the nearest occupied cell (its
        centre distance minus half a cell), so a wall between two cells is where it is.
        """
        occ = np.asarray(occupied, dtype=bool)
        if occ.ndim != 2 or occ.size == 0:
            raise ValueError(f"occupancy grid must be a non-empty 2-d array, got {occ.shape}")
        if not resolution_m > 0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        if not occ.any():
            raise ValueError("occupancy grid has no occupied cell: nothing to localise against")
        outside = np.asarray(distance_transform_edt(~occ)) * resolution_m - resolution_m / 2
        # inside an obstacle: the distance to its surface too, so that a beam ending deep
        # inside a shelf (a wrong pose) does not count as a hit
        inside = np.asarray(distance_transform_edt(occ)) * resolution_m - resolution_m / 2
        dist = np.where(occ, inside, outside)
        dist = np.clip(dist, 0.0, max_distance_m).astype(np.float32)
        free_mask = ~occ if free is None else np.asarray(free, dtype=bool) & ~occ
        if free_mask.shape != occ.shape:
            raise ValueError("free mask and occupancy grid must have the same shape")
        return cls(resolution_m, origin_x_m, origin_y_m, dist, free_mask, max_distance_m)

    @classmethod
    def for_world(
        cls, world: World, *, resolution_m: float = 0.02, margin_m: float = 0.3
    ) -> LikelihoodField:
        """Rasterise a store's boundary and shelves (the outside counts as obstacle).

        Cached per world object: a field is immutable, and building one takes longer than a
        second of simulated driving.
        """
        per_world = _FIELDS.setdefault(world, {})
        key = (resolution_m, margin_m)
        if key not in per_world:
            per_world[key] = cls._rasterise(world, resolution_m=resolution_m, margin_m=margin_m)
        return per_world[key]

    @classmethod
    def _rasterise(cls, world: World, *, resolution_m: float, margin_m: float) -> LikelihoodField:
        x0, y0, x1, y1 = world.bounds
        x0, y0, x1, y1 = x0 - margin_m, y0 - margin_m, x1 + margin_m, y1 + margin_m
        cols = math.ceil((x1 - x0) / resolution_m)
        rows = math.ceil((y1 - y0) / resolution_m)
        cx = x0 + (np.arange(cols) + 0.5) * resolution_m
        cy = y0 + (np.arange(rows) + 0.5) * resolution_m
        gx, gy = np.meshgrid(cx, cy)
        inside = world.free_mask(gx, gy)  # polygons, or a lab's occupancy grid
        return cls.from_occupancy(
            occupied=~inside, resolution_m=resolution_m, origin_x_m=x0, origin_y_m=y0
        )

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.distance_m.shape[0]), int(self.distance_m.shape[1]))

    def _flat_index(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat cell index of each point and a mask of the points inside the grid."""
        rows, cols = self.shape
        inv = 1.0 / self.resolution_m
        c = np.floor((xs - self.origin_x_m) * inv).astype(np.intp)
        r = np.floor((ys - self.origin_y_m) * inv).astype(np.intp)
        inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
        clamp(c, cols - 1)
        clamp(r, rows - 1)
        return r * cols + c, inside

    def distance_at(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Distance (m) from each point to the nearest obstacle (nearest-cell lookup)."""
        flat, inside = self._flat_index(np.asarray(xs, float), np.asarray(ys, float))
        d = self.distance_m.ravel()[flat]
        return np.where(inside, d, self.max_distance_m)

    def blocked_at(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Whether each point is in an obstacle, an unknown cell or off the grid."""
        flat, inside = self._flat_index(np.asarray(xs, float), np.asarray(ys, float))
        return ~inside | ~self.free.ravel()[flat]

    def log_likelihood_table(self, *, sigma_m: float, z_hit: float) -> np.ndarray:
        """Per-cell log p of a beam ending there: z_hit N(d; 0, sigma) + (1 - z_hit) uniform.

        The uniform part (random returns: people, clutter) is spread over the field's
        ``max_distance_m``; it bounds the penalty of one stray return. Cached per sigma.
        """
        key = round(sigma_m, 6) + 10.0 * round(z_hit, 6)
        table = self._log_tables.get(key)
        if table is None:
            d = self.distance_m.astype(np.float64)
            hit = np.exp(-0.5 * (d / sigma_m) ** 2) / (sigma_m * math.sqrt(2 * math.pi))
            rand = 1.0 / self.max_distance_m
            table = np.log(z_hit * hit + (1.0 - z_hit) * rand).astype(np.float32)
            # The outermost ring scores like "outside the grid": callers clip end points
            # beyond the grid onto it instead of masking them (one gather per beam).
            outside = self.log_likelihood_outside(sigma_m=sigma_m, z_hit=z_hit)
            table[0, :] = table[-1, :] = table[:, 0] = table[:, -1] = outside
            table = table.ravel()
            self._log_tables[key] = table
        return table

    def log_likelihood_outside(self, *, sigma_m: float, z_hit: float) -> float:
        """log p of a beam ending outside the grid."""
        d = self.max_distance_m
        hit = math.exp(-0.5 * (d / sigma_m) ** 2) / (sigma_m * math.sqrt(2 * math.pi))
        return math.log(z_hit * hit + (1.0 - z_hit) / self.max_distance_m)

    def free_cells_xy(self, clearance_m: float = 0.0) -> np.ndarray:
        """Centres (K, 2) of the free cells at least ``clearance_m`` from any obstacle."""
        mask = self.free & (self.distance_m >= clearance_m)
        rows, cols = np.nonzero(mask)
        return np.column_stack(
            (
                self.origin_x_m + (cols + 0.5) * self.resolution_m,
                self.origin_y_m + (rows + 0.5) * self.resolution_m,
            )
        )
