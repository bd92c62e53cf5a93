"""Benchmark of the decision risk (issue 11) on one 12 h, 100 Hz run (4.32 M samples).

Target (issue 24): the whole analyze with risk on costs at most 0.3 s more than the paper's verdict
alone (risk off), the same run in the same process; the ratio of the two is printed. That covers
ν̂ and the exact bias (quadform), the bootstrap calibration of ν_eff (nucal, 400 series) and the
Monte Carlo of criteria (5)+(6). ν_eff alone at most 0.5 s.

Both settings are timed side by side in this run (best of several repeats): first the
command a user runs, `heading-gui analyze RUN.csv` against `heading-gui analyze RUN.csv --no-risk`
on a CSV file of 4.32 M rows (subprocesses: reading the file, the analysis, the table), then
analyze_trial in this process with and without the diagnostics, with white and with correlated
(AR(1), τ = 30 s) errors, whose longer autocorrelation makes the cutoff search go further.

Wall and CPU times are both printed; PASS/FAIL is judged on CPU time (of the process, or of the
subprocess), which is what the work costs: on this shared 2-core machine the wall time mostly
measures the other jobs (at a load of 10, ×3). On an idle machine the two agree for these
single-threaded parts.

    uv run python tests/benchmarks/bench_risk.py [--skip-cli]
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from heading_gui.analysis import Norms, Settings, analyze_trial
from heading_gui.analysis.method import prepare
from heading_gui.analysis.risk import effective_dof
from heading_gui.analysis.simulate import RunSpec, simulate_run

TARGET_S = 0.3  # the risk's extra CPU time over the paper's verdict alone


def best(fn, repeat=3):
    """(best wall time, best CPU time of this process) over `repeat` calls."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def verdict(extra: float, target: float) -> str:
    return "PASS" if extra <= target else "FAIL"


def write_csv(path: Path, tau: float) -> int:
    spec = RunSpec("big", duration_s=43_200, rate_hz=100, sigma_ts=0.07, sigma_rs=0.08, tau_ts_s=tau, seed=2)
    run = simulate_run(spec)
    with open(path, "w", encoding="ascii") as f:
        f.write("time,ts,rs\n")
        step = 1 << 20
        for i in range(0, run.t.size, step):
            block = np.column_stack([run.t[i : i + step], run.ts[i : i + step], run.rs[i : i + step]])
            np.savetxt(f, block, fmt=("%.2f", "%.5f", "%.5f"), delimiter=",")
    return run.t.size


def bench_cli(repeat: int = 3) -> bool:
    """`heading-gui analyze` of a 12 h, 100 Hz CSV, with and without --no-risk (best of `repeat`)."""
    with tempfile.TemporaryDirectory(prefix="bench_risk_") as tmp:
        path = Path(tmp) / "run_12h_100hz.csv"
        t0 = time.perf_counter()
        n = write_csv(path, 30.0)
        print(
            f"CLI: {path.name}, {n} rows, {path.stat().st_size / 1e6:.0f} MB "
            f"(written in {time.perf_counter() - t0:.0f} s)"
        )
        base = [sys.executable, "-m", "heading_gui", "analyze", str(path), "--sigma-max", "0.1"]
        base += ["--sigma-ref-max", "0.08", "--m", "0.7"]
        env = dict(os.environ, QT_QPA_PLATFORM="offscreen")

        def run(extra: list[str]) -> tuple[float, float]:
            t, r = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([*base, *extra], check=True, env=env, capture_output=True)
            r2 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (r2.ru_utime - r.ru_utime) + (r2.ru_stime - r.ru_stime)
            return time.perf_counter() - t, cpu

        times: dict[str, list[tuple[float, float]]] = {"off": [], "on": []}
        for _ in range(repeat):  # interleaved, so a load change on the machine hits both alike
            times["off"].append(run(["--no-risk"]))
            times["on"].append(run([]))
    ok = True
    for i, what in ((0, "wall"), (1, "CPU ")):
        t_off, t_on = min(v[i] for v in times["off"]), min(v[i] for v in times["on"])
        extra = t_on - t_off
        if i == 1:
            ok = extra <= TARGET_S
        print(
            f"  heading-gui analyze, {what}: --no-risk {t_off:6.2f} s, with risk {t_on:6.2f} s, "
            f"ratio {t_on / t_off:5.2f}, extra {extra * 1e3:6.0f} ms (target <= {TARGET_S * 1e3:.0f})"
            + (f"  {verdict(extra, TARGET_S)}" if i == 1 else "")
        )
        print(f"    all {what} (s): off " + " ".join(f"{v[i]:.2f}" for v in times["off"]))
        print(f"    all {' ' * len(what)} (s): on  " + " ".join(f"{v[i]:.2f}" for v in times["on"]))
    return ok


def main() -> int:
    ok = True
    if "--skip-cli" not in sys.argv:
        ok &= bench_cli()
    for label, tau in (("white errors", 0.0), ("AR(1) errors, τ = 30 s", 30.0)):
        spec = RunSpec(
            "big", duration_s=43_200, rate_hz=100, sigma_ts=0.07, sigma_rs=0.08, tau_ts_s=tau, seed=1
        )
        run = simulate_run(spec)
        print(f"{label}: {run.t.size} samples")
        for diag in (False, True):
            on = Settings(Norms(0.1, 0.08), m=0.7, diagnostics=diag, risk=True)
            off = on.with_changes(risk=False)
            analyze_trial([run], on)  # warm-up: imports, FFT plans
            (w_off, c_off) = best(lambda s=off, r=run: analyze_trial([r], s))
            (w_on, c_on) = best(lambda s=on, r=run: analyze_trial([r], s))
            extra = c_on - c_off
            ok &= extra <= TARGET_S
            print(
                f"  analyze, diagnostics {'on ' if diag else 'off'}: CPU risk off {c_off * 1e3:7.0f} ms, "
                f"risk on {c_on * 1e3:7.0f} ms, ratio {c_on / c_off:5.2f}, extra {extra * 1e3:6.0f} ms "
                f"(target <= {TARGET_S * 1e3:.0f})  {verdict(extra, TARGET_S)}; "
                f"wall {w_off * 1e3:.0f} / {w_on * 1e3:.0f} ms"
            )
        prep = prepare(run, Settings(Norms(0.1, 0.08), diagnostics=False))
        w_nu, c_nu = best(lambda p=prep: effective_dof(p.series.x, p.mean), repeat=5)
        dof = effective_dof(prep.series.x, prep.mean)
        ok &= c_nu <= 0.5
        print(
            f"  ν_eff alone: CPU {c_nu * 1e3:6.0f} ms, wall {w_nu * 1e3:6.0f} ms (ν = {dof.nu:.0f}, "
            f"cutoff lag {dof.lags})  (target <= 500)  {verdict(c_nu, 0.5)}"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
