"""The N-cornered hat (issue 12, item 4) against hand formulas, exact identities and simulations with
known σ; and the acceptance trial: three NMEA logs, two sensors under test, correlated INS errors."""

from __future__ import annotations

import contextlib
import io
import json
import math
from dataclasses import replace
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest

from heading_gui.analysis.hat import HatError, _difference_covariance, constrained_hat, n_cornered_hat
from heading_gui.analysis.hat_bootstrap import single_pair_bound, wishart_covariances
from heading_gui.analysis.kfactor import normal_quantile_two_sided
from heading_gui.analysis.risk import variance_interval
from heading_gui.analysis.simulate import ShipLogSpec, simulate_ship_log
from heading_gui.cli import main
from heading_gui.io.demo import write_three_sensor_trial


def run_cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def headings(rng, sigmas, n, start=359.9, correlated=None):
    """Headings of len(sigmas) sensors on common epochs, crossing north; errors (n, N)."""
    truth = start + np.cumsum(rng.normal(0, 0.05, n))
    e = np.column_stack([rng.normal(0, s, n) for s in sigmas])
    if correlated is not None:
        i, j, s = correlated
        c = rng.normal(0, s, n)
        e[:, i] += c
        e[:, j] += 2 * c
    return (truth[:, None] + e) % 360, e


def test_three_cornered_hat_is_grubbs_formula():
    rng = np.random.default_rng(1)
    h, _ = headings(rng, [0.1, 0.05, 0.2], 5000)
    r = n_cornered_hat(["a", "b", "c"], [h], p=0.997)
    s = {}
    for i, j in combinations(range(3), 2):
        d = (h[:, i] - h[:, j] + 180.0) % 360.0 - 180.0  # wrapped independently of the module
        s[i, j] = float(np.var(d, ddof=1))
    assert r.method == "three-cornered hat (Grubbs)"
    assert r.sensor("a").variance == pytest.approx((s[0, 1] + s[0, 2] - s[1, 2]) / 2, rel=1e-10)
    assert r.sensor("b").variance == pytest.approx((s[0, 1] + s[1, 2] - s[0, 2]) / 2, rel=1e-10)
    assert r.sensor("c").variance == pytest.approx((s[0, 2] + s[1, 2] - s[0, 1]) / 2, rel=1e-10)
    assert [q.variance for q in r.pairs] == pytest.approx([s[0, 1], s[0, 2], s[1, 2]], rel=1e-12)
    for got in r.sensors:  # (the intervals' coverage is tested below, over many trials)
        assert got.ci[0] < got.sigma < got.ci[1] and not got.negative
        assert got.sigma == pytest.approx(math.sqrt(got.variance))


def test_raw_estimate_is_the_covariance_identity():
    """σ̂_a² = var(a) + cov(b, c) − cov(a, b) − cov(a, c) exactly, for sample (co)variances of the
    errors: what a correlation does to each estimate."""
    rng = np.random.default_rng(2)
    h, e = headings(rng, [0.1, 0.02, 0.03], 3000, correlated=(1, 2, 0.04))
    r = n_cornered_hat(["g", "i1", "i2"], [h], p=0.95)
    c = np.cov(e.T, ddof=1)
    expect = [
        c[0, 0] + c[1, 2] - c[0, 1] - c[0, 2],
        c[1, 1] + c[0, 2] - c[0, 1] - c[1, 2],
        c[2, 2] + c[0, 1] - c[0, 2] - c[1, 2],
    ]
    assert [s.raw_variance for s in r.sensors] == pytest.approx(expect, rel=1e-9)
    # i1 = c + u1, i2 = 2c + u2: raw σ̂_i1² = var(u1) − var(c) < 0, flagged, never NaN
    i1 = r.sensor("i1")
    assert i1.negative and i1.raw_variance < 0 and i1.variance >= 0 and i1.sigma >= 0
    # −0.0012 °² against an SE of about 1e-4: independence is rejected, the intervals withheld
    assert i1.negative_significant and i1.raw_variance < -2 * i1.se and r.independence_rejected
    assert all(s.ci is None and s.variance_ci is None for s in r.sensors)
    assert r.method.startswith("constrained") and r.interval_method == ""
    assert any("negative" in w and "correlated" in w and "withheld" in w for w in r.warnings)
    assert any("rejected" in t for t in r.limitations)
    json.dumps(r.to_dict(), allow_nan=False)  # no NaN anywhere
    assert r.to_dict()["sensors"][1]["ci"] is None and r.to_dict()["independence_rejected"] is True
    # the single-pair bound with i2 is a lower bound of the true ρ(i1, i2) = 0.0032/√(0.002·0.0073)
    rho = 0.0032 / math.sqrt(0.002 * 0.0073)
    bound = next(c for c in r.correlations if c["sensor"] == "i1" and c["with"] == "i2")
    lo, hi = bound["interval"]
    assert 0 < lo <= bound["rho_min"] <= hi and lo < rho
    # the constrained R is positive semi-definite and reproduces the pair variances
    big_r = np.array(r.covariance)
    assert np.linalg.eigvalsh(big_r).min() > -1e-12
    for q, (a, b) in zip(r.pairs, combinations(range(3), 2), strict=True):
        assert big_r[a, a] + big_r[b, b] - 2 * big_r[a, b] == pytest.approx(q.variance, rel=1e-6)


def test_constrained_n_cornered_hat_recovers_known_sigmas():
    rng = np.random.default_rng(3)
    sig = [0.1, 0.05, 0.2, 0.08, 0.03]
    h, e = headings(rng, sig, 20000)
    r = n_cornered_hat(list("abcde"), [h[:10000], h[10000:]], p=0.997)
    assert r.method == "N-cornered hat (classic)" and r.n == 20000
    # the constrained solution, computed on its own from the same pair variances
    pairs = list(combinations(range(5), 2))
    s2 = np.array([q.variance for q in r.pairs])
    tp = np.diag(constrained_hat(_difference_covariance(5, pairs, s2)))
    for s, true, real, c in zip(r.sensors, sig, e.std(axis=0, ddof=1), tp, strict=True):
        assert s.ci[0] < true < s.ci[1]
        assert s.sigma == pytest.approx(real, rel=0.05)
        # with independent errors the constrained and the classic estimates agree
        assert c == pytest.approx(s.raw_variance, rel=0.05, abs=2e-5)
        assert s.variance == s.raw_variance and not s.negative


def test_intervals_cover_at_their_level():
    """Coverage of the 95 % intervals of σ over 300 simulated trials (white errors, n = 400)."""
    rng = np.random.default_rng(4)
    sig = [0.1, 0.06, 0.15]
    hits = np.zeros(3)
    reps = 300
    for _ in range(reps):
        h, _ = headings(rng, sig, 400)
        r = n_cornered_hat(["a", "b", "c"], [h], p=0.95)
        hits += [s.ci[0] <= t <= s.ci[1] for s, t in zip(r.sensors, sig, strict=True)]
    cover = hits / reps
    assert np.all(cover > 0.90) and np.all(cover < 0.99), cover


def test_assumption_c_and_too_few_sensors():
    rng = np.random.default_rng(5)
    h, _ = headings(rng, [0.1, 0.08, 0.05], 4000)
    r = n_cornered_hat(["ts", "rs", "aux"], [h], p=0.997, reference="rs", reference_max=0.05)
    assert r.assumption_c["ok"] is False and r.assumption_c["sigma"] == r.sensor("rs").sigma
    assert any("assumption (c)" in w and "σ_ref,max = 0.05" in w for w in r.warnings)
    r = n_cornered_hat(["ts", "rs", "aux"], [h], p=0.997, reference="rs", reference_max=0.2)
    assert r.assumption_c["ok"] is True and not any("assumption (c)" in w for w in r.warnings)
    with pytest.raises(HatError, match="at least three"):
        n_cornered_hat(["a", "b"], [h[:, :2]], p=0.95)


# --- the acceptance trial -------------------------------------------------------------------


@pytest.fixture(scope="module")
def three_logs(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("three")
    write_three_sensor_trial(out)
    return out


def realized_sigmas(spec: ShipLogSpec) -> dict[str, float]:
    """σ of each channel's simulated error on the INS1 epochs (the hat's common epochs)."""
    ch = simulate_ship_log(spec)
    t = ch["INHDT"].t
    keep = (t >= ch["GPHDT"].t[0]) & (t <= ch["GPHDT"].t[-1])
    return {n: float(np.std(np.interp(t[keep], c.t, c.error), ddof=1)) for n, c in ch.items()}


ACCEPT = ["--ts", "HEHDT,GPHDT", "--rs", "INHDT", "--hat", "--sigma-max", "0.1", "--sigma-ref-max", "0.05"]


def test_acceptance_two_sensors_and_the_hat(three_logs):
    files = [str(three_logs / f) for f in ("GYRO.log", "INS1.log", "INS2.log")]
    code, out, err = run_cli(["analyze", "--run", *files, *ACCEPT, "--no-risk", "--json", "-"])
    assert code == 0, err
    d = json.loads(out)
    assert "worst" not in d  # two sensors under test: no pooled worst case
    assert [s["name"] for s in d["sensors"]] == ["HEHDT", "GPHDT"]
    assert [r["sensor"] for r in d["runs"]] == ["HEHDT", "GPHDT"]
    keys = set(d["sensors"][0]["worst"])
    assert {"variance", "sigma_ts", "verdict", "confidence_limits", "reason"} <= keys
    for s, r in zip(d["sensors"], d["runs"], strict=True):
        assert s["role"] == "TS" and s["worst"]["variance"] == r["variance"] and s["verdict"] == r["verdict"]
    # each sensor's own difference series: the gyro's D̃x is not the INS2's
    assert d["runs"][0]["variance"] != d["runs"][1]["variance"]
    hat = d["hat"]
    names = [s["name"] for s in hat["sensors"]]
    assert names == ["HEHDT", "GPHDT", "INHDT"]
    by = dict(zip(names, hat["sensors"], strict=True))
    spec = ShipLogSpec()
    real = realized_sigmas(spec)
    # the gyro's errors are independent of the INS', but the hat cannot know which pair is
    # correlated: every interval is withheld once independence is rejected
    assert hat["independence_rejected"] and all(s["ci"] is None for s in hat["sensors"])
    assert real["HEHDT"] > 0 and spec.gyro_sigma > 0
    # the INS share errors: INS1's raw estimate is significantly negative, explained, never NaN
    assert by["INHDT"]["negative"] and by["INHDT"]["raw_variance"] < 0
    assert by["INHDT"]["negative_significant"]
    assert by["INHDT"]["raw_variance"] < -2 * by["INHDT"]["raw_se"]
    assert hat["assumption_c"]["ok"] is None and "rejected" in hat["assumption_c"]["reason"]
    assert any("cannot be detected from the hat alone" in t for t in hat["limitations"])
    # both pairs with INHDT are candidates: the README's INS1–INS2 among them, neither asserted
    assert {c["with"] for c in hat["correlations"]} == {"HEHDT", "GPHDT"}
    assert by["INHDT"]["sigma"] >= 0 and not by["GPHDT"]["negative"] and not by["HEHDT"]["negative"]
    assert any("INHDT" in w and "negative" in w and "correlated" in w for w in hat["warnings"])
    assert any("negative" in w for w in d["warnings"])
    assert [(p["a"], p["b"]) for p in hat["pairs"]] == [
        ("HEHDT", "GPHDT"),
        ("HEHDT", "INHDT"),
        ("GPHDT", "INHDT"),
    ]
    assert all(p["n"] == hat["n"] > 3000 for p in hat["pairs"])


def test_acceptance_independent_errors_all_intervals_hold_the_truth(tmp_path):
    spec = replace(ShipLogSpec(), ins2_common_gain=0.0)  # INS2 no longer shares INS1's error
    write_three_sensor_trial(tmp_path, spec)
    files = [str(tmp_path / f) for f in ("GYRO.log", "INS1.log", "INS2.log")]
    code, out, err = run_cli(
        ["analyze", "--run", *files, *ACCEPT, "--no-risk", "--no-diagnostics", "--json", "-"]
    )
    assert code == 0, err
    hat = json.loads(out)["hat"]
    real = realized_sigmas(spec)
    assert hat["method"] == "three-cornered hat (Grubbs)"
    for s in hat["sensors"]:
        assert not s["negative"]
        assert s["ci"][0] < real[s["name"]] < s["ci"][1], (s, real)


def test_hat_needs_three_sensors_and_the_demo_project_opens(three_logs):
    files = [str(three_logs / f) for f in ("GYRO.log", "INS1.log")]
    code, _, err = run_cli(
        ["analyze", "--run", *files, "--ts", "HEHDT", "--rs", "INHDT", "--hat", *ACCEPT[5:]]
    )
    assert code == 2 and "--hat" in err and "three" in err and err.count("\n") == 1
    code, out, err = run_cli(
        ["analyze", str(three_logs / "three_sensors.hgtrial"), "--no-risk", "--json", "-"]
    )
    assert code == 0, err
    d = json.loads(out)
    assert [s["name"] for s in d["sensors"]] == ["HEHDT", "GPHDT"] and "worst" not in d
    assert [s["serial"] for s in d["sensors"]] == ["GX1-0042", "INSB-0002"]
    assert [r["name"] for r in d["runs"]] == ["HEHDT 1", "HEHDT 2", "GPHDT 1", "GPHDT 2"]
    assert [r["window"] for r in d["runs"]][:2] == [
        {"t_start": 0.0, "t_end": 1800.0},
        {"t_start": 1800.0, "t_end": 3600.0},
    ]
    assert d["sensors"][0]["runs"] == ["HEHDT 1", "HEHDT 2"]
    # the project's hat is over its runs' windows (each half hour a block about its own mean)
    code, out, err = run_cli(
        ["analyze", str(three_logs / "three_sensors.hgtrial"), "--hat", "--no-risk", "--json", "-"]
    )
    assert code == 0, err
    hat = json.loads(out)["hat"]
    assert [s["name"] for s in hat["sensors"]] == ["HEHDT", "GPHDT", "INHDT"] and hat["n"] > 3000


# --- issue 25: sampling noise is not correlation; intervals for a much better sensor ----------


def test_wishart_draws_have_the_sample_covariance_moments():
    """E S = diag σ², Var S_ii = 2σ_i⁴/ν, Var S_ij = σ_i²σ_j²/ν (Gaussian sample covariances)."""
    var = np.array([1e-4, 1e-2, 4e-2])
    nu = 50.0
    s = wishart_covariances(var, nu, 200_000, np.random.default_rng(7))
    assert np.diagonal(s, axis1=1, axis2=2).mean(axis=0) == pytest.approx(var, rel=0.01)
    assert np.diagonal(s, axis1=1, axis2=2).var(axis=0) == pytest.approx(2 * var**2 / nu, rel=0.03)
    assert s[:, 0, 2].mean() == pytest.approx(0.0, abs=3 * math.sqrt(var[0] * var[2] / nu / 200_000))
    assert s[:, 1, 2].var() == pytest.approx(var[1] * var[2] / nu, rel=0.03)


@pytest.mark.parametrize("n_sensors", [3, 4])
def test_single_pair_bound_is_the_least_correlation(n_sensors):
    """Against a brute-force search over the covariance c of the one correlated pair."""
    kappa = 2.0 / (n_sensors - 1)
    for ra, rb in [(-0.0006, 0.005), (-0.002, 0.0021), (-1e-5, 0.01)]:
        c = -ra / kappa * (1 + np.logspace(-8, 8, 400_001))  # σ_a² = ra + κc > 0
        rho = c / np.sqrt((ra + kappa * c) * (rb + kappa * c))
        expect = min(float(rho.min()), 1.0)
        assert float(single_pair_bound(np.array(ra), np.array(rb), n_sensors)) == pytest.approx(
            expect, rel=1e-4
        )
    assert float(single_pair_bound(np.array(0.001), np.array(0.01), 3)) == 0.0  # nothing to explain
    assert float(single_pair_bound(np.array(-0.001), np.array(-0.01), 3)) == 1.0  # no single pair


def _first(rng, sig, n, want, limit=200):
    for _ in range(limit):
        h, e = headings(rng, sig, n)
        r = n_cornered_hat(list("abc")[: len(sig)], [h], p=0.9, replicas=2000)
        if want(r):
            return r, e
    raise AssertionError("no such replica")


def test_negative_within_two_se_is_sampling_noise():
    """1:10:12, n = 5 000: the good sensor's raw estimate (SE ≈ σ_b·σ_c/√n = 1.7e-4 against a true
    1e-4) is often negative by noise alone: said so, reported as 0, no correlation warning."""
    rng = np.random.default_rng(11)
    r, _ = _first(rng, [0.01, 0.1, 0.12], 5000, lambda r: -2 < r.sensor("a").z < 0)
    a = r.sensor("a")
    assert a.negative and not a.negative_significant and not r.independence_rejected
    assert a.variance == 0.0 and a.sigma == 0.0 and a.ci is not None and a.ci[0] == 0.0 < a.ci[1]
    assert a.state == "consistent with zero (sampling noise)"
    assert r.method == "three-cornered hat (Grubbs)" and r.correlations == ()
    assert not any("correlated" in w and "ρ" in w for w in r.warnings)
    assert any("consistent with zero" in w for w in r.warnings)
    assert [t for t in r.limitations] == [r.limitations[0]] and "cannot be detected" in r.limitations[0]
    # the SE is the hand formula Var(σ̂_a²) = (2/n)(A² + (AB + AC + BC)/2) for white errors, A = σ_a²…
    A, B, C = 1e-4, 1e-2, 0.0144
    assert a.se == pytest.approx(math.sqrt(2 / 5000 * (A * A + (A * B + A * C + B * C) / 2)), rel=0.1)


def satterthwaite_chi2(s, p, max_nu):
    """The interval this module gave before issue 25 (χ² with ν = 2σ̂⁴/SE²), for comparison."""
    v = max(s.raw_variance, 0.0)
    if v <= 0 or s.se <= 0:
        return 0.0, s.raw_variance + normal_quantile_two_sided(p) * s.se
    nu = min(max(2 * v * v / s.se**2, 1.0), max_nu)
    return variance_interval(v, nu, p)


@pytest.mark.parametrize("sig", [[0.01, 0.1, 0.12], [0.01, 0.1, 0.12, 0.08]])
def test_intervals_keep_coverage_when_one_sensor_is_much_better(sig):
    """90 % intervals over 200 simulated trials (white errors, n = 2 000, fixed seed): each sensor's
    coverage within 3 binomial SE (±0.064) of 0.9; the old χ²-Satterthwaite interval of the good
    sensor, computed here from the same estimates, misses far more often."""
    rng = np.random.default_rng(12)
    reps, n, p = 200, 2000, 0.9
    hits = np.zeros(len(sig))
    old = 0
    false_alarm = 0
    for _ in range(reps):
        h, _ = headings(rng, sig, n)
        r = n_cornered_hat(list("abcd")[: len(sig)], [h], p=p, replicas=2000)
        false_alarm += r.independence_rejected
        if r.independence_rejected:
            continue  # no intervals to judge: counted as misses below
        v2 = np.array(sig) ** 2
        hits += [s.variance_ci[0] <= t <= s.variance_ci[1] for s, t in zip(r.sensors, v2, strict=True)]
        lo, hi = satterthwaite_chi2(r.sensors[0], p, n)
        old += lo <= v2[0] <= hi
    cover = hits / reps
    assert np.all(np.abs(cover - p) < 0.064), cover
    assert old / reps < 0.82, old / reps
    # independent errors: a false correlation warning needs a raw estimate 2 SE below a truth that
    # is itself 0.37 SE above zero here (SE = 2.7e-4 °²): Φ(−2.37) ≈ 0.9 %, not the review's 30 %
    assert false_alarm / reps < 0.04


def test_correlation_that_leaves_every_estimate_positive_is_not_detected():
    """ρ(a, b) = 0.3 between equal sensors: every raw estimate stays positive and nothing is
    flagged, yet c's estimate is biased by +cov(a, b): what hat.limitations says, always."""
    rng = np.random.default_rng(13)
    n = 20000
    common = rng.normal(0, math.sqrt(0.3) * 0.1, n)
    e = np.column_stack(
        [
            common + rng.normal(0, math.sqrt(0.7) * 0.1, n),
            common + rng.normal(0, math.sqrt(0.7) * 0.1, n),
            rng.normal(0, 0.1, n),
        ]
    )
    h = (200 + e) % 360
    r = n_cornered_hat(list("abc"), [h], p=0.95, replicas=2000)
    assert not any(s.negative for s in r.sensors) and not r.independence_rejected
    assert not any("correlated" in w for w in r.warnings)
    assert "cannot be detected from the hat alone" in r.limitations[0]
    assert "cannot be detected from the hat alone" in r.to_dict()["limitations"][0]
    # σ̂_c² = σ_c² + cov(a, b) = 0.01 + 0.003: the interval of c misses its true 0.01
    assert r.sensor("c").variance_ci[0] > 0.01
    assert r.sensor("c").variance == pytest.approx(0.013, rel=0.05)


@pytest.mark.parametrize("direct", [True, False])
def test_lagged_squares_by_products_and_by_fft_are_the_hand_sum(direct, monkeypatch):
    """Σ_{|k| ≤ K_pq} γ_pq(k)², γ_pq(k) = (1/n)·Σ_i d_p(i)·d_q(i + k), summed by hand."""
    from heading_gui.analysis import hat

    monkeypatch.setattr(hat, "DIRECT_LAGS", 1000 if direct else -1)
    rng = np.random.default_rng(14)
    n = 150
    d = rng.normal(0, 1, (n, 3)).cumsum(axis=0) * 0.1 + rng.normal(0, 1, (n, 3))
    d -= d.mean(axis=0)
    lags = [2, 0, 7]
    got = hat._lagged_squares(d, lags)
    for p in range(3):
        for q in range(3):
            k_max = max(lags[p], lags[q])
            total = 0.0
            for k in range(-k_max, k_max + 1):
                g = sum(d[i, p] * d[i + k, q] for i in range(n) if 0 <= i + k < n) / n
                total += g * g
            assert got[p, q] == pytest.approx(total, rel=1e-12)
