"""Calibration of the reported decision risk (issue 11, item 5): the long version of
tests/test_analysis_risk.py::test_reported_risk_is_calibrated_on_correlated_errors, run by hand.

For AR(1) differences with ρ from 0.5 to 0.99 and ν from 10 to 360 it measures, at the GOOD limit
itself (true D_x = σ_max² + M²σ_ref,max², M = 1: the worst case for a wrong GOOD),

    P(D̃x <= GOOD limit and reported risk <= r)   for r = 1, 2, 5, 10, 20 %,

with ν_eff as reported (bootstrap-calibrated, on D̃x/b), with ν̂ at face value, and with the
true ν, and prints the
excess over r. A calibrated risk has excess <= 0 up to the binomial spread √(r(1 − r)/N).

    uv run python tests/benchmarks/calibration_risk.py [trials per case, default 3000]
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from scipy.signal import lfilter

from heading_gui.analysis import risk as R

RS = (0.01, 0.02, 0.05, 0.1, 0.2)
CASES = (
    (0.99, 1000),
    (0.99, 2000),
    (0.5, 300),
    (0.9, 400),
    (0.99, 4000),
    (0.9, 950),
    (0.99, 10_000),
    (0.99, 36_000),
)
ALLOWED_EXCESS = 0.02  # on top of 3 binomial standard errors (the unit test, at ν̂ ≈ 40, grants 0.012)


def main() -> int:
    trials = int(sys.argv[1]) if len(sys.argv) > 1 else 3000
    ok = True
    print(f"{trials} trials per case; columns: excess of P(wrong GOOD with risk <= r) over r, r = {RS}")
    for rho, n in CASES:
        t0 = time.perf_counter()
        rng = np.random.default_rng(round(1000 * rho) + n)
        k = np.arange(1, 20_000)
        nu_true = (n - 1) / (1 + 2 * float(np.sum(rho ** (2 * k))))
        var, nu, nu_hat = np.empty(trials), np.empty(trials), np.empty(trials)
        for i in range(trials):
            w = rng.standard_normal(n)
            w[1:] *= math.sqrt(1 - rho**2)
            x = lfilter([1.0], [1.0, -rho], w)  # unit D_x: the GOOD limit, scaled out
            v = x.var(ddof=1)
            dof = R.calibrate(R.effective_dof(x, float(x.mean())), v)
            # the reported ν_eff on D̃x/b (NaN: not available, never a risk ≤ r); ν̂ at face value
            var[i], nu[i], nu_hat[i] = v / dof.bias_used, dof.nu, dof.nu_hat
        print(
            f"ρ = {rho}, n = {n}: true ν {nu_true:.1f}, median ν̂ {np.median(nu_hat):.1f}, "
            f"median ν reported {np.nanmedian(nu):.1f} ({time.perf_counter() - t0:.1f} s)"
        )
        for label, v in (("reported ν", nu), ("ν̂ face value", nu_hat), ("true ν", np.full(trials, nu_true))):
            p = np.array([R.chi2_cdf(a * b, a) for a, b in zip(v, var, strict=True)])
            excess = [float(np.mean(p <= r)) - r for r in RS]
            line = " ".join(f"{e:+.3f}" for e in excess)
            if label == "reported ν":
                bad = [
                    e > ALLOWED_EXCESS + 3 * math.sqrt(r * (1 - r) / trials)
                    for e, r in zip(excess, RS, strict=True)
                ]
                ok &= not any(bad)
                line += "  FAIL" if any(bad) else "  PASS"
            print(f"   {label:13s} {line}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
