"""How sure a verdict is: effective degrees of freedom of D̃x, conformance probabilities, the
operating characteristic, and the trial planner (issue 11).

The paper says of criterion (5) that it "ignores the possible random error of total estimated
variance (4), and thus has a deterministic nature". This module puts a number on that error. For a
stationary Gaussian series with autocorrelation ρ_k, ν·D̃x/D_x is close to χ²_ν with Bartlett's
effective degrees of freedom

    ν = (n − 1) / (1 + 2·Σ_{k=1..K} ρ̂_k²),

ρ̂_k from an FFT autocorrelation of x about its mean and K chosen from the data: the initial
positive sequence of the noise-corrected ρ̂_k² over dyadic blocks of lags (_cutoff). White noise
gives ν ≈ n − 1; an AR(1) error gives ν ≈ n·(1 − ρ²)/(1 + ρ²), which at ρ = 0.999 is n/1000.
With that autocorrelation D̃x is a quadratic form whose exact bias b = E[D̃x]/D_x and ν̂ are
computed by quadform (the mean, and a drift, removed), and the ν used, ν_eff, allows for ν̂'s own
error by a parametric bootstrap (nucal, through calibrate): every χ² figure takes D̃x/b with ν_eff,
and none is given where no allowance is calibrated.

Everything here is reported; the paper's verdicts are never changed (the optional risk-guarded
decision rule lives in method.py and is off by default). The χ² functions are scipy.special's
kernels (the ones scipy.stats.chi2 calls), so no second-long scipy.stats import for a run without
diagnostics.
"""

from __future__ import annotations

import hashlib
import math
import struct
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
from scipy import special

from . import memo
from .kfactor import SQRT3, _nu_tail
from .results import Verdict
from .units import format_dof, group_digits, with_unit

#: The operating characteristic's grid of true σ_TS / σ_max (31 points, 1.0 among them).
OC_RATIOS: tuple[float, ...] = tuple(round(0.5 + 0.05 * i, 10) for i in range(31))
#: Monte Carlo of criteria (5)+(6): at least this many replicas ...
MIN_REPLICAS = 400
MAX_REPLICAS = 2000
#: ... of at most this many samples; a longer run is simulated on a shorter series spanning the
#: same number of correlation times (so the same ν), which keeps a run's Monte Carlo near 0.5 s.
SIM_LENGTH = 1 << 13
_SIM_BUDGET = MIN_REPLICAS * SIM_LENGTH  # samples × replicas
_FIRST_LAGS = 2048  # lags of the first autocorrelation pass; grown eightfold until K is found
_MAX_PLAN_SAMPLES = 10**13  # the planner gives up beyond this (years of data at 100 Hz)
#: A planned run longer than this is reachable but not practical (issue 24, item 6): a day of
#: stable conditions on a test bench is already hard to book.
PRACTICAL_LIMIT_S = 24 * 3600.0


# --- χ² helpers (scipy.special kernels: the same functions scipy.stats.chi2 evaluates) ---------


def chi2_cdf(x: float, nu: float) -> float:
    return float(special.chdtr(nu, x))


def chi2_sf(x: float, nu: float) -> float:
    return float(special.chdtrc(nu, x))


def chi2_ppf(q: float, nu: float) -> float:
    """The q-quantile χ²_{ν;q}."""
    return float(special.chdtri(nu, 1.0 - q))


# --- effective degrees of freedom -----------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class EffectiveDof:
    """Bartlett's ν of D̃x with the autocorrelation it came from."""

    n: int
    nu: float
    lags: int  # the cutoff K of the sum
    converged: bool  # False: the blocks never fell to noise and the sum ran to lag n − 1
    rho: np.ndarray  # ρ̂_0 .. ρ̂_K
    nu_bartlett: float = math.nan  # (n − 1)/(1 + 2·Σρ̂_k²), Bartlett's approximation
    #: the exact quadratic form's (quadform): E[D̃x]/D_x and ν̂ = tr(AR̂)²/tr((AR̂)²), the mean (and the
    #: drift, when one was removed) taken out by A; nu is ν̂ until calibrate() allows for its error
    bias_factor: float = 1.0
    nu_hat: float = math.nan
    #: how ν (nu) was obtained, and when no figure can be supported, why (nu is then NaN)
    method: str = "Bartlett"
    reason: str | None = None
    kappa: float | None = None  # ν = ν̂²/(ν̂ + κ), κ from the parametric bootstrap (calibrate)
    scale: float = 1.0  # s of the bootstrap: the figures use D̃x/(s·bias_factor)
    replicas: int = 0  # the bootstrap's series

    @property
    def bias_used(self) -> float:
        """The divisor of D̃x in every χ² figure: the exact bias times the bootstrap's scale s."""
        return self.bias_factor * self.scale

    @property
    def variance_inflation(self) -> float:
        """1 + 2·Σρ̂_k² of the process (Bartlett's, unguarded): the planner's correlation measure."""
        return (self.n - 1) / self.nu_bartlett if self.nu_bartlett > 0 else 1.0

    @property
    def inflation(self) -> float:
        """(n − 1)/ν: how many correlated samples make one independent one, for a variance (with
        the guard on ν; variance_inflation is the process's own 1 + 2·Σρ̂_k²)."""
        return (self.n - 1) / self.nu


def _lag_products(x: np.ndarray, mean: float, max_lag: int) -> np.ndarray:
    """c_k = Σ_i d_i·d_(i+k), d = x − mean, for k = 0..max_lag, by blocks.

    Each block of B samples is correlated with itself and the next max_lag samples through one
    FFT of a fast length >= B + max_lag; the products are summed over blocks before the single
    inverse transform. Small transforms stay in cache: on 4.32 M samples with max_lag = 2048 this
    takes a quarter of one full-length zero-padded FFT pair, and the result is the same sums
    (to rounding, ~1e-16 relative)."""
    import scipy.fft as sfft

    n = x.size
    # never a block longer than the series: at max_lag = n − 1 a block of 8·max_lag would be an FFT
    # of ~9n points of which 7n are zeros (a 432 000-sample NMEA run spent 2 s there)
    block = min(max(8 * max_lag, 1 << 14), max(n, 1))
    nfft = sfft.next_fast_len(block + max_lag, real=True)
    nb = -(-n // block)
    if nb == 1:  # one block: its extension is itself with zeros, one transform serves both
        pad = np.zeros(block)
        np.subtract(x, mean, out=pad[:n])
        fa = sfft.rfft(pad, nfft)
        return sfft.irfft(fa.real**2 + fa.imag**2, nfft)[: max_lag + 1]
    acc = np.zeros(nfft // 2 + 1, dtype=np.complex128)
    per_chunk = max(1, (1 << 20) // nfft)
    # the deviations chunk by chunk (with the next max_lag samples, zeros past the end), not a
    # full-size zero-padded copy of the run: the same numbers, 35 MB less on a 12 h run
    seg = np.empty(per_chunk * block + max_lag)
    step = seg.strides[0]
    for j0 in range(0, nb, per_chunk):
        j1 = min(nb, j0 + per_chunk)
        lo, hi = j0 * block, j1 * block + max_lag
        m = min(hi, n) - lo
        np.subtract(x[lo : lo + m], mean, out=seg[:m])
        seg[m : hi - lo] = 0.0
        a = seg[: (j1 - j0) * block].reshape(j1 - j0, block)
        e = np.lib.stride_tricks.as_strided(
            seg, shape=(j1 - j0, block + max_lag), strides=(block * step, step), writeable=False
        )
        fa = sfft.rfft(a, nfft, axis=1)
        fe = sfft.rfft(e, nfft, axis=1)
        np.conjugate(fa, out=fa)
        fa *= fe
        acc += fa.sum(axis=0)
    return sfft.irfft(acc, nfft)[: max_lag + 1]


def _cutoff(rho: np.ndarray, n: int) -> int | None:
    """The data-driven cutoff K of Σρ̂_k², or None when the lags given do not reach it.

    An initial positive sequence (Geyer 1992) over dyadic blocks of lags [2^j, 2^(j+1)): each
    block's Σ(ρ̂_k² − v_k), with v_k = (1 + 2·Σ_(i<k) ρ̂_i²)/n the value ρ̂_k² takes on average
    when the true ρ_k is 0 (Bartlett's variance of ρ̂_k), stays positive while the correlation
    stands out of the estimation noise. K is the end of the first block that is not positive (that
    block's terms, noise mostly, are kept: a slightly smaller, safer ν). Blocks of growing length
    average over the zero crossings of an oscillating autocorrelation (Schuler), where single terms
    would stop the sum too early; a weak slow component under white noise (a fast RS against a
    slowly wandering TS) is kept, where a window relative to the running sum (Sokal) stops early."""
    r2 = rho[1:] ** 2
    running = 1.0 + 2.0 * np.concatenate(([0.0], np.cumsum(r2[:-1])))
    excess = r2 - running / n
    lo = 1
    while lo <= r2.size:
        hi = 2 * lo - 1  # lags lo .. 2·lo − 1
        if hi > r2.size:
            return None
        if float(excess[lo - 1 : hi].sum()) <= 0.0:
            return hi
        lo *= 2
    return None


def effective_dof(x: np.ndarray, mean: float | None = None, basis: np.ndarray | None = None) -> EffectiveDof:
    """ρ̂_k up to the data-driven cutoff K of _cutoff, Bartlett's (n − 1)/(1 + 2·Σ_{k=1..K} ρ̂_k²)
    (nu_bartlett), and the exact bias and ν̂ of D̃x as a quadratic form with that autocorrelation
    (quadform; basis: the rows of the drift's orthonormal basis, mean included, or None for the mean
    alone). nu is ν̂ itself: calibrate() makes the allowance for its error that the risk uses."""
    from . import quadform

    x = np.asarray(x, dtype=np.float64)
    n = int(x.size)
    if n < 2:
        return EffectiveDof(n, max(n - 1, 0), 0, True, np.ones(1), max(n - 1, 0), nu_hat=max(n - 1, 0))
    m = float(np.mean(x)) if mean is None else float(mean)
    max_lag = min(_FIRST_LAGS, n - 1)
    while True:
        c = _lag_products(x, m, max_lag)
        if not c[0] > 0:  # no spread: nothing to correlate
            return EffectiveDof(n, float(n - 1), 0, True, np.ones(1), float(n - 1), nu_hat=float(n - 1))
        rho = c / c[0]
        lag = _cutoff(rho, n)
        if lag is None and max_lag >= n - 1:
            lag, converged = max_lag, False
        elif lag is None:
            max_lag = min(8 * max_lag, n - 1)
            continue
        else:
            converged = True
        rho = _unbiased(rho[: lag + 1], n)
        total = 1.0 + 2.0 * float(np.sum(rho[1:] ** 2))
        bartlett = (n - 1) / total
        bias, nu_hat = quadform.bias_and_nu(rho, n, basis)
        method = "exact quadratic form" + (" (mean and drift removed)" if basis is not None else "")
        return EffectiveDof(n, nu_hat, lag, converged, rho, bartlett, bias, nu_hat, method)


def _unbiased(rho: np.ndarray, n: int) -> np.ndarray:
    """ρ̂_k about the sample mean, corrected for that mean's own error.

    The deviations from x̄ lack the mean's error, whose variance is D·τ/n with τ = 1 + 2·Σρ_k (the
    mean-type integrated time): E[ρ̂_k] ≈ (ρ_k − τ/n)/(1 − τ/n). With a few tens of effective
    degrees of freedom that bias alone would raise ν by a quarter and make the reported risk
    overconfident. With b = τ/n and τ from the corrected ρ_k (k = 1..K), ρ_k = ρ̂_k(1 − b) + b
    makes b = (1 + 2S)/(n − 2(K − S)), S = Σρ̂_k: solved exactly (b at most 1/2)."""
    k = rho.size - 1
    s = float(np.sum(rho[1:]))
    den = n - 2.0 * (k - s)
    b = (1.0 + 2.0 * s) / den if den > 0 else 0.5
    b = min(max(b, 0.0), 0.5)
    out = rho * (1.0 - b) + b
    out[0] = 1.0
    return np.clip(out, -1.0, 1.0)


def nu_eff(x: np.ndarray) -> float:
    return effective_dof(x).nu


#: The parametric bootstrap behind ν_eff (nucal): this many series of at most CAL_LENGTH samples.
CAL_REPLICAS = 400
CAL_LENGTH = 2048


def calibrate(
    dof: EffectiveDof,
    variance: float,
    *,
    tau: np.ndarray | None = None,
    detrend: str = "none",
    params: dict[str, float] | None = None,
) -> EffectiveDof:
    """dof with ν = ν_eff, the allowance for ν̂'s own error made by the parametric bootstrap of
    nucal.calibrate (κ and the scale s), or with ν = NaN and the reason when none can be supported.

    The series are Gaussian with the run's ρ̂ (a run longer than CAL_LENGTH on CAL_LENGTH samples
    spanning the same duration in correlation times), put through the run's own estimator: the
    same drift removal (tau, detrend, params: the basis on the shorter series' times) and ρ̂, cutoff
    and quadratic form. The seed comes from the run's n, D̃x and ν̂: the same run, the same figures."""
    import dataclasses

    from . import nucal, quadform

    n = dof.n
    if not (n >= 4 and math.isfinite(dof.nu_hat)):
        return dataclasses.replace(dof, nu=math.nan, reason="too few samples for the decision risk")
    length = min(n, CAL_LENGTH)
    basis = None
    if detrend != "none" and tau is not None and tau.size > 1:
        t_l = tau if length == n else np.linspace(float(tau[0]), float(tau[-1]), length)
        basis = quadform.drift_basis(t_l, detrend, params)
    rho1 = float(dof.rho[1]) if dof.rho.size > 1 else 0.0
    reps = nucal.generate(n, dof.rho, dof.lags, length, CAL_REPLICAS, _unit_free_seed(n, dof.nu_hat, rho1))
    cal = nucal.calibrate(dof.nu_hat, reps, basis)
    boot = f"parametric bootstrap of {cal.replicas} Gaussian series with ρ̂"
    if cal.nu_eff is None:
        return dataclasses.replace(
            dof, nu=math.nan, reason=cal.reason, method=f"{dof.method}; {boot}", replicas=cal.replicas
        )
    method = f"{dof.method}; ν_eff = ν̂²/(ν̂ + κ), κ = {cal.kappa:.3g}, s = {cal.scale:g} by a {boot}"
    return dataclasses.replace(
        dof,
        nu=float(cal.nu_eff),
        kappa=cal.kappa,
        scale=float(cal.scale),
        method=method,
        replicas=cal.replicas,
    )


# --- result objects -------------------------------------------------------------------------------


@dataclass(frozen=True)
class OCCurves:
    """P(GOOD), P(UNDECIDED), P(BAD) at each ratio σ_TS/σ_max of the grid."""

    p_good: tuple[float, ...]
    p_undecided: tuple[float, ...]
    p_bad: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"p_good": list(self.p_good), "p_undecided": list(self.p_undecided), "p_bad": list(self.p_bad)}


@dataclass(frozen=True)
class CombinedOC(OCCurves):
    """Criteria (5)+(6) together, by Monte Carlo with the run's autocorrelation."""

    replicas: int = 0
    series_length: int = 0  # samples per simulated series (the run's n, or fewer: see note)
    nu_simulated: float = math.nan  # ν of the simulated series before its spread was matched to ν
    seed: int = 0
    # True: simulated on series_length < n samples spanning the run's duration in correlation times,
    # with each replica's deviation of D̃x/D_x (and of the counts) from its mean scaled to the run's
    # ν, so the spread of D̃x is that of the closed form's χ²_ν
    shortened: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "replicas": self.replicas}


@dataclass(frozen=True)
class OperatingCharacteristic:
    sigma_ratio: tuple[float, ...]
    criterion5: OCCurves  # closed form, χ²_ν
    combined: CombinedOC
    estimate_ratio: float  # the run's σ̂_TS / σ_max, to mark on the plot
    note: str = ""  # how the Monte Carlo was done when it used a shorter series, else ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "sigma_ratio": list(self.sigma_ratio),
            "criterion5": self.criterion5.to_dict(),
            "combined": self.combined.to_dict(),
        }


@dataclass(frozen=True)
class Count6Risk:
    """Criterion (6) for a TS exactly at σ_max, under the run's autocorrelation (Monte Carlo)."""

    n_plus_expected: float
    n_plus_plus_expected: float
    n_plus_plus_sd: float
    p_exceed_allowed: float  # P(n++ > n·(1 − P)): the chance (6) withholds GOOD at σ = σ_max
    n_plus_sd: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return {
            "n_plus_expected": self.n_plus_expected,
            "n_plus_plus_expected": self.n_plus_plus_expected,
            "n_plus_plus_sd": self.n_plus_plus_sd,
            "p_exceed_allowed": self.p_exceed_allowed,
        }


@dataclass(frozen=True)
class RiskResult:
    """The decision risk of one run's verdict (issue 11). Every number the window and the
    protocol show is here; they compute nothing."""

    nu_eff: float
    acf_lags: int
    variance_ci: tuple[float, float]  # two-sided χ²_ν interval of D_x at P (from D̃x/bias_factor)
    sigma_ts_upper: float  # one-sided upper bound of σ_TS at P
    p_above_good_limit: float  # P(D_x > σ_max² + M²σ_ref,max² | D̃x): the GOOD verdict's risk
    p_below_bad_limit: float  # P(D_x ≤ σ_max² + σ_ref,max² | D̃x): the BAD verdict's risk
    verdict_risk: float | None  # the first for GOOD (consumer's), the second for BAD (producer's)
    count6: Count6Risk
    oc: OperatingCharacteristic
    warnings: tuple[str, ...]
    sentence: str  # one plain-language sentence for under the verdict
    acf_converged: bool = True
    limit_good: float = math.nan
    limit_bad: float = math.nan
    p: float = math.nan
    rho: tuple[float, ...] = field(default=(), repr=False)  # ρ̂_0..ρ̂_K, for an autocorrelation plot
    # the σ_ref subtracted in sigma_ts_upper (bound_sigma_ref): the known σ_ref, else M·σ_ref,max
    sigma_ref_bound: float = math.nan
    sigma_ref_known: bool = False
    #: E[D̃x]/D_x as used (the χ² figures take D̃x/bias_factor): the exact quadratic form's
    #: (bias_exact) times the bootstrap's scale s
    bias_factor: float = 1.0
    nu_hat: float = math.nan  # ν̂ of the exact quadratic form, before the allowance for its error
    method: str = ""  # how bias_factor and nu_eff were obtained
    bias_exact: float = 1.0

    def to_dict(self) -> dict[str, Any]:
        def num(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        return {
            "bias_factor": num(self.bias_factor),
            "bias_exact": num(self.bias_exact),
            "nu_hat": num(self.nu_hat),
            "nu_eff": num(self.nu_eff),
            "method": self.method,
            "acf_lags": self.acf_lags,
            "variance_ci": [num(self.variance_ci[0]), num(self.variance_ci[1])],
            "sigma_ts_upper": num(self.sigma_ts_upper),
            "p_above_good_limit": num(self.p_above_good_limit),
            "p_below_bad_limit": num(self.p_below_bad_limit),
            "verdict_risk": num(self.verdict_risk),
            "count6": {k: num(v) for k, v in self.count6.to_dict().items()},
            "oc": self.oc.to_dict(),
        }


def unavailable_dict(reason: str) -> dict[str, Any]:
    """A run's "risk" in the JSON when no figure can be supported (too few samples...): every key of
    RiskResult.to_dict, null, and the reason; never a "< 0.01 %" or a σ_TS bound of 0."""
    keys = ("bias_factor", "bias_exact", "nu_hat", "nu_eff", "method")
    keys += ("acf_lags", "variance_ci", "sigma_ts_upper", "p_above_good_limit")
    keys += ("p_below_bad_limit", "verdict_risk", "count6", "oc")
    return {**dict.fromkeys(keys), "reason": reason}


# --- closed forms -----------------------------------------------------------------------------------


def limits(settings: Any) -> tuple[float, float]:
    """(GOOD limit σ_max² + M²σ_ref,max², BAD limit σ_max² + σ_ref,max²), as criterion (5)."""
    e = settings.effective()
    return e.sigma_max**2 + settings.m**2 * e.sigma_ref_max**2, e.sigma_max**2 + e.sigma_ref_max**2


def conformance(
    variance: float, nu: float, settings: Any, upper_variance: float | None = None
) -> tuple[float, float]:
    """(p_above_good_limit, p_below_bad_limit) under the Jeffreys prior on D_x: the posterior of
    ν·D̃x/D_x is χ²_ν, so P(D_x > G) = F_ν(ν·D̃x/G) and P(D_x ≤ T) = 1 − F_ν(ν·D̃x/T).
    ``upper_variance`` (D̃x plus what the pairing may have removed from it) is used for the first,
    the conservative end for a GOOD; the second takes D̃x, the conservative end for a BAD."""
    good, bad = limits(settings)
    up = variance if upper_variance is None else upper_variance
    return chi2_cdf(nu * up / good, nu), chi2_sf(nu * variance / bad, nu)


def variance_interval(
    variance: float, nu: float, p: float, upper_variance: float | None = None
) -> tuple[float, float]:
    """Two-sided χ²_ν confidence interval of D_x at P (its upper end from ``upper_variance`` when
    given: D̃x plus what the pairing may have removed)."""
    up = variance if upper_variance is None else upper_variance
    return nu * variance / chi2_ppf((1 + p) / 2, nu), nu * up / chi2_ppf((1 - p) / 2, nu)


def bound_sigma_ref(settings: Any) -> tuple[float, bool]:
    """The σ_ref that σ_TS's upper bound subtracts, and whether it is a known one.

    Without a known σ_ref the paper allows the RS anywhere in [M·σ_ref,max, σ_ref,max]; the bound
    √(ν·D̃x/χ²_{ν;1−P} − σ_ref²) is largest at the smallest σ_ref, so it takes M·σ_ref,max, the
    worst end (σ_ref,max itself when M = 1). A known σ_ref is used as it is."""
    known = settings.norms.sigma_ref
    if known is not None:
        return float(known), True
    return settings.m * settings.effective().sigma_ref_max, False


def bound_words(sigma_ref: float, known: bool, unit: str) -> str:
    """Which σ_ref the σ_TS bound subtracted, in words, for the sentence, the protocol and the CLI."""
    if known:
        return f"with the known σ_ref = {with_unit(_num_u(sigma_ref), unit)}"
    return (
        f"with σ_ref = M·σ_ref,max = {with_unit(_num_u(sigma_ref), unit)}, the smallest the RS's norm "
        "allows and so the largest bound"
    )


def sigma_ts_upper(variance: float, nu: float, p: float, sigma_ref: float) -> float:
    """√max(ν·D̃x/χ²_{ν;1−P} − σ_ref², 0): the one-sided upper confidence bound of σ_TS at P."""
    return math.sqrt(max(nu * variance / chi2_ppf(1 - p, nu) - sigma_ref**2, 0.0))


def true_variance(ratio: float, settings: Any) -> float:
    """D_x of a TS whose σ is ratio·σ_max, against the RS's known σ_ref (3)."""
    e = settings.effective()
    return (ratio * e.sigma_max) ** 2 + e.sigma_ref**2


def oc_criterion5(
    nu: float, settings: Any, ratios: tuple[float, ...] = OC_RATIOS, bias: float = 1.0
) -> OCCurves:
    """Criterion (5) alone in closed form: P(GOOD) = F_ν(ν·G/(b·D_x(r))), P(BAD) = 1 − F_ν(ν·T/(b·D_x(r))),
    D̃x ≈ b·D_x·χ²_ν/ν with b = E[D̃x]/D_x (1 for independent samples)."""
    good, bad = limits(settings)
    pg, pu, pb = [], [], []
    for r in ratios:
        d = true_variance(r, settings) * bias
        g = chi2_cdf(nu * good / d, nu)
        b = chi2_sf(nu * bad / d, nu)
        pg.append(g)
        pb.append(b)
        pu.append(max(0.0, 1.0 - g - b))
    return OCCurves(tuple(pg), tuple(pu), tuple(pb))


# --- Monte Carlo of criteria (5)+(6) under the run's autocorrelation ------------------------------


def _tail(q: float, ts_model: str, s_ts: float, rs_model: str, s_rs: float) -> float:
    """P(|ξ − ξ_ref| > q) for the composition of the two models (kfactor's laws, as a tail)."""
    if ts_model == rs_model == "normal":
        return float(2.0 * special.ndtr(-q / math.hypot(s_ts, s_rs)))
    if ts_model == rs_model == "uniform":
        a, b = SQRT3 * s_ts, SQRT3 * s_rs
        a, b = max(a, b), min(a, b)
        if q >= a + b:
            return 0.0
        if q <= a - b:
            return 1.0 - q / a
        return (a + b - q) ** 2 / (4.0 * a * b)
    s, a = (s_ts, SQRT3 * s_rs) if ts_model == "normal" else (s_rs, SQRT3 * s_ts)
    return max(0.0, min(1.0, _nu_tail(q, s, a)))


def _gauss_threshold(q: float, d: float, settings: Any, ratio: float) -> float:
    """The threshold on a unit Gaussian with the same exceedance probability as |x| > q for the
    models' composition at σ_TS = ratio·σ_max (a Gaussian copula: exact for two normal models)."""
    if settings.ts_model == settings.rs_model == "normal":
        return q / math.sqrt(d)
    e = settings.effective()
    t = _tail(q, settings.ts_model, ratio * e.sigma_max, settings.rs_model, e.sigma_ref)
    if t <= 0.0:
        return math.inf
    return float(special.ndtri(1.0 - t / 2.0))


def _seed(n: int, variance: float, nu: float) -> int:
    """A seed from the run's own data: the same run gives the same Monte Carlo, every time."""
    blob = struct.pack("<qdd", n, variance, nu)
    return int.from_bytes(hashlib.sha256(blob).digest()[:8], "little")


def _unit_free_seed(n: int, a: float, b: float) -> int:
    """_seed of unit-free figures rounded to 9 digits: the same run in arcmin or mrad draws the same
    replicas as in degrees (its D̃x and ν differ in the last bits between units)."""
    return _seed(n, float(f"{a:.9g}"), float(f"{b:.9g}"))


def _allowed(n: int, p: float) -> float:
    return float(n * (1 - Fraction(repr(float(p)))))


def _oc_replicas(
    amp: np.ndarray, size: int, length: int, replicas: int, centered: bool, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """simulate_oc's Gaussian replicas: each one's D̃x/D_x and its sorted |deviations| (about its
    mean when centered, else |y|), float32, one row per replica."""
    from .nucal import gaussian_chunks

    s2 = np.empty(replicas)
    out = np.empty((replicas, length), dtype=np.float32)
    for r0, r1, y in gaussian_chunks(amp, size, length, replicas, seed):
        dev = y - y.mean(axis=1, keepdims=True)
        # float32 sums are pairwise: D̃x/D_x to ~1e-6, far below its sampling spread
        s2[r0:r1] = np.square(dev).sum(axis=1) / (length - 1)
        a = np.abs(dev if centered else y, out=dev)
        a.sort(axis=1)
        out[r0:r1] = a
    return s2, out


def simulate_oc(
    dof: EffectiveDof,
    settings: Any,
    bands: tuple[float, float],
    *,
    centered: bool,
    seed: int,
    ratios: tuple[float, ...] = OC_RATIOS,
    criterion5: OCCurves | None = None,
) -> tuple[CombinedOC, Count6Risk, str]:
    """Criteria (5)+(6) on Gaussian series with the run's autocorrelation.

    Unit-variance replicas y are synthesised by circulant embedding (FFT) of ρ̂_0..ρ̂_K; every
    ratio r uses the same replicas scaled to D_x(r), so the curves are smooth in r. A run longer
    than SIM_LENGTH is simulated on SIM_LENGTH samples whose autocorrelation is the run's sampled
    every n/SIM_LENGTH lags: the same run duration in correlation times, so the same ν as long as
    the correlation spans several of the run's samples. What remains of a difference (ν_sim ≠ ν)
    is removed by scaling each replica's deviation of D̃x/D_x from 1 (and, on a shorter series, of
    each count from its mean) by √(ν_sim/ν). The combined curves are the closed-form criterion (5)
    plus the Monte Carlo share of replicas whose verdict criterion (6) changes (a control variate:
    where (6) never changes a verdict, the combined curve is the closed form exactly).
    """
    n, nu = dof.n, dof.nu
    length = min(n, SIM_LENGTH)
    replicas = int(min(MAX_REPLICAS, max(MIN_REPLICAS, _SIM_BUDGET // max(length, 1))))
    from .nucal import embed

    e_sim = embed(n, dof.rho, dof.lags, length)
    amp, size, nu_sim = e_sim.amp, e_sim.size, e_sim.nu_sim
    shrink = math.sqrt(nu_sim / nu) if nu > 0 else 1.0
    from .quadform import bias_and_nu

    # the replicas' D̃x/D_x has mean b_sim (the mean removed); it is moved to the run's bias, so the
    # curves are those of D̃x ≈ b·D_x·χ²_ν/ν, as the closed form's
    b_sim = bias_and_nu(e_sim.acf[: e_sim.rho.size], length)[0] if length > 1 else 1.0
    bias = dof.bias_used

    good, bad = limits(settings)
    l_star, l_star_star = bands
    d_r = np.array([true_variance(r, settings) for r in ratios])
    t1 = np.array([_gauss_threshold(l_star, d, settings, r) for r, d in zip(ratios, d_r, strict=True)])
    t2 = np.array([_gauss_threshold(l_star_star, d, settings, r) for r, d in zip(ratios, d_r, strict=True)])
    thresholds = np.concatenate([t1, t2])
    order = np.argsort(thresholds, kind="stable")
    sorted_t = thresholds[order].astype(np.float32)
    n_t = thresholds.size

    # the replicas' D̃x/D_x and sorted |deviations| depend on the run's autocorrelation only: kept
    # (analysis.memo) so that a change of the norms, M or P searches them again and no more
    s2, a_sorted = memo.by_object(
        dof,
        ("oc_replicas", centered, seed, length, replicas, size),
        lambda: _oc_replicas(amp, size, length, replicas, centered, seed),
    )
    above = np.empty((replicas, n_t))
    for j in range(replicas):
        # #{a > t_j} = length − #{a <= t_j}, found in each replica's sorted values: a sort (SIMD)
        # and a few dozen searches per replica, ten times faster than a search per sample
        above[j, order] = length - np.searchsorted(a_sorted[j], sorted_t, side="right")

    s2 = bias + (s2 - b_sim) * shrink
    if length < n:
        above = above.mean(axis=0) + (above - above.mean(axis=0)) * shrink
    n_plus, n_pp = above[:, : len(ratios)], above[:, len(ratios) :]
    allowed = _allowed(length, settings.p)

    est = s2[:, None] * d_r[None, :]
    g5, b5 = est <= good, est > bad
    g6, b6 = n_pp <= allowed, n_plus > allowed
    base = criterion5 if criterion5 is not None else oc_criterion5(nu, settings, ratios, bias)
    pg, pu, pb = [], [], []
    for i in range(len(ratios)):
        g = base.p_good[i] - float(np.mean(g5[:, i] & ~g6[:, i]))
        b = base.p_bad[i] + float(np.mean(~b5[:, i] & b6[:, i]))
        g, b = min(max(g, 0.0), 1.0), min(max(b, 0.0), 1.0)
        if g + b > 1.0:
            g, b = g / (g + b), b / (g + b)
        pg.append(g)
        pb.append(b)
        pu.append(max(0.0, 1.0 - g - b))
    combined = CombinedOC(tuple(pg), tuple(pu), tuple(pb), replicas, length, nu_sim, seed, length < n)

    i1 = min(range(len(ratios)), key=lambda i: abs(ratios[i] - 1.0))
    scale = n / length
    count6 = Count6Risk(
        n_plus_expected=float(n_plus[:, i1].mean()) * scale,
        n_plus_plus_expected=float(n_pp[:, i1].mean()) * scale,
        n_plus_plus_sd=float(n_pp[:, i1].std(ddof=1)) * scale,
        p_exceed_allowed=float(np.mean(n_pp[:, i1] > allowed)),
        n_plus_sd=float(n_plus[:, i1].std(ddof=1)) * scale,
    )
    note = ""
    if length < n:
        note = (
            f"criteria (5)+(6) simulated on {group_digits(replicas)} series of {group_digits(length)} "
            f"samples (the run has {group_digits(n)}) with "
            f"the run's autocorrelation over the same duration: ν = {format_dof(nu_sim)} (the run's "
            f"Bartlett ν̂ = {format_dof(dof.nu_bartlett)}), spreads matched to the ν_eff = "
            f"{format_dof(nu)} used; "
            f"counts scaled by n/{group_digits(length)}"
        )
    return combined, count6, note


# --- one run ------------------------------------------------------------------------------------------


def _num(v: float) -> str:
    if not math.isfinite(v):
        return str(v)
    if abs(v) >= 1000:
        return f"{v:,.0f}".replace(",", " ")
    return f"{v:.3g}"


def _mc_se_text(se: float) -> str:
    """A Monte Carlo SE beside its probability, in percentage points; none when no replica differed
    (an SE of 0 would claim an exact figure)."""
    if not se > 0:
        return "(no Monte Carlo error: no series changed its verdict by criterion (6))"
    return f"± {100 * se:.2g} points"


def percent(p: float) -> str:
    """A probability in words: '12 %', '0.31 %', '99.7 %', '< 0.01 %', '> 99.99 %'.

    The one format of a probability everywhere (window, command line, protocol, table cells). Never
    '0 %' or '100 %': a probability from a finite run is neither, and 99.7 % rounded to '100 %'
    would read as a certainty."""
    p = float(p)
    if math.isnan(p):
        return "—"
    if p < 1e-4:
        return "< 0.01 %"
    if p > 1 - 1e-4:
        return "> 99.99 %"
    v = 100 * p
    if v < 10:
        return f"{v:.2g} %"
    if round(v) < 100:
        return f"{v:.0f} %"
    # 99.5 .. 99.99: as many decimals as keep it below 100 (at most two: above, '> 99.99 %')
    decimals = 1 if round(v, 1) < 100 else 2
    return f"{v:.{decimals}f} %"


def assess(
    x: np.ndarray,
    variance: float,
    settings: Any,
    *,
    verdict: Verdict,
    bands: tuple[float, float],
    centered: bool,
    dof: EffectiveDof | None = None,
    paper_verdict: Verdict | None = None,
    upper_variance: float | None = None,
) -> RiskResult:
    """The decision risk of one run (issue 11, item 2) from its preprocessed differences x.

    verdict is the run's verdict as reported (after the decision rule); paper_verdict the paper's,
    when the risk-guarded rule changed it. bands are (L*, L**); centered is False in variant A
    (deviations about zero), True otherwise. upper_variance: D̃x plus the most the pairing may have
    removed from it (issue 22); σ_TS's upper bound, the interval's upper end and the GOOD verdict's
    risk use it.
    """
    e = settings.effective()
    dof = dof if dof is not None else calibrate(effective_dof(x), variance)
    nu, n, p = dof.nu, dof.n, settings.p
    good, bad = limits(settings)
    up_var = variance if upper_variance is None else upper_variance
    # every χ² figure takes D̃x/b, b = E[D̃x]/D_x (the exact bias, times the bootstrap's s)
    b = dof.bias_used
    p_above, p_below = conformance(variance / b, nu, settings, up_var / b)
    ci = variance_interval(variance / b, nu, p, up_var / b)
    sr_bound, sr_known = bound_sigma_ref(settings)
    upper = sigma_ts_upper(up_var / b, nu, p, sr_bound)
    risk = {Verdict.GOOD: p_above, Verdict.BAD: p_below}.get(verdict)
    c5 = oc_criterion5(nu, settings, bias=b)
    combined, count6, note = simulate_oc(
        dof,
        settings,
        bands,
        centered=centered,
        seed=_unit_free_seed(n, nu, float(dof.rho[1]) if dof.rho.size > 1 else 0.0),
        criterion5=c5,
    )
    est = math.sqrt(max(variance - e.sigma_ref**2, 0.0)) / e.sigma_max
    oc = OperatingCharacteristic(OC_RATIOS, c5, combined, est, note)

    unit = settings.units
    lim = settings.risk_limit  # the acceptable decision risk; 1 − P is the paper's, for (6) only
    warns: list[str] = []
    if risk is not None and risk > lim:
        side = (
            "the TS's variance of the differences exceeds the GOOD limit σ_max² + M²σ_ref,max²"
            if verdict is Verdict.GOOD
            else "the variance of the differences is in fact within the BAD limit σ_max² + σ_ref,max²"
        )
        warns.append(
            f"the {verdict.label} verdict is uncertain: the probability that {side} is {percent(risk)}, "
            f"above the acceptable risk {percent(lim)}; a longer run (see the trial planner: "
            "Tools → Plan a trial…, or heading-gui plan) would settle it, and the risk-guarded decision "
            "rule would report UNDECIDED"
        )
    if nu < 30:
        warns.append(
            f"only ν_eff = {format_dof(nu)} effective degrees of freedom for D̃x from {_num(n)} "
            "correlated samples: "
            "the variance estimate, and with it criterion (5), is uncertain"
        )
    if n * (1.0 - p) < 1:
        warns.append(
            f"n·(1 − P) = {_num(n * (1.0 - p))} < 1: criterion (6) tolerates no sample beyond the band (**), "
            "so a single one makes the run not GOOD"
        )
    if not dof.converged:
        warns.append(
            "the autocorrelation of the differences does not die out within the run (drift or a slow "
            "oscillation?): ν_eff is rough and probably optimistic; consider removing a drift"
        )

    dof_words = f"ν_eff = {format_dof(nu)} effective degrees of freedom of D̃x from n = {_num(n)}"
    bound = f"σ_TS ≤ {with_unit(_num_u(upper), unit)} at P = {p:g} ({bound_words(sr_bound, sr_known, unit)})"
    if verdict is Verdict.GOOD:
        sentence = (
            f"GOOD with a {percent(p_above)} risk that the TS's variance actually exceeds the GOOD limit "
            f"(consumer's risk; {dof_words}); {bound}."
        )
    elif verdict is Verdict.BAD:
        sentence = (
            f"BAD with a {percent(p_below)} risk that the variance is actually within the BAD limit "
            f"(producer's risk; {dof_words}); {bound}."
        )
    else:
        lead = "UNDECIDED"
        if paper_verdict is not None and paper_verdict is not verdict:
            pr = p_above if paper_verdict is Verdict.GOOD else p_below
            lead = (
                f"UNDECIDED under the risk-guarded rule: the paper's criteria say {paper_verdict.label}, "
                f"but with a {percent(pr)} risk, above the acceptable risk {percent(lim)}"
            )
        # UNDECIDED claims neither side; what it can say is where the true variance probably lies.
        sentence = (
            f"{lead}: the true variance lies in the dead zone between the GOOD and BAD limits with "
            f"probability {percent(max(0.0, p_above + p_below - 1.0))}, below the GOOD limit with "
            f"{percent(1.0 - p_above)}, above the BAD limit with {percent(1.0 - p_below)} "
            f"({dof_words}); {bound}."
        )
    return RiskResult(
        nu_eff=nu,
        bias_factor=dof.bias_used,
        nu_hat=dof.nu_hat,
        method=dof.method,
        bias_exact=dof.bias_factor,
        acf_lags=dof.lags,
        variance_ci=ci,
        sigma_ts_upper=upper,
        p_above_good_limit=p_above,
        p_below_bad_limit=p_below,
        verdict_risk=risk,
        count6=count6,
        oc=oc,
        warnings=tuple(warns),
        sentence=sentence,
        acf_converged=dof.converged,
        limit_good=good,
        limit_bad=bad,
        p=p,
        rho=tuple(float(v) for v in dof.rho[: min(dof.rho.size, 4097)]),
        sigma_ref_bound=sr_bound,
        sigma_ref_known=sr_known,
    )


def _num_u(v: float) -> str:
    return f"{v:.4g}"


# --- trial planner (item 4) -------------------------------------------------------------------------


@dataclass(frozen=True)
class MeasuredCorrelation:
    """A loaded run's autocorrelation, as the planner uses it: its variance correlation time."""

    name: str
    rate_hz: float
    n: int
    nu: float
    #: ρ̂_0..ρ̂_K at rate_hz: the planner's Monte Carlo of criteria (5)+(6) uses its shape
    rho: np.ndarray | None = field(default=None, compare=False, repr=False)

    @property
    def variance_time_s(self) -> float:
        """(1 + 2·Σρ_k²)·Δt: the seconds of data worth one independent sample for a variance."""
        return (self.n - 1) / self.nu / self.rate_hz


@dataclass(frozen=True)
class TrialPlan:
    reachable: bool
    duration_s: float | None
    n: int | None
    nu: float | None
    p_good_at_ratio_good: float | None
    p_bad_at_ratio_bad: float | None
    reason: str
    rate_hz: float = math.nan
    inflation: float = math.nan  # 1 + 2·Σρ_k² at the planned rate
    ratio_good: float = 0.8
    ratio_bad: float = 1.2
    risk: float = 0.05
    oc: OCCurves | None = field(default=None, compare=False)  # criterion (5) of the planned run
    sigma_ratio: tuple[float, ...] = OC_RATIOS
    #: duration_s <= PRACTICAL_LIMIT_S; None when no length is reachable
    practical: bool | None = None
    #: criterion (5) alone in closed form (the length is found with these); p_good_at_ratio_good
    #: and p_bad_at_ratio_bad are the full verdict's, (5) and (6), by Monte Carlo
    p_good_criterion5: float | None = None
    p_bad_criterion5: float | None = None
    #: the Monte Carlo standard errors of the two full-verdict probabilities, and its replicas
    mc_se_good: float | None = None
    mc_se_bad: float | None = None
    replicas: int | None = None
    #: E[D̃x]/D_x at the planned length (the mean removed, the planned autocorrelation): the
    #: probabilities take D̃x ≈ b·D_x·χ²_ν/ν (issue 24, item 6)
    bias_factor: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "reachable": self.reachable,
            "bias_factor": self.bias_factor,
            "practical": self.practical,
            "duration_s": self.duration_s,
            "n": self.n,
            "nu": self.nu,
            "p_good_at_ratio_good": self.p_good_at_ratio_good,
            "p_bad_at_ratio_bad": self.p_bad_at_ratio_bad,
            "mc_se": None
            if self.replicas is None
            else {
                "p_good_at_ratio_good": self.mc_se_good,
                "p_bad_at_ratio_bad": self.mc_se_bad,
                "replicas": self.replicas,
            },
            "criterion5": None
            if self.p_good_criterion5 is None
            else {
                "p_good_at_ratio_good": self.p_good_criterion5,
                "p_bad_at_ratio_bad": self.p_bad_criterion5,
            },
            "reason": self.reason,
        }


def ar1_inflation(rate_hz: float, correlation_time_s: float) -> float:
    """1 + 2·Σρ^(2k) = (1 + ρ²)/(1 − ρ²) for AR(1) errors with ρ = exp(−Δt/τ)."""
    if correlation_time_s <= 0:
        return 1.0
    rho2 = math.exp(-2.0 / (rate_hz * correlation_time_s))
    return (1.0 + rho2) / -math.expm1(-2.0 / (rate_hz * correlation_time_s))


def measure_correlation(run: Any, settings: Any) -> MeasuredCorrelation:
    """Prepare a run as the analysis would and measure its ν and sample rate."""
    from .method import prepare  # method imports this module

    prep = prepare(run, settings)
    dof = effective_dof(prep.series.x, prep.mean)
    # the process's correlation (Bartlett's ν̂): the guard of ν belongs to one run's estimate
    dt = np.diff(prep.series.t_source)
    dt = dt[dt > 0]
    if dt.size == 0:
        raise ValueError(f"run {run.name!r}: no time steps to measure a sample rate from")
    return MeasuredCorrelation(run.name, 1.0 / float(np.median(dt)), dof.n, dof.nu_bartlett, dof.rho.copy())


def _first_n(ok: Any, lo: int) -> int | None:
    """The smallest n >= lo with ok(n), for ok false then true (doubling, then bisection)."""
    if ok(lo):
        return lo
    hi = lo
    while not ok(hi):
        if hi > _MAX_PLAN_SAMPLES:
            return None
        lo, hi = hi, hi * 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def plan_trial(
    settings: Any,
    rate_hz: float,
    *,
    correlation_time_s: float | None = None,
    measured: MeasuredCorrelation | None = None,
    ratio_good: float = 0.8,
    ratio_bad: float = 1.2,
    risk: float = 0.05,
) -> TrialPlan:
    """The shortest run for which criterion (5) judges a TS at ratio_good·σ_max GOOD and one at
    ratio_bad·σ_max BAD, each with probability >= 1 − risk (closed form, ν(n) = (n − 1)/g with
    g = 1 + 2·Σρ_k² of AR(1) errors with time constant τ, or of a loaded run at this rate).

    The probabilities reported at that length are the full verdict's, criteria (5) and (6), by
    simulate_oc (with their Monte Carlo SE); criterion (5)'s own are kept beside them. A length
    over PRACTICAL_LIMIT_S is reachable but impractical, and the reason says what would shorten it."""
    for name, v in (("rate", rate_hz), ("ratio_good", ratio_good), ("ratio_bad", ratio_bad)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v}")
    if not (0 < risk < 0.5):
        raise ValueError(f"risk must lie in (0, 0.5), got {risk}")
    if (correlation_time_s is None) == (measured is None):
        raise ValueError("give either a correlation time or a measured run")
    if correlation_time_s is not None:
        if not (math.isfinite(correlation_time_s) and correlation_time_s >= 0):
            raise ValueError(f"correlation time must be a number of seconds >= 0, got {correlation_time_s}")
        g = ar1_inflation(rate_hz, correlation_time_s)
        source = f"AR(1) errors with a correlation time of {_num(correlation_time_s)} s"
    else:
        g = max(1.0, measured.variance_time_s * rate_hz)
        source = (
            f"the autocorrelation of {measured.name} (one independent sample per "
            f"{_num(measured.variance_time_s)} s for the variance)"
        )
    e = settings.effective()
    good, bad = limits(settings)
    d_good, d_bad = true_variance(ratio_good, settings), true_variance(ratio_bad, settings)
    target = 1.0 - risk
    common = dict(rate_hz=rate_hz, inflation=g, ratio_good=ratio_good, ratio_bad=ratio_bad, risk=risk)
    from .quadform import moments_mean

    # the planned errors' autocorrelation, once (at the longest lag any plan uses)
    rho_all = _plan_rho(rate_hz, _PLAN_MAX_LAGS + 1, correlation_time_s, measured)

    def nu_of(n: int) -> float:
        return (n - 1) / g

    def bias_of(n: int) -> float:
        """E[D̃x]/D_x of a run of n samples: tr(AR)/(n − 1), the mean removed (quadform)."""
        r = rho_all[: min(rho_all.size, n)]
        return max(moments_mean(r, n)[0] / (n - 1), 1e-12)

    def p_good(n: int) -> float:
        nu = nu_of(n)
        return chi2_cdf(nu * good / (bias_of(n) * d_good), nu)

    def p_bad(n: int) -> float:
        nu = nu_of(n)
        return chi2_sf(nu * bad / (bias_of(n) * d_bad), nu)

    problems = []
    if d_good >= good:
        r_star = math.sqrt(max(good - e.sigma_ref**2, 0.0)) / e.sigma_max
        m_star = math.sqrt(max(d_good - e.sigma_max**2, 0.0)) / e.sigma_ref_max
        fix = f"a ratio_good below {r_star:.3g}"
        if m_star < 1:
            fix += f", or M above {m_star:.3g}"
        problems.append(
            f"GOOD is unreachable at ratio_good = {ratio_good:g}: a TS at {ratio_good:g}·σ_max has "
            f"D_x = {d_good:.4g}, not below the GOOD limit σ_max² + M²σ_ref,max² = {good:.4g} (the dead "
            f"zone), however long the run; {fix} would make it reachable"
        )
    if d_bad <= bad:
        r_star = math.sqrt(max(bad - e.sigma_ref**2, 0.0)) / e.sigma_max
        problems.append(
            f"BAD is unreachable at ratio_bad = {ratio_bad:g}: a TS at {ratio_bad:g}·σ_max has "
            f"D_x = {d_bad:.4g}, not above the BAD limit σ_max² + σ_ref,max² = {bad:.4g}; a ratio_bad "
            f"above {r_star:.3g} would make it reachable"
        )
    if problems:
        return TrialPlan(False, None, None, None, None, None, "; ".join(problems) + ".", **common)
    # ν >= 1 before asking: χ²_ν with ν -> 0 piles up at 0 and P(GOOD) would tend to 1 there
    lo = max(3, math.ceil(g) + 1)
    # P(BAD at ratio_bad) grows with n; P(GOOD at ratio_good) need not at first: a run short
    # against the correlation has a D̃x biased low (E[D̃x]/D_x well below 1), which criterion (5)
    # calls GOOD. So the length is the first n past the BAD side's at which both hold.
    n_bad = _first_n(lambda n: p_bad(n) >= target, lo)
    n_good = None if n_bad is None else _first_n(lambda n: p_good(n) >= target and p_bad(n) >= target, n_bad)
    if n_good is None or n_bad is None:
        return TrialPlan(
            False,
            None,
            None,
            None,
            None,
            None,
            f"no run of up to {_MAX_PLAN_SAMPLES:.0e} samples reaches a risk of {risk:g}: the ratios "
            "are too close to the limits.",
            **common,
        )
    n = max(n_good, n_bad)
    nu = nu_of(n)
    duration = n / rate_hz
    binding = "GOOD at ratio_good" if n_good > n_bad else "BAD at ratio_bad"
    rho = _plan_rho(rate_hz, n, correlation_time_s, measured)
    b_n = bias_of(n)
    pg, pb, se_g, se_b, replicas = _simulate_plan(settings, n, nu, g, rho, ratio_good, ratio_bad, b_n)
    reason = (
        f"A run of {_duration(duration)} ({group_digits(n)} samples at {rate_hz:g} Hz, ν_eff = "
        f"{format_dof(nu)}, E[D̃x]/D_x = {b_n:.4g}) judges a TS at "
        f"{ratio_good:g}·σ_max GOOD with probability {percent(p_good(n))} and one at {ratio_bad:g}·σ_max "
        f"BAD with probability {percent(p_bad(n))} by criterion (5) (asked: ≥ {percent(target)} each; the "
        f"{binding} sets the length), for {source}. With criterion (6) too, the full verdict: "
        f"{percent(pg)} {_mc_se_text(se_g)} and {percent(pb)} {_mc_se_text(se_b)} (Monte Carlo of "
        f"{group_digits(replicas)} series)"
    )
    short = [w for w, p, se in (("GOOD", pg, se_g), ("BAD", pb, se_b)) if p + 2 * se < target]
    if short:
        reason += (
            f"; criterion (6) takes P({') and P('.join(short)}) below {percent(target)}: a longer "
            "run would be needed to keep the asked probability"
        )
    reason += ". Add the stabilization time that will be trimmed."
    practical = duration <= PRACTICAL_LIMIT_S
    if not practical:
        per_nu_s = correlation_time_s if correlation_time_s is not None else measured.variance_time_s
        reason += " " + _impractical_advice(
            settings, rate_hz, g, per_nu_s, nu, ratio_good, ratio_bad, risk, p_good, p_bad, bias_of
        )
    oc = oc_criterion5(nu, settings, bias=b_n)
    return TrialPlan(
        True,
        duration,
        n,
        nu,
        pg,
        pb,
        reason,
        oc=oc,
        practical=practical,
        p_good_criterion5=p_good(n),
        p_bad_criterion5=p_bad(n),
        mc_se_good=se_g,
        mc_se_bad=se_b,
        replicas=replicas,
        bias_factor=b_n,
        **common,
    )


#: The planner's AR(1) autocorrelation is cut where ρ^k falls below this (a negligible tail).
_PLAN_RHO_TAIL = 1e-6
_PLAN_MAX_LAGS = 1 << 22


def _plan_rho(
    rate_hz: float, n: int, correlation_time_s: float | None, measured: MeasuredCorrelation | None
) -> np.ndarray:
    """ρ_0..ρ_K of the planned run's errors at the planned rate: AR(1) with ρ = exp(−Δt/τ), or the
    measured run's ACF taken at the planned lags in time (linear interpolation between its lags)."""
    kmax = max(0, min(n - 1, _PLAN_MAX_LAGS))
    if correlation_time_s is not None:
        if correlation_time_s <= 0:
            return np.ones(1)
        log_rho = -1.0 / (rate_hz * correlation_time_s)
        k = min(kmax, math.ceil(math.log(_PLAN_RHO_TAIL) / log_rho))
        return np.exp(log_rho * np.arange(k + 1))
    assert measured is not None
    if measured.rho is None or measured.rho.size < 2:
        return np.ones(1)
    scale = measured.rate_hz / rate_hz  # measured lags per planned lag
    k = min(kmax, int((measured.rho.size - 1) / scale))
    return np.interp(np.arange(k + 1) * scale, np.arange(measured.rho.size), measured.rho)


def _simulate_plan(
    settings: Any,
    n: int,
    nu: float,
    g: float,
    rho: np.ndarray,
    ratio_good: float,
    ratio_bad: float,
    bias: float = 1.0,
) -> tuple[float, float, float, float, int]:
    """The full verdict, criteria (5)+(6), at the planned length: simulate_oc (the run risk's own
    Monte Carlo, circulant embedding) on the planned run's autocorrelation, at ratio_good and
    ratio_bad. Returns (P(GOOD) at ratio_good, P(BAD) at ratio_bad, their SEs, replicas).

    The SE is that of the Monte Carlo share of replicas whose verdict criterion (6) changes, the only
    simulated part of the figure (simulate_oc's control variate); 0 when no replica's was changed."""
    from .method import band_limits  # method imports this module

    dof = EffectiveDof(
        n=n, nu=nu, lags=rho.size - 1, converged=True, rho=rho, nu_bartlett=nu, bias_factor=bias, nu_hat=nu
    )
    ratios = (ratio_good, ratio_bad)
    c5 = oc_criterion5(nu, settings, ratios, bias)
    bands = band_limits(settings)
    comb, _, _ = simulate_oc(
        dof,
        settings,
        (bands[2], bands[3]),
        centered=settings.variant != "A",
        # to 9 digits: a measured g differs in its last digits between units, the plan must not
        seed=_seed(n, float(f"{g:.9g}"), float(f"{nu:.9g}")),
        ratios=ratios,
        criterion5=c5,
    )
    q_g = min(max(c5.p_good[0] - comb.p_good[0], 0.0), 1.0)
    q_b = min(max(comb.p_bad[1] - c5.p_bad[1], 0.0), 1.0)
    r = comb.replicas
    return (
        comb.p_good[0],
        comb.p_bad[1],
        math.sqrt(q_g * (1 - q_g) / r),
        math.sqrt(q_b * (1 - q_b) / r),
        r,
    )


def _sig3(v: float, up: bool) -> str:
    """v to 3 significant digits, rounded up or down: a suggested setting that suffices as printed."""
    if v <= 0 or not math.isfinite(v):
        return f"{v:.3g}"
    scale = 10 ** (math.floor(math.log10(v)) - 2)
    q = v / scale
    # a hair of tolerance: 0.8 must not print as 0.799 from a last-bit error
    q = math.ceil(q - 1e-9) if up else math.floor(q + 1e-9)
    return f"{q * scale:.3g}"


def _impractical_advice(
    settings: Any,
    rate_hz: float,
    g: float,
    per_nu_s: float,
    nu: float,
    ratio_good: float,
    ratio_bad: float,
    risk: float,
    p_good: Any,
    p_bad: Any,
    bias_of: Any = None,
) -> str:
    """Why a plan over PRACTICAL_LIMIT_S is impractical, and the settings that would bring it within:
    each found from the same closed form at ν_day, the ν of a run of PRACTICAL_LIMIT_S."""
    e = settings.effective()
    good, bad = limits(settings)
    target = 1.0 - risk
    limit_h = f"{PRACTICAL_LIMIT_S / 3600:g} h"
    head = f"Impractical: longer than {limit_h}."
    n_day = math.floor(PRACTICAL_LIMIT_S * rate_hz)
    nu_day = (n_day - 1) / g
    # D̃x ≈ b·D_x·χ²_ν/ν at the 24 h length: the settings found below allow for b
    b_day = bias_of(n_day) if bias_of is not None and n_day > 1 else 1.0
    fixes: list[str] = []
    if nu_day >= 1:
        # a setting that helps one side only suffices if the other side already holds at ν_day
        good_fail, bad_fail = p_good(n_day) < target, p_bad(n_day) < target
        ratios, m_fix = [], None
        if good_fail:
            d_star = nu_day * good / chi2_ppf(target, nu_day) / b_day
            if d_star > e.sigma_ref**2:
                r = math.sqrt(d_star - e.sigma_ref**2) / e.sigma_max
                ratios.append(f"a ratio_good of at most {_sig3(r, False)}")
            else:
                ratios.append("")  # no ratio_good is low enough: the ratios alone cannot do it
            g_star = b_day * true_variance(ratio_good, settings) * chi2_ppf(target, nu_day) / nu_day
            m_star = math.sqrt(max(g_star - e.sigma_max**2, 0.0)) / e.sigma_ref_max
            if settings.m < m_star <= 1.0:
                m_fix = f"an M of at least {_sig3(m_star, True)}"
        if bad_fail:
            d_star = nu_day * bad / chi2_ppf(risk, nu_day) / b_day
            r = math.sqrt(d_star - e.sigma_ref**2) / e.sigma_max
            ratios.append(f"a ratio_bad of at least {_sig3(r, True)}")
        if ratios and all(ratios):
            fixes.append(" and ".join(ratios))
        if m_fix is not None:
            fixes.append(" and ".join([m_fix, *ratios[1:]]) if bad_fail else m_fix)
        risk_star = max(1.0 - p_good(n_day), 1.0 - p_bad(n_day))
        if risk_star < 0.5:
            fixes.append(f"a risk of at least {_sig3(risk_star, True)}")
    # ν grows with the duration in correlation times: the duration tends to ν·τ (AR(1)) or
    # ν·(variance correlation time) (a measured run) however fast the sampling
    floor_s = nu * per_nu_s
    if per_nu_s > 0 and floor_s > PRACTICAL_LIMIT_S:
        rate = (
            f"a higher sample rate would not help: the errors are correlated in time, ν grows with the "
            f"duration in correlation times, and at any rate the run takes at least {_duration(floor_s)}"
        )
    elif per_nu_s > 0:
        rate = (
            f"a higher sample rate helps only down to {_duration(floor_s)}: the errors are correlated in "
            "time, and beyond that ν grows with the duration, not with the samples"
        )
    else:
        rate = "a higher sample rate would shorten it (the errors are uncorrelated between samples)"
    tail = (
        f"Within {limit_h} with the other settings unchanged: " + ", or ".join(fixes) + "; "
        if fixes
        else f"No single setting brings it within {limit_h}; "
    )
    return f"{head} {tail}{rate}."


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.3g} s"
    if s < 7200:
        return f"{s / 60:.3g} min"
    h = s / 3600
    if h < 48:
        return f"{h:.3g} h"
    return f"{h:.4g} h ({h / 24:.3g} days)"


# --- one line for a summary (protocol page 1, under the window's verdict) -------------------------

#: The decision rules in a word or two, for a summary line (settings.DECISION_RULES says more).
RULE_NAMES = {"paper": "the paper's", "risk-guarded": "risk-guarded"}


def risk_sentence(result: Any, settings: Any) -> str:
    """The verdict's risk and the decision rule in force, in one short sentence.

    result is a RunResult or a WorstCase (whose .risk and .verdict are read) or a RiskResult (the
    verdict is then told from which probability the verdict risk is). Without a risk (setting off)
    the sentence says so and still states the rule (ISO/IEC 17025 7.8.6)."""
    risk = result if isinstance(result, RiskResult) else getattr(result, "risk", None)
    rule = f"decision rule: {RULE_NAMES.get(settings.decision_rule, settings.decision_rule)}"
    verdict = getattr(result, "verdict", None)
    if risk is None:
        asked = settings.risk or settings.decision_rule == "risk-guarded"
        if not asked:
            return f"Decision risk not computed (off in the settings); {rule}."
        reason = getattr(result, "risk_reason", None)
        if reason:
            return f"Decision risk not available: {reason}; {rule}."
        if verdict is Verdict.UNDECIDED:
            return f"No verdict risk: UNDECIDED claims neither GOOD nor BAD; {rule}."
        return f"Decision risk not available; {rule}."
    vr = risk.verdict_risk
    if verdict is None and vr is not None:
        verdict = Verdict.GOOD if vr == risk.p_above_good_limit else Verdict.BAD
    if vr is None or verdict not in (Verdict.GOOD, Verdict.BAD):
        return f"No verdict risk: UNDECIDED claims neither GOOD nor BAD; {rule}."
    lim = settings.risk_limit
    what = (
        "consumer's risk: D_x in fact above the GOOD limit"
        if verdict is Verdict.GOOD
        else "producer's risk: D_x in fact within the BAD limit"
    )
    above = f", above the acceptable risk {percent(lim)}" if vr > lim else ""
    return f"{verdict.label} verdict risk {percent(vr)} ({what}){above}; {rule}."


def trial_risk_sentence(trial: Any) -> str:
    """The trial verdict's risk in one sentence, naming the run it comes from (issue 24, item 5):
    the window's banner, the CLI's overall line and the protocol's summary all say this.

    Without a TrialRisk (an UNDECIDED trial, or the risk off) it is risk_sentence of the worst case,
    which says why there is no figure."""
    from .method import run_label  # 'run3', never 'run run3' (method imports this module)

    s = trial.settings
    tr = getattr(trial, "trial_risk", None)
    if tr is None:
        return risk_sentence(trial.worst, s)
    rule = f"decision rule: {RULE_NAMES.get(s.decision_rule, s.decision_rule)}"
    if tr.verdict_risk is None:
        return f"Decision risk not available: {tr.reason}; {rule}."
    v, lim = tr.verdict_risk, s.risk_limit
    above = f", above the acceptable risk {percent(lim)}" if v > lim else ""
    if tr.verdict is Verdict.GOOD:
        over = (
            f"over its {tr.runs} runs, 1 − Π(1 − r_i) with the runs taken as independent"
            if tr.runs > 1
            else "of its one run"
        )
        return (
            f"GOOD verdict risk {percent(v)} {over} (consumer's risk: D_x in fact above the GOOD limit); "
            f"riskiest {run_label(str(tr.riskiest_run))}: {percent(tr.run_risk)}{above}; {rule}."
        )
    return (
        f"BAD verdict risk {percent(v)}, the smallest producer's risk among its BAD runs (D_x in fact "
        f"within the BAD limit): {run_label(str(tr.riskiest_run))}{above}; {rule}."
    )
