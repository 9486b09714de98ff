"""The one simulation entry point (``sim/run.py``) and the flat metric rows (``metric_rows.py``).

The rows are checked against what ``study-app simulate --json`` prints (the CLI, a separate
path to the same numbers), value by value.
"""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.robot.metric_rows import (
    PERSON_COLUMNS,
    RUN_COLUMNS,
    metric_row,
    person_rows,
)
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, scenario_run, simulate
from study_app.robot.sim.scenario import load_scenario
from study_app.robot.types import Condition, CrossingMetrics

KIND_TYPES = {"bool": (bool,), "int": (int,), "float": (float, int), "str": (str,)}


def _assert_row_matches_report(row: dict, report: dict) -> None:
    """Every scalar of the report is in the row unchanged; nested values flattened."""
    assert list(row) == [c.name for c in RUN_COLUMNS]
    for key, value in report.items():
        if key == "condition":
            switches = value["overrides"]
            assert row["condition_label"] == value["label"]
            assert (row["rotation"], row["slide"]) == (
                switches["planner.rotation_enabled"],
                switches["planner.slide_enabled"],
            )
        elif key != "people" and isinstance(value, list):  # reasons, contact speeds
            assert row[key] == "; ".join(str(v) for v in value), key
        elif key != "people":
            assert row[key] == value, key
            assert type(row[key]) is type(value), key
    for column in RUN_COLUMNS:
        value = row[column.name]
        assert value is None or isinstance(value, KIND_TYPES[column.kind]), column
        if column.kind == "int":
            assert not isinstance(value, bool), column


@pytest.mark.parametrize(
    "args",
    [
        ["--perception", "model", "--seed", "2", "--human-side", "same"],
        ["--perception", "lidar", "--seed", "1", "--rotation", "off"],
        ["--perception", "lidar", "--seed", "3", "--initial-pose", "unknown"],
    ],
    ids=["model-same", "lidar", "lidar-lost"],
)
def test_row_equals_simulate_json(args: list[str]) -> None:
    printed = CliRunner().invoke(app, ["simulate", "--json", *args])
    assert printed.exit_code == 0, printed.output
    report = json.loads(printed.stdout)
    seed = int(args[args.index("--seed") + 1])
    result = simulate(
        SimRun(
            condition=Condition.from_switches(rotation="off" not in args, slide=True),
            walker=PedestrianSpec(
                side="same" if "same" in args else "left",
            ),
            seed=seed,
            perception=args[1],  # type: ignore[arg-type]
            initial_pose="unknown" if "unknown" in args else "known",
        )
    )
    ours = json.loads(json.dumps(result.report()))  # the CLI prints NaN-free JSON
    assert ours == report
    _assert_row_matches_report(metric_row(result.report()), report)
    lidar = args[1] == "lidar"
    row = metric_row(result.report())
    assert (row["localisation_rmse_m"] is not None) == lidar
    assert (row["localisation_converged_s"] is not None) == ("unknown" in args)


def test_scenario_row_and_person_rows_match_the_scenario_json() -> None:
    printed = CliRunner().invoke(app, ["simulate", "--json", "--scenario", "three_people"])
    assert printed.exit_code == 0, printed.output
    report = json.loads(printed.stdout)
    result = simulate(scenario_run(load_scenario("three_people")))
    row = metric_row(result.metrics.to_dict())
    _assert_row_matches_report(row, report)
    people = person_rows(report)
    assert len(people) == 3 == len(report["people"])
    for flat, nested in zip(people, report["people"], strict=True):
        assert list(flat) == [c.name for c in PERSON_COLUMNS]
        assert flat == nested


def test_every_metric_has_a_column_and_unknown_keys_are_refused() -> None:
    names = {c.name for c in RUN_COLUMNS}
    from dataclasses import fields

    assert {f.name for f in fields(CrossingMetrics)} - {"condition", "people"} <= names
    assert len(names) == len(RUN_COLUMNS)  # no column twice
    with pytest.raises(ValueError, match="no_such_metric"):
        metric_row({"no_such_metric": 1.0})


def test_a_run_needs_someone_and_one_expectation_per_person() -> None:
    with pytest.raises(ValueError, match="at least one person"):
        SimRun()
    with pytest.raises(ValueError, match="people_pass gives 0 expectations for 1 people"):
        SimRun(people=(PedestrianSpec(),))
    with pytest.raises(ValueError, match="initial_pose"):
        SimRun(walker=PedestrianSpec(), initial_pose="lost")  # type: ignore[arg-type]


def test_a_walker_and_scenario_people_together() -> None:
    """Both kinds of people in one run: the expectations pair with the scenario's people."""
    run = SimRun(
        walker=PedestrianSpec(speed_mps=1.2, side="left"),
        people=(PedestrianSpec(speed_mps=1.0, enter_s=6.0, lateral_m=-0.1),),
        people_pass=(True,),
        perception="model",
        max_s=60.0,
        seed=4,
    )
    result = simulate(run)
    m = result.metrics
    assert len(m.people) == 2  # everyone measured: the walker and the scenario's person
    assert not m.collision
    assert all(p.got_past for p in m.people)
    assert math.isfinite(result.samples[-1].t_s) and result.samples[-1].t_s <= 61.0


def test_the_same_run_gives_the_same_result() -> None:
    run = scenario_run(load_scenario("two_people"))
    a, b = simulate(run), simulate(run)
    assert a.samples == b.samples and a.metrics == b.metrics
