"""The intercomparison method of Granovskii & Kudryavtsev, per run and per trial.

Equation numbers are the paper's: (4) sample variance, (5) variance criterion with dead zone,
(6) count criterion with bands (*) and (**), (7) confidence limits of the TS total error.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from scipy import special

from .._version import __version__
from . import diagnostics as diag
from . import memo
from . import risk as risk_mod
from .drift import remove_drift
from .exclusions import exclusion_mask
from .kfactor import band_factor, normal_quantile_two_sided, single_factor
from .quadform import drift_basis
from .results import (
    TRIAL_RISK_BAD,
    TRIAL_RISK_GOOD,
    ConfidenceLimits,
    Criterion5,
    Criterion6,
    PairingEffect,
    Preprocessing,
    RunResult,
    Series,
    TrialResult,
    TrialRisk,
    Verdict,
    WorstCase,
)
from .run import Pairing, Run
from .settings import Settings
from .units import fmt_count, format_dof, group_digits, heading_difference, plural, with_unit

MIN_SAMPLES = 3
#: A run of fewer paired samples than this is UNDECIDED ("too few samples for a verdict"), whatever
#: criteria (5) and (6) say (kept as its paper_verdict), with no decision risk (issue 22): the paper
#: sets no minimum, but three pairs with D̃x = 0 must not print GOOD with a "< 0.01 %" risk. A
#: pairing that used under 10 % of a sensor's samples is warned about.
MIN_VERDICT_SAMPLES = 30
MIN_PAIRED_FRACTION = 0.10
SOFTWARE = {"name": "heading-gui", "version": __version__}


class AnalysisError(ValueError):
    """Data that cannot be analysed (for example too few samples left); names the run, and the
    setting that caused it where one did (``field``: "trim_start" or "excluded", and ``cause``: how),
    so that the window marks that field."""

    def __init__(self, run: str, problem: str, field: str | None = None, cause: str = "") -> None:
        self.run = run
        self.problem = problem
        self.field = field
        self.cause = cause
        super().__init__(f"run {run!r}: {problem}")


@dataclass(frozen=True, eq=False)
class Prepared:
    """A run after steps 1-2, with the moments of step 3."""

    run: Run
    series: Series
    preprocessing: Preprocessing
    n: int
    mean: float
    variance: float
    rho1: float
    deviations: np.ndarray | None = None  # x - mean, exactly, when criterion (6) may reuse it
    pairing: Pairing | None = None  # the used samples' pairing (run.pairing, as trimmed)


def fmt(v: float, digits: int = 4) -> str:
    """Numbers in sentences: enough significant digits to tell a value from its limit."""
    if not math.isfinite(v):
        return str(v)
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"


def fmt_apart(a: float, b: float) -> tuple[str, str]:
    """Two numbers with just enough digits that unequal values never print the same."""
    for digits in range(4, 17):
        sa, sb = fmt(a, digits), fmt(b, digits)
        if sa != sb or a == b:
            return sa, sb
    return fmt(a, 17), fmt(b, 17)


def allowed_count(n: int, p: float) -> Fraction:
    """n·(1 - P), exactly: P as the decimal the user wrote (its shortest repr), so that 0.997 of
    100 000 samples allows exactly 300, not 300.0000000000003."""
    return n * (1 - Fraction(repr(float(p))))


_SQ_BLOCK = 1 << 16  # squares are summed in cache-sized blocks: no second full-size temporary


def _sum_of_squares(d: np.ndarray) -> float:
    """Sum of d², pairwise within blocks and exact (fsum) across them."""
    buf = np.empty(min(_SQ_BLOCK, d.size))
    parts = []
    for i in range(0, d.size, _SQ_BLOCK):
        c = d[i : i + _SQ_BLOCK]
        b = buf[: c.size]
        np.square(c, out=b)
        parts.append(float(b.sum()))
    return math.fsum(parts)


def _moments(x: np.ndarray, total: float | None = None) -> tuple[float, float, float, float, np.ndarray]:
    """(x-bar, D~x, lag-1 autocorrelation, first-pass mean, deviations from the first-pass mean).

    Corrected two-pass algorithm (Chan, Golub & LeVeque 1983): the sum of squared deviations from
    the computed mean, minus the square of the deviations' sum over n, which removes the rounding
    error of the mean. Stays exact when the mean is large compared with the spread, where the
    one-pass sum(x^2) - n·x-bar^2 loses every digit. The deviations are returned so criterion (6)
    can reuse them about the run's own mean (variant C) instead of computing them again.
    """
    n = x.size
    mean0 = (total if total is not None else float(np.sum(x))) / n
    d = x - mean0
    comp = float(d.sum())
    ss_raw = _sum_of_squares(d)
    lag_prod = float(np.dot(d[:-1], d[1:]))
    ss = ss_raw - comp * comp / n
    rho1 = lag_prod / ss_raw if ss_raw > 0 else 0.0
    return mean0 + comp / n, max(ss, 0.0) / (n - 1), rho1, mean0, d


def _all_finite_sum(a: np.ndarray) -> float | None:
    """The sum of a when every element is finite, else None (NaN and inf propagate into the sum).

    One pass and no temporary, where np.isfinite(a).all() needs two; an overflow of a sum of
    finite values only sends the caller to the exact (masked) path.
    """
    total = float(np.sum(a))
    return total if math.isfinite(total) else None


def prepare(run: Run, settings: Settings) -> Prepared:
    """Steps 1-3: differences, preprocessing (each step recorded), n, x-bar, D~x."""
    t, ts, rs = run.t, run.ts, run.rs
    n_raw = t.size
    if n_raw == 0:
        raise AnalysisError(run.name, "no samples")
    steps: list[str] = []
    t_finite = _all_finite_sum(t) is not None
    finite_t = None if t_finite else np.isfinite(t)
    if t_finite:
        t0 = float(t.min())
    else:
        t0 = float(np.min(t, where=finite_t, initial=np.inf)) if finite_t.any() else 0.0
    keep: np.ndarray | None = None  # None: every sample kept (the fast path)

    n_trimmed = 0
    if settings.trim_start > 0:
        keep = t >= t0 + settings.trim_start
        n_trimmed = int(n_raw - np.count_nonzero(keep))
        steps.append(
            f"dropped {group_digits(n_trimmed)} samples of the first {fmt(settings.trim_start)} s "
            "(stabilization)"
        )

    n_excluded = 0
    if run.excluded:
        kept_from = t0 + settings.trim_start if settings.trim_start > 0 else None
        inside, counts = exclusion_mask(t, t0, run.excluded, kept_from)
        keep = ~inside if keep is None else keep & ~inside
        for (a, b), k in zip(run.excluded, counts, strict=True):
            n_excluded += k
            steps.append(f"excluded {group_digits(k)} samples in {fmt(a)}–{fmt(b)} s")

    x = heading_difference(ts, rs)
    total = _all_finite_sum(x) if t_finite else None
    n_nonfinite = 0
    if total is None:
        finite = np.isfinite(x)
        if finite_t is not None:
            finite &= finite_t
        if keep is not None:
            n_nonfinite = int(np.count_nonzero(keep & ~finite))
            keep &= finite
        else:
            n_nonfinite = int(n_raw - np.count_nonzero(finite))
            keep = finite
        if n_nonfinite:
            steps.append(f"dropped {group_digits(n_nonfinite)} non-finite samples")

    pairing = run.pairing
    if keep is not None:
        t, ts, rs, x = t[keep], ts[keep], rs[keep], x[keep]
        total = None
        if pairing is not None:
            pairing = pairing.take(keep)
    n = int(x.size)
    if n < MIN_SAMPLES:
        problem = (
            f"only {plural(n, 'sample')} left after preprocessing (of {group_digits(n_raw)}); at least "
            f"{group_digits(MIN_SAMPLES)} "
            "are needed"
        )
        field, cause = None, ""
        if n_trimmed and n_raw - n_trimmed < MIN_SAMPLES:
            if finite_t is None:
                t_end = float(run.t.max())
            else:
                t_end = float(np.max(run.t, where=finite_t, initial=-np.inf))
            field = "trim_start"
            cause = (
                f"the stabilization trim of {fmt(settings.trim_start)} s drops {group_digits(n_trimmed)} "
                f"of its {group_digits(n_raw)} samples (the run lasts {fmt(t_end - t0)} s)"
            )
        elif n_excluded and n_raw - n_trimmed - n_excluded < MIN_SAMPLES:
            field = "excluded"
            cause = (
                f"its excluded intervals drop {group_digits(n_excluded)} of its {group_digits(n_raw)} samples"
            )
        raise AnalysisError(run.name, f"{problem}: {cause}" if cause else problem, field, cause)
    if settings.per_degree != 1.0:
        x *= settings.per_degree
        total = None

    drift_arr = None
    params: dict[str, float] = {}
    ptp = 0.0
    if settings.detrend != "none":
        x, drift_arr, params = remove_drift(t - t0, x, settings.detrend)
        total = None
        if drift_arr is not None:
            ptp = float(np.ptp(drift_arr))
            steps.append(
                f"removed a {settings.detrend} drift (peak-to-peak {with_unit(fmt(ptp), settings.units)})"
            )
    mean, variance, rho1, mean0, dev = _moments(x, total)
    pre = Preprocessing(
        n_raw=n_raw,
        n_trimmed=n_trimmed,
        n_excluded=n_excluded,
        n_nonfinite=n_nonfinite,
        n_used=n,
        trim_start=settings.trim_start,
        excluded=run.excluded,
        detrend=settings.detrend,
        detrend_params=params,
        detrend_removed_ptp=ptp,
        t_start=float(t[0] - t0),
        t_end=float(t[-1] - t0),
        steps=tuple(steps) or ("none",),
    )
    epoch0 = run.t_epoch0 + t0 if run.t_epoch0 is not None else None
    series = Series(t_source=t, t0=t0, x=x, ts=ts, rs=rs, drift=drift_arr, epoch0=epoch0)
    # Deviations from the first-pass mean serve criterion (6) when they are exactly x - c (variant
    # C, and the mean's correction vanished in rounding), which is the common case.
    reusable = dev if (settings.variant == "C" and mean == mean0) else None
    return Prepared(run, series, pre, n, mean, variance, rho1, reusable, pairing)


#: Criterion (6) keeps this share of a run's largest |x − c| for the next norms (memo): bands down
#: to about 2σ of the differences are then counted without a pass over the samples.
TAIL6_MAX_SHARE = 0.05

#: A pairing that may have removed more than this share of D̃x is said in the run's warnings.
PAIRING_WARN_SHARE = 0.02


def pairing_effect(pairing: Pairing | None, variance: float, settings: Settings) -> PairingEffect | None:
    """What the pairing may have done to D̃x, over the used pairs (see results.PairingEffect);
    None for a run given as pairs (no pairing recorded)."""
    if pairing is None:
        return None
    e = settings.effective()
    scale = settings.per_degree
    g_bar = _mean(pairing.g, 1.0)
    offset = _mean(pairing.offset, 0.0)
    removed = 0.0
    basis = "no interpolation"
    if pairing.method == "interpolate" and pairing.other == "rs":
        removed = (1.0 - g_bar) * e.sigma_ref_max**2
        basis = "(1 − ḡ)·σ_ref,max²: the RS's uncorrelated error at its norm"
    elif pairing.method == "interpolate" and pairing.other == "ts":
        known = settings.norms.sigma_ref
        ref_min, which = (
            (known, "the known σ_ref") if known is not None else (settings.m * e.sigma_ref_max, "M·σ_ref,max")
        )
        removed = (1.0 - g_bar) / g_bar * max(variance - ref_min**2, 0.0) if g_bar > 0 else math.inf
        basis = (
            f"(1 − ḡ)/ḡ·(D̃x − σ_ref,min²), σ_ref,min = {which}: the TS's uncorrelated error at the most "
            "the pairs allow"
        )
    motion_rms = motion_above = None
    if pairing.motion is not None:
        m = pairing.motion
        motion_rms = math.sqrt(_mean(np.square(m, dtype=np.float64), 0.0)) * scale
        motion_above = int(np.count_nonzero(np.abs(m) * scale > e.sigma_max / 3.0))
    return PairingEffect(
        method=pairing.method,
        epochs=pairing.epochs,
        other=pairing.other,
        mean_offset_s=offset,
        white_variance_factor=g_bar,
        max_removed=removed,
        max_removed_deg2=removed / scale**2,
        basis=basis,
        motion_rms=motion_rms,
        motion_above=motion_above,
    )


def _mean(a: np.ndarray | None, empty: float) -> float:
    return float(np.mean(a, dtype=np.float64)) if a is not None and a.size else empty


def _pairing_warnings(effect: PairingEffect | None, variance: float, settings: Settings) -> list[str]:
    if effect is None:
        return []

    def v(x: float, power: int = 1) -> str:
        return with_unit(fmt(x, 3), settings.units, power)

    out = []
    if effect.max_removed > PAIRING_WARN_SHARE * variance:
        who = (effect.other or "?").upper()
        share = f"{100 * effect.max_removed / variance:.3g} %" if variance > 0 else "all"
        out.append(
            f"the pairing interpolated the {who} onto the {effect.epochs.upper()}'s epochs (mean offset "
            f"{fmt(effect.mean_offset_s, 3)} s, white-noise variance factor "
            f"ḡ = {fmt(effect.white_variance_factor, 4)}): this may have removed up to "
            f"{v(effect.max_removed, 2)} ({share} of D̃x) of the {who}'s uncorrelated noise, so D̃x may be low "
            "by that much. The paper's verdict is that of the pairs as defined; σ_TS's upper bound, the GOOD "
            f"verdict's risk and the risk-guarded rule use D̃x + {v(effect.max_removed, 2)}. Log both "
            "sensors on common epochs to avoid it."
        )
    limit = settings.effective().sigma_max / 3.0
    if effect.motion_rms is not None and effect.motion_rms > limit:
        out.append(
            f"the pairing took the nearest samples, {fmt(effect.mean_offset_s, 3)} s apart on average, while "
            f"the heading moved {v(effect.motion_rms)} RMS within those offsets, more than σ_max/3 = "
            f"{v(limit)} ({group_digits(effect.motion_above or 0)} pairs beyond it): the motion adds to D̃x, "
            "so the TS looks worse than it is; pairing by interpolation (the default) follows the motion."
        )
    return out


def _criterion5(variance: float, settings: Settings) -> Criterion5:
    e = settings.effective()
    limit_bad = e.sigma_max**2 + e.sigma_ref_max**2
    limit_good = e.sigma_max**2 + settings.m**2 * e.sigma_ref_max**2
    if variance > limit_bad:
        v = Verdict.BAD
    elif variance <= limit_good:
        v = Verdict.GOOD
    else:
        v = Verdict.UNDECIDED
    return Criterion5(variance, limit_bad, limit_good, v)


def band_factors(settings: Settings) -> tuple[float, float]:
    """K* and K** for the composition of the TS and RS models at P (band (**) uses M·sigma_ref,max)."""
    e = settings.effective()
    k1 = band_factor(settings.p, settings.ts_model, e.sigma_max, settings.rs_model, e.sigma_ref_max)
    k2 = band_factor(
        settings.p, settings.ts_model, e.sigma_max, settings.rs_model, settings.m * e.sigma_ref_max
    )
    return k1, k2


def band_limits(settings: Settings) -> tuple[float, float, float, float]:
    """(K*, K**, L*, L**)."""
    e = settings.effective()
    k1, k2 = band_factors(settings)
    l1 = k1 * math.sqrt(e.sigma_max**2 + e.sigma_ref_max**2)
    l2 = k2 * math.sqrt(e.sigma_max**2 + settings.m**2 * e.sigma_ref_max**2)
    return k1, k2, l1, l2


def _criterion6(
    x: np.ndarray,
    center: float,
    settings: Settings,
    bands: tuple[float, float, float, float],
    deviations: np.ndarray | None = None,
) -> Criterion6:
    k1, k2, l1, l2 = bands
    tail = memo.known(x, ("tail6", center))  # (τ, the sorted |x − c| beyond τ) of an earlier evaluation
    if tail is not None and tail[0] <= min(l1, l2):
        # the same samples and center, other bands: the counts from the kept tail, exactly as below
        n_plus_plus = int(tail[1].size - np.searchsorted(tail[1], l2, side="right"))
        n_plus = int(tail[1].size - np.searchsorted(tail[1], l1, side="right"))
    else:
        if deviations is not None:
            dev = deviations  # exactly x - center, and no longer needed: made absolute in place
        else:
            dev = np.subtract(x, center) if center != 0.0 else x.copy()
        np.abs(dev, out=dev)
        # The band (**) is inside the band (*) (L** <= L*): count beyond L** over all samples, then
        # beyond L* among those few only.
        beyond2 = dev > l2
        n_plus_plus = int(np.count_nonzero(beyond2))
        n_plus = int(np.count_nonzero(dev[beyond2] > l1)) if l1 >= l2 else int(np.count_nonzero(dev > l1))
        k = int(TAIL6_MAX_SHARE * dev.size)
        if k >= 1 and memo.holds(x):
            # kept for the next norms: the largest k of |x − c|, sorted; every value above their
            # smallest, τ, is among them, so a band L ≥ τ is counted exactly from them alone
            where = np.argpartition(dev, dev.size - k)[dev.size - k :]
            top = dev[where]
            order = np.argsort(top, kind="stable")
            top, where = top[order], where[order]
            memo.remember(x, ("tail6", center), (float(top[0]), top, where))
    allowed = allowed_count(x.size, settings.p)
    if n_plus > allowed:
        v = Verdict.BAD
    elif n_plus_plus <= allowed:
        v = Verdict.GOOD
    else:
        v = Verdict.UNDECIDED
    return Criterion6(k1, k2, l1, l2, center, n_plus, n_plus_plus, float(allowed), v)


def beyond_band(x: np.ndarray, center: float, level: float) -> np.ndarray | None:
    """The indices (ascending) of the samples with |x − center| > level, from what criterion (6)
    kept of x (analysis.memo), or None when it kept nothing that answers it: the plots mark those
    samples without a pass over a long run."""
    tail = memo.known(x, ("tail6", center))
    if tail is None or not tail[0] <= level:
        return None
    i = int(np.searchsorted(tail[1], level, side="right"))
    return np.sort(tail[2][i:])


def run_label(name: str) -> str:
    """'run 2' for a run named '2', but 'run3' (not 'run run3') for one named 'run3'."""
    return name if name.lower().startswith("run") else f"run {name}"


def run_title(name: str) -> str:
    """run_label at the head of a line or a title: 'Run 2', 'Run HEHDT 1', but 'run3'."""
    label = run_label(name)
    return label if label == name else "R" + label[1:]


def _run_reason(name: str, c5: Criterion5, c6: Criterion6, verdict: Verdict, unit: str) -> str:
    who = run_label(name)

    def v2(text: str) -> str:
        return with_unit(text, unit, 2)

    def v1(text: str) -> str:
        return with_unit(text, unit)

    if verdict is Verdict.BAD:
        parts = []
        if c5.verdict is Verdict.BAD:
            dv, lb = fmt_apart(c5.variance, c5.limit_bad)
            parts.append(f"D̃x = {v2(dv)} exceeds σ_max² + σ_ref,max² = {v2(lb)} (criterion (5))")
        if c6.verdict is Verdict.BAD:
            parts.append(
                f"n+ = {group_digits(c6.n_plus)} samples lie beyond the band (*) ±{v1(fmt(c6.limit_star))}, "
                f"more than the allowed {fmt_count(c6.allowed)} (criterion (6))"
            )
        return f"BAD — {who}: " + "; ".join(parts)
    if verdict is Verdict.UNDECIDED:
        parts = []
        if c5.verdict is Verdict.UNDECIDED:
            dv, lg = fmt_apart(c5.variance, c5.limit_good)
            _, lb = fmt_apart(c5.variance, c5.limit_bad)
            parts.append(
                f"lies in the dead zone of criterion (5): D̃x = {v2(dv)} between {v2(lg)} and {v2(lb)}"
            )
        if c6.verdict is Verdict.UNDECIDED:
            parts.append(
                f"lies in the dead zone of criterion (6): n+ = {group_digits(c6.n_plus)} ≤ "
                f"{fmt_count(c6.allowed)} < n++ = {group_digits(c6.n_plus_plus)}"
            )
        return f"UNDECIDED — {who} " + "; and ".join(parts)
    dv, lg = fmt_apart(c5.variance, c5.limit_good)
    return (
        f"GOOD — {who}: D̃x = {v2(dv)} ≤ {v2(lg)} (criterion (5)) and n++ = "
        f"{group_digits(c6.n_plus_plus)} ≤ {fmt_count(c6.allowed)} (criterion (6))"
    )


def _quality_warnings(prep: Prepared) -> list[str]:
    """Too little data, a pairing that lost most of a sensor, an exponential drift fitted beyond the
    run: a verdict is still given, as the paper would, but never without saying so."""
    out = []
    if prep.n < MIN_VERDICT_SAMPLES:
        out.append(
            f"only {group_digits(prep.n)} samples were used, fewer than {MIN_VERDICT_SAMPLES}: too few for "
            "a verdict, so the run is UNDECIDED and no decision risk is given; check the run's files and "
            "channels."
        )
    report = (prep.run.source or {}).get("import") or {}
    counts = {c.get("name"): c.get("count") for c in report.get("channels") or [] if isinstance(c, dict)}
    # a run cut from a longer record (a window) is measured against each sensor's samples in it
    counts.update((prep.run.source or {}).get("window_counts") or {})
    for role in ("ts", "rs"):
        name = (report.get(role) or {}).get("channel")
        total = counts.get(name)
        if isinstance(total, int) and total > 0 and prep.run.n_raw < MIN_PAIRED_FRACTION * total:
            out.append(
                f"the pairing used only {group_digits(prep.run.n_raw)} of the {group_digits(total)} samples "
                "of the "
                f"{role.upper()} ({name}, {100 * prep.run.n_raw / total:.1f} %): check the channels "
                "and their time stamps."
            )
    pre = prep.preprocessing
    tau = pre.detrend_params.get("tau_s") if pre.detrend == "exp" else None
    span = pre.t_end - pre.t_start
    if tau is not None and span > 0 and not tau <= span / 3:
        out.append(
            f"the exponential drift's time constant τ̂ = {fmt(tau)} s is not well inside the run "
            f"({fmt(span)} s): the transient did not settle within the data; the bias is taken at the "
            "last sample, not at the fitted asymptote, and a polynomial drift may describe the data better."
        )
    return out


def evaluate(
    prep: Prepared, settings: Settings, center: float, with_diagnostics: bool | None = None
) -> RunResult:
    """Steps 4-7 for one prepared run about the given center c, plus the diagnostics of step 9."""
    do_diag = settings.diagnostics if with_diagnostics is None else with_diagnostics
    if not do_diag:
        return _evaluate(prep, settings, center, None)
    s = prep.series
    kept = memo.known(s.x, "diagnostics")  # (rho1, ν, Diagnostics): they depend on the samples only
    if kept is not None:

        def again(rho1: float | None, nu: float | None) -> diag.Diagnostics:
            if (rho1, nu) == kept[:2]:
                return kept[2]
            return diag.diagnose(s.x, s.ts, s.rs, rho1, nu)

        return _evaluate(prep, settings, center, again)
    # The checks of step 9 are the longest part: they start first, on two threads of their own,
    # and the criteria, ν_eff and the risk are computed here meanwhile.
    with ThreadPoolExecutor(max_workers=diag.WORKERS, thread_name_prefix="diagnostics") as pool:
        start = diag.start_diagnosis(s.x, s.ts, s.rs, pool)

        def finish(rho1: float | None, nu: float | None) -> diag.Diagnostics:
            d = start(rho1, nu)
            memo.remember(s.x, "diagnostics", (rho1, nu, d))
            return d

        return _evaluate(prep, settings, center, finish)


def _evaluate(
    prep: Prepared,
    settings: Settings,
    center: float,
    finish_diagnosis: Callable[[float | None, float | None], diag.Diagnostics] | None,
) -> RunResult:
    e = settings.effective()
    c5 = _criterion5(prep.variance, settings)
    reuse = prep.deviations if center == prep.mean else None
    if reuse is not None:
        # criterion (6) makes them |x - c| in place, so they serve once: let go of them now rather
        # than through the diagnostics (a second evaluate subtracts again, to the same values)
        object.__setattr__(prep, "deviations", None)
    bands = band_limits(settings)
    c6 = _criterion6(prep.series.x, center, settings, bands, reuse)
    del reuse
    paper = Verdict.combine(c5.verdict, c6.verdict)
    effect = pairing_effect(prep.pairing, prep.variance, settings)
    # what the conservative figures use: D̃x plus the most the pairing may have removed from it
    upper_variance = prep.variance + (effect.max_removed if effect is not None else 0.0)
    do_diag = finish_diagnosis is not None
    guarded = settings.decision_rule == "risk-guarded"
    need_risk = settings.risk or guarded

    # ν_eff of D̃x serves the risk, the risk-guarded rule and the diagnostics: computed once
    def _dof() -> risk_mod.EffectiveDof:
        basis = None
        if prep.series.drift is not None:
            # D̃x's quadratic form removes the drift's columns as well as the mean (issue 24, item 1)
            basis = drift_basis(prep.series.t_source, settings.detrend, prep.preprocessing.detrend_params)
        return risk_mod.effective_dof(prep.series.x, prep.mean, basis)

    # settings-independent: an edit of the norms, M or P takes it from the memo (issue 26, item 8)
    dof = (
        memo.derived(prep.series.x, ("dof", prep.mean, settings.detrend), _dof)
        if (need_risk or do_diag)
        else None
    )
    verdict, reason = paper, _run_reason(prep.run.name, c5, c6, paper, settings.units)
    too_few = prep.n < MIN_VERDICT_SAMPLES
    no_risk_reason = _too_few_text(prep.n) if too_few else None
    if not too_few and need_risk and dof is not None:
        uncalibrated = dof
        # the bootstrap's allowance depends on the run's ρ̂ and drift model only: memoised too
        dof = memo.derived(
            prep.series.x,
            ("dof_calibrated", prep.mean, settings.detrend),
            lambda: risk_mod.calibrate(
                uncalibrated,
                prep.variance,
                tau=prep.series.t_source,
                detrend=settings.detrend if prep.series.drift is not None else "none",
                params=prep.preprocessing.detrend_params,
            ),
        )
        no_risk_reason = dof.reason
    if too_few:
        # the paper sets no minimum, but no GOOD or BAD rests on a handful of pairs; the formal
        # result of (5)/(6) stays in paper_verdict, and no probability is claimed for it
        verdict, reason = Verdict.UNDECIDED, _too_few_reason(prep.run.name, prep.n, paper, reason)
        need_risk = False
    elif no_risk_reason is not None:
        # ν̂ too small for the allowance to be calibrated: no figure, and no risk-guarded GOOD/BAD
        need_risk = False
        if guarded and paper is not Verdict.UNDECIDED:
            verdict = Verdict.UNDECIDED
            reason = (
                f"UNDECIDED — {run_label(prep.run.name)} (risk-guarded decision rule): the paper's criteria "
                f"say {paper.label}, but the decision risk is not available: {no_risk_reason}"
            )
    elif guarded and paper is not Verdict.UNDECIDED:
        verdict, reason = _risk_guarded(prep, settings, paper, reason, dof, upper_variance)
    sigma_ts = math.sqrt(max(prep.variance - e.sigma_ref**2, 0.0))
    k_ts = single_factor(settings.p, settings.ts_model)
    cl = ConfidenceLimits(k_ts, center, sigma_ts, center - k_ts * sigma_ts, center + k_ts * sigma_ts)
    # what the import said of this run's samples (rows dropped, gaps: io.pairing) comes first
    data = (prep.run.source or {}).get("data_warnings") or []
    warnings: list[str] = [str(w) for w in data]
    warnings += _quality_warnings(prep) + _pairing_warnings(effect, prep.variance, settings)
    if not too_few and no_risk_reason is not None and paper is not Verdict.UNDECIDED and settings.risk:
        # a GOOD or BAD without a risk figure is not a sure one: said where the warnings are read
        warnings.append(
            f"the {paper.label} verdict of the paper's criteria has no decision risk: {no_risk_reason}. "
            "How likely it is to be wrong cannot be told from this run; a longer run would tell."
        )
    if sigma_ts == 0.0:
        warnings.append(
            f"σ̂_TS = 0: D̃x = {fmt(prep.variance)} ≤ σ_ref² = {fmt(e.sigma_ref**2)}, "
            "the known σ_ref of the RS is "
            "at least the scatter of the differences, so σ̂_TS is set to 0 and the limits (7) "
            f"reduce to the bias c = {fmt(center)}; check σ_ref."
        )
    n_eff = diag.effective_n_mean(prep.n, prep.rho1)  # variant A tests a mean
    if settings.variant == "A":
        z = normal_quantile_two_sided(settings.p)
        se = math.sqrt(prep.variance / n_eff) if prep.variance > 0 else 0.0
        if se > 0 and abs(prep.mean) > z * se:
            warnings.append(
                f"variant A assumes no bias, but x̄ = {fmt(prep.mean)} is not consistent with zero "
                f"(|x̄| > {fmt(z)}·σ/√n_eff = {fmt(z * se)}, n_eff = {fmt(n_eff)}); consider variant B or C."
            )
    risk = None
    if need_risk:
        risk = risk_mod.assess(
            prep.series.x,
            prep.variance,
            settings,
            verdict=verdict,
            bands=(bands[2], bands[3]),
            centered=settings.variant != "A",
            dof=dof,
            paper_verdict=paper,
            upper_variance=upper_variance,
        )
        warnings.extend(risk.warnings)
    nu_diag = None if dof is None else (dof.nu if math.isfinite(dof.nu) else dof.nu_hat)
    dg = finish_diagnosis(prep.rho1, nu_diag) if finish_diagnosis is not None else None
    return RunResult(
        name=prep.run.name,
        unit=settings.units,
        n=prep.n,
        mean=prep.mean,
        variance=prep.variance,
        std=math.sqrt(prep.variance),
        sigma_ts=sigma_ts,
        criterion5=c5,
        criterion6=c6,
        confidence_limits=cl,
        verdict=verdict,
        reason=reason,
        preprocessing=prep.preprocessing,
        diagnostics=dg,
        warnings=tuple(warnings),
        source=dict(prep.run.source),
        series=prep.series,
        risk=risk,
        decision_rule=settings.decision_rule,
        paper_verdict=paper,
        pairing=effect,
        risk_reason=no_risk_reason if no_risk_reason is not None and (settings.risk or guarded) else None,
    )


def _too_few_text(n: int) -> str:
    return f"too few samples for a verdict (n = {group_digits(n)}, fewer than {MIN_VERDICT_SAMPLES})"


def _too_few_reason(name: str, n: int, paper: Verdict, paper_reason: str) -> str:
    said = paper_reason.split(": ", 1)[1] if ": " in paper_reason else paper_reason
    return (
        f"UNDECIDED — {run_label(name)}: {_too_few_text(n)}; the paper's criteria alone would say "
        f"{paper.label} ({said})"
    )


def _risk_guarded(
    prep: Prepared,
    settings: Settings,
    paper: Verdict,
    reason: str,
    dof: risk_mod.EffectiveDof,
    upper_variance: float,
) -> tuple[Verdict, str]:
    """Item 3 of issue 11: GOOD only if P(D_x > GOOD limit) <= risk_limit, BAD only if
    P(D_x <= BAD limit) <= risk_limit (the acceptable decision risk, issue 24); otherwise
    UNDECIDED, with the reason saying which. The GOOD side
    takes D̃x + what the pairing may have removed (upper_variance), the BAD side D̃x itself: each
    the conservative end for its verdict."""
    b = dof.bias_used  # the χ² figures take D̃x/b, as the run's risk does
    p_above, p_below = risk_mod.conformance(prep.variance / b, dof.nu, settings, upper_variance / b)
    lim = settings.risk_limit
    risk, what = (
        (p_above, "D_x exceeds the GOOD limit σ_max² + M²σ_ref,max²")
        if paper is Verdict.GOOD
        else (p_below, "D_x is within the BAD limit σ_max² + σ_ref,max²")
    )
    if risk <= lim:
        return paper, reason
    who = run_label(prep.run.name)
    said = reason.split(": ", 1)[1] if ": " in reason else reason
    return Verdict.UNDECIDED, (
        f"UNDECIDED — {who} (risk-guarded decision rule): the paper's criteria say {paper.label} "
        f"({said}), but the probability that {what} is {risk_mod.percent(risk)}, above the acceptable risk "
        f"{risk_mod.percent(lim)} (ν_eff = {format_dof(dof.nu)})"
    )


def pooled_mean(preps: Sequence[Prepared]) -> float:
    """Mean of all runs' samples together (variant B's center)."""
    total = sum(p.n for p in preps)
    return math.fsum(p.mean * p.n for p in preps) / total


def center_for(settings: Settings, prep: Prepared, pooled: float) -> float:
    return {"A": 0.0, "B": pooled, "C": prep.mean}[settings.variant]


def analyze_run(run: Run, settings: Settings, *, center: float | None = None) -> RunResult:
    """One run on its own (variant B's pooled mean is then the run's mean unless a center is given)."""
    prep = prepare(run, settings)
    c = center if center is not None else center_for(settings, prep, prep.mean)
    return evaluate(prep, settings, c)


def _worst(results: Sequence[RunResult], unit: str, trial_risk: TrialRisk | None = None) -> WorstCase:
    iv = max(range(len(results)), key=lambda i: results[i].variance)
    isg = max(range(len(results)), key=lambda i: results[i].sigma_ts)
    verdict = Verdict.worst([r.verdict for r in results])
    carriers = tuple(r.name for r in results if r.verdict is verdict)
    low = min(r.confidence_limits.low for r in results)
    up = max(r.confidence_limits.up for r in results)
    first = next(r for r in results if r.verdict is verdict)
    with_risk = [r for r in results if r.verdict is verdict and r.risk is not None]
    if trial_risk is not None and trial_risk.riskiest_run is not None:
        # the run the trial's risk comes from, not the largest D̃x (issue 24: run4's 62 % was hidden)
        risk_run = next(r for r in results if r.name == trial_risk.riskiest_run)
    else:
        risk_run = max(with_risk, key=lambda r: r.variance) if with_risk else None
    bounds = [r for r in results if r.risk is not None]
    loosest = max(bounds, key=lambda r: r.risk.sigma_ts_upper) if bounds else None
    # no run with the trial's verdict has a risk: say why, from the first that states a reason
    why = None if with_risk else next((r for r in results if r.verdict is verdict and r.risk_reason), None)
    if len(results) == 1:
        reason = first.reason
    elif verdict is Verdict.GOOD:
        reason = (
            f"GOOD — all {len(results)} runs pass both criteria; the largest D̃x is "
            f"{with_unit(fmt(results[iv].variance), unit, 2)} ({run_label(results[iv].name)})"
        )
    else:
        others = f" (also {', '.join(carriers[1:])})" if len(carriers) > 1 else ""
        reason = first.reason + others
    return WorstCase(
        variance=results[iv].variance,
        variance_run=results[iv].name,
        sigma_ts=results[isg].sigma_ts,
        sigma_ts_run=results[isg].name,
        verdict=verdict,
        verdict_runs=carriers,
        low=low,
        up=up,
        reason=reason,
        risk=risk_run.risk if risk_run is not None else None,
        risk_run=risk_run.name if risk_run is not None else None,
        risk_reason=f"{run_label(why.name)}: {why.risk_reason}" if why is not None else None,
        sigma_ts_upper=loosest.risk.sigma_ts_upper if loosest is not None else None,
        sigma_ts_upper_run=loosest.name if loosest is not None else None,
    )


def _trial_risk(results: Sequence[RunResult], verdict: Verdict) -> TrialRisk | None:
    """The trial verdict's risk (issue 24, item 5), or None for an UNDECIDED trial or when no run
    had its risk asked for.

    GOOD: every run is GOOD, and the trial's GOOD is wrong if any run's is: 1 − Π(1 − r_i), the runs
    taken as independent; a run without a risk makes it unavailable (a product without that run
    would claim too little). BAD: wrong only if every BAD run's BAD is, so at most the smallest
    producer's risk among the BAD runs that have one."""
    if verdict is Verdict.UNDECIDED:
        return None
    if not any(r.risk is not None or r.risk_reason is not None for r in results):
        return None  # the risk was not asked for
    if verdict is Verdict.GOOD:
        missing = next((r for r in results if r.risk is None or r.risk.verdict_risk is None), None)
        if missing is not None:
            why = missing.risk_reason or "its decision risk was not computed"
            return TrialRisk(
                verdict, None, None, None, len(results), TRIAL_RISK_GOOD, f"{run_label(missing.name)}: {why}"
            )
        risks = [(r.risk.verdict_risk, r.name) for r in results]
        # 1 − Π(1 − r_i) as −expm1(Σ log1p(−r_i)): a few runs of 1e-12 each do not round to 0
        logs = [math.log1p(-v) if v < 1.0 else -math.inf for v, _ in risks]
        total = -math.expm1(math.fsum(logs)) + 0.0  # + 0.0: no "-0.0" when every r_i is 0
        top, name = max(risks)
        return TrialRisk(verdict, min(max(total, top), 1.0), name, top, len(risks), TRIAL_RISK_GOOD)
    bad = [r for r in results if r.verdict is Verdict.BAD]
    rated = [r for r in bad if r.risk is not None and r.risk.verdict_risk is not None]
    if not rated:
        why = next((r.risk_reason for r in bad if r.risk_reason), None) or "no BAD run has a decision risk"
        return TrialRisk(verdict, None, None, None, 0, TRIAL_RISK_BAD, why)
    surest = min(rated, key=lambda r: r.risk.verdict_risk)
    v = surest.risk.verdict_risk
    return TrialRisk(verdict, v, surest.name, v, len(rated), TRIAL_RISK_BAD)


def _means_disagree(preps: Sequence[Prepared], p: float) -> str | None:
    """Variant B assumes one bias for all runs: a chi-square test of equal means (AR(1)-corrected)."""
    if len(preps) < 2:
        return None
    w, m = [], []
    for pr in preps:
        se2 = pr.variance / diag.effective_n_mean(pr.n, pr.rho1)
        if se2 <= 0:
            return None
        w.append(1.0 / se2)
        m.append(pr.mean)
    wa, ma = np.array(w), np.array(m)
    mw = float((wa * ma).sum() / wa.sum())
    chi2 = float((wa * (ma - mw) ** 2).sum())
    # the chi-square survival function, as scipy.special's kernel (what scipy.stats.chi2.sf calls):
    # scipy.stats would cost a second's import to a run without diagnostics
    pval = float(special.chdtrc(len(preps) - 1, chi2))
    if pval < 1.0 - p:
        spread = ", ".join(f"{pr.run.name}: {fmt(pr.mean)}" for pr in preps)
        return (
            f"variant B assumes one constant bias, but the runs' means disagree ({spread}; "
            f"χ² = {fmt(chi2)} on {len(preps) - 1} degrees of freedom, p = {fmt(pval, 2)}); "
            "consider variant C."
        )
    return None


def analyze_trial(runs: Sequence[Run], settings: Settings) -> TrialResult:
    """Problem (a) for every run and problem (b): the worst case over the runs."""
    if not runs:
        raise AnalysisError("-", "the trial has no runs")
    names = [r.name for r in runs]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise AnalysisError(sorted(dup)[0], "two runs have the same name")
    # steps 1-3 once per run's samples and preprocessing: a change of the norms reuses them
    preps = [memo.prepared(r, settings, prepare) for r in runs]
    pooled = pooled_mean(preps)
    results = tuple(evaluate(p, settings, center_for(settings, p, pooled)) for p in preps)
    warnings: list[str] = [f"{run_label(r.name)}: {w}" for r in results for w in r.warnings]
    if settings.variant == "B":
        msg = _means_disagree(preps, settings.p)
        if msg:
            warnings.append(msg)
    trial_risk = _trial_risk(results, Verdict.worst([r.verdict for r in results]))
    imo = None
    if settings.imo_a424:
        from .imo import conformity

        imo = conformity(results, settings.latitude, settings.units)
    return TrialResult(
        settings=settings,
        runs=results,
        worst=_worst(results, settings.units, trial_risk),
        pooled_mean=pooled,
        warnings=tuple(warnings),
        software=dict(SOFTWARE),
        trial_risk=trial_risk,
        imo_a424=imo,
    )
