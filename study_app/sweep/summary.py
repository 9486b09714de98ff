"""A sweep's summary: each metric against each axis (mean and 95 % CI) and summary.md.

For an axis, the runs are grouped by the axis' value (and by scenario, one line each); a
group's mean comes with the 95 % confidence interval of the mean, ``t(0.975, n - 1) * sd /
sqrt(n)`` over its runs - the seeds, and the other axes' values where there are more axes
(the axis' marginal effect). A yes/no metric is shown as the share of runs (``collision``:
the collision rate). Failed runs are left out; metrics that are the same in every run (or
never happened) are listed, not plotted.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from study_app.robot.metric_rows import RUN_COLUMNS

PLOTS = "plots"
SUMMARY = "summary.md"
INPUT_COLUMNS = ("rotation", "slide")
# the metrics summary.md tabulates per axis value (every varying metric is plotted)
HEADLINE = (
    "collision",
    "min_clearance_m",
    "min_wall_clearance_m",
    "reached_goal",
    "time_to_goal_s",
    "blocked",
    "person_delay_s",
    "robot_stopped_s",
)
PANEL_COLUMNS = 4

__all__ = ["mean_ci", "varying_metrics", "write_summary"]


def mean_ci(values: Iterable[float]) -> tuple[float, float, float]:
    """Mean and the 95 % CI of the mean (t distribution); the CI is the mean itself for n=1."""
    data = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if data.size == 0:
        return (math.nan, math.nan, math.nan)
    mean = float(data.mean())
    if data.size < 2:
        return (mean, mean, mean)
    half = float(stats.t.ppf(0.975, data.size - 1) * data.std(ddof=1) / math.sqrt(data.size))
    return (mean, mean - half, mean + half)


def varying_metrics(runs: pd.DataFrame) -> tuple[list[str], list[str]]:
    """Numeric and yes/no metrics that vary across the runs, and those that do not."""
    varying, constant = [], []
    for column in RUN_COLUMNS:
        if column.kind not in ("bool", "int", "float") or column.name in INPUT_COLUMNS:
            continue
        values = runs[column.name].dropna()
        if values.empty or values.astype(float).nunique() <= 1:
            constant.append(column.name)
        else:
            varying.append(column.name)
    return varying, constant


def _file_name(axis: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", axis) + ".png"


def _ordered(values: Sequence[Any], present: pd.Series) -> list[Any]:
    seen = set(present.dropna().tolist())
    return [v for v in values if v in seen]


def _plot_axis(
    runs: pd.DataFrame, axis: str, order: list[Any], metrics: list[str], path: Path, title: str
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = math.ceil(len(metrics) / PANEL_COLUMNS)
    fig, panels = plt.subplots(
        rows, PANEL_COLUMNS, figsize=(4.2 * PANEL_COLUMNS, 2.9 * rows), squeeze=False
    )
    positions = np.arange(len(order))
    scenarios = list(dict.fromkeys(runs["scenario"]))
    for panel, metric in zip(panels.flat, metrics, strict=False):
        for k, scenario in enumerate(scenarios):
            mine = runs[runs["scenario"] == scenario]
            summary = [mean_ci(mine.loc[mine[axis] == v, metric].astype(float)) for v in order]
            means = np.array([s[0] for s in summary])
            low = means - np.array([s[1] for s in summary])
            high = np.array([s[2] for s in summary]) - means
            shift = (k - (len(scenarios) - 1) / 2) * 0.06
            panel.errorbar(
                positions + shift,
                means,
                yerr=[low, high],
                marker="o",
                ms=4,
                capsize=3,
                label=scenario,
            )
        panel.set_title(metric, fontsize=9)
        panel.set_xticks(positions, [str(v) for v in order], fontsize=7, rotation=20)
        panel.tick_params(axis="y", labelsize=7)
        panel.grid(alpha=0.3)
    for panel in list(panels.flat)[len(metrics) :]:
        panel.set_visible(False)
    if len(scenarios) > 1:
        panels.flat[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=11)
    # fixed margins: tight_layout costs seconds on a figure of 30 panels
    height_in = fig.get_size_inches()[1]
    fig.subplots_adjust(
        left=0.05,
        right=0.98,
        bottom=0.4 / height_in,
        top=1 - 1.0 / height_in,
        wspace=0.28,
        hspace=0.55,
    )
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _cell(values: pd.Series) -> str:
    mean, low, high = mean_ci(values.astype(float))
    if math.isnan(mean):
        return "-"
    return f"{mean:.3g} [{low:.3g}, {high:.3g}]"


def write_summary(
    folder: Path,
    runs: pd.DataFrame,
    *,
    axes: dict[str, Sequence[Any]],
    header: Sequence[str],
) -> list[Path]:
    """Write ``plots/<axis>.png`` per axis and ``summary.md``; returns the files written."""
    written: list[Path] = []
    ok = runs[runs["error"].isna()]
    failed = runs[runs["error"].notna()]
    metrics, constant = varying_metrics(ok) if not ok.empty else ([], [])
    plot_axes = dict(axes) or {"scenario": list(dict.fromkeys(runs["scenario"]))}
    lines = ["# Sweep summary", "", *header, ""]
    (folder / PLOTS).mkdir(exist_ok=True)
    for axis, values in plot_axes.items():
        order = _ordered(list(values), ok[axis]) if not ok.empty else []
        lines += [f"## {axis}", ""]
        if not order or not metrics:
            lines += ["No finished run varies a metric along this axis.", ""]
            continue
        others = "" if len(plot_axes) == 1 else " and the other axes"
        path = folder / PLOTS / _file_name(axis)
        _plot_axis(
            ok,
            axis,
            order,
            metrics,
            path,
            f"each metric against {axis}: mean and 95 % CI over seeds{others}",
        )
        written.append(path)
        shown = [m for m in HEADLINE if m in metrics]
        if shown:
            lines.append("| " + " | ".join([axis, *shown]) + " |")
            lines.append("|" + "---|" * (len(shown) + 1))
            for value in order:
                group = ok[ok[axis] == value]
                cells = [_cell(group[m]) for m in shown]
                lines.append("| " + " | ".join([str(value), *cells]) + " |")
            lines.append("")
        lines += [f"![{axis}]({PLOTS}/{path.name})", ""]
    lines += [
        "Means with the 95 % CI of the mean over the runs of each value (yes/no metrics: the",
        "share of runs). Constant in every finished run: " + (", ".join(constant) or "none") + ".",
        "",
    ]
    if not failed.empty:
        lines += [f"## Failed cells ({len(failed)})", "", "| cell | scenario | seed | error |"]
        lines.append("|---|---|---|---|")
        for _, row in failed.head(20).iterrows():
            error = str(row["error"]).replace("|", "\\|").replace("\n", " ")
            lines.append(f"| {row['cell']} | {row['scenario']} | {row['seed']} | {error} |")
        if len(failed) > 20:
            lines.append(f"| ... | {len(failed) - 20} more in runs.parquet | | |")
        lines.append("")
    path = folder / SUMMARY
    path.write_text("\n".join(lines), encoding="utf-8")
    written.append(path)
    return written
