"""Monte Carlo power of the 2 x 2 within-participant design, with item-level Likert answers.

Model (one simulated study)
---------------------------
Each participant's four condition means on the latent scale are ``m_i + s_a d_a,i + s_b d_b,i +
s_a s_b d_ab,i`` with codes ``s = -1/2, +1/2`` (off, on): a participant mean ``m_i`` and one
random contrast per effect, ``d_e,i ~ N(mu_e, v_e)``. Every participant then answers the measure's
``n_items`` items: latent mean + item offset + ``N(0, item_noise_sd)``, rounded and clipped to
``1..scale_points``; the score is the mean of the items, so floors and ceilings are real.

Effect sizes are population partial eta squared of the observed scores: with Cohen's
``dz_e = sqrt(eta_p2 / (1 - eta_p2))`` the mean contrast is ``mu_e = dz_e * SD(contrast)``, where
the contrasts' SD follows from the condition SD and the within-participant correlation
(compound symmetry). The variance that the items' noise adds is taken off the latent contrasts,
so that without rounding and clipping the scores would have exactly these properties. For one-df
effects the analytic power is that of the noncentral F with ``lambda = N * dz^2``
(:func:`analytic_power`); the continuous simulation (``likert=False``) must match it.

From a pilot data set, studies are instead simulated by resampling the pilot's participants
(their four scores together) with replacement.

The simulated ANOVAs are vectorised (:mod:`analysis.fast_anova`).

Default effects
---------------
The paper's observed eta_p^2 are optimistic estimates of the population values (taking them as
population values is "post-hoc power"). By default the effects are the paper's F values turned
into partial omega squared, ``max(0, (F - 1) / (F + df2 + 1))`` (:data:`EffectEstimate.OMEGA`,
``effectsize::F_to_omega2``): slide .126 instead of .168. :data:`EffectEstimate.OBSERVED` keeps
the printed eta_p^2.

The N needed
------------
The analytic N (noncentral F) brackets the search: where it is beyond ``n_max`` nothing is
simulated. Otherwise the simulation at the analytic N calibrates an effective effect size (the
one whose analytic power equals the simulated power there: the Likert items' rounding and
clipping cost a little), the calibrated curve proposes the N, and a few simulations next to it
settle the smallest N whose simulated power reaches the target. Its Monte Carlo standard error
is the power's standard error divided by the slope of the power curve at that N.

Only numpy and ``scipy.special`` are imported (no pandas, no ``scipy.stats``), so that
``study-app power`` starts fast; :func:`power_analysis` imports pandas for its table.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import special

from analysis.fast_anova import one_blas_thread, rm_anova_2x2

if TYPE_CHECKING:
    import pandas as pd

ProgressCallback = Callable[[int, int], None]
EFFECT_KEYS = ("a", "b", "a:b")
# Cap of simulated numbers held at once (items x cells x participants x studies per chunk).
CHUNK_VALUES = 4_000_000


@dataclass(frozen=True)
class LikertModel:
    """How one measure's answers are generated (scale points unless stated).

    Attributes
    ----------
    n_items : int
        Items of the scale (warmth: 6, likeability: 5).
    scale_points : int
        Points of each item's answer scale.
    grand_mean : float
        Mean answer over participants and conditions.
    condition_sd : float
        SD of a condition's score across participants.
    within_correlation : float
        Correlation of a participant's scores between two conditions.
    item_noise_sd : float
        SD of one answer around the participant's latent score in that condition.
    item_offset_sd : float
        SD of the items' fixed offsets (some items are answered higher than others).
    """

    n_items: int = 6
    scale_points: int = 7
    grand_mean: float = 4.0
    condition_sd: float = 1.1
    within_correlation: float = 0.5
    item_noise_sd: float = 0.8
    item_offset_sd: float = 0.3

    def __post_init__(self) -> None:
        if self.n_items < 1 or self.scale_points < 2:
            raise ValueError("n_items must be >= 1 and scale_points >= 2")
        if not 0 <= self.within_correlation < 1:
            raise ValueError(f"within_correlation must be in [0, 1), got {self.within_correlation}")
        if self.condition_sd <= 0 or self.item_noise_sd < 0 or self.item_offset_sd < 0:
            raise ValueError("condition_sd must be > 0 and the noise SDs >= 0")


@dataclass(frozen=True)
class MeasureSpec:
    """A measure to simulate: partial eta squared per effect and its answer model."""

    name: str
    effects: Mapping[str, float]
    model: LikertModel = field(default_factory=LikertModel)


class EffectEstimate(StrEnum):
    """Which population effect sizes the paper's results stand for."""

    OMEGA = "omega"  # partial omega squared from the paper's F: bias-adjusted (default)
    OBSERVED = "observed"  # the printed partial eta squared: optimistic ("post-hoc power")


EFFECT_ESTIMATE_TEXT = {
    EffectEstimate.OMEGA: "the paper's F values as partial omega squared (bias-adjusted)",
    EffectEstimate.OBSERVED: "the paper's observed partial eta squared (optimistic: post-hoc)",
}

# The paper's results (Sec. 6.2): F(1, 22) and partial eta squared per effect. Likeability's
# interaction eta was reported as "< .001"; .0005 stands for it.
PAPER_DF2 = 22
PAPER_F = {
    "warmth": {"rotation": 32.76, "slide": 4.46, "rotation:slide": 0.74},
    "likeability": {"rotation": 7.12, "slide": 0.04, "rotation:slide": 0.01},
}
PAPER_ETA_P2 = {
    "warmth": {"rotation": 0.598, "slide": 0.168, "rotation:slide": 0.033},
    "likeability": {"rotation": 0.244, "slide": 0.002, "rotation:slide": 0.0005},
}
# The answer models are ours (the paper gives no means or SDs).
PAPER_MODELS = {
    "warmth": LikertModel(n_items=6, grand_mean=3.4, condition_sd=1.1),
    "likeability": LikertModel(n_items=5, grand_mean=4.6, condition_sd=0.9),
}


def omega_p2_from_f(f_value: float, df1: float, df2: float) -> float:
    """Partial omega squared ``max(0, (F - 1) df1 / (F df1 + df2 + 1))``.

    Examples
    --------
    >>> round(omega_p2_from_f(4.46, 1, 22), 4)
    0.126
    """
    return max(0.0, (f_value - 1) * df1 / (f_value * df1 + df2 + 1))


def paper_measures(
    estimate: EffectEstimate | str = EffectEstimate.OMEGA,
) -> tuple[MeasureSpec, ...]:
    """The paper's two measures with effects of the kind ``estimate`` names."""
    estimate = EffectEstimate(estimate)
    specs = []
    for name, model in PAPER_MODELS.items():
        if estimate is EffectEstimate.OMEGA:
            effects = {e: omega_p2_from_f(f, 1, PAPER_DF2) for e, f in PAPER_F[name].items()}
        else:
            effects = dict(PAPER_ETA_P2[name])
        specs.append(MeasureSpec(name=name, effects=effects, model=model))
    return tuple(specs)


PAPER_MEASURES = paper_measures(EffectEstimate.OMEGA)


def dz_from_eta_p2(eta_p2: float) -> float:
    """Cohen's dz of a one-df within effect with population partial eta squared ``eta_p2``."""
    if not 0 <= eta_p2 < 1:
        raise ValueError(f"partial eta squared must be in [0, 1), got {eta_p2}")
    return math.sqrt(eta_p2 / (1 - eta_p2))


def analytic_power(*, eta_p2: float, n_participants: int, alpha: float = 0.05) -> float:
    """Power of a one-df within effect from the noncentral F(1, N - 1, lambda = N dz^2).

    Examples
    --------
    >>> round(analytic_power(eta_p2=0.168, n_participants=23), 3)
    0.54
    """
    if n_participants < 2:
        raise ValueError("need at least two participants")
    return power_from_dz(dz=dz_from_eta_p2(eta_p2), n_participants=n_participants, alpha=alpha)


def power_from_dz(*, dz: float, n_participants: int, alpha: float = 0.05) -> float:
    """Analytic power of a one-df within effect of Cohen's ``dz`` with N participants."""
    df2 = n_participants - 1
    critical = float(special.fdtri(1, df2, 1 - alpha))
    noncentrality = n_participants * dz**2
    if noncentrality == 0:
        return float(special.fdtrc(1, df2, critical))
    return float(1.0 - special.ncfdtr(1, df2, noncentrality, critical))


def analytic_n_for_power(
    *, eta_p2: float, target: float, alpha: float = 0.05, n_max: int = 100_000
) -> int | None:
    """Smallest N with analytic power >= ``target`` (None if above ``n_max`` or eta is 0)."""
    if eta_p2 <= 0:
        return None
    return n_for_dz(dz=dz_from_eta_p2(eta_p2), target=target, alpha=alpha, n_max=n_max)


def n_for_dz(*, dz: float, target: float, alpha: float = 0.05, n_max: int = 100_000) -> int | None:
    """Smallest N (>= 2) whose analytic power for Cohen's ``dz`` reaches ``target``."""
    if dz <= 0:
        return None

    def reaches(n: int) -> bool:
        return power_from_dz(dz=dz, n_participants=n, alpha=alpha) >= target

    low, high = 2, 2
    while not reaches(high):
        low, high = high, high * 2
        if high > n_max:
            if reaches(n_max):
                high = n_max
                break
            return None
    if high == 2:
        return 2
    while high - low > 1:
        middle = (low + high) // 2
        if reaches(middle):
            high = middle
        else:
            low = middle
    return high


def dz_for_power(*, power: float, n_participants: int, alpha: float = 0.05) -> float | None:
    """The ``dz`` whose analytic power at N equals ``power`` (None outside (alpha, 1))."""
    if not alpha < power < 1.0:
        return None
    low, high = 0.0, 1.0
    while power_from_dz(dz=high, n_participants=n_participants, alpha=alpha) < power:
        high *= 2.0
        if high > 1e3:
            return None
    for _ in range(60):  # bisection to ~1e-18 relative: exact for our purpose, no scipy.optimize
        middle = 0.5 * (low + high)
        if power_from_dz(dz=middle, n_participants=n_participants, alpha=alpha) < power:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


def _effect_vector(effects: Mapping[str, float], factor_names: Sequence[str]) -> np.ndarray:
    a, b = factor_names
    names = (a, b, f"{a}:{b}")
    unknown = set(effects) - set(names)
    if unknown:
        raise ValueError(f"unknown effect(s) {sorted(unknown)}; expected {list(names)}")
    return np.array([float(effects.get(name, 0.0)) for name in names])


def simulate_likert_scores(
    *,
    n_participants: int,
    n_sims: int,
    eta_p2: Sequence[float],
    model: LikertModel,
    rng: np.random.Generator,
    likert: bool = True,
) -> np.ndarray:
    """Scores of ``n_sims`` simulated 2 x 2 studies, shape ``(n_sims, n_participants, 2, 2)``.

    Parameters
    ----------
    n_participants, n_sims : int
        Study size and number of studies.
    eta_p2 : sequence of 3 floats
        Population partial eta squared of (a, b, a:b); every effect is positive (level "on"
        above "off").
    model : LikertModel
        Answer model of the measure.
    rng : numpy.random.Generator
        Source of randomness.
    likert : bool
        Simulate item answers (True) or continuous normal scores with the same moments (False).
    """
    sigma2 = model.condition_sd**2
    rho = model.within_correlation
    rounding_var = 1.0 / 12.0 if likert else 0.0
    error_var = (model.item_noise_sd**2 + rounding_var) / model.n_items if likert else 0.0
    contrast_var = np.array([1.0, 1.0, 4.0]) * sigma2 * (1 - rho)
    latent_contrast_var = contrast_var - np.array([1.0, 1.0, 4.0]) * error_var
    latent_mean_var = sigma2 * (1 + 3 * rho) / 4 - error_var / 4
    if np.any(latent_contrast_var <= 0) or latent_mean_var < 0:
        raise ValueError(
            "the items' noise is larger than the condition SD and correlation allow: lower "
            "item_noise_sd, or raise condition_sd or n_items"
        )
    dz = np.array([dz_from_eta_p2(e) for e in eta_p2])
    mu = dz * np.sqrt(contrast_var)
    codes = np.array([-0.5, 0.5])
    sa = codes[:, None]
    sb = codes[None, :]
    shape = (n_sims, n_participants)
    m = model.grand_mean + math.sqrt(latent_mean_var) * rng.standard_normal(shape)
    d = mu + np.sqrt(latent_contrast_var) * rng.standard_normal((*shape, 3))
    cells = (
        m[..., None, None]
        + sa * d[..., 0, None, None]
        + sb * d[..., 1, None, None]
        + sa * sb * d[..., 2, None, None]
    )
    if not likert:
        return cells
    # Item answers in float32: they are small integers after rounding (exact in float32), and
    # generating and rounding millions of them is most of a power analysis's time; every step
    # works in place on one array.
    k = model.n_items
    answers = _item_noise((n_sims, n_participants * 4, k), rng)
    answers *= np.float32(model.item_noise_sd)
    answers += cells.reshape(n_sims, n_participants * 4, 1).astype(np.float32)
    offsets = model.item_offset_sd * rng.standard_normal((n_sims, 1, k))
    answers += offsets.astype(np.float32)
    np.rint(answers, out=answers)
    np.clip(answers, 1, model.scale_points, out=answers)
    totals = answers.reshape(-1, k) @ np.ones(k, dtype=np.float32)  # exact: small integers
    return totals.reshape(n_sims, n_participants, 2, 2).astype(np.float64) / k


# Item noise comes from an inverse-CDF table: standard normal quantiles at the midpoints of
# 2^16 equal-probability bins, indexed by random 16-bit integers. That is 4 times faster than
# numpy's normal generator, which was half of a power analysis's time. An answer is the noise
# rounded to a scale point, so the table changes the probability of any answer by at most one
# bin, 1/65536 = 1.5e-5, and power by far less than its Monte Carlo SE (0.005 at 10,000
# studies); the tails stop at |z| = 4.3 (probability 1.5e-5, which a 7-point clip absorbs).
_NOISE_TABLE_BITS = 16


@functools.cache
def _noise_table() -> np.ndarray:
    bins = 1 << _NOISE_TABLE_BITS
    return special.ndtri((np.arange(bins) + 0.5) / bins).astype(np.float32)


def _item_noise(shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """Standard normal noise in float32 from :func:`_noise_table` (see there)."""
    picks = rng.integers(0, 1 << _NOISE_TABLE_BITS, size=shape, dtype=np.uint16)
    return np.take(_noise_table(), picks)


def _chunks(n_sims: int, values_per_sim: int) -> list[int]:
    size = max(1, min(n_sims, CHUNK_VALUES // max(values_per_sim, 1)))
    sizes = [size] * (n_sims // size)
    if n_sims % size:
        sizes.append(n_sims % size)
    return sizes


def simulated_rejections(
    *,
    n_participants: int,
    n_sims: int,
    eta_p2: Sequence[float],
    model: LikertModel,
    rng: np.random.Generator,
    alpha: float = 0.05,
    likert: bool = True,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Share of simulated studies with p < alpha for (a, b, a:b), simulated in memory-bounded
    chunks. ``progress(done, total)`` is called after each chunk."""
    values_per_sim = n_participants * 4 * (model.n_items if likert else 1)
    hits = np.zeros(3)
    done = 0
    with one_blas_thread():  # the item totals are a product too
        for size in _chunks(n_sims, values_per_sim):
            scores = simulate_likert_scores(
                n_participants=n_participants,
                n_sims=size,
                eta_p2=eta_p2,
                model=model,
                rng=rng,
                likert=likert,
            )
            hits += _significant(scores, alpha).sum(axis=0)
            done += size
            if progress is not None:
                progress(done, n_sims)
    return hits / n_sims


def _significant(scores: np.ndarray, alpha: float) -> np.ndarray:
    # A study whose contrast has no variance at all (possible with few items at a ceiling) has no
    # defined F (NaN); it counts as not significant.
    return rm_anova_2x2(scores).significant(alpha)


def resampled_rejections(
    pilot: np.ndarray,
    *,
    n_participants: int,
    n_sims: int,
    rng: np.random.Generator,
    alpha: float = 0.05,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Power per effect of studies that resample the pilot's participants with replacement.

    Parameters
    ----------
    pilot : numpy.ndarray
        Pilot scores of shape ``(n_pilot, 2, 2)``.
    """
    pilot = np.asarray(pilot, dtype=float)
    if pilot.ndim != 3 or pilot.shape[1:] != (2, 2) or pilot.shape[0] < 2:
        raise ValueError(f"pilot scores must have shape (n >= 2, 2, 2), got {pilot.shape}")
    hits = np.zeros(3)
    done = 0
    with one_blas_thread():
        for size in _chunks(n_sims, n_participants * 4):
            picks = rng.integers(0, pilot.shape[0], size=(size, n_participants))
            hits += _significant(pilot[picks], alpha).sum(axis=0)
            done += size
            if progress is not None:
                progress(done, n_sims)
    return hits / n_sims


def pilot_array(
    scores: pd.DataFrame,
    *,
    measure: str,
    factors: Mapping[str, Sequence[str]],
    subject: str = "participant",
) -> np.ndarray:
    """Complete participants' scores of one measure as an array ``(n, 2, 2)`` [a level, b level].

    ``scores`` is a long table like ``StudyDataset.scores``; participants with a missing cell
    are left out.
    """
    import pandas as pd

    names = list(factors)
    if len(names) != 2 or any(len(factors[f]) != 2 for f in names):
        raise ValueError("power simulation needs a 2 x 2 design")
    rows = scores[scores["measure"] == measure]
    wide = rows.pivot_table(index=subject, columns=names, values="score", aggfunc="first")
    columns = [(la, lb) for la in factors[names[0]] for lb in factors[names[1]]]
    wide = wide.reindex(columns=pd.MultiIndex.from_tuples(columns, names=names)).dropna()
    return wide.to_numpy(dtype=float).reshape(-1, 2, 2)


@dataclass(frozen=True)
class PowerSettings:
    """Settings of a power analysis."""

    n_participants: int = 23
    n_sims: int = 10_000
    alpha: float = 0.05
    targets: tuple[float, ...] = (0.8, 0.9, 0.95)
    likert: bool = True
    search_sims: int = 2_000
    n_max: int = 500
    factor_names: tuple[str, str] = ("rotation", "slide")


class _Simulator:
    """Power per effect at a given N for one measure, cached, with common random numbers."""

    def __init__(
        self,
        *,
        run: Callable[[int, int, np.random.Generator], np.ndarray],
        seed: int,
    ) -> None:
        self._run = run
        self._seed = seed
        self._cache: dict[tuple[int, int], np.ndarray] = {}

    def power(self, n: int, sims: int) -> np.ndarray:
        key = (n, sims)
        if key not in self._cache:
            rng = np.random.default_rng([self._seed, n])
            self._cache[key] = self._run(n, sims, rng)
        return self._cache[key]

    @property
    def designs_simulated(self) -> int:
        """How many (N, number of studies) designs were simulated so far."""
        return len(self._cache)


@dataclass(frozen=True)
class NeededN:
    """The N needed for a target power, simulated, with its Monte Carlo standard error.

    ``n`` is None when the analytic N is beyond ``n_max`` (then nothing is simulated), when the
    effect is zero, or when the simulated N is beyond ``n_max``; ``reason`` says which.
    """

    n: int | None
    mc_se: float | None
    reason: str = ""


# Proposals tried per target: a proposal simulated and re-calibrated to itself ends the search.
_PROPOSALS = 4


def _search_n(
    simulator: _Simulator,
    *,
    effect: int,
    target: float,
    analytic_n: int | None,
    sims: int,
    n_max: int,
    alpha: float,
    dz_hint: float | None = None,
) -> tuple[NeededN, float | None]:
    """The N whose simulated power reaches ``target``, from a power curve calibrated next to it.

    The power curve is the noncentral F's with an effective dz (:func:`dz_for_power`: the one
    whose analytic power equals the simulated power at a design). Starting from ``dz_hint`` (a
    calibration at another N) or the analytic N, each step proposes the N where the calibrated
    curve reaches the target, simulates it and re-calibrates there; when the new proposal is
    within twice the Monte Carlo SE of N (or one participant) of the design simulated, it is the
    answer. Only designs next to the answer are simulated (usually one per target).

    Returns the N (with its Monte Carlo SE) and the last calibrated dz, to start the next target.
    """
    if analytic_n is None:
        return NeededN(None, None, "no effect to detect"), dz_hint
    if analytic_n > n_max:
        return NeededN(
            None, None, f"analytic N {analytic_n} > max N {n_max}: not simulated"
        ), dz_hint

    def propose(dz: float | None) -> int | None:
        if dz is None:
            return max(3, analytic_n)
        found = n_for_dz(dz=dz, target=target, alpha=alpha, n_max=100 * n_max)
        return None if found is None else max(3, found)

    dz = dz_hint
    n = propose(dz)
    for _ in range(_PROPOSALS):
        if n is None or n > n_max:
            # Confirm at n_max that the target is out of reach before saying so.
            if float(simulator.power(n_max, sims)[effect]) < target:
                return NeededN(None, None, f"simulated N > max N {n_max}"), dz
            n = n_max
        calibrated = dz_for_power(
            power=float(simulator.power(n, sims)[effect]), n_participants=n, alpha=alpha
        )
        if calibrated is None:  # power 1 (or at most alpha) there: not informative
            break
        dz = calibrated
        proposal = propose(dz)
        if proposal is None:
            n = None
            break
        # Within twice the Monte Carlo SE of N (or one participant) of the design just
        # simulated, another simulation would only trade one noisy calibration for another.
        se_n = _n_standard_error(n, dz=dz, target=target, sims=sims, alpha=alpha) or 0.0
        tolerance = max(1.0, 2.0 * se_n)
        settled = abs(proposal - n) <= tolerance
        n = proposal
        if settled:
            break
    if n is None or n > n_max:
        return NeededN(None, None, f"simulated N > max N {n_max}"), dz
    return NeededN(n, _n_standard_error(n, dz=dz, target=target, sims=sims, alpha=alpha)), dz


def _n_standard_error(
    n: int, *, dz: float | None, target: float, sims: int, alpha: float
) -> float | None:
    """Monte Carlo SE of the N found: SE of the power at N over the slope of the power curve."""
    if dz is None or dz <= 0:
        return None
    se_power = math.sqrt(target * (1 - target) / sims)
    slope = (
        power_from_dz(dz=dz, n_participants=n + 1, alpha=alpha)
        - power_from_dz(dz=dz, n_participants=max(2, n - 1), alpha=alpha)
    ) / (n + 1 - max(2, n - 1))
    if slope <= 0:
        return None
    return se_power / slope


def power_analysis(
    measures: Sequence[MeasureSpec] | None = None,
    *,
    settings: PowerSettings | None = None,
    seed: int = 0,
    pilot: Mapping[str, np.ndarray] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> pd.DataFrame:
    """Power per measure and effect at N, and the N needed for each target power.

    The rows of :func:`power_rows` as a table (imports pandas).

    Returns
    -------
    pandas.DataFrame
        One row per measure x effect: ``measure``, ``effect``, ``eta_p2``, ``n``, ``power``
        (simulated), ``mc_se`` (its Monte Carlo standard error), ``power_analytic``
        (noncentral F), and per target ``t``: ``n_for_<t>`` (simulated, None when not found up
        to ``n_max``), ``n_for_<t>_mc_se`` (its Monte Carlo standard error), ``n_for_<t>_note``
        (why there is no N) and ``n_for_<t>_analytic``. ``attrs["simulators"]`` keeps the
        random streams for :func:`power_curve`; ``attrs["designs_simulated"]`` counts the
        designs simulated.
    """
    import pandas as pd

    rows, simulators = power_rows(
        measures, settings=settings, seed=seed, pilot=pilot, progress=progress
    )
    table = pd.DataFrame(rows)
    table.attrs["simulators"] = simulators
    table.attrs["designs_simulated"] = sum(s.designs_simulated for s in simulators.values())
    return table


def power_rows(
    measures: Sequence[MeasureSpec] | None = None,
    *,
    settings: PowerSettings | None = None,
    seed: int = 0,
    pilot: Mapping[str, np.ndarray] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, _Simulator]]:
    """Power per measure and effect at N, and the N needed for each target power.

    Parameters
    ----------
    measures : sequence of MeasureSpec, optional
        Effects (partial eta squared) and answer models; the paper's two measures with
        bias-adjusted effects (:data:`PAPER_MEASURES`) by default. Ignored with ``pilot``.
    settings : PowerSettings, optional
        N, number of simulated studies, alpha, targets, search budget.
    seed : int
        Seed of every random stream (results are reproducible).
    pilot : mapping of str to numpy.ndarray, optional
        Measure -> pilot scores ``(n_pilot, 2, 2)``: simulate by resampling participants instead
        of from effect sizes; the effects reported are the pilot's observed partial eta squared.
    progress : callable, optional
        ``progress(stage, done, total)`` after each chunk of simulated studies.

    Returns
    -------
    rows : list of dict
        The columns of :func:`power_analysis`, one dict per measure x effect.
    simulators : dict
        Measure -> its cached simulator.
    """
    settings = settings or PowerSettings()
    a, b = settings.factor_names
    effect_names = (a, b, f"{a}:{b}")
    runs: list[tuple[str, np.ndarray, _Simulator]] = []
    if pilot:
        for index, (name, scores) in enumerate(pilot.items()):
            observed = rm_anova_2x2(np.asarray(scores, dtype=float))
            eta = np.nan_to_num(observed.eta_p2[0], nan=0.0)

            def run(n, sims, rng, scores=scores, name=name):
                return resampled_rejections(
                    scores,
                    n_participants=n,
                    n_sims=sims,
                    rng=rng,
                    alpha=settings.alpha,
                    progress=_stage(progress, f"{name} N={n}"),
                )

            runs.append((name, eta, _Simulator(run=run, seed=seed + 1000 * index)))
    else:
        for index, spec in enumerate(measures or PAPER_MEASURES):
            eta = _effect_vector(spec.effects, settings.factor_names)

            def run(n, sims, rng, spec=spec, eta=eta):
                return simulated_rejections(
                    n_participants=n,
                    n_sims=sims,
                    eta_p2=eta,
                    model=spec.model,
                    rng=rng,
                    alpha=settings.alpha,
                    likert=settings.likert,
                    progress=_stage(progress, f"{spec.name} N={n}"),
                )

            runs.append((spec.name, eta, _Simulator(run=run, seed=seed + 1000 * index)))

    rows = []
    n = settings.n_participants
    for name, eta, simulator in runs:
        power = simulator.power(n, settings.n_sims)
        for effect in range(3):
            row: dict[str, Any] = {
                "measure": name,
                "effect": effect_names[effect],
                "eta_p2": float(eta[effect]),
                "n": n,
                "power": float(power[effect]),
                "mc_se": float(math.sqrt(power[effect] * (1 - power[effect]) / settings.n_sims)),
                "power_analytic": analytic_power(
                    eta_p2=float(eta[effect]), n_participants=n, alpha=settings.alpha
                ),
            }
            # The simulation at N calibrates the first proposal when its power is informative.
            dz = dz_for_power(power=float(power[effect]), n_participants=n, alpha=settings.alpha)
            if dz is not None and not settings.alpha * 2 < power[effect] < 0.99:
                dz = None
            for target in settings.targets:
                analytic_n = analytic_n_for_power(
                    eta_p2=float(eta[effect]), target=target, alpha=settings.alpha
                )
                needed, dz = _search_n(
                    simulator,
                    effect=effect,
                    target=target,
                    analytic_n=analytic_n,
                    sims=settings.search_sims,
                    n_max=settings.n_max,
                    alpha=settings.alpha,
                    dz_hint=dz,
                )
                row[f"n_for_{target:g}_analytic"] = analytic_n
                row[f"n_for_{target:g}"] = needed.n
                row[f"n_for_{target:g}_mc_se"] = needed.mc_se
                row[f"n_for_{target:g}_note"] = needed.reason
            rows.append(row)
    return rows, {name: sim for name, _, sim in runs}


def _stage(progress: Callable[[str, int, int], None] | None, stage: str) -> ProgressCallback | None:
    if progress is None:
        return None
    return lambda done, total: progress(stage, done, total)


def power_curve(
    table: pd.DataFrame, *, n_values: Sequence[int], sims: int, alpha: float = 0.05
) -> pd.DataFrame:
    """Simulated and analytic power at each N, for every measure x effect of ``table``.

    ``table`` is the result of :func:`power_analysis` (its simulators are reused, so the points
    share its random streams).

    Returns
    -------
    pandas.DataFrame
        ``label`` ("measure: effect"), ``measure``, ``effect``, ``n``, ``power_simulated``,
        ``power_analytic``.
    """
    import pandas as pd

    simulators: dict[str, _Simulator] = table.attrs["simulators"]
    rows = []
    for measure, block in table.groupby("measure", sort=False):
        simulator = simulators[str(measure)]
        for n in n_values:
            power = simulator.power(int(n), sims)
            for index, row in enumerate(block.to_dict("records")):
                rows.append(
                    {
                        "label": f"{measure}: {row['effect']}",
                        "measure": measure,
                        "effect": row["effect"],
                        "n": int(n),
                        "power_simulated": float(power[index]),
                        "power_analytic": analytic_power(
                            eta_p2=float(row["eta_p2"]), n_participants=int(n), alpha=alpha
                        ),
                    }
                )
    return pd.DataFrame(rows)


def analytic_curve(
    table: pd.DataFrame, *, n_values: Sequence[int], alpha: float = 0.05
) -> pd.DataFrame:
    """Analytic (noncentral F) power at each N for every measure x effect of ``table``.

    Returns
    -------
    pandas.DataFrame
        ``label`` ("measure: effect"), ``n``, ``power_analytic``.
    """
    import pandas as pd

    rows = []
    for row in table.to_dict("records"):
        for n in n_values:
            rows.append(
                {
                    "label": f"{row['measure']}: {row['effect']}",
                    "n": int(n),
                    "power_analytic": analytic_power(
                        eta_p2=float(row["eta_p2"]), n_participants=int(n), alpha=alpha
                    ),
                }
            )
    return pd.DataFrame(rows)
