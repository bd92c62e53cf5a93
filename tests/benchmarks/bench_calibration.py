"""Calibration of the decision risk (issue 24, item 2), with more replicas than the unit tests
(tests/test_risk_calibration.py) can afford. Prints, for each case of tests/risk_sim.py (AR(1) at
ν ≈ 10, 50, 500 and a Schuler-like AR(2); M = 1, true D_x at the limit):

- at the boundary: the share of runs called GOOD with verdict_risk ≤ α and called BAD with
  verdict_risk ≤ α (both wrong), α = 1 % and 5 %, against α + 3 SE;
- coverage of the one-sided σ_TS bound and of the χ² interval at P = 0.9 (among the runs with
  figures), with the binomial SE, and the share of runs without figures (not available);
- over σ_TS/σ_max ~ U(0.7, 1.4): per bin of reported risk (≤ 5 %, 5–20 %, 20–50 %) the runs, the
  mean reported risk and the observed wrong share (target: within 5 points);

and the time taken.

    uv run python tests/benchmarks/bench_calibration.py [trials per case, default 1000]
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import risk_sim as S


def main() -> int:
    trials = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    t_all = time.perf_counter()
    ok = True
    print(f"{trials} trials per case and check; P = {S.P}")
    for case in S.CASES:
        t0 = time.perf_counter()
        rows = S.boundary(case, trials, 1000)
        avail = np.isfinite(rows[:, 1])
        print(f"{case.label}: figures not available in {np.mean(~avail):.1%} of the runs at the limit")
        for a in (0.01, 0.05):
            g, b = S.boundary_shares(rows, a)
            se = math.sqrt(a * (1 - a) / trials)
            fine = g <= a + 3 * se and b <= a + 3 * se
            ok &= fine
            print(
                f"  boundary α = {a:.0%}: GOOD with risk ≤ α {g:.4f}, BAD with risk ≤ α {b:.4f} "
                f"(≤ α + 3 SE = {a + 3 * se:.4f}, SE {se:.4f})  {'PASS' if fine else 'FAIL'}"
            )
        k = int(avail.sum())
        for j, what in ((4, "σ_TS bound (one-sided)"), (5, "χ² interval (two-sided)")):
            cov = float(np.mean(rows[avail, j] > 0))
            se = math.sqrt(S.P * (1 - S.P) / max(k, 1))
            fine = abs(cov - S.P) <= 3 * se
            print(
                f"  coverage of the {what}: {cov:.4f} of {k} (nominal {S.P}, SE {se:.4f})  "
                f"{'PASS' if fine else ('conservative' if cov > S.P else 'FAIL')}"
            )
            ok &= cov >= S.P - 3 * se
        sp = S.spread(case, trials, 7000)
        for (lo, hi), k, mean_r, wrong, _ in S.bin_table(sp):
            fine = k == 0 or abs(wrong - mean_r) <= 0.05
            se_w = math.sqrt(max(wrong * (1 - wrong), 1e-12) / k) if k else math.nan
            print(
                f"  spread, reported risk in ({lo:.0%}, {hi:.0%}]: {k} runs, mean reported {mean_r:.4f}, "
                f"observed wrong {wrong:.4f} (SE {se_w:.4f})  {'PASS' if fine else 'FAIL'}"
            )
            ok &= fine
        print(f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"total {time.perf_counter() - t_all:.0f} s: {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
