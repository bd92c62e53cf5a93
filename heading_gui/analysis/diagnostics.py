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

import math
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from typing import Any

import numpy as np
from scipy import special

from .results import Diagnostics, DistributionCheck, Stationarity
from .units import _BLOCK, _jumps, heading_difference, unwrap_deg, wrap180

MOVING_AVERAGE_WINDOW = 11
SEGMENTS = 10
K2_TEST = "D'Agostino-Pearson K²"  # scipy.stats.normaltest's test, from the moments (k2_test)
_FLAT = 16 * float(np.finfo(float).eps)
#: Threads for the checks. One: they then run beside the criteria, ν_eff and the risk (the
#: caller's thread). Two checks at once measured no faster on the shared two-core machine (when
#: they still made full-size temporaries, and held ~100 MB more).
WORKERS = 1


class _Moments:
    """Population moments of one series seen block by block, with no full-size temporary: on a
    12 h run every deviations or powers array would be 35 MB of fresh memory, whose page faults
    cost more on this kind of machine than the arithmetic.

    Two ways in: ``deviations`` about a mean known beforehand (the two-pass formula, by blocks), or
    ``add`` of blocks whose own mean and central sums (two passes over a block in cache) are merged
    into the running ones by the exact pairwise update (Chan, Golub & LeVeque 1979 for the second
    power; Pébay 2008, Sandia report SAND2008-6212, for the third and fourth): one pass over a
    series that is made block by block, so it need not be made twice. Both give the two-pass
    values to rounding."""

    def __init__(self) -> None:
        self.n = 0
        self.mean = 0.0
        self.lo = math.inf  # smallest and largest value
        self.hi = -math.inf
        self.s2 = self.s3 = self.s4 = 0.0  # Σ (x - mean)^k

    def deviations(self, block: np.ndarray, work: np.ndarray) -> None:
        """Sums about self.mean, set beforehand; ``work`` is two rows of at least the block's size."""
        m = block.size
        if m == 0:
            return
        self.lo = min(self.lo, float(block.min()))
        self.hi = max(self.hi, float(block.max()))
        d = np.subtract(block, self.mean, out=work[0, :m])
        d2 = np.multiply(d, d, out=work[1, :m])
        self.s2 += float(d2.sum())
        self.s3 += float(np.dot(d2, d))
        self.s4 += float(np.dot(d2, d2))

    def add(self, block: np.ndarray, work: np.ndarray) -> None:
        """Merge a block: its own mean and central sums into the running ones."""
        m = block.size
        if m == 0:
            return
        block_mean = float(block.sum()) / m
        part = _Moments()
        part.n, part.mean = m, block_mean
        part.deviations(block, work)
        if self.n == 0:
            self.__dict__.update(part.__dict__)
            return
        na, nb = float(self.n), float(m)
        n = na + nb
        delta = block_mean - self.mean
        dn = delta / n
        a2, a3, b2, b3 = self.s2, self.s3, part.s2, part.s3
        self.s4 += (
            part.s4
            + delta * dn**3 * na * nb * (na * na - na * nb + nb * nb)
            + 6.0 * dn * dn * (na * na * b2 + nb * nb * a2)
            + 4.0 * dn * (na * b3 - nb * a3)
        )
        self.s3 += b3 + delta * dn * dn * na * nb * (na - nb) + 3.0 * dn * (na * b2 - nb * a2)
        self.s2 += b2 + delta * dn * na * nb
        self.mean += dn * nb
        self.n += m
        self.lo = min(self.lo, part.lo)
        self.hi = max(self.hi, part.hi)

    def shape(self) -> tuple[float, float] | None:
        """(skewness √b1 = m3/m2^1.5, kurtosis b2 = m4/m2²) from population moments; None when the
        series has no spread beyond the rounding of its mean (the ratios would be 0/0 or noise)."""
        # the largest |x - mean| (rounding is monotonic: the deviations of the extremes are the
        # extreme deviations). scipy.stats warns of catastrophic cancellation below 10 eps |mean|;
        # 16 leaves a margin for the rounding of its own mean
        if max(-(self.lo - self.mean), self.hi - self.mean) <= _FLAT * abs(self.mean):
            return None
        m2, m3, m4 = self.s2 / self.n, self.s3 / self.n, self.s4 / self.n
        return m3 / m2**1.5, m4 / (m2 * m2)


def _moments(x: np.ndarray) -> _Moments:
    """The moments of a whole array in two passes: its mean as numpy's (x.mean(), as before and as
    scipy.stats takes it), then the deviations' powers by blocks.

    Computed here rather than by scipy.stats.skew and scipy.stats.kurtosis, which take six times
    as long on a 4 M-sample run, each going over the deviations again."""
    acc = _Moments()
    acc.n = int(x.size)
    acc.mean = float(x.mean())
    work = np.empty((2, min(_BLOCK, x.size)))
    for i in range(0, x.size, _BLOCK):
        acc.deviations(x[i : i + _BLOCK], work)
    return acc


def k2_test(n: int, skewness: float, kurtosis: float) -> tuple[float, float]:
    """D'Agostino-Pearson K² and its p value, from the sample skewness √b1 = m3/m2^1.5 and the
    sample kurtosis b2 = m4/m2² (not the excess) of n >= 20 values.

    - Skewness: D'Agostino, R. B. (1970), "Transformation to normality of the null distribution of
      g1", Biometrika 57, 679-681: √b1 scaled to Y, then Johnson's S_U, Z1 = δ asinh(Y/α).
    - Kurtosis: Anscombe, F. J. & Glynn, W. J. (1983), "Distribution of the kurtosis statistic b2
      for normal samples", Biometrika 70, 227-234: b2 standardised by its exact mean and variance,
      then a cube-root transform with A from the standardised third moment of b2.
    - K² = Z1² + Z2², χ² with 2 degrees of freedom (D'Agostino & Pearson 1973, Biometrika 60,
      613-622). The formulas as restated in D'Agostino, Belanger & D'Agostino (1990), "A suggestion
      for using powerful and informative tests of normality", The American Statistician 44, 316-321.

    The same test as scipy.stats.normaltest, written from the formulas because normaltest takes
    the data, not the moments: it scans them again (a fresh mean, deviations and powers for the
    skewness and again for the kurtosis) where the moments are already at hand, about 0.2 s and
    some fourteen full-size temporaries per call on a 4 M-sample series, five calls per run."""
    nf = float(n)
    # D'Agostino (1970)
    y = skewness * math.sqrt((nf + 1.0) * (nf + 3.0) / (6.0 * (nf - 2.0)))
    beta2 = (
        3.0
        * (nf * nf + 27.0 * nf - 70.0)
        * (nf + 1.0)
        * (nf + 3.0)
        / ((nf - 2.0) * (nf + 5.0) * (nf + 7.0) * (nf + 9.0))
    )
    w2 = math.sqrt(2.0 * (beta2 - 1.0)) - 1.0
    delta = 1.0 / math.sqrt(0.5 * math.log(w2))
    alpha = math.sqrt(2.0 / (w2 - 1.0))
    z1 = delta * math.asinh(y / alpha)
    # Anscombe & Glynn (1983)
    mean_b2 = 3.0 * (nf - 1.0) / (nf + 1.0)
    var_b2 = 24.0 * nf * (nf - 2.0) * (nf - 3.0) / ((nf + 1.0) ** 2 * (nf + 3.0) * (nf + 5.0))
    xs = (kurtosis - mean_b2) / math.sqrt(var_b2)
    sqrt_beta1 = (
        6.0
        * (nf * nf - 5.0 * nf + 2.0)
        / ((nf + 7.0) * (nf + 9.0))
        * math.sqrt(6.0 * (nf + 3.0) * (nf + 5.0) / (nf * (nf - 2.0) * (nf - 3.0)))
    )
    a = 6.0 + 8.0 / sqrt_beta1 * (2.0 / sqrt_beta1 + math.sqrt(1.0 + 4.0 / sqrt_beta1**2))
    denom = 1.0 + xs * math.sqrt(2.0 / (a - 4.0))
    if denom == 0.0:  # the transform's pole: no value
        return math.nan, math.nan
    # the real cube root: a negative denominator gives a negative root, as the transform means
    root = math.cbrt((1.0 - 2.0 / a) / denom)
    z2 = (1.0 - 2.0 / (9.0 * a) - root) / math.sqrt(2.0 / (9.0 * a))
    k2 = z1 * z1 + z2 * z2
    # the χ² survival function by scipy.special's kernel (what scipy.stats.chi2.sf calls): no
    # second-long scipy.stats import for it
    return k2, float(special.chdtrc(2.0, k2))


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
    return _check(name, n, _moments(x) if n >= 8 else None)


def _check(name: str, n: int, moments: _Moments | None) -> DistributionCheck:
    shape = moments.shape() if moments is not None and n >= 8 else None
    if shape is None:
        text = "not enough data" if n < 8 else "no spread: all values equal"
        return DistributionCheck(name, n, math.nan, math.nan, K2_TEST, math.nan, math.nan, text)
    skew, b2 = shape
    kurt = b2 - 3.0
    k2 = p = math.nan
    if n >= 20:  # the kurtosis test's normal approximation needs n >= 20
        k2, p = k2_test(n, skew, b2)
    return DistributionCheck(name, n, skew, kurt, K2_TEST, k2, p, reading(skew, kurt))


def symmetric_first_differences(heading: np.ndarray, unwrapped: np.ndarray | None = None) -> np.ndarray:
    """phi_(i-1) - phi_(i+1), wrapped into [-180, 180): the whole array. The checks make the same
    values block by block (_sensor_blocks) and hold none of it; this stays the definition.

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
    """Residuals of the unwrapped heading from its symmetrical moving average (edges dropped): the
    whole array. The checks make the same values block by block (_sensor_blocks)."""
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
    parts = np.array_split(x, segments)  # views
    work = np.empty(min(_BLOCK, n))
    means = np.array([p.mean() for p in parts])
    variances = np.array(
        [_sum_of_squares(p, float(m), work) / (p.size - 1) for p, m in zip(parts, means, strict=True)]
    )
    # the deviations by blocks: np.var's, without its two temporaries the size of the data
    std = math.sqrt(_sum_of_squares(x, float(x.mean()), work) / (n - 1))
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


def _sum_of_squares(x: np.ndarray, mean: float, work: np.ndarray) -> float:
    """Σ (x - mean)², by blocks through ``work``."""
    total = 0.0
    for i in range(0, x.size, _BLOCK):
        d = np.subtract(x[i : i + _BLOCK], mean, out=work[: min(_BLOCK, x.size - i)])
        total += float(np.dot(d, d))
    return total


def lag1_autocorrelation(x: np.ndarray) -> float:
    n = x.size
    if n < 3:
        return 0.0
    mean = float(x.mean())
    work = np.empty(min(_BLOCK, n) + 1)
    den = num = 0.0
    for a in range(0, n, _BLOCK):  # each block with the next one's first value, for the last pair
        b = min(a + _BLOCK, n)
        d = np.subtract(x[a : min(b + 1, n)], mean, out=work[: min(b + 1, n) - a])
        den += float(np.dot(d[: b - a], d[: b - a]))
        num += float(np.dot(d[:-1], d[1:]))
    return num / den if den > 0 else 0.0


def effective_n_mean(n: int, rho1: float) -> float:
    """Sample size of independent draws with the same variance of the *mean*, AR(1) approximation
    n(1 - ρ)/(1 + ρ): for the tests of a mean (variants A and B). A variance has its own, about
    twice as large, effective degrees of freedom: risk.effective_dof."""
    r = min(max(rho1, 0.0), 0.999999)
    return max(1.0, n * (1.0 - r) / (1.0 + r))


def _sensor_checks(label: str, h: np.ndarray) -> tuple[DistributionCheck, DistributionCheck]:
    """The two checks of one sensor: the symmetrical first differences and the moving-average
    residuals of its unwrapped heading, the same values as symmetric_first_differences(h,
    unwrap_deg(h)) and moving_average_residuals(h), made block by block in one pass and their
    moments merged block by block: no full-size array at all, where the whole-array way held three
    (the unwrapped heading, each derived series) and their temporaries."""
    h = np.asarray(h, dtype=np.float64)
    first, residuals = _Moments(), _Moments()
    work = np.empty((2, min(_BLOCK, h.size)))
    for fd, res in _sensor_blocks(h):
        first.add(fd, work)
        residuals.add(res, work)
    return (
        _check(f"{label} symmetrical first differences", first.n, first),
        _check(f"{label} residuals from moving average", residuals.n, residuals),
    )


def _sensor_blocks(
    h: np.ndarray, window: int = MOVING_AVERAGE_WINDOW
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(first differences, moving-average residuals) of the heading h block by block: pieces of
    symmetric_first_differences(h, unwrap_deg(h)) and moving_average_residuals(h, window), value for
    value (the same operations on the same numbers, carried across the blocks):

    - the unwrap correction in force at a block's start is carried (its steps are whole multiples
      of 360°, so their running sum is exact in any order);
    - the running sum of h - h[0] is carried too (each block's first value added to the last sum,
      as the whole-array cumulative sum adds them), and the last ``window`` sums and ``window // 2``
      unwrapped values are kept for the next block's first outputs.

    The arrays yielded are views into buffers that the next block overwrites."""
    if window % 2 != 1:
        raise ValueError(f"the moving-average window must be odd, got {window}")
    n = h.size
    half = window // 2
    if n == 0:
        return
    jumps = _jumps(h)
    starts = jumps + 1
    steps = -360.0 * np.round((h[starts] - h[jumps]) / 360.0)  # as unwrap_deg
    base = float(h[0])  # the unwrapped heading's first value
    size = min(_BLOCK, n)
    hu = np.empty(half + size)  # unwrapped h[a - half : b] at [0 : half + L]
    c = np.empty(window + size)  # running sums c[a - window : b] at [0 : window + L]
    c[window - 1] = 0.0  # c[-1]: the moving sum of the first window is c[window - 1] - 0
    fd = np.empty(size)
    res = np.empty(size)
    shift = 0.0  # the unwrap correction in force at the block's start
    carry = 0.0  # c[a - 1]
    j = 0  # the first jump not yet applied
    for a in range(0, n, _BLOCK):
        b = min(a + _BLOCK, n)
        m = b - a
        cur = hu[half : half + m]
        k = int(np.searchsorted(starts, b))
        if k > j:  # wraps in this block: unwrap_deg's cumulative correction, from the carried one
            corr = np.zeros(m)
            corr[starts[j:k] - a] = steps[j:k]
            corr[0] += shift
            np.cumsum(corr, out=corr)
            shift = float(corr[-1])
            np.add(corr, h[a:b], out=cur)
            j = k
        else:
            np.add(h[a:b], shift, out=cur)
        sums = c[window : window + m]
        np.subtract(cur, base, out=sums)
        sums[0] += carry
        np.cumsum(sums, out=sums)
        carry = float(sums[-1])
        # first differences hu[i] - hu[i + 2] for i in [max(0, a - 2), b - 2)
        lo = max(0, a - 2)
        o = lo - a + half
        f = fd[: max(0, b - 2 - lo)]
        np.subtract(hu[o : o + f.size], hu[o + 2 : o + 2 + f.size], out=f)
        if f.size and (f.max() >= 180.0 or f.min() < -180.0):
            # as heading_difference: only the few values outside [-180, 180) wrapped
            out = np.greater_equal(f, 180.0)
            out |= np.less(f, -180.0)
            f[out] = wrap180(f[out])
        # residuals hu[k + half] - moving mean for k in [max(0, a - 2 half), b - 2 half)
        lo = max(0, a - 2 * half)
        o = lo - a + window
        r = res[: max(0, b - 2 * half - lo)]
        np.subtract(c[o + window - 1 : o + window - 1 + r.size], c[o - 1 : o - 1 + r.size], out=r)
        r /= window
        r += base
        o = lo - a + 2 * half
        np.subtract(hu[o : o + r.size], r, out=r)
        yield f, r
        if b < n:  # the next block's look-back (its first outputs need them)
            hu[:half] = hu[m : m + half]
            c[:window] = c[m : m + window]


def start_diagnosis(
    x: np.ndarray, ts: np.ndarray, rs: np.ndarray, executor: Executor
) -> Callable[[float | None, float | None], Diagnostics]:
    """Start the checks of step 9 on ``executor``; the function returned waits for them and
    assembles the Diagnostics (from rho1 and ν_eff, which the caller may compute meanwhile).

    The five distributions and the stationarity are independent scans of the arrays, by blocks in
    numpy loops that release the GIL, so they overlap the caller's own work."""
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
