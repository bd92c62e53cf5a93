"""Cutting a long record into runs: windows [t_start, t_end) on a time line.

A window holds exactly the samples with t_start <= t < t_end (t in seconds from the first common
sample). A run found in the data ends one sample period after its last sample (never past the
next run's first sample), so the windows of consecutive runs never share a sample and each run's
window holds all its samples.
"""

from __future__ import annotations

import math

import numpy as np

from .units import unwrap_deg, wrap180

Window = tuple[float, float]

#: Steady-course defaults (--split course=DEGREES): the course is the heading averaged over
#: COURSE_SMOOTH_S (removes yaw of a few seconds' period); it is steady where its rate is below
#: COURSE_RATE_DEG_S for at least COURSE_MIN_S; neighbouring steady stretches whose mean courses
#: differ by less than the given change are one run.
COURSE_SMOOTH_S = 60.0
COURSE_RATE_DEG_S = 0.05
COURSE_MIN_S = 300.0


def _period(t: np.ndarray) -> float:
    return float(np.median(np.diff(t), overwrite_input=True)) if t.size > 1 else 0.0


def _segments(t: np.ndarray, starts: np.ndarray, lasts: np.ndarray) -> list[Window]:
    """Windows from the index of each segment's first and last sample."""
    dt = _period(t)
    out: list[Window] = []
    for k, (i, j) in enumerate(zip(starts.tolist(), lasts.tolist(), strict=True)):
        end = float(t[j]) + dt if dt > 0 else math.nextafter(float(t[j]), math.inf)
        if k + 1 < len(starts):
            end = min(end, float(t[starts[k + 1]]))
        out.append((float(t[i]), end))
    return out


def split_gaps(t: np.ndarray, gap_s: float) -> list[Window]:
    """One window per stretch of samples whose time steps are all at most ``gap_s``."""
    t = np.asarray(t, dtype=np.float64)
    if not gap_s > 0:
        raise ValueError(f"the gap must be a number of seconds > 0, got {gap_s!r}")
    if t.size == 0:
        return []
    cut = np.flatnonzero(np.diff(t) > gap_s)
    starts = np.concatenate(([0], cut + 1))
    lasts = np.concatenate((cut, [t.size - 1]))
    return _segments(t, starts, lasts)


def split_every(t: np.ndarray, step_s: float) -> list[Window]:
    """Windows [k·step, (k+1)·step) from the origin, those holding at least one sample."""
    t = np.asarray(t, dtype=np.float64)
    if not step_s > 0:
        raise ValueError(f"the length must be a number of seconds > 0, got {step_s!r}")
    if t.size == 0:
        return []
    k = np.floor(t / step_s).astype(np.int64)
    ks = k[np.concatenate(([True], k[1:] != k[:-1]))] if np.all(k[1:] >= k[:-1]) else np.unique(k)
    return [(float(k * step_s), float((k + 1) * step_s)) for k in ks.tolist()]


def smoothed_course(t: np.ndarray, heading: np.ndarray, smooth_s: float = COURSE_SMOOTH_S) -> np.ndarray:
    """The unwrapped heading averaged over a centred window of ``smooth_s`` seconds (by time, so
    irregular sampling and gaps are handled)."""
    u = unwrap_deg(np.asarray(heading, dtype=np.float64))
    c = np.concatenate(([0.0], np.cumsum(u - u[0])))
    lo = np.searchsorted(t, t - smooth_s / 2, side="left")
    hi = np.searchsorted(t, t + smooth_s / 2, side="right")
    return u[0] + (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def split_course(
    t: np.ndarray,
    heading: np.ndarray,
    change_deg: float,
    *,
    rate_deg_s: float = COURSE_RATE_DEG_S,
    min_s: float = COURSE_MIN_S,
    smooth_s: float = COURSE_SMOOTH_S,
    gap_s: float | None = None,
) -> list[Window]:
    """Runs on steady courses: stretches where the smoothed course turns slower than
    ``rate_deg_s`` for at least ``min_s`` seconds; neighbouring stretches whose mean courses differ
    by less than ``change_deg`` are one run (a yaw or a small correction is not a new course). A
    data gap longer than ``gap_s`` (default: the larger of 10 s and 10 sample periods) ends a run.
    """
    t = np.asarray(t, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    if not change_deg > 0:
        raise ValueError(f"the course change must be a number of degrees > 0, got {change_deg!r}")
    if t.size < 3:
        return []
    dt = _period(t)
    gap = gap_s if gap_s is not None else max(10.0, 10.0 * dt)
    course = smoothed_course(t, heading, smooth_s)
    half = smooth_s / 2
    rate = (np.interp(t + half, t, course) - np.interp(t - half, t, course)) / np.maximum(
        np.minimum(t + half, t[-1]) - np.maximum(t - half, t[0]), dt
    )
    steady = np.abs(rate) < rate_deg_s
    breaks = np.concatenate(([True], np.diff(t) > gap))  # a sample that starts anew after a gap
    after = np.concatenate((breaks[1:], [True]))  # the last sample before a gap (or of the data)
    first = steady & (breaks | np.concatenate(([True], ~steady[:-1])))
    last = steady & (after | np.concatenate((~steady[1:], [True])))
    legs = [
        (i, j)
        for i, j in zip(np.flatnonzero(first).tolist(), np.flatnonzero(last).tolist(), strict=True)
        if t[j] - t[i] >= min_s
    ]
    if not legs:
        return []
    merged: list[list[int]] = [[*legs[0]]]
    for i, j in legs[1:]:
        pi, pj = merged[-1]
        same = abs(float(wrap180(np.mean(course[i : j + 1]) - np.mean(course[pi : pj + 1])))) < change_deg
        contiguous = not breaks[pj + 1 : i + 1].any()
        if same and contiguous:
            merged[-1][1] = j
        else:
            merged.append([i, j])
    return _segments(t, np.array([m[0] for m in merged]), np.array([m[1] for m in merged]))


def select(t: np.ndarray, window: Window) -> slice:
    """The samples of sorted ``t`` in [t_start, t_end), as a slice."""
    lo = int(np.searchsorted(t, window[0], side="left"))
    hi = int(np.searchsorted(t, window[1], side="left"))
    return slice(lo, max(lo, hi))


def parse_split(spec: str) -> tuple[str, float]:
    """'gaps=10', 'every=3600', 'course=20' -> (kind, value); ValueError says what is wrong."""
    kind, sep, value = spec.partition("=")
    kind = kind.strip().lower()
    if not sep or kind not in ("gaps", "every", "course"):
        raise ValueError(f"{spec!r}: expected gaps=SECONDS, every=SECONDS or course=DEGREES")
    try:
        v = float(value)
    except ValueError:
        raise ValueError(f"{spec!r}: {value!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{spec!r}: the value must be a finite number > 0")
    return kind, v


def split(t: np.ndarray, heading: np.ndarray, kind: str, value: float) -> list[Window]:
    if kind == "gaps":
        return split_gaps(t, value)
    if kind == "every":
        return split_every(t, value)
    if kind == "course":
        return split_course(t, heading, value)
    raise ValueError(f"unknown split {kind!r}")
