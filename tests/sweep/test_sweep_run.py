"""``study-app sweep`` end to end: rows equal ``study-app simulate``, failures, resume, Ray.

The oracle for a row is the CLI's own ``simulate --json`` of the same cell, run separately;
for scenario cells the scenario file each cell stands for is written out by hand here.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, scenario_run, simulate
from study_app.robot.sim.scenario import load_scenario
from study_app.robot.types import Condition
from study_app.sweep import runner as sweep_runner
from study_app.sweep.spec import load_sweep
from study_app.sweep.store import CHECKPOINT, OutputFolder, SweepTables

SCENARIO = """
description = "two people in the lab's aisle"
aisle_width_m = 1.0
max_s = 60
[[people]]
speed_mps = {first}
offset_m = 0.1
[[people]]
enter_s = 4.0
speed_mps = 1.1
offset_m = -0.1
"""


def sweep_file(folder: Path, text: str) -> Path:
    """A sweep file in ``folder`` (scenario files and maps beside it)."""
    path = folder / "sweep.toml"
    path.write_text(text, encoding="utf-8")
    return path


def sweep(*args: str, summary: bool = False):
    """``study-app sweep ARGS`` in process; the plots (seconds each) only when asked for."""
    return CliRunner().invoke(app, ["sweep", *args, *([] if summary else ["--no-summary"])])


def simulate_json(*args: str) -> dict:
    printed = CliRunner().invoke(app, ["simulate", "--json", *args])
    assert printed.exit_code == 0, printed.output
    return json.loads(printed.stdout)


def assert_row_is(row: pd.Series, report: dict) -> None:
    for key, value in report.items():
        if key == "condition":
            assert row["condition_label"] == value["label"]
            assert (bool(row["rotation"]), bool(row["slide"])) == (
                value["overrides"]["planner.rotation_enabled"],
                value["overrides"]["planner.slide_enabled"],
            )
        elif key in ("safety_stop_reasons", "contact_robot_speeds_mps"):
            assert row[key] == "; ".join(str(v) for v in value)
        elif key == "people":
            continue
        elif value is None:
            assert row[key] is None or (isinstance(row[key], float) and math.isnan(row[key])), key
        else:
            assert row[key] == value, key  # bit for bit: the floats as printed


def test_crossing_rows_equal_simulate_json(tmp_path: Path) -> None:
    file = tmp_path / "crossing.toml"
    file.write_text(
        'scenarios = ["crossing"]\nseeds = [3]\n[axes]\n'
        'condition = ["rotation=on,slide=off", "rotation=off,slide=on"]\n'
        '"walker.side" = ["left", "same"]\n[fixed]\nperception = "lidar"\n'
        '"walker.speed_mps" = 1.3\n',
        encoding="utf-8",
    )
    out = tmp_path / "out"
    done = sweep(str(file), "--out", str(out), "--workers", "2", "--json", summary=True)
    assert done.exit_code == 0, done.output
    summary = json.loads(done.stdout)
    assert summary["cells"] == summary["ran"] == 4 and summary["failed"] == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 4 and runs["error"].isna().all()
    for _, row in runs.iterrows():
        rotation, slide = (part.split("=")[1] for part in row["condition"].split(","))
        report = simulate_json(
            "--rotation",
            rotation,
            "--slide",
            slide,
            "--human-side",
            row["walker.side"],
            "--human-speed",
            "1.3",
            "--seed",
            "3",
            "--perception",
            "lidar",
        )
        assert_row_is(row, report)
        assert row["localisation_rmse_m"] == report["localisation_rmse_m"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["executor"] == "local" and manifest["workers"] == 2
    assert manifest["cells"] == 4 and manifest["versions"]["pyarrow"]
    assert (out / "plots" / "condition.png").stat().st_size > 10_000
    assert (out / "plots" / "walker.side.png").exists()
    text = (out / "summary.md").read_text()
    assert "## condition" in text and "rotation=off,slide=on" in text
    assert not (out / CHECKPOINT).exists()


def test_scenario_rows_and_people_equal_simulate_json(tmp_path: Path) -> None:
    (tmp_path / "lab.toml").write_text(SCENARIO.format(first=1.2), encoding="utf-8")
    file = sweep_file(
        tmp_path,
        'scenarios = ["lab.toml"]\nseeds = [5]\n[axes]\n"people[0].speed_mps" = [0.9, 1.4]\n'
        '[fixed]\n"planner.patience_s" = 12.0\ncondition = "rotation=on,slide=off"\n',
    )
    out = tmp_path / "out"
    done = sweep(str(file), "--out", str(out), "--executor", "serial")
    assert done.exit_code == 0, done.output
    runs = pd.read_parquet(out / "runs.parquet")
    people = pd.read_parquet(out / "people.parquet")
    assert len(runs) == 2 and len(people) == 4
    for speed in (0.9, 1.4):
        # the scenario file this cell stands for, written out by hand
        cell_file = tmp_path / f"cell-{speed}.toml"
        cell_file.write_text(
            'rotation = "on"\nslide = "off"\nseed = 5\n'
            + SCENARIO.format(first=speed)
            + "[robot.planner]\npatience_s = 12.0\n",
            encoding="utf-8",
        )
        report = simulate_json("--scenario", str(cell_file))
        row = runs[runs["people[0].speed_mps"] == speed].iloc[0]
        assert_row_is(row, report)
        mine = people[people["cell"] == row["cell"]].sort_values("index")
        for (_, person), expected in zip(mine.iterrows(), report["people"], strict=True):
            for key, value in expected.items():
                if value is None:
                    assert person[key] is None or math.isnan(person[key]), key
                else:
                    assert person[key] == value, key


def test_a_failing_cell_is_a_row_with_its_error_and_the_rest_run(tmp_path: Path) -> None:
    (tmp_path / "broken_map.toml").write_text('name = "half a map"\n', encoding="utf-8")
    file = sweep_file(
        tmp_path,
        'scenarios = ["crossing"]\nseeds = [1, 2]\n[axes]\n'
        'map = ["senft2020_store", "broken_map.toml"]\n[fixed]\nperception = "ground_truth"\n',
    )
    out = tmp_path / "out"
    done = sweep(str(file), "--out", str(out), "--workers", "2", summary=True)
    assert done.exit_code == 1, done.output
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 4
    bad = runs[runs["map"] == "broken_map.toml"]
    good = runs[runs["map"] == "senft2020_store"]
    assert bad["error"].notna().all() and good["error"].isna().all()
    assert all("map" in e.lower() or "boundary" in e for e in bad["error"])
    assert bad["collision"].isna().all() and (bad["perception"] == "ground_truth").all()
    assert good["reached_goal"].all()
    assert "## Failed cells (2)" in (out / "summary.md").read_text()


def test_resume_runs_only_what_did_not_finish(tmp_path: Path) -> None:
    file = tmp_path / "sweep.toml"
    text = 'scenarios = ["crossing"]\nseeds = [1, 2]\n[fixed]\nperception = "model"\n'
    file.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert sweep(str(file), "--out", str(out), "--executor", "serial").exit_code == 0
    first = pd.read_parquet(out / "runs.parquet")
    again = sweep(str(file), "--out", str(out))
    assert again.exit_code == 2 and "--resume" in again.stderr
    file.write_text(text.replace("[1, 2]", "[1, 2, 3]"), encoding="utf-8")
    resumed = sweep(str(file), "--out", str(out), "--resume", "--executor", "serial", "--json")
    assert resumed.exit_code == 0, resumed.output
    assert json.loads(resumed.stdout) | {"files": []} == json.loads(resumed.stdout) | {
        "ran": 1,
        "kept": 2,
        "cells": 3,
        "files": [],
    }
    after = pd.read_parquet(out / "runs.parquet")
    assert list(after["seed"]) == [1, 2, 3]
    pd.testing.assert_frame_equal(after.iloc[:2], first)  # kept rows unchanged


def test_an_interrupted_sweep_keeps_its_checkpoint_and_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    file = sweep_file(
        tmp_path,
        'scenarios = ["crossing"]\nseeds = { from = 0, count = 4 }\n[fixed]\n'
        'perception = "ground_truth"\n',
    )
    loaded = load_sweep(file)
    out = tmp_path / "out"
    real = sweep_runner.run_serial
    calls = {"n": 0}

    def interrupted(cells, **options):
        for outcome in real(cells, **options):
            calls["n"] += 1
            if calls["n"] == 3:
                raise KeyboardInterrupt
            yield outcome

    monkeypatch.setattr(sweep_runner, "run_serial", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep_runner.run_sweep(
            loaded, out, executor="serial", workers=1, telemetry=True, summary=False
        )
    assert (out / CHECKPOINT).exists() and not (out / "runs.parquet").exists()
    folder = OutputFolder(out, SweepTables(loaded))
    assert len(folder.prepare(resume=True)) == 2
    monkeypatch.setattr(sweep_runner, "run_serial", real)
    report = sweep_runner.run_sweep(
        loaded, out, executor="serial", workers=1, resume=True, telemetry=True, summary=False
    )
    assert (report.ran, report.kept, report.failed) == (2, 2, 0)
    runs = pd.read_parquet(out / "runs.parquet")
    assert list(runs["seed"]) == [0, 1, 2, 3]
    # the telemetry of the cells from before the interruption survived it, tick by tick
    ticks = pd.read_parquet(out / "telemetry.parquet")
    fresh = tmp_path / "fresh"
    sweep_runner.run_sweep(
        loaded, fresh, executor="serial", workers=1, telemetry=True, summary=False
    )
    pd.testing.assert_frame_equal(ticks, pd.read_parquet(fresh / "telemetry.parquet"))
    assert list(dict.fromkeys(ticks["cell"])) == list(runs["cell"])


def test_telemetry_is_the_runs_samples(tmp_path: Path) -> None:
    """Oracle: the samples of the same run from the simulator's entry point, in process."""
    file = sweep_file(
        tmp_path,
        'scenarios = ["crossing", "two_people"]\nseeds = [2]\n[fixed]\nperception = "model"\n'
        'condition = "rotation=on,slide=off"\n',
    )
    out = tmp_path / "out"
    done = sweep(str(file), "--out", str(out), "--workers", "2", "--telemetry")
    assert done.exit_code == 0, done.output
    ticks = pd.read_parquet(out / "telemetry.parquet")
    people = pd.read_parquet(out / "telemetry_people.parquet")
    runs = pd.read_parquet(out / "runs.parquet").set_index("scenario")
    condition = Condition.from_switches(rotation=True, slide=False)
    crossing = simulate(
        SimRun(condition=condition, walker=PedestrianSpec(), seed=2, perception="model")
    ).samples
    loaded = load_scenario("two_people")
    scenario = loaded.scenario.model_copy(update={"seed": 2, "rotation": "on", "slide": "off"})
    two = simulate(scenario_run(scenario)).samples
    for name, samples in (("crossing", crossing), ("two_people", two)):
        mine = ticks[ticks["cell"] == runs.loc[name, "cell"]]
        assert len(mine) == len(samples)
        assert list(mine["robot_x_m"]) == [s.robot_pose.x_m for s in samples]
        assert list(mine["phase"]) == [s.phase for s in samples]
        assert list(mine["command_vy_mps"]) == [s.command.vy_mps for s in samples]
        theirs = people[people["cell"] == runs.loc[name, "cell"]]
        present = [
            (round(s.t_s - samples[0].t_s, 6), k, p.x_m)
            for s in samples
            for k, p in enumerate(s.all_people())
            if p.behaviour != "absent"
        ]
        assert list(zip(theirs["t_s"], theirs["index"], theirs["x_m"], strict=True)) == present
    assert set(people.loc[people["cell"] == runs.loc["two_people", "cell"], "index"]) == {0, 1}


def test_without_ray_the_ray_executor_is_refused_naming_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    file = sweep_file(tmp_path, 'scenarios = ["crossing"]\nseeds = [1]\n')
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    done = sweep(str(file), "--out", str(tmp_path / "out"), "--executor", "ray")
    assert done.exit_code == 2
    assert "'ray' extra" in done.stderr
    assert not (tmp_path / "out").exists()
    done = sweep(str(file), "--out", str(tmp_path / "out"), "--address", "auto")
    assert done.exit_code == 2 and "--executor ray" in done.stderr


@pytest.mark.slow
def test_a_small_sweep_on_a_local_ray_equals_the_local_pool(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    file = sweep_file(
        tmp_path,
        'scenarios = ["crossing", "two_people"]\nseeds = [1, 2]\n[axes]\n'
        'condition = ["rotation=on,slide=on", "rotation=off,slide=off"]\n'
        '[fixed]\nperception = "model"\n',
    )
    on_ray = sweep(str(file), "--out", str(tmp_path / "ray"), "--executor", "ray", "--workers", "2")
    assert on_ray.exit_code == 0, on_ray.output
    local = sweep(str(file), "--out", str(tmp_path / "local"), "--workers", "2")
    assert local.exit_code == 0, local.output
    a = pd.read_parquet(tmp_path / "ray" / "runs.parquet").drop(columns="wall_s")
    b = pd.read_parquet(tmp_path / "local" / "runs.parquet").drop(columns="wall_s")
    assert len(a) == 8
    pd.testing.assert_frame_equal(a, b)
    manifest = json.loads((tmp_path / "ray" / "manifest.json").read_text())
    assert manifest["executor"] == "ray" and manifest["versions"]["ray"]


def test_dry_run_lists_the_cells_a_run_then_makes(tmp_path: Path) -> None:
    file = sweep_file(
        tmp_path,
        'scenarios = ["crossing"]\nseeds = [1, 2]\n[axes]\n"walker.speed_mps" = [1.0, 1.4]\n'
        '[fixed]\nperception = "ground_truth"\n',
    )
    listed = sweep(str(file), "--dry-run", "--json")
    assert listed.exit_code == 0, listed.output
    cells = json.loads(listed.stdout)["cells"]
    assert len(cells) == 4 and not (tmp_path / "out").exists()
    assert cells[0]["document"]["walker"] == {"speed_mps": 1.0}
    assert "4 cells = 1 scenario(s) x 2 axis" in sweep(str(file), "--dry-run").stdout
    assert sweep(str(file)).exit_code == 2  # no --out, no --dry-run
    assert sweep(str(file), "--out", str(tmp_path / "out"), "--executor", "serial").exit_code == 0
    ran = pd.read_parquet(tmp_path / "out" / "runs.parquet")
    assert list(ran["cell"]) == [c["cell"] for c in cells]


def test_extra_columns_come_from_a_function_of_the_whole_run(tmp_path: Path) -> None:
    file = sweep_file(
        tmp_path,
        'scenarios = ["crossing"]\nseeds = [1]\n[axes]\n'
        'condition = ["rotation=on,slide=on", "rotation=on,slide=off"]\n'
        '[fixed]\nperception = "model"\n',
    )
    out = tmp_path / "out"
    done = sweep(
        str(file),
        "--out",
        str(out),
        "--workers",
        "2",
        "--extra",
        "tests.sweep.extras:ticks_and_waiting",
        "--telemetry",
    )
    assert done.exit_code == 0, done.output
    runs = pq.read_table(out / "runs.parquet").to_pylist()
    ticks = pd.read_parquet(out / "telemetry.parquet")
    for row in runs:
        mine = ticks[ticks["cell"] == row["cell"]]
        assert row["extra.ticks"] == len(mine)
        assert row["extra.wait_s"] == round(0.1 * int((mine["phase"] == "wait").sum()), 6)
        assert row["extra.last_phase"] == mine["phase"].iloc[-1]
        assert row["extra.never"] is None
    assert runs[0]["extra.wait_s"] == 0.0 and runs[1]["extra.wait_s"] > 0.0  # slide off waits
    bad = sweep(
        str(file),
        "--out",
        str(tmp_path / "bad"),
        "--executor",
        "serial",
        "--extra",
        "tests.sweep.extras:not_a_scalar",
    )
    assert bad.exit_code == 1
    errors = pd.read_parquet(tmp_path / "bad" / "runs.parquet")["error"]
    assert all("scalars only" in e for e in errors)
    for name, problem in (
        ("no_such_module:f", "cannot import"),
        ("tests.sweep.extras:nope", "no function"),
        ("justaname", "MODULE:FUNCTION"),
    ):
        refused = sweep(str(file), "--out", str(tmp_path / "x"), "--extra", name)
        assert refused.exit_code == 2 and problem in refused.stderr


def test_a_dead_worker_stops_the_sweep_with_a_message_and_keeps_what_finished(
    tmp_path: Path,
) -> None:
    file = sweep_file(
        tmp_path,
        'scenarios = ["crossing"]\nseeds = [1, 2]\n[fixed]\nperception = "ground_truth"\n',
    )
    out = tmp_path / "out"
    died = sweep(
        str(file),
        "--out",
        str(out),
        "--workers",
        "2",
        "--extra",
        "tests.sweep.extras:dies_on_seed_2",
    )
    assert died.exit_code == 1
    assert "worker process died" in died.stderr and "--resume" in died.stderr
    assert not (out / "runs.parquet").exists()  # nothing half-written as if finished
    resumed = sweep(str(file), "--out", str(out), "--resume", "--executor", "serial")
    assert resumed.exit_code == 0, resumed.output
    assert len(pd.read_parquet(out / "runs.parquet")) == 2


def test_a_pessimistic_sensors_cell_equals_simulate_with_sensors(tmp_path: Path) -> None:
    file = sweep_file(
        tmp_path,
        'scenarios = ["crossing"]\nseeds = [3]\n[fixed]\nperception = "model"\n'
        '"sensors.profile" = "pessimistic"\n"walker.side" = "right"\n',
    )
    out = tmp_path / "out"
    assert sweep(str(file), "--out", str(out), "--executor", "serial").exit_code == 0
    row = pd.read_parquet(out / "runs.parquet").iloc[0]
    report = simulate_json(
        "--seed",
        "3",
        "--perception",
        "model",
        "--sensors",
        "pessimistic",
        "--human-side",
        "right",
    )
    assert_row_is(row, report)
