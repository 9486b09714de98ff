"""A footprint-aware safety layer between the navigator and the base (issue 9).

In the spirit of Nav2's collision monitor (its "approach" model): the commanded velocity is
played forward for ``horizon_s`` (2 s, Nav2's approach horizon, and never less than the
lag plus the stop from the current speed) against every obstacle at once - the tracked people,
the map's walls and shelves seen from the estimated pose, and the bottom range finders'
nearest points (which do not depend on localisation) - and the time to the first contact
``t_c`` is found. If there is one, the command is *scaled* so that the base could still stop
before it: towards a wall or range-finder point ``v <= sqrt(2 a v t_c)`` (the braking
distance fits the distance left), towards a person, who may keep coming, ``v <= a t_c``
(half that), with ``a = decel_mps2 = 0.8``; ``t_c`` is first shortened by the base's lag
(``NavigatorParams.base_lag_s``, 0.1 s) and the readings' age (``sensor_age_s``), during
which the base still moves as before, and it brakes no harder than the body's acceleration
limit. Towards a person the robot is to be at rest when they arrive (passive safety, issue
21); every person's margin has ``tracking_margin_m`` (3 cm) added for the tracker's error.

Scaling keeps the commanded direction: the layer only ever slows or stops the robot along
the motion the navigator chose. It never adds a sideways component, so it cannot push the
robot towards a wall to get away from a person (the old contact guard removed the component
towards the nearest obstacle and so could drive the robot into the shelf). People are
predicted at their tracked velocity; a person walking into a robot that stands still makes
no command change (there is nothing safe to do but stand), and a contact that would get
no closer than it is now (moving away, or sliding along a wall) does not count.

Body models (discs, because the tracker gives no orientation): a walking person
``walking_person_radius_m`` (0.12 m, about half the chest depth: someone passing in a 95 cm
aisle turns their shoulders; contact = overlap), a standing one ``standing_person_radius_m``
(0.225 m, half the shoulder breadth: they may face any way; contact = closer than 0.08 m).
Walls and range-finder points: contact = closer than 0.012 m. All in ``SafetyParams``.

Every change is reported with its reason, e.g. ``"stop: person 3 in 0.2 s"`` or
``"slow: wall in 0.6 s"``; the simulator stores it in ``TelemetrySample.safety_reason``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from study_app.robot.navigator import Contact
from study_app.robot.params import RobotParams
from study_app.robot.types import PersonEstimate, Pose
from study_app.robot.world import World


@dataclass(frozen=True, slots=True)
class SafetyVerdict:
    """The command after the safety layer and why it changed (``reason`` None: unchanged)."""

    vx_mps: float
    vy_mps: float
    scale: float
    reason: str | None
    time_to_contact_s: float | None


class SafetyLayer:
    """Checks one commanded world-frame velocity per tick; stateless apart from its config."""

    def __init__(self, *, world: World | None, params: RobotParams) -> None:
        self.world = world
        self.params = params

    def check(
        self,
        *,
        pose: Pose,
        vx_mps: float,
        vy_mps: float,
        people: Sequence[PersonEstimate] = (),
        contacts: Sequence[Contact] = (),
    ) -> SafetyVerdict:
        """Scale (``vx_mps``, ``vy_mps``) so that the robot can stop before any contact."""
        speed = math.hypot(vx_mps, vy_mps)
        if speed < 1e-3:
            return SafetyVerdict(vx_mps, vy_mps, 1.0, None, None)
        sp = self.params.safety
        radius = self.params.body.footprint_radius_m
        decel = min(sp.decel_mps2, self.params.body.max_linear_accel_mps2)
        lag = self.params.navigator.base_lag_s + sp.sensor_age_s
        # far enough ahead to see a contact the robot could still be at rest for: its lag,
        # its braking from this speed and one step of the check
        horizon = max(sp.horizon_s, lag + speed / decel + sp.time_step_s)
        reach = speed * horizon
        x, y = pose.x_m, pose.y_m
        # what could be touched within the horizon: (kind, x, y, vx, vy, radius, margin)
        movers: list[tuple[str, float, float, float, float, float, float]] = []
        for person in people:
            d = math.hypot(person.x_m - x, person.y_m - y)
            if d > reach + person.speed_mps * horizon + radius + 0.6:
                continue
            standing = person.speed_mps < sp.standing_speed_mps
            movers.append(
                (
                    f"person {person.track_id}",
                    person.x_m,
                    person.y_m,
                    0.0 if standing else person.vx_mps,
                    0.0 if standing else person.vy_mps,
                    sp.standing_person_radius_m if standing else sp.walking_person_radius_m,
                    sp.tracking_margin_m
                    + (sp.standing_person_margin_m if standing else sp.walking_person_margin_m),
                )
            )
        for contact in contacts:
            if contact.clearance_m > reach + sp.wall_margin_m:
                continue
            cx = x + contact.direction_x * (contact.clearance_m + radius)
            cy = y + contact.direction_y * (contact.clearance_m + radius)
            movers.append(("obstacle", cx, cy, 0.0, 0.0, 0.0, sp.wall_margin_m))
        world = self.world
        wall_now = math.inf
        if world is not None:
            wall_now = world.wall_distance(x, y) - radius
            if wall_now > reach + sp.wall_margin_m:
                wall_now = math.inf  # nothing within reach: skip the map check
        if not movers and math.isinf(wall_now):
            return SafetyVerdict(vx_mps, vy_mps, 1.0, None, None)
        gaps_now = [math.hypot(ox - x, oy - y) - radius - r for _, ox, oy, _, _, r, _ in movers]
        steps = max(1, round(horizon / sp.time_step_s))
        contact_t: float | None = None
        contact_kind = ""
        if world is not None and not math.isinf(wall_now) and not movers:
            # walls only (the usual case in an aisle): a coarse look first, the fine one
            # only if the straight path comes near a wall at all
            coarse = min(
                world.wall_distance(x + vx_mps * horizon * f, y + vy_mps * horizon * f)
                for f in (0.25, 0.5, 0.75, 1.0)
            )
            # the clearance is 1-Lipschitz along the path: between samples a quarter of the
            # way apart it can dip at most an eighth of the way below them
            if min(coarse - radius, wall_now) > sp.wall_margin_m + speed * horizon * 0.125:
                return SafetyVerdict(vx_mps, vy_mps, 1.0, None, None)
        for k in range(1, steps + 1):
            t = horizon * k / steps
            rx = x + vx_mps * t
            ry = y + vy_mps * t
            for i, (kind, ox, oy, ovx, ovy, r, margin) in enumerate(movers):
                gap = math.hypot(ox + ovx * t - rx, oy + ovy * t - ry) - radius - r
                if gap < margin and gap < gaps_now[i] - 1e-4:
                    contact_t, contact_kind = t - sp.time_step_s, kind
                    break
            if contact_t is None and not math.isinf(wall_now) and world is not None:
                gap = world.wall_distance(rx, ry) - radius
                if gap < sp.wall_margin_m and gap < wall_now - 1e-4:
                    contact_t, contact_kind = t - sp.time_step_s, "wall"
            if contact_t is not None:
                break
        if contact_t is None:
            return SafetyVerdict(vx_mps, vy_mps, 1.0, None, None)
        # the base reaches a command only after its lag: brake as if the contact came that
        # much sooner
        # (and the readings it acts on are sensor_age_s old); it brakes no harder than its
        # acceleration limit
        contact_t = max(0.0, contact_t - lag)
        if contact_kind in ("wall", "obstacle"):
            # a static contact: the speed from which the base still stops in the distance
            # left along the commanded motion
            allowed = math.sqrt(2.0 * decel * speed * contact_t)
        else:
            # a person may keep coming: be at rest when they arrive (passive safety)
            allowed = decel * contact_t
        if allowed >= speed:
            return SafetyVerdict(vx_mps, vy_mps, 1.0, None, contact_t)
        scale = allowed / speed if allowed > sp.stop_speed_mps else 0.0
        verb = "stop" if scale == 0.0 else "slow"
        return SafetyVerdict(
            vx_mps * scale,
            vy_mps * scale,
            scale,
            f"{verb}: {contact_kind} in {contact_t:.1f} s",
            contact_t,
        )
