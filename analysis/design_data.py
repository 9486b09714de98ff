"""A long table of one measure turned into the arrays the general ANOVA works on.

Rows are participants, columns the design's within cells (every combination of the within
factors' levels, the first factor varying slowest); each participant belongs to one between
group (every combination of the between factors' levels, same order). A participant without a
finite score in every within cell is left out (listwise, as afex does), loudly.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from analysis.anova import warn_dropped
from analysis.design_spec import AnalysisDesign


@dataclass(frozen=True)
class DesignData:
    """Scores of one measure as ``y`` (participants x within cells) and ``group`` (participant ->
    between group index); ``participants`` in the order of ``y``'s rows."""

    design: AnalysisDesign
    y: np.ndarray
    group: np.ndarray
    participants: tuple[str, ...]
    dropped: dict[str, list[str]] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.y.shape[0])

    @property
    def n_groups(self) -> int:
        return int(np.prod([len(v) for v in self.design.between.values()], dtype=int))

    @property
    def group_sizes(self) -> np.ndarray:
        return np.bincount(self.group, minlength=self.n_groups)


def within_cells(design: AnalysisDesign) -> list[tuple[str, ...]]:
    """Every within cell (levels in within-factor order), the first factor varying slowest."""
    return list(itertools.product(*design.within.values()))


def between_groups(design: AnalysisDesign) -> list[tuple[str, ...]]:
    """Every between group (levels in between-factor order), the first factor varying slowest."""
    return list(itertools.product(*design.between.values()))


def refuse_changing_between(table: pd.DataFrame, *, factor: str, subject: str, where: str) -> None:
    """ValueError naming the first participant with two levels of between ``factor``."""
    counts = table.groupby(subject, sort=False)[factor].nunique()
    changing = counts[counts > 1]
    if not changing.empty:
        who = changing.index[0]
        seen = sorted(str(v) for v in table.loc[table[subject] == who, factor].unique())
        raise ValueError(
            f"{where}: between factor {factor!r} must be constant within a participant, but "
            f"participant {who} has {', '.join(seen)}"
        )


def _cell_text(names: list[str], levels: tuple[str, ...]) -> str:
    return ", ".join(f"{n} {lv}" for n, lv in zip(names, levels, strict=True)) or "all"


def design_data(
    data: pd.DataFrame,
    *,
    design: AnalysisDesign,
    dv: str,
    subject: str = "participant",
    label: str | None = None,
) -> DesignData:
    """Check a long table against the design and build :class:`DesignData`.

    Raises
    ------
    ValueError
        A missing column, a non-numeric ``dv``, a level the design does not have, a between
        factor that changes within a participant (named), two rows for one participant and cell,
        a between group without participants, or too few participants for an error term.

    Warns
    -----
    IncompleteDataWarning
        When participants without every within cell are dropped (named, with the cells).
    """
    label = label or dv
    names = design.names
    missing = [c for c in [subject, *names, dv] if c not in data.columns]
    if missing:
        raise ValueError(f"{label}: data has no column(s) {', '.join(repr(m) for m in missing)}")
    if not pd.api.types.is_numeric_dtype(data[dv]):
        raise ValueError(f"{label}: column {dv!r} must be numeric, got {data[dv].dtype}")
    table = data[[subject, *names, dv]].copy()
    table[subject] = table[subject].astype(str)
    for factor in names:
        levels = design.levels(factor)
        values = table[factor].astype(str)
        unknown = ~values.isin(levels) | table[factor].isna()
        if unknown.any():
            row = table.loc[unknown].iloc[0]
            raise ValueError(
                f"{label}: column {factor!r} has value {row[factor]!r} for participant "
                f"{row[subject]}; the protocol's levels are {', '.join(levels)}"
            )
        table[factor] = values

    between = list(design.between)
    for factor in between:
        refuse_changing_between(table, factor=factor, subject=subject, where=label)

    within = list(design.within)
    duplicated = table.duplicated(subset=[subject, *within], keep=False)
    if duplicated.any():
        row = table.loc[duplicated].iloc[0]
        cell = _cell_text(within, tuple(row[f] for f in within))
        raise ValueError(f"{label}: participant {row[subject]} has more than one row for {cell}")

    cells = within_cells(design)
    groups = {g: i for i, g in enumerate(between_groups(design))}
    codes, order = pd.factorize(table[subject], sort=False)
    cell_of = {c: i for i, c in enumerate(cells)}
    cell_codes = [cell_of[tuple(r)] for r in table[within].itertuples(index=False, name=None)]
    y_all = np.full((len(order), len(cells)), np.nan)
    # Duplicates were refused above, so each (participant, cell) is written at most once.
    y_all[codes, cell_codes] = table[dv].to_numpy(dtype=float)
    first_rows = table.drop_duplicates(subset=subject)
    group_all = (
        np.array([groups[tuple(r)] for r in first_rows[between].itertuples(index=False, name=None)])
        if between
        else np.zeros(len(order), dtype=int)
    )
    bad = ~np.isfinite(y_all)
    dropped: dict[str, list[str]] = {
        str(order[int(i)]): [_cell_text(within, c) for c, b in zip(cells, bad[i], strict=True) if b]
        for i in np.flatnonzero(bad.any(axis=1))
    }
    keep = ~bad.any(axis=1)
    participants = [str(p) for p in order[keep]]
    rows = y_all[keep]
    group_index = group_all[keep]
    warn_dropped(label, dropped)
    result = DesignData(
        design=design,
        y=rows,
        group=group_index.astype(int),
        participants=tuple(participants),
        dropped=dropped,
    )
    empty = [g for g, size in zip(groups, result.group_sizes, strict=True) if size == 0]
    if empty:
        raise ValueError(
            f"{label}: no complete participant in between group "
            f"{_cell_text(between, empty[0])}; every group needs participants"
        )
    if result.n - result.n_groups < 1:
        raise ValueError(
            f"{label}: {result.n} complete participant(s) in {result.n_groups} group(s) leave no "
            "degrees of freedom for the error term"
        )
    return result
