"""Small planar geometry on plain floats: angles, ellipse distances, clearances.

Plain ``math`` on floats on purpose: the controller runs these a few dozen times per 10 Hz
tick, where numpy's per-call overhead on 2-vectors would dominate.

An elliptical body (Yamamoto et al. 2019 model a pedestrian so) is given by its centre,
the world angle of its first semi-axis ``a_m`` and its second semi-axis ``b_m``.
"""

from __future__ import annotations

import math

from study_app.robot.world import World


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def point_ellipse_distance(px: float, py: float, a_m: float, b_m: float) -> float:
    """Signed distance from a point to an axis-aligned ellipse centred at the origin.

    Negative inside. Uses the fixed-point iteration on the evolute (three passes give
    sub-millimetre accuracy for bodies of our size), so no trigonometry is needed.
    """
    px = abs(px)
    py = abs(py)
    if a_m == b_m:
        return math.hypot(px, py) - a_m
    inside = (px / a_m) ** 2 + (py / b_m) ** 2 < 1.0
    tx = ty = 0.7071067811865476
    a2_b2 = a_m * a_m - b_m * b_m
    for _ in range(3):
        x = a_m * tx
        y = b_m * ty
        ex = a2_b2 * tx**3 / a_m
        ey = -a2_b2 * ty**3 / b_m
        rx = x - ex
        ry = y - ey
        qx = px - ex
        qy = py - ey
        r = math.hypot(rx, ry)
        q = math.hypot(qx, qy)
        if q < 1e-12:
            break
        # clamped to [0, 1] (conditional expressions: min/max calls cost more here)
        tx = (qx * r / q + ex) / a_m
        tx = (tx if tx < 1.0 else 1.0) if tx > 0.0 else 0.0
        ty = (qy * r / q + ey) / b_m
        ty = (ty if ty < 1.0 else 1.0) if ty > 0.0 else 0.0
        t = math.hypot(tx, ty)
        tx /= t
        ty /= t
    d = math.hypot(px - a_m * tx, py - b_m * ty)
    return -d if inside else d


def ellipse_support(angle_rad: float, a_m: float, b_m: float, direction_rad: float) -> float:
    """Half-extent of an ellipse (first axis at ``angle_rad``) along a world direction."""
    rel = direction_rad - angle_rad
    return math.hypot(a_m * math.cos(rel), b_m * math.sin(rel))


def ellipse_circle_clearance(
    ex: float,
    ey: float,
    angle_rad: float,
    a_m: float,
    b_m: float,
    cx: float,
    cy: float,
    radius_m: float,
) -> float:
    """Gap between an ellipse and a disc (negative when they overlap)."""
    dx = cx - ex
    dy = cy - ey
    c = math.cos(angle_rad)
    s = math.sin(angle_rad)
    return point_ellipse_distance(dx * c + dy * s, -dx * s + dy * c, a_m, b_m) - radius_m


def ellipse_wall_clearance(
    world: World,
    ex: float,
    ey: float,
    angle_rad: float,
    a_m: float,
    b_m: float,
    cutoff_m: float = math.inf,
) -> tuple[float, float, float]:
    """Smallest gap between an ellipse and the walls, and the unit normal pushing it away.

    Returns ``(clearance_m, nx, ny)``. For each nearby wall segment the gap is the support
    distance to its line when the nearest point falls inside the segment, otherwise the
    distance to the segment's end point.

    ``cutoff_m``: a caller that only acts on gaps below it (a short-ranged force) may pass
    it; a smallest gap under the cutoff is returned exactly as without one, a larger one as
    some value of at least ``cutoff_m`` (``inf`` when no segment is that close), its normal
    then meaningless.
    """
    best = math.inf
    best_nx = 0.0
    best_ny = 0.0
    c = math.cos(angle_rad)
    s = math.sin(angle_rad)
    # every point of the ellipse lies within its longer semi-axis of the centre, so a segment
    # whose line (or end point) is further than that plus the gap to beat cannot win (a
    # bound used only where positive: outside the circumscribed circle the computed gap is a
    # distance to a point of the ellipse, never below it); the slack covers rounding
    reach = max(a_m, b_m) + 1e-9
    for x1, y1, x2, y2, _, _, _, length, ux, uy in world.nearby_segment_data(ex, ey):
        if length == 0.0:
            continue
        limit = best if best < cutoff_m else cutoff_m
        # normal of the segment's line pointing towards the ellipse centre
        nx = -uy
        ny = ux
        side = (ex - x1) * nx + (ey - y1) * ny
        if side < 0.0:
            nx = -nx
            ny = -ny
            side = -side
        lower = side - reach  # a true lower bound of the gap where positive (see above)
        if lower > 0.0 and lower >= limit:
            continue
        along = (ex - x1) * ux + (ey - y1) * uy
        # support point of the ellipse towards the wall, expressed along the segment
        lx = -nx * c - ny * s
        ly = nx * s - ny * c
        norm = math.hypot(a_m * lx, b_m * ly)
        sx_local = a_m * a_m * lx / norm
        sy_local = b_m * b_m * ly / norm
        spx = sx_local * c - sy_local * s
        spy = sx_local * s + sy_local * c
        along_support = along + spx * ux + spy * uy
        if 0.0 <= along_support <= length:
            gap = side - norm
            gx, gy = nx, ny
        else:
            end_x, end_y = (x1, y1) if along_support < 0.0 else (x2, y2)
            rx = end_x - ex
            ry = end_y - ey
            dist = math.hypot(rx, ry)
            lower = dist - reach
            if lower > 0.0 and lower >= limit:
                continue  # the end point lies outside the circumscribed circle, far enough
            gap = point_ellipse_distance(rx * c + ry * s, -rx * s + ry * c, a_m, b_m)
            gx, gy = (-rx / dist, -ry / dist) if dist > 0 else (nx, ny)
        if gap < best:
            best = gap
            best_nx = gx
            best_ny = gy
    return best, best_nx, best_ny


def circle_wall_clearance(world: World, x_m: float, y_m: float, radius_m: float) -> float:
    """Gap between a disc and the nearest wall or shelf face."""
    return world.wall_distance(x_m, y_m) - radius_m


def ellipse_half_width(psi_rad: float, a_m: float, b_m: float) -> float:
    """Half-width across the walking direction of a body whose shoulders are turned by psi.

    Unturned (psi = 0) the shoulders are square to the walking direction and the half-width
    is ``a_m`` (half the shoulder breadth); fully turned (pi/2) it is ``b_m``.
    """
    return math.hypot(a_m * math.cos(psi_rad), b_m * math.sin(psi_rad))


def shoulder_turn_for_width(half_width_m: float, a_m: float, b_m: float) -> float:
    """Smallest shoulder turn (rad) giving at most ``half_width_m``; pi/2 if none does."""
    if half_width_m >= a_m:
        return 0.0
    if half_width_m <= b_m:
        return math.pi / 2
    # a^2 cos^2 + b^2 sin^2 = w^2  ->  sin^2 = (a^2 - w^2) / (a^2 - b^2)
    return math.asin(math.sqrt((a_m * a_m - half_width_m**2) / (a_m * a_m - b_m * b_m)))
