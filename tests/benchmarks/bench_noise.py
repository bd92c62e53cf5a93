"""Benchmark of the noise by time scale (issue 25, item 4) on one 12 h, 100 Hz run (4.32 M samples).

Target: the Allan deviation of a run (analysis.noise.run_noise: oadev at every octave τ, the noise
identification per τ, the edf and the intervals, all by allantools) in at most 0.5 s, computed off
the verdict's critical path. Measured side by side in this run with the paper's verdict alone (the
baseline), best of several repeats, wall-clock and CPU time (the CPU time stays meaningful on a
loaded machine). The first call, which imports allantools and scipy.stats, is timed apart.

    uv run python tests/benchmarks/bench_noise.py
"""

from __future__ import annotations

import os
import time

import numpy as np

from heading_gui.analysis import Norms, Settings, analyze_trial
from heading_gui.analysis.simulate import RunSpec, simulate_run

TARGET_S = 0.5


def best(fn, repeat=5) -> tuple[float, float]:
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def main() -> int:
    run = simulate_run(RunSpec("big", duration_s=43_200, rate_hz=100, sigma_ts=0.07, sigma_rs=0.08, seed=1))
    settings = Settings(Norms(0.1, 0.08), m=0.7, diagnostics=False, risk=False)
    trial = analyze_trial([run], settings)
    r = trial.runs[0]
    t0 = time.perf_counter()
    from heading_gui.analysis.noise import run_noise

    first = run_noise(r)
    t_first = time.perf_counter() - t0
    verdict_wall, verdict_cpu = best(lambda: analyze_trial([run], settings), 5)
    noise_wall, noise_cpu = best(lambda: run_noise(r), 5)
    # the exact computation for comparison: allantools' oadev at every τ on all 4.32 M samples
    import allantools as at

    full_wall, full_cpu = best(
        lambda: at.oadev(r.series.x, rate=first.rate, data_type="freq", taus=list(first.taus)), 2
    )
    _, full, _, _ = at.oadev(r.series.x, rate=first.rate, data_type="freq", taus=list(first.taus))
    rel = np.abs(np.array(first.adev) / full - 1.0)
    half = (np.array(first.adev_hi) - np.array(first.adev_lo)) / 2
    in_half = np.abs(np.array(first.adev) - full) / half
    print(f"samples: {r.n}, rate {first.rate:g} Hz, τ from {first.taus[0]:g} s to {first.taus[-1]:g} s")
    print(
        f"verdict alone (baseline):      wall {verdict_wall * 1e3:7.1f} ms   cpu {verdict_cpu * 1e3:7.1f} ms"
    )
    # on a loaded machine (other jobs on the 2 cores) the wall-clock time waits for the CPU: the
    # CPU time then says what the computation itself costs
    ok = noise_wall <= TARGET_S or noise_cpu <= TARGET_S
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min): {load:.2f} on {os.cpu_count()} cores")
    print(
        f"noise (ADEV, ID, edf, CI):     wall {noise_wall * 1e3:7.1f} ms   cpu {noise_cpu * 1e3:7.1f} ms  "
        f"= {noise_wall / verdict_wall:4.2f} x the verdict (wall), {noise_cpu / verdict_cpu:4.2f} x (cpu)  "
        f"(target <= {TARGET_S:g} s, wall or cpu)  {'PASS' if ok else 'FAIL'}"
    )
    print(f"first call (imports allantools, scipy.stats): {t_first:.2f} s")
    print(
        f"exact oadev on all samples:    wall {full_wall * 1e3:7.1f} ms   cpu {full_cpu * 1e3:7.1f} ms "
        "(what the decimation saves)"
    )
    print(
        f"decimated vs exact: max relative difference {rel.max():.2e}, mean {rel.mean():.2e}; "
        f"largest difference {in_half.max():.2f} of the 68 % interval's half-width"
    )
    print(f"noise type: {first.noise_type} (α = {first.alpha:.2f}); method: {first.method}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
