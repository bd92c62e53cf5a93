"""Band factors K(P) from the composition of the TS and RS error distributions.

For independent errors xi ~ F_TS(sigma_ts) and xi_ref ~ F_RS(sigma_rs), each normal N(0, sigma^2) or
uniform U(-sqrt(3) sigma, sqrt(3) sigma), q solves P(|xi - xi_ref| <= q) = P and
K = q / sqrt(sigma_ts^2 + sigma_rs^2) (the paper's (*), (**) with K = 3 replaced by the composition,
sections A2-A4). Every case is closed form except N*U, whose tail is closed form and is inverted with
Brent's method to full double precision; nothing is Monte Carlo.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy import special

Model = Literal["normal", "uniform"]
MODELS: tuple[str, ...] = ("normal", "uniform")
SQRT3 = math.sqrt(3.0)


def _normal_pdf(x: np.ndarray, s: float) -> np.ndarray:
    """Density of N(0, s^2) at x (the formula, as _nu_tail writes it: no scipy.stats import for the
    plots, which call composition_pdf on the GUI thread)."""
    return np.exp(-0.5 * (x / s) ** 2) / (s * math.sqrt(2.0 * math.pi))


def check_model(model: str) -> str:
    if model not in MODELS:
        raise ValueError(f"unknown error model {model!r}: choose 'normal' or 'uniform'")
    return model


def check_probability(p: float) -> float:
    p = float(p)
    if not (0.0 < p < 1.0) or not math.isfinite(p):
        raise ValueError(f"confidence probability P must lie in (0, 1), got {p}")
    return p


def normal_quantile_two_sided(p: float) -> float:
    """z with P(|N(0,1)| <= z) = p."""
    return float(special.ndtri(0.5 + 0.5 * check_probability(p)))


def _nu_tail(q: float, s: float, a: float) -> float:
    """P(|N(0, s^2) + U(-a, a)| > q), closed form.

    With H(v) = integral_v^inf Phibar(w/s) dw = s (phi(h) - h Phibar(h)), h = v/s, the tail is
    (H(q - a) - H(q + a)) / a. Both H terms are sums of positive parts, so no cancellation for q < a.
    """

    def h_int(v: float) -> float:
        h = v / s
        return s * (math.exp(-0.5 * h * h) / math.sqrt(2.0 * math.pi) - h * float(special.ndtr(-h)))

    return (h_int(q - a) - h_int(q + a)) / a


def composition_quantile(p: float, ts_model: str, sigma_ts: float, rs_model: str, sigma_rs: float) -> float:
    """q with P(|xi - xi_ref| <= q) = p for the given models and standard deviations."""
    p = check_probability(p)
    check_model(ts_model)
    check_model(rs_model)
    if sigma_ts < 0 or sigma_rs < 0 or not (math.isfinite(sigma_ts) and math.isfinite(sigma_rs)):
        raise ValueError("standard deviations must be finite and >= 0")
    if sigma_ts == 0 and sigma_rs == 0:
        return 0.0
    models = {ts_model, rs_model}
    if models == {"normal"}:
        return normal_quantile_two_sided(p) * math.hypot(sigma_ts, sigma_rs)
    if models == {"uniform"}:
        a, b = SQRT3 * sigma_ts, SQRT3 * sigma_rs
        a, b = max(a, b), min(a, b)
        tail = 1.0 - p
        # The sum's density is a trapezoid: flat for |q| <= a - b, where the tail is 1 - q/a; the
        # quadratic flanks hold the tail mass b/a.
        if b > 0 and tail <= b / a:
            return a + b - 2.0 * math.sqrt(a * b * tail)
        return a * p
    # One normal (s), one uniform (half-width a).
    if ts_model == "normal":
        s, a = sigma_ts, SQRT3 * sigma_rs
    else:
        s, a = sigma_rs, SQRT3 * sigma_ts
    if a == 0:
        return normal_quantile_two_sided(p) * s
    if s == 0:
        return a * p
    target = 1.0 - p
    if p < 1e-5:
        # Small p (the Q-Q plot's middle): 1 - p carries p only to eps / p, and below p ~ 2e-16
        # there is no sign change to bracket. The central mass has the series
        # P(|X| < q) = 2 f(0) q + f''(0) q^3 / 3 + O(q^5), with f(0) = (Phi(a/s) - Phi(-a/s)) / 2a and
        # f''(0) = -phi(a/s) / s^3: one correction step leaves a relative error of O((q/s)^4).
        f0 = (float(special.ndtr(a / s)) - float(special.ndtr(-a / s))) / (2.0 * a)
        c3 = math.exp(-0.5 * (a / s) ** 2) / math.sqrt(2.0 * math.pi) / s**3 / 3.0
        q = p / (2.0 * f0)
        return q + c3 * q**3 / (2.0 * f0)
    # scipy.optimize costs about a second to import: loaded here, in the analysis worker, where the
    # first N*U band factor needs it, not when the window starts.
    from scipy.optimize import brentq

    hi = a + s * (normal_quantile_two_sided(p) + 1.0)  # tail(hi) <= P(|N| > z) = target
    while _nu_tail(hi, s, a) > target:
        hi *= 2.0
    # rtol: scipy's smallest allowed (4 eps = 8.88e-16), rounded up
    return float(brentq(lambda q: _nu_tail(q, s, a) - target, 0.0, hi, xtol=1e-15 * hi, rtol=8.9e-16))


def band_factor(p: float, ts_model: str, sigma_ts: float, rs_model: str, sigma_rs: float) -> float:
    """K = q / sqrt(sigma_ts^2 + sigma_rs^2) for the composition of the two models."""
    total = math.hypot(sigma_ts, sigma_rs)
    if total == 0:
        raise ValueError("band factor undefined: both standard deviations are zero")
    return composition_quantile(p, ts_model, sigma_ts, rs_model, sigma_rs) / total


def single_factor(p: float, model: str) -> float:
    """K_TS of the TS model alone: P(|xi| <= K sigma) = p (normal: z at (1+p)/2; uniform: sqrt(3) p)."""
    check_model(model)
    if model == "normal":
        return normal_quantile_two_sided(p)
    return SQRT3 * check_probability(p)


def composition_pdf(
    x: np.ndarray, ts_model: str, sigma_ts: float, rs_model: str, sigma_rs: float
) -> np.ndarray:
    """Density of xi - xi_ref at x (for the histogram overlay and Q-Q reference)."""
    x = np.asarray(x, dtype=np.float64)
    check_model(ts_model)
    check_model(rs_model)
    models = {ts_model, rs_model}
    if models == {"normal"}:
        return _normal_pdf(x, math.hypot(sigma_ts, sigma_rs))
    if models == {"uniform"}:
        a, b = SQRT3 * sigma_ts, SQRT3 * sigma_rs
        a, b = max(a, b), min(a, b)
        if b == 0:
            return np.where(np.abs(x) <= a, 1.0 / (2.0 * a), 0.0)
        ax = np.abs(x)
        flank = (a + b - ax) / (4.0 * a * b)
        return np.clip(np.minimum(flank, 1.0 / (2.0 * a)), 0.0, None)
    s, a = (sigma_ts, SQRT3 * sigma_rs) if ts_model == "normal" else (sigma_rs, SQRT3 * sigma_ts)
    if a == 0:
        return _normal_pdf(x, s)
    if s == 0:
        return np.where(np.abs(x) <= a, 1.0 / (2.0 * a), 0.0)
    return (special.ndtr((x + a) / s) - special.ndtr((x - a) / s)) / (2.0 * a)


def composition_ppf(
    u: np.ndarray, ts_model: str, sigma_ts: float, rs_model: str, sigma_rs: float
) -> np.ndarray:
    """Quantiles of xi - xi_ref (symmetric): used for Q-Q plots against the chosen models."""
    u = np.asarray(u, dtype=np.float64)
    if ts_model == rs_model == "normal":
        # N(0, sigma_ts^2 + sigma_rs^2): the normal quantile function, whole array at once
        return special.ndtri(u) * math.hypot(sigma_ts, sigma_rs)
    out = np.empty_like(u)
    for i, ui in enumerate(u.ravel()):
        # Two-sided probability 2|u - 1/2| maps the one-sided quantile onto composition_quantile.
        two = abs(2.0 * ui - 1.0)
        q = (
            0.0
            if two == 0
            else composition_quantile(min(two, 1 - 1e-16), ts_model, sigma_ts, rs_model, sigma_rs)
        )
        out.flat[i] = math.copysign(q, ui - 0.5)
    return out
