"""The person a task is judged on, from what the robot reports (issue 20).

A real robot knows the participant only through its people tracker: ``people[]`` in each
telemetry sample, estimates whose ``track_id`` changes when the tracker loses someone and finds
them again, that drop out for a few ticks when the legs are hidden, and that carry their own
``position_std_m``. Outside truth - the simulator's ``person_truth``, or a lab's motion capture
filling the same field (docs/robot-protocol.md) - is used when the samples carry it; without
it the person is rebuilt from the tracks here, so the crossing metrics and the condition check
decide a real robot's task from what it could sense.

From the tracks (`observed_person`):

- estimates predicted for longer than ``max_coast_s`` without a detection, or outside the
  aisle (beyond its shelves), are not observations of the participant;
- tracks are joined into one person where one ends and the next starts within ``join_gap_s``
  near where the first was heading (a changed id, not a new person);
- of the joined tracks the participant is the one that moves and passes the robot first
  (a phantom on a shelf does not walk; a standing shopper does not pass);
- holes of up to ``fill_gap_s`` are filled by straight-line interpolation (a person does not
  jump); longer holes stay empty, and a crossing that falls into one is *undecided* rather
  than "no crossing" (`thin_track_reason`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

from study_app.robot.types import CrossingMetrics, PersonEstimate, PersonState, TelemetrySample
from study_app.robot.world import Aisle

# Ours: a tracker's prediction this long after its last detection is a guess, not a sighting.
MAX_COAST_S = 0.5
# Ours: a track starting this soon after another ended, where that one was heading, is the
# same person under a new id.
JOIN_GAP_S = 2.0
JOIN_RADIUS_M = 0.6
JOIN_RADIUS_PER_S_M = 0.5
# Ours: holes this short are bridged (at 1.6 m/s a person walks 1.3 m in 0.8 s, straight).
FILL_GAP_S = 0.8
# Ours: beyond the aisle's half width, this far into the shelves, is not the aisle.
AISLE_MARGIN_M = 0.3
# Ours: a track whose median speed is below this does not walk (a phantom, a standing shopper).
WALKING_SPEED_MPS = 0.3
# A tracker knows where a person is, not how they hold their shoulders: a tracked person is a
# circle of a body's depth (a person passing edge-on, the narrowest they get), so a clearance
# from tracks is never smaller than the true one would be with the shoulders turned, and a
# "collision" from tracks means the centres really came that close.
TRACKED_BODY_M = 0.25
# Ours: "enough" of the person around the crossing to decide the condition: this much
# observed time in the window before it (the rotation and slide are judged there) ...
WINDOW_BEFORE_CROSSING_S = 2.0
MIN_TRACKED_BEFORE_CROSSING_S = 1.0
# ... and the crossing time itself known to within this (position std / closing speed).
MAX_CROSSING_STD_S = 0.5

Source = Literal["truth", "tracked", "none"]


@dataclass(frozen=True, slots=True)
class ObservedPerson:
    """One person's state per sample (None where not known) and where it came from.

    ``observed[i]``: sample ``i`` holds a sighting (not a filled hole); ``std_m[i]`` its
    position uncertainty (0 for truth); ``track_ids`` the tracker ids joined into this person.
    """

    source: Source
    states: tuple[PersonState | None, ...]
    observed: tuple[bool, ...]
    std_m: tuple[float | None, ...]
    track_ids: tuple[int, ...] = ()

    def observed_s(self, times: Sequence[float], start_s: float, end_s: float) -> float:
        """Observed time within [start_s, end_s] (one sample period per sighting)."""
        if len(times) < 2:
            return 0.0
        dt = times[1] - times[0]
        inside = (
            seen and start_s <= t <= end_s for t, seen in zip(times, self.observed, strict=True)
        )
        return dt * sum(1 for x in inside if x)


def _has_truth(samples: Sequence[TelemetrySample]) -> bool:
    return any(s.person_truth is not None for s in samples)


def observed_person(samples: Sequence[TelemetrySample], lane: Aisle) -> ObservedPerson:
    """The participant over the task: outside truth when the samples carry it, else rebuilt
    from the people tracker's ``people[]`` (see the module)."""
    if _has_truth(samples):
        states = tuple(s.person_truth for s in samples)
        return ObservedPerson(
            source="truth",
            states=states,
            observed=tuple(p is not None for p in states),
            std_m=tuple(None if p is None else 0.0 for p in states),
        )
    return _from_tracks(samples, lane)


@dataclass
class _Chain:
    """Sightings of one person: (sample index, estimate), in time order."""

    points: list[tuple[int, PersonEstimate]]
    ids: list[int]


def _sightings(
    samples: Sequence[TelemetrySample], lane: Aisle
) -> dict[int, list[tuple[int, PersonEstimate]]]:
    by_track: dict[int, list[tuple[int, PersonEstimate]]] = {}
    half_width = lane.width_m / 2 + AISLE_MARGIN_M
    for i, s in enumerate(samples):
        for p in s.people:
            if p.time_since_detection_s > MAX_COAST_S:
                continue
            along, lateral = lane.to_frame(p.x_m, p.y_m)
            if abs(lateral) > half_width or not -1.0 <= along <= lane.length_m + 1.0:
                continue
            by_track.setdefault(p.track_id, []).append((i, p))
    return by_track


def _joined(
    samples: Sequence[TelemetrySample], tracks: dict[int, list[tuple[int, PersonEstimate]]]
) -> list[_Chain]:
    """Tracks joined where one id ends and another starts where the first was heading."""
    chains: list[_Chain] = []
    for track_id, points in sorted(tracks.items(), key=lambda kv: kv[1][0][0]):
        first_i, first = points[0]
        best: _Chain | None = None
        best_miss = math.inf
        for chain in chains:
            last_i, last = chain.points[-1]
            if last_i >= first_i:
                continue  # seen at the same time: two people (or a duplicate), not a new id
            gap_s = samples[first_i].t_s - samples[last_i].t_s
            if gap_s > JOIN_GAP_S:
                continue
            ahead_x = last.x_m + last.vx_mps * gap_s
            ahead_y = last.y_m + last.vy_mps * gap_s
            miss = math.hypot(first.x_m - ahead_x, first.y_m - ahead_y)
            if miss <= JOIN_RADIUS_M + JOIN_RADIUS_PER_S_M * gap_s and miss < best_miss:
                best, best_miss = chain, miss
        if best is None:
            chains.append(_Chain(points=list(points), ids=[track_id]))
        else:
            best.points.extend(points)
            best.ids.append(track_id)
    return chains


def _ahead_m(sample: TelemetrySample, x_m: float, y_m: float, lane: Aisle, sign_s: float) -> float:
    """How far the point (x_m, y_m) is ahead of the robot along its travel through the aisle."""
    robot = sample.robot_pose
    return sign_s * (lane.to_frame(x_m, y_m)[0] - lane.to_frame(robot.x_m, robot.y_m)[0])


def _sighted_ahead_m(
    person: ObservedPerson, samples: Sequence[TelemetrySample], lane: Aisle
) -> list[tuple[int, float]]:
    """(sample index, metres ahead of the robot) of each sighting of ``person``."""
    sign_s = _travel_sign(samples, lane)
    return [
        (i, _ahead_m(samples[i], p.x_m, p.y_m, lane, sign_s))
        for i, (p, seen) in enumerate(zip(person.states, person.observed, strict=True))
        if p is not None and seen
    ]


def _travel_sign(samples: Sequence[TelemetrySample], lane: Aisle) -> float:
    first = lane.to_frame(samples[0].robot_pose.x_m, samples[0].robot_pose.y_m)[0]
    last = lane.to_frame(samples[-1].robot_pose.x_m, samples[-1].robot_pose.y_m)[0]
    return 1.0 if last >= first else -1.0


def _participant(samples: Sequence[TelemetrySample], lane: Aisle, chains: list[_Chain]) -> _Chain:
    """The walking chain that passes the robot first; else the walking one seen longest; else
    the one seen longest."""
    sign_s = _travel_sign(samples, lane)

    def walks(chain: _Chain) -> bool:
        speeds = sorted(p.speed_mps for _, p in chain.points)
        return speeds[len(speeds) // 2] >= WALKING_SPEED_MPS

    def passes_at(chain: _Chain) -> float:
        gaps = [(i, _ahead_m(samples[i], p.x_m, p.y_m, lane, sign_s)) for i, p in chain.points]
        for (_, a), (j, b) in zip(gaps, gaps[1:], strict=False):
            if a > 0 >= b:
                return samples[j].t_s
        return math.inf

    walking = [c for c in chains if walks(c)]
    passing = [c for c in walking if math.isfinite(passes_at(c))]
    if passing:
        return min(passing, key=passes_at)
    return max(walking or chains, key=lambda c: len(c.points))


def _state(p: PersonEstimate, heading_rad: float) -> PersonState:
    return PersonState(
        x_m=p.x_m,
        y_m=p.y_m,
        heading_rad=heading_rad,
        vx_mps=p.vx_mps,
        vy_mps=p.vy_mps,
        breadth_m=TRACKED_BODY_M,
        depth_m=TRACKED_BODY_M,
        behaviour="tracked",
    )


def sensed_people(sample: TelemetrySample) -> tuple[tuple[int, PersonState], ...]:
    """Everyone a robot without outside truth knows of at one tick, keyed by track id: its
    tracks with a detection in the last ``MAX_COAST_S``, as tracked bodies (a circle of
    ``TRACKED_BODY_M``). What contacts and the social metrics are measured on without truth;
    every track counts (a contact with a bystander is a contact too)."""
    return tuple(
        (p.track_id, _state(p, math.atan2(p.vy_mps, p.vx_mps)))
        for p in sample.people
        if p.time_since_detection_s <= MAX_COAST_S
    )


def _from_tracks(samples: Sequence[TelemetrySample], lane: Aisle) -> ObservedPerson:
    n = len(samples)
    tracks = _sightings(samples, lane)
    if not tracks:
        return ObservedPerson("none", (None,) * n, (False,) * n, (None,) * n)
    chain = _participant(samples, lane, _joined(samples, tracks))
    states: list[PersonState | None] = [None] * n
    observed = [False] * n
    std: list[float | None] = [None] * n
    heading = lane.heading_rad + math.pi  # towards the robot until the track says otherwise
    for i, p in chain.points:
        if p.speed_mps > 0.1:
            heading = math.atan2(p.vy_mps, p.vx_mps)
        states[i] = _state(p, heading)
        observed[i] = True
        std[i] = p.position_std_m
    # holes of up to FILL_GAP_S: a straight line between the sightings either side
    seen = [i for i, _ in chain.points]
    for a, b in zip(seen, seen[1:], strict=False):
        if b - a < 2 or samples[b].t_s - samples[a].t_s > FILL_GAP_S:
            continue
        pa, pb = states[a], states[b]
        assert pa is not None and pb is not None
        for k in range(a + 1, b):
            f = (samples[k].t_s - samples[a].t_s) / (samples[b].t_s - samples[a].t_s)
            states[k] = PersonState(
                x_m=pa.x_m + f * (pb.x_m - pa.x_m),
                y_m=pa.y_m + f * (pb.y_m - pa.y_m),
                heading_rad=pb.heading_rad,
                vx_mps=pa.vx_mps + f * (pb.vx_mps - pa.vx_mps),
                vy_mps=pa.vy_mps + f * (pb.vy_mps - pa.vy_mps),
                breadth_m=TRACKED_BODY_M,
                depth_m=TRACKED_BODY_M,
                behaviour="tracked",
            )
            std[k] = max(std[a] or 0.0, std[b] or 0.0)
    return ObservedPerson(
        source="tracked",
        states=tuple(states),
        observed=tuple(observed),
        std_m=tuple(std),
        track_ids=tuple(chain.ids),
    )


def crossing_std_s(
    person: ObservedPerson, samples: Sequence[TelemetrySample], crossing_i: int, lane: Aisle
) -> float | None:
    """How well the crossing time is known: the person's position std over the speed at which
    the person and the robot close along the aisle, at the crossing (None: not measurable)."""
    a, b = person.states[crossing_i - 1], person.states[crossing_i]
    if a is None or b is None:
        return None
    std_m = max(person.std_m[crossing_i - 1] or 0.0, person.std_m[crossing_i] or 0.0)
    gap_a = _ahead_m(samples[crossing_i - 1], a.x_m, a.y_m, lane, 1.0)
    gap_b = _ahead_m(samples[crossing_i], b.x_m, b.y_m, lane, 1.0)
    dt_s = samples[crossing_i].t_s - samples[crossing_i - 1].t_s
    closing_mps = abs(gap_a - gap_b) / dt_s if dt_s > 0 else 0.0
    if closing_mps <= 1e-6:
        return None if std_m > 0 else 0.0
    return std_m / closing_mps


def thin_track_reason(
    person: ObservedPerson,
    samples: Sequence[TelemetrySample],
    lane: Aisle,
    *,
    crossing_s: float | None,
    crossing_std: float | None,
) -> str | None:
    """Why the telemetry is too thin to decide the crossing (a sentence), or None.

    Only tracked people can be too thin (outside truth is taken as it is): the person seen for
    less than ``MIN_TRACKED_BEFORE_CROSSING_S`` in the ``WINDOW_BEFORE_CROSSING_S`` before the
    crossing, a crossing time known only to worse than ``MAX_CROSSING_STD_S``, a crossing
    that fell into a hole in the track, or nobody tracked at all.
    """
    if person.source != "tracked" and person.source != "none":
        return None
    times = [s.t_s - samples[0].t_s for s in samples]
    if person.source == "none":
        return "the robot tracked nobody in the aisle during the task"
    if crossing_s is not None:
        tracked = person.observed_s(times, crossing_s - WINDOW_BEFORE_CROSSING_S, crossing_s)
        if tracked < MIN_TRACKED_BEFORE_CROSSING_S:
            return (
                f"the person was tracked for only {tracked:.1f} s in the "
                f"{WINDOW_BEFORE_CROSSING_S:.0f} s before the crossing"
            )
        if crossing_std is not None and crossing_std > MAX_CROSSING_STD_S:
            return (
                f"the crossing time is known only to +/- {crossing_std:.1f} s (the tracker's "
                "position uncertainty at the crossing)"
            )
        return None
    # no crossing found: did the person pass the robot in a hole of the track?
    ahead_t = behind_t = None
    for i, gap in _sighted_ahead_m(person, samples, lane):
        if gap > 0:
            ahead_t = times[i]
        elif ahead_t is not None and behind_t is None:
            behind_t = times[i]
    if ahead_t is not None and behind_t is not None:
        return (
            f"the person passed the robot while the tracker did not see them (from "
            f"{ahead_t:.1f} s to {behind_t:.1f} s)"
        )
    total = person.observed_s(times, -math.inf, math.inf)
    if total < MIN_TRACKED_BEFORE_CROSSING_S + WINDOW_BEFORE_CROSSING_S:
        return f"the person was tracked for only {total:.1f} s during the task"
    return None


def left_behind(person: ObservedPerson, samples: Sequence[TelemetrySample], lane: Aisle) -> bool:
    """The person, once past the robot, was never seen ahead of it again: walking out of the
    sensors' range behind the robot counts as having got past."""
    passed = False
    for _, gap in _sighted_ahead_m(person, samples, lane):
        if gap < 0:
            passed = True
        elif passed and gap > 0.25:
            return False  # in front again: they turned back
    return passed


def _crossing_index(samples: Sequence[TelemetrySample], crossing_s: float) -> int | None:
    """The sample that ends the interval the crossing (seconds from the first sample) is in."""
    t0 = samples[0].t_s
    for i in range(1, len(samples)):
        if samples[i - 1].t_s - t0 <= crossing_s <= samples[i].t_s - t0:
            return i
    return None


def judged_on(
    person: ObservedPerson | None,
    samples: Sequence[TelemetrySample],
    lane: Aisle,
    metrics: CrossingMetrics,
) -> CrossingMetrics:
    """``metrics`` with who they were measured on (``person``; None: the samples' outside
    truth) and, from tracks, how well the crossing is known and whether it can be decided.

    From tracks the shoulder turn is not known (null), and a person who got past and walked
    out of the sensors' range behind the robot has got past (`left_behind`)."""
    if person is None or person.source == "truth":
        return replace(metrics, person_source="truth")
    std_s = None
    if metrics.crossing_s is not None:
        i = _crossing_index(samples, metrics.crossing_s)
        std_s = None if i is None else crossing_std_s(person, samples, i, lane)
    undecided = thin_track_reason(
        person, samples, lane, crossing_s=metrics.crossing_s, crossing_std=std_s
    )
    got_past = metrics.person_got_past or (
        metrics.crossing_s is not None and left_behind(person, samples, lane)
    )
    timing = metrics.rotation_timing
    if undecided is not None and timing is not None:
        timing = f"undecided: {undecided}"
    return replace(
        metrics,
        rotation_timing=timing,
        person_source=person.source,
        crossing_std_s=None if std_s is None else round(std_s, 3),
        crossing_undecided=undecided,
        person_got_past=got_past,
        person_max_shoulder_turn_deg=None,
    )
