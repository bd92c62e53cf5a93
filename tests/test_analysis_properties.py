"""Property tests of the method's invariances (hypothesis)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from heading_gui.analysis import Norms, Run, Settings, Verdict, analyze_run
from heading_gui.analysis.method import MIN_VERDICT_SAMPLES

S = Settings(Norms(0.1, 0.08), m=0.8, diagnostics=False)


@st.composite
def runs(draw):
    n = draw(st.integers(3, 400))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    true = rng.uniform(0, 360) + np.cumsum(rng.normal(0, 3, n))
    sd = draw(st.floats(0.01, 0.3))
    ts = np.mod(true + rng.normal(0, sd, n) + draw(st.floats(-1, 1)), 360)
    rs = np.mod(true + rng.normal(0, 0.05, n), 360)
    return Run("p", np.arange(n, dtype=float), ts, rs)


@given(runs(), st.floats(0, 360))
@settings(max_examples=60, deadline=None)
def test_rotating_both_sensors_changes_nothing(run, rot):
    a = analyze_run(run, S)
    b = analyze_run(Run("p", run.t, np.mod(run.ts + rot, 360), np.mod(run.rs + rot, 360)), S)
    assert abs(a.mean - b.mean) < 1e-9
    assert abs(a.variance - b.variance) <= 1e-9 * max(a.variance, 1e-12)
    x = np.mod(run.ts - run.rs + 180, 360) - 180
    dev = np.abs(x - a.criterion6.center)
    near_band = np.any(np.abs(dev - a.criterion6.limit_star) < 1e-9) or np.any(
        np.abs(dev - a.criterion6.limit_star_star) < 1e-9
    )
    if not near_band:  # only a sample within rounding of a band may flip
        assert (a.criterion6.n_plus, a.criterion6.n_plus_plus) == (
            b.criterion6.n_plus,
            b.criterion6.n_plus_plus,
        )
        if (
            abs(a.variance - a.criterion5.limit_good) > 1e-9
            and abs(a.variance - a.criterion5.limit_bad) > 1e-9
        ):
            assert a.verdict is b.verdict


@given(runs(), st.floats(-5, 5))
@settings(max_examples=60, deadline=None)
def test_variant_c_is_blind_to_a_constant_bias(run, bias):
    a = analyze_run(run, S)
    b = analyze_run(Run("p", run.t, np.mod(run.ts + bias, 360), run.rs), S)
    assert abs((b.mean - a.mean) - bias) < 1e-9
    assert abs(a.variance - b.variance) <= 1e-8 * max(a.variance, 1e-12)
    assert abs(b.sigma_ts - a.sigma_ts) < 1e-6


@given(runs())
@settings(max_examples=60, deadline=None)
def test_result_is_self_consistent(run):
    r = analyze_run(run, S)
    c5, c6 = r.criterion5, r.criterion6
    assert r.n == run.t.size and r.variance >= 0
    assert 0 <= c6.n_plus <= c6.n_plus_plus <= r.n  # the band (**) is inside the band (*)
    x = np.mod(run.ts - run.rs + 180, 360) - 180
    assert c6.n_plus == int(np.sum(np.abs(x - c6.center) > c6.limit_star))
    worst = Verdict.worst([c5.verdict, c6.verdict])
    assert r.paper_verdict is worst
    # fewer than 30 samples: no verdict (issue 22), the paper's kept in paper_verdict
    assert r.verdict is (worst if r.n >= MIN_VERDICT_SAMPLES else Verdict.UNDECIDED)
    assert r.confidence_limits.low <= r.confidence_limits.center <= r.confidence_limits.up
