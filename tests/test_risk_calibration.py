"""Acceptance of the decision risk's calibration (issue 24, item 2), by simulation with a few
replicas (tests/benchmarks/bench_calibration.py runs the same with many and prints the table).

Runs of tests/risk_sim.py: Gaussian series with a known autocorrelation and a known true D_x, put
through effective_dof → calibrate → the χ² figures from D̃x/bias_factor with ν_eff. M = 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import risk_sim as S  # tests/risk_sim.py
from scipy import stats

from heading_gui.analysis import risk as R

#: replicas per test: a few seconds each (the bench has the statistics)
TRIALS = 50


@pytest.mark.parametrize("case", S.CASES[:2] + S.CASES[3:], ids=lambda c: c.label)
def test_at_the_limit_no_side_is_called_safe_more_often_than_alpha(case):
    rows = S.boundary(case, TRIALS, 1000)
    for alpha in (0.01, 0.05):
        good, bad = S.boundary_shares(rows, alpha)
        se = math.sqrt(alpha * (1 - alpha) / TRIALS)
        assert good <= alpha + 3 * se and bad <= alpha + 3 * se, (alpha, good, bad)
    # the χ² figures cover the true values among the runs that have them (P = 0.9)
    avail = np.isfinite(rows[:, 1])
    k = int(avail.sum())
    assert k >= TRIALS // 2
    se = math.sqrt(S.P * (1 - S.P) / k)
    assert np.mean(rows[avail, 4] > 0) >= S.P - 3 * se
    assert np.mean(rows[avail, 5] > 0) >= S.P - 3 * se


def test_nu_hat_at_face_value_would_fail_where_the_calibrated_figure_holds():
    """The control: with ν̂ and b at face value (κ = 0, s = 1) runs at the limit at ν ≈ 10 are called
    safe GOODs (risk ≤ 5 %) far more often than 5 %; the calibrated ν_eff keeps it within 3 SE."""
    case = S.CASES[0]
    face, cal = [], []
    for i in range(TRIALS * 2):
        x = case.series(np.random.default_rng(500 + i)) * math.sqrt(S.LIMIT)
        var = float(np.var(x, ddof=1))
        dof = R.effective_dof(x, float(x.mean()))
        face.append(var <= S.LIMIT and R.chi2_cdf(dof.nu_hat * var / S.LIMIT, dof.nu_hat) <= 0.05)
        c = R.calibrate(dof, var)
        cal.append(
            c.reason is None
            and var <= S.LIMIT
            and R.chi2_cdf(c.nu * var / c.bias_used / S.LIMIT, c.nu) <= 0.05
        )
    se = math.sqrt(0.05 * 0.95 / len(face))
    assert np.mean(face) > 0.05 + 3 * se
    assert np.mean(cal) <= 0.05 + 3 * se


def test_spread_bins_reported_risk_matches_the_wrong_share():
    """σ_TS/σ_max ~ U(0.7, 1.4), AR(1) at ν ≈ 50: in each bin of reported risk with enough runs the
    observed wrong share is within 5 points of the mean reported risk, up to 3 binomial SEs of the
    few runs a unit test can afford."""
    rows = S.spread(S.CASES[1], 80, 7000)
    for (_lo, _hi), k, mean_r, wrong, se in S.bin_table(rows):
        if k >= 15:
            assert abs(wrong - mean_r) <= 0.05 + 3 * se, (_lo, _hi, k, mean_r, wrong)


def test_unavailable_when_nu_hat_is_too_small():
    # white noise of 3 samples' worth of independent stretches: ν̂ < 3
    x = np.repeat(np.random.default_rng(1).standard_normal(3), 200)
    x = x + 1e-3 * np.random.default_rng(2).standard_normal(x.size)
    dof = R.calibrate(R.effective_dof(x, float(x.mean())), float(np.var(x, ddof=1)))
    assert math.isnan(dof.nu) and "too few independent stretches" in dof.reason


def test_ar1_exact_bias_and_nu_against_theory():
    """E[D̃x]/D_x and ν of D̃x about the mean for AR(1) in closed form, against quadform (exact
    autocorrelation ρ^k to a negligible tail) and a Monte Carlo of the variance."""
    from heading_gui.analysis import quadform

    n, rho = 400, 0.95
    k = np.arange(n)
    r = rho**k
    bias, nu = quadform.bias_and_nu(r, n)
    # E[s²]/σ² = 1 − 2/(n(n − 1))·Σ_{k=1}^{n−1} (n − k)ρ^k, the sum in closed form
    s = rho * (n - n * rho - 1 + rho**n) / (1 - rho) ** 2
    assert bias == pytest.approx(1 - 2 * s / (n * (n - 1)), rel=1e-12)
    # ν = 2E[s²]²/Var(s²): Monte Carlo of s² on exact AR(1) series
    rng = np.random.default_rng(3)
    w = rng.standard_normal((4000, n))
    w[:, 1:] *= math.sqrt(1 - rho**2)
    from scipy.signal import lfilter

    s2 = lfilter([1.0], [1.0, -rho], w, axis=1).var(axis=1, ddof=1)
    assert s2.mean() == pytest.approx(bias, rel=0.02)
    assert 2 * s2.mean() ** 2 / s2.var(ddof=1) == pytest.approx(nu, rel=0.08)
    assert stats.chi2(nu).mean() == pytest.approx(nu)


@pytest.mark.parametrize("detrend", ["none", "poly1", "poly2", "poly3", "exp"])
@pytest.mark.parametrize(("n", "k"), [(40, 0), (301, 7), (500, 60), (500, 499)])
def test_quadratic_form_moments_match_dense_matrices(detrend, n, k):
    """tr(AR)/(n − 1) and tr(AR)²/tr((AR)²) against the dense n × n matrices, A = I − Q'Q built from
    the raw columns by numpy's QR (not quadform's basis), R the Toeplitz matrix of an oscillating ACF;
    irregular sampling times for the drift."""
    from scipy.linalg import toeplitz

    from heading_gui.analysis import quadform

    rng = np.random.default_rng(n + k)
    lags = np.arange(1, k + 1)
    rho = np.concatenate(([1.0], 0.97**lags * np.cos(0.2 * lags)))
    col = np.zeros(n)
    col[: k + 1] = rho[: min(k + 1, n)]
    big_r = toeplitz(col)
    t = np.sort(rng.uniform(0.0, 200.0, n))
    params = {"tau_s": 40.0, "b": 0.3}
    u = (t - t[0]) / (t[-1] - t[0])
    if detrend == "none":
        cols = np.ones((n, 1))
    elif detrend == "exp":
        e = np.exp(-(t - t[0]) / 40.0)
        cols = np.column_stack((np.ones(n), e, 0.3 * (t - t[0]) / 40.0**2 * e))
    else:
        cols = np.vander(u, int(detrend[4:]) + 1, increasing=True)
    q, _ = np.linalg.qr(cols)
    a = np.eye(n) - q @ q.T
    ar = a @ big_r
    bias_dense = np.trace(ar) / (n - 1)
    nu_dense = np.trace(ar) ** 2 / np.trace(ar @ ar)
    basis = quadform.drift_basis(t, detrend, params)
    bias, nu = quadform.bias_and_nu(rho, n, basis)
    assert bias == pytest.approx(bias_dense, rel=1e-9)
    assert nu == pytest.approx(nu_dense, rel=1e-9)
