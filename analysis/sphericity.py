"""Sphericity of a within effect: Mauchly's test, Greenhouse-Geisser and Huynh-Feldt epsilons.

Each function takes the error SSP matrix of the effect's orthonormal contrasts (``d x d``, ``d``
the effect's degrees of freedom) and its error degrees of freedom, and computes what
``car::Anova`` (so afex) reports, formula for formula:

- Greenhouse-Geisser: ``(sum l / d)^2 / (sum l^2 / d)`` over the positive eigenvalues ``l``.
- Huynh-Feldt with Lecoutre's (1991) correction, as car >= 3.0:
  ``((df_e + 1) d eps_gg - 2) / (d (df_e - d eps_gg))``; afex and car use it capped at 1 for p.
- Mauchly's W with the chi-square approximation and its second-order term, as
  ``stats::mauchly.test``; car's version uses the number of within *cells* (not ``d``) in one
  term of the second-order correction, and so do we, to agree with afex to the last digit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special

NAN = float("nan")


@dataclass(frozen=True)
class Sphericity:
    """Sphericity figures of one within effect; NaN where they do not exist (one degree of
    freedom, or an error SSP matrix that is singular: fewer participants than contrasts)."""

    eps_gg: float
    eps_hf: float  # capped at 1, as afex uses it
    eps_hf_raw: float  # before the cap (car's "HF eps")
    mauchly_w: float
    mauchly_p: float


def is_singular(sspe: np.ndarray) -> bool:
    """Is the error SSP matrix rank deficient (car gives no sphericity figures then)."""
    d = sspe.shape[0]
    if d == 0:
        return True
    scale = float(np.max(np.abs(np.diag(sspe)))) if sspe.size else 0.0
    if scale <= 0:
        return True
    return int(np.linalg.matrix_rank(sspe, tol=scale * d * 1e-12)) < d


def greenhouse_geisser(sspe: np.ndarray) -> float:
    d = sspe.shape[0]
    eigen = np.linalg.eigvalsh((sspe + sspe.T) / 2)
    eigen = eigen[eigen > 0]
    return float((eigen.sum() / d) ** 2 / ((eigen**2).sum() / d))


def huynh_feldt(eps_gg: float, error_df: float, d: int) -> float:
    """car's Huynh-Feldt epsilon (uncapped)."""
    return ((error_df + 1) * d * eps_gg - 2) / (d * (error_df - d * eps_gg))


def mauchly(sspe: np.ndarray, error_df: float, n_cells: int) -> tuple[float, float]:
    """Mauchly's W and its p (car's formula; ``n_cells`` = within cells of the design)."""
    d = sspe.shape[0]
    sign, logdet = np.linalg.slogdet(sspe)
    if sign <= 0:
        return NAN, NAN
    log_w = logdet - d * math.log(np.trace(sspe) / d)
    rho = 1 - (2 * d**2 + d + 2) / (6 * d * error_df)
    w2 = (
        (d + 2) * (d - 1) * (d - 2) * (2 * d**3 + 6 * d**2 + 3 * n_cells + 2)
        / (288 * (error_df * d * rho) ** 2)
    )  # fmt: skip
    z = -error_df * rho * log_w
    f = d * (d + 1) / 2 - 1
    pr1 = float(special.chdtrc(f, z))
    pr2 = float(special.chdtrc(f + 4, z))
    return math.exp(log_w), pr1 + w2 * (pr2 - pr1)


def sphericity(sspe: np.ndarray, *, error_df: float, n_cells: int) -> Sphericity:
    """Every sphericity figure of one effect (NaN for one df or a singular SSP matrix)."""
    d = sspe.shape[0]
    if d < 2 or is_singular(sspe):
        return Sphericity(NAN, NAN, NAN, NAN, NAN)
    gg = greenhouse_geisser(sspe)
    hf = huynh_feldt(gg, error_df, d)
    w, p = mauchly(sspe, error_df, n_cells)
    return Sphericity(gg, min(1.0, hf), hf, w, p)


def corrected_p(f_value: float, df1: float, df2: float, eps: float) -> float:
    """p of F with both degrees of freedom multiplied by ``eps``."""
    if not (math.isfinite(f_value) and math.isfinite(eps)) or eps <= 0:
        return NAN
    return float(special.fdtrc(df1 * eps, df2 * eps, f_value))
