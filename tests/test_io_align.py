"""Alignment of TS and RS: wrap-safe interpolation, gaps, epochs, lag estimation and its sign."""

from __future__ import annotations

import numpy as np
import pytest

from heading_gui.io.align import align, estimate_lag, interpolate_heading, wrap180
from heading_gui.io.model import Channel


def ch(name: str, t, h, kind: str = "relative") -> Channel:
    return Channel(
        name, np.asarray(t, dtype=float), np.mod(np.asarray(h, dtype=float), 360.0), time_kind=kind
    )  # type: ignore[arg-type]


def truth(t: np.ndarray) -> np.ndarray:
    """Turn-rich heading that crosses north: legs, turns and yaw."""
    return (
        350.0
        + 60.0 * np.sin(2 * np.pi * t / 120.0)
        + 20.0 * np.sin(2 * np.pi * t / 37.0 + 1.0)
        + 2.0 * np.sin(2 * np.pi * t / 8.0)
    )


def test_wrap180() -> None:
    assert wrap180(np.array([359.0, -359.0, 180.0, -180.0, 10.0])).tolist() == [
        -1.0,
        1.0,
        -180.0,
        -180.0,
        10.0,
    ]


def test_interpolation_across_north_goes_the_short_way() -> None:
    values, valid, reason = interpolate_heading(
        np.array([0.5, 1.0, 1.5]), np.array([0.0, 1.0, 2.0]), np.array([359.9, 0.1, 0.3]), 5.0
    )
    assert valid.all() and (reason == 0).all()
    assert values == pytest.approx([0.0, 0.1, 0.2], abs=1e-9)  # not 180.0
    # and the other way round
    v2, _, _ = interpolate_heading(np.array([0.5]), np.array([0.0, 1.0]), np.array([0.1, 359.9]), 5.0)
    assert v2 == pytest.approx([0.0], abs=1e-9)


def test_no_interpolation_across_gaps_or_outside_the_span() -> None:
    t = np.array([0.0, 1.0, 2.0, 10.0, 11.0])
    h = np.array([10.0, 11.0, 12.0, 20.0, 21.0])
    q = np.array([-0.5, 0.5, 5.0, 10.0, 10.5, 11.5])
    values, valid, reason = interpolate_heading(q, t, h, max_gap=2.0)
    assert reason.tolist() == [1, 0, 2, 0, 0, 1]
    assert valid.tolist() == [False, True, False, True, True, False]
    assert values[1] == pytest.approx(10.5) and values[3] == 20.0 and values[4] == pytest.approx(20.5)
    assert np.isnan(values[[0, 2, 5]]).all()


def test_slower_sensors_epochs_and_exact_values() -> None:
    t_ts = np.arange(0, 20, 0.1)  # 10 Hz
    t_rs = np.arange(0, 20, 0.04) + 0.01  # 25 Hz
    lin = lambda t: 355.0 + 1.0 * t  # noqa: E731 - a linear heading through north: interpolation is exact
    a = align(ch("TS", t_ts, lin(t_ts)), ch("RS", t_rs, lin(t_rs)))
    assert a.epochs == "ts" and a.details["interpolated"] == "rs"
    assert a.dropped == {"outside_span": 1, "in_gap": 0}  # t=0.0 lies before the first RS sample
    assert np.array_equal(a.t, t_ts[1:])
    assert a.rs == pytest.approx(np.mod(lin(t_ts[1:]), 360.0), abs=1e-9)
    b = align(ch("TS", t_rs, lin(t_rs)), ch("RS", t_ts, lin(t_ts)))  # now the RS is slower
    assert b.epochs == "rs" and b.details["interpolated"] == "ts"
    c = align(ch("TS", t_ts, lin(t_ts)), ch("RS", t_rs, lin(t_rs)), epochs="rs")
    assert c.epochs == "rs" and c.t.size == t_rs[t_rs <= t_ts[-1]].size


def test_identical_stamps_are_not_interpolated() -> None:
    t = np.arange(0, 10, 0.5)
    h_ts, h_rs = 100 + 0.3 * t, 100.2 + 0.3 * t
    a = align(ch("TS", t, h_ts), ch("RS", t, h_rs))
    assert a.details["interpolated"] is None and a.details["identical_stamps"] is True
    assert np.array_equal(a.ts, np.mod(h_ts, 360)) and np.array_equal(a.rs, np.mod(h_rs, 360))
    assert a.dropped == {}


def test_gaps_are_reported_and_not_bridged() -> None:
    t_ts = np.concatenate([np.arange(0, 10, 1.0), np.arange(20, 30, 1.0)])  # 10 s hole
    t_rs = np.arange(0, 30, 0.1)
    a = align(ch("TS", t_ts, 50 + 0 * t_ts), ch("RS", t_rs, 50 + 0 * t_rs))
    assert a.epochs == "ts"
    assert a.gaps == [{"start": 9.0, "end": 20.0, "duration": 11.0, "sensor": "ts"}]
    assert a.details["max_gap_s"] == pytest.approx(2.0)
    # now the hole is in the RS, which is interpolated: epochs inside it are dropped
    t_rs2 = np.concatenate([np.arange(0, 10, 0.1), np.arange(20, 30, 0.1)])
    t_ts2 = np.arange(0, 30, 1.0)
    b = align(ch("TS", t_ts2, 50 + 0 * t_ts2), ch("RS", t_rs2, 50 + 0 * t_rs2))
    assert b.dropped["in_gap"] == 10  # t = 10..19
    assert not np.any((b.t > 9.95) & (b.t < 20.0))
    assert any(g["sensor"] == "rs" for g in b.gaps)


def test_different_time_kinds_are_refused() -> None:
    with pytest.raises(ValueError, match="cannot align"):
        align(ch("TS", [0, 1, 2], [1, 2, 3], "epoch"), ch("RS", [0, 1, 2], [1, 2, 3], "relative"))


def _pair(lag: float, seed: int = 11, sigma: float = 0.05, duration: float = 600.0):
    rng = np.random.default_rng(seed)
    t_ts = np.arange(0, duration, 0.1)  # 10 Hz TS
    t_rs = np.arange(0, duration, 0.04) + 0.013  # 25 Hz RS, not in step with the TS
    ts = ch("TS", t_ts, truth(t_ts - lag) + rng.normal(0, sigma, t_ts.size))  # ts(t) = rs(t - lag)
    rs = ch("RS", t_rs, truth(t_rs) + rng.normal(0, sigma, t_rs.size))
    return ts, rs


@pytest.mark.parametrize("lag", [0.37, -0.37])
def test_lag_estimate_known_lag_and_sign(lag: float) -> None:
    ts, rs = _pair(lag)
    est = estimate_lag(ts, rs)
    assert est.observable
    assert est.lag_s == pytest.approx(lag, abs=0.005)  # a twentieth of the TS sample period
    assert est.correlation > 0.9
    assert est.std_at_lag < 0.1 < est.std_at_zero


def test_applying_the_lag_brings_the_spread_down_to_the_noise() -> None:
    sigma = 0.05
    ts, rs = _pair(0.37, sigma=sigma)
    est = estimate_lag(ts, rs)
    raw = align(ts, rs)
    fixed = align(ts, rs, lag=est.lag_s)
    d_raw = np.std(wrap180(raw.ts - raw.rs))
    d_fixed = np.std(wrap180(fixed.ts - fixed.rs))
    noise = sigma * np.sqrt(2.0)  # both sensors' noise (interpolation smooths the RS a little)
    assert d_raw > 10 * noise
    assert d_fixed == pytest.approx(noise, rel=0.15)
    assert est.std_at_lag == pytest.approx(d_fixed, rel=0.05)


def test_constant_heading_lag_is_not_observable() -> None:
    rng = np.random.default_rng(5)
    t_ts, t_rs = np.arange(0, 600, 0.1), np.arange(0, 600, 0.04)
    ts = ch("TS", t_ts, 123.0 + rng.normal(0, 0.05, t_ts.size))
    rs = ch("RS", t_rs, 123.0 + rng.normal(0, 0.05, t_rs.size))
    est = estimate_lag(ts, rs)
    assert est.observable is False and est.lag_s is None and est.std_at_lag is None
    assert "not observable" in est.note
    assert est.std_at_zero == pytest.approx(0.05 * np.sqrt(2), rel=0.2)


def test_lag_search_window_edge() -> None:
    ts, rs = _pair(3.0)
    est = estimate_lag(ts, rs, max_lag=1.0)  # the true lag lies outside the window
    assert not est.observable and "edge" in est.note


@pytest.mark.parametrize("lag", [0.0, 0.05, -0.123])
def test_lag_estimate_is_not_pulled_to_half_sample_shifts(lag: float) -> None:
    # Same 10 Hz epochs for both sensors, noise on both: minimising the variance of interpolated
    # differences would prefer a half-sample shift (interpolation averages noise); the estimate
    # must stay at the true lag.
    from dataclasses import replace

    from heading_gui.analysis.simulate import DEMO_SPECS, simulate_run

    run = simulate_run(replace(DEMO_SPECS[0], lag_s=lag))
    est = estimate_lag(ch("TS", run.t, run.ts), ch("RS", run.t, run.rs))
    assert est.lag_s == pytest.approx(lag, abs=0.005)


def test_unwrapped_at_and_interp_equal_the_full_unwrap():
    """The lag search's unwrapped values at a few samples (issue 14: no full-size copy) are the
    numbers of the full unwrap, bit for bit, and so are the rate grids interpolated from them."""
    from heading_gui.analysis.units import unwrap_at, unwrap_deg, wrap_jumps
    from heading_gui.io.align import _Unwrapped

    rng = np.random.default_rng(5)
    with_wraps = 0
    for trial in range(300):
        n = int(rng.integers(1, 3000))
        t = np.cumsum(rng.uniform(0.01, 1.0, n))
        h = np.cumsum(rng.normal(0.0, [1.0, 30.0, 90.0][trial % 3], n)) % 360.0
        full = unwrap_deg(h)
        with_wraps += wrap_jumps(h).size > 0
        idx = rng.integers(0, n, 200)
        assert np.array_equal(unwrap_at(h, idx), full[idx])
        grid = np.sort(rng.uniform(t[0] - 3.0, t[-1] + 3.0, int(rng.integers(1, 500))))
        if trial % 5 == 0:  # grid points on the samples themselves
            grid = np.sort(np.concatenate((grid, t[::3])))
        assert np.array_equal(_Unwrapped(h).interp(grid, t), np.interp(grid, t, full)), trial
    assert with_wraps > 150  # most series cross 0/360, in both directions


def test_aligned_headings_are_read_only_views():
    """Identical stamps: the run's headings are the channel's samples, not copies, and cannot be
    written through (a write raises instead of changing the import's data)."""
    t = np.arange(100.0)
    ts = Channel("TS", t, np.full(100, 10.0))
    rs = Channel("RS", t, np.full(100, 11.0))
    a = align(ts, rs)
    assert np.shares_memory(a.ts, ts.heading) and np.shares_memory(a.rs, rs.heading)
    assert np.shares_memory(a.t, ts.t)
    for arr in (a.t, a.ts, a.rs):
        with pytest.raises(ValueError):
            arr[0] = 1.0


def test_a_time_array_shared_by_both_channels_gives_the_same_lag_as_two_copies() -> None:
    """The columns of one file share their time stamps: the grid's brackets are found once for
    both (_shared_brackets), and every number is what two separate arrays give."""
    rng = np.random.default_rng(7)
    t = np.arange(200_000) * 0.01
    true = 100.0 + 40.0 * np.sin(t / 30.0) + 25.0 * np.sin(t / 7.0)
    ts_h = np.mod(np.interp(t - 0.035, t, true) + rng.normal(0, 0.02, t.size), 360.0)
    rs_h = np.mod(true + rng.normal(0, 0.02, t.size), 360.0)
    shared = estimate_lag(Channel("TS", t, ts_h), Channel("RS", t, rs_h))
    apart = estimate_lag(Channel("TS", t, ts_h), Channel("RS", t.copy(), rs_h))
    assert shared.observable and shared == apart
    assert shared.lag_s == pytest.approx(0.035, abs=0.003)
