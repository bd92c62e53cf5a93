"""The method step by step on hand-computed cases."""

import math
from fractions import Fraction

import numpy as np
import pytest
from scipy import stats

from heading_gui.analysis import Norms, Run, Settings, SettingsError, Verdict, analyze_run, analyze_trial
from heading_gui.analysis.method import AnalysisError, band_limits, prepare
from heading_gui.analysis.units import heading_difference


def run_from_x(x, name="r", rs0=100.0, rate=1.0, **kw):
    x = np.asarray(x, dtype=float)
    t = np.arange(x.size) / rate
    rs = np.full(x.size, rs0)
    return Run(name, t, np.mod(rs + x, 360.0), rs, **kw)


def settings(sigma_max, sigma_ref_max, **kw):
    return Settings(Norms(sigma_max, sigma_ref_max, kw.pop("sigma_ref", None)), diagnostics=False, **kw)


# --- step 1: wrap-around -------------------------------------------------------------------------


def test_differences_wrap_into_minus_180_180():
    x = heading_difference(
        np.array([359.9, 0.1, 180.0, 0.0, 10.0, 179.0]), np.array([0.1, 359.9, 0.0, 180.0, 190.0, 359.0])
    )
    np.testing.assert_allclose(x, [-0.2, 0.2, -180.0, -180.0, -180.0, -180.0], atol=1e-12)
    assert np.all(x >= -180) and np.all(x < 180)


def test_run_crossing_north_has_small_mean():
    ts = np.array([359.95, 0.05, 359.9, 0.1])
    rs = np.array([0.05, 359.95, 0.0, 0.0])
    r = analyze_run(Run("n", np.arange(4.0), ts, rs), settings(1, 1))
    assert r.mean == pytest.approx((-0.1 + 0.1 - 0.1 + 0.1) / 4, abs=1e-12)
    assert r.variance == pytest.approx(np.var([-0.1, 0.1, -0.1, 0.1], ddof=1), rel=1e-9)


# --- steps 3-4: variance and criterion (5), exact equality at the limits ------------------------


def test_criterion5_equality_at_limit_bad_is_not_bad():
    # 3-4-5 triangle: sigma_max^2 + sigma_ref,max^2 = 0.375^2 + 0.5^2 = 0.625^2 exactly in binary.
    r = analyze_run(run_from_x([-0.625, 0.0, 0.625]), settings(0.375, 0.5, m=0.5))
    assert r.variance == 0.390625
    assert r.criterion5.limit_bad == 0.390625
    assert r.criterion5.limit_good == 0.375**2 + 0.25 * 0.25
    assert r.criterion5.verdict is Verdict.UNDECIDED  # in the dead zone, not beyond it


def test_criterion5_equality_at_limit_good_is_good():
    # M * sigma_ref,max = 0.5: the limit (5'') is 0.625^2, hit exactly.
    r = analyze_run(run_from_x([-0.625, 0.0, 0.625]), settings(0.375, 1.0, m=0.5))
    assert r.criterion5.limit_good == r.variance == 0.390625
    assert r.criterion5.verdict is Verdict.GOOD


def test_criterion5_one_ulp_beyond_limit_bad_is_bad_and_m1_has_no_dead_zone():
    a = 0.625 + 2.0**-20
    r = analyze_run(run_from_x([-a, 0.0, a]), settings(0.375, 0.5))
    assert r.variance == a * a
    assert r.criterion5.limit_good == r.criterion5.limit_bad
    assert r.criterion5.verdict is Verdict.BAD
    r = analyze_run(run_from_x([-0.625, 0.0, 0.625]), settings(0.375, 0.5))
    assert r.criterion5.verdict is Verdict.GOOD


def test_sigma_ts_and_confidence_limits_by_hand():
    # D = 0.390625, sigma_ref = 0.5 -> sigma_TS = 0.375; variant C center = mean = 0.
    r = analyze_run(run_from_x([-0.625, 0.0, 0.625]), settings(0.375, 0.5, p=0.95))
    assert r.sigma_ts == 0.375
    z = stats.norm.ppf(0.975)
    assert r.confidence_limits.k == pytest.approx(z, rel=1e-15)
    assert r.confidence_limits.low == pytest.approx(-z * 0.375, rel=1e-15)
    assert r.confidence_limits.up == pytest.approx(z * 0.375, rel=1e-15)
    # A known sigma_ref larger than the scatter: sigma_TS clipped to 0, with a warning.
    r = analyze_run(run_from_x([-0.625, 0.0, 0.625]), settings(0.375, 0.5, sigma_ref=0.7))
    assert r.sigma_ts == 0.0
    assert any("σ_ref" in w for w in r.warnings)
    # Uniform TS: K_TS = sqrt(3) P.
    r = analyze_run(run_from_x([-0.625, 0.0, 0.625]), settings(0.375, 0.5, p=0.95, ts_model="uniform"))
    assert r.confidence_limits.k == pytest.approx(math.sqrt(3) * 0.95, rel=1e-15)


def _prepared_moments(x, **kw):
    """(x, x-bar, D~x) as the analysis computes them in step 3, for the differences x it used."""
    prep = prepare(run_from_x(x, **kw), settings(1.0, 1.0))
    return prep.series.x, prep.mean, prep.variance


def _exact_mean_and_variance(x):
    exact_mean = sum(Fraction(v) for v in x) / len(x)
    return exact_mean, sum((Fraction(v) - exact_mean) ** 2 for v in x) / (len(x) - 1)


def test_large_offset_variance_where_the_one_pass_formula_fails():
    # differences just short of the 180° wrap with a spread of 1e-9°: offset / spread ~ 2e11
    rng = np.random.default_rng(7)
    x, mean, var = _prepared_moments(179.9 + rng.normal(0, 1e-9, 100_000), rs0=0.0)
    exact_mean, exact = _exact_mean_and_variance(x)
    one_pass = (np.sum(x * x) - x.size * np.mean(x) ** 2) / (x.size - 1)
    assert exact == pytest.approx(1e-18, rel=0.05)
    assert var == pytest.approx(float(exact), rel=1e-9)
    assert mean == pytest.approx(float(exact_mean), rel=1e-15)
    assert abs(one_pass - float(exact)) > 1e3 * float(exact)  # garbage: the reason for two passes


def test_variance_matches_exact_rational_arithmetic_to_the_last_digits():
    rng = np.random.default_rng(3)
    x, _, var = _prepared_moments(179.0 + rng.normal(0, 0.01, 2000), rs0=0.0)
    _, exact = _exact_mean_and_variance(x)
    assert var == pytest.approx(float(exact), rel=1e-13)


# --- step 5: criterion (6) with hand-built counts ----------------------------------------------


def _c6_run(n_beyond_star, n_between, n=1000, sigma=(0.3, 0.4), m=1.0, p=0.99):
    s = settings(*sigma, m=m, p=p, variant="A")
    _, _, l1, l2 = band_limits(s)
    x = np.zeros(n)
    # Symmetric pairs keep the mean exactly zero (it doesn't matter in variant A, but it keeps D tidy).
    x[:n_beyond_star] = np.where(np.arange(n_beyond_star) % 2 == 0, 1, -1) * (l1 * 1.001)
    k = n_beyond_star + n_between
    x[n_beyond_star:k] = np.where(np.arange(n_between) % 2 == 0, 1, -1) * (0.5 * (l1 + l2))
    return analyze_run(run_from_x(x), s), l1, l2


def test_band_limits_by_hand():
    s = settings(0.3, 0.4, m=0.5, p=0.99)
    k1, k2, l1, l2 = band_limits(s)
    z = stats.norm.ppf(0.995)
    assert k1 == pytest.approx(z, rel=1e-14) and k2 == pytest.approx(z, rel=1e-14)
    assert l1 == pytest.approx(z * math.sqrt(0.09 + 0.16), rel=1e-14)
    assert l2 == pytest.approx(z * math.sqrt(0.09 + 0.25 * 0.16), rel=1e-14)


def test_criterion6_counts_and_verdicts():
    # n = 1000, P = 0.99: allowed = 10 exactly.
    r, _, _ = _c6_run(10, 0, m=0.5)
    assert (r.criterion6.n_plus, r.criterion6.n_plus_plus, r.criterion6.allowed) == (10, 10, 10.0)
    assert r.criterion6.verdict is Verdict.GOOD
    r, _, _ = _c6_run(11, 0, m=0.5)
    assert r.criterion6.n_plus == 11 and r.criterion6.verdict is Verdict.BAD
    r, _, _ = _c6_run(6, 6, m=0.5)
    assert (r.criterion6.n_plus, r.criterion6.n_plus_plus) == (6, 12)
    assert r.criterion6.verdict is Verdict.UNDECIDED


def test_criterion6_sample_exactly_on_the_band_is_not_counted():
    s = settings(0.3, 0.4, p=0.99, variant="A")
    _, _, l1, _ = band_limits(s)
    r = analyze_run(run_from_x([l1, -l1, 0.0, 0.0], rs0=0.0), s)
    assert r.criterion6.n_plus == 0


def test_allowed_count_is_exact_decimal():
    s = settings(1.0, 1.0, p=0.997)
    r = analyze_run(run_from_x(np.zeros(100_000)), s)
    assert r.criterion6.allowed == 300.0


def test_centers_of_variants_a_b_c_and_pooled_mean():
    rng = np.random.default_rng(1)
    runs = [run_from_x(0.5 + rng.normal(0, 0.1, 2000), "a"), run_from_x(-0.2 + rng.normal(0, 0.1, 1000), "b")]
    pooled = np.concatenate([heading_difference(r.ts, r.rs) for r in runs]).mean()
    ra = analyze_trial(runs, settings(0.1, 0.1, variant="A"))
    rb = analyze_trial(runs, settings(0.1, 0.1, variant="B"))
    rc = analyze_trial(runs, settings(0.1, 0.1, variant="C"))
    assert [r.criterion6.center for r in ra.runs] == [0.0, 0.0]
    assert [r.criterion6.center for r in rb.runs] == pytest.approx([pooled, pooled], rel=1e-12)
    assert [r.criterion6.center for r in rc.runs] == pytest.approx([r.mean for r in rc.runs], rel=0)
    # A: a 0.5° bias puts most samples beyond the bands about zero.
    assert ra.runs[0].criterion6.verdict is Verdict.BAD
    assert any("variant A" in w for w in ra.warnings)
    assert any("variant B" in w for w in rb.warnings)
    assert not any("variant" in w for w in rc.warnings)
    # Confidence limits follow the center.
    assert rb.runs[1].confidence_limits.low == pytest.approx(
        pooled - rb.runs[1].confidence_limits.k * rb.runs[1].sigma_ts
    )


@pytest.mark.parametrize(("delta", "warned"), [(0.06, True), (0.04, False)])
def test_variant_b_chi_square_of_the_run_means_by_hand(delta, warned):
    # Three runs of +-1 alternating about means 0, +delta, -delta (n = 1000 each): D~x = 1000/999,
    # rho1 < 0 so n_eff = n, and every weight 1 / (D~x / n) = 999. chi2 = 999 (0 + 2 delta^2) on
    # 2 degrees of freedom, whose survival function is exp(-chi2 / 2).
    alt = np.tile([1.0, -1.0], 500)
    runs = [run_from_x(m + alt, name) for m, name in ((0.0, "a"), (delta, "b"), (-delta, "c"))]
    tr = analyze_trial(runs, settings(1.0, 1.0, variant="B", p=0.95))
    chi2 = 999 * 2 * delta**2
    p = math.exp(-chi2 / 2)
    assert (p < 0.05) is warned
    msgs = [w for w in tr.warnings if "variant B" in w]
    if warned:
        assert len(msgs) == 1
        assert f"χ² = {chi2:.4g} on 2 degrees of freedom, p = {p:.2g})" in msgs[0]
    else:
        assert msgs == []


def test_step6_combination_and_worst_case():
    good = run_from_x(np.tile([-0.05, 0.05], 500), "good")
    bad = run_from_x(np.tile([-0.3, 0.3], 500), "bad")
    mid = run_from_x(np.tile([-0.125, 0.125], 500), "mid")
    s = settings(0.1, 0.08, m=0.5)
    tr = analyze_trial([good, mid, bad], s)
    v = {r.name: r.verdict for r in tr.runs}
    assert v == {"good": Verdict.GOOD, "mid": Verdict.UNDECIDED, "bad": Verdict.BAD}
    assert tr.worst.verdict is Verdict.BAD and tr.worst.verdict_runs == ("bad",)
    assert tr.worst.variance_run == "bad" and tr.worst.sigma_ts_run == "bad"
    assert tr.worst.variance == pytest.approx(0.09 * 1000 / 999)
    assert tr.worst.low == min(r.confidence_limits.low for r in tr.runs)
    assert tr.worst.up == max(r.confidence_limits.up for r in tr.runs)
    assert tr.worst.reason.startswith("BAD")
    tr2 = analyze_trial([good, mid], s)
    assert tr2.verdict is Verdict.UNDECIDED
    assert "dead zone of criterion (5)" in tr2.worst.reason and "run mid" in tr2.worst.reason


# --- units ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("unit", "f"), [("arcmin", 60.0), ("arcsec", 3600.0), ("mrad", 1000 * math.pi / 180)]
)
def test_units_scale_every_quantity(unit, f):
    rng = np.random.default_rng(5)
    run = run_from_x(0.1 + rng.normal(0, 0.1, 5000))
    deg = analyze_run(run, settings(0.1, 0.08, m=0.8))
    other = analyze_run(run, settings(0.1 * f, 0.08 * f, m=0.8, units=unit))
    assert other.mean == pytest.approx(deg.mean * f, rel=1e-12)
    assert other.variance == pytest.approx(deg.variance * f * f, rel=1e-12)
    assert other.criterion6.limit_star == pytest.approx(deg.criterion6.limit_star * f, rel=1e-12)
    assert other.confidence_limits.up == pytest.approx(deg.confidence_limits.up * f, rel=1e-12)
    assert (other.criterion6.n_plus, other.criterion6.n_plus_plus) == (
        deg.criterion6.n_plus,
        deg.criterion6.n_plus_plus,
    )
    assert other.verdict is deg.verdict


# --- step 2: preprocessing -----------------------------------------------------------------------


def test_trim_exclusions_and_nonfinite_are_dropped_and_counted():
    x = np.zeros(100)
    x[:10] = 5.0  # stabilization transient: trimmed
    x[50:60] = -5.0  # excluded
    ts = np.mod(100 + x, 360)
    ts[70] = np.nan
    run = Run("p", np.arange(100.0), ts, np.full(100, 100.0), excluded=((50.0, 59.0),))
    r = analyze_run(run, settings(1, 1, trim_start=10.0))
    pre = r.preprocessing
    assert (pre.n_trimmed, pre.n_excluded, pre.n_nonfinite, pre.n_used) == (10, 10, 1, 79)
    assert r.mean == 0.0 and r.variance == 0.0
    assert pre.t_start == 10.0 and pre.t_end == 99.0
    assert len(pre.steps) == 3


def test_too_few_samples_is_an_error_naming_the_run():
    with pytest.raises(AnalysisError, match=r"run 'short'.*only 2 samples"):
        analyze_run(run_from_x([0.1, 0.2], "short"), settings(1, 1))


@pytest.mark.parametrize("method", ["poly1", "poly2", "poly3"])
def test_polynomial_drift_removal_recovers_bias_and_sigma(method):
    rng = np.random.default_rng(11)
    t = np.arange(36_000) / 10.0
    bias, sigma = 0.25, 0.05
    u = t / 3600
    degree = int(method[-1])
    drift = 0.3 * u - (0.5 * u**2 if degree >= 2 else 0) + (0.6 * u**3 if degree == 3 else 0)
    run = Run("d", t, np.mod(50 + bias + drift + rng.normal(0, sigma, t.size), 360), np.full(t.size, 50.0))
    raw = analyze_run(run, settings(0.1, 0.01))
    r = analyze_run(run, settings(0.1, 0.01, detrend=method))
    assert r.mean == pytest.approx(bias, abs=4 * sigma / math.sqrt(t.size) * 3)
    assert r.std == pytest.approx(sigma, rel=0.02)
    assert raw.std > 1.2 * sigma  # the drift inflates the scatter when left in
    assert r.preprocessing.detrend_removed_ptp == pytest.approx(np.ptp(drift), rel=0.1)


def test_exponential_drift_removal_recovers_steady_bias_and_sigma():
    rng = np.random.default_rng(12)
    t = np.arange(72_000) / 10.0
    bias, sigma = -0.1, 0.04
    trans = 0.8 * np.exp(-t / 600.0)
    run = Run("e", t, np.mod(10 + bias + trans + rng.normal(0, sigma, t.size), 360), np.full(t.size, 10.0))
    r = analyze_run(run, settings(0.1, 0.01, detrend="exp"))
    assert r.mean == pytest.approx(bias, abs=2e-3)
    assert r.std == pytest.approx(sigma, rel=0.02)
    assert r.preprocessing.detrend_params["tau_s"] == pytest.approx(600.0, rel=0.05)
    assert r.preprocessing.detrend_params["b"] == pytest.approx(0.8, rel=0.03)


# --- settings validation --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"m": 0.0}, "m"),
        ({"m": 1.2}, "m"),
        ({"p": 1.0}, "p"),
        ({"p": 0.0}, "p"),
        ({"p": float("nan")}, "p"),
        ({"variant": "D"}, "variant"),
        ({"units": "rad"}, "units"),
        ({"trim_start": -1}, "trim_start"),
        ({"ts_model": "cauchy"}, "ts_model"),
        ({"secant_norms": True}, "latitude"),
    ],
)
def test_invalid_settings_name_the_field(kwargs, field):
    with pytest.raises(SettingsError) as e:
        Settings(Norms(0.1, 0.1), **kwargs)
    assert e.value.field == field


@pytest.mark.parametrize("bad", [0.0, -0.1, float("inf"), float("nan")])
def test_invalid_norms(bad):
    with pytest.raises(SettingsError, match="sigma_max"):
        Norms(bad, 0.1)


def test_secant_norms_scale_the_ts_norm_only():
    s = Settings(Norms(0.5, 0.1), latitude=60.0, secant_norms=True)
    e = s.effective()
    assert e.sigma_max == pytest.approx(1.0, rel=1e-15)  # sec 60° = 2
    assert e.sigma_ref_max == 0.1
    r = analyze_run(run_from_x(np.tile([-0.9, 0.9], 100)), s)
    assert r.criterion5.limit_bad == pytest.approx(1.0 + 0.01, rel=1e-14)


def test_settings_roundtrip_and_digest():
    s = Settings(Norms(0.1, 0.08, 0.07), m=0.7, variant="b", units="arcmin", detrend="poly2")
    d = s.to_dict()
    s2 = Settings.from_dict(d)
    assert s2 == s and s2.digest() == s.digest()
    assert s.with_changes(sigma_max=0.2).digest() != s.digest()
    with pytest.raises(SettingsError, match="unknown"):
        Settings.from_dict({**d, "typo": 1})


def test_wrap_edge_just_below_plus_180_stays_in_range():
    from heading_gui.analysis.units import wrap180

    edge = np.nextafter(180.0, 0.0)
    # 180 + edge rounds to 360: the plain floor formula would give -180 - ε, outside the range.
    assert wrap180(np.array([edge]))[0] == edge
    got = heading_difference(np.array([edge + 100.0, 359.0]), np.array([100.0, 359.0 - edge]))
    assert np.all(got >= -180.0) and np.all(got < 180.0)
    x = wrap180(np.array([540.0, -540.0, 900.0 + 1e-9, np.nextafter(-180.0, -np.inf)]))
    assert np.all(x >= -180.0) and np.all(x < 180.0)
