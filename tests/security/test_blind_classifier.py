"""Blinding against a reader of the live view: classify the slide and rotation factors from what
a blind login receives of a task's telemetry, and stay at chance.

Simulated crossings of all four conditions (walker speeds, sides and seeds varied) go through
``_blind.sample``, the one filter of the WebSocket and the telemetry route. From the samples a
blind viewer gets, every numeric or boolean field at any depth becomes per-task features
(mean, spread, the share of samples equal to the one before: "standing still"); a
leave-one-out nearest-neighbour classifier and the best single-feature threshold try to name
each task's factor level. Both must stay near chance. The same classifier on what blind mode
used to send (the robot's x, y at 10 Hz) names slide almost every time: it has teeth.

What stays observable, by design: how long a task takes (the session's next step appears when
the robot reports the task done) - as it is to anyone in the room.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from statistics import mean, pstdev
from typing import Any

import pytest

from study_app.api._blind import sample as blind_sample
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.types import Condition

N_PER_CONDITION = 8  # 32 crossings, ~1 s of simulation


def _leaves(value: Any, path: str = "") -> Iterator[tuple[str, float]]:
    if isinstance(value, bool):
        yield path, float(value)
    elif isinstance(value, int | float):
        if math.isfinite(value):
            yield path, float(value)
    elif isinstance(value, dict):
        for key, inner in value.items():
            yield from _leaves(inner, f"{path}.{key}")
    elif isinstance(value, list):
        for index, inner in enumerate(value):
            yield from _leaves(inner, f"{path}[{index}]")


def _features(samples: list[dict[str, Any]]) -> dict[str, float]:
    """Per-task features of every field the viewer received."""
    series: dict[str, list[float]] = {}
    for received in samples:
        for path, value in _leaves(received):
            series.setdefault(path, []).append(value)
    out: dict[str, float] = {}
    for path, values in series.items():
        repeats = sum(1 for a, b in zip(values, values[1:], strict=False) if abs(a - b) < 1e-6)
        out[f"{path}:mean"] = mean(values)
        out[f"{path}:spread"] = pstdev(values)
        out[f"{path}:still"] = repeats / max(1, len(values) - 1)
        out[f"{path}:present"] = len(values) / len(samples)
    return out


def _crossings() -> list[tuple[Condition, list[dict[str, Any]]]]:
    runs = []
    for rotation in (True, False):
        for slide in (True, False):
            for k in range(N_PER_CONDITION):
                result = simulate(
                    SimRun(
                        condition=Condition.from_switches(rotation=rotation, slide=slide),
                        walker=PedestrianSpec(
                            speed_mps=0.9 + 0.05 * k, side="left" if k % 2 else "right"
                        ),
                        seed=100 + k,
                        perception="model",
                    )
                )
                runs.append(
                    (
                        Condition.from_switches(rotation=rotation, slide=slide),
                        [s.to_dict() for s in result.samples],
                    )
                )
    return runs


@pytest.fixture(scope="module")
def crossings() -> list[tuple[Condition, list[dict[str, Any]]]]:
    return _crossings()


def _accuracy(rows: list[dict[str, float]], labels: list[bool]) -> float:
    """The better of leave-one-out 1-NN (z-scored features) and the best single threshold."""
    keys = sorted({k for row in rows for k in row})
    matrix = [[row.get(k, 0.0) for k in keys] for row in rows]
    if not keys:
        return 0.5  # nothing received to tell tasks apart
    columns = list(zip(*matrix, strict=True))
    scale = [pstdev(c) or 1.0 for c in columns]
    centre = [mean(c) for c in columns]
    z = [[(v - m) / s for v, m, s in zip(row, centre, scale, strict=True)] for row in matrix]
    hits = 0
    for i, row in enumerate(z):
        others = [j for j in range(len(z)) if j != i]
        nearest = min(
            others, key=lambda j: sum((a - b) ** 2 for a, b in zip(row, z[j], strict=True))
        )
        hits += labels[nearest] == labels[i]
    best = hits / len(z)
    for column in columns:  # every cut of every feature, in sample: generous to the reader
        ranked = sorted(zip(column, labels, strict=True))
        for cut in range(1, len(ranked)):
            threshold = (ranked[cut - 1][0] + ranked[cut][0]) / 2
            right = sum((v > threshold) == label for v, label in ranked) / len(ranked)
            best = max(best, right, 1 - right) if len({v for v, _ in ranked}) > 1 else best
    return best


CHANCE_CEILING = 0.72  # 32 tasks: chance is 0.5; the best of many thresholds overfits a little


@pytest.mark.parametrize("factor", ["slide", "rotation"])
def test_a_blind_viewer_cannot_tell_the_condition_from_the_live_samples(
    crossings: list[tuple[Condition, list[dict[str, Any]]]], factor: str
) -> None:
    received = [[blind_sample(s, blind=True) for s in samples] for _c, samples in crossings]
    rows = [_features(task) for task in received]
    labels = [getattr(condition, factor) for condition, _s in crossings]
    assert _accuracy(rows, labels) <= CHANCE_CEILING


def test_the_classifier_names_slide_from_what_blind_mode_used_to_send(
    crossings: list[tuple[Condition, list[dict[str, Any]]]],
) -> None:
    """Positions alone (the robot's x, y at 10 Hz, as blind mode sent them): slide is read."""
    old: Callable[[dict[str, Any]], dict[str, Any]] = lambda s: {  # noqa: E731
        "robot_pose": {k: s["robot_pose"][k] for k in ("x_m", "y_m")}
    }
    rows = [_features([old(s) for s in samples]) for _c, samples in crossings]
    labels = [condition.slide for condition, _s in crossings]
    assert _accuracy(rows, labels) >= 0.9
