"""Error variance of each of N >= 3 heading sensors without a perfect reference: the N-cornered hat.

Input: the headings of N sensors on common epochs (one or more blocks, e.g. runs). The pairwise
differences d_ab = wrap180(h_a - h_b) have variances s_ab² = σ_a² + σ_b² - 2·cov(e_a, e_b). With
uncorrelated errors the N(N-1)/2 equations give each σ_i² (Grubbs' three-cornered hat for N = 3:
σ_a² = (s_ab² + s_ac² - s_bc²)/2; for N > 3 the classic N-cornered hat
σ_i² = (Σ_j≠i s_ij² - Σ_pairs s²/(N-1))/(N-2)). Correlated errors bias every estimate
(σ̂_a² = σ_a² + cov(b, c) - cov(a, b) - cov(a, c) for N = 3) and can make one negative: such a raw
estimate is flagged and explained, never turned into NaN or a square root of a negative number.

The constrained N-cornered hat (Tavella & Premoli 1994) finds the covariance matrix R of the
sensors' errors that reproduces the observed covariance S of the differences against sensor N,
is positive semi-definite, and has the smallest off-diagonal terms; it is solved with
scipy.optimize (SLSQP) and is what is reported when a raw estimate is negative or N > 3.

Confidence intervals: each estimate is a linear combination Σ_p w_p s_p² of the pair variances;
for Gaussian errors Cov(s_p², s_q²) ≈ (2/n)·Σ_k γ_pq(k)² (Bartlett), γ_pq the cross-covariance
function of the pair difference series, summed up to the autocorrelation cutoff found for each
series' ν_eff (risk.effective_dof): 2·C_pq²/n for white errors, more for errors correlated in
time. Satterthwaite's ν = 2·σ̂⁴/Var(σ̂²) then gives a χ²_ν interval (the plain χ²_(n-1) one for
white errors); a zero estimate, or one from a negative raw estimate, gets [0, a normal upper bound].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

import numpy as np

from .kfactor import normal_quantile_two_sided
from .risk import effective_dof, variance_interval
from .units import SYMBOL, format_number, with_unit, wrap180

MIN_EPOCHS = 30


class HatError(ValueError):
    """The hat cannot be computed (fewer than three sensors, too few common epochs)."""


@dataclass(frozen=True)
class HatSensor:
    name: str
    variance: float  # the estimate reported (raw, or constrained), >= 0
    sigma: float
    ci: tuple[float, float]  # of σ, at P
    variance_ci: tuple[float, float]
    raw_variance: float  # the unconstrained (Grubbs / classic) estimate; may be negative
    negative: bool  # the raw estimate is negative: errors correlated
    nu: float  # Satterthwaite degrees of freedom of the estimate


@dataclass(frozen=True)
class HatPair:
    a: str
    b: str
    n: int
    variance: float  # of the wrapped differences a - b (about each block's mean, pooled)
    nu: float  # Bartlett ν_eff of that variance, summed over the blocks


@dataclass(frozen=True)
class HatResult:
    method: str
    unit: str
    p: float
    n: int
    sensors: tuple[HatSensor, ...]
    pairs: tuple[HatPair, ...]
    covariance: tuple[tuple[float, ...], ...]  # R of the constrained solution (or diagonal raw)
    warnings: tuple[str, ...] = ()
    assumption_c: dict[str, Any] | None = field(default=None)

    def sensor(self, name: str) -> HatSensor:
        return next(s for s in self.sensors if s.name == name)

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "unit": self.unit,
            "p": self.p,
            "n": self.n,
            "sensors": [
                {
                    "name": s.name,
                    "variance": s.variance,
                    "sigma": s.sigma,
                    "ci": list(s.ci),
                    "variance_ci": list(s.variance_ci),
                    "raw_variance": s.raw_variance,
                    "negative": s.negative,
                    "nu": s.nu,
                }
                for s in self.sensors
            ],
            "pairs": [{"a": q.a, "b": q.b, "n": q.n, "variance": q.variance, "nu": q.nu} for q in self.pairs],
            "covariance": [list(r) for r in self.covariance],
            "assumption_c": self.assumption_c,
            "warnings": list(self.warnings),
        }


def pair_statistics(
    blocks: list[np.ndarray], scale: float = 1.0
) -> tuple[list[tuple[int, int]], np.ndarray, np.ndarray, int, np.ndarray]:
    """(pairs, C, ν, n, V): the pooled covariance matrix C of the wrapped pair differences (each
    block about its own mean), each pair's Bartlett ν_eff summed over blocks, the number of epochs,
    and V[p, q] ≈ Cov(s_p², s_q²) = Σ_blocks 2·n_b/N²·Σ_|k|<=K γ_pq(k)² (Bartlett's formula for the
    covariance of two sample variances; γ_pq the blocks' cross-covariance functions, K the larger
    of the two series' autocorrelation cutoffs)."""
    n_sensors = blocks[0].shape[1]
    pairs = list(combinations(range(n_sensors), 2))
    m = len(pairs)
    scatter = np.zeros((m, m))
    dof = 0
    nu = np.zeros(m)
    n = 0
    lag_sums = []
    for h in blocks:
        nb = h.shape[0]
        if nb < 2:
            continue
        d = np.column_stack([wrap180(h[:, a] - h[:, b]) for a, b in pairs]) * scale
        d -= d.mean(axis=0)
        scatter += d.T @ d
        dof += nb - 1
        n += nb
        lags = []
        for k in range(m):
            e = effective_dof(d[:, k], 0.0)
            nu[k] += e.nu
            lags.append(e.lags)
        lag_sums.append((nb, _lagged_squares(d, lags)))
    if dof < 1:
        raise HatError("fewer than two common epochs")
    v = sum(2.0 * nb * g for nb, g in lag_sums) / float(n) ** 2
    return pairs, scatter / dof, nu, n, v


def _lagged_squares(d: np.ndarray, lags: list[int]) -> np.ndarray:
    """G[p, q] = Σ_{|k| <= K_pq} γ_pq(k)², γ_pq(k) = (1/n)·Σ_i d_p(i)·d_q(i + k), by FFT."""
    nb, m = d.shape
    k_max = max(lags) if lags else 0
    nfft = 1 << int(np.ceil(np.log2(nb + k_max + 1)))
    f = np.fft.rfft(d, nfft, axis=0)
    out = np.empty((m, m))
    for p in range(m):
        for q in range(p, m):
            cc = np.fft.irfft(np.conj(f[:, p]) * f[:, q], nfft) / nb
            k = max(lags[p], lags[q])
            g = (
                float(cc[0] ** 2 + np.sum(cc[1 : k + 1] ** 2) + np.sum(cc[nfft - k :] ** 2))
                if k
                else cc[0] ** 2
            )
            out[p, q] = out[q, p] = g
    return out


def raw_weights(n_sensors: int, pairs: list[tuple[int, int]]) -> np.ndarray:
    """W[i, p]: σ̂_i² = Σ_p W[i, p]·s_p² (Grubbs for N = 3, the classic N-cornered hat for N > 3)."""
    w = np.empty((n_sensors, len(pairs)))
    for i in range(n_sensors):
        for k, (a, b) in enumerate(pairs):
            w[i, k] = ((1.0 if i in (a, b) else 0.0) - 1.0 / (n_sensors - 1)) / (n_sensors - 2)
    return w


def _difference_covariance(n_sensors: int, pairs: list[tuple[int, int]], s2: np.ndarray) -> np.ndarray:
    """S[i, j] = Cov(d_iN, d_jN) for i, j < N (sensor N the last), from the pair variances."""
    var = {}
    for (a, b), v in zip(pairs, s2, strict=True):
        var[(a, b)] = var[(b, a)] = float(v)
    last = n_sensors - 1
    s = np.empty((last, last))
    for i in range(last):
        for j in range(last):
            s[i, j] = var[(i, last)] if i == j else 0.5 * (var[(i, last)] + var[(j, last)] - var[(i, j)])
    return s


def _full_r(s: np.ndarray, r: np.ndarray) -> np.ndarray:
    """R of the free parameters r = (r_1N, ..., r_(N-1)N, r_NN) that reproduces S."""
    v, c = r[:-1], r[-1]
    m = s.shape[0]
    out = np.empty((m + 1, m + 1))
    out[:m, :m] = s - c + v[:, None] + v[None, :]
    out[:m, m] = out[m, :m] = v
    out[m, m] = c
    return out


def constrained_hat(s: np.ndarray) -> np.ndarray:
    """Tavella & Premoli's constrained N-cornered hat: the positive semi-definite R with the
    smallest Σ_{i<j} R_ij² whose differences against sensor N have the covariance S."""
    from scipy.optimize import minimize

    m = s.shape[0]
    det = float(np.linalg.det(s))
    if not det > 0:
        raise HatError("the differences' covariance matrix is singular: two sensors give the same data")
    k = det ** (1.0 / m)
    sn = s / k  # normalised: the optimiser works on numbers near 1
    s_inv = np.linalg.inv(sn)
    u = np.ones(m)

    def objective(r: np.ndarray) -> float:
        full = _full_r(sn, r)
        return float(np.sum(np.triu(full, 1) ** 2))

    def margin(r: np.ndarray) -> float:
        w = r[:-1] - r[-1] * u
        return float(r[-1] - w @ s_inv @ w)

    r0 = np.concatenate((np.zeros(m), [1.0 / (2.0 * float(u @ s_inv @ u))]))
    res = minimize(
        objective,
        r0,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": margin}],
        options={"ftol": 1e-14, "maxiter": 500},
    )
    r = res.x if margin(res.x) >= -1e-9 else r0
    full = _full_r(sn, r) * k
    # the boundary of the constraint is a singular R: a diagonal term may come out at -1e-17
    return 0.5 * (full + full.T)


def n_cornered_hat(
    names: list[str],
    blocks: list[np.ndarray],
    *,
    p: float,
    unit: str = "deg",
    scale: float = 1.0,
    reference: str | None = None,
    reference_max: float | None = None,
) -> HatResult:
    """Each sensor's error variance and σ from the headings of N >= 3 sensors on common epochs.

    ``blocks``: arrays of shape (epochs, N), headings in degrees (columns in the order of
    ``names``); ``scale``: result units per degree. ``reference`` and ``reference_max``: the RS and
    its norm σ_ref,max (in the result unit) for the check of the method's assumption (c).
    """
    n_sensors = len(names)
    if n_sensors < 3:
        raise HatError(f"the N-cornered hat needs at least three sensors, got {n_sensors}")
    blocks = [np.asarray(b, dtype=np.float64) for b in blocks if len(b)]
    if not blocks:
        raise HatError("no common epochs")
    pairs, cov, nu, n, cov_s2 = pair_statistics(blocks, scale)
    warnings: list[str] = []
    if n < MIN_EPOCHS:
        warnings.append(f"only {n} common epochs, fewer than {MIN_EPOCHS}: the estimates are very uncertain")
    s2 = np.diag(cov).copy()
    w = raw_weights(n_sensors, pairs)
    raw = w @ s2
    # Var(σ̂_i²) = Σ_pq w_p w_q · Cov(s_p², s_q²)
    var_raw = np.einsum("ip,pq,iq->i", w, cov_s2, w)
    negative = raw < 0
    use_constrained = bool(negative.any()) or n_sensors > 3
    if use_constrained:
        r = constrained_hat(_difference_covariance(n_sensors, pairs, s2))
        reported = np.maximum(np.diag(r), 0.0)
        method = "constrained N-cornered hat (Tavella & Premoli)"
    else:
        r = np.diag(raw)
        reported = raw.copy()
        method = "three-cornered hat (Grubbs)"
    z = normal_quantile_two_sided(p)
    max_nu = float(np.max(nu))
    sensors = []
    for i, name in enumerate(names):
        v, sd = float(reported[i]), math.sqrt(max(float(var_raw[i]), 0.0))
        if v > 0 and sd > 0 and not negative[i]:
            # at least one degree of freedom: below, the χ² quantile of the upper bound underflows
            nu_i = min(max(2.0 * v * v / (sd * sd), 1.0), max(max_nu, 1.0))
            lo, hi = variance_interval(v, nu_i, p)
        else:
            nu_i = 0.0
            # zero or from a negative raw estimate: no χ² shape to speak of, a normal upper bound
            lo, hi = 0.0, max(v, float(raw[i]) + z * sd)
        sensors.append(
            HatSensor(
                name=name,
                variance=v,
                sigma=math.sqrt(v),
                ci=(math.sqrt(lo), math.sqrt(hi)),
                variance_ci=(lo, hi),
                raw_variance=float(raw[i]),
                negative=bool(negative[i]),
                nu=nu_i,
            )
        )
    for i in np.flatnonzero(negative).tolist():
        corr = _strongest_correlation(names, r)
        warnings.append(
            f"{names[i]}: the three-cornered hat's raw estimate of its error variance is negative "
            f"({_q(raw[i], unit, 2)}). A variance cannot be negative: the errors of some sensors are "
            "correlated (for example two GNSS-aided INS share the GNSS errors), which the hat assumes "
            f"they are not. Reported instead: the constrained estimate ({_q(reported[i], unit, 2)})"
            + (f"; its strongest correlation is {corr}" if corr else "")
            + ". Every sensor's estimate in this set is biased by the correlation."
        )
    check = None
    if reference is not None and reference in names:
        rs = sensors[names.index(reference)]
        check = {"sensor": reference, "sigma": rs.sigma, "sigma_ref_max": reference_max, "ok": None}
        if reference_max is not None:
            check["ok"] = bool(rs.sigma <= reference_max)
            if rs.sigma > reference_max:
                sure = rs.ci[0] > reference_max
                warnings.append(
                    f"assumption (c) of the method (σ_ref ≈ σ_ref,max) is in doubt: the hat estimates the "
                    f"RS {reference} at σ = {_q(rs.sigma, unit)}, larger than σ_ref,max = "
                    f"{_q(reference_max, unit)}"
                    + (" (its whole interval is above)" if sure else " (within its confidence interval)")
                    + "; the verdicts take σ_ref,max as the RS's accuracy."
                )
            if rs.negative:
                warnings.append(
                    f"the RS {reference}'s raw estimate is negative: its σ is not reliable enough to check "
                    "assumption (c)"
                )
    return HatResult(
        method=method,
        unit=unit,
        p=p,
        n=n,
        sensors=tuple(sensors),
        pairs=tuple(
            HatPair(names[a], names[b], n, float(s2[k]), float(nu[k])) for k, (a, b) in enumerate(pairs)
        ),
        covariance=tuple(tuple(float(x) for x in row) for row in r),
        warnings=tuple(warnings),
        assumption_c=check,
    )


def _strongest_correlation(names: list[str], r: np.ndarray) -> str:
    d = np.sqrt(np.maximum(np.diag(r), 0.0))
    best, where = 0.0, ""
    for i, j in combinations(range(len(names)), 2):
        if d[i] > 0 and d[j] > 0:
            rho = r[i, j] / (d[i] * d[j])
            if abs(rho) > abs(best):
                best, where = float(rho), f"{names[i]}–{names[j]} (ρ = {rho:.2f})"
    return where if abs(best) > 0.05 else ""


def _q(v: float, unit: str, power: int = 1) -> str:
    """A value in a warning for people: 4 digits, U+2212 minus, the unit's symbol (°², never deg²)."""
    text = format_number(v, 4)
    return with_unit(text, unit, power) if unit in SYMBOL else f"{text} {unit}{'²' if power == 2 else ''}"
