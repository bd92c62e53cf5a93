"""Confidence intervals of the N-cornered hat that keep their coverage when one sensor is much
better than the others (issue 25), and the size of the correlation a significant negative estimate
implies.

Why not χ² with Satterthwaite's ν: the raw estimate of a good sensor is a difference of large pair
variances (σ̂_a² = (s_ab² + s_ac² − s_bc²)/2), so its standard error is set by the *other*
sensors (≈ σ_b·σ_c/√n), not by σ_a. A χ² interval scales with the estimate itself and its ν is
computed from it: a replica whose estimate comes out high gets a high ν and a lower bound above the
truth. At 1:10:12 and n = 5 000 the 90 % interval held the truth in 72 % of replicas, always missing
on the same side.

Instead: a studentized parametric bootstrap (bootstrap-t). Under the hat's own model (independent
Gaussian errors with the estimated variances, zero for an estimate that came out negative) the
sample covariance matrix of the N sensors' errors over ν degrees of freedom is Wishart; it is
drawn directly (Bartlett's decomposition, numpy, vectorised, seeded), so a replica costs O(N²)
whatever the number of epochs: a 12 h, 100 Hz trial costs what a 10 min one does. Each replica
gives the pair variances, the raw estimates and their standard errors (Bartlett's formula for white
errors) exactly as the data do; t* = (σ̂*² − σ²)/SE* is close to pivotal, and its quantiles, scaled
by the data's own SE (from the pair variances' covariance, which includes the autocorrelation),
give the interval of each σ². ν is the smallest of the pairs' ν_eff: errors correlated in time
widen the interval through SE and skew it through ν.

The bootstrap is of the estimates, not of the verdict: the verdicts never use the hat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Replicas of the bootstrap: at P = 0.997 each tail still holds 30 of them.
REPLICAS = 20_000
SEED = 20250125


@dataclass(frozen=True)
class Pivot:
    lower: np.ndarray  # (N,) quantile of t* at (1 − P)/2
    upper: np.ndarray  # (N,) quantile of t* at (1 + P)/2
    replicas: int
    nu: float


def _pair_matrix(n_sensors: int, pairs: list[tuple[int, int]]) -> np.ndarray:
    """T[p, i]: d_p = T[p] · e (+1 for the pair's first sensor, −1 for its second)."""
    t = np.zeros((len(pairs), n_sensors))
    for k, (a, b) in enumerate(pairs):
        t[k, a], t[k, b] = 1.0, -1.0
    return t


def wishart_covariances(
    variances: np.ndarray, nu: float, replicas: int, rng: np.random.Generator
) -> np.ndarray:
    """(replicas, N, N) sample covariance matrices of N independent Gaussian errors with these
    variances over ν degrees of freedom: Wishart(ν, diag σ²)/ν by Bartlett's decomposition
    (A lower triangular, A_ii² ~ χ²_(ν−i), A_ij ~ N(0, 1) below the diagonal; S = D·A·Aᵀ·D/ν)."""
    n = variances.size
    a = np.zeros((replicas, n, n))
    rows, cols = np.tril_indices(n, -1)
    a[:, rows, cols] = rng.standard_normal((replicas, rows.size))
    for i in range(n):
        a[:, i, i] = np.sqrt(rng.chisquare(nu - i, replicas))
    d = np.sqrt(np.maximum(variances, 0.0))
    da = d[None, :, None] * a
    return da @ np.swapaxes(da, 1, 2) / nu


def pivot_quantiles(
    fitted: np.ndarray,
    weights: np.ndarray,
    pairs: list[tuple[int, int]],
    nu: float,
    p: float,
    replicas: int = REPLICAS,
    seed: int = SEED,
) -> Pivot:
    """Quantiles of t* = (σ̂*² − σ²)/SE* per sensor, under independent errors with ``fitted``."""
    n_sensors = fitted.size
    nu = max(float(nu), float(n_sensors))  # Bartlett's decomposition needs ν > N − 1
    rng = np.random.default_rng(seed)
    s = wishart_covariances(fitted, nu, replicas, rng)
    t = _pair_matrix(n_sensors, pairs)
    c = t[None] @ s @ t.T[None]  # (R, m, m): covariances of the pair differences
    s2 = np.diagonal(c, axis1=1, axis2=2)
    raw = s2 @ weights.T  # (R, N)
    v = 2.0 * c * c / nu  # Cov(s_p², s_q²) for white errors
    se = np.sqrt(np.maximum(np.einsum("ip,rpq,iq->ri", weights, v, weights), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        tstat = (raw - fitted[None, :]) / se
    tstat = np.where(se > 0, tstat, 0.0)
    lo, hi = np.quantile(tstat, [(1.0 - p) / 2.0, (1.0 + p) / 2.0], axis=0)
    return Pivot(lower=lo, upper=hi, replicas=replicas, nu=nu)


def variance_intervals(raw: np.ndarray, se: np.ndarray, pivot: Pivot) -> np.ndarray:
    """(N, 2) intervals of each σ² at P: [σ̂² − t_hi·SE, σ̂² − t_lo·SE], cut at zero below."""
    lo = np.maximum(raw - pivot.upper * se, 0.0)
    hi = np.maximum(raw - pivot.lower * se, 0.0)
    return np.column_stack([lo, hi])


def single_pair_bound(raw_a: np.ndarray, raw_b: np.ndarray, n_sensors: int) -> np.ndarray:
    """The least correlation coefficient of the errors of a and b that makes a's raw estimate come
    out at raw_a < 0 when that pair alone is correlated.

    A covariance c of a and b alone lowers both raw estimates by κ·c, κ = 2/(N − 1) (Grubbs: by c),
    so σ_a² = raw_a + κc, σ_b² = raw_b + κc and ρ = c/√((raw_a + κc)(raw_b + κc)); its least value
    over c is ((N − 1)/2)·2√(|raw_a|·raw_b)/(|raw_a| + raw_b). Zero where raw_a ≥ 0 (nothing to
    explain); 1 where raw_b ≤ 0 or the bound exceeds 1 (no single pair explains it)."""
    ra, rb = np.asarray(raw_a, dtype=float), np.asarray(raw_b, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = 2.0 * np.sqrt(np.abs(ra) * np.maximum(rb, 0.0)) / (np.abs(ra) + rb)
    rho = np.where(rb > 0, np.minimum((n_sensors - 1) / 2.0 * g, 1.0), 1.0)
    return np.where(ra < 0, rho, 0.0)


def correlation_bounds(
    i: int,
    s2: np.ndarray,
    cov_s2: np.ndarray,
    weights: np.ndarray,
    p: float,
    replicas: int = 4_000,
    seed: int = SEED,
) -> list[tuple[int, float, float, float]]:
    """For sensor i (raw estimate significantly negative) and each other sensor j: (j, bound,
    low, high), the single-pair least correlation and its interval at P from a parametric bootstrap
    of the pair variances (Gaussian with their covariance from Bartlett's formula)."""
    n_sensors = weights.shape[0]
    rng = np.random.default_rng(seed)
    w_eig, q = np.linalg.eigh(0.5 * (cov_s2 + cov_s2.T))
    root = q * np.sqrt(np.maximum(w_eig, 0.0))
    draws = s2[None, :] + rng.standard_normal((replicas, s2.size)) @ root.T
    raw = weights @ s2
    raw_star = draws @ weights.T
    out = []
    for j in range(n_sensors):
        if j == i:
            continue
        est = float(single_pair_bound(raw[i], raw[j], n_sensors))
        star = single_pair_bound(raw_star[:, i], raw_star[:, j], n_sensors)
        lo, hi = np.quantile(star, [(1.0 - p) / 2.0, (1.0 + p) / 2.0])
        out.append((j, est, float(lo), float(hi)))
    return out


def describe(pivot: Pivot) -> str:
    nu = "∞" if not math.isfinite(pivot.nu) else f"{pivot.nu:.4g}"
    return (
        f"studentized parametric bootstrap ({pivot.replicas} replicas of the hat under independent "
        f"Gaussian errors with the estimated σ, Wishart with ν = {nu}, seeded)"
    )


__all__ = [
    "REPLICAS",
    "Pivot",
    "correlation_bounds",
    "describe",
    "pivot_quantiles",
    "single_pair_bound",
    "variance_intervals",
    "wishart_covariances",
]
