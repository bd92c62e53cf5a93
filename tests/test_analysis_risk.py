"""Decision risk (issue 11): ν_eff of D̃x, conformance probabilities, operating characteristic,
criterion (6) under correlation, the risk-guarded rule, the planner and the correlated simulator.

References are computed independently: AR(1) series filtered here, Bartlett's ν in closed form,
χ² from scipy.stats, criteria by direct numpy on simulated series, the planner by a bisection."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import quad
from scipy.signal import lfilter

from heading_gui.analysis import Norms, Run, Settings, Verdict, analyze_run, analyze_trial
from heading_gui.analysis import risk as R
from heading_gui.analysis.method import band_limits, prepare
from heading_gui.analysis.simulate import DEMO_SETTINGS, RunSpec, demo_runs, simulate_run
from heading_gui.cli import main

SIGMA_MAX, SIGMA_REF_MAX = 0.1, 0.08


def ar1(n: int, rho: float, seed: int, sigma: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(n)
    w[1:] *= math.sqrt(1 - rho**2)
    return sigma * lfilter([1.0], [1.0, -rho], w)


def bartlett(n: int, rho: float) -> float:
    return n * (1 - rho**2) / (1 + rho**2)


def run_of(x: np.ndarray, name: str = "r", rate: float = 10.0) -> Run:
    t = np.arange(x.size) / rate
    return Run(name, t, np.mod(100.0 + x, 360.0), np.full(x.size, 100.0))


@pytest.fixture(scope="module")
def demo_trial():
    return analyze_trial(demo_runs(), Settings.from_dict(DEMO_SETTINGS))


# --- ν_eff -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(("rho", "n"), [(0.0, 36_000), (0.9, 36_000), (0.99, 36_000), (0.999, 360_000)])
def test_nu_eff_of_ar1_is_bartletts_within_20_percent(rho, n):
    dofs = [R.effective_dof(ar1(n, rho, seed)) for seed in range(5)]
    # the ν reported (guarded: −0 %, −4 %, −13 %, −10 % here) and Bartlett's ν̂ behind it (−0 to −5 %)
    assert np.median([d.nu for d in dofs]) == pytest.approx(bartlett(n, rho), rel=0.20)
    assert np.median([d.nu_bartlett for d in dofs]) == pytest.approx(bartlett(n, rho), rel=0.10)


def test_nu_eff_of_white_noise_is_n_minus_1_within_1_percent():
    for n, seed in ((1000, 1), (36_000, 2), (500_000, 3)):
        x = np.random.default_rng(seed).normal(5.0, 0.3, n)
        dof = R.effective_dof(x)
        assert dof.nu == pytest.approx(n - 1, rel=0.01)
        assert dof.converged and dof.lags < 64


def test_lag_products_are_the_direct_sums_also_after_the_window_grows():
    x = ar1(30_000, 0.9995, 7) + 3.0  # correlated far beyond the first 2048 lags
    dof = R.effective_dof(x)
    assert dof.lags > 2048
    d = x - x.mean()
    c = R._lag_products(x, float(x.mean()), dof.lags)
    for k in (0, 1, 17, 2047, 2048, 3000, dof.lags):
        assert c[k] == pytest.approx(float(np.dot(d[: d.size - k], d[k:])), rel=1e-9, abs=1e-9 * c[0])
    # ρ is the sample ACF corrected for the mean's error: ρ = ρ̂(1 − b) + b, b = (1 + 2Σρ)/n
    raw = c / c[0]
    b = (1 + 2 * dof.rho[1:].sum()) / x.size
    np.testing.assert_allclose(dof.rho[1:], raw[1 : dof.lags + 1] * (1 - b) + b, rtol=1e-12)
    # and Bartlett's ν̂ is exactly the documented sum up to the cutoff
    total = 1 + 2 * sum(dof.rho[k] ** 2 for k in range(1, dof.lags + 1))
    nu_hat = (x.size - 1) / total
    assert dof.nu_bartlett == pytest.approx(nu_hat, rel=1e-12)
    # ν (before calibrate) is the exact quadratic form's tr(AR)²/tr((AR)²), A = I − 11'/n, with R
    # the Toeplitz matrix of that ρ: here with R·1 by a direct convolution
    n, r = x.size, dof.rho
    r1 = np.convolve(np.ones(n), np.concatenate((r[:0:-1], r)), mode="same")
    lags = np.arange(1, r.size)
    tr1 = n - r1.sum() / n
    tr2 = n + 2 * np.sum((n - lags) * r[1:] ** 2) - 2 * np.dot(r1, r1) / n + (r1.sum() / n) ** 2
    assert dof.nu == dof.nu_hat == pytest.approx(tr1**2 / tr2, rel=1e-9)
    assert dof.bias_factor == pytest.approx(tr1 / (n - 1), rel=1e-9)


def test_nu_eff_sees_a_slow_component_under_white_noise():
    # a fast white RS against a slowly wandering TS: ρ_k = w·ρ^k with w = 0.2, ρ = 0.999
    n, rho = 200_000, 0.999
    w = 0.2
    slow = ar1(n, rho, 3, math.sqrt(w))
    x = slow + np.random.default_rng(4).normal(0, math.sqrt(1 - w), n)
    expected = (n - 1) / (1 + 2 * w**2 * rho**2 / (1 - rho**2))
    assert R.effective_dof(x).nu == pytest.approx(expected, rel=0.3)
    # the mean-type n(1 − ρ1)/(1 + ρ1) would be ~ 1.5 times off; n − 1 ten times
    assert R.effective_dof(x).nu < 0.3 * n


def test_diagnostics_report_the_variance_nu_and_the_mean_type_n_is_named_as_such():
    from heading_gui.analysis import diagnostics

    assert not hasattr(diagnostics, "effective_n")
    assert diagnostics.effective_n_mean(1000, 0.5) == pytest.approx(1000 / 3)
    x = ar1(36_000, 0.99, 1, 0.1)
    r = analyze_run(run_of(x), Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX)))
    assert r.diagnostics.effective_n == pytest.approx(r.risk.nu_eff, rel=1e-12)


# --- closed forms with the reported ν -------------------------------------------------------------


@pytest.mark.parametrize("m", [1.0, 0.7])
def test_probabilities_ci_bound_and_oc_are_the_chi2_formulas_with_the_reported_nu(m):
    settings = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX, sigma_ref=0.07), m=m, p=0.95)
    x = ar1(20_000, 0.98, 11, 0.115)
    r = analyze_run(run_of(x), settings)
    k = r.risk
    # every χ² figure takes D̃x/b, b = E[D̃x]/D_x as reported (the exact quadratic form × s)
    nu, d, b = k.nu_eff, r.variance / k.bias_factor, k.bias_factor
    assert 0.9 < b < 1.0 and k.nu_hat >= nu
    good = SIGMA_MAX**2 + m**2 * SIGMA_REF_MAX**2
    bad = SIGMA_MAX**2 + SIGMA_REF_MAX**2
    chi2 = stats.chi2(nu)
    assert k.p_above_good_limit == pytest.approx(chi2.cdf(nu * d / good), rel=1e-9)
    assert k.p_below_bad_limit == pytest.approx(chi2.sf(nu * d / bad), rel=1e-9)
    lo, hi = nu * d / chi2.ppf(0.975), nu * d / chi2.ppf(0.025)
    assert k.variance_ci[0] == pytest.approx(lo, rel=1e-9)
    assert k.variance_ci[1] == pytest.approx(hi, rel=1e-9)
    assert k.sigma_ts_upper == pytest.approx(math.sqrt(nu * d / chi2.ppf(0.05) - 0.07**2), rel=1e-9)
    assert len(k.oc.sigma_ratio) >= 31 and k.oc.sigma_ratio[0] == 0.5 and k.oc.sigma_ratio[-1] == 2.0
    for i, ratio in enumerate(k.oc.sigma_ratio):
        dx = ((ratio * SIGMA_MAX) ** 2 + 0.07**2) * b  # E[D̃x] of a TS at this ratio
        assert k.oc.criterion5.p_good[i] == pytest.approx(chi2.cdf(nu * good / dx), rel=1e-9, abs=1e-300)
        assert k.oc.criterion5.p_bad[i] == pytest.approx(chi2.sf(nu * bad / dx), rel=1e-9, abs=1e-300)
        total = k.oc.criterion5.p_good[i] + k.oc.criterion5.p_undecided[i] + k.oc.criterion5.p_bad[i]
        assert total == pytest.approx(1.0, abs=1e-12)
    # verdict_risk is the consumer's risk for GOOD, the producer's for BAD, none for UNDECIDED
    expected = {
        Verdict.GOOD: k.p_above_good_limit,
        Verdict.BAD: k.p_below_bad_limit,
        Verdict.UNDECIDED: None,
    }[r.verdict]
    assert k.verdict_risk == expected


def test_risk_json_has_exactly_the_issue_keys(demo_trial):
    d = json.loads(json.dumps(demo_trial.to_dict(), allow_nan=False))
    keys = {
        "bias_factor",
        "bias_exact",
        "nu_hat",
        "nu_eff",
        "method",
        "acf_lags",
        "variance_ci",
        "sigma_ts_upper",
        "p_above_good_limit",
        "p_below_bad_limit",
        "verdict_risk",
        "count6",
        "oc",
    }
    # run4's ν̂ is too small for the allowance to be calibrated: every key null, and the reason
    r4 = d["runs"][3]["risk"]
    assert set(r4) == keys | {"reason"} and all(r4[k] is None for k in keys)
    assert "too few independent stretches" in r4["reason"]
    for risk in [r["risk"] for r in d["runs"][:3]] + [d["worst"]["risk"]]:
        assert set(risk) == keys
        assert set(risk["count6"]) == {
            "n_plus_expected",
            "n_plus_plus_expected",
            "n_plus_plus_sd",
            "p_exceed_allowed",
        }
        assert set(risk["oc"]) == {"sigma_ratio", "criterion5", "combined"}
        assert set(risk["oc"]["criterion5"]) == {"p_good", "p_undecided", "p_bad"}
        assert set(risk["oc"]["combined"]) == {"p_good", "p_undecided", "p_bad", "replicas"}
        assert risk["oc"]["combined"]["replicas"] >= 400
        assert len(risk["oc"]["sigma_ratio"]) == len(risk["oc"]["combined"]["p_good"]) >= 31
        assert len(risk["variance_ci"]) == 2
    # the worst case's risk is the run with the trial's verdict (BAD: run3)
    assert demo_trial.worst.risk_run == "run3"
    assert d["worst"]["risk"] == d["runs"][2]["risk"]
    assert d["runs"][3]["decision_rule"] == "paper" and d["runs"][3]["paper_verdict"] == "good"


# --- Monte Carlo: combined OC and criterion (6) ----------------------------------------------------


def _direct_verdicts(rho: float, n: int, ratio: float, settings: Settings, reps: int, seed: int):
    """P(GOOD), P(BAD) of (5)+(6) on AR(1) series, by plain numpy (no code from risk.py)."""
    e = settings.effective()
    _, _, l1, l2 = band_limits(settings)
    good = e.sigma_max**2 + settings.m**2 * e.sigma_ref_max**2
    bad = e.sigma_max**2 + e.sigma_ref_max**2
    allowed = n * (1 - settings.p)
    sd = math.sqrt((ratio * e.sigma_max) ** 2 + e.sigma_ref**2)
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((reps, n))
    w[:, 1:] *= math.sqrt(1 - rho**2)
    x = sd * lfilter([1.0], [1.0, -rho], w, axis=1)
    var = x.var(axis=1, ddof=1)
    dev = np.abs(x - x.mean(axis=1, keepdims=True))
    n_plus, n_pp = (dev > l1).sum(axis=1), (dev > l2).sum(axis=1)
    is_bad = (var > bad) | (n_plus > allowed)
    is_good = (var <= good) & (n_pp <= allowed) & ~is_bad
    return float(is_good.mean()), float(is_bad.mean())


def test_combined_oc_agrees_with_a_direct_simulation_of_both_criteria():
    settings = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7, p=0.99)
    # ρ = 0.95: the mean's error biases D̃x low by only 0.5 % (the closed form, as specified,
    # ignores that bias; at ρ = 0.99 and n = 8000 it shifts the steep part by ~4 points)
    rho, n = 0.95, 8000
    x = ar1(n, rho, 5, math.sqrt(SIGMA_MAX**2 + SIGMA_REF_MAX**2))
    r = analyze_run(run_of(x), settings)
    oc = r.risk.oc
    assert oc.combined.series_length == n and oc.note == ""
    for ratio in (0.6, 0.75, 0.8, 0.85, 0.9, 1.0, 1.05, 1.1, 1.3):
        i = oc.sigma_ratio.index(ratio)
        p_good, p_bad = _direct_verdicts(rho, n, ratio, settings, 1500, 100 + i)
        # about 3 standard errors of the two Monte Carlo estimates (400 and 1500 replicas)
        assert oc.combined.p_good[i] == pytest.approx(p_good, abs=0.06), ratio
        assert oc.combined.p_bad[i] == pytest.approx(p_bad, abs=0.06), ratio
    # combining can only take GOODs away and add BADs
    assert all(c <= g + 1e-12 for c, g in zip(oc.combined.p_good, oc.criterion5.p_good, strict=True))
    assert all(c >= b - 1e-12 for c, b in zip(oc.combined.p_bad, oc.criterion5.p_bad, strict=True))


def _uniform_normal_tail(q: float, sigma_u: float, s: float) -> float:
    """P(|U + N| > q), U uniform with σ = sigma_u, N normal with σ = s, by quadrature."""
    a = math.sqrt(3) * sigma_u
    return quad(lambda u: stats.norm.sf((q - u) / s) + stats.norm.cdf((-q - u) / s), -a, a)[0] / (2 * a)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_combined_oc_is_the_closed_form_where_criterion_6_cannot_bite(seed):
    """Acceptance: where (6) cannot bite (huge n(1 − P)), combined and closed form agree within 3
    points at every ratio of the grid, here on a run simulated on a shorter series.

    With two normal models no n makes (6) harmless: its bands put the expected counts at the
    allowed n(1 − P) exactly at the limits of (5), and the counts being a noisier estimate of the
    same D_x (correlated ≈ 0.9 with D̃x) they withhold ~5 % (P = 0.9) to ~10 % (P = 0.99) of the
    GOODs there at any n (next test). With a uniform TS and a known RS much better than its norm
    (σ_ref = 0.02), the tails are far thinner than the bands assume: (6) first fails near ratio
    1.67, (5) at 1.27."""
    settings = Settings(
        Norms(SIGMA_MAX, SIGMA_REF_MAX, sigma_ref=0.02), m=1.0, p=0.99, ts_model="uniform", rs_model="normal"
    )
    n, rho = 360_000, 0.999
    lim = 1 - settings.p
    assert n * lim == pytest.approx(3600)
    dof = R.effective_dof(ar1(n, rho, seed))
    _, _, l1, l2 = band_limits(settings)
    c5 = R.oc_criterion5(dof.nu, settings)
    for i, ratio in enumerate(R.OC_RATIOS):
        # (6) cannot bite: wherever (5) is not sure of its verdict, the expected counts beyond the
        # bands are at most 40 % of the allowed (a uniform's tail, computed here by quadrature)
        if c5.p_good[i] > 1e-4:
            assert _uniform_normal_tail(l2, ratio * SIGMA_MAX, 0.02) <= 0.4 * lim, ratio
        if c5.p_bad[i] < 1 - 1e-4:
            assert _uniform_normal_tail(l1, ratio * SIGMA_MAX, 0.02) <= 0.4 * lim, ratio
    combined, _, note = R.simulate_oc(dof, settings, (l1, l2), centered=True, seed=seed, criterion5=c5)
    assert (
        combined.shortened and combined.series_length == R.SIM_LENGTH and "the run has 360\u202f000" in note
    )
    # the shorter series has the run's ν̂ (its spreads are then matched to the guarded ν)
    assert combined.nu_simulated == pytest.approx(dof.nu_bartlett, rel=0.1)
    assert combined.replicas >= 400
    assert any(0.05 < p < 0.95 for p in c5.p_good)  # the grid does cross the transition
    for i, ratio in enumerate(R.OC_RATIOS):
        assert combined.p_good[i] == pytest.approx(c5.p_good[i], abs=0.03), ratio
        assert combined.p_bad[i] == pytest.approx(c5.p_bad[i], abs=0.03), ratio
        assert combined.p_undecided[i] == pytest.approx(c5.p_undecided[i], abs=0.03), ratio


def test_with_normal_models_criterion_6_bites_at_the_limits_as_a_full_length_simulation_shows():
    """Normal models, n(1 − P) = 3600: the combined curve leaves the closed form by the share of
    GOODs of (5) that (6) withholds, and that share is what 600 AR(1) series of the run's full
    length give by plain numpy (the Monte Carlo runs on 8192 samples)."""
    settings = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=1.0, p=0.9)
    n, rho = 36_000, 0.99
    k = np.arange(2400)  # ρ^2400 ≈ 3e-11
    true = rho**k
    nu = (n - 1) / (1 + 2 * float(np.sum(true[1:] ** 2)))
    dof = R.EffectiveDof(n, nu, int(k[-1]), True, true, nu)  # the true autocorrelation
    _, _, l1, l2 = band_limits(settings)
    c5 = R.oc_criterion5(nu, settings)
    combined, _, _ = R.simulate_oc(dof, settings, (l1, l2), centered=True, seed=4, criterion5=c5)
    assert combined.shortened and combined.nu_simulated == pytest.approx(nu, rel=0.05)
    ratios = (0.9, 0.95, 1.0, 1.05, 1.1)
    good = bad = SIGMA_MAX**2 + SIGMA_REF_MAX**2
    allowed = n * (1 - settings.p)
    withheld = np.zeros(len(ratios))
    reps, rng = 600, np.random.default_rng(99)
    for _ in range(reps // 100):
        w = rng.standard_normal((100, n))
        w[:, 1:] *= math.sqrt(1 - rho**2)
        y = lfilter([1.0], [1.0, -rho], w, axis=1)
        y -= y.mean(axis=1, keepdims=True)
        s2 = np.square(y).sum(axis=1) / (n - 1)
        a = np.abs(y)
        for j, ratio in enumerate(ratios):
            sd = math.hypot(ratio * SIGMA_MAX, SIGMA_REF_MAX)
            g5 = s2 * sd**2 <= good
            g6 = (a > l2 / sd).sum(axis=1) <= allowed
            b6 = (a > l1 / sd).sum(axis=1) > allowed
            withheld[j] += np.count_nonzero(g5 & ~(g6 & ~b6 & (s2 * sd**2 <= bad)))
    withheld /= reps
    for j, ratio in enumerate(ratios):
        i = R.OC_RATIOS.index(ratio)
        mc = c5.p_good[i] - combined.p_good[i]
        # sd of the difference of the two estimates ≈ 0.015 at a share of 0.06
        assert mc == pytest.approx(withheld[j], abs=0.05), ratio
    i1 = R.OC_RATIOS.index(1.0)
    assert withheld[ratios.index(1.0)] > 0.03 and c5.p_good[i1] - combined.p_good[i1] > 0.03


def test_count6_of_white_noise_is_binomial():
    settings = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7, p=0.997)
    n = 6000
    x = np.random.default_rng(2).normal(0, 0.12, n)
    r = analyze_run(run_of(x), settings)
    c = r.risk.count6
    d1 = SIGMA_MAX**2 + SIGMA_REF_MAX**2  # σ = σ_max exactly, σ_ref = σ_ref,max
    _, _, l1, l2 = band_limits(settings)
    p1, p2 = 2 * stats.norm.sf(l1 / math.sqrt(d1)), 2 * stats.norm.sf(l2 / math.sqrt(d1))
    assert c.n_plus_expected == pytest.approx(n * p1, rel=0.05)
    assert c.n_plus_plus_expected == pytest.approx(n * p2, rel=0.05)
    assert c.n_plus_plus_sd == pytest.approx(math.sqrt(n * p2 * (1 - p2)), rel=0.15)
    allowed = math.floor(n * 0.003 + 1e-9)
    assert c.p_exceed_allowed == pytest.approx(stats.binom.sf(allowed, n, p2), abs=0.05)


def test_count6_spread_grows_with_correlation():
    settings = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=1.0, p=0.99)
    white = analyze_run(run_of(np.random.default_rng(1).normal(0, 0.12, 8000)), settings).risk.count6
    red = analyze_run(run_of(ar1(8000, 0.99, 1, 0.12)), settings).risk.count6
    assert red.n_plus_expected == pytest.approx(white.n_plus_expected, rel=0.15)
    assert red.n_plus_plus_sd > 3 * white.n_plus_plus_sd


def test_monte_carlo_is_reproducible_and_bounded_on_a_long_run():
    x = ar1(1_000_000, 0.995, 9, 0.12)
    settings = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7, diagnostics=False)
    a = analyze_run(run_of(x, rate=100.0), settings).risk
    b = analyze_run(run_of(x, rate=100.0), settings).risk
    assert a == b
    assert a.oc.combined.series_length == R.SIM_LENGTH and a.oc.combined.replicas >= 400
    assert "1\u202f000\u202f000" in a.oc.note  # the run's n, grouped


# --- warnings and the sentence ---------------------------------------------------------------------


def test_demo_run4_has_no_risk_figure_and_says_why(demo_trial):
    """run4's ν̂ (about 12) comes from an autocorrelation so uncertain that no allowance for its error
    calibrates the bootstrap's tails: not available, never a figure."""
    r4 = demo_trial.run("run4")
    assert r4.verdict is Verdict.GOOD and r4.paper_verdict is Verdict.GOOD and r4.risk is None
    assert "too few independent stretches for the decision risk to be calibrated" in r4.risk_reason
    assert "Decision risk not available: " in R.risk_sentence(r4, demo_trial.settings)
    for name in ("run1", "run2", "run3"):
        assert demo_trial.run(name).risk.warnings == ()
    assert demo_trial.run("run3").risk.sentence.startswith("BAD with a < 0.01 % risk")


def test_a_correlated_run_near_the_limit_shows_the_risk_warnings():
    # AR(1), ρ = 0.985 over 1500 samples (ν ≈ 23), D̃x at 0.9 × the GOOD limit: GOOD, but uncertain
    good = SIGMA_MAX**2 + 0.7**2 * SIGMA_REF_MAX**2
    x = ar1(1500, 0.985, 5)
    x = (x - x.mean()) / x.std(ddof=1) * math.sqrt(0.9 * good)
    r = analyze_run(run_of(x), Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7, diagnostics=False))
    k = r.risk
    assert r.verdict is Verdict.GOOD and k.nu_eff < 30 and k.verdict_risk > 0.05
    # the risk by hand from what is reported: F_ν(ν·D̃x/(b·G))
    assert k.verdict_risk == pytest.approx(
        stats.chi2.cdf(k.nu_eff * r.variance / k.bias_factor / good, k.nu_eff)
    )
    assert any("uncertain" in w and "above the acceptable risk 5 %" in w for w in k.warnings)
    assert any("effective degrees of freedom" in w for w in k.warnings)
    assert set(k.warnings) <= set(r.warnings)
    assert k.sentence.startswith("GOOD with a ") and "consumer's risk" in k.sentence


def test_warning_when_criterion_6_tolerates_no_sample():
    x = np.random.default_rng(3).normal(0, 0.05, 200)  # n(1 − P) = 0.6
    r = analyze_run(run_of(x), Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX)))
    assert any("n·(1 − P) = 0.6 < 1" in w for w in r.risk.warnings)


# --- decision rule --------------------------------------------------------------------------------


def test_paper_rule_is_the_default_and_changes_no_verdict(demo_trial):
    assert Settings(Norms(1, 1)).decision_rule == "paper"
    assert [r.verdict for r in demo_trial.runs] == [
        Verdict.GOOD,
        Verdict.UNDECIDED,
        Verdict.BAD,
        Verdict.GOOD,
    ]
    off = analyze_trial(demo_runs(), Settings.from_dict(dict(DEMO_SETTINGS, risk=False)))
    for a, b in zip(demo_trial.runs, off.runs, strict=True):
        assert (a.verdict, a.reason, a.criterion5, a.criterion6) == (
            b.verdict,
            b.reason,
            b.criterion5,
            b.criterion6,
        )
        assert b.risk is None
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.8, diagnostics=False)
    for seed in range(12):
        spec = RunSpec(
            "s", duration_s=600, sigma_ts=0.06 + 0.006 * seed, tau_ts_s=20.0 * (seed % 3), seed=seed
        )
        run = simulate_run(spec)
        on, plain = analyze_run(run, s), analyze_run(run, s.with_changes(risk=False))
        assert (on.verdict, on.reason) == (plain.verdict, plain.reason)
        assert on.paper_verdict is on.verdict


def test_risk_guarded_rule_makes_risky_verdicts_undecided_and_says_why():
    runs = demo_runs()
    tr = analyze_trial(runs, Settings.from_dict(dict(DEMO_SETTINGS, decision_rule="risk-guarded")))
    assert [r.verdict for r in tr.runs] == [Verdict.GOOD, Verdict.UNDECIDED, Verdict.BAD, Verdict.UNDECIDED]
    r4 = tr.run("run4")
    assert r4.paper_verdict is Verdict.GOOD and r4.decision_rule == "risk-guarded"
    assert r4.reason.startswith(
        "UNDECIDED — run4 (risk-guarded decision rule): the paper's criteria say GOOD"
    )
    # no figure to guard it with (ν̂ too small to calibrate): not GOOD under this rule
    assert "but the decision risk is not available" in r4.reason and r4.risk is None
    assert "too few independent stretches" in r4.reason
    # a BAD with too few degrees of freedom: D̃x just above σ_max² + σ_ref,max²
    bad = SIGMA_MAX**2 + SIGMA_REF_MAX**2
    x = ar1(5000, 0.998, 4)
    x = (x - x.mean()) / x.std(ddof=1) * math.sqrt(1.05 * bad)
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), p=0.95, diagnostics=False)
    paper = analyze_run(run_of(x), s)
    guarded = analyze_run(run_of(x), s.with_changes(decision_rule="risk-guarded"))
    assert paper.verdict is Verdict.BAD and paper.risk.p_below_bad_limit > 0.05
    assert guarded.verdict is Verdict.UNDECIDED and "within the BAD limit" in guarded.reason
    with pytest.raises(ValueError, match="decision_rule"):
        Settings(Norms(1, 1), decision_rule="lenient")


# --- calibration ----------------------------------------------------------------------------------


def _calibration_trials(rho: float, n: int, ratios: list[float], seed: int) -> np.ndarray:
    """(wrong, good, risk, naive risk) per trial: AR(1) differences of n samples with the true ratio
    σ_TS/σ_max given, prepared as the analysis does; GOOD by criterion (5); wrong when the true D_x
    is at or above the GOOD limit; risk with the reported ν, naive with ν = n − 1."""
    settings = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=1.0, diagnostics=False, risk=False)
    good = SIGMA_MAX**2 + SIGMA_REF_MAX**2
    rows = []
    for i, ratio in enumerate(ratios):
        x = ar1(n, rho, seed + i, math.hypot(ratio * SIGMA_MAX, SIGMA_REF_MAX))
        prep = prepare(run_of(x), settings)
        dof = R.calibrate(R.effective_dof(prep.series.x, prep.mean), prep.variance)
        # no figure (ν̂ too small to calibrate) is never a risk ≤ r: NaN
        risk = (
            R.conformance(prep.variance / dof.bias_used, dof.nu, settings)[0]
            if dof.reason is None
            else np.nan
        )
        naive = R.chi2_cdf((prep.n - 1) * prep.variance / good, prep.n - 1)
        rows.append((ratio >= 1.0, prep.variance <= good, risk, naive))
    return np.array(rows)


@pytest.mark.parametrize(("rho", "n"), [(0.9, 400)])
def test_reported_risk_is_calibrated_on_correlated_errors(rho, n):
    """Item 5: AR(1) errors with ν ≈ 40, M = 1, σ_ref = σ_ref,max; ν_eff and b from the bootstrap.

    At the GOOD limit itself (ratio 1.0, the worst case) and beyond it (1.1), a wrong GOOD with
    reported risk ≤ r comes in at most r + tolerance of the runs; and with true ratios spread as the
    Jeffreys prior assumes (log-uniform over the OC's 0.5-2), the share of wrong GOODs among GOODs
    with risk ≤ r is at most r + tolerance. Tolerance: 0.012 + 3 binomial standard errors of the
    share measured here, √(r(1 − r)/N). With ν̂ at face value, at the limit and r = 5 %, 10 % of
    the runs were wrong GOODs; the naive ν = n − 1 is the control that must fail. (The acceptance
    of issue 24 at ν ≈ 10, 50, 500 and on AR(2): tests/test_risk_calibration.py.)"""
    rng = np.random.default_rng(round(rho * 1000) + n)
    limit, beyond = (
        _calibration_trials(rho, n, [1.0] * 200, 1000),
        _calibration_trials(rho, n, [1.1] * 100, 5000),
    )
    spread = _calibration_trials(rho, n, list(np.exp(rng.uniform(math.log(0.5), math.log(2.0), 300))), 9000)
    for r in (0.01, 0.02, 0.05, 0.1, 0.2):
        for trials in (limit, beyond):
            share = float(np.mean((trials[:, 1] > 0) & (trials[:, 2] <= r)))
            assert share <= r + 0.012 + 3 * math.sqrt(r * (1 - r) / len(trials)), (r, share, len(trials))
        sel = (spread[:, 1] > 0) & (spread[:, 2] <= r)
        if r < 0.05 and sel.sum() < 20:  # too few so confident GOODs to measure a share at 1-2 %
            continue
        assert sel.sum() >= 20
        wrong = float(spread[sel, 0].mean())
        assert wrong <= r + 0.012 + 3 * math.sqrt(r * (1 - r) / sel.sum()), (r, wrong, int(sel.sum()))
    # the control: ν = n − 1 calls most runs at the limit safe GOODs
    assert np.mean((limit[:, 1] > 0) & (limit[:, 3] <= 0.05)) > 0.2


# --- planner --------------------------------------------------------------------------------------


def _bisect_duration(settings, rate, tau, ratio_good, ratio_bad, risk):
    e = settings.effective()
    rho2 = math.exp(-2 / (rate * tau)) if tau > 0 else 0.0
    g = (1 + rho2) / (1 - rho2)
    good = e.sigma_max**2 + settings.m**2 * e.sigma_ref_max**2
    bad = e.sigma_max**2 + e.sigma_ref_max**2

    rho = math.exp(-1 / (rate * tau)) if tau > 0 else 0.0

    def bias(n):
        # E[s²]/σ² of AR(1) about the mean: 1 − 2/(n(n − 1))·Σ_{k<n} (n − k)ρ^k, the sum in closed form
        if rho == 0.0:
            return 1.0
        s = rho * (n - n * rho - 1 + rho**n) / (1 - rho) ** 2
        return 1 - 2 * s / (n * (n - 1))

    def ok(n):
        nu, b = (n - 1) / g, bias(n)
        dg = ((ratio_good * e.sigma_max) ** 2 + e.sigma_ref**2) * b
        db = ((ratio_bad * e.sigma_max) ** 2 + e.sigma_ref**2) * b
        return stats.chi2.cdf(nu * good / dg, nu) >= 1 - risk and stats.chi2.sf(nu * bad / db, nu) >= 1 - risk

    lo, hi = g + 2, g + 2
    while not ok(hi):
        lo, hi = hi, hi * 1.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi / rate


@pytest.mark.parametrize(
    ("m", "tau", "rate", "ratio_good", "ratio_bad", "risk", "sigma_ref"),
    [
        (1.0, 60.0, 10.0, 0.8, 1.2, 0.05, None),
        (0.7, 60.0, 10.0, 0.8, 1.2, 0.05, None),
        (1.0, 0.0, 1.0, 0.8, 1.2, 0.05, None),
        (0.9, 300.0, 100.0, 0.7, 1.3, 0.01, 0.05),
        (1.0, 2.0, 1.0, 0.9, 1.1, 0.1, None),
    ],
)
def test_plan_agrees_with_a_bisection_on_the_closed_form(
    m, tau, rate, ratio_good, ratio_bad, risk, sigma_ref
):
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX, sigma_ref), m=m)
    plan = R.plan_trial(
        s, rate, correlation_time_s=tau, ratio_good=ratio_good, ratio_bad=ratio_bad, risk=risk
    )
    assert plan.reachable
    assert plan.duration_s == pytest.approx(
        _bisect_duration(s, rate, tau, ratio_good, ratio_bad, risk), rel=0.02
    )
    # the length comes from criterion (5) in closed form; the reported pair is the full verdict's
    assert plan.p_good_criterion5 >= 1 - risk and plan.p_bad_criterion5 >= 1 - risk
    assert plan.p_good_at_ratio_good <= plan.p_good_criterion5 + 1e-12
    assert plan.p_bad_at_ratio_bad >= plan.p_bad_criterion5 - 1e-12
    d = plan.to_dict()
    assert set(d) == {
        "reachable",
        "bias_factor",
        "practical",
        "duration_s",
        "n",
        "nu",
        "p_good_at_ratio_good",
        "p_bad_at_ratio_bad",
        "mc_se",
        "criterion5",
        "reason",
    }
    assert set(d["mc_se"]) == {"p_good_at_ratio_good", "p_bad_at_ratio_bad", "replicas"}
    assert len(plan.oc.p_good) == len(plan.sigma_ratio)


def test_plan_reports_the_full_verdict_as_a_direct_simulation_of_both_criteria_finds():
    """Issue 24, item 6: P(GOOD), P(BAD) of (5) and (6) at the planned length, with their MC SE."""
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7, p=0.99)
    rate, tau = 1.0, 2.0
    plan = R.plan_trial(s, rate, correlation_time_s=tau, ratio_good=0.7, ratio_bad=1.3)
    assert plan.reachable and plan.replicas >= R.MIN_REPLICAS
    rho = math.exp(-1 / (rate * tau))
    reps = 3000
    p_good, _ = _direct_verdicts(rho, plan.n, 0.7, s, reps, 11)
    _, p_bad_good = _direct_verdicts(rho, plan.n, 1.3, s, reps, 12)
    for got, se, want in (
        (plan.p_good_at_ratio_good, plan.mc_se_good, p_good),
        (plan.p_bad_at_ratio_bad, plan.mc_se_bad, p_bad_good),
    ):
        spread = math.sqrt(se**2 + max(want * (1 - want), 1e-4) / reps)
        assert abs(got - want) <= 3.5 * spread + 0.005, (got, se, want)
    # criterion (6) bites here: the full verdict's P(GOOD) lies well below criterion (5)'s
    assert plan.p_good_criterion5 - plan.p_good_at_ratio_good > 3 * plan.mc_se_good > 0
    d = plan.to_dict()
    assert d["mc_se"]["p_good_at_ratio_good"] == plan.mc_se_good and d["mc_se"]["replicas"] == plan.replicas
    assert d["criterion5"]["p_good_at_ratio_good"] == plan.p_good_criterion5
    assert f"{R.percent(plan.p_good_at_ratio_good)} ± {100 * plan.mc_se_good:.2g} points" in plan.reason
    assert "criterion (6) takes P(GOOD) below 95 %" in plan.reason
    assert " 0 %" not in plan.reason and "100 %" not in plan.reason
    # the same plan twice: the same Monte Carlo (seeded from the plan)
    assert R.plan_trial(s, rate, correlation_time_s=tau, ratio_good=0.7, ratio_bad=1.3) == plan


def test_plan_over_24_h_is_reachable_but_impractical_and_says_what_would_shorten_it():
    """Issue 24, item 6: τ = 3000 s at 10 Hz needs ν ≈ 109, i.e. about 109·τ ≈ 91 h of data."""
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=1.0)
    plan = R.plan_trial(s, 10.0, correlation_time_s=3000.0)
    assert plan.reachable and plan.practical is False
    assert plan.duration_s > 86_400
    assert plan.duration_s == pytest.approx(_bisect_duration(s, 10.0, 3000.0, 0.8, 1.2, 0.05), rel=0.02)
    d = plan.to_dict()
    assert d["practical"] is False and d["reachable"] is True
    assert "Impractical: longer than 24 h" in plan.reason
    assert "a higher sample rate would not help" in plan.reason
    # each suggested setting, as printed, brings the plan within 24 h (and the bisection agrees)
    rg = float(re.search(r"ratio_good of at most ([0-9.]+)", plan.reason).group(1))
    rb = float(re.search(r"ratio_bad of at least ([0-9.]+)", plan.reason).group(1))
    risk = float(re.search(r"risk of at least ([0-9.]+)", plan.reason).group(1))
    for kw in ({"ratio_good": rg, "ratio_bad": rb}, {"risk": risk}):
        shorter = R.plan_trial(s, 10.0, correlation_time_s=3000.0, **kw)
        assert shorter.practical is True and shorter.duration_s <= 86_400, kw
        full = {"ratio_good": 0.8, "ratio_bad": 1.2, "risk": 0.05, **kw}
        assert (
            _bisect_duration(s, 10.0, 3000.0, full["ratio_good"], full["ratio_bad"], full["risk"])
            <= 86_400 * 1.01
        )
    # and they are not far from enough: a hair less does not do it
    assert not R.plan_trial(s, 10.0, correlation_time_s=3000.0, risk=risk * 0.97).practical


def test_plan_suggests_m_when_good_sets_the_length_and_the_rate_for_white_errors():
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7)
    plan = R.plan_trial(s, 0.002, correlation_time_s=0.0, ratio_good=0.75, ratio_bad=1.5)
    assert plan.practical is False and plan.duration_s > 86_400
    assert "a higher sample rate would shorten it" in plan.reason
    m = float(re.search(r"an M of at least ([0-9.]+)", plan.reason).group(1))
    assert 0.7 < m <= 1.0
    assert R.plan_trial(
        s.with_changes(m=m), 0.002, correlation_time_s=0.0, ratio_good=0.75, ratio_bad=1.5
    ).practical


def test_plan_under_24_h_is_practical_and_unreachable_is_null():
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=1.0)
    plan = R.plan_trial(s, 10.0, correlation_time_s=60.0)
    assert plan.practical is True and plan.duration_s < 86_400 and "impractical" not in plan.reason
    assert plan.to_dict()["practical"] is True
    no = R.plan_trial(
        Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7), 10.0, correlation_time_s=5.0, ratio_good=0.83
    )
    assert not no.reachable and no.practical is None and no.to_dict()["practical"] is None


def test_plan_says_when_the_dead_zone_makes_good_unreachable_and_what_would():
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7)
    # GOOD needs (r·0.1)² + 0.08² < 0.1² + 0.49·0.08²: r < 0.8207
    r_star = math.sqrt(SIGMA_MAX**2 + 0.49 * SIGMA_REF_MAX**2 - SIGMA_REF_MAX**2) / SIGMA_MAX
    bad = R.plan_trial(s, 10.0, correlation_time_s=5.0, ratio_good=0.83)
    assert not bad.reachable and bad.duration_s is None
    assert (
        "GOOD is unreachable" in bad.reason
        and f"below {r_star:.3g}" in bad.reason
        and "M above" in bad.reason
    )
    assert R.plan_trial(s, 10.0, correlation_time_s=5.0, ratio_good=0.81).reachable
    no_bad = R.plan_trial(s, 10.0, correlation_time_s=5.0, ratio_bad=1.0)
    assert not no_bad.reachable and "BAD is unreachable" in no_bad.reason


def test_plan_from_a_measured_run_matches_the_ar1_plan():
    rate, tau = 10.0, 30.0
    x = ar1(200_000, math.exp(-1 / (rate * tau)), 8, 0.12)
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=1.0)
    measured = R.measure_correlation(run_of(x, rate=rate), s)
    assert measured.rate_hz == pytest.approx(rate)
    a = R.plan_trial(s, rate, measured=measured)
    b = R.plan_trial(s, rate, correlation_time_s=tau)
    assert a.duration_s == pytest.approx(b.duration_s, rel=0.25)
    # the full verdict on the measured ACF (taken at the planned lags) is the AR(1)'s, within its MC
    assert a.replicas and a.p_good_at_ratio_good == pytest.approx(b.p_good_at_ratio_good, abs=0.05)
    assert a.p_bad_at_ratio_bad == pytest.approx(b.p_bad_at_ratio_bad, abs=0.05)
    # at another rate the measured ACF is resampled in time, not in lags
    c, e = R.plan_trial(s, 1.0, measured=measured), R.plan_trial(s, 1.0, correlation_time_s=tau)
    assert c.p_good_at_ratio_good == pytest.approx(e.p_good_at_ratio_good, abs=0.05)


# --- CLI ------------------------------------------------------------------------------------------


PLAN_ARGS = ["plan", "--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--rate", "10"]


def test_cli_plan_json_and_summary(capsys, tmp_path):
    args = [*PLAN_ARGS, "--correlation-time", "60"]
    assert main([*args, "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX))
    assert d == R.plan_trial(s, 10.0, correlation_time_s=60.0).to_dict()
    assert d["reachable"] is True and d["n"] == round(d["duration_s"] * 10)
    out = tmp_path / "plan.json"
    assert main([*args, "--json", str(out)]) == 0
    assert "Reachable. A run of" in capsys.readouterr().out
    assert json.loads(out.read_text()) == d


def test_cli_plan_over_24_h_says_impractical(capsys):
    args = [*PLAN_ARGS, "--correlation-time", "3000"]
    assert main([*args, "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["reachable"] is True and d["practical"] is False and d["duration_s"] > 86_400
    assert main(args) == 0
    out = capsys.readouterr().out
    assert out.startswith("Reachable but impractical. A run of") and "Impractical: longer than 24 h" in out
    assert "ratio_bad of at least" in out and "a higher sample rate would not help" in out


@pytest.mark.parametrize(
    "extra",
    [
        ["--correlation-time", "-1"],
        ["--correlation-time", "abc"],
        [],
        ["--correlation-time", "5", "--from", "x.csv"],
        ["--correlation-time", "5", "--risk", "0.7"],
        ["--from", "does-not-exist.csv"],
    ],
)
def test_cli_plan_bad_input_is_one_line_and_exit_2(capsys, extra):
    code = main(["plan", "--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--rate", "10", *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "error" in err and "Traceback" not in err


def test_cli_analyze_risk_options(capsys):
    from heading_gui.resources import demo_dir

    project = str(demo_dir() / "demo.hgtrial")
    assert main(["analyze", project, "--json", "-", "--no-risk"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert all(r["risk"] is None for r in d["runs"]) and d["worst"]["risk"] is None
    assert main(["analyze", project, "--json", "-", "--decision-rule", "risk-guarded"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["settings"]["decision_rule"] == "risk-guarded"
    assert [r["verdict"] for r in d["runs"]] == ["good", "undecided", "bad", "undecided"]
    assert main(["analyze", project]) == 0
    table = capsys.readouterr().out
    assert "risk run3: BAD with a" in table


# --- simulator ------------------------------------------------------------------------------------


def test_simulator_ar1_errors_have_the_time_constant_and_the_marginal():
    spec = RunSpec("a", duration_s=20_000, rate_hz=1.0, sigma_ts=0.1, sigma_rs=0.001, tau_ts_s=20.0, seed=3)
    run = simulate_run(spec)
    r = analyze_run(run, Settings(Norms(0.1, 0.001), diagnostics=False, risk=False))
    x = r.series.x - r.mean
    rho1 = float(np.dot(x[:-1], x[1:]) / np.dot(x, x))
    assert rho1 == pytest.approx(math.exp(-1 / 20.0), abs=0.01)
    assert r.sigma_ts == pytest.approx(0.1, rel=0.1)
    uni = simulate_run(replace(spec, ts_model="uniform"))
    xu = ((uni.ts - uni.rs + 180) % 360) - 180
    assert np.abs(xu).max() <= math.sqrt(3) * 0.1 + 0.01  # still U(−√3σ, √3σ)


def test_simulator_schuler_oscillation_adds_its_variance_at_84_4_minutes():
    base = RunSpec("s", duration_s=6 * 5064.0, rate_hz=0.5, sigma_ts=0.01, sigma_rs=0.01, seed=5, yaw_amp=0.0)
    plain, osc = simulate_run(base), simulate_run(replace(base, schuler_amp=0.2))
    np.testing.assert_array_equal(plain.rs, osc.rs)
    extra = ((osc.ts - plain.ts + 180) % 360) - 180
    t = osc.t
    # a sinusoid of period 84.4 min and some phase: least squares on sin/cos leaves nothing
    a = np.column_stack([np.sin(2 * np.pi * t / 5064.0), np.cos(2 * np.pi * t / 5064.0)])
    coef, *_ = np.linalg.lstsq(a, extra, rcond=None)
    assert math.hypot(*coef) == pytest.approx(0.2, rel=1e-6)
    assert np.abs(extra - a @ coef).max() < 1e-6


# --- presentation (issue 24, item 7) ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("p", "text"),
    [
        (0.0, "< 0.01 %"),
        (5e-5, "< 0.01 %"),
        (1e-4, "0.01 %"),
        (0.0312, "3.1 %"),
        (0.52, "52 %"),
        (0.994, "99 %"),
        (0.997, "99.7 %"),
        (0.9996, "99.96 %"),
        (0.99995, "> 99.99 %"),
        (1.0, "> 99.99 %"),
    ],
)
def test_percent_is_never_0_or_100(p, text):
    assert R.percent(p) == text


def test_percent_never_rounds_to_a_certainty_on_a_fine_grid():
    for p in np.concatenate([np.linspace(0.0, 1e-3, 1001), np.linspace(0.99, 1.0, 10001)]):
        s = R.percent(float(p))
        number = s.removeprefix("< ").removeprefix("> ").removesuffix(" %")
        assert 0.0 < float(number) < 100.0, (p, s)
        # a shown number rounds the probability: within half a unit of its last digit
        if not s.startswith(("<", ">")):
            decimals = len(number.partition(".")[2])
            assert abs(float(number) - 100 * p) <= 0.5 * 10**-decimals + 1e-9, (p, s)


@pytest.mark.parametrize(
    ("v", "text"), [(1.77, "1.77"), (52.44, "52.4"), (860.2, "860"), (4321.6, "4\u202f322")]
)
def test_degrees_of_freedom_have_one_format(v, text):
    from heading_gui.analysis.table import format_cell
    from heading_gui.analysis.units import format_dof

    assert format_dof(v) == text
    assert format_cell("nu_eff", v) == text


# --- the acceptable decision risk (issue 24, item 3) --------------------------------------------------


def test_risk_limit_is_a_validated_setting_and_leaves_old_digests_alone():
    import hashlib

    from heading_gui.analysis.settings import SettingsError

    s = Settings.from_dict(DEMO_SETTINGS)
    assert s.risk_limit == 0.05
    for bad in (0, 0.0, -0.01, 0.5000001, 1.0, math.nan, math.inf, True, "0.05", None):
        with pytest.raises(SettingsError) as e:
            replace(s, risk_limit=bad)
        assert e.value.field == "risk_limit"
    assert replace(s, risk_limit=0.5).risk_limit == 0.5
    d = replace(s, risk_limit=0.01).to_dict()
    assert d["risk_limit"] == 0.01 and Settings.from_dict(d).risk_limit == 0.01
    old = s.to_dict()
    del old["risk_limit"]  # a project written before the setting existed
    assert Settings.from_dict(old) == s

    def by_hand(d: dict) -> str:
        d = json.loads(json.dumps(d))
        del d["norms"]["unit"], d["effective_norms"]["unit"]
        if d.pop("imo_a424") is not False:  # off, it is left out as it was before it existed
            raise AssertionError("imo_a424 on in a risk_limit test")
        return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()

    # at its default the key is not in the digest (the digest of an old project stays), else it is
    assert s.digest() == by_hand(old)
    assert replace(s, risk_limit=0.01).digest() == by_hand(d) != s.digest()


def _two_percent_run() -> Run:
    """White differences, n = 2000, D̃x 6 % below the GOOD limit 0.0164: GOOD with a risk of ≈ 2 %,
    above 1 − P = 0.3 % and below the default acceptable risk 5 %."""
    x = np.random.default_rng(0).standard_normal(2000)
    return run_of((x - x.mean()) / x.std(ddof=1) * 0.124)


def test_risk_guarded_rule_and_warnings_use_the_risk_limit_not_1_minus_p():
    run = _two_percent_run()
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=1.0, p=0.997)
    paper = analyze_run(run, s)
    k = paper.risk
    good = SIGMA_MAX**2 + SIGMA_REF_MAX**2  # M = 1: the GOOD limit is the BAD limit
    risk = float(stats.chi2.cdf(k.nu_eff * paper.variance / k.bias_factor / good, k.nu_eff))
    assert k.verdict_risk == pytest.approx(risk, rel=1e-9)
    assert 1 - s.p < risk < 0.05 and paper.verdict is Verdict.GOOD
    assert not any("uncertain" in w for w in k.warnings)
    kept = analyze_run(run, replace(s, decision_rule="risk-guarded"))
    assert kept.verdict is Verdict.GOOD  # 2 % ≤ 5 %: under 1 − P = 0.3 % it was UNDECIDED
    strict = replace(s, decision_rule="risk-guarded", risk_limit=risk / 2)
    r = analyze_run(run, strict)
    assert r.verdict is Verdict.UNDECIDED and r.paper_verdict is Verdict.GOOD
    assert f"above the acceptable risk {R.percent(risk / 2)}" in r.reason
    flagged = analyze_run(run, replace(s, risk_limit=risk / 2))  # the paper's rule: GOOD, flagged
    assert flagged.verdict is Verdict.GOOD
    assert any(
        "uncertain" in w and f"above the acceptable risk {R.percent(risk / 2)}" in w
        for w in flagged.risk.warnings
    )
    loose = analyze_run(run, replace(s, decision_rule="risk-guarded", risk_limit=risk * 1.01))
    assert loose.verdict is Verdict.GOOD


def test_paper_verdicts_do_not_depend_on_the_risk_limit(demo_trial):
    runs = demo_runs()
    paper = [r.verdict for r in demo_trial.runs]
    for limit in (0.001, 0.05, 0.5):
        s = replace(demo_trial.settings, risk_limit=limit)
        assert [r.verdict for r in analyze_trial(runs, s).runs] == paper
        guarded = analyze_trial(runs, replace(s, decision_rule="risk-guarded"))
        assert [r.paper_verdict for r in guarded.runs] == paper


# --- σ_TS's upper bound with M < 1 (issue 24, item 4) ---------------------------------------------------


@pytest.mark.parametrize(("m", "known"), [(0.7, None), (1.0, None), (0.7, 0.05)])
def test_sigma_ts_bound_takes_the_worst_sigma_ref_the_norm_allows(m, known):
    """σ_ref ∈ [M·σ_ref,max, σ_ref,max] without a known σ_ref: the bound √(ν·D̃x/χ²_{ν;1−P} − σ_ref²)
    is largest at σ_ref = M·σ_ref,max; a known σ_ref is used as given."""
    settings = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX, sigma_ref=known), m=m, p=0.95)
    r = analyze_run(run_of(ar1(20_000, 0.98, 11, 0.115)), settings)
    k = r.risk
    nu, d = k.nu_eff, r.variance / k.bias_factor  # the χ² figures take D̃x/b
    q = stats.chi2.ppf(0.05, nu)
    sr = known if known is not None else m * SIGMA_REF_MAX
    assert k.sigma_ts_upper == pytest.approx(math.sqrt(nu * d / q - sr**2), rel=1e-9)
    # never below the bound at σ_ref,max (the old one), and above it exactly when M < 1 and unknown
    at_max = math.sqrt(nu * d / q - SIGMA_REF_MAX**2)
    if known is None and m < 1:
        assert k.sigma_ts_upper > at_max * (1 + 1e-6)
        assert "M·σ_ref,max = 0.056°" in k.sentence and "the largest bound" in k.sentence
    elif known is None:
        assert k.sigma_ts_upper == pytest.approx(at_max, rel=1e-12)
    else:
        assert "with the known σ_ref = 0.05°" in k.sentence
    # the point estimate σ̂_TS keeps the paper's σ_ref (3): σ_ref,max or the known one
    assert r.sigma_ts == pytest.approx(math.sqrt(r.variance - (known or SIGMA_REF_MAX) ** 2), rel=1e-12)


# --- the trial's risk (issue 24, item 5) ------------------------------------------------------------


def _hand_good_risk(r, settings) -> float:
    """P(D_x > G) by hand (scipy.stats) with the run's reported ν_eff and its conservative D̃x."""
    good = settings.effective().sigma_max ** 2 + settings.m**2 * settings.effective().sigma_ref_max ** 2
    nu = r.risk.nu_eff
    return float(stats.chi2.cdf(nu * r.variance_conservative / r.risk.bias_factor / good, nu))


def _hand_bound(r, settings) -> float:
    nu, b = r.risk.nu_eff, r.risk.bias_factor
    sr = settings.m * settings.norms.sigma_ref_max  # no known σ_ref: M·σ_ref,max (item 4)
    return math.sqrt(max(nu * r.variance_conservative / b / stats.chi2.ppf(1 - settings.p, nu) - sr**2, 0.0))


def test_good_trial_risk_is_one_minus_the_product_and_names_the_riskiest_run():
    # two GOOD runs, white: D̃x at 0.5 and 0.78 × the BAD limit (the GOOD limit is 0.80 × it)
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7, p=0.997)
    t = analyze_trial([_white_run("run1", 0.5, 11), _white_run("run4", 0.78, 12)], s)
    assert t.verdict is Verdict.GOOD
    r1, r4 = (_hand_good_risk(t.run(n), s) for n in ("run1", "run4"))
    assert r1 < r4 and r4 > 1e-3
    tr = t.trial_risk
    assert tr.verdict_risk == pytest.approx(1 - (1 - r1) * (1 - r4), rel=1e-9)
    assert tr.riskiest_run == "run4" and tr.run_risk == pytest.approx(r4, rel=1e-9)
    d = json.loads(json.dumps(t.to_dict(), allow_nan=False))
    assert set(d["trial_risk"]) == {"verdict_risk", "riskiest_run", "method"}
    assert d["trial_risk"]["riskiest_run"] == "run4" and "independent" in d["trial_risk"]["method"]
    # the worst case carries the riskiest run's risk and the loosest σ_TS bound
    assert t.worst.risk_run == "run4" and t.worst.risk is t.run("run4").risk
    bounds = {n: _hand_bound(t.run(n), s) for n in ("run1", "run4")}
    assert t.worst.sigma_ts_upper == pytest.approx(max(bounds.values()), rel=1e-9)
    assert t.worst.sigma_ts_upper_run == max(bounds, key=bounds.get)
    sentence = R.trial_risk_sentence(t)
    assert f"GOOD verdict risk {R.percent(tr.verdict_risk)} over its 2 runs" in sentence
    assert f"riskiest run4: {R.percent(r4)}" in sentence and "independent" in sentence  # not "run run4"
    # the table's worst-case row: the trial's risk and the largest bound; its metadata says whose
    frame = t.to_frame()
    worst = frame.iloc[-1]
    assert worst["verdict risk"] == pytest.approx(tr.verdict_risk, rel=1e-12)
    assert worst["σ_TS upper bound [°]"] == pytest.approx(max(bounds.values()), rel=1e-9)
    from heading_gui.analysis.table import metadata_rows

    meta = {item: value for item, value, _, _ in metadata_rows(frame)}
    assert meta["trial_risk.riskiest_run"] == "run4" and meta["table.risk_run"] == "run4"
    assert meta["trial_risk.verdict_risk"] == pytest.approx(tr.verdict_risk, rel=1e-12)


def _white_run(name: str, ratio: float, seed: int, n: int = 2000) -> Run:
    """White differences whose D̃x is exactly ratio × the BAD limit σ_max² + σ_ref,max²."""
    x = np.random.default_rng(seed).standard_normal(n)
    sd = math.sqrt(ratio * (SIGMA_MAX**2 + SIGMA_REF_MAX**2))
    return run_of((x - x.mean()) / x.std(ddof=1) * sd, name)


def test_bad_trial_risk_is_the_smallest_producers_risk_among_its_bad_runs():
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7, p=0.997)
    t = analyze_trial([_white_run("near", 1.03, 1), _white_run("far", 1.12, 2), _white_run("ok", 0.5, 3)], s)
    assert [r.verdict for r in t.runs] == [
        Verdict.BAD,
        Verdict.BAD,
        Verdict.GOOD,
    ] and t.verdict is Verdict.BAD
    bad = SIGMA_MAX**2 + SIGMA_REF_MAX**2
    hand = {
        n: float(
            stats.chi2.sf(
                t.run(n).risk.nu_eff * t.run(n).variance / t.run(n).risk.bias_factor / bad,
                t.run(n).risk.nu_eff,
            )
        )
        for n in ("near", "far")
    }
    assert hand["far"] < hand["near"]
    tr = t.trial_risk
    assert tr.verdict_risk == pytest.approx(hand["far"], rel=1e-9) and tr.riskiest_run == "far"
    assert t.worst.risk_run == "far"
    assert "run far" in R.trial_risk_sentence(t) and "smallest producer's risk" in tr.method


def test_undecided_trial_has_no_trial_risk_and_a_missing_run_risk_is_never_skipped():
    from heading_gui.analysis.method import _trial_risk

    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=0.7, p=0.997)
    few = _white_run("few", 0.5, 4, n=10)  # too few samples: UNDECIDED, its risk not available
    t = analyze_trial([_white_run("ok", 0.5, 3), few], s)
    assert t.verdict is Verdict.UNDECIDED and t.trial_risk is None
    assert json.loads(json.dumps(t.to_dict(), allow_nan=False))["trial_risk"] is None
    # a GOOD trial one of whose runs has no risk: the trial's risk is not available, and says why
    ok = analyze_trial([_white_run("ok", 0.5, 3), _white_run("ok2", 0.5, 5)], s)
    assert ok.verdict is Verdict.GOOD and ok.trial_risk.verdict_risk is not None
    blind = replace(ok.runs[1], risk=None, risk_reason="too few samples for a verdict")
    tr = _trial_risk((ok.runs[0], blind), Verdict.GOOD)
    assert tr.verdict_risk is None and tr.riskiest_run is None
    assert tr.reason == "run ok2: too few samples for a verdict"
    assert tr.to_dict() == {
        "verdict_risk": None,
        "riskiest_run": None,
        "method": tr.method,
        "reason": tr.reason,
    }
    # the risk off: no trial risk at all
    assert analyze_trial([_white_run("ok", 0.5, 3)], replace(s, risk=False)).trial_risk is None
