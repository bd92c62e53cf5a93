"""Benchmark of the decision risk (issue 11) on one 12 h, 100 Hz run (4.32 M samples).

Target: the whole analyze_trial with risk on costs at most 1.5 s more than with risk off; ν_eff
alone at most 0.5 s. Both settings are timed side by side in this run (best of several repeats),
with and without the diagnostics, and with correlated (AR(1), τ = 30 s) errors, whose longer
autocorrelation makes the cutoff search go further.

    uv run python tests/benchmarks/bench_risk.py
"""

from __future__ import annotations

import time

from heading_gui.analysis import Norms, Settings, analyze_trial
from heading_gui.analysis.method import prepare
from heading_gui.analysis.risk import effective_dof
from heading_gui.analysis.simulate import RunSpec, simulate_run


def best(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    ok = True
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
            t_off = best(lambda s=off, r=run: analyze_trial([r], s))
            t_on = best(lambda s=on, r=run: analyze_trial([r], s))
            extra = t_on - t_off
            ok &= extra <= 1.5
            print(
                f"  analyze, diagnostics {'on ' if diag else 'off'}: risk off {t_off * 1e3:7.0f} ms, "
                f"risk on {t_on * 1e3:7.0f} ms, ratio {t_on / t_off:5.2f}, extra {extra * 1e3:6.0f} ms "
                f"(target <= 1500)  {'PASS' if extra <= 1.5 else 'FAIL'}"
            )
        prep = prepare(run, Settings(Norms(0.1, 0.08), diagnostics=False))
        t_nu = best(lambda p=prep: effective_dof(p.series.x, p.mean))
        dof = effective_dof(prep.series.x, prep.mean)
        ok &= t_nu <= 0.5
        print(
            f"  ν_eff alone: {t_nu * 1e3:6.0f} ms (ν = {dof.nu:.0f}, cutoff lag {dof.lags})  "
            f"(target <= 500)  {'PASS' if t_nu <= 0.5 else 'FAIL'}"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
