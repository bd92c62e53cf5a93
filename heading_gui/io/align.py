"""Putting the TS and RS heading series on common epochs, and estimating their time offset.

Headings are angles: they are interpolated on the unwrapped series (so that 359.9° -> 0.1° goes
the short way round) and wrapped back into [0, 360). The faster sensor is interpolated onto the
slower one's epochs, never across a gap and never outside its own span: an epoch without a valid
pair of neighbours is dropped (and counted), not invented.

Sign convention of the lag: ``lag_s`` is positive when the TS lags the RS, i.e. the TS reports at
time t the heading the RS reported at t - lag (ts(t) ≈ rs(t - lag)). Applying it means shifting
the TS time stamps by -lag. A lag belongs to the sensor under test, so it is applied only on
request.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ..analysis.run import Pairing
from ..analysis.units import unwrap_at, wrap180, wrap360, wrap_jumps
from .model import Channel

__all__ = [
    "COINCIDE_S",
    "METHODS",
    "Aligned",
    "LagEstimate",
    "align",
    "estimate_lag",
    "interpolate_heading",
    "wrap180",
    "wrap360",
]

Epochs = Literal["slower", "ts", "rs"]
_TIE = 0.01  # sample periods within 1 % count as the same rate
_MAX_LAG_GRID = 1 << 17  # points of the uniform grid used for the cross-correlation
_MAX_STD = 50_000  # epochs used for std_at_lag / std_at_zero
_MIN_GRID_S = 0.1  # the rate correlation needs no finer grid: _refine_lag refines
_LEVEL = 0.8  # the refined lag is the midpoint of the rate covariance's crossings of this level
_RATE_SPAN_S = 0.5  # heading rates are differences over this span: the same low-pass on both sides


def _median_period(t: np.ndarray) -> float:
    """Median sample period (from at most ~20 000 intervals: plenty, and fast on long records)."""
    if t.size < 2:
        return float("inf")
    # every step-th interval only: the same values as np.diff(t)[::step], without the full-size diff
    step = max(1, (t.size - 1) // 20_000)
    d = t[1::step] - t[: t.size - 1 : step]
    return float(np.median(d))


class _Unwrapped:
    """A heading's unwrapped values where they are asked for, the same numbers as
    ``unwrap_deg(heading)[index]``: a 12 h record's full unwrapped copy is 35 MB of fresh memory
    (per sensor) that the rate grids, which look at a few hundred thousand samples, do not need."""

    def __init__(self, heading: np.ndarray) -> None:
        self.heading = np.asarray(heading, dtype=np.float64)
        self.jumps = wrap_jumps(self.heading)

    def at(self, index: np.ndarray) -> np.ndarray:
        return unwrap_at(self.heading, index, self.jumps)

    def interp(self, grid: np.ndarray, t: np.ndarray, sel: np.ndarray | None = None) -> np.ndarray:
        """``np.interp(grid, t, unwrap_deg(heading))``: the same pairs of samples bracket every
        grid point, so the numbers are the same. ``sel``: ``_brackets(grid, t)`` when known."""
        n = t.size
        if n < 2:
            return np.interp(grid, t, self.at(np.zeros(n, dtype=np.intp)))
        if sel is None:
            sel = _brackets(grid, t)
        return np.interp(grid, t[sel], self.at(sel))


def _brackets(grid: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The samples of t (at least two) that bracket the grid points, and its ends, ascending."""
    n = t.size
    i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, n - 2)
    sel = np.concatenate((i, i + 1, [0, n - 1]))
    sel.sort()  # np.unique hashes: ten times slower here than a sort and a comparison
    return sel[np.concatenate(([True], sel[1:] != sel[:-1]))]


def _shared_brackets(grid: np.ndarray, ts: Channel, rs: Channel) -> np.ndarray | None:
    """The columns of one delimited file share one time array: their grid points' brackets (a
    binary search of the grid in a 12 h record, ~50 ms) are found once for both."""
    return _brackets(grid, ts.t) if ts.t is rs.t and ts.t.size >= 2 else None


def interpolate_heading(
    t_new: np.ndarray,
    t: np.ndarray,
    heading: np.ndarray,
    max_gap: float,
    unwrapped: _Unwrapped | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heading at ``t_new`` from the series (t, heading), wrap-safe.

    Returns (values in [0, 360), valid, reason) where reason is 0 valid, 1 outside the series'
    span, 2 the bracketing samples are more than ``max_gap`` apart. Exact time matches are always
    valid. Invalid values are NaN.
    """
    values, valid, reason, _ = _interpolate(t_new, t, heading, max_gap, unwrapped)
    return values, valid, reason


#: Epochs of the two sensors within this many seconds of each other are one epoch: the pair is made
#: of the two samples as they are, without interpolation (issue 22: stamps rounded differently by
#: two loggers must not cost the RS a share of its noise variance).
COINCIDE_S = 1e-3


def _interpolate(
    t_new: np.ndarray,
    t: np.ndarray,
    heading: np.ndarray,
    max_gap: float,
    unwrapped: _Unwrapped | None = None,
    snap: float = 0.0,
    fractions: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """``interpolate_heading``, and with ``fractions`` each point's fraction f between its two
    bracketing samples (0 or 1 on a sample; NaN where invalid). With ``snap`` > 0 a point within
    ``snap`` seconds of a sample takes that sample's value as it is (f = 0 or 1), gap or not."""
    t_new = np.asarray(t_new, dtype=np.float64)
    u = _Unwrapped(heading) if unwrapped is None else unwrapped
    n = t.size
    reason = np.zeros(t_new.size, dtype=np.int8)
    if n == 0:
        reason[:] = 1
        nan = np.full(t_new.size, np.nan)
        return nan, np.zeros(t_new.size, dtype=bool), reason, nan.copy() if fractions else None
    if n == 1:
        exact = np.abs(t_new - t[0]) <= snap if snap > 0 else t_new == t[0]
        reason[~exact] = 1
        values = np.where(exact, wrap360(u.at(np.zeros(1, dtype=np.intp))[0]), np.nan)
        return values, exact, reason, np.where(exact, 0.0, np.nan) if fractions else None
    # one binary search, then the linear interpolation by hand (np.interp would search again)
    i = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, n - 2)
    t0, t1 = t[i], t[i + 1]
    span = t1 - t0
    if snap > 0:
        near0, near1 = np.abs(t_new - t0) <= snap, np.abs(t1 - t_new) <= snap
        exact = near0 | near1
        outside = ~exact & ((t_new < t[0]) | (t_new > t[-1]))
    else:
        outside = (t_new < t[0]) | (t_new > t[-1])
        exact = (t_new == t0) | (t_new == t1)
    gap = ~exact & ~outside & (span > max_gap)
    reason[outside] = 1
    reason[gap] = 2
    valid = reason == 0
    u0 = u.at(i)
    frac = (t_new - t0) / span
    if snap > 0 and exact.any():
        # a sample within the tolerance is the pair's value as it is: the nearer end of the bracket
        frac = np.where(near0 & (~near1 | (np.abs(t_new - t0) <= np.abs(t1 - t_new))), 0.0, frac)
        frac = np.where(exact & (frac != 0.0), 1.0, frac)
    values = u0 + (u.at(i + 1) - u0) * frac
    values = wrap360(values)
    values[~valid] = np.nan
    if not fractions:
        return values, valid, reason, None
    frac[~valid] = np.nan
    return values, valid, reason, frac


_BLOCK = 1 << 16  # samples per block of a scan: the temporaries stay in cache, none is full-size


def _gaps(t: np.ndarray, max_gap: float, sensor: str) -> list[dict[str, Any]]:
    found = []
    for i in range(0, t.size - 1, _BLOCK):
        d = t[i + 1 : i + _BLOCK + 1] - t[i : min(i + _BLOCK, t.size - 1)]  # np.diff, by blocks
        j = np.flatnonzero(d > max_gap)
        if j.size:
            found.append(j + i)
    idx = np.concatenate(found) if found else np.zeros(0, dtype=np.intp)
    return [
        {"start": float(t[i]), "end": float(t[i + 1]), "duration": float(t[i + 1] - t[i]), "sensor": sensor}
        for i in idx.tolist()
    ]


@dataclass(frozen=True, eq=False)
class Aligned:
    """TS and RS headings on common epochs ``t`` (in the RS time frame when a lag was applied)."""

    t: np.ndarray
    ts: np.ndarray
    rs: np.ndarray
    epochs: Literal["ts", "rs"]
    dropped: dict[str, int] = field(default_factory=dict)
    gaps: list[dict[str, Any]] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)
    pairing: Pairing | None = None


Method = Literal["interpolate", "nearest"]
METHODS: tuple[str, ...] = ("interpolate", "nearest")


def align(
    ts: Channel,
    rs: Channel,
    *,
    epochs: Epochs = "slower",
    max_gap: float | None = None,
    lag: float = 0.0,
    method: Method = "interpolate",
) -> Aligned:
    """Put TS and RS on common epochs (by default the slower sensor's; on a tie the TS's).

    ``method``: "interpolate" (default) interpolates the other sensor linearly onto the kept epochs
    (an epoch within COINCIDE_S of one of its samples takes that sample as it is); "nearest" takes
    the other sensor's nearest sample within half its sample period, as it is, each sample at most
    once (for logs whose stamps are jittered copies of common epochs). ``max_gap`` (seconds;
    default twice the slower sensor's median sample period): no interpolation across a longer gap,
    and gaps longer than this are reported. ``lag`` (seconds, positive when the TS lags): the TS
    time stamps are shifted by -lag first. The result's ``pairing`` says per pair what was done
    (analysis.run.Pairing).
    """
    if epochs not in ("slower", "ts", "rs"):
        raise ValueError(f"epochs must be 'slower', 'ts' or 'rs' (got {epochs!r})")
    if method not in METHODS:
        raise ValueError(f"pairing must be one of {', '.join(METHODS)} (got {method!r})")
    if ts.time_kind != rs.time_kind:
        raise ValueError(f"cannot align {ts.name} ({ts.time_kind} time) with {rs.name} ({rs.time_kind} time)")
    t_ts = ts.t - lag if lag else ts.t
    p_ts, p_rs = _median_period(t_ts), _median_period(rs.t)
    if epochs == "slower":
        tie = abs(p_ts - p_rs) <= _TIE * max(p_ts, p_rs)
        # on a tie keep the TS samples as they are: it is the sensor under test
        which: Literal["ts", "rs"] = "ts" if tie or p_ts > p_rs else "rs"
    else:
        which = epochs
    slower = max(p_ts, p_rs)
    if max_gap is None:
        max_gap = 2.0 * slower if np.isfinite(slower) else float("inf")
    gaps = _gaps(t_ts, max_gap, "ts")
    # the columns of one delimited file share one time array: the same gaps for both, scanned once
    gaps += [{**g, "sensor": "rs"} for g in gaps] if rs.t is t_ts else _gaps(rs.t, max_gap, "rs")
    gaps.sort(key=lambda g: g["start"])
    details: dict[str, Any] = {
        "periods_s": {"ts": p_ts, "rs": p_rs},
        "max_gap_s": max_gap,
        "lag_applied_s": float(lag),
    }
    if t_ts is rs.t or (t_ts.size == rs.t.size and np.array_equal(t_ts, rs.t)):
        details["interpolated"] = None
        details["identical_stamps"] = True
        pairing = Pairing("identical", which)
        return Aligned(
            _shared(t_ts), _shared(ts.heading), _shared(rs.heading), which, {}, gaps, details, pairing
        )
    details["identical_stamps"] = False
    other_name: Literal["ts", "rs"] = "ts" if which == "rs" else "rs"
    if which == "rs":
        t, own, o_t, o_h, o_p = rs.t, rs.heading, t_ts, ts.heading, p_ts
    else:
        t, own, o_t, o_h, o_p = t_ts, ts.heading, rs.t, rs.heading, p_rs
    details["interpolated"] = other_name
    if method == "nearest":
        other, valid, reason, offset, motion = _nearest(t, o_t, o_h, o_p, max_gap)
        g = None
        details["interpolated"] = None
        details["nearest"] = other_name
    else:
        other, valid, reason, frac = _interpolate(t, o_t, o_h, max_gap, snap=COINCIDE_S, fractions=True)
        assert frac is not None
        # the white-noise variance factor of each pair, and its distance to the nearer sample
        g = (1.0 - frac) ** 2 + frac**2
        offset = _offsets(t, o_t, frac)
        motion = None
    n_out = int(np.count_nonzero(reason == 1))
    n_gap = int(np.count_nonzero(reason == 2))
    n_taken = int(np.count_nonzero(reason == 3))
    dropped = {"outside_span": n_out, "in_gap": n_gap}
    if method == "nearest":
        dropped["no_sample_near"] = n_gap
        dropped["in_gap"] = 0
        dropped["sample_taken"] = n_taken
    if n_out + n_gap + n_taken:
        t, own, other = t[valid], own[valid], other[valid]
        g, offset, motion = (None if a is None else a[valid] for a in (g, offset, motion))
    else:
        t, own = _shared(t), _shared(own)
    out_ts, out_rs = (other, own) if which == "rs" else (own, other)
    pairing = Pairing(
        method,
        which,
        other_name,
        g,
        offset,
        motion,
    )
    return Aligned(t, out_ts, out_rs, which, dropped, gaps, details, pairing)


def _offsets(t_new: np.ndarray, t: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """Each point's distance in seconds to the nearer of its two bracketing samples (NaN where the
    fraction is)."""
    n = t.size
    if n < 2:
        return np.where(np.isfinite(frac), np.abs(t_new - t[0]) if n else np.nan, np.nan)
    i = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, n - 2)
    return np.where(np.isfinite(frac), np.minimum(np.abs(t_new - t[i]), np.abs(t[i + 1] - t_new)), np.nan)


def _nearest(
    t_new: np.ndarray, t: np.ndarray, heading: np.ndarray, period: float, max_gap: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The nearest sample of (t, heading) to each point, within half the series' sample period,
    each sample paired at most once (with the nearest of the points that chose it).

    Returns (values, valid, reason, offset in s, motion in degrees): reason 0 valid, 1 outside the
    series' span, 2 no sample within half a period, 3 the sample went to a nearer point. motion is
    the series' heading rate at the sample (central difference of the unwrapped heading, never
    across a gap longer than ``max_gap``) times the offset: what the time between the two stamps
    adds to the difference."""
    m = t_new.size
    n = t.size
    reason = np.zeros(m, dtype=np.int8)
    if n == 0:
        reason[:] = 1
        nan = np.full(m, np.nan)
        return nan, np.zeros(m, dtype=bool), reason, nan.copy(), nan.copy()
    half = 0.5 * period if np.isfinite(period) else np.inf
    j = np.clip(np.searchsorted(t, t_new), 1, max(n - 1, 1)) if n > 1 else np.zeros(m, dtype=np.intp)
    if n > 1:
        left = t_new - t[j - 1] <= t[j] - t_new
        j = np.where(left, j - 1, j)
    dt = t_new - t[j]
    far = np.abs(dt) > max(half, COINCIDE_S)
    outside = far & ((t_new < t[0]) | (t_new > t[-1]))
    reason[outside] = 1
    reason[far & ~outside] = 2
    # one sample, one pair: where two points chose the same sample, the nearer keeps it
    cand = np.flatnonzero(reason == 0)
    if cand.size > 1:
        order = np.lexsort((np.abs(dt[cand]), j[cand]))
        c = cand[order]
        repeat = np.concatenate(([False], j[c][1:] == j[c][:-1]))
        reason[c[repeat]] = 3
    valid = reason == 0
    u = _Unwrapped(heading)
    values = np.where(valid, wrap360(u.at(j)), np.nan)
    if n > 2:
        lo, hi = np.clip(j - 1, 0, n - 1), np.clip(j + 1, 0, n - 1)
        # one-sided at the ends and beside a gap
        lo = np.where(t[j] - t[lo] > max_gap, j, lo)
        hi = np.where(t[hi] - t[j] > max_gap, j, hi)
        span = t[hi] - t[lo]
        ul, uh = u.at(lo), u.at(hi)
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.where(span > 0, (uh - ul) / span, 0.0)
    else:
        rate = np.zeros(m)
    motion = np.where(valid, rate * dt, np.nan)
    return values, valid, reason, np.abs(dt), motion


def _shared(a: np.ndarray) -> np.ndarray:
    """The channel's own samples, read-only, instead of a copy: the run's arrays are never
    written to (a write would raise here, not change the import's data), and a 12 h run's three
    copies would be 104 MB of fresh memory. The run moves the time origin into a new array."""
    v = a.view()
    v.flags.writeable = False
    return v


@dataclass(frozen=True)
class LagEstimate:
    """Time offset between TS and RS; ``lag_s`` > 0 when the TS lags (None: not observable)."""

    lag_s: float | None
    std_at_lag: float | None  # std of the wrapped TS - RS differences with the lag applied
    std_at_zero: float | None  # ... without it
    correlation: float | None  # normalised cross-correlation of the heading rates at the peak
    observable: bool = False
    note: str = ""
    window_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "lag_s": self.lag_s,
            "std_at_lag": self.std_at_lag,
            "std_at_zero": self.std_at_zero,
            "correlation": self.correlation,
            "observable": self.observable,
            "note": self.note,
            "window_s": self.window_s,
        }


class _Pair:
    """Wrapped differences TS - RS on (up to ``limit`` of) the slower sensor's epochs, for a trial lag."""

    def __init__(
        self,
        ts: Channel,
        rs: Channel,
        max_gap: float,
        limit: int | None,
        periods: tuple[float, float],
        unwrapped: tuple[_Unwrapped, _Unwrapped],
    ) -> None:
        self.ts_slower = periods[0] >= periods[1]
        slow, fast = (ts, rs) if self.ts_slower else (rs, ts)
        step = max(1, slow.t.size // limit) if limit else 1
        self.t = slow.t[::step]
        self.h = slow.heading[::step]
        self.ft, self.fh = fast.t, fast.heading
        self.fu = unwrapped[1] if self.ts_slower else unwrapped[0]
        self.max_gap = max_gap

    def diffs(self, lag: float) -> np.ndarray:
        # ts(t) ≈ rs(t - lag): on RS epochs compare ts(t + lag) with rs(t), on TS ones ts(t) with rs(t - lag)
        shift = lag if not self.ts_slower else -lag
        other, valid, _ = interpolate_heading(self.t + shift, self.ft, self.fh, self.max_gap, self.fu)
        d = self.h[valid] - other[valid] if self.ts_slower else other[valid] - self.h[valid]
        return wrap180(d)

    def std(self, lag: float) -> float:
        d = self.diffs(lag)
        return float(np.std(d)) if d.size > 1 else float("nan")


def estimate_lag(
    ts: Channel,
    rs: Channel,
    *,
    max_lag: float | None = None,
    max_gap: float | None = None,
    min_correlation: float = 0.5,
    refine: bool = True,
) -> LagEstimate:
    """Estimate the TS-RS time offset from the cross-correlation of the heading rates.

    The rates are first differences of the unwrapped headings on a common uniform grid (at the
    faster rate, coarsened for very long records), correlated by FFT within ±``max_lag`` (default
    the smaller of 10 s and 5 % of the common span); the peak is refined by parabolic interpolation
    and then, on a grid at the faster sample period, to the midpoint of the rate covariance's
    crossings of 80 % of its peak (see _refine_lag). Without turns (rates no more than noise) the
    lag is reported as not observable.
    """
    p_ts, p_rs = _median_period(ts.t), _median_period(rs.t)
    if max_gap is None:
        max_gap = 2.0 * max(p_ts, p_rs)
    # the spread of the differences is a diagnostic: 50 000 epochs pin it down to 0.3 %
    unwrapped = (_Unwrapped(ts.heading), _Unwrapped(rs.heading))
    periods = (p_ts, p_rs)
    pair_std = _Pair(ts, rs, max_gap, _MAX_STD, periods, unwrapped) if ts.count > 1 and rs.count > 1 else None
    std0 = pair_std.std(0.0) if pair_std is not None else None

    def nothing(note: str, window: float = 0.0, corr: float | None = None) -> LagEstimate:
        return LagEstimate(None, None, std0, corr, False, note, window)

    if not (ts.count > 3 and rs.count > 3):
        return nothing("too few samples to estimate a lag")
    a = max(float(ts.t[0]), float(rs.t[0]))
    b = min(float(ts.t[-1]), float(rs.t[-1]))
    span = b - a
    if span <= 0:
        return nothing("the TS and RS records do not overlap in time")
    window = float(max_lag) if max_lag is not None else min(10.0, 0.05 * span)
    dt = max(min(p_ts, p_rs), span / _MAX_LAG_GRID, _MIN_GRID_S)
    n = int(span / dt) + 1
    k_max = int(np.ceil(window / dt))
    if n < 4 * k_max + 8 or k_max < 1:
        return nothing("the records are too short for the lag search window", window)
    grid = a + np.arange(n) * dt
    # rates as differences over ~0.5 s: the same smoothing on both sides leaves the peak in place
    # but lifts the turn signal above the sample-to-sample noise
    m = max(1, round(_RATE_SPAN_S / dt))
    if n <= m + 4 * k_max + 8:
        return nothing("the records are too short for the lag search window", window)
    gap_lists = _channel_gaps((ts, rs), (p_ts, p_rs), max_gap)
    rates, valid = _rates(grid, m, (ts, rs), unwrapped, gap_lists)
    # the differences over m steps are smooth: every (m // 2)-th is enough for the coarse peak
    q = max(1, m // 2)
    r_ts, r_rs = (r[::q].copy() for r in rates)
    valid = valid[::q]
    dt *= q
    k_max = int(np.ceil(window / dt))
    for r in (r_ts, r_rs):
        r[~valid] = 0.0
        if valid.any():
            r[valid] -= r[valid].mean()
    e_ts, e_rs = float(np.dot(r_ts, r_ts)), float(np.dot(r_rs, r_rs))
    if e_ts <= 0 or e_rs <= 0:
        return nothing("the heading does not change: the lag is not observable", window)
    # c[k] = sum_j r_ts[j + k] r_rs[j]: peaks at k = lag / dt when ts(t) ≈ rs(t - lag)
    lags = np.arange(-k_max, k_max + 1)
    c = _xcorr(r_ts, r_rs, k_max) / np.sqrt(e_ts * e_rs)
    i = int(np.argmax(c))
    corr = float(c[i])
    if corr < min_correlation:
        return nothing(
            f"heading rates of TS and RS correlate at most {corr:.2f} (< {min_correlation}): "
            "too few turns, the lag is not observable",
            window,
            corr,
        )
    if i == 0 or i == c.size - 1:
        return nothing(f"the correlation peaks at the edge of the ±{window:g} s search window", window, corr)
    c0, c1, c2 = c[i - 1], c[i], c[i + 1]
    denom = c0 - 2 * c1 + c2
    delta = 0.5 * (c0 - c2) / denom if denom < 0 else 0.0
    lag = (lags[i] + float(np.clip(delta, -0.5, 0.5))) * dt
    if refine:
        lag = _refine_lag(ts, rs, unwrapped, (p_ts, p_rs), max_gap, a, b, window, lag, dt, gap_lists)
    std_lag = pair_std.std(lag) if pair_std is not None else None
    return LagEstimate(float(lag), std_lag, std0, corr, True, "", window)


def _refine_lag(
    ts: Channel,
    rs: Channel,
    unwrapped: tuple[_Unwrapped, _Unwrapped],
    periods: tuple[float, float],
    max_gap: float,
    a: float,
    b: float,
    window: float,
    lag: float,
    coarse_dt: float,
    gap_lists: tuple[list[dict[str, Any]], list[dict[str, Any]]] | None = None,
) -> float:
    """Refine the lag to a small fraction of the sample period.

    The covariance of the heading rates, C(k) = sum_j r_ts(t_j + k dt) r_rs(t_j), is computed at
    whole steps of a fine grid around the coarse peak; the lag is the midpoint of the two points
    where C falls to 80 % of its peak (linear interpolation between steps). C is symmetric about the
    true lag (it is the rates' autocovariance, shifted), so the midpoint is unbiased wherever the
    lag falls between grid points. Deliberately not the variance of the differences: linear
    interpolation between noisy samples averages their noise, so that variance is smallest half a
    sample period away from the true lag.
    """
    fine_dt = max(min(periods), (b - a) / _MAX_LAG_GRID)
    k0 = round(lag / fine_dt)
    lo, hi = a + window + 2 * coarse_dt, b - window - 2 * coarse_dt
    grid = np.arange(lo, hi, fine_dt)
    m = max(1, round(_RATE_SPAN_S / fine_dt))
    n = grid.size - m
    if n < 10 * (abs(k0) + 2):
        return lag
    if gap_lists is None:
        gap_lists = _channel_gaps((ts, rs), periods, max_gap)
    rates, valid = _rates(grid, m, (ts, rs), unwrapped, gap_lists)
    r_ts, r_rs = (np.where(valid, r - r[valid].mean(), 0.0) if valid.any() else r for r in rates)
    cache: dict[int, float] = {}

    k_lim = int(np.ceil(window / fine_dt))
    if n <= 4 * k_lim + 8:
        return lag
    # a Hann taper on the RS stretch: without it the edges of a finite record make the covariance
    # of a slowly swinging heading lopsided, which moves the level crossings
    core = r_rs[2 * k_lim : n - 2 * k_lim] * np.hanning(n - 4 * k_lim)

    def cov(k: int) -> float:
        # the same RS stretch for every shift: a sum over a shrinking overlap would tilt the peak
        # towards zero lag
        if k not in cache:
            cache[k] = float(np.dot(r_ts[2 * k_lim + k : n - 2 * k_lim + k], core))
        return cache[k]

    # climb to the peak, then walk down each side to the crossing of the level; the peak's width
    # depends on the heading's spectrum (a slow swing gives a broad peak), so the walk is adaptive
    k = k0
    while abs(k) < k_lim and max(cov(k - 1), cov(k + 1)) > cov(k):
        k = k - 1 if cov(k - 1) > cov(k + 1) else k + 1
    peak = cov(k)
    if peak <= 0 or abs(k) >= k_lim:
        return lag
    level = _LEVEL * peak
    left, right = k, k
    while cov(left - 1) > level:
        left -= 1
        if k - left > k_lim or left <= -2 * k_lim:
            return lag
    while cov(right + 1) > level:
        right += 1
        if right - k > k_lim or right >= 2 * k_lim:
            return lag
    # crossings of the level, by linear interpolation between the grid steps
    x_left = left - 1 + (level - cov(left - 1)) / (cov(left) - cov(left - 1))
    x_right = right + (cov(right) - level) / (cov(right) - cov(right + 1))
    return float(0.5 * (x_left + x_right) * fine_dt)


def _rates(
    grid: np.ndarray,
    m: int,
    channels: tuple[Channel, Channel],
    unwrapped: tuple[_Unwrapped, _Unwrapped],
    gap_lists: tuple[list[dict[str, Any]], list[dict[str, Any]]],
) -> tuple[list[np.ndarray], np.ndarray]:
    """Each channel's heading rate over m grid steps on the grid, and where both are valid (no
    grid point of the difference in a gap). The two channels on two threads: numpy lets go of the
    GIL in the searches, gathers and sums that make them, and nothing else runs meanwhile."""
    n = grid.size
    sel = _shared_brackets(grid, *channels)

    def one(i: int) -> tuple[np.ndarray, np.ndarray]:
        g = unwrapped[i].interp(grid, channels[i].t, sel)
        ok = np.ones(n, dtype=bool)
        for gp in gap_lists[i]:
            ok[np.searchsorted(grid, gp["start"], "right") : np.searchsorted(grid, gp["end"], "left")] = False
        bad = np.concatenate(([0], np.cumsum(~ok)))
        return g[m:] - g[:-m], (bad[m + 1 :] - bad[: n - m]) == 0

    with ThreadPoolExecutor(max_workers=2, thread_name_prefix="lag") as pool:
        (r_ts, ok_ts), (r_rs, ok_rs) = pool.map(one, (0, 1))
    return [r_ts, r_rs], ok_ts & ok_rs


def _channel_gaps(
    channels: tuple[Channel, Channel], periods: tuple[float, float], max_gap: float
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Each channel's gaps beyond max(max_gap, 2 periods), as the rate grids need them: one scan of
    each time array for the coarse search and the refinement both (and one for both channels when
    they share their time stamps, as the columns of one delimited file do)."""
    (c0, c1), (p0, p1) = channels, periods
    g0 = _gaps(c0.t, max(max_gap, 2.0 * p0), "")
    if c1.t is c0.t and max(max_gap, 2.0 * p1) == max(max_gap, 2.0 * p0):
        return g0, g0
    return g0, _gaps(c1.t, max(max_gap, 2.0 * p1), "")


def _xcorr(a: np.ndarray, b: np.ndarray, k_max: int) -> np.ndarray:
    """sum_j a[j + k] b[j] for k = -k_max..k_max: by FFT, or by dot products when the window is small."""
    n = a.size
    nfft = 1 << int(np.ceil(np.log2(n + k_max + 1)))
    if (2 * k_max + 1) * n > 20 * nfft * np.log2(nfft):
        cc = np.fft.irfft(np.fft.rfft(a, nfft) * np.conj(np.fft.rfft(b, nfft)), nfft)
        return cc[np.arange(-k_max, k_max + 1) % nfft]
    out = np.empty(2 * k_max + 1)
    for i, k in enumerate(range(-k_max, k_max + 1)):
        out[i] = np.dot(a[k:], b[: n - k]) if k >= 0 else np.dot(a[: n + k], b[-k:])
    return out
