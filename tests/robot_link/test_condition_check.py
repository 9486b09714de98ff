"""The condition check on simulated tasks: every condition shown when the robot behaves,
flagged with a plain reason when it does not or when its sensing failed."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from study_app.robot.condition_check import ConditionCheckConfig, check_condition
from study_app.robot.metrics import crossing_metrics
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.sim.simulator import PedestrianSpec, SensorFaults
from study_app.robot.types import Condition, PersonState
from study_app.robot.world import load_world

CONDITIONS = [
    Condition.from_switches(rotation=rotation, slide=slide)
    for rotation in (True, False)
    for slide in (True, False)
]
WORLD = load_world("senft2020_store")


def _crossing(condition: Condition, *, seed: int = 0, aisle: str = "left", **kwargs: object):
    pedestrian = kwargs.pop("pedestrian", PedestrianSpec(speed_mps=1.25, side="left"))
    return simulate(
        SimRun(
            world=WORLD, condition=condition, walker=pedestrian, seed=seed, aisle=aisle, **kwargs
        )
    )


@pytest.mark.parametrize("condition", CONDITIONS, ids=lambda c: c.label)
@pytest.mark.parametrize(
    ("aisle", "seed", "pedestrian"),
    [
        ("left", 0, PedestrianSpec(speed_mps=1.25, side="left")),
        ("right", 3, PedestrianSpec(speed_mps=1.4, side="right")),
    ],
    ids=["left-aisle", "right-aisle"],
)
def test_each_condition_is_shown(
    condition: Condition, aisle: str, seed: int, pedestrian: PedestrianSpec
) -> None:
    result = _crossing(condition, seed=seed, aisle=aisle, pedestrian=pedestrian)
    check = check_condition(condition=condition, metrics=result.metrics, samples=result.samples)
    assert check.shown, check.reasons
    assert check.sensing_ok and not check.flagged
    assert check.reasons == []
    details = check.details
    if condition.rotation:
        assert details["turned_before_crossing_deg"] >= 50
    else:
        assert details["turned_max_deg"] <= 10
    if condition.slide:
        assert details["speed_at_crossing_mps"] >= 0.05
    else:
        assert details["moved_while_waiting_m"] <= 0.10


def test_a_robot_running_the_wrong_condition_is_flagged_with_every_reason() -> None:
    ran = Condition.from_switches(rotation=True, slide=True)
    expected = Condition.from_switches(rotation=False, slide=False)
    result = _crossing(ran)
    check = check_condition(condition=expected, metrics=result.metrics, samples=result.samples)
    assert not check.shown and check.sensing_ok and check.flagged
    text = " | ".join(check.reasons)
    assert (
        "the robot ran with rotation on, slide on but the session's condition is "
        "rotation off, slide off" in text
    )
    assert "rotation off but the robot turned 6" in text  # about 60 deg
    assert "slide off but the robot moved" in text


def test_a_robot_that_claims_the_condition_but_does_not_show_it_is_flagged() -> None:
    """What the telemetry shows counts, not what the robot says it ran."""
    result = _crossing(Condition.from_switches(rotation=False, slide=False))
    claimed = Condition.from_switches(rotation=True, slide=True)
    metrics = replace(result.metrics, condition=claimed)
    check = check_condition(condition=claimed, metrics=metrics, samples=result.samples)
    assert not check.shown
    assert any(
        r.startswith("rotation on but the robot turned only") and "before the crossing" in r
        for r in check.reasons
    ), check.reasons
    assert any(r.startswith("slide on but the robot") for r in check.reasons), check.reasons
    assert check.details["turned_before_crossing_deg"] < 10


@pytest.mark.parametrize(
    ("faults", "words", "injected"),
    [
        (
            SensorFaults(tracking_dropout_s=2.5),
            "lost track of the person for 2.",
            "tracking_dropout",
        ),
        (SensorFaults(localisation_jump_m=0.3), "localisation jumped", "localisation_jump"),
    ],
    ids=["tracking-dropout", "localisation-jump"],
)
def test_sensor_faults_are_flagged_with_the_reason(
    faults: SensorFaults, words: str, injected: str
) -> None:
    condition = Condition.from_switches(rotation=True, slide=True)
    result = _crossing(condition, faults=faults)
    check = check_condition(condition=condition, metrics=result.metrics, samples=result.samples)
    assert not check.sensing_ok and check.flagged
    assert any(words in reason for reason in check.reasons), check.reasons
    assert check.details["faults_injected"] == [injected]


def test_a_fault_that_spoils_the_slide_off_wait_flags_both() -> None:
    condition = Condition.from_switches(rotation=True, slide=False)
    faults = SensorFaults(localisation_jump_m=0.3, localisation_jump_direction="wall")
    result = _crossing(condition, faults=faults)
    check = check_condition(condition=condition, metrics=result.metrics, samples=result.samples)
    assert not check.shown and not check.sensing_ok
    assert any(r.startswith("slide off but the robot") for r in check.reasons), check.reasons


def test_no_crossing_means_the_condition_could_not_be_seen() -> None:
    condition = Condition.from_switches(rotation=True, slide=True)
    result = _crossing(condition)
    # the same run with the person standing beyond the aisle's far end: never passed
    aisle = WORLD.aisle("left")
    x, y = aisle.from_frame(aisle.length_m + 1.5, 0.0)
    still = PersonState(x, y, aisle.heading_rad + math.pi, 0.0, 0.0, behaviour="stand")
    samples = [replace(s, person_truth=still) for s in result.samples]
    metrics = crossing_metrics(samples, world=WORLD, aisle="left", condition=condition)
    check = check_condition(condition=condition, metrics=metrics, samples=samples)
    assert not check.shown
    assert check.reasons[0].startswith("no crossing happened")


def test_a_robot_that_tracked_nobody_is_told_so_not_no_crossing() -> None:
    """The same run as a real robot whose tracker never saw anybody (issue 20)."""
    condition = Condition.from_switches(rotation=True, slide=True)
    result = _crossing(condition)
    samples = [replace(s, person_truth=None, people=()) for s in result.samples]
    metrics = crossing_metrics(samples, world=WORLD, aisle="left", condition=condition)
    check = check_condition(condition=condition, metrics=metrics, samples=samples)
    assert not check.shown
    assert check.reasons[0] == (
        "the robot tracked nobody in the aisle during the task, too little to decide whether "
        "the condition was shown"
    )


def test_stricter_thresholds_flag_a_normal_task() -> None:
    condition = Condition.from_switches(rotation=True, slide=True)
    result = _crossing(condition)
    strict = ConditionCheckConfig(rotation_on_min_deg=80.0)
    check = check_condition(
        condition=condition, metrics=result.metrics, samples=result.samples, config=strict
    )
    assert not check.shown
    assert "needs at least 80 deg" in check.reasons[0]
    assert check.to_dict()["flagged"] is True


def test_bad_input_is_refused() -> None:
    result = _crossing(Condition())
    with pytest.raises(ValueError, match="no telemetry"):
        check_condition(condition=Condition(), metrics=result.metrics, samples=[])
    with pytest.raises(ValueError, match="rotation_off_max_deg must be below"):
        ConditionCheckConfig(rotation_on_min_deg=10.0, rotation_off_max_deg=20.0)
    with pytest.raises(ValueError, match="still_speed_mps"):
        ConditionCheckConfig(still_speed_mps=-1.0)


def test_a_same_side_person_explains_the_missing_slide() -> None:
    """Sec. 6.1: the robot keeps its side and stops in front of a person on its side."""
    condition = Condition.from_switches(rotation=False, slide=True)
    result = _crossing(condition, pedestrian=PedestrianSpec(speed_mps=1.2, side="same"))
    check = check_condition(condition=condition, metrics=result.metrics, samples=result.samples)
    assert not check.shown and check.sensing_ok
    assert any(reason.startswith("slide on but") for reason in check.reasons)
    assert "the person walked on the robot's side and it stopped for them, as designed" in (
        check.reasons
    )
