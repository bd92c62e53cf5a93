"""Coverage and false-warning rates of the N-cornered hat (issue 25), and what it costs.

For σ ratios 1:1:1, 1:5:6 and 1:10:12 (N = 3) and 1:1:1:1, 1:5:6:8 and 1:10:12:8 (N = 4), the
best sensor at σ = 0.01°, white Gaussian errors, n = 5 000 epochs, P = 0.9, each case simulated
`--replicas` times (≥ 200, fixed seeds):

- independent errors: the coverage of each sensor's interval (the bootstrap's, and beside it the
  χ²-Satterthwaite interval the module gave before), and the false-warning rate: the share of
  replicas whose independence is rejected (before: the share with any negative raw estimate, each
  of which was reported as correlated errors);
- correlated errors: the best sensor shares a common error with the second (e_1 = c + u_1,
  e_2 = k·c + u_2, var(c) = 0.6·σ_1², k = 3 as in the demo's INS pair where σ_2 allows; σ_1 and σ_2
  as in the independent case; ρ printed): the detection rate (rejected), and when not rejected the
  coverage of the intervals that are then shown (what the hat cannot detect).

- independent errors correlated in time (AR(1), φ up to 0.97): coverage and false warnings.

Then the time of the hat on one 12 h, 100 Hz three-sensor trial (4.32 M epochs): the whole
n_cornered_hat, and the bootstrap alone (independent of the number of epochs).

    uv run python tests/benchmarks/bench_hat.py [--replicas 300]
"""

from __future__ import annotations

import argparse
import time
from itertools import combinations

import numpy as np

from heading_gui.analysis.hat import n_cornered_hat, raw_weights
from heading_gui.analysis.hat_bootstrap import REPLICAS, pivot_quantiles
from heading_gui.analysis.kfactor import normal_quantile_two_sided
from heading_gui.analysis.risk import variance_interval

BASE = 0.01
N_EPOCHS = 5000
P = 0.9
CASES = [(1, 1, 1), (1, 5, 6), (1, 10, 12), (1, 1, 1, 1), (1, 5, 6, 8), (1, 10, 12, 8)]
SHARED = 0.6  # var(c)/σ_1² of the correlated case
BOOT = 5000  # bootstrap replicas per hat here (the module's default is REPLICAS, for P up to 0.997)


def gain(sig: np.ndarray) -> float:
    """k of e_2 = k·c + u_2: 3 (the demo's) where σ_2 allows, else k²·var(c) = 0.8·σ_2²."""
    return float(min(3.0, np.sqrt(0.8 * sig[1] ** 2 / (SHARED * sig[0] ** 2))))


def correlation(sig: np.ndarray) -> float:
    return gain(sig) * SHARED * sig[0] ** 2 / (sig[0] * sig[1])


def errors(rng: np.random.Generator, sig: np.ndarray, n: int, correlated: bool) -> np.ndarray:
    e = rng.standard_normal((n, sig.size)) * sig
    if correlated:
        # e_1 = c + u_1, e_2 = k·c + u_2 with var(c) = SHARED·σ_1²: the totals σ_1, σ_2 kept
        sc2, k = SHARED * sig[0] ** 2, gain(sig)
        c = rng.normal(0.0, np.sqrt(sc2), n)
        e[:, 0] = c + rng.normal(0.0, np.sqrt(sig[0] ** 2 - sc2), n)
        e[:, 1] = k * c + rng.normal(0.0, np.sqrt(sig[1] ** 2 - k * k * sc2), n)
    return e


def old_interval(raw: float, se: float, p: float, max_nu: float) -> tuple[float, float]:
    """χ² with Satterthwaite's ν = 2σ̂⁴/SE², [0, raw + z·SE] for a negative raw estimate."""
    v = max(raw, 0.0)
    if v <= 0 or se <= 0:
        return 0.0, max(v, raw + normal_quantile_two_sided(p) * se)
    nu = min(max(2 * v * v / (se * se), 1.0), max_nu)
    return variance_interval(v, nu, p)


def run_case(ratio: tuple[int, ...], correlated: bool, reps: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    sig = BASE * np.array(ratio, dtype=float)
    v2 = sig**2
    names = list("abcd")[: sig.size]
    hits = np.zeros(sig.size)
    old_hits = np.zeros(sig.size)
    shown = rejected = old_warned = 0
    for _ in range(reps):
        h = (123.0 + errors(rng, sig, N_EPOCHS, correlated)) % 360.0
        r = n_cornered_hat(names, [h], p=P, replicas=BOOT)
        rejected += r.independence_rejected
        old_warned += any(s.negative for s in r.sensors)
        for k, s in enumerate(r.sensors):
            lo, hi = old_interval(s.raw_variance, s.se, P, N_EPOCHS - 1)
            old_hits[k] += lo <= v2[k] <= hi
        if not r.independence_rejected:
            shown += 1
            hits += [s.variance_ci[0] <= t <= s.variance_ci[1] for s, t in zip(r.sensors, v2, strict=True)]
    return {
        # independent: coverage over all replicas (a rejected one shows no interval: a miss)
        "cover": hits / (reps if not correlated else max(shown, 1)),
        "old_cover": old_hits / reps,
        "rejected": rejected / reps,
        "old_warned": old_warned / reps,
        "shown": shown,
    }


AR_CASES = [((1, 5, 6), (0.9, 0.9, 0.9)), ((1, 10, 12), (0.0, 0.95, 0.95)), ((1, 1, 1), (0.97, 0.5, 0.0))]


def run_ar(ratio: tuple[int, ...], phis: tuple[float, ...], reps: int, seed: int) -> dict:
    """Coverage (a rejected replica counted as a miss) with AR(1) errors of unit-variance scale."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    sig = BASE * np.array(ratio, dtype=float)
    hits = np.zeros(sig.size)
    rejected = 0
    for _ in range(reps):
        e = np.column_stack(
            [
                lfilter([1.0], [1.0, -ph], rng.standard_normal(N_EPOCHS)) * np.sqrt(1 - ph * ph) * s
                for s, ph in zip(sig, phis, strict=True)
            ]
        )
        r = n_cornered_hat(list("abc"), [(10.0 + e) % 360.0], p=P, replicas=BOOT)
        rejected += r.independence_rejected
        if not r.independence_rejected:
            hits += [
                s.variance_ci[0] <= t <= s.variance_ci[1] for s, t in zip(r.sensors, sig**2, strict=True)
            ]
    return {"cover": hits / reps, "rejected": rejected / reps}


def fmt_cover(c: np.ndarray) -> str:
    return " ".join(f"{x:5.3f}" for x in c)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicas", type=int, default=300)
    args = ap.parse_args()
    reps = max(args.replicas, 200)
    se = np.sqrt(P * (1 - P) / reps)
    print(
        f"N-cornered hat, n = {N_EPOCHS}, P = {P}, {reps} replicas per case (binomial SE of a coverage "
        f"{se:.3f}), {BOOT} bootstrap replicas per hat\n"
    )
    t0 = time.perf_counter()
    print("independent errors")
    print(
        f"{'σ ratio':<12} {'coverage (bootstrap-t)':<28} {'coverage (χ², before)':<28} "
        f"{'false warning':>13} {'before':>7}"
    )
    for k, ratio in enumerate(CASES):
        d = run_case(ratio, False, reps, 100 + k)
        print(
            f"{':'.join(map(str, ratio)):<12} {fmt_cover(d['cover']):<28} {fmt_cover(d['old_cover']):<28} "
            f"{d['rejected']:>13.3f} {d['old_warned']:>7.3f}"
        )
    print("\ncorrelated errors (the best sensor shares a common error with the second)")
    print(f"{'σ ratio':<12} {'ρ_12':>5} {'detected':>8} {'coverage when shown':<28} {'shown':>5}")
    for k, ratio in enumerate(CASES):
        d = run_case(ratio, True, reps, 200 + k)
        cover = fmt_cover(d["cover"]) if d["shown"] else "—"
        rho = correlation(BASE * np.array(ratio, dtype=float))
        print(
            f"{':'.join(map(str, ratio)):<12} {rho:>5.2f} {d['rejected']:>8.3f} {cover:<28} {d['shown']:>5}"
        )
    print("\nindependent errors correlated in time (AR(1), φ per sensor), coverage")
    for k, (ratio, phis) in enumerate(AR_CASES):
        d = run_ar(ratio, phis, reps, 300 + k)
        print(
            f"{':'.join(map(str, ratio)):<12} φ = {phis}  {fmt_cover(d['cover'])}  "
            f"false warning {d['rejected']:.3f}"
        )
    print(f"\nsimulations: {time.perf_counter() - t0:.1f} s")

    rng = np.random.default_rng(1)
    n = 4_320_000
    h = (100.0 + rng.standard_normal((n, 3)) * np.array([0.01, 0.1, 0.12])) % 360.0
    t, c = time.perf_counter(), time.process_time()
    n_cornered_hat(list("abc"), [h], p=0.997)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    pairs = list(combinations(range(3), 2))
    w = raw_weights(3, pairs)
    t, c = time.perf_counter(), time.process_time()
    pivot_quantiles(np.array([1e-4, 1e-2, 1.44e-2]), w, pairs, n - 1.0, 0.997)
    bwall, bcpu = time.perf_counter() - t, time.process_time() - c
    print(
        f"12 h at 100 Hz, three sensors (4.32 M epochs): the hat {wall:.2f} s wall, {cpu:.2f} s CPU; "
        f"of which the bootstrap ({REPLICAS} replicas) {bwall * 1e3:.0f} ms wall, {bcpu * 1e3:.0f} ms CPU"
    )


if __name__ == "__main__":
    main()
