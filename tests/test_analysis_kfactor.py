"""Band factors K(P): known values, Monte Carlo and direct quadrature of the convolution."""

import math

import numpy as np
import pytest
from scipy import integrate, stats

from heading_gui.analysis.kfactor import (
    band_factor,
    composition_pdf,
    composition_ppf,
    composition_quantile,
    single_factor,
)

SQ3 = math.sqrt(3)


def test_known_values_from_the_issue():
    assert band_factor(0.997, "normal", 1.0, "normal", 1.0) == pytest.approx(2.9677, abs=5e-5)
    assert single_factor(0.997, "uniform") == pytest.approx(SQ3 * 0.997, rel=1e-15)
    assert band_factor(0.95, "uniform", 1.0, "uniform", 1.0) == pytest.approx(1.9018, abs=5e-5)


def test_normal_normal_is_the_normal_quantile_for_any_split():
    z = stats.norm.ppf(0.5 + 0.99 / 2)
    for s1, s2 in [(1, 0.1), (0.2, 3), (1, 1)]:
        assert band_factor(0.99, "normal", s1, "normal", s2) == pytest.approx(z, rel=1e-13)


def test_uniform_uniform_equal_widths_closed_form_by_hand():
    # Triangle on [-2a, 2a]: P(|D| > q) = (1 - q/2a)^2.
    p = 0.9
    a = SQ3
    q = 2 * a * (1 - math.sqrt(1 - p))
    assert composition_quantile(p, "uniform", 1, "uniform", 1) == pytest.approx(q, rel=1e-14)


def _tail_by_quadrature(q, ts_model, s1, rs_model, s2):
    def pdf(x):
        return composition_pdf(np.array([x]), ts_model, s1, rs_model, s2)[0]

    # Break points where the density has kinks, so quad integrates piecewise smooth pieces.
    edges = sorted(
        {
            -q,
            q,
            *(k * SQ3 * s for s in (s1, s2) for k in (-1, 1)),
            *(k * SQ3 * (s1 + s2) for k in (-1, 1)),
            *(k * SQ3 * abs(s1 - s2) for k in (-1, 1)),
        }
    )
    inner = [e for e in edges if -q < e < q]
    val, _ = integrate.quad(pdf, -q, q, points=inner or None, limit=200, epsabs=1e-14, epsrel=1e-13)
    return 1 - val


@pytest.mark.parametrize(
    ("ts_model", "s1", "rs_model", "s2"),
    [
        ("normal", 1.0, "uniform", 1.0),
        ("uniform", 0.7, "normal", 0.3),
        ("normal", 0.2, "uniform", 2.0),
        ("uniform", 1.0, "uniform", 0.4),
        ("uniform", 0.4, "uniform", 1.0),
    ],
)
@pytest.mark.parametrize("p", [0.95, 0.99, 0.997])
def test_quantile_against_numerical_convolution(ts_model, s1, rs_model, s2, p):
    q = composition_quantile(p, ts_model, s1, rs_model, s2)
    assert _tail_by_quadrature(q, ts_model, s1, rs_model, s2) == pytest.approx(1 - p, rel=1e-7)


def test_normal_uniform_against_direct_convolution_of_the_textbook_densities():
    # Independent of composition_pdf: convolve scipy's normal and uniform densities numerically.
    s, a = 0.6, SQ3 * 0.8
    q = composition_quantile(0.997, "normal", 0.6, "uniform", 0.8)

    def outside(u):  # P(|N + u| > q) for a fixed uniform draw u
        return stats.norm.sf((q - u) / s) + stats.norm.cdf((-q - u) / s)

    tail, _ = integrate.quad(lambda u: outside(u) / (2 * a), -a, a, epsabs=1e-15)
    assert tail == pytest.approx(0.003, rel=1e-9)


@pytest.mark.parametrize(
    ("ts_model", "rs_model"),
    [("normal", "uniform"), ("uniform", "normal"), ("uniform", "uniform"), ("normal", "normal")],
)
def test_quantile_against_monte_carlo(ts_model, rs_model):
    rng = np.random.default_rng(12345)
    n = 4_000_000
    s1, s2 = 1.0, 0.8

    def draw(model, s):
        return rng.normal(0, s, n) if model == "normal" else rng.uniform(-SQ3 * s, SQ3 * s, n)

    d = draw(ts_model, s1) - draw(rs_model, s2)
    p = 0.99
    q = composition_quantile(p, ts_model, s1, rs_model, s2)
    frac = np.mean(np.abs(d) > q)
    se = math.sqrt(0.01 * 0.99 / n)
    assert abs(frac - 0.01) < 5 * se


def test_order_of_the_models_does_not_matter_and_degenerate_cases():
    assert band_factor(0.997, "normal", 1, "uniform", 0.5) == pytest.approx(
        band_factor(0.997, "uniform", 0.5, "normal", 1), rel=1e-15
    )
    # RS error vanishing: the TS model alone.
    assert composition_quantile(0.997, "uniform", 1.0, "normal", 0.0) == pytest.approx(SQ3 * 0.997)
    assert composition_quantile(0.997, "normal", 1.0, "uniform", 0.0) == pytest.approx(stats.norm.ppf(0.9985))
    # A tiny uniform on a normal barely moves K.
    assert band_factor(0.997, "normal", 1.0, "uniform", 1e-6) == pytest.approx(2.9677379253, rel=1e-9)
    with pytest.raises(ValueError):
        composition_quantile(1.0, "normal", 1, "normal", 1)
    with pytest.raises(ValueError):
        composition_quantile(0.9, "cauchy", 1, "normal", 1)


def test_pdf_integrates_to_one_and_ppf_inverts():
    for m1, m2 in [("normal", "uniform"), ("uniform", "uniform"), ("normal", "normal")]:
        total, _ = integrate.quad(
            lambda x, m1=m1, m2=m2: composition_pdf(np.array([x]), m1, 1, m2, 0.5)[0],
            -12,
            12,
            points=[-1.5 * SQ3, -0.5 * SQ3, 0.5 * SQ3, 1.5 * SQ3],
            limit=200,
        )
        assert total == pytest.approx(1, abs=1e-9)
    u = np.array([0.01, 0.3, 0.5, 0.9])
    q = composition_ppf(u, "normal", 1, "normal", 0)
    np.testing.assert_allclose(q, stats.norm.ppf(u), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("s_ts, s_rs", [(1.0, 1.0), (0.3, 2.0), (2.0, 0.05)])
def test_normal_uniform_quantile_of_small_probabilities(s_ts, s_rs):
    """For p < 1e-5 the quantile comes from the series of the central mass (1 - p would carry p
    only to eps / p, and below p ~ 2e-16 Brent has no bracket): checked against the central mass
    integrated by quadrature, and continuous with Brent's root at the switch."""
    s, a = (s_ts, SQ3 * s_rs)
    for p in (9.99e-6, 1e-7, 2.3e-7, 1e-12, 2.2e-16, 1e-20, 5e-300):
        q = composition_quantile(p, "normal", s_ts, "uniform", s_rs)
        assert q > 0
        if q > 1e-200:

            def density(x: float) -> float:
                return float(composition_pdf(np.array([x]), "normal", s_ts, "uniform", s_rs)[0])

            assert 2 * integrate.quad(density, 0, q)[0] == pytest.approx(p, rel=1e-13)
    below = composition_quantile(np.nextafter(1e-5, 0), "normal", s_ts, "uniform", s_rs)
    above = composition_quantile(1e-5, "normal", s_ts, "uniform", s_rs)
    assert above == pytest.approx(below, rel=1e-9)  # Brent there: tail rounding eps / p ~ 1e-11
    u = np.array([0.5, np.nextafter(0.5, 1.0), np.nextafter(0.5, 0.0), 0.5 + 1e-7])
    ppf = composition_ppf(u, "normal", s_ts, "uniform", s_rs)
    assert ppf[0] == 0.0 and np.all(np.sign(ppf[1:]) == np.sign(u[1:] - 0.5))
    assert ppf[1] == pytest.approx(-ppf[2]) and abs(ppf[3]) < 1e-6 * (s + a)
