"""User-excluded intervals applied in O(n log n + k log k), not O(n·k).

A run may carry thousands of intervals and millions of samples; testing every sample against every
interval took minutes. Here the intervals are located in the sorted times by binary search, and each
stretch of samples is attributed to the first interval (in the given order) that covers it, so every
interval's count is exactly what the one-interval-after-another rule gives: a sample counts for the
first interval that contains it and is already gone for the later ones.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def exclusion_mask(
    t: np.ndarray, t0: float, intervals: Sequence[tuple[float, float]], kept_from: float | None = None
) -> tuple[np.ndarray, list[int]]:
    """(mask of the samples excluded, number of samples each interval removed).

    Interval (a, b) covers the samples with t0 + a <= t <= t0 + b. ``kept_from``: samples before
    this time were already dropped (the stabilization trim) and count for no interval. NaN times
    are never inside an interval.
    """
    n = t.size
    k = len(intervals)
    if k == 0 or n == 0:
        return np.zeros(n, dtype=bool), [0] * k
    sorted_t = bool(np.all(t[1:] >= t[:-1]))  # False with a NaN: argsort then puts them last
    order = None if sorted_t else np.argsort(t, kind="stable")
    ts = t if order is None else t[order]
    lo = np.array([t0 + a for a, _ in intervals], dtype=np.float64)
    hi = np.array([t0 + b for _, b in intervals], dtype=np.float64)
    left = np.searchsorted(ts, lo, side="left")  # first sample with t >= t0 + a
    right = np.searchsorted(ts, hi, side="right")  # first sample with t > t0 + b
    if kept_from is not None:
        left = np.maximum(left, np.searchsorted(ts, kept_from, side="left"))
    right = np.maximum(right, left)
    by_start = np.argsort(left, kind="stable")
    if np.all(right[by_start][:-1] <= left[by_start][1:]):
        # No two intervals share a sample (the usual case): each removes all it covers.
        edges = np.zeros(n + 1, dtype=np.int64)
        np.add.at(edges, left, 1)
        np.add.at(edges, right, -1)
        return _unsort(np.cumsum(edges[:-1]) > 0, order), (right - left).tolist()
    # Elementary segments between all interval ends; each goes to the first interval covering it.
    bounds = np.unique(np.concatenate([left, right]))
    seg_lo = np.searchsorted(bounds, left).tolist()
    seg_hi = np.searchsorted(bounds, right).tolist()
    nseg = bounds.size - 1
    owner = np.full(max(nseg, 0), -1, dtype=np.int64)
    nxt = list(range(nseg + 1))  # next segment not yet owned (path-halving union-find)

    def find(s: int) -> int:
        while nxt[s] != s:
            nxt[s] = nxt[nxt[s]]
            s = nxt[s]
        return s

    for j in range(k):
        s = find(seg_lo[j])
        while s < seg_hi[j]:
            owner[s] = j
            nxt[s] = s + 1
            s = find(s + 1)
    lengths = np.diff(bounds)
    owned = owner >= 0
    counts = np.bincount(owner[owned], weights=lengths[owned], minlength=k).astype(np.int64).tolist()
    edges = np.zeros(n + 1, dtype=np.int64)
    np.add.at(edges, bounds[:-1][owned], 1)
    np.add.at(edges, bounds[1:][owned], -1)
    return _unsort(np.cumsum(edges[:-1]) > 0, order), counts


def _unsort(mask_sorted: np.ndarray, order: np.ndarray | None) -> np.ndarray:
    if order is None:
        return mask_sorted
    mask = np.empty_like(mask_sorted)
    mask[order] = mask_sorted
    return mask
