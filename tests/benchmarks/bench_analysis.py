"""Benchmark of the analysis core on one 12 h, 100 Hz run (4.32 M samples).

Targets (issue 2): verdict (steps 1-8) within 10x one numpy.var over the same array; diagnostics
(step 9) under 1.5 s on a 2-core machine; peak memory under 4x the run's raw arrays.
Times are best of several repeats, measured side by side in this run.

    uv run python tests/benchmarks/bench_analysis.py
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np

from heading_gui.analysis import Norms, Settings, analyze_trial
from heading_gui.analysis.diagnostics import diagnose
from heading_gui.analysis.method import prepare
from heading_gui.analysis.simulate import RunSpec, simulate_run


def best(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    run = simulate_run(RunSpec("big", duration_s=43_200, rate_hz=100, sigma_ts=0.07, sigma_rs=0.08, seed=1))
    n = run.t.size
    x = np.asarray(run.ts - run.rs)
    # the paper's verdict alone (issue 2's targets); the decision risk has bench_risk.py
    verdict_settings = Settings(Norms(0.1, 0.08), m=0.7, diagnostics=False, risk=False)
    full_settings = Settings(Norms(0.1, 0.08), m=0.7, diagnostics=True, risk=False)

    t_var = best(lambda: np.var(x, ddof=1), 7)
    t_verdict = best(lambda: analyze_trial([run], verdict_settings), 5)
    prep = prepare(run, full_settings)
    t_diag = best(lambda: diagnose(prep.series.x, prep.series.ts, prep.series.rs, prep.rho1), 3)

    raw_bytes = run.t.nbytes + run.ts.nbytes + run.rs.nbytes
    tracemalloc.start()
    analyze_trial([run], verdict_settings)
    _, peak_verdict = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    tracemalloc.start()
    analyze_trial([run], full_settings)
    _, peak_full = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    ratio = t_verdict / t_var
    print(f"samples: {n}")
    print(f"numpy.var (baseline):        {t_var * 1e3:8.1f} ms")
    print(
        f"verdict, steps 1-8:          {t_verdict * 1e3:8.1f} ms  = {ratio:5.2f} x numpy.var  "
        f"(target <= 10)  {'PASS' if ratio <= 10 else 'FAIL'}"
    )
    print(
        f"diagnostics, step 9:         {t_diag * 1e3:8.1f} ms  = {t_diag / t_var:5.1f} x numpy.var  "
        f"(target < 1500 ms)  {'PASS' if t_diag < 1.5 else 'FAIL'}"
    )
    for label, peak in (("verdict", peak_verdict), ("verdict + diagnostics", peak_full)):
        r = peak / raw_bytes
        print(
            f"peak memory, {label + ':':24s} {peak / 2**20:7.1f} MiB = {r:4.2f} x raw arrays "
            f"({raw_bytes / 2**20:.1f} MiB)  (target < 4)  {'PASS' if r < 4 else 'FAIL'}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
