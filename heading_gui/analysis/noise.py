"""Noise of x by time scale (issue 25, item 4): the overlapping Allan deviation of a run's
difference series, its confidence intervals and the dominant noise type, all by allantools.

A σ̂_TS says how much x scatters over the run; whether that figure depends on the run's length
is what the Allan deviation shows. Its slope on a log–log plot names the noise: white x falls as
τ^-1/2 (longer runs give the same σ, better known), flicker stays flat (τ^0) and a random walk
grows as τ^+1/2 — then σ̂_TS grows with the run's length, and two runs of different lengths cannot
be compared by σ alone.

What is analysed: ``Series.x``, the differences as the verdict uses them (after the trim, the
excluded intervals and any drift removal), in the result's unit. The centering of variants A/B/C
is irrelevant (the ADEV of x and of x − c are the same); the drift removal is not, and it is the
detrended x whose σ̂_TS is reported, so it is that x whose noise is shown. The samples are taken as
evenly spaced at the run's median sampling interval; gaps (excluded intervals, lost samples) are
closed up, and ``method`` says so when there are any.

Everything statistical is allantools' own: ``oadev`` (data_type "freq"), ``autocorr_noise_id``
(Riley's lag-1 autocorrelation identification, per τ), ``edf_greenhall`` and
``confidence_interval``. allantools (with scipy.stats) is imported on first use, never at import.

The result is made after the verdict (the window computes it on a pool thread once the verdict
is shown): ``attach_noise`` completes a result's runs with it and adds the run warning.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

#: the Schuler period, 2π·√(R/g), in seconds (84.4 min): a gyrocompass's or an INS's error
#: oscillates with it, which shows in the ADEV as a bump near τ of half the period
SCHULER_PERIOD_S = 84.4 * 60.0

#: below this many samples every τ is computed at full resolution (allantools' oadev on x itself)
FULL_RESOLUTION_MAX = 1 << 19
#: above it, τ = m·τ0 is computed on block averages of q samples (q a power of two), with at least
#: this many overlapping offsets per τ kept (m/q ≥ OVERLAPS_KEPT)
OVERLAPS_KEPT = 8
#: the noise identification at a τ uses at most this many averages (the first ones): Riley's
#: lag-1 estimate is settled long before, and allantools' loop is pure Python
ID_MAX_POINTS = 2000
#: ... and at least this many (allantools refuses fewer than 30)
ID_MIN_POINTS = 100
#: the dominant noise of the run: the median of allantools' α over the longest this many octaves of
#: τ that have ID_MIN_POINTS averages, the run's own time scale. One τ alone names a simulated
#: flicker x "random walk" about half the time (either gives the warning); three, a third of it.
ID_LAST_OCTAVES = 3
#: allantools' default, the 1-σ (68.3 %) interval of Stable32's error bars
CI_LEVEL = math.erf(1.0 / math.sqrt(2.0))
#: the fewest samples for which a noise analysis is given
MIN_SAMPLES = ID_MIN_POINTS

NOISE_TYPES = ("white", "flicker", "random walk")


def noise_type_of(alpha_int: int) -> str:
    """x's power-law exponent (S_x(f) ∝ f^α, allantools' α for "freq" data) to its name: α ≥ 0 is
    white (or bluer: averaging brings σ down at least as fast), −1 flicker, ≤ −2 random walk."""
    if alpha_int >= 0:
        return "white"
    return "flicker" if alpha_int == -1 else "random walk"


@dataclass(frozen=True)
class NoiseResult:
    """The overlapping ADEV of one run's x at octave-spaced τ, in the result's unit."""

    taus: tuple[float, ...]  # seconds
    adev: tuple[float, ...]
    adev_lo: tuple[float, ...]  # the CI_LEVEL interval of each, from its edf
    adev_hi: tuple[float, ...]
    edf: tuple[float, ...]  # Greenhall's equivalent degrees of freedom at each τ
    alphas: tuple[int, ...]  # the noise identified at each τ (carried from the last identifiable τ)
    alpha: float  # x's noise exponent at alpha_tau (allantools' float estimate)
    alpha_int: int  # ... rounded as allantools rounds it
    alpha_tau: float  # the longest τ of the dominant noise's octaves (ID_LAST_OCTAVES)
    noise_type: str  # "white", "flicker" or "random walk"
    rate: float  # Hz, 1 / the median sampling interval
    n: int
    gaps: int  # intervals over 1.5 median intervals, closed up
    unit: str
    method: str
    ci: float = CI_LEVEL

    @property
    def length_dependent(self) -> bool:
        """σ̂_TS depends on the run's length: flicker or a random walk at the run's own time scale."""
        return self.noise_type != "white"

    def warning(self) -> str | None:
        if not self.length_dependent:
            return None
        from .units import format_number

        return (
            f"the differences x are dominated by {self.noise_type} noise at τ = "
            f"{format_number(self.alpha_tau, 3)} s, the longest time scale the run can identify (α = "
            f"{format_number(self.alpha, 2)}, lag-1 autocorrelation noise identification; see the "
            "Allan deviation): σ̂_TS then depends on the run's length, and runs of different lengths "
            "cannot be compared by σ alone."
        )

    def to_dict(self) -> dict[str, Any]:
        def plain(v: Iterable[float]) -> list[float | None]:
            return [float(a) if math.isfinite(a) else None for a in v]

        return {
            "taus": plain(self.taus),
            "adev": plain(self.adev),
            "adev_lo": plain(self.adev_lo),
            "adev_hi": plain(self.adev_hi),
            "edf": plain(self.edf),
            "alphas": [int(a) for a in self.alphas],
            "alpha": float(self.alpha) if math.isfinite(self.alpha) else None,
            "alpha_int": int(self.alpha_int),
            "alpha_tau": float(self.alpha_tau),
            "noise_type": self.noise_type,
            "ci": float(self.ci),
            "rate": float(self.rate),
            "unit": self.unit,
            "method": self.method,
        }


def octave_factors(n: int) -> np.ndarray:
    """Averaging factors m = 1, 2, 4, … with m ≤ n/3 (τ from 1/rate to a third of the run)."""
    m = 1 << np.arange(0, max(int(n // 3).bit_length(), 1), dtype=np.int64)
    return m[m <= n // 3]


def decimation(m: int, n: int) -> int:
    """The block length q used for τ = m·τ0: 1 (x itself) on runs up to FULL_RESOLUTION_MAX samples,
    else the largest power of two with m/q ≥ OVERLAPS_KEPT."""
    if n <= FULL_RESOLUTION_MAX or m < 2 * OVERLAPS_KEPT:
        return 1
    return 1 << math.floor(math.log2(m / OVERLAPS_KEPT))


def block_means(x: np.ndarray, q: int) -> np.ndarray:
    """Means of consecutive q-sample blocks, q a power of two (the remainder dropped): x averaged to
    q·τ0, which is what the ADEV itself does at every τ ≥ q·τ0. By halving, which costs a few
    passes over the data less than a reshaped mean."""
    y = x
    while q > 1:
        k = y.size // 2
        y = 0.5 * (y[0 : 2 * k : 2] + y[1 : 2 * k : 2])
        q //= 2
    return y


def sampling(t: np.ndarray) -> tuple[float, int]:
    """(rate, gaps): 1 / the median interval, and the intervals longer than 1.5 of it."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0:
        return math.nan, 0
    med = float(np.median(dt))
    if not med > 0:
        return math.nan, 0
    return 1.0 / med, int(np.count_nonzero(dt > 1.5 * med))


def allan_noise(x: np.ndarray, rate: float, unit: str = "", gaps: int = 0) -> NoiseResult:
    """The overlapping ADEV of x (a "freq"-type series sampled at `rate` Hz) at octave τ from 1/rate
    to a third of the run, its intervals and the dominant noise. Raises ValueError for fewer than
    MIN_SAMPLES samples or a rate that is not positive."""
    import allantools as at

    x = np.ascontiguousarray(x, dtype=float)
    n = x.size
    if n < MIN_SAMPLES:
        raise ValueError(f"too few samples for a noise analysis ({n}, fewer than {MIN_SAMPLES})")
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"no sampling rate (got {rate})")
    ms = [int(v) for v in octave_factors(n)]
    by_level: dict[int, list[int]] = {}
    for m in ms:
        by_level.setdefault(decimation(m, n), []).append(m)
    dev_at: dict[int, tuple[float, float, int, int]] = {}  # m -> (tau, adev, level q, its size)
    levels: dict[int, np.ndarray] = {}
    y = x
    done = 1
    for q, level_ms in sorted(by_level.items()):
        # each level from the one before: block means of block means are block means
        y = block_means(y, q // done)
        levels[q] = y
        done = q
        # one call per level: allantools integrates the series to phase once per call
        level_taus = [m / rate for m in level_ms]
        t_out, dev, _err, _ns = at.oadev(y, rate=rate / q, data_type="freq", taus=level_taus)
        for t_k, d_k in zip(t_out, dev, strict=True):
            m = round(float(t_k) * rate)
            dev_at[m] = (m / rate, float(d_k), q, y.size)
    taus, devs, edfs, alphas = [], [], [], []
    id_alpha: tuple[int, float, float] | None = None  # (alpha_int, alpha, tau) at the longest τ so far
    identified: list[tuple[int, float, float]] = []
    decimated_from: float | None = None
    for m in sorted(dev_at):
        tau, dev, q, size = dev_at[m]
        if q > 1 and decimated_from is None:
            decimated_from = tau
        # the noise at this τ: x averaged by m, at most ID_MAX_POINTS of the averages
        if n // m >= ID_MIN_POINTS:
            # on the q-averages at m/q: the same m-averages of x, without a pass over all of x
            af = m // q
            seg = levels[q][: af * ID_MAX_POINTS]
            a_int, a, _d, _rho = at.autocorr_noise_id(seg, af, data_type="freq", dmin=0, dmax=2)
            id_alpha = (int(a_int), float(a), tau)
            identified.append(id_alpha)
        if id_alpha is None:  # pragma: no cover - n ≥ MIN_SAMPLES gives m = 1 enough averages
            raise ValueError("too few samples for a noise identification")
        a_edf = min(max(id_alpha[0], -2), 2)  # Greenhall's edf needs α + 2d > 1, d = 2 for the ADEV
        # the edf of what was computed: the overlapping ADEV of the q-averages at m/q
        edf = at.edf_greenhall(alpha=a_edf, d=2, m=m // q, N=size + 1, overlapping=True, modified=False)
        taus.append(tau)
        devs.append(dev)
        edfs.append(float(edf))
        alphas.append(id_alpha[0])
    lo, hi = [], []
    for dev, edf in zip(devs, edfs, strict=True):
        a, b = at.confidence_interval(dev, edf, ci=CI_LEVEL)
        lo.append(float(a))
        hi.append(float(b))
    last = identified[-ID_LAST_OCTAVES:]
    a = float(np.median([v[1] for v in last]))
    a_int, a_tau = round(a), last[-1][2]
    method = (
        f"allantools {at.__version__}: oadev of x as a 'freq' series at {rate:.6g} Hz (octave τ from "
        f"1/rate to a third of the run), noise per τ by autocorr_noise_id (lag-1 ACF, at most "
        f"{ID_MAX_POINTS} averages: the first ones), edf_greenhall (overlapping), confidence_interval "
        f"at {100 * CI_LEVEL:.1f} %; the dominant noise is the median α over the longest "
        f"{ID_LAST_OCTAVES} octaves of τ with at least {ID_MIN_POINTS} averages; x after trim, "
        "exclusions and drift removal"
    )
    if decimated_from is not None:
        method += (
            f"; τ ≥ {decimated_from:.6g} s on block averages of x (q samples, at least {OVERLAPS_KEPT} "
            "overlapping offsets per τ) to bound the cost of a long run"
        )
    if gaps:
        method += f"; {gaps} gap(s) in time closed up: the samples taken as evenly spaced"
    return NoiseResult(
        taus=tuple(taus),
        adev=tuple(devs),
        adev_lo=tuple(lo),
        adev_hi=tuple(hi),
        edf=tuple(edfs),
        alphas=tuple(alphas),
        alpha=a,
        alpha_int=a_int,
        alpha_tau=a_tau,
        noise_type=noise_type_of(a_int),
        rate=float(rate),
        n=n,
        gaps=gaps,
        unit=unit,
        method=method,
    )


def run_noise(run: Any) -> NoiseResult | NoNoise | None:
    """The noise of a RunResult's x, or None when it has no samples loaded or too few of them."""
    s = getattr(run, "series", None)
    if s is None or s.x.size < MIN_SAMPLES:
        return None
    if not np.ptp(s.x) > 0:
        return NoNoise("x is constant: no noise to analyse")
    rate, gaps = sampling(s.t_source)
    if not (math.isfinite(rate) and rate > 0):
        return None
    return allan_noise(s.x, rate, getattr(run, "unit", ""), gaps)


def _trial_results(trial: Any) -> list[Any]:
    """The TrialResults in a TrialResult or a trial.TrialAnalysis (one per sensor under test)."""
    sensors = getattr(trial, "sensors", None)
    return [s.result for s in sensors] if sensors is not None else [trial]


def pending_runs(trial: Any) -> list[Any]:
    """The runs of a trial (or a multi-sensor analysis) whose noise has not been computed yet."""
    if trial is None:
        return []
    return [r for t in _trial_results(trial) for r in t.runs if r.noise is None and r.series is not None]


def safe_run_noise(run: Any) -> NoiseResult | NoNoise | None:
    """run_noise, with a failure turned into NoNoise(reason): the verdict never fails for its noise,
    and the failure is said (a run warning), never silent. None: no samples, or too few."""
    try:
        return run_noise(run)
    except (ValueError, ArithmeticError, FloatingPointError) as e:
        return NoNoise(f"the Allan deviation of x could not be computed: {e}", failed=True)


def compute_noise(trial: Any) -> dict[int, NoiseResult | NoNoise | None]:
    """The noise of every pending run, by id(run): the pure part, safe on a worker thread."""
    return {id(r): safe_run_noise(r) for r in pending_runs(trial)}


def attach_noise(trial: Any, noises: dict[int, NoiseResult | NoNoise | None] | None = None) -> Any:
    """Complete the trial's runs with their noise (computed here unless given, as compute_noise
    gives it) and add each length-dependent run's warning to its warnings and the trial's; returns
    the trial.

    The one place a result is completed after it was made, in place: the noise is the analysis's
    own figure, made later only so that the window shows the verdict first. A run is completed once
    (noise None → value; a run that cannot have one gets a NoNoise); call it on the thread that owns
    the result (the GUI thread in the window)."""
    if trial is None:
        return trial
    from .method import run_label

    if noises is None:
        noises = compute_noise(trial)
    for t in _trial_results(trial):
        added: list[str] = []
        for r in t.runs:
            if r.noise is not None or id(r) not in noises:
                continue
            nr = noises[id(r)]
            object.__setattr__(r, "noise", nr if nr is not None else NO_NOISE)
            w = nr.warning() if nr is not None else None
            if w is not None and w not in r.warnings:
                object.__setattr__(r, "warnings", (*r.warnings, w))
                added.append(f"{run_label(r.name)}: {w}")  # as method.py words the run warnings
        if added:
            object.__setattr__(t, "warnings", (*t.warnings, *added))
    return trial


def noise_of(run: Any) -> NoiseResult | None:
    """The run's noise, None when not computed or not available."""
    nr = getattr(run, "noise", None)
    return nr if isinstance(nr, NoiseResult) else None


@dataclass(frozen=True)
class NoNoise:
    """A run whose noise was looked at and has none to show: too few samples, x constant, or a
    failure (then said as a run warning). The JSON's runs[].noise is null."""

    reason: str
    failed: bool = False

    def warning(self) -> str | None:
        return self.reason + "." if self.failed else None

    def to_dict(self) -> None:
        return None


NO_NOISE: Any = NoNoise(f"too few samples for a noise analysis (fewer than {MIN_SAMPLES})")
