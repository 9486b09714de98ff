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
of the ellipse meets the returns in range; the angle whose near side fits the returns best
gives the centre. The cut end is not used at all, so a cut anywhere - 0 to 10 cm from the
shelf - gives the same centre.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

# Shoulder angles tried, over half a turn (an ellipse is symmetric): 5 degrees apart,
# 1.5 cm at most at a shoulder tip between two of them.
_ANGLES_RAD = np.linspace(0.0, math.pi, 36, endpoint=False)
# A return whose beam misses the placed ellipse counts this far off it (a body too narrow
# there to be the person): the angle does not fit.
_MISS_PENALTY_M = 0.10
_SLIDE_ITERATIONS = 3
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


def _near_side_ranges(
    sensor: np.ndarray,
    directions: np.ndarray,
    centres: np.ndarray,
    angles: np.ndarray,
    a: float,
    b: float,
) -> np.ndarray:
    """Range along each beam (n, 2) to the near side of each ellipse (k centres, k angles):
    (k, n), ``nan`` where the beam misses."""
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    wx = sensor[0] - centres[:, 0:1]
    wy = sensor[1] - centres[:, 1:2]
    # the sensor and the beams in each ellipse's own frame
    wu, wv = wx * c + wy * s, -wx * s + wy * c
    du = directions[None, :, 0] * c + directions[None, :, 1] * s
    dv = -directions[None, :, 0] * s + directions[None, :, 1] * c
    qa = (du / a) ** 2 + (dv / b) ** 2
    qb = 2 * (wu * du / a**2 + wv * dv / b**2)
    qc = (wu / a) ** 2 + (wv / b) ** 2 - 1
    disc = qb * qb - 4 * qa * qc
    with np.errstate(invalid="ignore"):
        return np.where(disc >= 0, (-qb - np.sqrt(np.maximum(disc, 0.0))) / (2 * qa), np.nan)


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
    e1 = np.column_stack((np.cos(_ANGLES_RAD), np.sin(_ANGLES_RAD)))
    e2 = np.column_stack((-e1[:, 1], e1[:, 0]))
    support = np.sqrt(a**2 * (e1 @ n) ** 2 + b**2 * (e2 @ n) ** 2)
    # first place: the centre a half depth behind the returns' mean range
    along = np.full(len(_ANGLES_RAD), float(ranges.mean()) + b)
    cos_to_ray = directions @ d
    for _ in range(_SLIDE_ITERATIONS):
        centres = sensor + along[:, None] * d - support[:, None] * n
        near = _near_side_ranges(sensor, directions, centres, _ANGLES_RAD, a, b)
        residual = ranges[None, :] - near
        # sliding the centre along the ray by t moves each near-side range by ~ t cos
        step = np.nanmean(residual, axis=1) / float(cos_to_ray.mean())
        along = along + np.nan_to_num(step)
    centres = sensor + along[:, None] * d - support[:, None] * n
    near = _near_side_ranges(sensor, directions, centres, _ANGLES_RAD, a, b)
    residual = np.where(np.isnan(near), _MISS_PENALTY_M, ranges[None, :] - near)
    cost = np.mean(residual**2, axis=1)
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
    near = _near_side_ranges(sensor, rel / ranges[:, None], centres, _ANGLES_RAD, a, b)
    hidden = np.maximum(0.0, ranges[None, :] - _VISIBILITY_SLACK_M - near)
    return np.sum(np.nan_to_num(hidden) ** 2, axis=1)


def _stands_in_obstacle(
    centres: np.ndarray,
    a: float,
    b: float,
    in_obstacle: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> np.ndarray:
    """Whether each placed ellipse (one per angle of the grid) reaches into the map."""
    phi = np.linspace(0.0, 2 * math.pi, _OUTLINE_POINTS, endpoint=False)
    u = (a - _OUTLINE_SLACK_M) * np.cos(phi)
    v = (b - _OUTLINE_SLACK_M) * np.sin(phi)
    c, s = np.cos(_ANGLES_RAD)[:, None], np.sin(_ANGLES_RAD)[:, None]
    xs = centres[:, 0:1] + u[None, :] * c - v[None, :] * s
    ys = centres[:, 1:2] + u[None, :] * s + v[None, :] * c
    inside = in_obstacle(xs.ravel(), ys.ravel()).reshape(xs.shape)
    return np.asarray(inside.any(axis=1), dtype=float)
