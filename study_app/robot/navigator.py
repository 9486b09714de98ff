"""The navigator (paper Sec. 4.4, docs/paper.md §5): reaches the planner's current goal.

A modified PID on the *vector* position error - x and y are coupled, so the robot drives a
straight line at its goal rather than a dog-leg - with the integral used only within
``integral_zone_m`` of the goal. On top of it:

- the speed is limited as a vector (the plan's limit, the body's maximum, and a braking
  profile ``sqrt(2 a d)`` when the goal is a stop), and so is the acceleration;
- the motion *across* the direction of travel is shaped separately, because people feel
  lateral wobble of 5 cm (paper Sec. 7.2): a braking profile that cannot overshoot (it
  counts what a late base still covers), a lateral speed and acceleration limit, and a short
  low-pass; stepped aside, the error towards the step side is bounded by the bottom range
  finders' gap less ``wall_clearance_m``, so a biased pose estimate cannot take the robot
  closer to the shelf than its lane;
- the command is resolved into the body frame at the heading the base will have while it
  executes it (``command_frame_lead_s``), so turning while sliding does not drift sideways;
- the heading follows the goal's theta with a time-optimal profile under the angular speed
  and acceleration limits (a 60 degree turn takes about 1.55 s), computed on the heading
  predicted ``base_lag_s`` ahead from the measured turn rate, so that a base that executes
  commands late (``sim/base.py``: latency, velocity loop, jerk limit) does not overshoot;
- safety: braking to keep ``safety_distance_m`` to a tracked person in the direction of
  motion, and a contact guard (the bottom range finders) that removes any velocity
  component towards something closer than ``contact_guard_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from study_app.robot.geometry import wrap_angle
from study_app.robot.params import RobotParams
from study_app.robot.planner import Plan
from study_app.robot.robot_model import world_to_body
from study_app.robot.types import PersonEstimate, Pose, Twist, VelocityCommand


@dataclass(frozen=True, slots=True)
class Contact:
    """Nearest point of an obstacle seen by the bottom range finders.

    ``clearance_m`` is the gap to the footprint; (``direction_x``, ``direction_y``) the unit
    vector from the robot's centre towards that point.
    """

    clearance_m: float
    direction_x: float
    direction_y: float


@dataclass(frozen=True, slots=True)
class NavigatorOutput:
    """The command of one tick, plus whether a safety rule changed it."""

    command: VelocityCommand
    world_velocity: Twist
    safety_stop: bool
    safety_reason: str | None = None


def brake_speed(distance_m: float, decel_mps2: float, dt_s: float) -> float:
    """Largest speed from which a robot commanding once per ``dt_s`` can stop in ``distance_m``.

    The discrete-time form of ``sqrt(2 a d)``: a velocity held for a whole tick before the
    next command would otherwise overshoot the last few millimetres.
    """
    half = 0.5 * decel_mps2 * dt_s
    return max(0.0, math.sqrt(half * half + 2.0 * decel_mps2 * max(0.0, distance_m)) - half)


# a range-finder point counts as "on the step side" within 45 degrees of the side's normal
_SIDE_COS = math.cos(math.radians(45.0))


class Navigator:
    """Stateful PID follower; call :meth:`compute` once per tick of ``dt_s``."""

    def __init__(self, *, params: RobotParams, dt_s: float) -> None:
        if dt_s <= 0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        self.params = params
        self.dt_s = dt_s
        self.reset()

    def reset(self) -> None:
        """Forget the integral and the previous command (e.g. after a new goal)."""
        self._ix = 0.0
        self._iy = 0.0
        self._vx = 0.0
        self._vy = 0.0
        self._lateral_v = 0.0
        self._lat_wanted = 0.0
        self._held_goal: tuple[float, float] | None = None
        self._omega = 0.0

    def compute(
        self,
        *,
        pose: Pose,
        velocity: Twist,
        plan: Plan,
        people: tuple[PersonEstimate, ...] = (),
        contacts: tuple[Contact, ...] = (),
    ) -> NavigatorOutput:
        """Velocity command towards ``plan.goal`` from the estimated pose and odometry."""
        nav = self.params.navigator
        body = self.params.body
        dt = self.dt_s
        goal = plan.goal
        ex = goal.x_m - pose.x_m
        ey = goal.y_m - pose.y_m
        dist = math.hypot(ex, ey)

        if plan.stop_at_goal:
            held = self._held_goal
            same_goal = (
                held is not None
                and math.hypot(held[0] - goal.x_m, held[1] - goal.y_m) < nav.hold_deadband_m
            )
            if not same_goal:
                self._held_goal = None
            if dist < nav.hold_deadband_m and velocity.speed_mps < 0.05:
                self._held_goal = (goal.x_m, goal.y_m)
            if self._held_goal is not None and dist < nav.hold_release_m:
                # arrived: stand still rather than chase centimetres of localisation noise
                ex = ey = dist = 0.0
        else:
            self._held_goal = None
        # ---- the range finders bound the error across the direction of travel
        tx = math.cos(plan.travel_heading_rad)
        ty = math.sin(plan.travel_heading_rad)
        e_lat = -ex * ty + ey * tx
        bounded = self._wall_limited_lateral_error(e_lat, plan, tx, ty, contacts)
        if bounded != e_lat:
            ex -= (bounded - e_lat) * ty
            ey += (bounded - e_lat) * tx
            dist = math.hypot(ex, ey)
        # ---- coupled PID on the vector error
        if dist < nav.integral_zone_m:
            self._ix += ex * dt
            self._iy += ey * dt
            norm = math.hypot(self._ix, self._iy)
            if norm > nav.integral_limit_m_s > 0:
                self._ix *= nav.integral_limit_m_s / norm
                self._iy *= nav.integral_limit_m_s / norm
        else:
            self._ix = self._iy = 0.0
        vx = nav.kp_linear * ex + nav.ki_linear * self._ix - nav.kd_linear * velocity.vx_mps
        vy = nav.kp_linear * ey + nav.ki_linear * self._iy - nav.kd_linear * velocity.vy_mps

        # ---- split along / across the direction of travel
        e_lat = -ex * ty + ey * tx
        v_along = vx * tx + vy * ty
        # the base still moves towards the goal at its present speed for its lag (and the
        # half tick the odometry is old) before a braking command takes hold: that distance
        # is not room to brake in (without this a base 0.1 s later than base_lag_s ran
        # 8-10 cm past the goal and backed up onto it)
        towards_goal_mps = (velocity.vx_mps * ex + velocity.vy_mps * ey) / dist if dist > 0 else 0.0
        coasting_goal_m = max(0.0, towards_goal_mps) * (nav.base_lag_s + 0.5 * dt)
        if plan.stop_at_goal:
            # come to rest on a braking profile rather than the PID's slow exponential tail
            e_along = ex * tx + ey * ty
            v_along = math.copysign(
                min(
                    brake_speed(
                        abs(e_along) - coasting_goal_m, 0.8 * body.max_linear_accel_mps2, dt
                    ),
                    max(abs(v_along), nav.kp_lateral * abs(e_along)),
                ),
                e_along,
            )
        # lateral: own gain, low-passed (people feel wobble), then a braking profile that
        # cannot overshoot, the lateral speed limit and the lateral acceleration limit
        v_lat = nav.kp_lateral * e_lat - nav.kd_linear * (
            -velocity.vx_mps * ty + velocity.vy_mps * tx
        )
        tau = nav.lateral_smoothing_time_s
        self._lat_wanted += (v_lat - self._lat_wanted) * (dt / (tau + dt))
        # the base is still moving sideways at its present speed for its lag (and the half
        # tick the odometry is old) before a new command takes hold: that distance is not
        # room to brake in (without this the step ended 1-3.5 cm past the wall lane,
        # towards the shelf, on a base with 0.1 s of lag)
        v_lat_now = -velocity.vx_mps * ty + velocity.vy_mps * tx
        coasting_m = max(0.0, v_lat_now * math.copysign(1.0, e_lat)) * (nav.base_lag_s + 0.5 * dt)
        lat_cap = min(
            nav.max_lateral_speed_mps,
            brake_speed(abs(e_lat) - coasting_m, 0.8 * nav.max_lateral_accel_mps2, dt),
        )
        v_lat = max(-lat_cap, min(lat_cap, self._lat_wanted))
        max_dlat = nav.max_lateral_accel_mps2 * dt
        v_lat = max(self._lateral_v - max_dlat, min(self._lateral_v + max_dlat, v_lat))

        # ---- vector speed limit, lateral motion first
        cap = min(plan.speed_limit_mps, body.max_linear_speed_mps)
        if plan.stop_at_goal:
            cap = min(
                cap, brake_speed(dist - coasting_goal_m, 0.9 * body.max_linear_accel_mps2, dt)
            )
        if abs(v_lat) > cap:
            v_lat = math.copysign(cap, v_lat)
        along_cap = math.sqrt(max(0.0, cap * cap - v_lat * v_lat))
        v_along = max(-along_cap, min(along_cap, v_along))

        # ---- vector acceleration limit; lateral changes get the budget first, so that a
        # robot braking or speeding up along the aisle still stops its sideways motion in time
        max_dv = body.max_linear_accel_mps2 * dt
        prev_along = self._vx * tx + self._vy * ty
        prev_lat = -self._vx * ty + self._vy * tx
        d_lat = max(-max_dv, min(max_dv, v_lat - prev_lat))
        along_budget = math.sqrt(max(0.0, max_dv * max_dv - d_lat * d_lat))
        d_along = max(-along_budget, min(along_budget, v_along - prev_along))
        v_lat = prev_lat + d_lat
        v_along = prev_along + d_along
        vx = v_along * tx - v_lat * ty
        vy = v_along * ty + v_lat * tx

        # ---- safety
        vx, vy, safety = self._safety(pose, velocity, vx, vy, people, contacts)

        self._vx, self._vy = vx, vy
        self._lateral_v = -vx * ty + vy * tx

        # ---- heading: time-optimal profile under the angular limits, on the heading the
        # base will have once what it is turning now has gone through its lag (a real base
        # reaches a command ~0.1 s late: without this the 60 degree turn overshoots by ~6)
        e_th = wrap_angle(goal.theta_rad - pose.theta_rad - velocity.omega_radps * nav.base_lag_s)
        w_max = body.max_angular_speed_radps
        alpha = body.max_angular_accel_radps2
        if abs(e_th) < math.radians(1.0):
            omega = nav.kp_angular * e_th
        else:
            omega = math.copysign(
                min(
                    w_max,
                    math.sqrt(2.0 * nav.angular_decel_fraction * alpha * abs(e_th)),
                    # close the rest within the tick and the lag, not within one tick:
                    # a late base would otherwise overshoot and ring around the goal
                    abs(e_th) / (dt + nav.base_lag_s),
                ),
                e_th,
            )
        omega = max(self._omega - alpha * dt, min(self._omega + alpha * dt, omega))
        omega = max(-w_max, min(w_max, omega))
        self._omega = omega

        return NavigatorOutput(
            command=world_to_body(vx, vy, omega, self.command_heading_rad(pose, omega)),
            world_velocity=Twist(vx, vy, omega),
            safety_stop=safety,
        )

    def _wall_limited_lateral_error(
        self,
        e_lat: float,
        plan: Plan,
        tx: float,
        ty: float,
        contacts: tuple[Contact, ...],
    ) -> float:
        """The lateral error, bounded by what the bottom range finders see on the step side.

        Stepped aside, the robot keeps ``wall_clearance_m`` to the shelf. The goal is placed
        from the estimated pose, and the estimate can be off by a centimetre (a LiDAR
        localisation bias, odometry resolved at a turning heading): the range finders
        measure the gap itself, so the robot never aims closer than that clearance to
        anything on the side it stepped to, and moves off again if it got closer than the
        lane tolerance while holding still (a held goal otherwise freezes the error).
        """
        if plan.step_side is None or not contacts:
            return e_lat
        side = 1.0 if plan.step_side == "left" else -1.0
        nx, ny = -ty * side, tx * side  # unit vector towards the step side
        room = math.inf
        for contact in contacts:
            if contact.direction_x * nx + contact.direction_y * ny >= _SIDE_COS:
                room = min(room, contact.clearance_m - self.params.planner.wall_clearance_m)
        if not math.isfinite(room):
            return e_lat
        if e_lat == 0.0 and room > -self.params.planner.lane_tolerance_m:
            return e_lat  # holding still, close enough: do not chase millimetres
        return side * min(side * e_lat, room)

    def command_heading_rad(self, pose: Pose, omega_radps: float) -> float:
        """Heading to resolve a world velocity into the body frame at.

        An omni base executes the body-frame command while it keeps turning: resolved at
        the present heading, a 0.4 m/s slide with a 1 rad/s turn would drift ~3 cm/s
        sideways (towards the shelf, for the open rotation). The middle of the window in
        which the command acts is ``command_frame_lead_s`` ahead.
        """
        return pose.theta_rad + omega_radps * self.params.navigator.command_frame_lead_s

    def _safety(
        self,
        pose: Pose,
        velocity: Twist,
        vx: float,
        vy: float,
        people: tuple[PersonEstimate, ...],
        contacts: tuple[Contact, ...],
    ) -> tuple[float, float, bool]:
        nav = self.params.navigator
        body = self.params.body
        limited = False
        speed = math.hypot(vx, vy)
        if speed > 1e-3:
            ux, uy = vx / speed, vy / speed
            reach = body.footprint_radius_m + nav.people_safety_radius_m
            allowed = speed
            for person in people:
                rx = person.x_m - pose.x_m
                ry = person.y_m - pose.y_m
                along = rx * ux + ry * uy
                across = abs(-rx * uy + ry * ux)
                if along <= 0.0 or across >= reach:
                    continue
                gap = along - math.sqrt(reach * reach - across * across) - nav.safety_distance_m
                allowed = min(allowed, math.sqrt(2.0 * body.max_linear_accel_mps2 * max(0.0, gap)))
            if allowed < speed - 0.02:
                # braking harder than the comfort limit is allowed here: it is the safety stop
                vx *= allowed / speed
                vy *= allowed / speed
                limited = True
        scale = 1.0
        for contact in contacts:
            # approach speed towards an obstacle: what still lets the base brake before the
            # guard distance, and never more than closes the gap within this tick
            # the base still moves at its present speed for its lag before a new command
            # takes hold: that distance is not room to brake in
            coasting = max(
                0.0, velocity.vx_mps * contact.direction_x + velocity.vy_mps * contact.direction_y
            )
            room = contact.clearance_m - nav.contact_guard_m - coasting * nav.base_lag_s
            allowed = (
                0.0
                if room <= 0.0
                else min(math.sqrt(body.max_linear_accel_mps2 * room), room / self.dt_s)
            )
            towards = vx * contact.direction_x + vy * contact.direction_y
            if towards > allowed + 0.01:
                # slow down along the commanded direction; removing only the component
                # towards this obstacle would leave one towards another (the shelf)
                scale = min(scale, allowed / towards)
        if scale < 1.0:
            vx *= scale
            vy *= scale
            limited = True
        return vx, vy, limited

    def held_still(self) -> None:
        """A zero command went out instead of this navigator's (the inputs went stale): the
        next command starts from rest, within the acceleration limits, not from the speed
        before (0 to 0.6 m/s in one tick after a 0.5 s stall)."""
        self._vx = self._vy = self._lateral_v = self._omega = 0.0

    def apply_override(self, vx_mps: float, vy_mps: float, travel_heading_rad: float) -> None:
        """The safety layer changed the command: start the next tick from what was sent."""
        self._vx, self._vy = vx_mps, vy_mps
        tx = math.cos(travel_heading_rad)
        ty = math.sin(travel_heading_rad)
        self._lateral_v = -vx_mps * ty + vy_mps * tx
