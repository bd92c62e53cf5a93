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

A raw estimate is a linear combination Σ_p w_p s_p² of the pair variances; for Gaussian errors
Cov(s_p², s_q²) ≈ (2/n)·Σ_k γ_pq(k)² (Bartlett), γ_pq the cross-covariance function of the pair
difference series, summed up to the autocorrelation cutoff found for each series' ν_eff
(risk.effective_dof). That gives each estimate its standard error SE (issue 25):

- a negative raw estimate within NEGATIVE_Z standard errors of zero is sampling noise (a good
  sensor's estimate is a small difference of large pair variances): reported as zero, "consistent
  with zero", no correlation warning;
- a significantly negative one rejects the hat's assumption of independent errors: the constrained
  solution is reported, every estimate is biased, the intervals are withheld, and the warning gives
  the least correlation that explains it (hat_bootstrap.correlation_bounds);
- the intervals are a studentized parametric bootstrap (hat_bootstrap), which keeps its coverage
  when one sensor is much better than the others, where χ² with Satterthwaite's ν did not.

Correlated errors that leave every raw estimate positive bias the estimates without any sign in the
data: the hat alone cannot detect them (``HatResult.limitations`` says so, always).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

import numpy as np

from . import hat_bootstrap
from .risk import effective_dof
from .units import SYMBOL, format_number, with_unit, wrap180

MIN_EPOCHS = 30
#: A negative raw estimate more than this many standard errors below zero rejects independence
#: (one-sided false-alarm rate 2.3 % for a sensor whose true σ is zero, less for any other).
NEGATIVE_Z = 2.0
#: The level of the correlation bound's interval: the test's own (a bound whose interval reached
#: zero would contradict the test that rejected independence).
CORRELATION_P = 0.95

#: Always true of the hat, whatever the data (hat.limitations in the JSON, the window, the protocol).
UNDETECTABLE = (
    "Correlated errors that leave every raw estimate positive cannot be detected from the hat alone: "
    "they bias the estimates up or down without any sign in the data (for three sensors, a's estimate "
    "is var(a) + cov(b, c) − cov(a, b) − cov(a, c)), and the intervals assume independent errors."
)
UNIDENTIFIED = (
    "Which pair of sensors is correlated, and by how much, cannot be told from the hat: N sensors give "
    "N(N−1)/2 pair variances for N(N+1)/2 unknown variances and covariances. The bounds given assume "
    "one pair alone is correlated."
)


class HatError(ValueError):
    """The hat cannot be computed (fewer than three sensors, too few common epochs)."""


@dataclass(frozen=True)
class HatSensor:
    name: str
    variance: float  # the estimate reported (raw, zero, or constrained), >= 0
    sigma: float
    ci: tuple[float, float] | None  # of σ, at P; None: withheld (independence rejected)
    variance_ci: tuple[float, float] | None
    raw_variance: float  # the unconstrained (Grubbs / classic) estimate; may be negative
    negative: bool  # the raw estimate is negative (significantly or not)
    nu: float  # Satterthwaite's ν of the raw estimate (2·σ̂⁴/SE²), for information
    se: float = 0.0  # standard error of the raw estimate, from the pair variances' covariance
    negative_significant: bool = False  # more than NEGATIVE_Z standard errors below zero

    @property
    def z(self) -> float:
        """The raw estimate in standard errors."""
        return self.raw_variance / self.se if self.se > 0 else 0.0

    @property
    def state(self) -> str:
        if self.negative_significant:
            return "significantly negative: errors correlated"
        if self.negative:
            return "consistent with zero (sampling noise)"
        return ""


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
    limitations: tuple[str, ...] = ()
    interval_method: str = ""
    correlations: tuple[dict[str, Any], ...] = ()  # single-pair least correlations, when rejected

    @property
    def independence_rejected(self) -> bool:
        return any(s.negative_significant for s in self.sensors)

    def sensor(self, name: str) -> HatSensor:
        return next(s for s in self.sensors if s.name == name)

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "unit": self.unit,
            "p": self.p,
            "n": self.n,
            "independence_rejected": self.independence_rejected,
            "negative_z": NEGATIVE_Z,
            "interval_method": self.interval_method,
            "sensors": [
                {
                    "name": s.name,
                    "variance": s.variance,
                    "sigma": s.sigma,
                    "ci": list(s.ci) if s.ci is not None else None,
                    "variance_ci": list(s.variance_ci) if s.variance_ci is not None else None,
                    "raw_variance": s.raw_variance,
                    "raw_se": s.se,
                    "raw_z": s.z,
                    "negative": s.negative,
                    "negative_significant": s.negative_significant,
                    "nu": s.nu,
                }
                for s in self.sensors
            ],
            "pairs": [{"a": q.a, "b": q.b, "n": q.n, "variance": q.variance, "nu": q.nu} for q in self.pairs],
            "covariance": [list(r) for r in self.covariance],
            "correlations": [dict(c) for c in self.correlations],
            "assumption_c": self.assumption_c,
            "limitations": list(self.limitations),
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
    if k_max <= DIRECT_LAGS:
        return _lagged_squares_direct(d, lags)
    from scipy.fft import next_fast_len

    nfft = next_fast_len(nb + k_max + 1, real=True)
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


#: Up to this many lags the cross-covariances are summed directly (one matrix product per lag):
#: white errors need one, and an FFT of 4.32 M epochs costs seconds.
DIRECT_LAGS = 64


def _lagged_squares_direct(d: np.ndarray, lags: list[int]) -> np.ndarray:
    """As _lagged_squares, by products: G_k[p, q] = (1/n)·Σ_i d_p(i)·d_q(i + k); lag −k is G_k[q, p]."""
    nb, m = d.shape
    k_pq = np.maximum.outer(np.asarray(lags), np.asarray(lags)) if lags else np.zeros((m, m), dtype=int)
    g0 = d.T @ d / nb
    out = g0 * g0
    for k in range(1, int(k_pq.max()) + 1 if k_pq.size else 1):
        if k >= nb:
            break
        gk = d[: nb - k].T @ d[k:] / nb
        out += np.where(k <= k_pq, gk * gk + gk.T * gk.T, 0.0)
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
    replicas: int = hat_bootstrap.REPLICAS,
) -> HatResult:
    """Each sensor's error variance and σ from the headings of N >= 3 sensors on common epochs.

    ``blocks``: arrays of shape (epochs, N), headings in degrees (columns in the order of
    ``names``); ``scale``: result units per degree. ``reference`` and ``reference_max``: the RS and
    its norm σ_ref,max (in the result unit) for the check of the method's assumption (c);
    ``replicas``: of the intervals' bootstrap (fewer only to make simulations of the hat cheaper).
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
    se = np.sqrt(np.maximum(var_raw, 0.0))
    negative = raw < 0
    significant = raw < -NEGATIVE_Z * se
    rejected = bool(significant.any())
    limitations = [UNDETECTABLE]
    if rejected:
        r = constrained_hat(_difference_covariance(n_sensors, pairs, s2))
        reported = np.maximum(np.diag(r), 0.0)
        method = "constrained N-cornered hat (Tavella & Premoli)"
    else:
        # an estimate within NEGATIVE_Z SE below zero is sampling noise: zero, the boundary
        reported = np.maximum(raw, 0.0)
        r = np.diag(reported)
        method = "three-cornered hat (Grubbs)" if n_sensors == 3 else "N-cornered hat (classic)"
    interval_method = ""
    cis: list[tuple[float, float] | None] = [None] * n_sensors
    if not rejected:
        pivot = hat_bootstrap.pivot_quantiles(reported, w, pairs, float(np.min(nu)), p, replicas)
        cis = [(float(lo), float(hi)) for lo, hi in hat_bootstrap.variance_intervals(raw, se, pivot)]
        interval_method = hat_bootstrap.describe(pivot)
    max_nu = float(np.max(nu))
    sensors = []
    for i, name in enumerate(names):
        v, sd = float(reported[i]), float(se[i])
        nu_i = min(max(2.0 * v * v / (sd * sd), 1.0), max(max_nu, 1.0)) if v > 0 and sd > 0 else 0.0
        vci = cis[i]
        sensors.append(
            HatSensor(
                name=name,
                variance=v,
                sigma=math.sqrt(v),
                ci=(math.sqrt(vci[0]), math.sqrt(vci[1])) if vci is not None else None,
                variance_ci=vci,
                raw_variance=float(raw[i]),
                negative=bool(negative[i]),
                nu=nu_i,
                se=sd,
                negative_significant=bool(significant[i]),
            )
        )

    def sq(x: float) -> str:
        return _q(x, unit, 2)

    def lin(x: float) -> str:
        return _q(x, unit)

    correlations: list[dict[str, Any]] = []
    for i in np.flatnonzero(significant).tolist():
        bounds = hat_bootstrap.correlation_bounds(i, s2, cov_s2, w, CORRELATION_P)
        for j, est, lo, hi in bounds:
            correlations.append(
                {
                    "sensor": names[i],
                    "with": names[j],
                    "rho_min": est,
                    "interval": [lo, hi],
                    "p": CORRELATION_P,
                }
            )
        told = [
            f"with {names[j]}'s alone, ρ ≥ {est:.2f} [{lo:.2f}, {hi:.2f}]"
            for j, est, lo, hi in bounds
            if est < 1.0
        ]
        warnings.append(
            f"{names[i]}: the raw estimate of its error variance is negative, {sq(raw[i])}, "
            f"{-raw[i] / se[i]:.1f} standard errors below zero: more than sampling noise. A variance "
            "cannot be negative: the errors of some sensors are correlated (for example two GNSS-aided "
            "INS share the GNSS errors), which the hat assumes they are not. "
            + (
                f"If {names[i]}'s errors are correlated with one other sensor's, the correlation coefficient "
                "is at least (interval of that bound at P = "
                f"{CORRELATION_P:g}): " + "; or ".join(told) + ". The hat cannot tell which pair. "
                if told
                else "No single pair of sensors explains it. "
            )
            + f"Reported instead: the constrained estimate ({sq(reported[i])}). Every "
            "sensor's estimate in this set is biased by the correlation: the intervals are withheld."
        )
    for i in np.flatnonzero(negative & ~significant).tolist():
        warnings.append(
            f"{names[i]}: the raw estimate of its error variance is negative ({sq(raw[i])}, "
            f"{-raw[i] / se[i] if se[i] > 0 else 0.0:.1f} standard errors below zero): consistent with "
            "zero (sampling noise; a sensor much better than the others has an estimate much smaller "
            "than its standard error). Reported as 0, with its interval."
        )
    if rejected:
        flagged = ", ".join(names[i] for i in np.flatnonzero(significant).tolist())
        limitations.append(
            f"Independence is rejected (significantly negative raw estimate of {flagged}): every "
            "estimate is biased by the correlation, the intervals are withheld, and no σ̂ may be used "
            "as a known σ_ref."
        )
        limitations.append(UNIDENTIFIED)
    check = None
    if reference is not None and reference in names:
        rs = sensors[names.index(reference)]
        check = {"sensor": reference, "sigma": rs.sigma, "sigma_ref_max": reference_max, "ok": None}
        if rejected:
            check["reason"] = (
                "independence of the errors is rejected: every σ̂ of the hat is biased, the RS's too"
            )
            warnings.append(
                f"assumption (c) of the method (σ_ref ≈ σ_ref,max) cannot be checked by the hat: "
                f"independence of the errors is rejected, so the RS {reference}'s σ̂ = "
                f"{lin(rs.sigma)} is biased"
            )
        elif reference_max is not None:
            check["ok"] = bool(rs.sigma <= reference_max)
            if rs.sigma > reference_max:
                sure = rs.ci is not None and rs.ci[0] > reference_max
                warnings.append(
                    f"assumption (c) of the method (σ_ref ≈ σ_ref,max) is in doubt: the hat estimates the "
                    f"RS {reference} at σ = {lin(rs.sigma)}, larger than σ_ref,max = "
                    f"{lin(reference_max)}"
                    + (" (its whole interval is above)" if sure else " (within its confidence interval)")
                    + "; the verdicts take σ_ref,max as the RS's accuracy."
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
        limitations=tuple(limitations),
        interval_method=interval_method,
        correlations=tuple(correlations),
    )


def _q(v: float, unit: str, power: int = 1) -> str:
    """A value in a warning for people: 4 digits, U+2212 minus, the unit's symbol (°², never deg²)."""
    text = format_number(v, 4)
    return with_unit(text, unit, power) if unit in SYMBOL else f"{text} {unit}{'²' if power == 2 else ''}"
