"""The exact mean and degrees of freedom of D̃x as a quadratic form (issue 24, item 1).

D̃x = x'Ax/(n − 1), equation (4), where A = I − QQ' removes what the preprocessing fitted: the
run's mean (every variant: (4) is about x̄; the variant moves only criterion (6)'s center) and, with
a drift removal, the drift's own columns (a polynomial of degree 1–3, or the Jacobian of
a + b·exp(−t/τ) at the fit). Q is an orthonormal basis of those p columns. For a stationary
Gaussian x with covariance Σ = D_x·R, R the Toeplitz matrix of ρ_0..ρ_K (zero beyond K),

    E[D̃x] = D_x·tr(AR)/(n − 1),      ν = 2·E[D̃x]²/Var(D̃x) = tr(AR)²/tr((AR)²),

and, with A = I − QQ',

    tr(AR)     = n − tr(Q'RQ),
    tr((AR)²)  = tr(R²) − 2·tr(Q'R²Q) + tr((Q'RQ)²),   tr(R²) = n + 2·Σ_k (n − k)·ρ_k².

RQ is a convolution of each column with the kernel ρ_K..ρ_1, 1, ρ_1..ρ_K (FFT, overlap-add);
for the mean alone it has a closed form and everything is O(K). No n × n matrix is ever built.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["bias_and_nu", "drift_basis", "moments", "moments_mean"]


def moments_mean(rho: np.ndarray, n: int) -> tuple[float, float]:
    """(tr(AR), tr((AR)²)) for A = I − 11'/n, in O(K) (O(n) when n ≤ 2K)."""
    rho = np.asarray(rho, dtype=np.float64)
    k = min(rho.size - 1, n - 1)
    r = rho[1 : k + 1]
    lags = np.arange(1, k + 1, dtype=np.float64)
    tr_r2 = n + 2.0 * float(np.sum((n - lags) * r * r))
    one_r_one = n + 2.0 * float(np.sum((n - lags) * r))
    cs = np.concatenate(([0.0], np.cumsum(r)))  # cs[j] = ρ_1 + .. + ρ_j
    if n > 2 * k:
        # (R1)_i = 1 + cs[min(i, K)] + cs[min(n − 1 − i, K)]: constant 1 + 2·cs[K] inside,
        # the same K edge values at either end
        edge = 1.0 + cs[:k] + cs[k]
        r1_sq = (n - 2 * k) * (1.0 + 2.0 * cs[k]) ** 2 + 2.0 * float(np.sum(edge * edge))
    else:
        i = np.arange(n)
        r1 = 1.0 + cs[np.minimum(i, k)] + cs[np.minimum(n - 1 - i, k)]
        r1_sq = float(np.sum(r1 * r1))
    qrq = one_r_one / n
    return n - qrq, tr_r2 - 2.0 * r1_sq / n + qrq * qrq


def _apply_r(rho: np.ndarray, q: np.ndarray) -> np.ndarray:
    """R·q_a for each row q_a of q (p × n), R the Toeplitz matrix of ρ_0..ρ_K: one convolution each."""
    from scipy.signal import oaconvolve

    n = q.shape[1]
    k = min(rho.size - 1, n - 1)
    if k == 0:
        return q * rho[0]
    kernel = np.concatenate((rho[1 : k + 1][::-1], rho[: k + 1]))
    full = oaconvolve(q, kernel[None, :], mode="full", axes=1)
    return full[:, k : k + n]


def moments(rho: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """(tr(AR), tr((AR)²)) for A = I − Q'Q, q (p × n) with orthonormal rows (the basis vectors:
    rows, not columns, so every product runs along contiguous memory)."""
    rho = np.asarray(rho, dtype=np.float64)
    n = q.shape[1]
    k = min(rho.size - 1, n - 1)
    r = rho[1 : k + 1]
    lags = np.arange(1, k + 1, dtype=np.float64)
    tr_r2 = n + 2.0 * float(np.sum((n - lags) * r * r))
    rq = _apply_r(rho, q)
    qrq = q @ rq.T  # p × p
    qr2q = rq @ rq.T
    return n - float(np.trace(qrq)), tr_r2 - 2.0 * float(np.trace(qr2q)) + float(np.sum(qrq * qrq.T))


def bias_and_nu(rho: np.ndarray, n: int, q: np.ndarray | None = None) -> tuple[float, float]:
    """(E[D̃x]/D_x, ν) of D̃x = x'Ax/(n − 1): the mean removed (q None), or the rows of q (p × n).

    ν is 2·E[D̃x]²/Var(D̃x), the χ² degrees of freedom matching D̃x's first two moments."""
    tr1, tr2 = moments_mean(rho, n) if q is None else moments(rho, q)
    if not (tr1 > 0 and tr2 > 0):
        return 0.0, 0.0
    return tr1 / (n - 1), tr1 * tr1 / tr2


def _orthonormal(v: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the rows of v (p × n, p small), dropping dependent directions:
    from the p × p Gram matrix, O(n·p²), no n × n and no QR of the long matrix."""
    gram = v @ v.T
    scale = np.sqrt(np.diag(gram))
    scale[scale == 0] = 1.0
    gram = gram / np.outer(scale, scale)
    vals, vecs = np.linalg.eigh(gram)
    keep = vals > vals.max() * 1e-12
    t = vecs[:, keep] / np.sqrt(vals[keep]) / scale[:, None]
    q = t.T @ v
    # one refinement: orthonormalising through the Gram matrix loses about cond(V) digits
    vals2, vecs2 = np.linalg.eigh(q @ q.T)
    return (vecs2 / np.sqrt(vals2)).T @ q


def drift_basis(tau: np.ndarray, detrend: str, params: dict[str, float] | None = None) -> np.ndarray | None:
    """Q (p × n, orthonormal rows) for the mean plus the drift removal `detrend` at times tau (s),
    or None for the mean alone.

    polyD: the polynomials of degree 0..D in the time (Legendre on the run's span, for conditioning);
    exp: 1, e and b·τ/T²·e with e = exp(−τ/T), the Jacobian of a + b·exp(−τ/T) at the fitted (b, T):
    the linearised projection the least-squares fit makes near its optimum."""
    if detrend == "none":
        return None
    tau = np.asarray(tau, dtype=np.float64)
    tau = tau - tau[0]
    span = float(tau[-1]) if tau.size > 1 else 0.0
    if not span > 0:
        return None
    if detrend.startswith("poly"):
        degree = int(detrend[4:])
        u = tau * (2.0 / span)
        u -= 1.0
        v = np.empty((degree + 1, tau.size))
        v[0] = 1.0
        v[1] = u
        for j in range(2, degree + 1):  # Legendre's recurrence, j·P_j = (2j − 1)·u·P_(j−1) − (j − 1)·P_(j−2)
            v[j] = ((2 * j - 1) * u * v[j - 1] - (j - 1) * v[j - 2]) / j
    elif detrend == "exp":
        p = params or {}
        tc, b = float(p.get("tau_s", math.inf)), float(p.get("b", 0.0))
        if not (math.isfinite(tc) and tc > 0):
            return None
        e = np.exp(-tau / tc)
        v = np.stack((np.ones_like(tau), e, b * tau / (tc * tc) * e))
    else:
        raise ValueError(f"unknown drift removal {detrend!r}")
    return _orthonormal(v)
