"""Simulated runs for the calibration of the decision risk (issue 24, item 2): shared by
tests/test_risk_calibration.py (few replicas) and tests/benchmarks/bench_calibration.py (many).

Each trial is a Gaussian series with a known autocorrelation and a known true D_x (AR(1) with a
stationary start, or a Schuler-like AR(2) after a burn-in), put through what the analysis does for
the risk: effective_dof, calibrate, and the χ² figures from D̃x/bias_factor with ν_eff. M = 1, so
the GOOD and BAD limits are one, G = σ_max² + σ_ref,max², and σ_ref = σ_ref,max is known."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from heading_gui.analysis import risk as R
from heading_gui.analysis.settings import Norms, Settings

SIGMA_MAX, SIGMA_REF_MAX = 0.1, 0.08
LIMIT = SIGMA_MAX**2 + SIGMA_REF_MAX**2
P = 0.9  # the confidence level of the interval and the bound checked
SETTINGS = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX, sigma_ref=SIGMA_REF_MAX), m=1.0, p=P, diagnostics=False)


@dataclass(frozen=True)
class Case:
    label: str
    n: int
    rho: float = 0.0  # AR(1) coefficient; 0 with ar2 set
    ar2: tuple[float, float] | None = None  # (pole radius, period in samples)

    def series(self, rng: np.random.Generator) -> np.ndarray:
        """A unit-variance series of the case."""
        if self.ar2 is None:
            w = rng.standard_normal(self.n)
            w[1:] *= math.sqrt(1 - self.rho**2)
            return lfilter([1.0], [1.0, -self.rho], w)
        r, period = self.ar2
        a1, a2 = 2 * r * math.cos(2 * math.pi / period), -r * r
        burn = int(20 / (1 - r))
        x = lfilter([1.0], [1.0, -a1, -a2], rng.standard_normal(self.n + burn))[burn:]
        # γ_0 of x_t = a1·x_(t−1) + a2·x_(t−2) + e_t, unit innovations
        g0 = (1 - a2) / ((1 + a2) * ((1 - a2) ** 2 - a1 * a1))
        return x / math.sqrt(g0)


def ar1_case(nu: float, n: int) -> Case:
    """AR(1) whose Bartlett ν = n(1 − ρ²)/(1 + ρ²) is nu."""
    return Case(f"AR(1) ν≈{nu:g}, n={n}", n, math.sqrt((n - nu) / (n + nu)))


#: the acceptance cases: AR(1) at ν ≈ 10, 50 and 500, and a Schuler-like AR(2) (an oscillation of
#: 84 samples, a slowly decaying envelope): ν ≈ 40
CASES = (
    ar1_case(10, 500),
    ar1_case(50, 1000),
    ar1_case(500, 10_000),
    Case("AR(2) Schuler-like, n=4000", 4000, ar2=(0.99, 84.0)),
)


def trial(case: Case, ratio: float, seed: int) -> tuple[float, float, float, float, bool, bool]:
    """(D̃x, p_above_good_limit, p_below_bad_limit, true D_x, bound covers σ_TS, interval covers D_x)
    of one run with σ_TS = ratio·σ_max; the probabilities NaN and coverage False when the figures
    are not available."""
    rng = np.random.default_rng(seed)
    d_true = (ratio * SIGMA_MAX) ** 2 + SIGMA_REF_MAX**2
    x = case.series(rng) * math.sqrt(d_true)
    var = float(np.var(x, ddof=1))
    dof = R.calibrate(R.effective_dof(x, float(x.mean())), var)
    if dof.reason is not None:
        return var, math.nan, math.nan, d_true, False, False
    v = var / dof.bias_used
    p_above, p_below = R.conformance(v, dof.nu, SETTINGS)
    bound = R.sigma_ts_upper(v, dof.nu, P, SIGMA_REF_MAX)
    lo, hi = R.variance_interval(v, dof.nu, P)
    return var, p_above, p_below, d_true, ratio * SIGMA_MAX <= bound, lo <= d_true <= hi


def boundary(case: Case, trials: int, seed: int) -> np.ndarray:
    """Trials exactly at the limit (true D_x = G = T): rows of trial()."""
    return np.array([trial(case, 1.0, seed + i) for i in range(trials)], dtype=np.float64)


def boundary_shares(rows: np.ndarray, alpha: float) -> tuple[float, float]:
    """(share called GOOD with verdict_risk ≤ α, share called BAD with verdict_risk ≤ α): both wrong,
    the true D_x being on the limit. GOOD by criterion (5) alone, D̃x ≤ G: criterion (6) only takes
    GOODs away, so this share bounds the full verdict's."""
    good = (rows[:, 0] <= LIMIT) & (rows[:, 1] <= alpha)
    bad = (rows[:, 0] > LIMIT) & (rows[:, 2] <= alpha)
    return float(np.mean(good)), float(np.mean(bad))


def spread(case: Case, trials: int, seed: int) -> np.ndarray:
    """Trials with σ_TS/σ_max ~ U(0.7, 1.4): rows (verdict risk, wrong) of the GOOD and BAD calls."""
    rng = np.random.default_rng(seed)
    out = []
    for i, ratio in enumerate(rng.uniform(0.7, 1.4, trials)):
        var, p_above, p_below, d_true, _, _ = trial(case, float(ratio), seed + 1 + i)
        if var <= LIMIT:
            out.append((p_above, d_true > LIMIT))
        else:
            out.append((p_below, d_true <= LIMIT))
    return np.array(out, dtype=np.float64)


BINS = ((0.0, 0.05), (0.05, 0.2), (0.2, 0.5))


def bin_table(rows: np.ndarray) -> list[tuple[tuple[float, float], int, float, float, float]]:
    """Per bin of reported risk: (bin, runs, mean reported risk, observed wrong share, its SE)."""
    out = []
    for lo, hi in BINS:
        sel = np.isfinite(rows[:, 0]) & (rows[:, 0] > lo if lo > 0 else rows[:, 0] >= 0) & (rows[:, 0] <= hi)
        k = int(sel.sum())
        if k == 0:
            out.append(((lo, hi), 0, math.nan, math.nan, math.nan))
            continue
        mean_r, wrong = float(rows[sel, 0].mean()), float(rows[sel, 1].mean())
        out.append(((lo, hi), k, mean_r, wrong, math.sqrt(max(mean_r * (1 - mean_r), 1e-12) / k)))
    return out
