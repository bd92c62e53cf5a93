"""Drift removal: least-squares fit of a polynomial (degree 1-3) or a + b·exp(-t/tau) to x(t).

Only the non-constant part of the fit is subtracted, so that the mean of the corrected series still
estimates the TS bias a: for a polynomial in the time since the first used sample the bias is the
drift model's value at that sample (the paper: the expected value "at start" is the systematic
error); for the exponential a + b·exp(-t/tau) it is the model's value at the last used sample, the
steady state the run actually reached. Not the asymptote a: with a time constant beyond the run the
asymptote is an extrapolation far outside the data (a linear drift from 0.2° to 0.3° fits with an
asymptote of 1.26°), and it would become the centre of variant C and of the limits (7).
"""

from __future__ import annotations

import math

import numpy as np

_EXP_BINS = 4096  # the time constant is searched on bin means: as exact as the full fit, far faster


def _poly_drift(tau: np.ndarray, x: np.ndarray, degree: int) -> tuple[np.ndarray, dict[str, float]]:
    span = float(tau[-1] - tau[0]) if tau.size > 1 else 0.0
    scale = span if span > 0 else 1.0
    u = tau / scale  # in [0, 1]: keeps the Vandermonde matrix well conditioned
    vander = np.vander(u, degree + 1, increasing=True)
    coef, *_ = np.linalg.lstsq(vander, x, rcond=None)
    drift = vander[:, 1:] @ coef[1:]
    params = {"c0": float(coef[0])}
    for j in range(1, degree + 1):
        params[f"c{j}_per_s{j}"] = float(coef[j] / scale**j)
    return drift, params


def _exp_linear(
    tau: np.ndarray, x: np.ndarray, tc: float, w: np.ndarray | None = None
) -> tuple[float, float, float]:
    """For a fixed time constant, a and b are linear: solve, and return (a, b, residual sum of squares)."""
    e = np.exp(-tau / tc)
    if w is None:
        w = np.ones_like(x)
    sw, se, see = w.sum(), (w * e).sum(), (w * e * e).sum()
    sx, sex = (w * x).sum(), (w * e * x).sum()
    det = sw * see - se * se
    if det <= 0 or not math.isfinite(det):
        return float(sx / sw), 0.0, float((w * (x - sx / sw) ** 2).sum())
    a = (see * sx - se * sex) / det
    b = (sw * sex - se * sx) / det
    r = x - a - b * e
    return float(a), float(b), float((w * r * r).sum())


def _exp_drift(tau: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
    span = float(tau[-1] - tau[0])
    if tau.size < 4 or span <= 0:
        return np.zeros_like(x), {"a": float(x.mean()), "b": 0.0, "tau_s": math.inf}
    # imported here, in the analysis worker, not when the window starts (about a second)
    from scipy.optimize import minimize_scalar

    # Bin means (weighted by counts) for the 1-D search over log(tau).
    nb = min(_EXP_BINS, tau.size)
    edges = np.linspace(tau[0], tau[-1], nb + 1)
    idx = np.clip(np.searchsorted(edges, tau, side="right") - 1, 0, nb - 1)
    cnt = np.bincount(idx, minlength=nb).astype(np.float64)
    keep = cnt > 0
    tb = np.bincount(idx, weights=tau, minlength=nb)[keep] / cnt[keep]
    xb = np.bincount(idx, weights=x, minlength=nb)[keep] / cnt[keep]
    wb = cnt[keep]
    dt = span / max(tau.size - 1, 1)
    lo, hi = math.log(max(dt, span * 1e-6)), math.log(10.0 * span)
    grid = np.linspace(lo, hi, 48)
    sse = [_exp_linear(tb, xb, math.exp(g), wb)[2] for g in grid]
    k = int(np.argmin(sse))
    a_lo, a_hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(
        lambda g: _exp_linear(tb, xb, math.exp(g), wb)[2],
        bounds=(a_lo, a_hi),
        method="bounded",
        options={"xatol": 1e-6},
    )
    g_best = float(res.x)
    tc = math.exp(g_best)
    a, b, _ = _exp_linear(tau, x, tc)
    # Subtract only what changes after the last sample's value: the mean keeps the bias observed there.
    drift = b * (np.exp(-tau / tc) - math.exp(-tau[-1] / tc))
    return drift, {"a": a, "b": b, "tau_s": tc, "bias_at_s": float(tau[-1])}


def remove_drift(
    t: np.ndarray, x: np.ndarray, method: str
) -> tuple[np.ndarray, np.ndarray | None, dict[str, float]]:
    """Return (corrected x, removed drift or None, fitted parameters)."""
    if method == "none" or x.size < 3:
        return x, None, {}
    tau = t - t[0]
    if method.startswith("poly"):
        degree = int(method[4:])
        if x.size <= degree + 1:
            return x, None, {}
        drift, params = _poly_drift(tau, x, degree)
    elif method == "exp":
        drift, params = _exp_drift(tau, x)
    else:
        raise ValueError(f"unknown drift removal {method!r}")
    return x - drift, drift, params
