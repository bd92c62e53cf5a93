"""The assumption checks of step 9 on one 12 h, 100 Hz run (4.32 M samples): the whole-array way
(scipy.stats.normaltest on full-size derived series, as up to issue 14) against diagnose() now
(the moments by blocks, K² from them), side by side in this process, best of several rounds each.

Both get the run's ρ1 and ν_eff, as the analysis passes them, so only the checks are timed; both
run their checks on one worker thread (WORKERS). Prints the times, the ratio, the peak memory each
allocates through numpy (tracemalloc), and the largest relative difference between the numbers the
two report. Target (issue 14's brief): diagnose() well under 0.4 s.

    uv run python tests/benchmarks/bench_diagnostics.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import math
import time
import tracemalloc
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy import stats

from heading_gui.analysis import Norms, Settings
from heading_gui.analysis.diagnostics import (
    MOVING_AVERAGE_WINDOW,
    diagnose,
    moving_average_residuals,
    reading,
    symmetric_first_differences,
)
from heading_gui.analysis.method import prepare
from heading_gui.analysis.simulate import RunSpec, simulate_run
from heading_gui.analysis.units import unwrap_deg

# --- the whole-array way, as it was (the reference) ------------------------------------------
_FLAT = 16 * float(np.finfo(float).eps)


def old_shape(x):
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


def old_check(name, x):
    n = int(x.size)
    shape = old_shape(x) if n >= 8 else None
    if shape is None:
        return (name, n, math.nan, math.nan, math.nan, math.nan)
    skew, kurt = shape
    k2 = p = math.nan
    if n >= 20:
        res = stats.normaltest(x)
        k2, p = float(res.statistic), float(res.pvalue)
    reading(skew, kurt)
    return (name, n, skew, kurt, k2, p)


def old_sensor(label, h):
    hu = unwrap_deg(h)
    first = old_check(f"{label} first", symmetric_first_differences(h, hu))
    res = old_check(f"{label} residuals", moving_average_residuals(h, unwrapped=hu))
    return first, res


def old_stationarity(x, segments=10):
    parts = np.array_split(x, segments)
    means = np.array([p.mean() for p in parts])
    variances = np.array([p.var(ddof=1) for p in parts])
    std = float(np.sqrt(x.var(ddof=1)))
    return (means.max() - means.min()) / std, variances.max() / variances.min()


def old_diagnose(x, ts, rs):
    with ThreadPoolExecutor(max_workers=1) as pool:
        parts = [pool.submit(old_check, "x", x)]
        if ts.size > MOVING_AVERAGE_WINDOW:
            parts += [pool.submit(old_sensor, "TS", ts), pool.submit(old_sensor, "RS", rs)]
        st = pool.submit(old_stationarity, x)
        checks = [parts[0].result()]
        (a, b), (c, d) = parts[1].result(), parts[2].result()
        return [*checks, a, c, b, d], st.result()


# ---------------------------------------------------------------------------------------------


def best(fn, rounds):
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def peak(fn):
    tracemalloc.start()
    fn()
    _, top = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return top


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    # the simulated course starts at 355° and turns: wraps through north, for the unwrap carry
    run = simulate_run(RunSpec("big", duration_s=43_200, rate_hz=100, sigma_ts=0.07, sigma_rs=0.08, seed=1))
    prep = prepare(run, Settings(Norms(0.1, 0.08), m=0.7))
    x, ts, rs = prep.series.x, prep.series.ts, prep.series.rs
    rho1, nu = prep.rho1, 1000.0

    def new():
        return diagnose(x, ts, rs, rho1, nu)

    def old():
        return old_diagnose(x, ts, rs)

    new()
    old()  # warm: imports, first touches
    t_old = t_new = math.inf
    for _ in range(args.rounds):  # alternated, so the shared machine's changes of speed hit both
        t_old = min(t_old, best(old, 1))
        t_new = min(t_new, best(new, 1))
    p_old, p_new = peak(old), peak(new)

    d = new()
    ref_checks, (ref_spread, ref_ratio) = old()
    worst = 0.0
    for c, r in zip(d.distributions, ref_checks, strict=True):
        for a, b in zip((c.skewness, c.excess_kurtosis, c.statistic, c.p_value), r[2:], strict=True):
            if b != 0 and math.isfinite(b):
                worst = max(worst, abs(a - b) / abs(b))
    for a, b in ((d.stationarity.mean_spread, ref_spread), (d.stationarity.variance_ratio, ref_ratio)):
        worst = max(worst, abs(a - b) / abs(b))

    print(f"samples: {x.size}, best of {args.rounds}, one worker thread each")
    print(f"whole-array checks (normaltest): {t_old * 1e3:8.1f} ms, peak {p_old / 2**20:6.1f} MiB allocated")
    print(f"diagnose() now (blocks, K²):     {t_new * 1e3:8.1f} ms, peak {p_new / 2**20:6.1f} MiB allocated")
    print(
        f"ratio old / new: {t_old / t_new:5.1f}x  (target: new well under 400 ms)  "
        f"{'PASS' if t_new < 0.4 else 'FAIL'}"
    )
    print(f"largest relative difference of the reported numbers: {worst:.2e}")
    return 0 if t_new < 0.4 else 1


if __name__ == "__main__":
    raise SystemExit(main())
