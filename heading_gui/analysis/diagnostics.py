"""The paper's checks of its own assumptions (step 9). They are reported, never change a verdict.

- Normality of the differences x (after drift removal), of each sensor's symmetrical first
  differences phi_(i-1) - phi_(i+1) (which cancel the true heading's slow part, section B), and of each
  sensor's residuals from a symmetrical moving average.
- Stationarity: the run cut into segments whose means and variances are compared.

With n in the millions every normality test rejects any real data, so the test (D'Agostino-Pearson
K^2, built from skewness and kurtosis and valid for large n) is reported for completeness while the
plain-language reading rests on the effect sizes (skewness, excess kurtosis: 0 for a normal,
-1.2 for a uniform).
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from .results import Diagnostics, DistributionCheck, Stationarity
from .units import heading_difference, unwrap_deg

MOVING_AVERAGE_WINDOW = 11
SEGMENTS = 10
K2_TEST = "D'Agostino-Pearson K²"  # scipy.stats.normaltest
_FLAT = 16 * float(np.finfo(float).eps)
#: Threads for the checks. One: they then run beside the criteria, ν_eff and the risk (the
#: caller's thread) and the scipy.stats import. Two checks at once measured no faster on the
#: shared two-core machine and held ~100 MB more (two sets of 35 MB temporaries in flight).
WORKERS = 1


def _shape(x: np.ndarray) -> tuple[float, float] | None:
    """(skewness, excess kurtosis) from population moments, in two passes over x; None when
    x has no spread beyond the rounding of its mean (the ratios would be 0/0 or rounding noise).

    Computed here rather than by scipy.stats.skew and scipy.stats.kurtosis, which take six times
    as long on a 4 M-sample run, each going over the deviations again."""
    n = x.size
    mean = float(x.mean())
    d = x - mean
    # scipy.stats warns of catastrophic cancellation below 10 eps |mean|; 16 leaves a margin for
    # the rounding of its own mean
    if max(-float(d.min()), float(d.max())) <= _FLAT * abs(mean):
        return None
    d2 = d * d
    m2 = float(d2.sum()) / n
    m3 = float(np.dot(d2, d)) / n
    m4 = float(np.dot(d2, d2)) / n
    return m3 / m2**1.5, m4 / (m2 * m2) - 3.0


def reading(skew: float, kurt: float) -> str:
    """Plain-language reading of the shape from skewness and excess kurtosis."""
    if not (math.isfinite(skew) and math.isfinite(kurt)):
        return "not enough data"
    if kurt <= -0.8:
        shape = "closer to uniform (flat top, short tails)"
    elif kurt <= -0.25:
        shape = "between normal and uniform (as a normal-uniform composition)"
    elif kurt < 0.25:
        shape = "close to normal"
    elif kurt < 1.5:
        shape = "somewhat heavier tails than normal"
    else:
        shape = "much heavier tails than normal (outliers or a varying spread)"
    if abs(skew) >= 0.5:
        shape += ", clearly skewed"
    elif abs(skew) >= 0.2:
        shape += ", slightly skewed"
    return shape


def check_distribution(name: str, x: np.ndarray) -> DistributionCheck:
    n = int(x.size)
    shape = _shape(x) if n >= 8 else None
    if shape is None:
        text = "not enough data" if n < 8 else "no spread: all values equal"
        return DistributionCheck(name, n, math.nan, math.nan, K2_TEST, math.nan, math.nan, text)
    skew, kurt = shape
    k2 = p = math.nan
    if n >= 20:  # the kurtosis test's normal approximation needs n >= 20 (scipy warns below)
        from scipy import stats  # about a second to import: here, in the analysis worker

        res = stats.normaltest(x)
        k2, p = float(res.statistic), float(res.pvalue)
    return DistributionCheck(name, n, skew, kurt, K2_TEST, k2, p, reading(skew, kurt))


def symmetric_first_differences(heading: np.ndarray, unwrapped: np.ndarray | None = None) -> np.ndarray:
    """phi_(i-1) - phi_(i+1), wrapped into [-180, 180).

    heading_difference is wrap180 of the difference, wrapping only the few values outside
    [-180, 180) (wrap180 leaves the others exactly as they are): one pass where the floor formula
    takes five and two more full-size arrays."""
    if unwrapped is not None:
        # On the unwrapped series the difference needs no wrapping (steps are far below 180°).
        return heading_difference(unwrapped[:-2], unwrapped[2:])
    return heading_difference(heading[:-2], heading[2:])


def moving_average_residuals(
    heading: np.ndarray, window: int = MOVING_AVERAGE_WINDOW, unwrapped: np.ndarray | None = None
) -> np.ndarray:
    """Residuals of the unwrapped heading from its symmetrical moving average (edges dropped)."""
    h = unwrap_deg(heading) if unwrapped is None else unwrapped
    half = window // 2
    # Centered moving average by cumulative sums; the heading is offset by its first value first
    # so the running sum stays small and keeps its precision over millions of samples.
    base = h[0]
    # in place where the values allow: two full-size arrays (the running sum and the result)
    # instead of five, the same numbers
    c = np.subtract(h, base)
    np.cumsum(c, out=c)
    ma = np.empty(h.size - 2 * half)
    ma[0] = c[window - 1]
    np.subtract(c[window:], c[:-window], out=ma[1:])
    del c
    ma /= window
    ma += base
    return np.subtract(h[half : h.size - half], ma, out=ma)


def stationarity(x: np.ndarray, segments: int = SEGMENTS) -> Stationarity | None:
    n = x.size
    if n < segments * 10:
        return None
    parts = np.array_split(x, segments)
    means = np.array([p.mean() for p in parts])
    variances = np.array([p.var(ddof=1) for p in parts])
    std = float(np.sqrt(x.var(ddof=1)))
    spread = float((means.max() - means.min()) / std) if std > 0 else 0.0
    ratio = float(variances.max() / variances.min()) if variances.min() > 0 else math.inf
    problems = []
    if spread > 0.5:
        problems.append(f"the segment means wander by {spread:.2f} standard deviations")
    if ratio > 1.5:
        problems.append(f"the segment variances differ by a factor of {ratio:.2f}")
    if problems:
        text = "not stationary: " + " and ".join(problems)
    else:
        text = (
            f"stationary: segment means within {spread:.2f} standard deviations, "
            f"variances within a factor of {ratio:.2f}"
        )
    return Stationarity(
        segments,
        tuple(float(v) for v in means),
        tuple(float(v) for v in np.sqrt(variances)),
        spread,
        ratio,
        text,
    )


def lag1_autocorrelation(x: np.ndarray) -> float:
    if x.size < 3:
        return 0.0
    d = x - x.mean()
    den = float(np.dot(d, d))
    return float(np.dot(d[:-1], d[1:]) / den) if den > 0 else 0.0


def effective_n_mean(n: int, rho1: float) -> float:
    """Sample size of independent draws with the same variance of the *mean*, AR(1) approximation
    n(1 - ρ)/(1 + ρ): for the tests of a mean (variants A and B). A variance has its own, about
    twice as large, effective degrees of freedom: risk.effective_dof."""
    r = min(max(rho1, 0.0), 0.999999)
    return max(1.0, n * (1.0 - r) / (1.0 + r))


def _sensor_checks(label: str, h: np.ndarray) -> tuple[DistributionCheck, DistributionCheck]:
    """The two checks of one sensor, from one unwrapped copy of its heading; each derived series
    is dropped once checked, so one sensor holds at most two full-size arrays besides its own."""
    hu = unwrap_deg(h)
    first = check_distribution(f"{label} symmetrical first differences", symmetric_first_differences(h, hu))
    residuals = check_distribution(
        f"{label} residuals from moving average", moving_average_residuals(h, unwrapped=hu)
    )
    return first, residuals


def start_diagnosis(
    x: np.ndarray, ts: np.ndarray, rs: np.ndarray, executor: Executor
) -> Callable[[float | None, float | None], Diagnostics]:
    """Start the checks of step 9 on ``executor``; the function returned waits for them and
    assembles the Diagnostics (from rho1 and ν_eff, which the caller may compute meanwhile).

    The five distributions and the stationarity are independent scans of full-size arrays, in
    numpy and scipy loops that release the GIL, so they overlap the caller's own work."""
    if x.size >= 20:
        prefetch_stats()
    parts: list[Future[Any]] = [executor.submit(check_distribution, "differences x", x)]
    if ts.size > MOVING_AVERAGE_WINDOW:
        parts += [executor.submit(_sensor_checks, "TS", ts), executor.submit(_sensor_checks, "RS", rs)]
    st_part = executor.submit(stationarity, x)

    def finish(rho1: float | None = None, nu_eff: float | None = None) -> Diagnostics:
        checks = [parts[0].result()]
        if len(parts) > 1:
            (ts_first, ts_res), (rs_first, rs_res) = parts[1].result(), parts[2].result()
            # the order: x, TS first differences, RS first differences, TS residuals, RS residuals
            checks += [ts_first, rs_first, ts_res, rs_res]
        st = st_part.result()
        rho = lag1_autocorrelation(x) if rho1 is None else rho1
        if nu_eff is None:
            from .risk import effective_dof  # risk imports results, as this module does

            nu_eff = effective_dof(x).nu
        summary = f"Differences x: {checks[0].reading}."
        if st is not None:
            summary += f" Run {st.reading}."
        return Diagnostics(tuple(checks), st, rho, nu_eff, MOVING_AVERAGE_WINDOW, summary)

    return finish


def diagnose(
    x: np.ndarray, ts: np.ndarray, rs: np.ndarray, rho1: float | None = None, nu_eff: float | None = None
) -> Diagnostics:
    """All checks of step 9 for one run: x in the result unit, headings in degrees. The effective
    sample size reported is ν_eff of D̃x (risk.effective_dof), computed here unless given."""
    with ThreadPoolExecutor(max_workers=WORKERS, thread_name_prefix="diagnostics") as pool:
        return start_diagnosis(x, ts, rs, pool)(rho1, nu_eff)


_stats_import: threading.Thread | None = None
_stats_lock = threading.Lock()


def prefetch_stats() -> None:
    """Import scipy.stats (about a second, for normaltest) on another thread, once: it then
    overlaps the numpy work before the first test instead of waiting in front of it."""
    global _stats_import
    with _stats_lock:
        if _stats_import is None and "scipy.stats" not in sys.modules:
            _stats_import = threading.Thread(target=_import_stats, name="scipy.stats import", daemon=True)
            _stats_import.start()


def _import_stats() -> None:
    with contextlib.suppress(Exception):  # a broken install is reported where normaltest is called
        import scipy.stats  # noqa: F401
