"""Accuracy of the robot's perception in a run, from its telemetry and the ground truth.

Works on any :class:`~study_app.robot.types.TelemetrySample` list that has both what the robot
believed (``localisation``, ``people``) and the truth (``robot_pose``, ``person_truth``): a
simulated run, or a real one recorded with a motion-capture reference.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from study_app.robot.geometry import wrap_angle
from study_app.robot.types import PersonEstimate, TelemetrySample
from study_app.robot.world import World

# the definition of "localised"
CONVERGED_POSITION_M = 0.10
CONVERGED_HEADING_DEG = 3.0
# a track further than this from the person is not theirs
_MATCH_M = 1.0


@dataclass(frozen=True, slots=True)
class PerceptionAccuracy:
    """RMS errors of a run (``None`` when there was nothing to measure).

    ``localisation_*`` are over the samples from the first within 10 cm and 3 degrees of the
    truth on (the whole run for a known start); ``localisation_converged_s`` is the first
    time the estimate *stays* within them; ``tracking_*`` over the
    samples where a track was within 1 m of the person, the share of which (among samples
    with a person within ``range_m``) is ``tracking_coverage``. Given a world, both count
    only samples where the robot (localisation) or the person (tracking) is in an aisle.
    """

    localisation_rmse_m: float | None
    localisation_heading_rmse_deg: float | None
    localisation_max_error_m: float | None
    localisation_converged_s: float | None
    tracking_position_rmse_m: float | None
    tracking_velocity_rmse_mps: float | None
    tracking_coverage: float | None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _rms(values: Sequence[float]) -> float | None:
    if not values:
        return None
    return math.sqrt(sum(v * v for v in values) / len(values))


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)


def _nearest_track(
    people: Sequence[PersonEstimate], x_m: float, y_m: float
) -> PersonEstimate | None:
    best, best_d = None, _MATCH_M
    for p in people:
        d = math.hypot(p.x_m - x_m, p.y_m - y_m)
        if d < best_d:
            best, best_d = p, d
    return best


def perception_accuracy(
    samples: Sequence[TelemetrySample], *, world: World | None = None, range_m: float = 20.0
) -> PerceptionAccuracy:
    """Localisation and tracking errors of one run (times from its first sample).

    Examples
    --------
    >>> from study_app.robot.types import Pose, Twist, VelocityCommand
    >>> s = TelemetrySample(0.0, Pose(0, 0, 0), Twist(), VelocityCommand(), "free",
    ...                     localisation=Pose(0.03, 0.04, 0.0))
    >>> perception_accuracy([s]).localisation_rmse_m
    0.05
    """
    if not samples:
        raise ValueError("perception_accuracy: no samples")
    t0 = samples[0].t_s
    pos_err: list[float] = []
    head_err: list[float] = []
    times: list[float] = []
    for s in samples:
        est = s.localisation
        if est is None:
            continue
        times.append(s.t_s - t0)
        pos_err.append(math.hypot(est.x_m - s.robot_pose.x_m, est.y_m - s.robot_pose.y_m))
        head_err.append(math.degrees(abs(wrap_angle(est.theta_rad - s.robot_pose.theta_rad))))
    converged_s: float | None = None
    if times:
        bad = [
            i
            for i, (e, h) in enumerate(zip(pos_err, head_err, strict=True))
            if e > CONVERGED_POSITION_M or h > CONVERGED_HEADING_DEG
        ]
        if not bad:
            converged_s = times[0]
        elif bad[-1] < len(times) - 1:
            converged_s = times[bad[-1] + 1]
    # errors count from the first time the estimate came within tolerance (the lost phase
    # of an unknown start is not "error"; a later divergence is)
    first = next(
        (
            i
            for i, (e, h) in enumerate(zip(pos_err, head_err, strict=True))
            if e <= CONVERGED_POSITION_M and h <= CONVERGED_HEADING_DEG
        ),
        0,
    )
    with_pose = [s for s in samples if s.localisation is not None]
    keep = [
        i
        for i in range(first, len(times))
        if world is None
        or world.aisle_containing(with_pose[i].robot_pose.x_m, with_pose[i].robot_pose.y_m)
    ]
    if not keep:  # the robot never was in an aisle: measure everywhere
        keep = list(range(first, len(times)))
    loc = [pos_err[i] for i in keep]
    head = [head_err[i] for i in keep]
    track_pos: list[float] = []
    track_vel: list[float] = []
    visible = 0
    for s in samples:
        truth = s.person_truth
        if truth is None:
            continue
        if math.hypot(truth.x_m - s.robot_pose.x_m, truth.y_m - s.robot_pose.y_m) > range_m:
            continue
        if world is not None and world.aisle_containing(truth.x_m, truth.y_m) is None:
            continue
        visible += 1
        track = _nearest_track(s.people, truth.x_m, truth.y_m)
        if track is None:
            continue
        track_pos.append(math.hypot(track.x_m - truth.x_m, track.y_m - truth.y_m))
        track_vel.append(math.hypot(track.vx_mps - truth.vx_mps, track.vy_mps - truth.vy_mps))
    return PerceptionAccuracy(
        localisation_rmse_m=_round(_rms(loc), 4),
        localisation_heading_rmse_deg=_round(_rms(head), 3),
        localisation_max_error_m=_round(max(loc), 4) if loc else None,
        localisation_converged_s=_round(converged_s, 2),
        tracking_position_rmse_m=_round(_rms(track_pos), 4),
        tracking_velocity_rmse_mps=_round(_rms(track_vel), 4),
        tracking_coverage=round(len(track_pos) / visible, 3) if visible else None,
    )
