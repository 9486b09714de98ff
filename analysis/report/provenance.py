"""The report's opening list: data, protocol, who was analysed, what was left out and why,
and the levels, intervals and correction used."""

from __future__ import annotations

from analysis import apa
from analysis.corrections import Correction
from analysis.report.model import AnalysisReport
from analysis.report.significance import CORRECTION_NAMES


def _analysed_text(report: AnalysisReport) -> str:
    counts = {r.label: r.n for r in report.measures}
    with_scores = len(report.dataset.participants)
    if not counts:
        if report.not_analysed:
            return f"Participants analysed: none ({with_scores} with any score)"
        return f"Participants analysed: {with_scores}"
    if len(set(counts.values())) == 1 and next(iter(counts.values())) == with_scores:
        return f"Participants analysed: {with_scores} (every measure)"
    per_measure = ", ".join(f"{label} {n}" for label, n in counts.items())
    return (
        f"Participants analysed: {per_measure} (of {with_scores} with any score; a participant "
        "missing a condition of a measure is left out of that measure)"
    )


def provenance(report: AnalysisReport) -> list[str]:
    ds = report.dataset
    lines = [
        f"- Data: {ds.source or 'n/a'}",
        f"- Protocol: {ds.protocol_name} (`{ds.protocol_hash}`)",
        f"- {_analysed_text(report)}",
    ]
    if report.not_analysed:
        reasons = "; ".join(
            f"{ds.measure_label(measure)}: {reason}"
            for measure, reason in report.not_analysed.items()
        )
        lines.append(f"- Not analysed (no ANOVA): {reasons}")
    if report.omitted:
        sentences = " ".join(o.sentence() for o in report.omitted)
        lines.append(f"- Not computed ({len(report.omitted)}; everything else stands): {sentences}")
    if not ds.excluded.empty:
        excluded = "; ".join(f"{r.participant}: {r.reason}" for r in ds.excluded.itertuples())
        lines.append(f"- Excluded before the analysis ({len(ds.excluded)}): {excluded}")
    else:
        lines.append("- Excluded before the analysis: none")
    kind = "within-subject (Cousineau-Morey)" if report.ci == "within" else "ordinary"
    lines.append(
        f"- Significance level {apa.format_number(report.alpha, decimals=2, leading_zero=False)}; "
        f"{round(report.confidence * 100)}% confidence intervals: {kind}; eta_p^2 with its 90% "
        "CI (noncentral F)"
    )
    if len(report.measures) > 1:
        lines.append(
            f"- Correction across the {len(report.measures)} measures, per effect: "
            f"{CORRECTION_NAMES[Correction(report.correction)]} (protocol key "
            "`[analysis] correction`); uncorrected p given too"
        )
    return lines
