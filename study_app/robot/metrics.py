"""Crossing metrics from a task's telemetry: the one function the CLI and the app both use.

``crossing_metrics(samples, world=..., aisle=..., condition=...)`` works on any list of
:class:`~study_app.robot.types.TelemetrySample` of one task in one aisle - simulated or a
real robot's - and returns :class:`~study_app.robot.types.CrossingMetrics`.

Definitions (times in seconds from the first sample):

- *direction of travel*: along the aisle, in the direction the robot moved through it;
  *yaw*: body heading relative to it, positive towards the open side (away from the wall
  the robot stepped to);
- *crossing*: the moment the person's centre passes the robot's centre along the aisle
  (interpolated between samples);
- clearances are gaps between the robot's disc and the person's ellipse (or the walls),
  re-evaluated at 5 sub-steps between samples when the two are close;
- ``lateral_jitter_m``: RMS of the lateral position about its 1 s centred moving average,
  over the free-navigation, approach, slide, pass and wait parts (windows that contain a
  step or a return to the middle are left out).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, TypeGuard

import numpy as np

from study_app.robot.contacts import contact_events, truth_people
from study_app.robot.geometry import ellipse_circle_clearance, wrap_angle
from study_app.robot.observed_person import judged_on, observed_person, sensed_people
from study_app.robot.planner.phases import GOAL_OCCUPIED_NOTE
from study_app.robot.planner.step_slide_rotate import turn_duration_s
from study_app.robot.types import (
    Condition,
    CrossingMetrics,
    PersonMetrics,
    PersonState,
    TelemetrySample,
)
from study_app.robot.world import Aisle, World

STEP_PHASES = ("slow_down", "step")
JITTER_PHASES = ("free", "approach", "slide", "pass", "wait")


def _interp(t0: float, v0: float, t1: float, v1: float, t: float) -> float:
    return v0 if t1 == t0 else v0 + (v1 - v0) * (t - t0) / (t1 - t0)


def _person_clearance(person: PersonState, x: float, y: float, radius_m: float) -> float:
    angle = person.heading_rad + math.pi / 2 + person.shoulder_turn_rad
    return ellipse_circle_clearance(
        person.x_m, person.y_m, angle, person.breadth_m / 2, person.depth_m / 2, x, y, radius_m
    )


# Slack of the cheap lower bounds below: the exact gap is computed in floats, through a
# rotation and an iteration whose rounding is ~1e-15 m; a bound this much lower is still a
# true bound.
_BOUND_SLACK_M = 1e-9
_REFINE_BELOW_M = 1.0  # sub-steps are evaluated between samples closer than this
_SUBSTEPS = 4  # interpolated instants between two samples


def _fine_min_clearance(
    samples: Sequence[TelemetrySample],
    radius_m: float,
    persons: Sequence[PersonState | None] | None = None,
) -> float | None:
    """Smallest person-robot gap over the task, with 4 interpolated sub-steps between samples
    closer than 1 m. ``persons`` (default: each sample's ``person_truth`` and its carried
    ``clearance_person_m``) is one person's state per sample, for a multi-person task.

    Exactly the minimum over every sample and sub-step: an exact ellipse gap is skipped only
    where a positive lower bound (centre distance less the longer semi-axis and the radius:
    the disc's centre is then outside the ellipse's circumscribed circle) shows it cannot be
    below the smallest gap found. A minimum does not depend on the order it is taken in, so
    the closest samples go first. The bounds are taken over all samples at once (numpy);
    the exact gaps, where needed, one by one as before.
    """
    count = len(samples)
    carried: Sequence[float | None]
    if persons is None:
        persons = [s.person_truth for s in samples]
        carried = [s.clearance_person_m for s in samples]
    else:
        carried = [None] * count
    here = [p is not None and p.behaviour != "done" for p in persons]  # gone: left the scene
    if not any(here):
        return None
    shown = [p if p is not None else _NOBODY for p in persons]
    poses = [s.robot_pose for s in samples]
    px = np.array([p.x_m for p in shown])
    py = np.array([p.y_m for p in shown])
    rx = np.array([r.x_m for r in poses])
    ry = np.array([r.y_m for r in poses])
    semi = np.array([max(p.breadth_m, p.depth_m) / 2 for p in shown])
    present = np.array(here)
    centre = np.hypot(rx - px, ry - py)
    reach = semi + radius_m + _BOUND_SLACK_M
    sample_bound = np.where(present, centre - reach, np.inf)
    gaps: list[float | None] = [None] * count  # exact gaps computed so far
    best = math.inf
    uncarried: list[int] = []
    for i in np.flatnonzero(present).tolist():
        c = carried[i]
        if c is not None:
            gaps[i] = c
            best = min(best, c)
        else:
            uncarried.append(i)
    if uncarried:
        order = np.asarray(uncarried)[np.argsort(sample_bound[uncarried], kind="stable")]
        for i in order.tolist():  # closest first; once one cannot beat the best, none can
            bound = float(sample_bound[i])
            if bound > 0.0 and bound >= best:
                break
            c = _person_clearance(shown[i], poses[i].x_m, poses[i].y_m, radius_m)
            gaps[i] = c
            best = min(best, c)
    if count < 2:
        return best
    # sub-steps between consecutive samples of a present person, where close: the relative
    # position moves on a straight line between two samples, so its length there is at least
    # (d0 + d1 - |change|) / 2
    change = np.hypot(np.diff(rx - px), np.diff(ry - py))
    interval_bound = (centre[:-1] + centre[1:] - change) / 2 - reach[1:]
    both = present[:-1] & present[1:]
    candidates = np.flatnonzero(both & ~((interval_bound > 0.0) & (interval_bound >= best)))
    for j in candidates.tolist():
        i = j + 1
        bound = float(interval_bound[j])
        if bound > 0.0 and bound >= best:
            continue
        p0, p1 = shown[j], shown[i]
        r0, r1 = poses[j], poses[i]
        c = gaps[i]
        if c is None:
            if float(sample_bound[i]) >= _REFINE_BELOW_M:
                continue  # the sample is at least 1 m away: not refined
            c = _person_clearance(p1, r1.x_m, r1.y_m, radius_m)
            gaps[i] = c
            best = min(best, c)
        if c >= _REFINE_BELOW_M:
            continue
        a_m = p1.breadth_m / 2
        b_m = p1.depth_m / 2
        sub_reach = float(reach[i])
        # interpolate the body's axis, modulo pi: an ellipse turned by half a turn is the
        # same body (a person turning round flips their heading, not their shoulders)
        body0 = p0.heading_rad + p0.shoulder_turn_rad
        body1 = p1.heading_rad + p1.shoulder_turn_rad
        delta = wrap_angle(2.0 * (body1 - body0)) / 2.0
        for k in range(1, _SUBSTEPS + 1):
            f = k / (_SUBSTEPS + 1)
            mx = p0.x_m + f * (p1.x_m - p0.x_m)
            my = p0.y_m + f * (p1.y_m - p0.y_m)
            x = r0.x_m + f * (r1.x_m - r0.x_m)
            y = r0.y_m + f * (r1.y_m - r0.y_m)
            bound = math.hypot(x - mx, y - my) - sub_reach
            if bound > 0.0 and bound >= best:
                continue
            # the body axis as a PersonState with no shoulder turn would give it
            angle = (body0 + f * delta) + math.pi / 2 + 0.0
            best = min(best, ellipse_circle_clearance(mx, my, angle, a_m, b_m, x, y, radius_m))
    return best


# a stand-in for "nobody" in the arrays above (masked out by ``present``)
def _in_scene(person: PersonState | None) -> TypeGuard[PersonState]:
    """Present: entered and not yet gone (someone who left is nobody's neighbour)."""
    return person is not None and person.behaviour not in ("absent", "done")


_NOBODY = PersonState(0.0, 0.0, 0.0, 0.0, 0.0, behaviour="absent")


@dataclass(frozen=True, slots=True)
class PersonExpectation:
    """What a scenario's person was meant to do (the metrics cannot read it from telemetry).

    ``passes``: walks towards or overtakes the robot all the way (so must get past);
    ``alone_s``: their walk's duration with nobody in the aisle (for the delay).
    """

    passes: bool = True
    alone_s: float = math.inf


PERSONAL_SPACE_M = 1.2  # Hall's personal distance (centre to centre)
INTIMATE_SPACE_M = 0.45  # Hall's intimate distance
WAITING_PHASES = ("wait", "yield", "wait_standing", "yield_outside", "back_out", "blocked")


def crossing_metrics(
    samples: Sequence[TelemetrySample],
    *,
    world: World,
    aisle: str,
    condition: Condition,
    robot_radius_m: float = 0.27,
    collision_clearance_m: float = 0.0,
    stopped_speed_mps: float = 0.05,
    middle_tolerance_m: float = 0.03,
    people: Sequence[PersonExpectation] = (),
    max_s: float | None = None,
    rotation_angle_deg: float = 60.0,
    rotation_enabled: bool | None = None,
) -> CrossingMetrics:
    """Measure one task: the crossing of the first person met, and everyone's fate.

    ``rotation_angle_deg`` is the rotation the robot was to show (the paper's 60 degrees,
    ``PlannerParams.rotation_angle_deg``): it is done within 5 % of that angle.
    ``rotation_enabled`` whether it was to show one at all (the effective
    ``PlannerParams.rotation_enabled``; ``None``: as ``condition`` says).

    The keys of the one-person crossing (paper Sec. 4) are measured on the first person the
    robot met (the first to pass it along the aisle); ``min_clearance_m`` and ``collision``
    cover everybody. Beyond them: per-person results (``people``), path length and
    efficiency, acceleration and jerk, minimum time to collision, time in personal (1.2 m)
    and intimate (0.45 m) space, the robot's speed near people, ``blocked`` (the robot gave
    up, or was still waiting when ``max_s`` ran out) and ``deadlock`` (the task timed out
    with the robot short of its goal or someone not past), after SocNavBench, HuNavSim and
    Francis et al. 2023. ``people`` gives what each person meant to do (scenario files).
    """
    if len(samples) < 2:
        raise ValueError(f"crossing_metrics needs at least 2 samples, got {len(samples)}")
    count = max(len(s.all_people()) for s in samples)
    lane = world.aisle(aisle)
    # one track per person (their state at each sample, None while absent); a one-person
    # task reads ``person_truth`` and its carried clearance directly; without outside truth
    # the person is rebuilt from the robot's people tracker
    observed = observed_person(samples, lane) if count == 0 else None
    tracks = (
        [_person_track(samples, k) for k in range(count)]
        if count > 1
        else [[s.person_truth for s in samples]]
    )
    first = _first_met(samples, tracks, lane) if count > 1 else 0
    base = _crossing_metrics_one(
        samples,
        world=world,
        aisle=aisle,
        condition=condition,
        robot_radius_m=robot_radius_m,
        collision_clearance_m=collision_clearance_m,
        stopped_speed_mps=stopped_speed_mps,
        middle_tolerance_m=middle_tolerance_m,
        rotation_angle_deg=rotation_angle_deg,
        track=tracks[first] if count > 1 else (None if observed is None else observed.states),
    )
    dt = samples[1].t_s - samples[0].t_s
    expectations = list(people) + [PersonExpectation()] * max(0, count - len(people))
    per_person = [
        _person_metrics(
            k,
            samples,
            tracks[k] if count > 1 else None,
            expectations[k],
            robot_radius_m,
            collision_clearance_m,
            dt,
        )
        for k in range(count)
    ]
    clearances = [p.min_clearance_m for p in per_person if p.min_clearance_m is not None]
    min_clearance = min(clearances) if clearances else base.min_clearance_m
    collision = base.collision or any(p.collision for p in per_person)
    # contacts and the social measures: on everyone the robot tracked when there is no truth
    people_of = truth_people if observed is None else sensed_people
    social = _social_metrics(samples, robot_radius_m, dt, people_of)
    phases = [s.phase for s in samples]
    timed_out = max_s is not None and samples[-1].t_s - samples[0].t_s >= max_s - 1.5 * dt
    blocked_i = next((i for i, ph in enumerate(phases) if ph == "blocked"), None)
    blocked_reason = None
    if blocked_i is not None:
        blocked_reason = samples[blocked_i].planner_note or "the robot gave up"
    elif not base.reached_goal and phases[-1] in WAITING_PHASES:
        limit = f"max_s ({max_s:.0f} s)" if max_s is not None else "the task"
        note = samples[-1].planner_note
        blocked_reason = f"still waiting ({phases[-1]}) when {limit} ran out" + (
            f": {note}" if note else ""
        )
    not_past = any(p.got_past is False for p in per_person)
    deadlock = (timed_out or max_s is None) and (not base.reached_goal or not_past)
    reasons: list[str] = []
    for sample in samples:
        if sample.safety_reason:
            short = sample.safety_reason.split(" in ")[0]
            if short not in reasons and len(reasons) < 10:
                reasons.append(short)
    touches = contact_events(samples, robot_radius_m=robot_radius_m, people_of=people_of)
    measured = replace(
        base,
        contacts=len(touches),
        goal_occupied=any(
            s.planner_note is not None and s.planner_note.startswith(GOAL_OCCUPIED_NOTE)
            for s in samples
        ),
        moving_contacts=sum(1 for c in touches if c.moving),
        contact_robot_speeds_mps=tuple(c.robot_speed_mps for c in touches),
        collision=bool(collision),
        min_clearance_m=min_clearance,
        blocked=blocked_reason is not None,
        blocked_reason=blocked_reason,
        deadlock=bool(deadlock and blocked_i is None),
        rotation_timing=_rotation_timing(
            base,
            condition.rotation if rotation_enabled is None else rotation_enabled,
            rotation_angle_deg,
        ),
        person_delay_s=per_person[first].delay_s if per_person else None,
        safety_stop_reasons=tuple(reasons),
        people=tuple(per_person) if people else (),
        **social,
    )
    return judged_on(observed, samples, lane, measured)


TURN_60_DEG_S = 1.57  # time-optimal 60 degree turn at 1 rad/s, 2 rad/s^2 (docs/paper.md §2)
ROTATION_DONE_FRACTION = 0.95  # the rotation is done within 5 % of its angle


def _turn_s(rotation_angle_deg: float) -> float:
    """How long the turn takes: the paper's 60 degrees' 1.57 s, scaled by the time-optimal
    profile of the same base for another angle (a condition may set it)."""

    def profile(angle_deg: float) -> float:
        return turn_duration_s(math.radians(angle_deg), max_speed_radps=1.0, accel_radps2=2.0)

    return TURN_60_DEG_S * profile(rotation_angle_deg) / profile(60.0)


def _rotation_timing(
    m: CrossingMetrics, rotation_enabled: bool, rotation_angle_deg: float
) -> str | None:
    """In time, or why not (item 4 of issues 9 and 21)."""
    if not rotation_enabled:
        return None
    if m.crossing_s is None:
        return "no crossing: nobody passed the robot"
    if m.rotation_start_s is None:
        return (
            "not started: the robot did not cross this person stepped aside (it yielded, "
            "waited, or they stood or walked its way)"
        )
    reached = ROTATION_DONE_FRACTION * rotation_angle_deg
    at_crossing = m.heading_at_crossing_deg
    if m.rotation_done_before_crossing_s is not None and m.rotation_done_before_crossing_s > 0:
        if at_crossing is not None and at_crossing < reached:
            return (
                f"not held: the body was back to {at_crossing:.0f} deg at the crossing (the "
                f"rotation is {rotation_angle_deg:.0f} deg)"
            )
        return "in time"
    if m.rotation_done_before_crossing_s is None and m.max_heading_deg < reached:
        return (
            f"not reached: the body turned at most {m.max_heading_deg:.0f} deg of the "
            f"{rotation_angle_deg:.0f} deg rotation"
        )
    left = m.crossing_s - m.rotation_start_s
    turn_s = _turn_s(rotation_angle_deg)
    if left < turn_s:
        return (
            f"late: the rotation could start only {left:.2f} s before the crossing (the turn "
            f"takes about {turn_s:.2f} s): the person was that close when the step ended"
        )
    return "late: the person sped up after the rotation started"


def _person_track(samples: Sequence[TelemetrySample], k: int) -> list[PersonState | None]:
    """Person ``k``'s state at each sample (None where absent)."""
    out: list[PersonState | None] = []
    for s in samples:
        everyone = s.all_people()
        person = everyone[k] if k < len(everyone) else None
        if person is not None and person.behaviour == "absent":
            person = None
        out.append(person)
    return out


def _first_met(
    samples: Sequence[TelemetrySample], tracks: list[list[PersonState | None]], lane: Aisle
) -> int:
    """Index of the first person whose centre passed the robot's along the aisle."""
    best_t = math.inf
    best = 0
    for k, track in enumerate(tracks):
        previous: float | None = None
        for s, p in zip(samples, track, strict=True):
            if p is None:
                previous = None
                continue
            gap = (
                lane.to_frame(p.x_m, p.y_m)[0]
                - lane.to_frame(s.robot_pose.x_m, s.robot_pose.y_m)[0]
            )
            if previous is not None and (previous > 0) != (gap > 0):
                if s.t_s < best_t:
                    best_t, best = s.t_s, k
                break
            previous = gap
    if math.isinf(best_t):
        entered = [
            next((s.t_s for s, p in zip(samples, track, strict=True) if p is not None), math.inf)
            for track in tracks
        ]
        best = min(range(len(tracks)), key=lambda k: entered[k])
    return best


def _person_metrics(
    index: int,
    samples: Sequence[TelemetrySample],
    track: Sequence[PersonState | None] | None,
    expectation: PersonExpectation,
    radius_m: float,
    collision_clearance_m: float,
    dt: float,
) -> PersonMetrics:
    """One person's results; ``track`` is their state per sample (None: the samples'
    ``person_truth``, with its carried clearance)."""
    clearance = _fine_min_clearance(samples, radius_m, track)
    persons = track if track is not None else [s.person_truth for s in samples]
    present = [(s.t_s, p) for s, p in zip(samples, persons, strict=True) if p is not None]
    entered = present[0][0] if present else None
    done_t = next((t for t, p in present if p.behaviour == "done"), None)
    got_past = (done_t is not None) if expectation.passes else None
    delay = None
    if done_t is not None and entered is not None and math.isfinite(expectation.alone_s):
        delay = round(max(0.0, done_t - entered - expectation.alone_s), 2)
    moving = [p.speed_mps for _, p in present if p.behaviour not in ("done", "stand")]
    cruise = 0.8 * max(moving) if moving else 0.0
    started = next((i for i, v in enumerate(moving) if v >= cruise), None)
    min_speed = min(moving[started:]) if moving and started is not None else None
    waited = dt * sum(
        1 for _, p in present if p.speed_mps < 0.05 and p.behaviour not in ("done", "stand")
    )
    personal = intimate = 0.0
    for s, p in zip(samples, persons, strict=True):
        if not _in_scene(p):
            continue
        d = math.hypot(p.x_m - s.robot_pose.x_m, p.y_m - s.robot_pose.y_m)
        personal += dt if d < PERSONAL_SPACE_M else 0.0
        intimate += dt if d < INTIMATE_SPACE_M else 0.0
    return PersonMetrics(
        index=index,
        collision=clearance is not None and clearance <= collision_clearance_m,
        min_clearance_m=None if clearance is None else round(clearance, 4),
        got_past=got_past,
        delay_s=delay,
        min_speed_mps=None if min_speed is None else round(min_speed, 3),
        waited_s=round(waited, 2),
        personal_space_s=round(personal, 2),
        intimate_space_s=round(intimate, 2),
    )


def _social_metrics(
    samples: Sequence[TelemetrySample],
    radius_m: float,
    dt: float,
    people_of: Callable[[TelemetrySample], Sequence[tuple[int, PersonState]]],
) -> dict[str, Any]:  # keyword arguments of CrossingMetrics (floats or None)
    """Path, smoothness, time to collision and proxemics of the robot over the task."""
    end = next((i for i, s in enumerate(samples) if i > 0 and s.phase == "idle"), len(samples))
    part = samples[: max(2, end)]
    path = 0.0
    for a, b in zip(part, part[1:], strict=False):
        path += math.hypot(b.robot_pose.x_m - a.robot_pose.x_m, b.robot_pose.y_m - a.robot_pose.y_m)
    straight = math.hypot(
        part[-1].robot_pose.x_m - part[0].robot_pose.x_m,
        part[-1].robot_pose.y_m - part[0].robot_pose.y_m,
    )
    accels: list[tuple[float, float]] = []
    for a, b in zip(part, part[1:], strict=False):
        accels.append(
            (
                (b.robot_velocity.vx_mps - a.robot_velocity.vx_mps) / dt,
                (b.robot_velocity.vy_mps - a.robot_velocity.vy_mps) / dt,
            )
        )
    acc = [math.hypot(*a) for a in accels]
    jerk = [
        math.hypot(b[0] - a[0], b[1] - a[1]) / dt for a, b in zip(accels, accels[1:], strict=False)
    ]
    min_ttc: float | None = None
    personal = intimate = 0.0
    near_speeds: list[float] = []
    for s in samples:
        r = s.robot_pose
        nearest = math.inf
        for _, p in people_of(s):
            if not _in_scene(p):
                continue
            rx, ry = p.x_m - r.x_m, p.y_m - r.y_m
            d = math.hypot(rx, ry)
            nearest = min(nearest, d)
            if d > 4.0 or d == 0.0:
                continue
            rvx = p.vx_mps - s.robot_velocity.vx_mps
            rvy = p.vy_mps - s.robot_velocity.vy_mps
            closing = -(rx * rvx + ry * rvy) / d
            if closing > 0.05:
                if min_ttc is not None:
                    # the gap is at least the centre distance less the longer semi-axis and
                    # the radius: skip the exact gap where that cannot give a shorter time
                    bound = d - max(p.breadth_m, p.depth_m) / 2 - radius_m - _BOUND_SLACK_M
                    if bound > 0.0 and bound / closing >= min_ttc:
                        continue
                gap = max(0.0, _person_clearance(p, r.x_m, r.y_m, radius_m))
                ttc = gap / closing
                min_ttc = ttc if min_ttc is None else min(min_ttc, ttc)
        if nearest < PERSONAL_SPACE_M:
            personal += dt
            near_speeds.append(s.robot_velocity.speed_mps)
        if nearest < INTIMATE_SPACE_M:
            intimate += dt

    def rms(values: list[float]) -> float | None:
        return round(math.sqrt(sum(v * v for v in values) / len(values)), 3) if values else None

    return {
        "path_length_m": round(path, 3),
        "path_efficiency": round(straight / path, 3) if path > 0 else None,
        "max_accel_mps2": round(max(acc), 3) if acc else None,
        "rms_accel_mps2": rms(acc),
        "max_jerk_mps3": round(max(jerk), 3) if jerk else None,
        "rms_jerk_mps3": rms(jerk),
        "min_time_to_collision_s": None if min_ttc is None else round(min_ttc, 3),
        "personal_space_s": round(personal, 2),
        "intimate_space_s": round(intimate, 2),
        "robot_speed_near_people_mps": (
            round(sum(near_speeds) / len(near_speeds), 3) if near_speeds else None
        ),
    }


def _crossing_metrics_one(
    samples: Sequence[TelemetrySample],
    *,
    world: World,
    aisle: str,
    condition: Condition,
    robot_radius_m: float = 0.27,
    collision_clearance_m: float = 0.0,
    stopped_speed_mps: float = 0.05,
    middle_tolerance_m: float = 0.03,
    track: Sequence[PersonState | None] | None = None,
    rotation_angle_deg: float = 60.0,
) -> CrossingMetrics:
    """Measure one crossing task (one person: ``person_truth``, or ``track``).

    Parameters
    ----------
    samples
        The task's telemetry, in time order (at least two samples).
    world, aisle
        The map and the name of the aisle the crossing happened in.
    condition
        The 2 x 2 cell the robot ran (reported back as ``condition``).
    robot_radius_m
        Footprint radius, for clearances the samples do not carry.
    collision_clearance_m
        A gap at or below this counts as a collision (0 = touching).
    stopped_speed_mps
        Below this the robot counts as stopped.
    middle_tolerance_m
        "Returned to the middle" means within this of the aisle's centre line.

    Raises
    ------
    ValueError
        Fewer than two samples, or an unknown aisle.
    """
    if len(samples) < 2:
        raise ValueError(f"crossing_metrics needs at least 2 samples, got {len(samples)}")
    lane = world.aisle(aisle)
    persons = track if track is not None else [s.person_truth for s in samples]
    t0 = samples[0].t_s
    dt = samples[1].t_s - samples[0].t_s
    times = [s.t_s - t0 for s in samples]
    frames = [lane.to_frame(s.robot_pose.x_m, s.robot_pose.y_m) for s in samples]
    forward = frames[-1][0] >= frames[0][0]
    sign_s = 1.0 if forward else -1.0
    travel_heading = lane.heading_rad if forward else wrap_angle(lane.heading_rad + math.pi)
    s_robot = [sign_s * f[0] for f in frames]
    l_robot = [sign_s * f[1] for f in frames]
    speeds = [s.robot_velocity.speed_mps for s in samples]

    # ---- step
    step_i = next((i for i, s in enumerate(samples) if s.phase in STEP_PHASES), None)
    step_start_s = step_side = step_distance = step_end_s = None
    step_end_i = None
    if step_i is not None:
        step_start_s = times[step_i]
        step_side = samples[step_i].step_side
        person = persons[step_i]
        if person is not None:
            pose = samples[step_i].robot_pose
            step_distance = math.hypot(person.x_m - pose.x_m, person.y_m - pose.y_m)
        step_end_i = next(
            (i for i in range(step_i, len(samples)) if samples[i].phase not in STEP_PHASES), None
        )
        if step_end_i is not None:
            step_end_s = times[step_end_i]
    open_sign = -1.0 if step_side == "left" else 1.0
    yaw = [
        open_sign * math.degrees(wrap_angle(s.robot_pose.theta_rad - travel_heading))
        for s in samples
    ]

    # ---- crossing
    crossing_s = heading_at_crossing = speed_at_crossing = None
    crossing_i = None
    person_s: list[float | None] = []
    for p in persons:
        person_s.append(None if p is None else sign_s * lane.to_frame(p.x_m, p.y_m)[0])
    for i in range(1, len(samples)):
        a, b = person_s[i - 1], person_s[i]
        if a is None or b is None:
            continue
        gap0 = a - s_robot[i - 1]
        gap1 = b - s_robot[i]
        if gap0 > 0 >= gap1:
            f = gap0 / (gap0 - gap1)
            crossing_s = times[i - 1] + f * (times[i] - times[i - 1])
            heading_at_crossing = yaw[i - 1] + f * (yaw[i] - yaw[i - 1])
            speed_at_crossing = speeds[i - 1] + f * (speeds[i] - speeds[i - 1])
            crossing_i = i
            break
    person_got_past = False
    if crossing_i is not None:
        person_got_past = any(
            ps is not None and ps < s_robot[j] - 0.5
            for j, ps in enumerate(person_s[crossing_i:], start=crossing_i)
        )

    # ---- rotation
    rot_i = next((i for i, s in enumerate(samples) if s.rotation_state == "rotating"), None)
    rotation_start_s = rotation_t_cross = rotation_done_before = None
    if rot_i is not None:
        rotation_start_s = times[rot_i]
        rotation_t_cross = samples[rot_i].t_cross_s
        end_i = next(
            (
                i
                for i in range(rot_i, len(samples))
                if samples[i].rotation_state in ("unwinding", "none")
            ),
            len(samples),
        )
        # done = within 5 % of the rotation the robot was to show, not of however far it got
        # (a turn cut off at 2 degrees once counted as "done" at 1.9)
        target = ROTATION_DONE_FRACTION * rotation_angle_deg
        reach_s = None
        for i in range(max(rot_i, 1), end_i):
            if yaw[i] >= target:
                reach_s = _interp(yaw[i - 1], times[i - 1], yaw[i], times[i], target)
                break
        if reach_s is not None and crossing_s is not None:
            rotation_done_before = crossing_s - reach_s

    # ---- slide, stops, goal
    slide_distance = None
    if step_end_i is not None and crossing_i is not None and crossing_s is not None:
        s_cross = _interp(
            times[crossing_i - 1],
            s_robot[crossing_i - 1],
            times[crossing_i],
            s_robot[crossing_i],
            crossing_s,
        )
        slide_distance = s_cross - s_robot[step_end_i]
    goal_i = next((i for i in range(1, len(samples)) if samples[i].phase == "idle"), None)
    reached_goal = goal_i is not None
    time_to_goal = times[goal_i] if goal_i is not None else None
    stop_end = goal_i if goal_i is not None else len(samples)
    if goal_i is not None:
        # the last ticks of braking onto the goal are arriving, not stopping (the planner
        # declares "idle" from the measured speed, which may lag the true one by a tick)
        rest = samples[goal_i].robot_pose
        while stop_end > 0 and samples[stop_end - 1].robot_pose.distance_to(rest) < 0.05:
            stop_end -= 1
    robot_stopped = 0.0
    if step_i is not None:
        robot_stopped = dt * sum(
            1 for i in range(step_i, stop_end) if speeds[i] < stopped_speed_mps
        )
    after = crossing_i if crossing_i is not None else step_end_i
    returned = False
    if after is not None:
        returned = any(abs(l_robot[i]) <= middle_tolerance_m for i in range(after, len(samples)))

    # ---- lateral jitter about a 1 s centred moving average
    half = max(1, round(0.5 / dt)) if dt > 0 else 5
    residuals = []
    in_scope = [s.phase in JITTER_PHASES for s in samples]
    for i in range(half, len(samples) - half):
        # only where the whole window is steady motion: a deliberate step or return is not
        # wobble
        if not all(in_scope[i - half : i + half + 1]):
            continue
        window = l_robot[i - half : i + half + 1]
        residuals.append(l_robot[i] - sum(window) / len(window))
    jitter = math.sqrt(sum(r * r for r in residuals) / len(residuals)) if residuals else 0.0

    # ---- the person
    person_speeds = [(i, p.speed_mps) for i, p in enumerate(persons) if p is not None]
    person_min_speed = None
    person_waited = 0.0
    max_turn = None
    if person_speeds:
        cruise = 0.8 * max(v for _, v in person_speeds)
        started = next((k for k, (_, v) in enumerate(person_speeds) if v >= cruise), None)
        if started is not None:
            end_t = (crossing_s + 1.0) if crossing_s is not None else math.inf
            # a walk that ends within that second is not the person slowing down
            window_speeds = [
                v
                for i, v in person_speeds[started:]
                if times[i] <= end_t and getattr(persons[i], "behaviour", "") != "done"
            ]
            person_min_speed = min(window_speeds) if window_speeds else None
            person_waited = dt * sum(
                1
                for i, v in person_speeds[started:]
                if v < stopped_speed_mps and getattr(persons[i], "behaviour", "") != "done"
            )
        max_turn = max(math.degrees(abs(p.shoulder_turn_rad)) for p in persons if p is not None)

    clearances_wall = [s.clearance_wall_m for s in samples if s.clearance_wall_m is not None]
    min_wall = min(clearances_wall) if clearances_wall else None
    min_clearance = _fine_min_clearance(samples, robot_radius_m, track)
    collision = (min_clearance is not None and min_clearance <= collision_clearance_m) or (
        min_wall is not None and min_wall <= collision_clearance_m
    )

    def r(value: float | None, digits: int = 3) -> float | None:
        return None if value is None else round(float(value), digits)

    return CrossingMetrics(
        condition=condition,
        collision=bool(collision),
        min_clearance_m=r(min_clearance, 4),
        min_wall_clearance_m=r(min_wall, 4),
        step_start_s=r(step_start_s),
        step_start_distance_m=r(step_distance),
        step_side=step_side,
        step_end_s=r(step_end_s),
        rotation_start_s=r(rotation_start_s),
        rotation_start_t_cross_s=r(rotation_t_cross),
        crossing_s=r(crossing_s),
        heading_at_crossing_deg=r(heading_at_crossing, 2),
        max_heading_deg=round(max(abs(v) for v in yaw), 2),
        rotation_done_before_crossing_s=r(rotation_done_before),
        robot_speed_at_crossing_mps=r(speed_at_crossing),
        slide_distance_m=r(slide_distance),
        robot_stopped_s=round(robot_stopped, 2),
        lateral_jitter_m=round(jitter, 5),
        returned_to_middle=bool(returned),
        reached_goal=bool(reached_goal),
        time_to_goal_s=r(time_to_goal, 2),
        person_min_speed_mps=r(person_min_speed),
        person_waited_s=round(person_waited, 2),
        person_max_shoulder_turn_deg=r(max_turn, 1),
        person_got_past=bool(person_got_past),
        tracking_lost_s=round(dt * sum(1 for s in samples if s.tracking_lost), 2),
        localisation_jumps=sum(
            1
            for i, s in enumerate(samples)
            if s.localisation_jump and (i == 0 or not samples[i - 1].localisation_jump)
        ),
        safety_stops_s=round(dt * sum(1 for s in samples if s.safety_stop), 2),
    )
