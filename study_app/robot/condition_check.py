"""Did the robot show the session's condition, and did its sensing hold? (issues 6 and 24)

A pure function of one task's crossing metrics and telemetry. It answers the question the
paper's experimenters had to answer by watching (two participants were removed because sensor
problems kept the robot from showing the right behaviour, Sec. 5.2.4). A condition is a label
plus parameter overrides (``robot/overrides.py``); the robot it asks for is the robot's own
parameters (``params``) with them applied, and the check sees:

- **rotation on** (``planner.rotation_enabled``): the body turned at least
  ``rotation_on_min_deg`` (50 deg, for the paper's 60 deg; in proportion for another
  ``planner.rotation_angle_deg``) away from the direction of travel in the
  ``rotation_window_s`` (0.5 s) *before* the crossing (the planner turns it "just in time"; a
  turn made earlier, for someone else, or cut off, is not shown at this crossing);
- **rotation angle** (``planner.rotation_angle_deg``, when the condition sets it): that turn
  within the same margin of the angle, above as well as below;
- **rotation off**: the body never turned more than ``rotation_off_max_deg`` (10 deg);
- **slide on**: the robot kept moving through the crossing (no standing still just before it
  and still moving at the crossing);
- **slide off**: the robot stood still from the end of its step until the person was behind it;
- **cruise speed** (``planner.cruise_speed_mps``, when set): the median of the robot's speed
  while it cruised steadily along the aisle (phases free and approach, speed changing less than
  ``steady_speed_change_mps`` per sample), within ``cruise_speed_tolerance`` of it;
- **step distance** (``planner.step_start_distance_m``, when set): the distance to the person
  when the step began (``step_start_distance_m`` of the metrics), at most
  ``step_distance_late_m`` short of it (a tick of closing) or ``step_distance_early_m`` beyond;
- **sensing**: the people tracker did not lose the person for long and the localisation did
  not jump.

Headings are measured from the samples against the direction of travel along the aisle
(estimated from the robot's own motion), so the check does not depend on which way an aisle
points; speeds are the robot's true (or best known) speed. Every reason is a sentence an
experimenter understands without the code. An overridden parameter the telemetry cannot show
(a gain, a sensor setting) is listed in ``unchecked`` with why, never passed silently.

Example
-------
>>> check = check_condition(condition=Condition.from_switches(rotation=True, slide=False),
...                         metrics=metrics, samples=samples)  # doctest: +SKIP
>>> check.shown, check.reasons  # doctest: +SKIP
(False, ['rotation on but the robot turned only 23 deg before the crossing'])
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from study_app.robot.params import RobotParams
from study_app.robot.types import (
    ROTATION_KEY,
    SLIDE_KEY,
    Condition,
    CrossingMetrics,
    TelemetrySample,
)

ROTATION_ANGLE_KEY = "planner.rotation_angle_deg"
CRUISE_SPEED_KEY = "planner.cruise_speed_mps"
STEP_DISTANCE_KEY = "planner.step_start_distance_m"
# the keys this check can see in the telemetry; any other override is listed as unchecked
SEEN_KEYS = (ROTATION_KEY, SLIDE_KEY, ROTATION_ANGLE_KEY, CRUISE_SPEED_KEY, STEP_DISTANCE_KEY)
PAPER_ROTATION_DEG = 60.0  # rotation_on_min_deg is meant for this angle (paper Sec. 4.3)


@dataclass(frozen=True, slots=True)
class ConditionCheckConfig:
    """Thresholds of the condition check (issue 6; the margins are ours)."""

    rotation_on_min_deg: float = 50.0
    rotation_off_max_deg: float = 10.0
    # Rotation on: the turn counts in this window before the crossing (issue 21).
    rotation_window_s: float = 0.5
    # Slide on: the robot must not stand still in the last seconds before the crossing ...
    slide_on_window_before_crossing_s: float = 1.8
    slide_on_max_still_s: float = 0.3
    # ... and must still be moving when the person is level with it.
    slide_on_min_speed_at_crossing_mps: float = 0.05
    # Below this speed the robot counts as standing still.
    still_speed_mps: float = 0.03
    # Slide off: after the step ends the base needs a moment to come to rest.
    slide_off_settle_s: float = 0.8
    slide_off_max_speed_mps: float = 0.08
    slide_off_max_travel_m: float = 0.10
    # Sensing.
    max_tracking_lost_s: float = 0.5
    max_localisation_jumps: int = 0
    # Cruise speed: steady samples change speed less than this from the one before (the
    # base accelerates at 0.8 m/s^2, 0.08 m/s a tick) and there must be this many of them.
    steady_speed_change_mps: float = 0.03
    min_steady_samples: int = 5
    cruise_speed_tolerance: float = 0.1  # share of the speed asked for ...
    cruise_speed_min_tolerance_mps: float = 0.05  # ... and at least this
    # Step distance: one tick of closing (two people at 1.5 m/s and a margin) short of it,
    # or the tracker's noise beyond it.
    step_distance_late_m: float = 0.4
    step_distance_early_m: float = 0.15

    def __post_init__(self) -> None:
        for name in (
            "rotation_on_min_deg",
            "rotation_off_max_deg",
            "rotation_window_s",
            "slide_on_window_before_crossing_s",
            "slide_on_max_still_s",
            "slide_on_min_speed_at_crossing_mps",
            "still_speed_mps",
            "slide_off_settle_s",
            "slide_off_max_speed_mps",
            "slide_off_max_travel_m",
            "max_tracking_lost_s",
            "steady_speed_change_mps",
            "cruise_speed_tolerance",
            "cruise_speed_min_tolerance_mps",
            "step_distance_late_m",
            "step_distance_early_m",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"ConditionCheckConfig.{name} must be >= 0")
        if self.rotation_off_max_deg >= self.rotation_on_min_deg:
            raise ValueError(
                "ConditionCheckConfig: rotation_off_max_deg must be below rotation_on_min_deg"
            )
        if self.max_localisation_jumps < 0:
            raise ValueError("ConditionCheckConfig.max_localisation_jumps must be >= 0")


@dataclass(frozen=True)
class ConditionCheck:
    """The verdict on one task: ``shown`` (behaviour matched the condition), ``sensing_ok``.

    ``reasons`` explains every problem in plain words (empty when the task is fine);
    ``details`` holds the measured numbers (JSON-able) so the dashboard can show them.
    """

    shown: bool
    reasons: list[str]
    sensing_ok: bool
    details: dict[str, Any] = field(default_factory=dict)
    # overridden parameters the telemetry cannot show: key -> why
    unchecked: dict[str, str] = field(default_factory=dict)

    @property
    def flagged(self) -> bool:
        """True when the experimenter should look at this task."""
        return not (self.shown and self.sensing_ok)

    def to_dict(self) -> dict[str, Any]:
        return {
            "shown": self.shown,
            "sensing_ok": self.sensing_ok,
            "flagged": self.flagged,
            "reasons": list(self.reasons),
            "details": dict(self.details),
            "unchecked": dict(self.unchecked),
        }


def _on_off(value: bool) -> str:
    return "on" if value else "off"


def _describe_condition(condition: Condition) -> str:
    switches = f"rotation {_on_off(condition.rotation)}, slide {_on_off(condition.slide)}"
    other = {k: v for k, v in condition.overrides if k not in (ROTATION_KEY, SLIDE_KEY)}
    if not other:
        return switches
    return (
        f"{condition.label!r} ({switches}, "
        + ", ".join(f"{k} = {v}" for k, v in other.items())
        + ")"
    )


def _wrap_deg(angle_deg: float) -> float:
    return (angle_deg + 180.0) % 360.0 - 180.0


def _circular_mean_rad(angles: Sequence[float]) -> float:
    return math.atan2(sum(math.sin(a) for a in angles), sum(math.cos(a) for a in angles))


def _travel_heading_rad(
    samples: Sequence[TelemetrySample], metrics: CrossingMetrics
) -> float | None:
    """Direction of travel along the aisle, from the robot's own motion.

    The robot faces forward while it cruises before the step, so the mean heading before the
    step is the direction of travel; without such samples, the direction of the net
    displacement is used.
    """
    if metrics.step_start_s is not None:
        before = [s.robot_pose.theta_rad for s in samples if s.t_s < metrics.step_start_s]
        if len(before) >= 3:
            return _circular_mean_rad(before)
    first, last = samples[0].robot_pose, samples[-1].robot_pose
    if first.distance_to(last) > 0.2:
        return math.atan2(last.y_m - first.y_m, last.x_m - first.x_m)
    return None


def _heading_offsets_deg(
    samples: Sequence[TelemetrySample], travel_rad: float
) -> list[tuple[float, float]]:
    """(t_s, |body yaw - travel direction| in degrees) per sample."""
    return [
        (s.t_s, abs(_wrap_deg(math.degrees(s.robot_pose.theta_rad - travel_rad)))) for s in samples
    ]


def _still_time_s(
    samples: Sequence[TelemetrySample], start_s: float, end_s: float, speed: float
) -> float:
    """Total time in [start_s, end_s] during which the robot moved slower than ``speed``."""
    window = [s for s in samples if start_s <= s.t_s <= end_s]
    total = 0.0
    for previous, current in zip(window, window[1:], strict=False):
        if previous.robot_velocity.speed_mps < speed:
            total += current.t_s - previous.t_s
    return total


def _speed_near(samples: Sequence[TelemetrySample], t_s: float) -> float:
    nearest = min(samples, key=lambda s: abs(s.t_s - t_s))
    return nearest.robot_velocity.speed_mps


def _person_behind_s(
    samples: Sequence[TelemetrySample], travel_rad: float | None, crossing_s: float
) -> float:
    """First time at or after the crossing when the person is behind the robot.

    Uses the person's true position when the telemetry has it, else the tracker's nearest
    estimate; falls back to the crossing time.
    """
    if travel_rad is None:
        return crossing_s
    ux, uy = math.cos(travel_rad), math.sin(travel_rad)
    for s in samples:
        if s.t_s < crossing_s:
            continue
        if s.person_truth is not None:
            px, py = s.person_truth.x_m, s.person_truth.y_m
        elif s.people:
            nearest = min(
                s.people,
                key=lambda p: math.hypot(p.x_m - s.robot_pose.x_m, p.y_m - s.robot_pose.y_m),
            )
            px, py = nearest.x_m, nearest.y_m
        else:
            continue
        along_m = (px - s.robot_pose.x_m) * ux + (py - s.robot_pose.y_m) * uy
        if along_m < 0.0:
            return s.t_s
    return crossing_s


def _path_length_m(samples: Sequence[TelemetrySample], start_s: float, end_s: float) -> float:
    window = [s.robot_pose for s in samples if start_s <= s.t_s <= end_s]
    return sum(a.distance_to(b) for a, b in zip(window, window[1:], strict=False))


def _check_rotation(
    *,
    expected: RobotParams,
    angle_set: bool,
    offsets: list[tuple[float, float]],
    crossing_s: float,
    config: ConditionCheckConfig,
    details: dict[str, Any],
) -> list[str]:
    """Rotation on or off; with ``angle_set`` (the condition sets the angle) also that the
    turn reached the angle and did not overshoot it by the same margin."""
    # the turn must be there when the person is level, not at some time before (a robot
    # that turned for someone earlier, or whose turn was cut off, does not show it now)
    before = [deg for t, deg in offsets if crossing_s - config.rotation_window_s <= t <= crossing_s]
    turned_before_deg = max(before, default=0.0)
    turned_max_deg = max((deg for _, deg in offsets), default=0.0)
    details["turned_before_crossing_deg"] = round(turned_before_deg, 1)
    details["turned_max_deg"] = round(turned_max_deg, 1)
    rotation_on = expected.planner.rotation_enabled
    angle_deg = expected.planner.rotation_angle_deg
    # the paper's 50-of-60 deg, in proportion for another angle
    min_deg = config.rotation_on_min_deg * angle_deg / PAPER_ROTATION_DEG
    if rotation_on and turned_before_deg < min_deg:
        return [
            f"rotation on but the robot turned only {turned_before_deg:.0f} deg before the "
            f"crossing (needs at least {min_deg:.0f} deg)"
        ]
    if rotation_on and angle_set and turned_before_deg > 2 * angle_deg - min_deg:
        return [
            f"the rotation was to be {angle_deg:.0f} deg but the robot turned "
            f"{turned_before_deg:.0f} deg before the crossing (at most "
            f"{2 * angle_deg - min_deg:.0f} deg)"
        ]
    if not rotation_on and turned_max_deg > config.rotation_off_max_deg:
        return [
            f"rotation off but the robot turned {turned_max_deg:.0f} deg (allowed at most "
            f"{config.rotation_off_max_deg:.0f} deg)"
        ]
    return []


def _check_slide(
    *,
    slide_on: bool,
    samples: Sequence[TelemetrySample],
    metrics: CrossingMetrics,
    travel_rad: float | None,
    crossing_s: float,
    config: ConditionCheckConfig,
    details: dict[str, Any],
) -> list[str]:
    speed_at_crossing = _speed_near(samples, crossing_s)
    details["speed_at_crossing_mps"] = round(speed_at_crossing, 3)
    if slide_on:
        start_s = crossing_s - config.slide_on_window_before_crossing_s
        if metrics.step_end_s is not None:
            start_s = max(start_s, metrics.step_end_s)
        still_s = _still_time_s(samples, start_s, crossing_s, config.still_speed_mps)
        details["still_before_crossing_s"] = round(still_s, 2)
        reasons = []
        if still_s > config.slide_on_max_still_s:
            reasons.append(
                f"slide on but the robot stood still for {still_s:.1f} s just before the crossing"
            )
        if speed_at_crossing < config.slide_on_min_speed_at_crossing_mps:
            reasons.append(
                f"slide on but the robot was moving at only {speed_at_crossing:.2f} m/s when "
                f"the person passed (needs at least "
                f"{config.slide_on_min_speed_at_crossing_mps:.2f} m/s)"
            )
        if reasons and any(s.phase == "yield" for s in samples if start_s <= s.t_s <= crossing_s):
            # The paper's "same side" participants (Sec. 6.1): the robot keeps its side and stops
            # in front of them, by design; the slide could not be shown in this crossing.
            reasons.append(
                "the person walked on the robot's side and it stopped for them, as designed"
            )
        return reasons
    if metrics.step_end_s is None:
        return ["slide off but the robot never finished its step, so it cannot have waited"]
    start_s = metrics.step_end_s + config.slide_off_settle_s
    end_s = _person_behind_s(samples, travel_rad, crossing_s)
    details["waiting_window_s"] = [round(start_s, 2), round(end_s, 2)]
    if end_s <= start_s:
        return [
            "slide off but the person was already past the robot when its step ended, "
            "so it never waited"
        ]
    window = [s for s in samples if start_s <= s.t_s <= end_s]
    max_speed = max((s.robot_velocity.speed_mps for s in window), default=0.0)
    travel_m = _path_length_m(samples, start_s, end_s)
    details["max_speed_while_waiting_mps"] = round(max_speed, 3)
    details["moved_while_waiting_m"] = round(travel_m, 3)
    if max_speed > config.slide_off_max_speed_mps or travel_m > config.slide_off_max_travel_m:
        return [
            f"slide off but the robot moved {travel_m:.2f} m (up to {max_speed:.2f} m/s) between "
            "the end of its step and the person passing behind it"
        ]
    return []


def _check_cruise_speed(
    *,
    expected: RobotParams,
    samples: Sequence[TelemetrySample],
    config: ConditionCheckConfig,
    details: dict[str, Any],
    unchecked: dict[str, str],
) -> list[str]:
    """The median speed of the steady cruise along the aisle against the speed asked for
    (capped by the base's top speed)."""
    wanted = min(expected.planner.cruise_speed_mps, expected.body.max_linear_speed_mps)
    steady = [
        b.robot_velocity.speed_mps
        for a, b in zip(samples, samples[1:], strict=False)
        if b.phase in ("free", "approach")
        and b.robot_velocity.speed_mps > config.still_speed_mps
        and abs(b.robot_velocity.speed_mps - a.robot_velocity.speed_mps)
        < config.steady_speed_change_mps
    ]
    if len(steady) < config.min_steady_samples:
        unchecked[CRUISE_SPEED_KEY] = (
            f"the robot cruised steadily for only {len(steady)} samples "
            f"(needs {config.min_steady_samples})"
        )
        return []
    median = statistics.median(steady)
    details["cruise_speed_mps"] = round(median, 3)
    tolerance = max(config.cruise_speed_min_tolerance_mps, config.cruise_speed_tolerance * wanted)
    if abs(median - wanted) > tolerance:
        return [
            f"the cruise speed was to be {wanted:.2f} m/s but the robot cruised at "
            f"{median:.2f} m/s (median of {len(steady)} steady samples)"
        ]
    return []


def _first_seen_distance_m(samples: Sequence[TelemetrySample]) -> float | None:
    """How far away the nearest tracked person was when the robot first saw someone."""
    for s in samples:
        if s.people:
            pose = s.robot_pose
            return min(math.hypot(p.x_m - pose.x_m, p.y_m - pose.y_m) for p in s.people)
    return None


def _check_step_distance(
    *,
    expected: RobotParams,
    samples: Sequence[TelemetrySample],
    metrics: CrossingMetrics,
    config: ConditionCheckConfig,
    details: dict[str, Any],
    unchecked: dict[str, str],
) -> list[str]:
    wanted = expected.planner.step_start_distance_m
    measured = metrics.step_start_distance_m
    if measured is None:
        unchecked[STEP_DISTANCE_KEY] = "the robot did not step in this task"
        return []
    details["step_start_distance_m"] = measured
    if measured > wanted + config.step_distance_early_m:
        return [
            f"the step was to start {wanted:.2f} m from the person but started "
            f"{measured:.2f} m away (too early)"
        ]
    if measured < wanted - config.step_distance_late_m:
        seen = _first_seen_distance_m(samples)
        if seen is not None and seen < wanted + config.step_distance_early_m:
            unchecked[STEP_DISTANCE_KEY] = (
                f"the robot first saw the person {seen:.2f} m away, already inside the "
                f"{wanted:.2f} m step distance"
            )
            return []
        return [
            f"the step was to start {wanted:.2f} m from the person but started "
            f"{measured:.2f} m away (too late)"
        ]
    return []


def _largest_localisation_jump_m(samples: Sequence[TelemetrySample]) -> float | None:
    largest: float | None = None
    for previous, current in zip(samples, samples[1:], strict=False):
        if not current.localisation_jump:
            continue
        if previous.localisation is None or current.localisation is None:
            continue
        jump = previous.localisation.distance_to(current.localisation)
        largest = jump if largest is None else max(largest, jump)
    return largest


def _check_sensing(
    *,
    samples: Sequence[TelemetrySample],
    metrics: CrossingMetrics,
    config: ConditionCheckConfig,
    details: dict[str, Any],
) -> list[str]:
    reasons = []
    details["tracking_lost_s"] = round(metrics.tracking_lost_s, 2)
    details["localisation_jumps"] = metrics.localisation_jumps
    if metrics.tracking_lost_s > config.max_tracking_lost_s:
        reasons.append(f"the robot lost track of the person for {metrics.tracking_lost_s:.1f} s")
    if metrics.localisation_jumps > config.max_localisation_jumps:
        largest = _largest_localisation_jump_m(samples)
        size = "" if largest is None else f" (largest {largest:.2f} m)"
        times = "once" if metrics.localisation_jumps == 1 else f"{metrics.localisation_jumps} times"
        reasons.append(f"the robot's localisation jumped {times}{size}")
    faults = sorted({f for s in samples for f in s.faults_active})
    if faults:
        details["faults_injected"] = faults
    return reasons


def check_condition(
    *,
    condition: Condition,
    metrics: CrossingMetrics,
    samples: list[TelemetrySample],
    config: ConditionCheckConfig | None = None,
    params: RobotParams | None = None,
) -> ConditionCheck:
    """Decide whether one task showed ``condition`` and whether the robot's sensing held.

    Parameters
    ----------
    condition
        The condition the session was meant to show (not necessarily the one the robot ran).
    metrics
        The task's crossing metrics (``study_app.robot.metrics.crossing_metrics``).
    samples
        The task's telemetry, in time order.
    config
        Thresholds; the defaults are those of the issue.
    params
        The robot's own parameters (the protocol's ``[robot]``) before the condition's
        overrides; default: the defaults.

    Returns
    -------
    ConditionCheck
        ``shown`` is False when any behaviour did not match (or no crossing happened);
        ``sensing_ok`` is False when tracking was lost or localisation jumped; ``reasons``
        says why in plain words; ``unchecked`` names the overrides it cannot see.

    Raises
    ------
    ValueError
        If ``samples`` is empty.
    """
    if not samples:
        raise ValueError("check_condition: the task has no telemetry samples")
    config = config or ConditionCheckConfig()
    expected = condition.params(params or RobotParams())
    overridden = condition.override_map()
    # Metrics count time from the task's first sample; so do the windows here.
    ordered = sorted(samples, key=lambda s: s.t_s)
    t0_s = ordered[0].t_s
    samples = [replace(s, t_s=s.t_s - t0_s) for s in ordered]
    details: dict[str, Any] = {
        "expected_condition": condition.to_dict(),
        "robot_condition": metrics.condition.to_dict(),
        "crossing_s": metrics.crossing_s,
        "collision": metrics.collision,
        "min_clearance_m": metrics.min_clearance_m,
        "person_source": metrics.person_source,
        "crossing_std_s": metrics.crossing_std_s,
    }
    unchecked = {key: "not visible in the telemetry" for key in overridden if key not in SEEN_KEYS}
    behaviour: list[str] = []
    if not metrics.condition.same_robot_as(condition):
        behaviour.append(
            f"the robot ran with {_describe_condition(metrics.condition)} but the session's "
            f"condition is {_describe_condition(condition)}"
        )
    sensing = _check_sensing(samples=samples, metrics=metrics, config=config, details=details)
    if CRUISE_SPEED_KEY in overridden:
        behaviour += _check_cruise_speed(
            expected=expected, samples=samples, config=config, details=details, unchecked=unchecked
        )

    if metrics.crossing_undecided is not None:
        # tracked too thinly to tell (issue 20): said as such, never as "no crossing"
        details["crossing_undecided"] = metrics.crossing_undecided
        behaviour.append(
            f"{metrics.crossing_undecided}, too little to decide whether the condition was shown"
        )
    elif metrics.crossing_s is None:
        behaviour.append(
            "no crossing happened (the person never passed the robot), so the condition "
            "could not be seen"
        )
    else:
        if STEP_DISTANCE_KEY in overridden:
            behaviour += _check_step_distance(
                expected=expected,
                samples=samples,
                metrics=metrics,
                config=config,
                details=details,
                unchecked=unchecked,
            )
        travel_rad = _travel_heading_rad(samples, metrics)
        if travel_rad is None:
            behaviour.append(
                "the robot hardly moved during the task, so its direction of travel and "
                "rotation could not be measured"
            )
        else:
            details["travel_heading_deg"] = round(math.degrees(travel_rad), 1)
            behaviour += _check_rotation(
                expected=expected,
                angle_set=ROTATION_ANGLE_KEY in overridden,
                offsets=_heading_offsets_deg(samples, travel_rad),
                crossing_s=metrics.crossing_s,
                config=config,
                details=details,
            )
        behaviour += _check_slide(
            slide_on=expected.planner.slide_enabled,
            samples=samples,
            metrics=metrics,
            travel_rad=travel_rad,
            crossing_s=metrics.crossing_s,
            config=config,
            details=details,
        )
    if ROTATION_ANGLE_KEY in overridden and not expected.planner.rotation_enabled:
        unchecked[ROTATION_ANGLE_KEY] = "the condition turns the rotation off"
    min_deg = config.rotation_on_min_deg * expected.planner.rotation_angle_deg / PAPER_ROTATION_DEG
    if ROTATION_ANGLE_KEY in overridden and min_deg <= config.rotation_off_max_deg:
        unchecked[ROTATION_ANGLE_KEY] = (
            f"a {expected.planner.rotation_angle_deg:.0f} deg turn is too small to tell from "
            "facing forward"
        )
    if unchecked:
        details["unchecked"] = dict(unchecked)
    return ConditionCheck(
        shown=not behaviour,
        reasons=behaviour + sensing,
        sensing_ok=not sensing,
        details=details,
        unchecked=unchecked,
    )
