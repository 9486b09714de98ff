"""The sweep's summary: the 95 % CI against statsmodels, and summary.md on a known table."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st
from statsmodels.stats.weightstats import DescrStatsW

from study_app.robot.metric_rows import RUN_COLUMNS
from study_app.sweep.summary import mean_ci, write_summary


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=2, max_size=40))
def test_mean_ci_is_the_t_interval_of_statsmodels(values: list[float]) -> None:
    mean, low, high = mean_ci(values)
    stats = DescrStatsW(values)
    expected_low, expected_high = stats.tconfint_mean(alpha=0.05)
    assert math.isclose(mean, stats.mean, rel_tol=1e-9, abs_tol=1e-9)
    if math.isnan(expected_low):  # all equal: statsmodels divides 0 by 0
        assert low == high == mean
    else:
        assert math.isclose(low, expected_low, rel_tol=1e-7, abs_tol=1e-7)
        assert math.isclose(high, expected_high, rel_tol=1e-7, abs_tol=1e-7)


def test_mean_ci_of_one_or_no_value() -> None:
    assert mean_ci([2.5]) == (2.5, 2.5, 2.5)
    assert all(math.isnan(v) for v in mean_ci([]))
    assert mean_ci([None, 1.0, float("nan"), 3.0])[0] == 2.0  # type: ignore[list-item]


def _runs() -> pd.DataFrame:
    rows = []
    for k, speed in enumerate((0.8, 1.2)):
        for seed in range(4):
            row = {c.name: None for c in RUN_COLUMNS}
            row.update(
                cell=f"c{k}{seed}",
                scenario="crossing",
                seed=seed,
                error=None,
                wall_s=0.1,
                rotation=True,
                slide=True,
                collision=False,
                reached_goal=True,
                time_to_goal_s=10.0 + speed + seed,
                min_clearance_m=0.05 * (seed + 1),
            )
            row["walker.speed_mps"] = speed
            rows.append(row)
    rows[-1] = {**rows[-1], "error": "RuntimeError: boom", "time_to_goal_s": None}
    return pd.DataFrame(rows)


def test_summary_tables_plots_and_failures(tmp_path: Path) -> None:
    written = write_summary(
        tmp_path, _runs(), axes={"walker.speed_mps": [0.8, 1.2]}, header=["A test sweep."]
    )
    assert (tmp_path / "plots" / "walker.speed_mps.png").stat().st_size > 5_000
    text = (tmp_path / "summary.md").read_text()
    assert written[-1] == tmp_path / "summary.md"
    # time_to_goal_s at 0.8 m/s: seeds 0-3 -> 10.8, 11.8, 12.8, 13.8; mean 12.3
    low, high = DescrStatsW([10.8, 11.8, 12.8, 13.8]).tconfint_mean()
    line = next(x for x in text.splitlines() if x.startswith("| 0.8 |"))
    assert f"12.3 [{low:.3g}, {high:.3g}]" in line
    # at 1.2 m/s the failed seed is left out: 11.2, 12.2, 13.2
    assert "| 1.2 |" in text and "12.2 [" in next(
        x for x in text.splitlines() if x.startswith("| 1.2 |")
    )
    assert "collision" in text.split("Constant in every finished run:")[1]
    assert "## Failed cells (1)" in text and "RuntimeError: boom" in text
