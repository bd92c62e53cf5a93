"""heading_gui.analysis.numerics against scipy itself, and the app's scipy footprint.

The app imports only scipy.special (bundle size, start-up time); numerics.py ports the pieces of
scipy.optimize and scipy.stats it used. Here scipy.optimize and scipy.stats are the references:
the tests may import them freely, the app may not (see the subprocess test at the end).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy import optimize, special, stats

from heading_gui.analysis import drift, kfactor, numerics
from heading_gui.analysis.numerics import brentq, chi2_sf, minimize_bounded, norm_pdf, norm_ppf

EPS = float(np.finfo(float).eps)


def _recorded(f):
    """f and the list of the points it is evaluated at."""
    xs: list[float] = []

    def g(x):
        xs.append(float(x))
        return f(x)

    return g, xs


def _within_ulps(a: float, b: float, n: int = 2) -> bool:
    return a == b or abs(a - b) <= n * math.ulp(max(abs(a), abs(b)))


# --- brentq -------------------------------------------------------------------------------------


def _nu_case(p, s, a):
    """The kfactor N*U tail equation with the bracket and tolerances kfactor uses."""
    target = 1.0 - p
    hi = a + s * (kfactor.normal_quantile_two_sided(p) + 1.0)
    while kfactor._nu_tail(hi, s, a) > target:
        hi *= 2.0
    return (lambda q: kfactor._nu_tail(q, s, a) - target), 0.0, hi, {"xtol": 1e-15 * hi, "rtol": 8.9e-16}


def _step(x):
    return -1.0 if x < 0.4 else 1.0


BRENTQ_CASES = {
    # polynomials
    "cubic": (lambda x: x**3 - 2 * x - 5, 2.0, 3.0, {}),
    "three roots, middle one": (lambda x: (x - 1) * (x - 2) * (x - 3), 1.5, 2.7, {}),
    "sqrt2": (lambda x: x * x - 2, 0.0, 2.0, {}),
    "sqrt2 reversed bracket": (lambda x: x * x - 2, 2.0, 0.0, {}),
    "quintic": (lambda x: x**5 - x - 1, 1.0, 2.0, {}),
    "triple root": (lambda x: (x - 0.3) ** 3, 0.0, 1.0, {}),
    "steep": (lambda x: x**20 - 1e-3, 0.0, 1.5, {}),
    # exp, log, trig
    "exp": (lambda x: math.exp(x) - 5, -3.0, 4.0, {}),
    "exp(-x) - x": (lambda x: math.exp(-x) - x, 0.0, 1.0, {}),
    "expm1 tiny root": (lambda x: math.expm1(x) - 1e-12, -1.0, 1.0, {}),
    "log": (lambda x: math.log(x) - 1.0, 0.5, 100.0, {}),
    "cos(x) - x": (lambda x: math.cos(x) - x, 0.0, 1.0, {}),
    "sin at pi": (math.sin, 3.0, 4.0, {}),
    "ndtr quantile": (lambda x: float(special.ndtr(x)) - 0.999, 0.0, 10.0, {}),
    # flat regions and saturation
    "tanh saturating": (lambda x: math.tanh(50 * (x - 0.2)), -5.0, 10.0, {}),
    "flat then linear": (lambda x: max(x - 0.7, -0.01), 0.0, 1.0, {}),
    "step (discontinuous)": (_step, 0.0, 1.0, {}),
    "atan far bracket": (lambda x: math.atan(x - 1e-3) * 1e6, -1.0, 5.0, {}),
    # scales
    "tiny root": (lambda x: x - 1e-300, 0.0, 1e-299, {}),
    "huge root": (lambda x: x - 1e200, 0.0, 1e201, {}),
    "tiny values (product underflows)": (lambda x: 1e-200 * (x - 0.5), 0.0, 1.0, {}),
    "infinite end value": (lambda x: math.inf if x >= 10 else x - 3.0, 0.0, 10.0, {}),
    # tolerances
    "loose xtol": (lambda x: x**3 - 2 * x - 5, 2.0, 3.0, {"xtol": 1e-3}),
    "loose rtol": (lambda x: math.exp(x) - 5, -3.0, 4.0, {"rtol": 1e-6}),
    "few iterations are enough": (lambda x: x - 0.3, 0.0, 1.0, {"maxiter": 2}),
    # the use in kfactor
    **{
        f"kfactor N*U p={p} s={s} a={a:.3g}": _nu_case(p, s, a)
        for p in (0.5, 0.95, 0.997, 0.999999, 1 - 1e-12)
        for s, a in ((1.0, math.sqrt(3.0)), (0.07, 0.08 * math.sqrt(3)), (1.0, 1e-3), (1e-3, 1.0))
    },
}


@pytest.mark.parametrize("name", list(BRENTQ_CASES))
def test_brentq_matches_scipy(name):
    f, a, b, kw = BRENTQ_CASES[name]
    g_ref, xs_ref = _recorded(f)
    g, xs = _recorded(f)
    ref = optimize.brentq(g_ref, a, b, **kw)
    got = brentq(g, a, b, **kw)
    assert isinstance(got, float)
    assert _within_ulps(got, ref), (got, ref)
    # A port step for step: the same points are visited, so the root is identical in practice.
    assert xs == xs_ref
    assert got == ref


def test_brentq_random_cubics_match_scipy():
    rng = np.random.default_rng(20240501)
    done = 0
    while done < 200:
        c = rng.normal(size=4)
        a, b = sorted(rng.uniform(-3, 3, size=2))

        def f(x, c=c):
            return ((c[0] * x + c[1]) * x + c[2]) * x + c[3]

        if f(a) * f(b) >= 0:
            continue
        assert brentq(f, a, b) == optimize.brentq(f, a, b)
        done += 1


@pytest.mark.parametrize(
    ("f", "a", "b"),
    [
        (lambda x: x - 1.0, 1.0, 2.0),  # root at a
        (lambda x: x - 2.0, 1.0, 2.0),  # root at b
        (lambda x: -0.0 if x == 0 else 1.0, 0.0, 1.0),  # f(a) == -0.0
        (lambda x: 0.0, 0.0, 1.0),  # zero everywhere: a is returned at once
    ],
)
def test_brentq_root_at_the_bracket_ends(f, a, b):
    g_ref, xs_ref = _recorded(f)
    g, xs = _recorded(f)
    assert brentq(g, a, b) == optimize.brentq(g_ref, a, b)
    assert xs == xs_ref and len(xs) == 2


@pytest.mark.parametrize(
    ("f", "a", "b"),
    [
        (lambda x: x * x + 1, -1.0, 1.0),
        (lambda x: x - 5.0, 0.0, 1.0),
        (lambda x: 1e-200, 0.0, 1.0),  # same sign although the product underflows to 0
        (lambda x: -math.inf, 0.0, 1.0),
    ],
)
def test_brentq_same_sign_is_a_value_error(f, a, b):
    with pytest.raises(ValueError, match="different signs"):
        optimize.brentq(f, a, b)
    with pytest.raises(ValueError, match="different signs"):
        brentq(f, a, b)


def test_brentq_errors_like_scipy():
    with pytest.raises(ValueError, match="NaN"):
        brentq(lambda x: math.nan, 0.0, 1.0)
    with pytest.raises(ValueError, match="NaN"):
        brentq(lambda x: math.nan if 0 < x < 1 else x - 0.5, 0.0, 1.0)
    with pytest.raises(ValueError, match="xtol"):
        brentq(lambda x: x, -1.0, 1.0, xtol=0.0)
    with pytest.raises(ValueError, match="rtol"):
        brentq(lambda x: x, -1.0, 1.0, rtol=EPS)
    # Both fail to converge on a root so flat that the secant steps crawl.
    flat = (lambda x: (x - 0.3) ** 9, 0.0, 1.0)
    with pytest.raises(RuntimeError):
        optimize.brentq(*flat)
    with pytest.raises(RuntimeError, match="100 iterations"):
        brentq(*flat)
    with pytest.raises(numerics.ConvergenceError):
        brentq(lambda x: x**3 - 0.3, 0.0, 1.0, maxiter=3)
    with pytest.raises(RuntimeError):
        optimize.brentq(lambda x: x**3 - 0.3, 0.0, 1.0, maxiter=3)


def test_kfactor_quantiles_equal_those_with_scipy_brentq(monkeypatch):
    ps = (0.5, 0.9, 0.95, 0.99, 0.997, 0.9999, 1 - 1e-12)
    sigmas = ((0.07, 0.08), (1.0, 0.01), (0.01, 1.0), (0.3, 0.3), (2.0, 1e-9))
    models = (("normal", "uniform"), ("uniform", "normal"))
    cases = [(p, m1, s1, m2, s2) for p in ps for m1, m2 in models for s1, s2 in sigmas]
    ours = [kfactor.composition_quantile(*c) for c in cases]
    monkeypatch.setattr(kfactor, "brentq", optimize.brentq)
    ref = [kfactor.composition_quantile(*c) for c in cases]
    assert ours == ref


# --- minimize_bounded ---------------------------------------------------------------------------


def _drift_sse():
    """The exponential-drift objective exactly as drift._exp_drift sets it up."""
    rng = np.random.default_rng(7)
    t = np.sort(rng.uniform(0, 7200, 20_000))
    x = 0.1 - 0.6 * np.exp(-t / 650.0) + rng.normal(0, 0.05, t.size)
    tb, xb, wb = t[::5], x[::5], np.full(t[::5].size, 5.0)
    grid = np.linspace(math.log(t[1] - t[0] + 0.01), math.log(10 * 7200), 48)
    sse = [drift._exp_linear(tb, xb, math.exp(g), wb)[2] for g in grid]
    k = int(np.argmin(sse))
    return (
        (lambda g: drift._exp_linear(tb, xb, math.exp(g), wb)[2]),
        grid[k - 1],
        grid[k + 1],
        {"xatol": 1e-6},
    )


MINIMIZE_CASES = {
    "parabola": (lambda x: (x - 2.0) ** 2, 0.0, 5.0, {}),
    "sin": (math.sin, 0.0, 2 * math.pi, {}),
    "quartic": (lambda x: x**4 - 3 * x, -2.0, 2.0, {}),
    "abs (kink)": (lambda x: abs(x - 0.3), 0.0, 1.0, {}),
    "cosh": (lambda x: math.cosh(x - 1e-3), -10.0, 10.0, {"xatol": 1e-9}),
    "increasing: minimum at lo": (lambda x: x, 0.0, 1.0, {}),
    "decreasing: minimum at hi": (lambda x: -math.exp(x), -1.0, 1.0, {}),
    "constant": (lambda x: 1.0, -1.0, 1.0, {}),
    "lo == hi": (lambda x: (x - 1) ** 2, 0.5, 0.5, {}),
    "two minima": (lambda x: (x * x - 1) ** 2 + 0.1 * x, -2.0, 2.0, {}),
    "few evaluations": (lambda x: (x - 2.0) ** 2 + math.sin(5 * x), 0.0, 5.0, {"maxiter": 5}),
    "far from the origin": (lambda x: (x - 1e6 - 0.25) ** 2, 1e6 - 3, 1e6 + 4, {"xatol": 1e-8}),
    "exp drift objective": _drift_sse(),
}


@pytest.mark.parametrize("name", list(MINIMIZE_CASES))
def test_minimize_bounded_matches_scipy(name):
    f, lo, hi, kw = MINIMIZE_CASES[name]
    g_ref, xs_ref = _recorded(f)
    g, xs = _recorded(f)
    ref = optimize.minimize_scalar(g_ref, bounds=(lo, hi), method="bounded", options=kw)
    got = minimize_bounded(g, lo, hi, **kw)
    assert isinstance(got, float)
    assert got == float(ref.x)
    assert xs == xs_ref


def test_minimize_bounded_rejects_bad_bounds():
    with pytest.raises(ValueError, match="finite"):
        minimize_bounded(lambda x: x, 0.0, math.inf)
    with pytest.raises(ValueError, match="lower bound"):
        minimize_bounded(lambda x: x, 1.0, 0.0)


def test_exp_drift_equals_the_scipy_driven_fit(monkeypatch):
    rng = np.random.default_rng(11)
    series = []
    for k in range(8):
        t = np.sort(rng.uniform(0, 1800 * (k + 1), 6000))
        x = 0.2 + (k - 4) * 0.1 * np.exp(-t / (120 + 200 * k)) + rng.normal(0, 0.03, t.size)
        series.append((t, x))
    ours = [drift.remove_drift(t, x, "exp") for t, x in series]

    def scipy_bounded(f, lo, hi, *, xatol):
        return float(
            optimize.minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": xatol}).x
        )

    monkeypatch.setattr(drift, "minimize_bounded", scipy_bounded)
    ref = [drift.remove_drift(t, x, "exp") for t, x in series]
    for (c, d, params), (c_ref, d_ref, params_ref) in zip(ours, ref, strict=True):
        assert params == params_ref
        np.testing.assert_array_equal(c, c_ref)
        np.testing.assert_array_equal(d, d_ref)


# --- distributions ------------------------------------------------------------------------------
# Both sides warn alike on the extreme inputs (overflow in z², division by a zero scale).
quiet = pytest.mark.filterwarnings("ignore::RuntimeWarning")

# fmt: off
X = np.array([
    -math.inf, -40.0, -3.0, -1.0, -1e-300, -0.0, 0.0, 1e-300, 1e-8, 0.5, 1.0, 2.0, 7.5, 38.0, 1e3,
    1e300, math.inf, math.nan,
])
# fmt: on


@quiet
@pytest.mark.parametrize("df", [1, 2, 3, 5, 10.5, 100])
def test_chi2_sf_equals_scipy(df):
    x = np.concatenate([X, np.linspace(0, 60, 241)])
    np.testing.assert_array_equal(chi2_sf(x, df), stats.chi2.sf(x, df))
    for xi in x:
        got, ref = chi2_sf(xi, df), stats.chi2.sf(xi, df)
        assert np.ndim(got) == 0 and (got == ref or (math.isnan(got) and math.isnan(ref)))


@quiet
@pytest.mark.parametrize("df", [0, -1, math.nan])
def test_chi2_sf_bad_degrees_of_freedom_is_nan_like_scipy(df):
    np.testing.assert_array_equal(chi2_sf(X, df), stats.chi2.sf(X, df))


@quiet
@pytest.mark.parametrize(("loc", "scale"), [(0.0, 1.0), (0.0, 0.07), (0.3, 0.11), (-2.0, 5.0), (1e3, 1e-4)])
def test_norm_pdf_equals_scipy(loc, scale):
    x = np.concatenate([X, np.linspace(loc - 8 * scale, loc + 8 * scale, 400)])
    np.testing.assert_array_equal(norm_pdf(x, loc=loc, scale=scale), stats.norm.pdf(x, loc=loc, scale=scale))
    assert norm_pdf(0.25, loc, scale) == stats.norm.pdf(0.25, loc, scale)
    assert np.ndim(norm_pdf(0.25, loc, scale)) == 0
    assert norm_pdf(x.reshape(2, -1), loc, scale).shape == (2, x.size // 2)


@quiet
@pytest.mark.parametrize("scale", [0.0, -1.0])
def test_norm_pdf_degenerate_scale_is_nan_like_scipy(scale):
    np.testing.assert_array_equal(norm_pdf(X, scale=scale), stats.norm.pdf(X, scale=scale))


@quiet
@pytest.mark.parametrize(("loc", "scale"), [(0.0, 1.0), (0.0, 0.107), (0.3, 0.11), (-2.0, 5.0)])
def test_norm_ppf_equals_scipy(loc, scale):
    u = np.concatenate(
        [
            [-0.1, -0.0, 0.0, 1e-300, 1e-17, 1e-10, 0.5, 1 - 1e-16, 1.0, 1.1, math.inf, math.nan],
            (np.arange(1, 1000) - 0.5) / 999,
        ]
    )
    np.testing.assert_array_equal(norm_ppf(u, loc=loc, scale=scale), stats.norm.ppf(u, loc=loc, scale=scale))
    assert norm_ppf(0.9, loc, scale) == stats.norm.ppf(0.9, loc, scale)
    assert np.ndim(norm_ppf(0.9, loc, scale)) == 0


@quiet
@pytest.mark.parametrize(("loc", "scale"), [(0.0, 0.0), (0.0, -1.0), (math.nan, 1.0)])
def test_norm_ppf_degenerate_parameters_are_nan_like_scipy(loc, scale):
    u = np.array([0.0, 0.25, 0.5, 1.0])
    np.testing.assert_array_equal(norm_ppf(u, loc=loc, scale=scale), stats.norm.ppf(u, loc=loc, scale=scale))


# --- the app's scipy footprint ------------------------------------------------------------------

FORBIDDEN = (
    "scipy.stats",
    "scipy.optimize",
    "scipy.linalg",
    "scipy.sparse",
    "scipy.spatial",
    "scipy.integrate",
    "scipy.interpolate",
    "scipy.fft",
    "scipy.ndimage",
    "scipy.signal",
)

_FOOTPRINT = f"""
import importlib, pkgutil, sys
import numpy as np
import heading_gui
for info in pkgutil.walk_packages(heading_gui.__path__, "heading_gui."):
    if not any(part.startswith("_") for part in info.name.split(".")):
        importlib.import_module(info.name)
for name in ("heading_gui.cli", "heading_gui.ui.mainwindow", "heading_gui.report.protocol",
             "heading_gui.io.loader", "heading_gui.io.delimited", "heading_gui.analysis"):
    assert name in sys.modules, name
from heading_gui.analysis import Settings, analyze_trial
from heading_gui.analysis.drift import remove_drift
from heading_gui.analysis.simulate import DEMO_SETTINGS, demo_runs
runs = demo_runs(0.5)
analyze_trial(runs, Settings.from_dict(DEMO_SETTINGS))
analyze_trial(runs, Settings.from_dict(dict(DEMO_SETTINGS, ts_model="uniform", variant="B", detrend="exp")))
t = np.linspace(0.0, 3600.0, 5000)
remove_drift(t, 0.1 + 0.5 * np.exp(-t / 300.0), "exp")
loaded = sorted(m for m in sys.modules if m.startswith({FORBIDDEN!r}))
print(repr(loaded))
"""


def test_app_imports_only_scipy_special():
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    proc = subprocess.run(
        [sys.executable, "-c", _FOOTPRINT], capture_output=True, text=True, timeout=300, env=env
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    loaded = proc.stdout.strip().splitlines()[-1]
    assert loaded == "[]", (
        "the app must import only scipy.special from scipy: scipy.stats/scipy.optimize pull in "
        "linalg, sparse, spatial, ... (about 30 MB more in the PyInstaller bundle and a slower "
        "start-up); use heading_gui.analysis.numerics instead. Loaded: " + loaded
    )
