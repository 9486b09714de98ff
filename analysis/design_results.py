"""Every measure of a study analysed for its design: ANOVA table, post-hoc pairs, cell means.

What ``study-app analyze --protocol`` prints and :mod:`analysis.design_report` renders. A
measure that cannot be analysed (too few complete participants, an empty between group) is
listed in ``not_analysed`` with the reason, and the others still are.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import pandas as pd

from analysis.anova import IncompleteDataWarning
from analysis.dataset import MEASURE_COLUMN, SCORE_COLUMN, SUBJECT_COLUMN, StudyDataset
from analysis.design_anova import anova_table
from analysis.design_data import DesignData, design_data
from analysis.design_spec import AnalysisDesign
from analysis.posthoc import posthoc_tables


@dataclass(frozen=True)
class MeasureAnalysis:
    """One measure: its ANOVA (:func:`analysis.design_anova.design_anova`'s table), the Holm
    pairs of every factor with more than two levels, and the data they came from."""

    measure: str
    anova: pd.DataFrame
    posthoc: pd.DataFrame
    data: DesignData


@dataclass(frozen=True)
class DesignResults:
    design: AnalysisDesign
    measures: list[MeasureAnalysis]
    not_analysed: dict[str, str] = field(default_factory=dict)
    # Warnings raised while analysing (participants dropped listwise), for the CLI to print.
    warnings: list[str] = field(default_factory=list)


def design_of_dataset(dataset: StudyDataset) -> AnalysisDesign:
    """The design of a dataset: its within and between factors, in the order of the scores
    table's columns (the protocol's order when the database loader built it)."""
    names = set(dataset.factors) | set(dataset.between)
    order = [c for c in dataset.scores.columns if c in names]
    return AnalysisDesign.of(dataset.factors, dataset.between, order=order)


def analyse_design(dataset: StudyDataset, design: AnalysisDesign) -> DesignResults:
    """:class:`DesignResults` of every measure of ``dataset`` under ``design``."""
    results = []
    not_analysed: dict[str, str] = {}
    messages: list[str] = []
    for measure in dataset.measures:
        rows = dataset.scores[dataset.scores[MEASURE_COLUMN] == measure]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", IncompleteDataWarning)
            try:
                prepared = design_data(
                    rows, design=design, dv=SCORE_COLUMN, subject=SUBJECT_COLUMN, label=measure
                )
            except ValueError as exc:
                not_analysed[measure] = str(exc)
                continue
            finally:
                messages.extend(
                    str(w.message) for w in caught if issubclass(w.category, IncompleteDataWarning)
                )
        results.append(
            MeasureAnalysis(
                measure=measure,
                anova=anova_table(prepared, dv=measure),
                posthoc=posthoc_tables(prepared),
                data=prepared,
            )
        )
    return DesignResults(design, results, not_analysed, messages)
