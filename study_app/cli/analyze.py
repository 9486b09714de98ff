"""``study-app analyze``: the paper's repeated-measures ANOVA report, from a CSV or the database."""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer

from study_app.cli._common import EXIT_FAILURE, fail, print_json

CI_CHOICES = ("ordinary", "within")


def parse_factor_options(values: list[str] | None) -> dict[str, list[str]] | None:
    """``["speed=slow,medium,fast", "rotation=off,on"]`` -> ``{"speed": [...], ...}``."""
    if not values:
        return None
    factors: dict[str, list[str]] = {}
    for value in values:
        name, sep, levels = value.partition("=")
        level_list = [lv.strip() for lv in levels.split(",") if lv.strip()]
        if not sep or not name.strip() or len(level_list) < 2:
            fail(f"--factor {value!r}: expected NAME=LEVEL1,LEVEL2[,...]")
        factors[name.strip()] = level_list
    return factors


# The options every command reading a CSV shares (analyze, export).
STRICT_HELP = (
    "Refuse a CSV in which a participant lacks a row for some condition (by default such a "
    "participant is left out of every measure's ANOVA, with a warning naming them and the "
    "missing conditions)."
)
SCALE_HELP = (
    "Points of the CSV's answer scale: scores outside 1..N are refused, naming the line; 0 for "
    "scores that are not answers on a scale (not checked)."
)
MEASURE_HELP = (
    "A dependent-variable column of the CSV; repeat per measure (default: every column besides "
    "participant and the factors). Named, the CSV's other columns with one value per "
    "participant (age, gender) are kept as participant variables, in the exports' wide files."
)


def load_dataset(
    *,
    input_path: Path | None,
    factors: dict[str, list[str]] | None = None,
    database_url: str | None = None,
    study_id: int | None = None,
    strict: bool = False,
    scale_points: int = 7,
    between: dict[str, list[str]] | None = None,
    measures: list[str] | None = None,
) -> tuple[Any, list[Any] | None]:
    """The dataset (from the CSV, or the study in the database) and the protocol's predictions.

    Bad input exits with code 2 and a message naming the problem; a CSV's participants without
    every condition are named on stderr (refused with ``strict``).
    """
    from analysis.anova import IncompleteDataWarning
    from analysis.dataset import RenamedFactorWarning, StudyDataset

    if measures and input_path is None:
        fail("--measure names columns of a CSV: give --input FILE.csv")
    if input_path is not None:
        if not input_path.is_file():
            fail(f"no such file: {input_path}")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", IncompleteDataWarning)
            warnings.simplefilter("always", RenamedFactorWarning)
            try:
                dataset = StudyDataset.from_csv(
                    input_path,
                    factors=factors,
                    strict=strict,
                    scale_points=scale_points or None,
                    between=between,
                    measures=measures or None,
                )
            except ValueError as exc:
                fail(str(exc))
        for warning in caught:
            if issubclass(warning.category, (IncompleteDataWarning, RenamedFactorWarning)):
                typer.echo(f"study-app: warning: {warning.message}", err=True)
            else:
                warnings.warn_explicit(
                    warning.message, warning.category, warning.filename, warning.lineno
                )
        return dataset, None
    return _load_from_database(database_url=database_url, study_id=study_id)


def _load_from_database(
    *, database_url: str | None, study_id: int | None
) -> tuple[Any, list[Any] | None]:
    from sqlalchemy.exc import SQLAlchemyError
    from sqlmodel import Session

    from study_app.db import make_engine
    from study_app.services.dataset import load_study_dataset
    from study_app.services.studies import current_study, protocol_of
    from study_app.settings import get_settings

    url = database_url or get_settings().database_url
    if url.startswith("sqlite:///") and not url.endswith(":memory:"):
        path = Path(url.removeprefix("sqlite:///"))
        if not path.is_file():  # connecting would create an empty file
            fail(f"no database at {path}; give --input FILE.csv or run 'study-app db init'")
    engine = make_engine(url)
    try:
        with Session(engine) as db:
            if study_id is None:
                study = current_study(db=db)
                if study is None:
                    fail(f"no study in the database at {url}; run 'study-app db init' first")
                study_id = study.id
            else:
                from study_app.models import Study

                study = db.get(Study, study_id)
                if study is None:
                    fail(f"no study with id {study_id} in the database at {url}")
            assert study_id is not None
            dataset = load_study_dataset(db=db, study_id=study_id)
            predictions = list(protocol_of(study).predictions)
    except SQLAlchemyError as exc:
        fail(f"cannot read the database at {url}: {exc.__class__.__name__}: {exc}", code=1)
    except ValueError as exc:
        fail(str(exc))
    finally:
        engine.dispose()
    if dataset.scores.empty:
        fail(f"the study in {url} has no questionnaire scores yet")
    return dataset, predictions


def _number(value: Any) -> Any:
    value = float(value)
    if not math.isfinite(value):
        return None
    return int(value) if value.is_integer() else value


def anova_json(report: Any) -> dict[str, dict[str, Any]]:
    """``{measure: {effect: {...}, "simple_effects": [...]}}`` at full precision.

    Each effect: ``F``, ``df1``, ``df2``, ``p``, ``eta_p2``, ``eta_p2_ci90`` ([low, high]),
    ``eta_g2``, ``omega_p2``, ``p_holm`` (Holm, for this effect, over the measures the
    protocol's predictions test it on; the other measures are a family of their own),
    ``undefined`` (no error variance: F, p and eta_p2 are null); a one-df effect of two-level
    factors also ``mean_diff``, ``mean_diff_ci95``, ``d_z``, ``d_z_ci95`` (on - off); effects of
    factors with more than two levels also ``eps_gg``, ``p_gg`` and ``p_mauchly``. Each
    measure's ``simple_effects``: ``{"effect", "at", "contrast", "mean_diff", "ci95", "t",
    "df", "p", "p_holm", "d_z"}`` per comparison. A measure without an ANOVA (fewer than two
    participants with every condition) is ``{"not_analysed": "<why>", "simple_effects": []}``.
    """
    payload: dict[str, dict[str, Any]] = {}
    for result in report.measures:
        entries: dict[str, Any] = {}
        contrasts = {row["effect"]: row for row in result.contrasts.to_dict(orient="records")}
        for row in result.anova.to_dict(orient="records"):
            entry = {key: _number(row[key]) for key in ("F", "df1", "df2", "p", "eta_p2")}
            entry["eta_p2_ci90"] = [_number(row["eta_p2_ci_low"]), _number(row["eta_p2_ci_high"])]
            entry["eta_g2"] = _number(row["eta_g2"])
            entry["omega_p2"] = _number(row["omega_p2"])
            entry["p_holm"] = _number(row["p_holm"])
            entry["undefined"] = bool(row["undefined"])
            contrast = contrasts.get(row["effect"])
            if contrast is not None:
                entry["mean_diff"] = _number(contrast["mean_diff"])
                entry["mean_diff_ci95"] = [
                    _number(contrast["ci_low"]),
                    _number(contrast["ci_high"]),
                ]
                entry["d_z"] = _number(contrast["d_z"])
                entry["d_z_ci95"] = [
                    _number(contrast["d_z_ci_low"]),
                    _number(contrast["d_z_ci_high"]),
                ]
            if "eps_gg" in row:
                for key in ("eps_gg", "p_gg", "p_mauchly"):
                    entry[key] = _number(row[key])
            entries[str(row["effect"])] = entry
        entries["simple_effects"] = [
            {
                "effect": row["effect"],
                "at": dict(row["at"]),
                "contrast": row["contrast"],
                "mean_diff": _number(row["mean_diff"]),
                "ci95": [_number(row["ci_low"]), _number(row["ci_high"])],
                "t": _number(row["t"]),
                "df": _number(row["df"]),
                "p": _number(row["p"]),
                "p_holm": _number(row["p_holm"]),
                "d_z": _number(row["d_z"]),
            }
            for row in result.simple_effects.to_dict(orient="records")
        ]
        payload[result.measure] = entries
    for measure, reason in report.not_analysed.items():
        payload[measure] = {"not_analysed": reason, "simple_effects": []}
    return payload


def analyze_command(
    input_path: Path | None = typer.Option(
        None,
        "--input",
        "-i",
        help=(
            "CSV with columns participant, rotation, slide (values on/off) and one column per "
            "dependent variable, one row per participant and condition. Without it, the study "
            "in the database is analysed (included participants only)."
        ),
    ),
    as_json: bool = typer.Option(
        False,
        "--json",
        help='Print one JSON object {"<dv>": {"rotation": {"F", "df1", "df2", "p", "eta_p2", '
        '"eta_p2_ci90", "eta_g2", "omega_p2", "p_holm", ...}, "slide": {...}, '
        '"rotation:slide": {...}, "simple_effects": [...]}, ...} with full-precision numbers '
        "(docs/analysis.md lists every key).",
    ),
    report: Path | None = typer.Option(
        None,
        "--report",
        help="Write report.html, report.md, results.json and figures/<dv>.png|svg into DIR.",
        metavar="DIR",
    ),
    ci: str = typer.Option(
        "ordinary",
        "--ci",
        help="Confidence intervals of the descriptives and figures: 'ordinary' (the paper's "
        "95% CI of the mean) or 'within' (Cousineau-Morey within-subject).",
    ),
    alpha: float = typer.Option(0.05, "--alpha", min=0.0001, max=0.5, help="Significance level."),
    factor: list[str] | None = typer.Option(
        None,
        "--factor",
        help="Within factor of the CSV and its levels, NAME=LEVEL1,LEVEL2[,...]; repeat per "
        "factor (default: rotation=off,on and slide=off,on).",
    ),
    database_url: str | None = typer.Option(
        None, "--database", help="Database URL (default: STUDY_APP_DATABASE_URL)."
    ),
    study_id: int | None = typer.Option(
        None, "--study-id", help="Study to analyse (default: the current study)."
    ),
    strict: bool = typer.Option(False, "--strict", help=STRICT_HELP),
    scale_points: int | None = typer.Option(
        None, "--scale-points", min=0, max=1000, help=SCALE_HELP + " Default: 7, or the protocol's."
    ),
    measure: list[str] | None = typer.Option(None, "--measure", help=MEASURE_HELP, metavar="NAME"),
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="Protocol file whose design the analysis follows: the CSV's columns are "
        "participant, the protocol's factor ids (a between factor constant within a "
        "participant) and one column per measure. Gives per effect (named like afex: "
        "'speed', 'speed:rotation') F, df1, df2, p, eta_p2, eta_g2 and, for within effects "
        "with more than two levels, eps_gg, p_gg, eps_hf, p_hf, mauchly_p; Holm post-hoc pairs "
        "of every factor with more than two levels. Needs --input.",
        metavar="FILE",
    ),
) -> None:
    """Repeated-measures ANOVA of every dependent variable, in the paper's style.

    Prints the report (sentences like "F(1,22) = 32.76, p < .001, eta_p^2 = .598", the results
    table, descriptives with 95% CIs, the protocol's predictions supported or not, assumption
    checks) as Markdown, or the ANOVA numbers as JSON with --json. Predictions come from the
    study's protocol only: a CSV alone registers none, and the report says so. Participants
    missing a condition are left out of that measure's ANOVA (listwise, as afex does) with a
    warning on stderr naming them and the conditions (--strict refuses such a CSV instead); a
    CSV with a missing column, a non-numeric score or a score outside the answer scale is
    refused naming the line (exit code 2). A number that cannot be computed on these data (an
    effect size's CI, a Bayes factor, a figure) is left out with a warning; the ANOVA table
    always comes out.
    """
    if ci not in CI_CHOICES:
        fail(f"--ci must be one of {', '.join(CI_CHOICES)}, got {ci!r}")
    if protocol is not None:
        from study_app.cli._analyze_design import analyze_protocol

        if input_path is None:
            fail("--protocol needs --input FILE.csv (the database's study has its own protocol)")
        if factor:
            fail("--protocol and --factor exclude each other: the protocol names the factors")
        if measure:
            fail(
                "--measure does not combine with --protocol: the protocol's analysis reads "
                "every column besides participant and the factors"
            )
        analyze_protocol(
            protocol_path=protocol,
            input_path=input_path,
            as_json=as_json,
            report=report,
            ci=ci,
            alpha=alpha,
            strict=strict,
            scale_points=scale_points,
        )
        return
    if scale_points is None:
        scale_points = 7
    dataset, predictions = load_dataset(
        input_path=input_path,
        factors=parse_factor_options(factor),
        database_url=database_url,
        study_id=study_id,
        strict=strict,
        scale_points=scale_points,
        measures=measure,
    )
    if dataset.between or len(dataset.factors) > 2:
        # A design the paper-style report does not cover (between factors: a database study of
        # such a protocol; three or more within factors): the general analysis.
        from analysis.design_results import design_of_dataset
        from study_app.cli._analyze_design import analyze_for_design

        analyze_for_design(
            dataset,
            design_of_dataset(dataset),
            predictions=list(predictions or dataset.predictions or ()),
            as_json=as_json,
            report=report,
            ci=ci,
            alpha=alpha,
        )
        return
    paper_report(
        dataset, predictions=predictions, as_json=as_json, report=report, ci=ci, alpha=alpha
    )


def paper_report(
    dataset: Any,
    *,
    predictions: list[Any] | None,
    as_json: bool,
    report: Path | None,
    ci: str,
    alpha: float,
    extend_json: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> None:
    """Build the paper-style report of ``dataset`` and print it (Markdown, or JSON with
    ``as_json``; ``extend_json`` adds to the JSON); with ``report`` also write its files there."""
    from analysis.anova import IncompleteDataWarning, rm_anova_by_measure
    from analysis.fail_soft import OmittedQuantityWarning
    from analysis.report import build_report, render_markdown, save_report

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IncompleteDataWarning)
        # The report collects these itself (built.omitted, printed below), once each.
        warnings.simplefilter("ignore", OmittedQuantityWarning)
        try:
            # For the warnings on stderr (the report names dropped participants in its text);
            # a measure without an ANOVA is said in the report, not refused here.
            for measure in dataset.measures:
                with contextlib.suppress(ValueError):
                    rm_anova_by_measure(
                        dataset.scores, within=dataset.factor_names, measures=[measure]
                    )
            built = build_report(
                dataset,
                predictions=predictions,
                ci=ci,  # type: ignore[arg-type]
                alpha=alpha,
                # The mixed models, Bayes factors and order checks are for the report only.
                robustness=report is not None or not as_json,
            )
            if report is not None:
                paths = save_report(built, out_dir=report)
        except ValueError as exc:
            fail(str(exc))
        except OSError as exc:
            fail(f"cannot write the report: {exc}", code=EXIT_FAILURE)
    reported = set()
    for warning in caught:
        if issubclass(warning.category, IncompleteDataWarning):
            text = str(warning.message)
            if text not in reported:
                reported.add(text)
                typer.echo(f"study-app: warning: {text}", err=True)
        else:
            warnings.warn_explicit(
                warning.message, warning.category, warning.filename, warning.lineno
            )
    for omission in built.omitted:  # optional quantities that failed: null, and said so
        typer.echo(f"study-app: warning: {omission.sentence()}", err=True)
    if as_json:
        payload = anova_json(built)
        print_json(extend_json(payload) if extend_json is not None else payload)
    else:
        typer.echo(
            render_markdown(built, figure_dir="figures", written=set(paths))
            if report is not None
            else render_markdown(built, figure_dir=None)
        )
    if report is not None:
        typer.echo(f"report written to {report}/ ({len(paths)} files)", err=True)


def help_text(docstring: str | None) -> str:
    """A docstring as command help: paragraphs kept, the source's line breaks inside them not."""
    paragraphs = (docstring or "").strip().split("\n\n")
    return "\n\n".join(" ".join(line.strip() for line in p.splitlines()) for p in paragraphs)


def register(app: typer.Typer) -> None:
    app.command("analyze", help=help_text(analyze_command.__doc__))(analyze_command)
