"""Satterthwaite degrees of freedom of a linear mixed model's fixed effects, as lmerTest.

For a model ``y = X beta + sum_k Z_k u_k + e`` with independent random intercepts
``u_k ~ N(0, s_k I)`` and ``e ~ N(0, s_e I)``, fitted by REML, a contrast ``L beta`` has
variance ``f(psi) = L C(psi) L'`` with ``C = (X' V^-1 X)^-1``, ``V = sum_k s_k Z_k Z_k' + s_e I``
and ``psi`` the variance parameters. Satterthwaite's approximation (Kuznetsova, Brockhoff and
Christensen 2017, lmerTest's ``summary``) is::

    df = 2 f(psi)^2 / (g' A g),  g = d f / d psi,  A = (observed REML information of psi)^-1

Here ``g`` and the information are exact derivatives of the REML log-likelihood in the variance
parameterisation (lmerTest differentiates numerically in its Cholesky parameterisation; at the
REML optimum the two give the same df, since the df is invariant to the parameterisation):

- ``d C / d s_k = C X' V^-1 V_k V^-1 X C`` with ``V_k = Z_k Z_k'`` (``I`` for the residual);
- ``-d^2 l / d s_i d s_j = y' P V_i P V_j P y - tr(P V_i P V_j) / 2``,
  ``P = V^-1 - V^-1 X C X' V^-1``.

A variance estimated at 0 (on the boundary) is held there, as lmerTest's parameterisation does
(its derivative in the Cholesky factor is zero), so it does not enter ``g`` or ``A``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

# A variance below this share of the total is on the boundary (0).
BOUNDARY_SHARE = 1e-8
# Largest gradient of the REML log-likelihood (times the data's variance) at a converged fit.
GRADIENT_TOLERANCE = 1e-6
# Above this many observations the dense n x n computation is not attempted (memory ~ 8 n^2).
MAX_OBSERVATIONS = 6000


def indicator(codes: Sequence[object]) -> np.ndarray:
    """The 0/1 design matrix of a grouping factor: one column per distinct code."""
    _, inverse = np.unique(np.asarray(codes, dtype=str), return_inverse=True)
    matrix = np.zeros((len(inverse), int(inverse.max()) + 1 if len(inverse) else 0))
    matrix[np.arange(len(inverse)), inverse] = 1.0
    return matrix


def satterthwaite_df(
    y: np.ndarray,
    x: np.ndarray,
    groups: Mapping[str, np.ndarray],
    variances: Mapping[str, float],
    residual: float,
    contrasts: np.ndarray,
) -> np.ndarray:
    """Satterthwaite df of each row of ``contrasts`` (one ``L`` per row, over ``x``'s columns).

    Parameters
    ----------
    y : numpy.ndarray
        Responses, ``n``.
    x : numpy.ndarray
        Fixed-effects design, ``n x p``.
    groups : mapping
        Random-intercept name -> its indicator matrix ``Z_k`` (``n x q_k``, see :func:`indicator`).
    variances : mapping
        Random-intercept name -> its REML variance estimate.
    residual : float
        The residual variance estimate.
    contrasts : numpy.ndarray
        ``m x p``: each row a contrast ``L``.

    Returns
    -------
    numpy.ndarray
        ``m`` degrees of freedom (``inf`` where the contrast's variance does not depend on the
        variance parameters, NaN if the information matrix is singular).
    """
    y = np.asarray(y, dtype=float)
    x = np.asarray(x, dtype=float)
    n = len(y)
    if n > MAX_OBSERVATIONS:
        raise ValueError(f"{n} observations: more than {MAX_OBSERVATIONS} for the dense df")
    total = residual + sum(variances.values())
    active = [k for k in groups if variances[k] > BOUNDARY_SHARE * total]
    zz = {k: groups[k] @ groups[k].T for k in active}
    v = residual * np.eye(n) + sum((variances[k] * zz[k] for k in active), np.zeros((n, n)))
    v_inv = np.linalg.inv(v)
    vx = v_inv @ x
    c = np.linalg.inv(x.T @ vx)
    p = v_inv - vx @ c @ vx.T
    derivatives = [*(zz[k] for k in active), np.eye(n)]  # d V / d psi, the residual last
    p_y = p @ y
    p_d = [p @ d for d in derivatives]
    size = len(derivatives)
    information = np.empty((size, size))
    for i in range(size):
        for j in range(i, size):
            value = p_y @ derivatives[i] @ p_d[j] @ p_y - 0.5 * np.sum(p_d[i] * p_d[j].T)
            information[i, j] = information[j, i] = value
    try:
        a = np.linalg.inv(information)
    except np.linalg.LinAlgError:
        return np.full(len(contrasts), math.nan)
    result = []
    for contrast in np.atleast_2d(contrasts):
        lc = contrast @ c
        variance = float(lc @ contrast)
        w = vx @ lc  # V^-1 X C L'
        gradient = np.array([w @ d @ w for d in derivatives])
        denominator = float(gradient @ a @ gradient)
        result.append(2 * variance**2 / denominator if denominator > 0 else math.inf)
    return np.array(result)


@dataclass(frozen=True)
class RemlFit:
    """A REML fit of random intercepts: the variances (``residual`` last), the fixed effects
    ``beta`` with their covariance ``cov_beta``, the REML log-likelihood and whether the
    search ended at a (projected) gradient below tolerance."""

    variances: dict[str, float]
    residual: float
    beta: np.ndarray
    cov_beta: np.ndarray
    log_likelihood: float
    converged: bool


def _reml_parts(
    y: np.ndarray, x: np.ndarray, zz: Mapping[str, np.ndarray], psi: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """REML log-likelihood, its gradient and observed information in ``psi`` (group variances,
    then the residual), the fixed effects and their covariance."""
    n = len(y)
    names = list(zz)
    v = psi[-1] * np.eye(n) + sum((psi[i] * zz[k] for i, k in enumerate(names)), np.zeros((n, n)))
    v_inv = np.linalg.inv(v)
    vx = v_inv @ x
    information_x = x.T @ vx
    c = np.linalg.inv(information_x)
    beta = c @ (vx.T @ y)
    p = v_inv - vx @ c @ vx.T
    p_y = p @ y
    log_likelihood = -0.5 * (
        np.linalg.slogdet(v)[1] + np.linalg.slogdet(information_x)[1] + float(y @ p_y)
    )
    derivatives = [*(zz[k] for k in names), np.eye(n)]
    p_d = [p @ d for d in derivatives]
    gradient = np.array(
        [
            -0.5 * np.trace(pd_) + 0.5 * float(p_y @ d @ p_y)
            for pd_, d in zip(p_d, derivatives, strict=True)
        ]
    )
    size = len(derivatives)
    information = np.empty((size, size))
    for i in range(size):
        for j in range(i, size):
            value = p_y @ derivatives[i] @ p_d[j] @ p_y - 0.5 * np.sum(p_d[i] * p_d[j].T)
            information[i, j] = information[j, i] = value
    return float(log_likelihood), gradient, information, beta, c


def reml_fit(
    y: np.ndarray,
    x: np.ndarray,
    groups: Mapping[str, np.ndarray],
    start: Mapping[str, float],
    start_residual: float,
    *,
    max_steps: int = 50,
) -> RemlFit:
    """Maximise the REML likelihood of random intercepts from a starting point (statsmodels'
    estimate) by Newton steps on the exact gradient and information, variances held at 0 or
    above as lme4 does.

    statsmodels' ``MixedLM`` sometimes stops early and says it converged (a seeded item set
    ended 0.6 log-likelihood units below lme4's optimum); this polishes its estimate, so the
    model's numbers are lme4's. ``converged``: the projected gradient is below
    :data:`GRADIENT_TOLERANCE` (relative to the data's variance), or no step gains anything
    while it is below 1e3 times that (rounding stops the search).
    """
    y = np.asarray(y, dtype=float)
    x = np.asarray(x, dtype=float)
    if len(y) > MAX_OBSERVATIONS:
        raise ValueError(f"{len(y)} observations: more than {MAX_OBSERVATIONS} for the dense fit")
    names = list(groups)
    zz = {k: groups[k] @ groups[k].T for k in names}
    scale = max(float(np.var(y)), 1e-12)
    floor = np.array([0.0] * len(names) + [1e-10 * scale])
    psi = np.maximum([*(start[k] for k in names), start_residual], floor)
    value, gradient, information, beta, c = _reml_parts(y, x, zz, psi)
    converged = False
    for _ in range(max_steps):
        free = ~((psi <= floor) & (gradient < 0))  # a variance at 0 pushed below stays there
        if np.max(np.abs(gradient[free]), initial=0.0) * scale < GRADIENT_TOLERANCE:
            converged = True
            break
        step = np.zeros_like(psi)
        sub = information[np.ix_(free, free)]
        try:
            if np.any(np.linalg.eigvalsh(sub) <= 0):
                raise np.linalg.LinAlgError("not positive definite")
            step[free] = np.linalg.solve(sub, gradient[free])
        except np.linalg.LinAlgError:
            step[free] = gradient[free] * 1e-3 * scale**2  # a small ascent step instead
        for _ in range(12):  # halve until the likelihood does not fall
            candidate = np.maximum(psi + step, floor)
            parts = _reml_parts(y, x, zz, candidate)
            if parts[0] >= value - 1e-12:
                break
            step /= 2
        else:
            break
        gained = parts[0] - value
        psi = candidate
        value, gradient, information, beta, c = parts
        if gained < 1e-12:  # at the optimum to rounding: nothing left to gain
            free = ~((psi <= floor) & (gradient < 0))
            converged = (
                np.max(np.abs(gradient[free]), initial=0.0) * scale < 1e3 * GRADIENT_TOLERANCE
            )
            break
    return RemlFit(
        variances={k: float(psi[i]) for i, k in enumerate(names)},
        residual=float(psi[-1]),
        beta=beta,
        cov_beta=c,
        log_likelihood=value,
        converged=converged,
    )
