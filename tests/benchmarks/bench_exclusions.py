"""Excluded intervals: exclusion_mask against the one-interval-after-another loop it replaced.

Run:  uv run python tests/benchmarks/bench_exclusions.py [--samples N]
Both are timed in the same run on the same data (best of 3): n samples at 10 Hz with k intervals of
5 s, k = 10, 100, 1000 and 10 000 (the project file's limit per run); the loop is O(n·k), so it is
timed only up to k = 1000 and extrapolated (linear in k) for 10 000. Both must give the same counts
and the same mask. The requirement: at k = 10 000, exclusion_mask is at least 50 times faster than
the loop's extrapolated time, and overlapping intervals (every interval overlapping the next) cost
at most 3 times disjoint ones. Exits 1 on FAIL.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from heading_gui.analysis.exclusions import exclusion_mask


def one_by_one(t: np.ndarray, t0: float, intervals: list[tuple[float, float]]) -> tuple[Any, list[int]]:
    keep = None
    counts = []
    for a, b in intervals:
        inside = (t >= t0 + a) & (t <= t0 + b)
        if keep is not None:
            inside &= keep
            keep &= ~inside
        else:
            keep = ~inside
        counts.append(int(np.count_nonzero(inside)))
    return keep, counts


def best(fn: Callable[[], Any], repeats: int = 3) -> tuple[float, Any]:
    out, times = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=2_000_000)
    n = ap.parse_args().samples
    t = np.arange(n) / 10.0
    span = t[-1]
    ok = True
    loop_per_interval = None
    for k in (10, 100, 1000, 10_000):
        step = span / k
        disjoint = [(i * step, i * step + min(5.0, 0.5 * step)) for i in range(k)]
        new_s, (inside, counts) = best(lambda d=disjoint: exclusion_mask(t, 0.0, d))
        if k <= 1000:
            old_s, (keep, counts_old) = best(
                lambda d=disjoint: one_by_one(t, 0.0, d), repeats=1 if k == 1000 else 3
            )
            assert counts == counts_old and np.array_equal(~inside, keep)
            loop_per_interval = old_s / k
            old_txt = f"{old_s:8.3f} s"
        else:
            old_s = loop_per_interval * k
            old_txt = f"{old_s:8.3f} s (extrapolated)"
        ratio = old_s / new_s
        print(f"n = {n}, k = {k:6d}: loop {old_txt}, exclusion_mask {new_s:8.4f} s, ratio {ratio:8.1f}")
        if k == 10_000 and ratio < 50:
            ok = False
    k = 10_000
    step = span / k
    overlapping = [(i * step, (i + 1.5) * step) for i in range(k)]
    disjoint = [(i * step, (i + 0.5) * step) for i in range(k)]
    over_s, _ = best(lambda: exclusion_mask(t, 0.0, overlapping))
    dis_s, _ = best(lambda: exclusion_mask(t, 0.0, disjoint))
    print(f"k = {k}: overlapping {over_s:.4f} s, disjoint {dis_s:.4f} s, ratio {over_s / dis_s:.2f}")
    ok = ok and over_s <= 3 * dis_s + 0.05
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
