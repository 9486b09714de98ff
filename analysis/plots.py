"""Figures: condition means with 95% CI bars (as in the paper's Fig. 7-8) and power curves.

Figures are built on :class:`matplotlib.figure.Figure` directly (Agg canvas, no pyplot state),
so they are safe in a web server and in tests; :func:`save_figure` writes PNG and SVG.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

# Colour-blind-safe pair and grey (Okabe-Ito), one per level of the second factor.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#999999")
CI_NAMES = {
    "ordinary": "95% confidence interval of the mean",
    "within": "95% within-subject confidence interval (Cousineau-Morey)",
}


# Fonts tried glyph by glyph (matplotlib >= 3.6): DejaVu Sans for Latin, Greek and symbols, then
# a CJK font for measure names and labels in Japanese, Chinese or Korean (Debian's
# fonts-noto-cjk, which scripts/install-system-deps.sh installs). Without one, such text draws as
# empty boxes with a warning, and the report still comes out.
CJK_FAMILIES = ("Noto Sans CJK JP", "Noto Sans CJK SC", "IPAGothic", "WenQuanYi Micro Hei")


def _font_families() -> list[str]:
    from matplotlib import font_manager

    installed = {font.name for font in font_manager.fontManager.ttflist}
    if not installed.intersection(CJK_FAMILIES):
        # matplotlib's font cache predates the font's install: add Debian's file directly.
        for path in sorted(Path("/usr/share/fonts").glob("**/NotoSansCJK-Regular.tt[cf]")):
            font_manager.fontManager.addfont(str(path))
        installed = {font.name for font in font_manager.fontManager.ttflist}
    return ["DejaVu Sans", *(family for family in CJK_FAMILIES if family in installed)]


FONT_FAMILIES = _font_families()
# Set for the process, not per figure: tick labels are made when a figure is drawn, after any
# per-figure context has ended. It only adds fallbacks; nothing else here draws with matplotlib.
matplotlib.rcParams["font.family"] = FONT_FAMILIES


def new_figure(*, width_in: float = 4.6, height_in: float = 3.4) -> Figure:
    """A figure with an Agg canvas attached (no global pyplot state)."""
    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def plot_condition_means(
    descriptives: pd.DataFrame,
    *,
    factors: Mapping[str, Sequence[str]],
    title: str,
    y_label: str = "Mean rating",
    y_range: tuple[float, float] | None = None,
    kind: Literal["bar", "point"] = "bar",
    ci_caption: str | None = None,
    points: pd.DataFrame | None = None,
    subject: str = "participant",
    dv: str = "score",
) -> Figure:
    """Means per condition with their confidence interval as error bars.

    Parameters
    ----------
    descriptives : pandas.DataFrame
        Rows of one measure from :func:`analysis.descriptives.describe_conditions` (factor
        columns, ``mean``, ``ci_low``, ``ci_high``, ``n``, ``ci``).
    factors : mapping
        Within factors and their levels: the first factor is on the x axis, the combinations of
        the others are the bars (or lines) within each group.
    title : str
        Figure title (the measure's name).
    y_label : str
        Label of the y axis.
    y_range : tuple of float, optional
        Limits of the y axis, e.g. ``(1, 7)`` for a 7-point scale.
    kind : {"bar", "point"}
        Grouped bars, or points joined per level of the other factors (an interaction plot).
    ci_caption : str, optional
        Caption under the plot; says which interval the bars show by default.
    points : pandas.DataFrame, optional
        The long table behind the means (``subject``, the factor columns, ``dv``): each
        participant's scores are drawn as small grey points, joined by a thin line within each
        group of the x axis (one person's conditions), under the means and their intervals.
    subject, dv : str
        Columns of ``points``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = list(factors)
    x_factor, hue_factors = names[0], names[1:]
    x_levels = list(factors[x_factor])
    hue_levels = [tuple(c) for c in _product(factors, hue_factors)]
    figure = new_figure()
    ax = figure.add_subplot()
    width = 0.8 / max(len(hue_levels), 1)
    centres = np.arange(len(x_levels), dtype=float)
    for position, hue in enumerate(hue_levels):
        rows = descriptives
        for factor, level in zip(hue_factors, hue, strict=True):
            rows = rows[rows[factor].astype(str) == level]
        rows = rows.set_index(rows[x_factor].astype(str)).reindex(x_levels)
        means = rows["mean"].to_numpy(dtype=float)
        errors = np.vstack(
            [means - rows["ci_low"].to_numpy(float), rows["ci_high"].to_numpy(float) - means]
        )
        label = ", ".join(f"{f} {lv}" for f, lv in zip(hue_factors, hue, strict=True)) or None
        colour = PALETTE[position % len(PALETTE)]
        offset = (position - (len(hue_levels) - 1) / 2) * width
        if kind == "bar":
            ax.bar(
                centres + offset,
                means,
                width=width * 0.92,
                color=colour,
                edgecolor="black",
                linewidth=0.6,
                label=label,
                zorder=2,
                alpha=0.45 if points is not None else 1.0,
            )
            ax.errorbar(
                centres + offset,
                means,
                yerr=errors,
                fmt="none",
                ecolor="black",
                elinewidth=1.0,
                capsize=4,
                zorder=3,
            )
        elif kind == "point":
            ax.errorbar(
                centres + offset * 0.4,
                means,
                yerr=errors,
                fmt="-o",
                color=colour,
                capsize=4,
                markersize=6,
                label=label,
                zorder=3,
            )
        else:
            raise ValueError(f"kind must be 'bar' or 'point', got {kind!r}")
    if points is not None:
        _draw_individuals(
            ax,
            points,
            x_factor=x_factor,
            x_levels=x_levels,
            hue_factors=hue_factors,
            hue_levels=hue_levels,
            width=width,
            subject=subject,
            dv=dv,
            squeeze=0.4 if kind == "point" else 1.0,
        )
    ax.set_xticks(centres, [f"{x_factor} {level}" for level in x_levels])
    ax.set_ylabel(y_label)
    ax.set_title(title)
    if y_range is not None:
        low, high = y_range
        ax.set_ylim(low, high)
        ax.set_yticks(np.arange(np.ceil(low), np.floor(high) + 1))
    ax.grid(axis="y", color="#dddddd", linewidth=0.6, zorder=0)
    ax.set_axisbelow(True)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    if hue_factors:
        ax.legend(frameon=False, loc="upper left", fontsize="small")
    n_values = sorted({int(v) for v in descriptives["n"]})
    kind_of_ci = str(descriptives["ci"].iloc[0]) if "ci" in descriptives else "ordinary"
    caption = ci_caption or (
        f"Bars: {CI_NAMES.get(kind_of_ci, kind_of_ci)} (N = {', '.join(map(str, n_values))})."
        + (
            " Grey: each participant, lines join a person's conditions."
            if points is not None
            else ""
        )
    )
    # Wrapped to the figure's width (x-small text: about 17 characters per inch), or a long
    # caption runs off both edges of the saved image.
    line_chars = max(40, int(figure.get_figwidth() * 17))
    figure.supxlabel(
        textwrap.fill(caption, width=line_chars, break_on_hyphens=False),
        fontsize="x-small",
        color="#444444",
    )
    return figure


def _draw_individuals(
    ax: object,
    points: pd.DataFrame,
    *,
    x_factor: str,
    x_levels: Sequence[str],
    hue_factors: Sequence[str],
    hue_levels: Sequence[tuple[str, ...]],
    width: float,
    subject: str,
    dv: str,
    squeeze: float,
) -> None:
    """Each participant's scores as grey points (slightly jittered so ties stay visible), joined
    by a line within each x group, drawn under the means (zorder 2.5 between bars and CIs)."""
    table = points.assign(**{f: points[f].astype(str) for f in [x_factor, *hue_factors]}).dropna(
        subset=[dv]
    )
    participants = list(pd.unique(table[subject]))
    # Deterministic jitter per participant: the same person sits at the same offset everywhere.
    jitter = {p: (i / max(len(participants) - 1, 1) - 0.5) * width * 0.5
              for i, p in enumerate(participants)}  # fmt: skip
    for x_index, x_level in enumerate(x_levels):
        block = table[table[x_factor] == x_level]
        for participant, rows in block.groupby(subject, sort=False):
            xs, ys = [], []
            for position, hue in enumerate(hue_levels):
                match = rows
                for factor, level in zip(hue_factors, hue, strict=True):
                    match = match[match[factor] == level]
                if match.empty:
                    continue
                offset = (position - (len(hue_levels) - 1) / 2) * width * squeeze
                xs.append(x_index + offset + jitter[participant])
                ys.append(float(match[dv].iloc[0]))
            ax.plot(xs, ys, "-", color="#888888", linewidth=0.5, alpha=0.5, zorder=2.5)  # type: ignore[attr-defined]
            ax.plot(xs, ys, "o", color="#555555", markersize=2.2, alpha=0.7, zorder=2.6)  # type: ignore[attr-defined]


def plot_qq(residuals: Sequence[float] | np.ndarray, *, title: str) -> Figure:
    """Normal Q-Q plot of residuals: sample quantiles against standard normal quantiles, with
    the line through the quartiles (as R's ``qqnorm`` + ``qqline``)."""
    from scipy import stats

    values = np.sort(np.asarray(residuals, dtype=float))
    values = values[np.isfinite(values)]
    figure = new_figure(width_in=3.6, height_in=3.2)
    ax = figure.add_subplot()
    n = values.size
    if n >= 2:
        # Blom's plotting positions, as R's ppoints for n > 10 (a = 3/8).
        probabilities = (np.arange(1, n + 1) - 0.375) / (n + 0.25)
        theoretical = stats.norm.ppf(probabilities)
        ax.plot(theoretical, values, "o", color=PALETTE[0], markersize=3)
        q_sample = np.percentile(values, [25, 75])
        q_norm = stats.norm.ppf([0.25, 0.75])
        slope = (q_sample[1] - q_sample[0]) / (q_norm[1] - q_norm[0])
        intercept = q_sample[0] - slope * q_norm[0]
        span = np.array([theoretical[0], theoretical[-1]])
        ax.plot(span, intercept + slope * span, color="#444444", linewidth=0.8)
    ax.set_xlabel("Normal quantiles")
    ax.set_ylabel("Residual")
    ax.set_title(title, fontsize="medium")
    ax.grid(color="#eeeeee", linewidth=0.6)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    return figure


def _product(factors: Mapping[str, Sequence[str]], names: Sequence[str]) -> list[tuple[str, ...]]:
    combos: list[tuple[str, ...]] = [()]
    for name in names:
        combos = [c + (str(level),) for c in combos for level in factors[name]]
    return combos


def plot_power_curve(
    points: pd.DataFrame,
    *,
    lines: pd.DataFrame | None = None,
    title: str = "Power of the 2 x 2 within design",
    alpha: float = 0.05,
    targets: Sequence[float] = (0.8, 0.9, 0.95),
) -> Figure:
    """Power against the number of participants: simulated points, analytic lines.

    Parameters
    ----------
    points : pandas.DataFrame
        Columns ``label`` (measure and effect), ``n``, ``power_simulated`` (see
        :func:`analysis.power.power_curve`).
    lines : pandas.DataFrame, optional
        Columns ``label``, ``n``, ``power_analytic`` on a fine grid of N
        (:func:`analysis.power.analytic_curve`).
    title : str
        Figure title.
    alpha : float
        Significance level, shown in the axis label.
    targets : sequence of float
        Power levels drawn as dotted horizontal lines.
    """
    figure = new_figure(width_in=7.2, height_in=4.0)
    ax = figure.add_subplot()
    for position, (label, rows) in enumerate(points.groupby("label", sort=False)):
        colour = PALETTE[position % len(PALETTE)]
        if lines is not None:
            line = lines[lines["label"] == label].sort_values("n")
            ax.plot(line["n"], line["power_analytic"], color=colour, linewidth=1.1, alpha=0.75)
        rows = rows.sort_values("n")
        ax.plot(
            rows["n"], rows["power_simulated"], "o", color=colour, markersize=4, label=str(label)
        )
    for target in targets:
        ax.axhline(target, color="#888888", linestyle=":", linewidth=0.8)
    ax.set_ylim(0, 1.02)
    ax.set_xlim(left=0)
    ax.set_xlabel("Participants (N)")
    ax.set_ylabel(f"Power (alpha = {alpha:g})")
    ax.set_title(title)
    ax.grid(color="#eeeeee", linewidth=0.6)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.legend(frameon=False, fontsize="small", loc="center left", bbox_to_anchor=(1.01, 0.5))
    figure.supxlabel(
        "Points: Monte Carlo with Likert items; lines: noncentral F (continuous scores). "
        "Dotted: 80/90/95% power.",
        fontsize="x-small",
        color="#444444",
    )
    return figure


def save_figure(figure: Figure, path_stem: str | Path, *, dpi: int = 200) -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.svg``; returns both paths."""
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    figure.savefig(paths[0], dpi=dpi)
    figure.savefig(paths[1])
    return paths
