"""Monte Carlo power of any factorial design (within and between factors), from assumed cell means.

Model (one simulated study)
---------------------------
Each between group has ``n_per_group`` participants. A participant's scores in the within cells
are multivariate normal around the group's cell means, every cell with the same SD across
participants and every pair of a participant's cells with the same correlation (compound
symmetry: the variance a person carries into every condition, plus independent noise). With
``items`` set, the score of a cell is the mean of that many Likert answers (latent score plus
``N(0, item_noise_sd)`` per answer, rounded and clipped to ``1..scale_points``), so floors and
ceilings are real; the latent spread is reduced by the items' noise so that without rounding
the scores keep the SD asked for.

Each study is analysed with the general ANOVA (:func:`analysis.design_anova.anova_arrays`,
exactly the analysis ``analyze --protocol`` runs); the power of an effect is the share of studies
with ``p < alpha``, uncorrected and with the Greenhouse-Geisser correction (what afex reports by
default) for multi-df within effects. Its Monte Carlo standard error is
``sqrt(power (1 - power) / n_sims)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.design_anova import anova_arrays
from analysis.design_data import between_groups, within_cells
from analysis.design_spec import AnalysisDesign

ProgressCallback = Callable[[int, int], None]
POWER_COLUMNS = ("effect", "kind", "power", "power_gg", "mc_se", "df1", "df2", "n", "n_sims")


@dataclass(frozen=True)
class DesignPowerModel:
    """Assumptions of the simulation.

    Attributes
    ----------
    design : AnalysisDesign
        Factors, within or between, with their levels (the protocol's).
    cell_means : numpy.ndarray
        ``(groups, within cells)`` population means, in the orders of
        :func:`analysis.design_data.between_groups` and :func:`~analysis.design_data.within_cells`.
    sd : float
        SD of a cell's score across participants (scale points).
    correlation : float
        Correlation between a participant's scores in two cells, in [0, 1).
    items : int or None
        Likert answers averaged into a score; None for continuous scores.
    scale_points : int
        Points of each answer (with ``items``).
    item_noise_sd : float
        SD of one answer around the participant's latent score (with ``items``).
    """

    design: AnalysisDesign
    cell_means: np.ndarray
    sd: float
    correlation: float
    items: int | None = None
    scale_points: int = 7
    item_noise_sd: float = 0.8

    def __post_init__(self) -> None:
        shape = (len(between_groups(self.design)), len(within_cells(self.design)))
        if self.cell_means.shape != shape:
            raise ValueError(f"cell_means must have shape {shape}, got {self.cell_means.shape}")
        if not np.all(np.isfinite(self.cell_means)):
            raise ValueError("cell means must be finite numbers")
        if not self.sd > 0:
            raise ValueError(f"sd must be positive, got {self.sd}")
        if not 0 <= self.correlation < 1:
            raise ValueError(f"correlation must be in [0, 1), got {self.correlation}")
        if self.items is not None and self.items < 1:
            raise ValueError(f"items must be at least 1, got {self.items}")
        if self.items is not None and self.item_noise_sd**2 / self.items >= self.sd**2:
            raise ValueError(
                f"the items' noise ({self.item_noise_sd} per answer over {self.items} items) "
                f"alone exceeds the score SD {self.sd}: lower --item-noise or raise --sd"
            )


def cell_means_from_table(
    table: pd.DataFrame, design: AnalysisDesign, *, column: str = "mean"
) -> np.ndarray:
    """The ``(groups, within cells)`` array of a table with one row per cell of the design (a
    column per factor, and ``column``); a missing or repeated cell is refused, named."""
    missing = [c for c in [*design.names, column] if c not in table.columns]
    if missing:
        raise ValueError(
            f"the cell means table has no column(s) {', '.join(map(repr, missing))}; it needs "
            f"{', '.join(design.names)} and {column!r}"
        )
    values = pd.to_numeric(table[column], errors="coerce")
    if values.isna().any():
        bad = table.loc[values.isna()].iloc[0]
        raise ValueError(f"cell mean {bad[column]!r} is not a number")
    keys = [tuple(str(row[f]) for f in design.names) for _, row in table.iterrows()]
    lookup: dict[tuple[str, ...], float] = {}
    for key, value in zip(keys, values, strict=True):
        if key in lookup:
            raise ValueError(f"the cell means table lists {_cell_text(design, key)} twice")
        lookup[key] = float(value)
    within, between = list(design.within), list(design.between)
    result = np.empty((len(between_groups(design)), len(within_cells(design))))
    for g, group in enumerate(between_groups(design)):
        for c, cell in enumerate(within_cells(design)):
            levels = {
                **dict(zip(between, group, strict=True)),
                **dict(zip(within, cell, strict=True)),
            }
            key = tuple(levels[f] for f in design.names)
            if key not in lookup:
                raise ValueError(f"the cell means table has no row for {_cell_text(design, key)}")
            result[g, c] = lookup[key]
    return result


def _cell_text(design: AnalysisDesign, key: tuple[str, ...]) -> str:
    return ", ".join(f"{f}={lv}" for f, lv in zip(design.names, key, strict=True))


def simulate_scores(
    model: DesignPowerModel, n_per_group: Sequence[int], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """One simulated study: ``y`` (participants x within cells) and each participant's group."""
    n_cells = model.cell_means.shape[1]
    total_var = model.sd**2
    latent_var = total_var - (model.item_noise_sd**2 / model.items if model.items else 0.0)
    # Compound symmetry on the scores: the person part carries correlation * total variance.
    person_sd = math.sqrt(model.correlation * total_var)
    noise_sd = math.sqrt(max(latent_var - model.correlation * total_var, 0.0))
    group = np.repeat(np.arange(len(n_per_group)), n_per_group)
    n = group.size
    latent = (
        model.cell_means[group]
        + rng.normal(0, person_sd, (n, 1))
        + rng.normal(0, noise_sd, (n, n_cells))
    )
    if model.items is None:
        return latent, group
    answers = latent[..., None] + rng.normal(0, model.item_noise_sd, (n, n_cells, model.items))
    scores = np.clip(np.rint(answers), 1, model.scale_points).mean(axis=2)
    return scores, group


def design_power(
    model: DesignPowerModel,
    *,
    n_per_group: int | Sequence[int],
    n_sims: int = 2_000,
    alpha: float = 0.05,
    seed: int = 0,
    progress: ProgressCallback | None = None,
) -> pd.DataFrame:
    """Power of every effect of ``model.design`` by simulation.

    Parameters
    ----------
    model : DesignPowerModel
        Design and assumed population.
    n_per_group : int or sequence of int
        Participants per between group (one number for all groups, or one per group in
        :func:`analysis.design_data.between_groups` order); the total N in a within-only design.
    n_sims : int
        Simulated studies.
    alpha : float
        Significance level.
    seed : int
        Seed of the generator (same seed, same result).
    progress : callable, optional
        Called as ``progress(done, total)`` as the studies are simulated.

    Returns
    -------
    pandas.DataFrame
        One row per effect: :data:`POWER_COLUMNS` (``power_gg`` NaN for effects without a
        multi-df within part; an undefined test counts as not significant).

    Examples
    --------
    >>> import numpy as np
    >>> from analysis.design_spec import AnalysisDesign
    >>> design = AnalysisDesign.of({"speed": ["slow", "normal", "fast"]})
    >>> model = DesignPowerModel(design, np.array([[4.0, 4.3, 4.6]]), sd=1.0, correlation=0.5)
    >>> table = design_power(model, n_per_group=24, n_sims=200, seed=1)
    >>> bool(table.loc[0, "power"] > 0.5)
    True
    """
    groups = len(between_groups(model.design))
    sizes = [int(n_per_group)] * groups if isinstance(n_per_group, int) else list(n_per_group)
    if len(sizes) != groups:
        raise ValueError(f"n_per_group needs {groups} sizes (one per between group), got {sizes}")
    if min(sizes) < 1 or sum(sizes) - groups < 1:
        raise ValueError(f"too few participants per group for an error term: {sizes}")
    if n_sims < 1:
        raise ValueError(f"n_sims must be at least 1, got {n_sims}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    rng = np.random.default_rng(seed)
    effects = model.design.effects()
    hits = np.zeros(len(effects))
    hits_gg = np.zeros(len(effects))
    dfs: list[tuple[float, float]] = []
    step = max(1, n_sims // 100)
    for sim in range(n_sims):
        y, group = simulate_scores(model, sizes, rng)
        rows = anova_arrays(y, group, model.design)
        for i, row in enumerate(rows):
            significant = bool(row.p < alpha)  # NaN (undefined) is not significant
            hits[i] += significant
            # A study whose GG figure cannot be computed (singular) counts as not significant.
            hits_gg[i] += bool(row.p_gg < alpha)
        if sim == 0:
            dfs = [(r.df1, r.df2) for r in rows]
        if progress is not None and ((sim + 1) % step == 0 or sim + 1 == n_sims):
            progress(sim + 1, n_sims)
    power = hits / n_sims
    table = pd.DataFrame(
        {
            "effect": [e.name for e in effects],
            "kind": [e.kind for e in effects],
            "power": power,
            "power_gg": [
                hits_gg[i] / n_sims if _multi_df_within(model.design, e.within) else math.nan
                for i, e in enumerate(effects)
            ],
            "mc_se": np.sqrt(power * (1 - power) / n_sims),
            "df1": [d[0] for d in dfs],
            "df2": [d[1] for d in dfs],
            "n": sum(sizes),
            "n_sims": n_sims,
        },
        columns=list(POWER_COLUMNS),
    )
    table.attrs["n_per_group"] = dict(
        zip([", ".join(g) or "all" for g in between_groups(model.design)], sizes, strict=True)
    )
    return table


def _multi_df_within(design: AnalysisDesign, within: Sequence[str]) -> bool:
    return bool(within) and math.prod(len(design.within[f]) - 1 for f in within) > 1


def cell_means_from_mapping(means: Mapping[str, float], design: AnalysisDesign) -> np.ndarray:
    """Cell means given as ``{"speed=slow,rotation=on": 4.2, ...}`` (condition labels: every
    factor's ``factor=level``, protocol order) as the ``(groups, within cells)`` array."""
    rows = []
    for label, value in means.items():
        pairs = dict(part.split("=", 1) for part in label.split(",") if "=" in part)
        rows.append({**pairs, "mean": value})
    return cell_means_from_table(pd.DataFrame(rows), design)
