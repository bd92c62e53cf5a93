"""Validation by simulation, the demo trial, the diagnostics and the no-Qt rule."""

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy import stats

from heading_gui.analysis import Norms, Settings, Verdict, analyze_run, analyze_trial
from heading_gui.analysis.diagnostics import check_distribution, stationarity
from heading_gui.analysis.simulate import DEMO_SETTINGS, RunSpec, demo_runs, simulate_run

SIGMA_MAX, SIGMA_REF_MAX = 0.1, 0.08


def _fraction(verdict, sigma_ts, m, n_runs=200, ts_model="normal"):
    # the paper's verdicts in bulk: no diagnostics, no risk (its Monte Carlo), for speed
    s = Settings(Norms(SIGMA_MAX, SIGMA_REF_MAX), m=m, ts_model=ts_model, diagnostics=False, risk=False)
    hits = 0
    for seed in range(n_runs):
        spec = RunSpec(
            "sim",
            duration_s=2000.0,
            rate_hz=10.0,
            sigma_ts=sigma_ts,
            sigma_rs=SIGMA_REF_MAX,
            ts_model=ts_model,
            bias=0.05,
            seed=seed,
        )
        hits += analyze_run(simulate_run(spec), s).verdict is verdict
    return hits / n_runs


def test_ts_beyond_its_norm_is_bad_in_99_percent():
    assert _fraction(Verdict.BAD, 1.3 * SIGMA_MAX, m=1.0) >= 0.99


def test_ts_within_its_norm_is_good_in_99_percent():
    assert _fraction(Verdict.GOOD, 0.7 * SIGMA_MAX, m=1.0) >= 0.99


def test_uniform_ts_within_its_norm_is_good_with_the_uniform_model():
    assert _fraction(Verdict.GOOD, 0.7 * SIGMA_MAX, m=1.0, n_runs=50, ts_model="uniform") >= 0.99


def test_simulated_run_has_the_specified_statistics():
    spec = RunSpec("s", duration_s=20_000, rate_hz=10, sigma_ts=0.1, sigma_rs=0.05, bias=0.2, seed=4)
    run = simulate_run(spec)
    assert run.t.size == 200_000
    assert np.all((run.ts >= 0) & (run.ts < 360))
    crosses = np.abs(np.diff(run.rs)) > 180
    assert crosses.any()  # the true heading crosses north
    r = analyze_run(run, Settings(Norms(0.1, 0.05), diagnostics=False))
    assert r.mean == pytest.approx(0.2, abs=0.002)
    assert r.variance == pytest.approx(0.1**2 + 0.05**2, rel=0.02)
    assert r.sigma_ts == pytest.approx(0.1, rel=0.02)


def test_demo_trial_shows_good_undecided_bad():
    tr = analyze_trial(demo_runs(), Settings.from_dict(DEMO_SETTINGS))
    # run4: GOOD by the paper, but its correlated errors leave D̃x few degrees of freedom
    assert [r.verdict for r in tr.runs] == [Verdict.GOOD, Verdict.UNDECIDED, Verdict.BAD, Verdict.GOOD]
    assert tr.verdict is Verdict.BAD
    assert not any("risk" in w for r in tr.runs[:3] for w in r.warnings)
    # its ν̂ (≈ 12) is too small for a calibrated risk: none is claimed, and the warnings say so
    assert tr.runs[3].risk is None and "calibrated" in tr.runs[3].risk_reason
    assert any("has no decision risk" in w for w in tr.runs[3].warnings)


def test_moments_and_readings_of_the_normality_check():
    rng = np.random.default_rng(0)
    for sample in (rng.normal(0, 1, 50_000), rng.uniform(-1, 1, 50_000), rng.standard_t(4, 50_000)):
        c = check_distribution("x", sample)
        # the effect sizes are the diagnostics' own two-pass moments; the test is scipy's, computed
        # from those moments (diagnostics.k2_test): equal to normaltest to rounding, no longer exactly
        assert c.skewness == pytest.approx(stats.skew(sample), rel=1e-9, abs=1e-12)
        assert c.excess_kurtosis == pytest.approx(stats.kurtosis(sample), rel=1e-9)
        want = stats.normaltest(sample)
        assert c.statistic == pytest.approx(want.statistic, rel=1e-9)
        assert c.p_value == pytest.approx(want.pvalue, rel=1e-9, abs=1e-12)
    # a uniform's excess kurtosis is -1.2 (by hand: E[u^4] / E[u^2]^2 - 3 = (1/5) / (1/9) - 3)
    assert check_distribution("u", rng.uniform(-1, 1, 400_000)).excess_kurtosis == pytest.approx(
        -1.2, abs=0.02
    )
    assert check_distribution("n", rng.normal(0, 1, 100_000)).reading == "close to normal"
    assert check_distribution("u", rng.uniform(-1, 1, 100_000)).reading.startswith("closer to uniform")
    assert "heavier tails" in check_distribution("t", rng.standard_t(3, 100_000)).reading


def test_normality_check_of_short_and_constant_series():
    few = check_distribution("x", np.arange(7.0))
    assert few.reading == "not enough data" and math.isnan(few.skewness) and math.isnan(few.statistic)
    # 8 to 19 samples: moments, but no K² (the kurtosis test needs n >= 20)
    short = check_distribution("x", np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 8.0]))
    # by hand: mean 1, m2 = 7, m3 = (7 * -1 + 7^3) / 8 = 42, skewness 42 / 7^1.5
    assert short.skewness == pytest.approx(42 / 7**1.5, rel=1e-14)
    assert math.isnan(short.statistic) and math.isnan(short.p_value)
    assert not math.isnan(check_distribution("x", np.arange(20.0)).statistic)
    # a sensor that never moved: skewness and kurtosis are 0/0, and no warning from scipy
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        const = check_distribution("x", np.full(1000, 0.3))
    assert const.reading == "no spread: all values equal"
    assert math.isnan(const.skewness) and math.isnan(const.statistic)


def test_stationarity_flags_a_change_of_spread():
    rng = np.random.default_rng(2)
    steady = rng.normal(0, 1, 100_000)
    assert stationarity(steady).reading.startswith("stationary")
    changing = np.concatenate([rng.normal(0, 1, 50_000), rng.normal(0, 2, 50_000)])
    st = stationarity(changing)
    assert st.reading.startswith("not stationary") and st.variance_ratio > 3


def test_diagnostics_of_sensor_differences_see_the_uniform_ts():
    spec = RunSpec(
        "u", duration_s=5000, rate_hz=10, sigma_ts=0.2, sigma_rs=0.01, ts_model="uniform", seed=9, yaw_amp=0.0
    )
    r = analyze_run(simulate_run(spec), Settings(Norms(0.2, 0.01)))
    names = [d.name for d in r.diagnostics.distributions]
    assert names[0] == "differences x" and len(names) == 5
    assert r.diagnostics.distributions[0].reading.startswith("closer to uniform")


def test_analysis_never_imports_qt():
    code = (
        "import sys, heading_gui.analysis, heading_gui.analysis.simulate, heading_gui.analysis.diagnostics\n"
        "import heading_gui.analysis.drift\n"
        "bad = [m for m in sys.modules if m.startswith(('PySide6', 'shiboken6', 'pyqtgraph'))]\n"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_io_never_imports_qt():
    code = (
        "import sys, importlib, pkgutil, heading_gui.io\n"
        "for m in pkgutil.iter_modules(heading_gui.io.__path__):\n"
        "    importlib.import_module('heading_gui.io.' + m.name)\n"
        "bad = [m for m in sys.modules if m.startswith(('PySide6', 'shiboken6', 'pyqtgraph'))]\n"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
