"""The report's tables as header and rows of cell text, shared by Markdown and HTML; headers
with Greek letters get their markup per format."""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import Any

import pandas as pd

from analysis import apa
from analysis.dataset import condition_label
from analysis.report.model import MeasureResult
from analysis.report.sentences import effect_phrase, rows_of
from analysis.robustness import evidence_label

# Column headers with Greek letters: plain-text name -> (Markdown, HTML).
_HEADERS = {
    "eta_p^2": ("η²p", "<i>η</i><sup>2</sup><sub>p</sub>"),
    "eta_p^2 [90% CI]": ("η²p [90% CI]", "<i>η</i><sup>2</sup><sub>p</sub> [90% CI]"),
    "eta_G^2": ("η²G", "<i>η</i><sup>2</sup><sub>G</sub>"),
    "omega_p^2": ("ω²p", "<i>ω</i><sup>2</sup><sub>p</sub>"),
    "d_z": ("dz", "<i>d</i><sub>z</sub>"),
    "d_z [95% CI]": ("dz [95% CI]", "<i>d</i><sub>z</sub> [95% CI]"),
    "p": ("p", "<i>p</i>"),
    "F": ("F", "<i>F</i>"),
    "t": ("t", "<i>t</i>"),
    "z": ("z", "<i>z</i>"),
    "M": ("M", "<i>M</i>"),
    "SD": ("SD", "<i>SD</i>"),
    "SE": ("SE", "<i>SE</i>"),
    "n": ("n", "<i>n</i>"),
    "W": ("W", "<i>W</i>"),
    "M_diff": ("Mdiff", "<i>M</i><sub>diff</sub>"),
    "p_Holm": ("p (Holm)", "<i>p</i><sub>Holm</sub>"),
    "p_Bonferroni": ("p (Bonferroni)", "<i>p</i><sub>Bonferroni</sub>"),
    "BF10": ("BF10", "BF<sub>10</sub>"),
    "BF01": ("BF01", "BF<sub>01</sub>"),
    "alpha": ("α", "<i>α</i>"),
    "omega": ("ω", "<i>ω</i>"),
    "Mauchly W": ("Mauchly W", "Mauchly <i>W</i>"),
    "p (Mauchly)": ("p (Mauchly)", "<i>p</i> (Mauchly)"),
    "GG epsilon": ("GG epsilon", "GG <i>ε</i>"),
    "p (GG)": ("p (GG)", "<i>p</i> (GG)"),
}


def header_cell(name: str, markup: str) -> str:
    if name not in _HEADERS or markup == "text":
        return html.escape(name) if markup == "html" else name
    md, tag = _HEADERS[name]
    return tag if markup == "html" else md


def _p_cell(value: float, alpha: float) -> str:
    return apa.format_p_value(value, alpha=alpha).removeprefix("= ")


def _es_cell(value: float) -> str:
    return apa.format_effect_size(value).removeprefix("= ")


def _prop(value: float) -> str:
    if value == 0:  # a bound at the edge of the parameter space is exactly 0, not ".000"
        return "0"
    return apa.format_number(value, decimals=3, leading_zero=False)


def anova_rows(
    result: MeasureResult, *, alpha: float, corrected: str | None = None
) -> list[list[str]]:
    rows = []
    has_gg = "eps_gg" in result.anova.columns
    for _, row in result.anova.iterrows():
        undefined = bool(row.get("undefined", False))
        interval = (
            f"{_es_cell(row['eta_p2'])} [{_prop(row['eta_p2_ci_low'])}, "
            f"{_prop(row['eta_p2_ci_high'])}]"
            if not undefined and "eta_p2_ci_low" in row
            else "n/a"
        )
        cells = [
            effect_phrase(row["effect"]),
            f"{apa.format_df(row['df1'])}, {apa.format_df(row['df2'])}",
            "undefined" if undefined else apa.format_number(row["F"]),
            "n/a" if undefined else _p_cell(row["p"], alpha),
        ]
        if corrected is not None:
            cells.append("n/a" if undefined else _p_cell(row[corrected], alpha))
        cells += [
            interval,
            "n/a" if undefined else _es_cell(row.get("omega_p2", float("nan"))),
            _es_cell(row["eta_g2"]),
        ]
        if has_gg:
            one_df = row["df1"] <= 1
            cells += [
                ""
                if one_df
                else apa.format_number(row["W_mauchly"], decimals=3, leading_zero=False),
                "" if one_df else apa.format_p_value(row["p_mauchly"]).removeprefix("= "),
                "" if one_df else apa.format_number(row["eps_gg"], decimals=3, leading_zero=False),
                "" if one_df else _p_cell(row["p_gg"], alpha),
            ]
            if "eps_hf" in result.anova.columns:
                cells += [
                    ""
                    if one_df
                    else apa.format_number(row["eps_hf"], decimals=3, leading_zero=False),
                    "" if one_df else _p_cell(row["p_hf"], alpha),
                ]
        rows.append(cells)
    return rows


def anova_header(result: MeasureResult, corrected: str | None = None) -> list[str]:
    header = ["effect", "df", "F", "p"]
    if corrected is not None:
        header.append("p_Holm" if corrected == "p_holm" else "p_Bonferroni")
    header += ["eta_p^2 [90% CI]", "omega_p^2", "eta_G^2"]
    if "eps_gg" in result.anova.columns:
        header += ["Mauchly W", "p (Mauchly)", "GG epsilon", "p (GG)"]
        if "eps_hf" in result.anova.columns:
            header += ["HF epsilon", "p (HF)"]
    return header


def _interval(low: float, high: float) -> str:
    return f"[{apa.format_number(low)}, {apa.format_number(high)}]"


def _paired_test_cells(row: Any, alpha: float) -> list[str]:
    """M_diff, its CI, t, df and p of one paired t test (a contrast or a simple effect)."""
    return [
        apa.format_number(row.mean_diff),
        _interval(row.ci_low, row.ci_high),
        apa.format_number(row.t) if math.isfinite(row.t) else "undefined",
        apa.format_df(row.df),
        _p_cell(row.p, alpha) if math.isfinite(row.p) else "n/a",
    ]


def contrast_rows(result: MeasureResult, *, alpha: float) -> list[list[str]]:
    return [
        [
            effect_phrase(row.effect),
            row.contrast,
            *_paired_test_cells(row, alpha),
            f"{apa.format_number(row.d_z)} {_interval(row.d_z_ci_low, row.d_z_ci_high)}"
            if math.isfinite(row.d_z)
            else "n/a",
        ]
        for row in rows_of(result.contrasts)
    ]


CONTRAST_HEADER = ["effect", "contrast", "M_diff", "95% CI", "t", "df", "p", "d_z [95% CI]"]


def simple_rows(result: MeasureResult, *, alpha: float) -> list[list[str]]:
    return [
        [
            row.effect,
            ", ".join(f"{f} {lv}" for f, lv in row.at.items()) or "-",
            row.contrast,
            *_paired_test_cells(row, alpha),
            _p_cell(row.p_holm, alpha) if math.isfinite(row.p_holm) else "n/a",
            apa.format_number(row.d_z),
        ]
        for row in rows_of(result.simple_effects)
    ]


def posthoc_rows(result: MeasureResult, *, alpha: float) -> list[list[str]]:
    """The marginal post-hoc pairs of every factor with more than two levels."""
    return [
        [
            row.factor,
            row.contrast,
            apa.format_number(row.estimate),
            apa.format_number(row.se),
            apa.format_number(row.t) if math.isfinite(row.t) else "undefined",
            apa.format_df(row.df),
            _p_cell(row.p, alpha) if math.isfinite(row.p) else "n/a",
            _p_cell(row.p_holm, alpha) if math.isfinite(row.p_holm) else "n/a",
        ]
        for row in rows_of(result.posthoc)
    ]


POSTHOC_HEADER = ["factor", "contrast", "M_diff", "SE", "t", "df", "p", "p_Holm"]
POSTHOC_TEXT = (
    "Post-hoc pairs of each factor with more than two levels, marginal over the other factors "
    "(emmeans' pairs; Holm over the pairs of one factor):"
)


SIMPLE_HEADER = [
    "effect", "at", "contrast", "M_diff", "95% CI", "t", "df", "p (uncorrected)",
    "p_Holm (within family)", "d_z",
]  # fmt: skip


def descriptive_rows(
    result: MeasureResult, factors: Sequence[str], confidence: float
) -> list[list[str]]:
    rows = []
    for _, row in result.descriptives.iterrows():
        rows.append(
            [
                condition_label({f: str(row[f]) for f in factors}),
                str(int(row["n"])),
                apa.format_number(row["mean"]),
                apa.format_number(row["sd"]),
                f"[{apa.format_number(row['ci_low'])}, {apa.format_number(row['ci_high'])}]",
            ]
        )
    return rows


def descriptive_header(confidence: float, ci: str) -> list[str]:
    kind = "within-subject " if ci == "within" else ""
    return ["condition", "n", "M", "SD", f"{round(confidence * 100)}% {kind}CI"]


# "departure detected", not "normal": a non-significant Shapiro-Wilk does not show normality.
NORMALITY_HEADER = ["Shapiro-Wilk on", "n", "W", "p", "departure from normality detected"]


def normality_rows(result: MeasureResult) -> list[list[str]]:
    return [
        [
            str(row["target"]).replace(":", " x "),
            str(int(row["n"])),
            apa.format_number(row["W"], decimals=3, leading_zero=False),
            apa.format_p_value(row["p"]).removeprefix("= "),
            "not detected" if row["normal"] else "yes",
        ]
        for _, row in result.normality.iterrows()
    ]


def reliability_rows(reliability: pd.DataFrame) -> list[list[str]]:
    return [
        [
            str(row["instrument"]),
            str(row["subscale"]),
            str(row["condition"]),
            str(int(row["n_items"])),
            str(int(row["n_rows"])),
            apa.format_number(row["alpha"], decimals=2, leading_zero=False),
            f"[{apa.format_number(row['ci_low'], decimals=2, leading_zero=False)}, "
            f"{apa.format_number(row['ci_high'], decimals=2, leading_zero=False)}]",
            apa.format_number(row.get("omega", float("nan")), decimals=2, leading_zero=False),
        ]
        for _, row in reliability.iterrows()
    ]


RELIABILITY_HEADER = [
    "instrument", "subscale", "condition", "items", "responses", "alpha", "95% CI", "omega",
]  # fmt: skip


def floor_rows(result: MeasureResult, factors: Sequence[str]) -> list[list[str]]:
    return [
        [
            condition_label({f: str(getattr(row, f)) for f in factors}),
            str(int(row.n)),
            f"{100 * row.floor_share:.0f}%",
            f"{100 * row.ceiling_share:.0f}%",
            row.flag or "-",
        ]
        for row in rows_of(result.floor_ceiling)
    ]


FLOOR_HEADER = ["condition", "n", "at 1 (floor)", "at the top (ceiling)", "flag"]


def mixed_rows(result: MeasureResult, *, alpha: float) -> list[list[str]]:
    return [
        [
            effect_phrase(row.effect),
            apa.format_number(row.estimate),
            apa.format_number(row.se, decimals=3),
            apa.format_number(row.t),
            apa.format_number(row.df) if math.isfinite(row.df) else "n/a (z)",
            _p_cell(row.p, alpha),
            _interval(row.ci_low, row.ci_high),
        ]
        for row in rows_of(result.mixed)
    ]


MIXED_HEADER = ["effect", "estimate (on - off)", "SE", "t", "df (Satterthwaite)", "p", "95% CI"]


def bayes_rows(result: MeasureResult) -> list[list[str]]:
    return [
        [
            effect_phrase(row.effect),
            apa.format_bayes_factor(row.bf10),
            apa.format_bayes_factor(row.bf01),
            evidence_label(row.bf10),
        ]
        for row in rows_of(result.bayes)
    ]


BAYES_HEADER = ["effect", "BF10", "BF01", "evidence"]
