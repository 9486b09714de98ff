"""Judging a task from the robot's tracked people alone (issue 20, item 1).

The simulated crossings' telemetry is stripped of ``person_truth`` and its ``people[]`` then
made as rough as a real tracker's - ids that change, holes, noise with its reported
uncertainty, a phantom on a shelf - and the app's verdict must stay the ground truth's. Where
the track is too thin the check says so instead of "no crossing".
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.types import Condition, PersonEstimate, TelemetrySample
from study_app.robot.world import load_world
from tests.robot._verdicts import Verdict, judge, without_truth

STORE = load_world("senft2020_store")
CASES = [
    (Condition.from_switches(rotation=True, slide=True), 1.2, "left"),
    (Condition.from_switches(rotation=True, slide=False), 1.0, "right"),
    (Condition.from_switches(rotation=False, slide=True), 1.4, "right"),
    (Condition.from_switches(rotation=False, slide=False), 1.2, "left"),
]


@cache
def crossing(case: int) -> tuple[tuple[TelemetrySample, ...], Verdict, float]:
    """One simulated crossing: its samples, the verdict and crossing time from the truth."""
    condition, speed, side = CASES[case]
    result = simulate(
        SimRun(
            world=STORE,
            condition=condition,
            walker=PedestrianSpec(speed_mps=speed, side=side),
            seed=case,
        )
    )
    verdict, metrics, _ = judge(result.samples, world=STORE, aisle="left", condition=condition)
    assert metrics.crossing_s is not None
    return tuple(result.samples), verdict, metrics.crossing_s


def retracked(
    samples: Sequence[TelemetrySample],
    *,
    keep: Sequence[bool] | None = None,
    new_id_at: Sequence[int] = (),
    noise_m: float = 0.0,
    std_m: float | None = None,
    phantom: bool = False,
    seed: int = 0,
) -> list[TelemetrySample]:
    """``samples`` without truth, their people tracker made rough: a sighting only where
    ``keep``, a new track id from each index of ``new_id_at``, position noise (reported as
    ``std_m``, default the noise), a motionless phantom on the left shelf's edge."""
    rng = np.random.default_rng(seed)
    lane = STORE.aisle("left")
    ghost_x, ghost_y = lane.from_frame(3.0, lane.width_m / 2 - 0.05)
    out = []
    for i, s in enumerate(without_truth(samples)):
        track_id = 1 + sum(1 for j in new_id_at if j <= i)
        people = []
        if keep is None or keep[i]:
            for p in s.people:
                dx, dy = rng.normal(0.0, noise_m, 2) if noise_m > 0 else (0.0, 0.0)
                people.append(
                    dataclasses.replace(
                        p,
                        track_id=track_id,
                        x_m=p.x_m + float(dx),
                        y_m=p.y_m + float(dy),
                        position_std_m=std_m if std_m is not None else max(noise_m, 0.02),
                    )
                )
        if phantom:
            people.append(PersonEstimate(99, ghost_x, ghost_y, 0.0, 0.0, 0.08))
        out.append(dataclasses.replace(s, people=tuple(people)))
    return out


def _index_at(samples: Sequence[TelemetrySample], t_s: float) -> int:
    t0 = samples[0].t_s
    return min(range(len(samples)), key=lambda i: abs(samples[i].t_s - t0 - t_s))


def _judge(case: int, samples: Sequence[TelemetrySample]):  # type: ignore[no-untyped-def]
    return judge(samples, world=STORE, aisle="left", condition=CASES[case][0])


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
@given(
    case=st.integers(0, len(CASES) - 1),
    id_changes=st.lists(st.floats(0.0, 1.0), max_size=3),
    holes=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 5)), max_size=2),
    at_crossing=st.tuples(st.integers(-5, 1), st.integers(0, 6)),
    noise_m=st.sampled_from([0.0, 0.01, 0.03]),
    phantom=st.booleans(),
    seed=st.integers(0, 1000),
)
def test_changing_ids_holes_noise_and_a_phantom_keep_the_verdict(
    case: int,
    id_changes: list[float],
    holes: list[tuple[float, int]],
    at_crossing: tuple[int, int],
    noise_m: float,
    phantom: bool,
    seed: int,
) -> None:
    samples, truth, crossing_s = crossing(case)
    n = len(samples)
    keep = [True] * n
    for where, length in holes:  # holes of up to 0.5 s anywhere ...
        start = int(where * (n - length))
        keep[start : start + length] = [False] * length
    offset, length = at_crossing  # ... and one of up to 0.6 s over the crossing
    start = _index_at(samples, crossing_s) + offset
    keep[start : start + length] = [False] * length
    rough = retracked(
        samples,
        keep=keep,
        new_id_at=[int(f * (n - 1)) for f in id_changes],
        noise_m=noise_m,
        phantom=phantom,
        seed=seed,
    )
    verdict, metrics, check = _judge(case, rough)
    assert metrics.person_source == "tracked"
    assert metrics.crossing_undecided is None, metrics.crossing_undecided
    assert verdict == truth, check.reasons
    assert metrics.crossing_s is not None and abs(metrics.crossing_s - crossing_s) < 0.15


def test_the_phantom_is_not_taken_for_the_participant() -> None:
    from study_app.robot.observed_person import observed_person

    samples, _, _ = crossing(0)
    person = observed_person(retracked(samples, phantom=True), STORE.aisle("left"))
    assert 99 not in person.track_ids and person.track_ids == (1,)


def test_a_crossing_in_a_hole_of_the_track_is_undecided_not_absent() -> None:
    samples, _, crossing_s = crossing(0)
    gone = range(_index_at(samples, crossing_s - 0.8), _index_at(samples, crossing_s + 0.8))
    keep = [i not in gone for i in range(len(samples))]
    verdict, metrics, check = _judge(0, retracked(samples, keep=keep))
    assert metrics.crossing_s is None
    assert metrics.crossing_undecided is not None
    assert "passed the robot while the tracker did not see them" in metrics.crossing_undecided
    assert not verdict.shown
    assert any("too little to decide" in r for r in check.reasons)
    assert not any("no crossing happened" in r for r in check.reasons)
    assert metrics.rotation_timing is not None and metrics.rotation_timing.startswith("undecided")


def test_a_person_tracked_only_briefly_before_the_crossing_is_said_as_such() -> None:
    samples, _, crossing_s = crossing(1)
    first = _index_at(samples, crossing_s - 0.8)
    keep = [i >= first for i in range(len(samples))]
    _, metrics, check = _judge(1, retracked(samples, keep=keep))
    assert metrics.crossing_undecided is not None
    said = re.match(r"the person was tracked for only (\d+\.\d) s", metrics.crossing_undecided)
    assert said is not None, metrics.crossing_undecided
    # the cut is 0.8 s before the true crossing; the window ends at the crossing as tracked,
    # which is within one tick (0.1 s) of the true one
    assert abs(float(said.group(1)) - 0.8) <= 0.1 + 1e-9, metrics.crossing_undecided
    assert any(r.startswith(said.group(0)) for r in check.reasons)


def test_walking_out_of_range_after_passing_is_not_a_sensing_failure() -> None:
    """The track ends just after the person passed (behind the robot, out of its lasers)."""
    for case in range(len(CASES)):
        samples, truth, crossing_s = crossing(case)
        last = _index_at(samples, crossing_s + 0.15)
        keep = [i <= last for i in range(len(samples))]
        verdict, metrics, check = _judge(case, retracked(samples, keep=keep))
        assert metrics.person_got_past, case
        assert verdict == truth, (case, check.reasons)


def test_an_uncertain_position_makes_the_crossing_undecided() -> None:
    samples, _, _ = crossing(2)
    _, sure, _ = _judge(2, retracked(samples, std_m=0.05))
    assert sure.crossing_std_s is not None and sure.crossing_std_s < 0.1
    _, unsure, check = _judge(2, retracked(samples, std_m=1.5))
    assert unsure.crossing_std_s is not None and unsure.crossing_std_s > 0.5
    assert unsure.crossing_undecided is not None and "known only to" in unsure.crossing_undecided
    assert any("too little to decide" in r for r in check.reasons)


def test_nobody_tracked_is_said_as_such() -> None:
    samples, _, _ = crossing(3)
    _, metrics, check = _judge(3, retracked(samples, keep=[False] * len(samples)))
    assert metrics.person_source == "none"
    assert metrics.crossing_undecided == "the robot tracked nobody in the aisle during the task"
    assert check.reasons[0].startswith("the robot tracked nobody")


def test_outside_truth_is_used_when_present() -> None:
    """A motion-capture system fills ``person_truth``: the tracker's holes do not matter."""
    samples, truth, crossing_s = crossing(0)
    mocap = [dataclasses.replace(s, people=()) for s in samples]
    verdict, metrics, _ = _judge(0, mocap)
    assert metrics.person_source == "truth" and metrics.crossing_undecided is None
    assert verdict == truth and metrics.crossing_s == pytest.approx(crossing_s)


def test_contacts_and_the_social_measures_come_from_the_tracks_without_truth() -> None:
    """Without truth a contact is still found: a bystander the robot tracked, standing where
    the robot drives into them, is a moving contact; personal space is measured on the
    tracks as on the truth (within a tick)."""
    samples, _, _ = crossing(3)
    _, truth, _ = _judge(3, samples)
    tracked = without_truth(samples)
    _, plain, _ = _judge(3, tracked)
    assert plain.contacts == 0 and truth.contacts == 0
    assert plain.personal_space_s == pytest.approx(truth.personal_space_s, abs=0.1 + 1e-9)
    assert plain.intimate_space_s == pytest.approx(truth.intimate_space_s, abs=0.1 + 1e-9)
    # a standing bystander (track 42) 0.36 m ahead of the robot for 0.5 s while it drives:
    # centre to centre less than the robot (0.27 m) and a tracked body (0.125 m)
    lane = STORE.aisle("left")
    moving = [i for i, s in enumerate(tracked) if s.robot_velocity.speed_mps > 0.2]
    touched = set(moving[5:10])
    bumped = []
    for i, s in enumerate(tracked):
        people = s.people
        if i in touched:
            ahead = 0.36
            x = s.robot_pose.x_m + ahead * math.cos(lane.heading_rad)
            y = s.robot_pose.y_m + ahead * math.sin(lane.heading_rad)
            people = (*people, PersonEstimate(42, x, y, 0.0, 0.0, 0.03))
        bumped.append(dataclasses.replace(s, people=people))
    _, m, _ = _judge(3, bumped)
    assert m.person_source == "tracked"
    assert m.contacts == 1 and m.moving_contacts == 1, m.contact_robot_speeds_mps
    assert m.contact_robot_speeds_mps[0] > 0.2
    assert m.intimate_space_s >= 0.5 - 1e-9
