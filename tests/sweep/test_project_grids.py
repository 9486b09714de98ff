"""The project's own grids as sweep files (tests/sweeps/), run by ``study-app sweep``'s code.

Each grid runs once per test session on the local executor with 2 workers, with telemetry;
every cell is then one test that checks the paper's properties on its row (and on its
telemetry where a property is about the motion): the crossing grid (240 crossings; and on
each the app's verdict without the ground truth is the verdict with it, issue 20), the LiDAR
crossing grid (72, plus the perception's accuracy) and the scenario suite (120 runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow.parquet as pq
import pytest

from study_app.robot.params import RobotParams
from study_app.robot.sim.scenario import load_scenario
from study_app.robot.world import World, load_world
from study_app.sweep.runner import run_sweep
from study_app.sweep.spec import Cell, load_sweep

GRIDS = Path(__file__).resolve().parents[1] / "sweeps"
WORKERS = 2
# the tracker's estimate triggers the step; the true distance may exceed 4 m by its error
TRACKING_TOLERANCE_M = 0.05
PARAMS = RobotParams()
MIN_WALL_CLEARANCE_M = PARAMS.planner.wall_clearance_m - PARAMS.planner.lane_tolerance_m
STORE: World = load_world("senft2020_store")


@dataclass
class GridRun:
    """A grid's output: rows by cell, and each cell's robot and people telemetry."""

    rows: dict[str, dict[str, Any]]
    people: dict[str, list[dict[str, Any]]]
    ticks: dict[str, pd.DataFrame]
    people_ticks: dict[str, pd.DataFrame]


def _run_grid(name: str, folder: Path, *, extra: str | None = None) -> GridRun:
    sweep = load_sweep(GRIDS / name)
    report = run_sweep(
        sweep,
        folder,
        executor="local",
        workers=WORKERS,
        telemetry=True,
        extra=extra,
        summary=False,
    )
    runs = pq.read_table(folder / "runs.parquet").to_pylist()
    errors = [(r["cell"], r["error"]) for r in runs if r["error"] is not None]
    assert not errors and report.failed == 0, errors
    people: dict[str, list[dict[str, Any]]] = {}
    for row in pq.read_table(folder / "people.parquet").to_pylist():
        people.setdefault(row["cell"], []).append(row)
    ticks = pd.read_parquet(folder / "telemetry.parquet")
    people_ticks = pd.read_parquet(folder / "telemetry_people.parquet")
    return GridRun(
        rows={r["cell"]: r for r in runs},
        people=people,
        ticks={k: g.reset_index(drop=True) for k, g in ticks.groupby("cell", sort=False)},
        people_ticks={k: g for k, g in people_ticks.groupby("cell", sort=False)},
    )


def _cells(name: str) -> list[Any]:
    return [pytest.param(c, id=_cell_id(c)) for c in load_sweep(GRIDS / name).cells]


def _cell_id(cell: Cell) -> str:
    values = [
        str(v).replace("rotation=", "rot_").replace("slide=", "slide_") for _, v in cell.values
    ]
    return "-".join([Path(cell.scenario).stem, *values, str(cell.seed)])


@pytest.fixture(scope="module")
def crossing_grid(tmp_path_factory: pytest.TempPathFactory) -> GridRun:
    return _run_grid(
        "crossing_grid.toml",
        tmp_path_factory.mktemp("crossing_grid"),
        extra="tests.sweep.grid_checks:verdicts",
    )


@pytest.fixture(scope="module")
def lidar_grid(tmp_path_factory: pytest.TempPathFactory) -> GridRun:
    return _run_grid("crossing_lidar.toml", tmp_path_factory.mktemp("crossing_lidar"))


@pytest.fixture(scope="module")
def scenario_grid(tmp_path_factory: pytest.TempPathFactory) -> GridRun:
    return _run_grid("scenarios.toml", tmp_path_factory.mktemp("scenarios"))


# --------------------------------------------------------------------------- crossings
def assert_crossing_properties(grid: GridRun, cell: Cell) -> None:
    """The paper's crossing (docs/paper.md §3-4), checked on one cell's row and telemetry."""
    m = grid.rows[cell.key]
    side = dict(cell.values)["walker.side"]
    # nobody collides, with the person or the shelves
    assert m["collision"] is False
    assert m["min_clearance_m"] is not None and m["min_clearance_m"] > 0.0
    # stepped aside it keeps its lane off the shelf: the planned clearance, less at most the
    # lane tolerance (the range finders bound it; on the late base it once came 5.5 mm close)
    assert m["min_wall_clearance_m"] is not None
    assert m["min_wall_clearance_m"] >= MIN_WALL_CLEARANCE_M
    # the step, in every condition, starts between 3.5 and 4 m
    assert m["step_start_distance_m"] is not None
    assert 3.5 <= m["step_start_distance_m"] <= 4.0 + TRACKING_TOLERANCE_M
    # the robot gets back to the middle and to its goal, and the person gets past
    assert m["returned_to_middle"] and m["reached_goal"]
    assert m["person_got_past"]
    if m["rotation"]:
        assert m["rotation_start_t_cross_s"] is not None
        assert m["rotation_start_t_cross_s"] <= 1.8
    else:
        assert m["max_heading_deg"] < 5.0
    if side == "same":
        # keeps its side and stops in front of the person, who waits and then goes round
        assert m["robot_stopped_s"] >= 0.5
        assert m["person_waited_s"] > 0.0
        return
    if m["rotation"]:
        # 60 +/- 5 degrees towards the open side, reached before the crossing
        assert m["heading_at_crossing_deg"] is not None
        assert 55.0 <= m["heading_at_crossing_deg"] <= 65.0
        assert m["rotation_done_before_crossing_s"] is not None
        assert m["rotation_done_before_crossing_s"] > 0.0
    if m["slide"]:
        assert m["robot_speed_at_crossing_mps"] is not None
        assert m["robot_speed_at_crossing_mps"] > 0.2
        assert m["robot_stopped_s"] == 0.0
    else:
        # stands still from the end of the step until the person is behind it
        ticks = grid.ticks[cell.key]
        waiting = ticks[ticks["phase"] == "wait"]
        assert not waiting.empty
        settled = waiting[waiting["t_s"] - waiting["t_s"].iloc[0] >= 0.6]
        speeds = [
            math.hypot(a, b)
            for a, b in zip(settled["robot_vx_mps"], settled["robot_vy_mps"], strict=True)
        ]
        assert speeds and max(speeds) < 0.05
        assert m["crossing_s"] is not None and waiting["t_s"].iloc[-1] > m["crossing_s"]
        after = ticks.iloc[waiting.index[-1] + 1]
        person = grid.people_ticks[cell.key]
        walker = person[(person["t_s"] == after["t_s"]) & (person["index"] == 0)].iloc[0]
        aisle = STORE.aisle("left")
        s_robot, _ = aisle.to_frame(after["robot_x_m"], after["robot_y_m"])
        s_person, _ = aisle.to_frame(walker["x_m"], walker["y_m"])
        assert s_person < s_robot - 0.45  # the person is behind the robot
    # no lateral wobble people could feel (the paper: 5 cm is felt)
    assert m["lateral_jitter_m"] < 0.005


@pytest.mark.slow
@pytest.mark.parametrize("cell", _cells("crossing_grid.toml"))
def test_crossing_properties(crossing_grid: GridRun, cell: Cell) -> None:
    assert_crossing_properties(crossing_grid, cell)
    assert_same_verdict_without_truth(crossing_grid.rows[cell.key])


def assert_same_verdict_without_truth(m: dict[str, Any]) -> None:
    """The tracked people alone decide the task as the ground truth does (issue 20; the
    columns come from tests/sweep/grid_checks.py, run in the workers)."""
    assert m["extra.sources"] == "truth/tracked"
    assert m["extra.verdict_agrees"], m["extra.tracked_reasons"]
    assert m["extra.tracked_crossing_undecided"] is None
    # the clearance to a tracked person (a 0.25 m circle) finds no contact the truth does not
    assert m["extra.collision_agrees"]
    # the crossing itself within a tick of the truth's (the tracker's error over the speed)
    assert m["extra.crossing_gap_s"] is not None and m["extra.crossing_gap_s"] < 0.1
    # contacts as from the truth; time in personal space a tick apart at each of its two
    # ends (entering and leaving the 1.2 m circle): a track a few mm off the truth counts a
    # tick more at each end where the truth is 2-3 mm outside (issue 21, 0.8 m/s right seed 1)
    assert m["extra.contacts_agree"]
    assert m["extra.personal_space_gap_s"] <= 0.2 + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("cell", _cells("crossing_lidar.toml"))
def test_crossing_properties_with_lidar(lidar_grid: GridRun, cell: Cell) -> None:
    m = lidar_grid.rows[cell.key]
    assert m["perception"] == "lidar"
    # the perception held: the robot acted on a good estimate of itself and of the person
    assert m["localisation_rmse_m"] is not None and m["localisation_rmse_m"] < 0.03
    assert m["localisation_heading_rmse_deg"] is not None
    assert m["localisation_heading_rmse_deg"] < 1.0
    assert m["tracking_position_rmse_m"] is not None and m["tracking_position_rmse_m"] < 0.08
    assert m["tracking_lost_s"] == 0.0 and m["localisation_jumps"] == 0
    assert_crossing_properties(lidar_grid, cell)


# --------------------------------------------------------------------------- scenarios
def _passes(cell: Cell) -> list[bool]:
    """What each person of the cell's scenario file means to do (walks past all the way)."""
    scenario = load_scenario(GRIDS / cell.scenario).scenario
    return [p.passes_the_robot for p in scenario.people]


def assert_safe_and_sensible(grid: GridRun, cell: Cell) -> None:
    m = grid.rows[cell.key]
    assert m["collision"] is False, "contact with a person or a wall"
    assert m["min_clearance_m"] is not None and m["min_clearance_m"] > 0.0
    # never inside the safety layer's contact margin to a wall or shelf
    assert m["min_wall_clearance_m"] is not None
    assert m["min_wall_clearance_m"] >= PARAMS.safety.wall_margin_m
    people = sorted(grid.people[cell.key], key=lambda p: p["index"])
    for person, passes in zip(people, _passes(cell), strict=True):
        assert person["collision"] is False
        if passes:
            assert person["got_past"], f"person {person['index'] + 1} did not get past"
    if m["reached_goal"]:
        assert not m["deadlock"]
    else:
        assert m["blocked"] and m["blocked_reason"], "neither at the goal nor reporting blocked"


@pytest.mark.slow
@pytest.mark.parametrize("cell", _cells("scenarios.toml"))
def test_scenario_grid(scenario_grid: GridRun, cell: Cell) -> None:
    assert_safe_and_sensible(scenario_grid, cell)
    situation = Path(cell.scenario).stem
    m = scenario_grid.rows[cell.key]
    people = scenario_grid.people[cell.key]
    ticks = scenario_grid.ticks[cell.key]
    phases = list(ticks["phase"])
    if situation == "standing_for_good":
        # waits, then backs out and takes the other aisle (the store is a loop)
        assert "wait_standing" in phases or "yield" in phases
        assert "back_out" in phases and m["reached_goal"]
        # the patience in total, whatever phases the wait went through (a phase change
        # used to restart it: 20 s without slide)
        # (plus, at most, the time it takes to see that they stand: standing_window_s)
        waited = sum(1 for p in phases if p in ("wait", "wait_standing", "yield")) * 0.1
        planner = RobotParams().planner
        assert planner.patience_s - 1.5 <= waited <= planner.patience_s + planner.standing_window_s
    if situation == "corridor_0_80_m":
        # never enters while the person is in the aisle: yields at its end
        assert "yield_outside" in phases
        assert not any(p in phases for p in ("step", "slide"))
    if situation.startswith("two_people") or situation == "three_people":
        assert all(p["got_past"] for p in people)
    if situation == "overtaking":
        assert "let_pass" in phases
        assert people[0]["delay_s"] is not None and people[0]["delay_s"] < 4.0
    if situation == "turning_back":
        # the avoidance ends at once: no slide or rotation at the back of someone leaving;
        # the left aisle runs south: walking away from the robot = south, vy < 0
        walker = scenario_grid.people_ticks[cell.key]
        walker = walker[walker["index"] == 0]
        away = walker[
            (walker["vx_mps"] ** 2 + walker["vy_mps"] ** 2 > 0.04) & (walker["vy_mps"] < -0.2)
        ]
        turned = int(ticks.index[ticks["t_s"] == away["t_s"].iloc[0]][0])
        late = list(ticks["rotation_state"].iloc[turned + 15 :])
        assert "rotated" not in late and "rotating" not in late
        assert "slide" not in phases[turned + 15 :]
