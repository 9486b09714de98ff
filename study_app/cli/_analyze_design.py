"""``study-app analyze --protocol``: the analysis follows the protocol's design.

A within-only design of one or two factors (the paper's 2 x 2, or speed x rotation) still gets
the paper-style report and its JSON, unchanged, with the general ANOVA's Huynh-Feldt and Mauchly
figures and the post-hoc pairs added to it; any other design (three or more within factors,
between factors) gets the general ANOVA's report (:mod:`analysis.design_report`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from study_app.cli._common import fail

# Keys of an effect whose within part has more than one degree of freedom.
SPHERICITY_KEYS = ("eps_gg", "p_gg", "eps_hf", "p_hf", "mauchly_p")


def number(value: Any) -> Any:
    """A finite number as int or float, NaN/inf as None (JSON null)."""
    value = float(value)
    if not math.isfinite(value):
        return None
    return int(value) if value.is_integer() else value


def load_protocol_design(path: Path) -> tuple[Any, Any]:
    """(loaded protocol, its :class:`~analysis.design_spec.AnalysisDesign`); exit 2 if invalid."""
    from analysis.design_spec import design_from_protocol
    from study_app.protocol import ProtocolError, load_protocol

    try:
        loaded = load_protocol(path)
    except ProtocolError as exc:
        fail(str(exc))
    try:
        design = design_from_protocol(loaded.protocol)
    except ValueError as exc:
        fail(f"protocol {path}: {exc}")
    return loaded, design


def _effect_entry(row: dict[str, Any]) -> dict[str, Any]:
    entry = {key: number(row[key]) for key in ("F", "df1", "df2", "p", "eta_p2", "eta_g2")}
    entry["kind"] = row["kind"]
    entry["undefined"] = bool(row["undefined"])
    # Sphericity figures apply when the effect's within part has more than one df; they are
    # null when they cannot be computed (fewer participants than contrasts).
    if row["within_multi_df"]:
        for key in SPHERICITY_KEYS:
            entry[key] = number(row[key])
    return entry


def _posthoc_json(table: Any) -> list[dict[str, Any]]:
    return [
        {
            "factor": row["factor"],
            "contrast": row["contrast"],
            "estimate": number(row["estimate"]),
            "se": number(row["se"]),
            "df": number(row["df"]),
            "t": number(row["t"]),
            "p": number(row["p"]),
            "p_holm": number(row["p_holm"]),
        }
        for row in table.to_dict(orient="records")
    ]


def _rows(analysis: Any) -> list[dict[str, Any]]:
    from analysis.design_spec import AnalysisDesign

    design: AnalysisDesign = analysis.data.design
    within_dfs = {e.name: _within_df(design, e.within) for e in design.effects()}
    return [
        {**row, "within_multi_df": within_dfs[row["effect"]] > 1}
        for row in analysis.anova.to_dict(orient="records")
    ]


def _within_df(design: Any, factors: tuple[str, ...]) -> int:
    return math.prod(len(design.within[f]) - 1 for f in factors) if factors else 0


def design_json(results: Any, predictions: Sequence[Any] = ()) -> dict[str, dict[str, Any]]:
    """``{measure: {effect: {...}, "posthoc": [...], "n": N, "predictions": [...]}}`` of any
    design.

    Each effect: ``F``, ``df1``, ``df2``, ``p``, ``eta_p2``, ``eta_g2``, ``kind`` (within /
    between / mixed), ``undefined``; an effect whose within part has more than one df also
    ``eps_gg``, ``p_gg``, ``eps_hf`` (capped at 1), ``p_hf``, ``mauchly_p``. ``posthoc``: the
    Holm pairs of every factor with more than two levels. ``predictions``: the readings of the
    protocol's predictions on this measure (:func:`analysis.design_predictions.read_predictions`).
    A measure without an ANOVA is ``{"not_analysed": "<why>", "posthoc": []}``.
    """
    from analysis.design_predictions import read_predictions

    readings = read_predictions(results, predictions)
    payload: dict[str, dict[str, Any]] = {}
    for analysis in results.measures:
        entries: dict[str, Any] = {row["effect"]: _effect_entry(row) for row in _rows(analysis)}
        entries["posthoc"] = _posthoc_json(analysis.posthoc)
        entries["n"] = analysis.data.n
        entries["predictions"] = [
            {k: (number(v) if isinstance(v, float) else v) for k, v in r.items()}
            for r in readings
            if r["dv"] == analysis.measure
        ]
        payload[analysis.measure] = entries
    for measure, reason in results.not_analysed.items():
        payload[measure] = {"not_analysed": reason, "posthoc": []}
    return payload


def extend_paper_json(payload: dict[str, dict[str, Any]], results: Any) -> dict[str, Any]:
    """The paper-style JSON with the general ANOVA's additions (nothing renamed or removed):
    per effect ``kind`` and, for multi-df within effects, ``eps_hf``, ``p_hf``, ``mauchly_p``
    (``eps_gg``, ``p_gg`` were there already); per measure ``posthoc``."""
    general = design_json(results)
    for measure, entries in payload.items():
        extra = general.get(measure, {})
        for effect, entry in entries.items():
            if effect in ("simple_effects", "not_analysed") or effect not in extra:
                continue
            for key, value in extra[effect].items():
                entry.setdefault(key, value)
        entries["posthoc"] = extra.get("posthoc", [])
    return payload


def analyze_protocol(
    *,
    protocol_path: Path,
    input_path: Path,
    as_json: bool,
    report: Path | None,
    ci: str,
    alpha: float,
    strict: bool,
    scale_points: int | None,
) -> None:
    """``analyze --protocol FILE --input FILE``: read the CSV as the protocol's design says and
    print its analysis (see the module docstring for which report)."""
    import dataclasses

    from study_app.cli.analyze import load_dataset

    loaded, design = load_protocol_design(protocol_path)
    protocol = loaded.protocol
    if not design.within:
        fail(f"protocol {protocol_path}: the analysis needs at least one within factor")
    points = scale_points if scale_points is not None else protocol.questionnaire.scale_points
    dataset, _ = load_dataset(
        input_path=input_path,
        factors={k: list(v) for k, v in design.within.items()},
        between={k: list(v) for k, v in design.between.items()},
        strict=strict,
        scale_points=points,
    )
    dataset = dataclasses.replace(
        dataset,
        protocol_name=protocol.study.title,
        predictions=tuple(protocol.predictions),
        correction=protocol.analysis.correction,
    )
    analyze_for_design(
        dataset,
        design,
        predictions=list(protocol.predictions),
        as_json=as_json,
        report=report,
        ci=ci,
        alpha=alpha,
    )


def analyze_for_design(
    dataset: Any,
    design: Any,
    *,
    predictions: list[Any],
    as_json: bool,
    report: Path | None,
    ci: str,
    alpha: float,
) -> None:
    """Print (and with ``report`` write) the analysis of ``dataset`` under ``design``: the
    paper-style report for one or two within factors, the general one otherwise."""
    import typer

    from analysis.design_report import render_design_markdown, save_design_report
    from analysis.design_results import analyse_design
    from study_app.cli._common import EXIT_FAILURE, print_json
    from study_app.cli.analyze import paper_report

    results = analyse_design(dataset, design)
    if design.is_paper_like():
        # The paper-style report prints its own dropped-participant warnings and, for a
        # factor with more than two levels, the post-hoc pairs.
        paper_report(
            dataset,
            predictions=predictions,
            as_json=as_json,
            report=report,
            ci=ci,
            alpha=alpha,
            extend_json=lambda payload: extend_paper_json(payload, results),
        )
        return
    for message in dict.fromkeys(results.warnings):
        typer.echo(f"study-app: warning: {message}", err=True)
    payload = design_json(results, predictions)
    if report is not None:
        try:
            paths = save_design_report(
                results,
                dataset,
                out_dir=report,
                payload=payload,
                alpha=alpha,
                predictions=predictions,
            )
        except OSError as exc:
            fail(f"cannot write the report: {exc}", code=EXIT_FAILURE)
    if as_json:
        print_json(payload)
    else:
        typer.echo(
            render_design_markdown(
                results,
                dataset,
                alpha=alpha,
                figure_dir="figures" if report else None,
                predictions=predictions,
            )
        )
    if report is not None:
        typer.echo(f"report written to {report}/ ({len(paths)} files)", err=True)
