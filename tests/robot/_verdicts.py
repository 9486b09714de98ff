"""A task's verdict as the app reaches it, with and without the simulator's ground truth."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

from study_app.robot.condition_check import ConditionCheck, check_condition
from study_app.robot.metrics import crossing_metrics
from study_app.robot.types import Condition, CrossingMetrics, TelemetrySample
from study_app.robot.world import World


class Verdict(NamedTuple):
    """What decides a task: the app takes its task_done (the crossing happened or the robot
    reached the far end: ``services.robot_link.normalise_task_done``), the condition was
    shown, the sensing held."""

    accepted: bool
    shown: bool
    sensing_ok: bool


def without_truth(samples: Sequence[TelemetrySample]) -> list[TelemetrySample]:
    """The samples as a real robot sends them: no ``person_truth`` (nor the clearance to it)."""
    return [
        dataclasses.replace(s, person_truth=None, people_truth=(), clearance_person_m=None)
        for s in samples
    ]


def judge(
    samples: Sequence[TelemetrySample], *, world: World, aisle: str, condition: Condition
) -> tuple[Verdict, CrossingMetrics, ConditionCheck]:
    metrics = crossing_metrics(samples, world=world, aisle=aisle, condition=condition)
    check = check_condition(condition=condition, metrics=metrics, samples=list(samples))
    accepted = metrics.person_got_past or metrics.reached_goal
    return Verdict(accepted, check.shown, check.sensing_ok), metrics, check
