"""Vectorised 2 x 2 within-participant ANOVA over many simulated studies at once.

In a 2 x 2 within design every effect has one degree of freedom, and its F is the square of a
one-sample t of a per-participant contrast (main effect of A: the participant's mean on A's
second level minus the mean on its first; interaction: the difference of differences). So the
ANOVA of ``n_sims`` studies is a handful of array reductions, no loop and no DataFrame.
"""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import special

EFFECTS_2X2 = ("a", "b", "a:b")


# Cells in the order of ``y.reshape(..., 4)``: (a0 b0, a0 b1, a1 b0, a1 b1). Columns: the main
# effect of a (mean of a1 minus mean of a0), of b, the interaction (difference of differences),
# and the participant's mean.
_WEIGHTS = np.array(
    [
        [-0.5, -0.5, 0.5, 0.5],
        [-0.5, 0.5, -0.5, 0.5],
        [1.0, -1.0, -1.0, 1.0],
        [0.25, 0.25, 0.25, 0.25],
    ]
).T.copy()
# Sums of squares of the ANOVA in contrast units: a main-effect contrast is a difference of
# two-cell means (SS = n * mean^2), the interaction contrast spans all four cells (/4).
_SS_SCALE = np.array([1.0, 1.0, 0.25])
# An error SS below this share of the contrast's raw sum of squares is rounding noise, not
# variance (such a "F" of 1e16 means no error variance at all): the effect is undefined.
NOISE_SHARE = 1e-12


@dataclass(frozen=True)
class FastAnova2x2:
    """ANOVA of many 2 x 2 studies; every array has shape ``(n_sims, 3)``.

    The columns are the effects ``a`` (first factor), ``b`` (second factor) and ``a:b``. An effect
    whose error variance is zero (or floating-point noise) has F, p and eta_p2 NaN:
    no test exists, and :meth:`significant` counts it as not significant.
    """

    F: np.ndarray
    eta_p2: np.ndarray
    eta_g2: np.ndarray
    df1: int
    df2: int

    @property
    def p(self) -> np.ndarray:
        """p values (computed on first use: the regularised incomplete beta costs more than the
        whole ANOVA, and a power analysis needs only :meth:`significant`)."""
        cached = self.__dict__.get("_p")
        if cached is None:
            cached = special.fdtrc(self.df1, self.df2, self.F)
            object.__setattr__(self, "_p", cached)
        return cached

    def significant(self, alpha: float = 0.05) -> np.ndarray:
        """Boolean array ``(n_sims, 3)``: is the effect significant at ``alpha``.

        Compares F with the critical F (the same as ``p < alpha``, without computing p).
        """
        critical = float(special.fdtri(self.df1, self.df2, 1.0 - alpha))
        with np.errstate(invalid="ignore"):
            return critical < self.F


def _contrast_sums(cells: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per study, the sums and the sums of squares of the participants' contrasts and means.

    ``cells`` is ``(n_sims * n, 4)``. Products run on one BLAS thread: they are memory-bound
    (4 x 4 per row), and BLAS threads fighting over two busy cores made them 5-10 times slower.
    """
    controller = _blas_controller() if cells.shape[0] >= _SMALL_ROWS else None
    if controller is None:  # small: setting the thread limit would cost more than it saves
        return _sums(cells, n)
    with controller.limit(limits=1, user_api="blas"):
        return _sums(cells, n)


@functools.cache
def _blas_controller() -> Any:
    """threadpoolctl's controller, built once (it inspects every loaded library: ~ms)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn / pingouin
        return None
    return ThreadpoolController()


def one_blas_thread() -> contextlib.AbstractContextManager[Any]:
    """Run the block with BLAS on one thread (a no-op without threadpoolctl).

    For loops of memory-bound products such as a power simulation: OpenBLAS's extra threads
    spin while they wait, which doubled the CPU time of ``study-app power`` (1.1 -> 2.0 s of
    user time) and bought no wall-clock time on two shared cores.
    """
    controller = _blas_controller()
    if controller is None:  # pragma: no cover - threadpoolctl comes with scikit-learn / pingouin
        return contextlib.nullcontext()
    return controller.limit(limits=1, user_api="blas")


# Below this many participant rows one study's product is cheap; limiting BLAS threads (~0.5 ms)
# would cost more than it saves.
_SMALL_ROWS = 50_000


def _sums(cells: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    d = cells @ _WEIGHTS
    stacked = d.reshape(-1, n, 4)
    ones = np.ones(n)
    sums = ones @ stacked  # a batched product: faster than a strided sum over axis 1
    d *= d
    return sums, ones @ stacked


def contrasts_2x2(y: np.ndarray) -> np.ndarray:
    """Per-participant contrasts of a 2 x 2 design, shape ``(..., n, 3)``.

    Parameters
    ----------
    y : numpy.ndarray
        Scores of shape ``(..., n_participants, 2, 2)``, indexed ``[..., i, a, b]``.

    Returns
    -------
    numpy.ndarray
        Last axis: main effect of a (mean over b of level 1 minus level 0), main effect of b,
        interaction ``y11 - y10 - y01 + y00``.
    """
    y = np.asarray(y, dtype=float)
    if y.ndim < 3 or y.shape[-2:] != (2, 2):
        raise ValueError(f"expected scores of shape (..., n, 2, 2), got {y.shape}")
    flat = y.reshape(-1, 4) @ _WEIGHTS[:, :3]
    return flat.reshape(*y.shape[:-2], 3)


def rm_anova_2x2(y: np.ndarray) -> FastAnova2x2:
    """Two-way repeated-measures ANOVA of each of many 2 x 2 studies.

    Parameters
    ----------
    y : numpy.ndarray
        Scores of shape ``(n_sims, n_participants, 2, 2)`` (or ``(n_participants, 2, 2)`` for
        one study), indexed ``[sim, participant, level of a, level of b]``; no NaN.

    Returns
    -------
    FastAnova2x2
        F, p, partial and generalised eta squared per study and effect; identical (to rounding)
        to :func:`pingouin.rm_anova` with ``within=[a, b]``.

    Notes
    -----
    One matrix product gives every participant's three contrasts and mean; the sums of squares
    follow from their sums and sums of squares (two reductions), so the data are read twice.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> result = rm_anova_2x2(rng.normal(size=(1000, 23, 2, 2)))
    >>> result.F.shape, result.df2
    ((1000, 3), 22)
    """
    y = np.asarray(y, dtype=float)
    if y.ndim == 3:
        y = y[np.newaxis]
    if y.ndim != 4 or y.shape[-2:] != (2, 2):
        raise ValueError(f"expected scores of shape (n_sims, n, 2, 2), got {y.shape}")
    n_sims, n = y.shape[:2]
    if n < 2:
        raise ValueError(f"need at least two participants, got {n}")

    sums, squares = _contrast_sums(np.ascontiguousarray(y).reshape(n_sims * n, 4), n)
    if not (np.all(np.isfinite(sums)) and np.all(np.isfinite(squares))):
        raise ValueError("scores contain NaN or infinite values")
    mean = sums / n
    deviations = np.maximum(squares - n * mean * mean, 0.0)
    ss_effect = n * mean[:, :3] ** 2 * _SS_SCALE
    ss_error = deviations[:, :3] * _SS_SCALE
    undefined = deviations[:, :3] <= NOISE_SHARE * squares[:, :3]
    df2 = n - 1
    with np.errstate(divide="ignore", invalid="ignore"):
        f_stat = ss_effect / (ss_error / df2)
        eta_p2 = ss_effect / (ss_effect + ss_error)
        ss_subjects = 4.0 * deviations[:, 3]
        all_error = ss_subjects + ss_error.sum(axis=1)
        eta_g2 = ss_effect / (ss_effect + all_error[:, np.newaxis])
    f_stat[undefined] = np.nan
    eta_p2[undefined] = np.nan
    return FastAnova2x2(F=f_stat, eta_p2=eta_p2, eta_g2=eta_g2, df1=1, df2=df2)
