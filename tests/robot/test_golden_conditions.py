"""The paper's 4 conditions give the same telemetry, bit for bit, as before issue 24.

``fixtures/golden_conditions.json`` holds SHA-256 digests of the telemetry and of the metrics
(without the ``condition`` key, whose form changed) of 12 runs, recorded on main at f504909,
before the robot Condition became a label plus parameter overrides. A deliberate change of
behaviour (the planner, the sensors) re-records them:
``STUDY_APP_WRITE_GOLDEN=1 pytest tests/robot/test_golden_conditions.py``; say why in the
commit.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import pytest

from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimResult, SimRun, simulate
from study_app.robot.types import Condition

FIXTURE = Path(__file__).parent / "fixtures" / "golden_conditions.json"
CASES: list[dict[str, Any]] = json.loads(FIXTURE.read_text())


def _digest(value: Any) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()


def _record(case: dict[str, Any], result: SimResult) -> dict[str, Any]:
    metrics = result.metrics.to_dict()
    metrics.pop("condition")
    return {
        **{k: case[k] for k in ("rotation", "slide", "seed", "walker_side", "perception")},
        "samples": len(result.samples),
        "telemetry_sha256": _digest([s.to_dict() for s in result.samples]),
        "metrics_sha256": _digest(metrics),
    }


def _run(case: dict[str, Any]) -> SimResult:
    return simulate(
        SimRun(
            condition=Condition.from_switches(rotation=case["rotation"], slide=case["slide"]),
            walker=PedestrianSpec(speed_mps=1.0, side=case["walker_side"]),
            seed=case["seed"],
            perception=case["perception"],
        )
    )


def test_the_fixture_covers_the_four_cells_and_both_perceptions() -> None:
    cells = {(c["rotation"], c["slide"]) for c in CASES}
    assert cells == {(r, s) for r in (True, False) for s in (True, False)}
    assert {c["perception"] for c in CASES} == {"model", "lidar"}


@pytest.mark.slow
def test_same_seeds_same_telemetry_as_before() -> None:
    records = [_record(case, _run(case)) for case in CASES]
    if os.environ.get("STUDY_APP_WRITE_GOLDEN"):
        FIXTURE.write_text(json.dumps(records, indent=1) + "\n")
    changed = [
        (r["rotation"], r["slide"], r["seed"], r["perception"])
        for r, case in zip(records, CASES, strict=True)
        if r != case
    ]
    assert not changed, f"telemetry or metrics differ from the recorded ones: {changed}"
