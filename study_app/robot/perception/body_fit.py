"""The centre of a person whose scan cluster is cut off at one end (beside a shelf).

Background subtraction drops every return within its margin of the map (12 cm and more):
a person walking with a shoulder a few centimetres off a shelf loses that side of their
body, and the centroid of what is left is pulled off the shelf, towards the robot's lane
(3.5 cm in a crossing of issue 21). The dropped returns cannot be given back: a body 3 cm
off a shelf is not told apart from the shelf by a LiDAR's 1.5 cm range noise.

What is still known is the body's size and the end of the cluster that was *not* cut: the
beam just past it misses the person, so it grazes the body's silhouette. For each shoulder
angle (a grid over half a turn), the elliptical body (breadth x depth) is placed tangent to
that grazing ray, on the cluster's side of it, and slid along the ray until the near side
of the ellipse meets the returns in range. Placements that would hide a return past the cut
(that beam went past the body, to the shelf) or stand in the map do not fit; the centre is
the angles' centres weighed by how well each fits the returns. Where along the body the
cut fell - 0 to 10 cm from the shelf - does not matter.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

# Shoulder angles tried, over half a turn (an ellipse is symmetric): 5 degrees apart,
# 1.5 cm at most at a shoulder tip between two of them.
_ANGLES_RAD = np.linspace(0.0, math.pi, 36, endpoint=False)
_COS, _SIN = np.cos(_ANGLES_RAD)[:, None], np.sin(_ANGLES_RAD)[:, None]
# A return whose beam misses the placed ellipse counts this far off it (a body too narrow
# there to be the person): the angle does not fit.
_MISS_PENALTY_M = 0.10
_SLIDE_ITERATIONS = 2
# Points round each placed ellipse checked against the map: a body does not stand in the
# shelf that cut it off. The ellipse is shrunk by this much first: the map's cells are 2 cm
# and a shoulder may touch the shelf.
_OUTLINE_POINTS = 16
_OUTLINE_SLACK_M = 0.025
_IN_SHELF_PENALTY_M2 = 1.0
# The returns' range noise the fit expects (a LiDAR's 1-2 cm).
_RANGE_STD_M = 0.015
# A return past the cut this much beyond the body's near side is not one it hides (twice
# the range noise).
_VISIBILITY_SLACK_M = 2 * _RANGE_STD_M


class _Rays:
    """Beams from the sensor seen from every angle's ellipse frame (what does not change
    while the ellipses slide): the quadratic of a ray meeting an ellipse of semi-axes a, b."""

    def __init__(self, sensor: np.ndarray, directions: np.ndarray, a: float, b: float) -> None:
        self.sensor = sensor
        du = directions[None, :, 0] * _COS + directions[None, :, 1] * _SIN
        dv = -directions[None, :, 0] * _SIN + directions[None, :, 1] * _COS
        self.du_a2, self.dv_b2 = du / a**2, dv / b**2
        self.qa = du * self.du_a2 + dv * self.dv_b2
        self.a2, self.b2 = a * a, b * b

    def near_side(self, centres: np.ndarray) -> np.ndarray:
        """Range along each beam to the near side of each angle's ellipse placed at its
        centre (k, 2): (k, n), ``nan`` where the beam misses."""
        wx = self.sensor[0] - centres[:, 0:1]
        wy = self.sensor[1] - centres[:, 1:2]
        wu, wv = wx * _COS + wy * _SIN, -wx * _SIN + wy * _COS
        qb = 2 * (wu * self.du_a2 + wv * self.dv_b2)
        qc = wu * wu / self.a2 + wv * wv / self.b2 - 1
        disc = qb * qb - 4 * self.qa * qc
        with np.errstate(invalid="ignore"):
            return (-qb - np.sqrt(disc)) / (2 * self.qa)  # nan where disc < 0


def centre_from_uncut_end(
    points: np.ndarray,
    sensor_xy: tuple[float, float],
    *,
    uncut_is_first: bool,
    beam_rad: float,
    beyond_cut: np.ndarray | None = None,
    a: float,
    b: float,
    in_obstacle: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> tuple[float, float]:
    """Body centre (world) from a beam-ordered cluster whose other end was cut off.

    ``uncut_is_first``: the cluster's first return (lowest beam angle) is at the body's
    silhouette; the last one is where background subtraction cut the body off.
    ``beyond_cut``: the returns of the beams past the cut (M, 2), dropped as map - the rest
    of the body or the shelf behind it; either way no part of the body is in front of them.
    ``a``, ``b``: the body's semi-axes (half breadth, half depth). ``in_obstacle(xs, ys)``
    (the map): placements whose body would stand in a shelf or wall are not taken.
    """
    sensor = np.asarray(sensor_xy, dtype=float)
    rel = points - sensor
    ranges = np.hypot(rel[:, 0], rel[:, 1])
    directions = rel / ranges[:, None]
    edge = rel[0] if uncut_is_first else rel[-1]
    edge_bearing = math.atan2(float(edge[1]), float(edge[0]))
    # the silhouette lies half a beam beyond the last return on the body, away from the body
    outward = -1.0 if uncut_is_first else 1.0
    ray_bearing = edge_bearing + outward * beam_rad / 2
    d = np.array([math.cos(ray_bearing), math.sin(ray_bearing)])
    # the normal of the grazing ray pointing away from the body
    n = outward * np.array([-d[1], d[0]])
    # each angle's support in that normal: how far the centre sits inside the ray
    support = np.sqrt(
        a**2 * (_COS[:, 0] * n[0] + _SIN[:, 0] * n[1]) ** 2
        + b**2 * (-_SIN[:, 0] * n[0] + _COS[:, 0] * n[1]) ** 2
    )
    inside = sensor - support[:, None] * n  # each centre's line, parallel to the ray
    rays = _Rays(sensor, directions, a, b)
    # first place: the centre a half depth behind the returns' mean range
    along = np.full(len(_ANGLES_RAD), float(ranges.mean()) + b)
    # sliding the centre along the ray by t moves each near-side range by ~ t cos
    per_m = 1.0 / float((directions @ d).mean())
    for _ in range(_SLIDE_ITERATIONS):
        residual = ranges - rays.near_side(inside + along[:, None] * d)
        hit = ~np.isnan(residual)
        hits = hit.sum(axis=1)
        step = np.where(hit, residual, 0.0).sum(axis=1) / np.maximum(hits, 1) * per_m
        along = along + np.where(hits > 0, step, 0.0)
    centres = inside + along[:, None] * d
    residual = ranges - rays.near_side(centres)
    residual = np.where(np.isnan(residual), _MISS_PENALTY_M, residual)
    cost = (residual * residual).mean(axis=1)
    if beyond_cut is not None and len(beyond_cut):
        cost = cost + _occludes(beyond_cut, sensor, centres, a, b) / len(ranges)
    if in_obstacle is not None:
        cost = cost + _IN_SHELF_PENALTY_M2 * _stands_in_obstacle(centres, a, b, in_obstacle)
    # the angles' centres weighed by how well each fits (a likelihood with the returns'
    # range noise): a short arc fits several angles nearly as well, and averaging them
    # does not jump between them
    weight = np.exp(-0.5 * len(ranges) * (cost - cost.min()) / _RANGE_STD_M**2)
    centre = weight @ centres / weight.sum()
    return float(centre[0]), float(centre[1])


def _occludes(
    returns: np.ndarray, sensor: np.ndarray, centres: np.ndarray, a: float, b: float
) -> np.ndarray:
    """How far each placed ellipse stands in front of returns it would have hidden (sum of
    squares beyond the range noise, m^2): a beam that returned from there passed the body."""
    rel = returns - sensor
    ranges = np.hypot(rel[:, 0], rel[:, 1])
    near = _Rays(sensor, rel / ranges[:, None], a, b).near_side(centres)
    hidden = np.maximum(0.0, ranges - _VISIBILITY_SLACK_M - near)  # nan (a miss) stays nan
    return np.where(np.isnan(hidden), 0.0, hidden * hidden).sum(axis=1)


_OUTLINES: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}


def _stands_in_obstacle(
    centres: np.ndarray,
    a: float,
    b: float,
    in_obstacle: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> np.ndarray:
    """Whether each placed ellipse (one per angle of the grid) reaches into the map."""
    if (a, b) not in _OUTLINES:
        phi = np.linspace(0.0, 2 * math.pi, _OUTLINE_POINTS, endpoint=False)
        u = (a - _OUTLINE_SLACK_M) * np.cos(phi)[None, :]
        v = (b - _OUTLINE_SLACK_M) * np.sin(phi)[None, :]
        _OUTLINES[a, b] = (u * _COS - v * _SIN, u * _SIN + v * _COS)
    dx, dy = _OUTLINES[a, b]
    xs, ys = centres[:, 0:1] + dx, centres[:, 1:2] + dy
    inside = in_obstacle(xs.ravel(), ys.ravel()).reshape(xs.shape)
    return np.asarray(inside.any(axis=1), dtype=float)
