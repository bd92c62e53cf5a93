"""The assumption checks by blocks (issue 14) report what the whole-array checks reported.

- K² from the moments (diagnostics.k2_test, written from D'Agostino 1970 and Anscombe & Glynn
  1983) against scipy.stats.normaltest on the same samples.
- The sensor checks, made block by block with carries, against a copy of the whole-array
  implementation kept here as the reference (unwrap, full-size first differences and moving-average
  residuals, scipy.stats.normaltest); the stationarity and the lag-1 autocorrelation likewise.
- No full-size temporary: the peak allocation of a sensor's checks stays far below one array.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from scipy import stats

from heading_gui.analysis import diagnostics as dg
from heading_gui.analysis.units import _BLOCK, heading_difference, unwrap_deg

# --- the whole-array implementation as it was before issue 14 (the reference) -----------------
_FLAT = 16 * float(np.finfo(float).eps)


def ref_shape(x):
    n = x.size
    mean = float(x.mean())
    d = x - mean
    if max(-float(d.min()), float(d.max())) <= _FLAT * abs(mean):
        return None
    d2 = d * d
    m2 = float(d2.sum()) / n
    m3 = float(np.dot(d2, d)) / n
    m4 = float(np.dot(d2, d2)) / n
    return m3 / m2**1.5, m4 / (m2 * m2) - 3.0


def ref_check(x):
    """(n, skewness, excess kurtosis, K², p) as check_distribution reported them."""
    n = int(x.size)
    shape = ref_shape(x) if n >= 8 else None
    if shape is None:
        return (n, math.nan, math.nan, math.nan, math.nan)
    k2 = p = math.nan
    if n >= 20:
        res = stats.normaltest(x)
        k2, p = float(res.statistic), float(res.pvalue)
    return (n, *shape, k2, p)


def ref_first_differences(h):
    hu = unwrap_deg(h)
    return heading_difference(hu[:-2], hu[2:])


def ref_residuals(h, window=11):
    hu = unwrap_deg(h)
    half = window // 2
    c = np.cumsum(hu - hu[0])
    ma = np.empty(hu.size - 2 * half)
    ma[0] = c[window - 1]
    ma[1:] = c[window:] - c[:-window]
    ma = ma / window + hu[0]
    return hu[half : hu.size - half] - ma


def ref_stationarity(x, segments=10):
    parts = np.array_split(x, segments)
    means = np.array([p.mean() for p in parts])
    variances = np.array([p.var(ddof=1) for p in parts])
    std = float(np.sqrt(x.var(ddof=1)))
    return means, np.sqrt(variances), (means.max() - means.min()) / std, variances.max() / variances.min()


def ref_lag1(x):
    d = x - x.mean()
    return float(np.dot(d[:-1], d[1:]) / np.dot(d, d))


# ---------------------------------------------------------------------------------------------


def as_tuple(c):
    return (c.n, c.skewness, c.excess_kurtosis, c.statistic, c.p_value)


def assert_close(got, want, rel=1e-9, abs_p=1e-12):
    assert got[0] == want[0]
    for i, (a, b) in enumerate(zip(got[1:], want[1:], strict=True), start=1):
        if math.isnan(b):
            assert math.isnan(a), (i, got, want)
        else:
            # the p value may be tiny: there an absolute tolerance
            assert a == pytest.approx(b, rel=rel, abs=abs_p if i == 4 else 0.0), (i, got, want)


def heading_with_wraps(n, seed, step=0.4):
    """A heading that wanders through north many times (a random walk with turns), in [0, 360)."""
    rng = np.random.default_rng(seed)
    turn = np.repeat(rng.normal(0, 0.05, n // 500 + 1), 500)[:n]
    return np.mod(350.0 + np.cumsum(rng.normal(0, step, n) + turn), 360.0)


SAMPLES = {
    "normal": lambda rng, n: rng.normal(3.0, 0.2, n),
    "uniform": lambda rng, n: rng.uniform(-1, 1, n),
    "t3": lambda rng, n: rng.standard_t(3, n),
    "exponential": lambda rng, n: rng.exponential(1.0, n),
    "negative lognormal": lambda rng, n: -rng.lognormal(0.0, 0.8, n),
    "bimodal": lambda rng, n: np.where(rng.random(n) < 0.3, rng.normal(-2, 0.5, n), rng.normal(1, 0.5, n)),
}


@pytest.mark.parametrize("kind", SAMPLES)
def test_k2_from_the_moments_equals_scipy_normaltest(kind):
    rng = np.random.default_rng(abs(hash(kind)) % 2**32)
    for n in (20, 21, 23, 30, 57, 100, 333, 1000, 4321, 10**4, 10**5, 10**6):
        for _ in range(3 if n <= 10**4 else 1):
            x = SAMPLES[kind](rng, n)
            c = dg.check_distribution("x", x)
            want = stats.normaltest(x)
            assert c.statistic == pytest.approx(want.statistic, rel=1e-9), (kind, n)
            assert c.p_value == pytest.approx(want.pvalue, rel=1e-9, abs=1e-12), (kind, n)
            assert c.test == dg.K2_TEST


def test_k2_test_alone_equals_scipy_from_scipy_moments():
    # the transforms by themselves, fed scipy's own skewness and kurtosis: agreement to rounding
    rng = np.random.default_rng(5)
    for n in (20, 40, 1000, 250_000):
        for x in (rng.normal(size=n), rng.gamma(2.0, size=n), rng.uniform(size=n)):
            k2, p = dg.k2_test(n, float(stats.skew(x)), float(stats.kurtosis(x, fisher=False)))
            want = stats.normaltest(x)
            assert k2 == pytest.approx(want.statistic, rel=1e-11)
            assert p == pytest.approx(want.pvalue, rel=1e-11, abs=1e-14)


def test_k2_of_short_and_flat_series_as_before():
    rng = np.random.default_rng(11)
    # n < 8: nothing; 8 to 19: moments but no K²; 20: K², scipy's
    for n in (1, 5, 7, 8, 12, 19, 20):
        x = rng.normal(size=n)
        assert_close(as_tuple(dg.check_distribution("x", x)), ref_check(x))
    assert not math.isnan(dg.check_distribution("x", rng.normal(size=20)).statistic)
    # constant data, and data whose spread is only the rounding of a large mean
    for x in (np.full(1000, 0.3), np.full(50, 1e6) + np.array([0.0, 1e-10] * 25)):
        c = dg.check_distribution("x", x)
        assert ref_shape(x) is None
        assert c.reading == "no spread: all values equal" and math.isnan(c.statistic)
    # just above the guard: reported, as before
    x = np.full(64, 1.0)
    x[0] += 1e-12
    assert ref_shape(x) is not None
    assert_close(as_tuple(dg.check_distribution("x", x)), ref_check(x), rel=1e-6)


@pytest.mark.parametrize(
    "n",
    [12, 13, 20, 31, 1000, _BLOCK - 1, _BLOCK, _BLOCK + 1, _BLOCK + 2, _BLOCK + 11, 3 * _BLOCK + 5, 400_000],
)
def test_sensor_blocks_are_the_whole_array_series_value_for_value(n):
    h = heading_with_wraps(n, seed=n)
    fd = np.concatenate([f.copy() for f, _ in dg._sensor_blocks(h)])
    res = np.concatenate([r.copy() for _, r in dg._sensor_blocks(h)])
    # the same operations on the same numbers: bit for bit (-0.0 and 0.0 aside)
    np.testing.assert_array_equal(fd, ref_first_differences(h))
    np.testing.assert_array_equal(fd, dg.symmetric_first_differences(h, unwrap_deg(h)))
    np.testing.assert_array_equal(res, ref_residuals(h))
    np.testing.assert_array_equal(res, dg.moving_average_residuals(h))


def test_wraps_at_the_block_edges_are_carried():
    # a jump through north exactly across each block boundary, and one inside the first block
    n = 3 * _BLOCK + 7
    edges = [1000, _BLOCK - 1, _BLOCK, _BLOCK + 1, 2 * _BLOCK - 2, 2 * _BLOCK + 1, 3 * _BLOCK]
    side = np.zeros(n, dtype=int)
    for j in edges:
        side[j:] ^= 1  # crosses north at each edge, one way then back
    rng = np.random.default_rng(1)
    h = np.mod(np.where(side == 1, 0.05, 359.95) + rng.normal(0, 0.01, n), 360.0)
    assert np.flatnonzero(np.abs(np.diff(h)) > 180).tolist() == [j - 1 for j in edges]
    fd = np.concatenate([f.copy() for f, _ in dg._sensor_blocks(h)])
    res = np.concatenate([r.copy() for _, r in dg._sensor_blocks(h)])
    np.testing.assert_array_equal(fd, ref_first_differences(h))
    np.testing.assert_array_equal(res, ref_residuals(h))


@pytest.mark.parametrize("seed", range(4))
def test_sensor_checks_equal_the_whole_array_checks(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(200_000, 700_000))
    h = heading_with_wraps(n, seed, step=float(rng.uniform(0.05, 2.0)))
    if seed == 3:  # a uniform sensor error on top: a clearly non-normal residual
        h = np.mod(h + rng.uniform(-0.5, 0.5, n), 360.0)
    first, residuals = dg._sensor_checks("TS", h)
    assert first.name == "TS symmetrical first differences"
    assert residuals.name == "TS residuals from moving average"
    assert_close(as_tuple(first), ref_check(ref_first_differences(h)))
    assert_close(as_tuple(residuals), ref_check(ref_residuals(h)))


def test_sensor_checks_of_a_motionless_and_a_short_sensor():
    # a sensor that never moved: both series are all 0.0, no spread, no warning
    first, residuals = dg._sensor_checks("RS", np.full(5000, 12.5))
    assert first.reading == residuals.reading == "no spread: all values equal"
    # fewer samples than a moving-average window and the first differences need
    for n in (1, 2, 9, 10, 11, 12, 18, 30):
        h = heading_with_wraps(n, seed=n)
        first, residuals = dg._sensor_checks("TS", h)
        assert_close(as_tuple(first), ref_check(ref_first_differences(h)))
        want = ref_check(ref_residuals(h)) if n > 10 else (0, *[math.nan] * 4)
        assert_close(as_tuple(residuals), want)


def test_stationarity_and_lag1_equal_the_whole_array_ones():
    rng = np.random.default_rng(8)
    for n in (100, 1001, 3 * _BLOCK + 17, 1_000_000):
        x = np.cumsum(rng.normal(0, 0.1, n)) * 0.01 + rng.normal(5.0, 1.0, n)
        st = dg.stationarity(x)
        means, stds, spread, ratio = ref_stationarity(x)
        np.testing.assert_allclose(st.segment_means, means, rtol=1e-13)
        np.testing.assert_allclose(st.segment_stds, stds, rtol=1e-12)
        assert st.mean_spread == pytest.approx(spread, rel=1e-11)
        assert st.variance_ratio == pytest.approx(ratio, rel=1e-11)
        assert dg.lag1_autocorrelation(x) == pytest.approx(ref_lag1(x), rel=1e-11)
    assert dg.lag1_autocorrelation(np.arange(2.0)) == 0.0
    assert dg.lag1_autocorrelation(np.full(50, 3.0)) == 0.0


def test_diagnose_reports_the_whole_array_numbers():
    rng = np.random.default_rng(21)
    n = 300_000
    rs = heading_with_wraps(n, seed=21)
    ts = np.mod(rs + 0.5 + rng.uniform(-0.2, 0.2, n), 360.0)
    x = heading_difference(ts, rs)
    d = dg.diagnose(x, ts, rs, rho1=0.1, nu_eff=100.0)
    want = [
        ref_check(x),
        ref_check(ref_first_differences(ts)),
        ref_check(ref_first_differences(rs)),
        ref_check(ref_residuals(ts)),
        ref_check(ref_residuals(rs)),
    ]
    for c, w in zip(d.distributions, want, strict=True):
        assert_close(as_tuple(c), w)
    assert d.distributions[0].reading.startswith("closer to uniform")
    assert d.lag1_autocorrelation == 0.1 and d.effective_n == 100.0


def test_sensor_checks_hold_no_full_size_array():
    n = 2_000_000  # 16 MB per float64 array
    h = heading_with_wraps(n, seed=3)
    dg._sensor_checks("TS", h)  # warm (imports, caches)
    tracemalloc.start()
    dg._sensor_checks("TS", h)
    dg.check_distribution("x", h)
    dg.stationarity(h)
    dg.lag1_autocorrelation(h)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # the blocks' buffers (some eight 512 KiB rows, whatever n) and the wrap positions: below half
    # of one array, where the whole-array way held three arrays of 16 MB at once
    assert peak < 8 * n / 2, f"peak {peak / 2**20:.1f} MiB"
