"""Result objects: frozen dataclasses of plain numbers, the single source of truth for the window,
the protocol and the JSON output."""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd


class Verdict(enum.StrEnum):
    GOOD = "good"
    UNDECIDED = "undecided"
    BAD = "bad"

    @property
    def rank(self) -> int:
        return {"good": 0, "undecided": 1, "bad": 2}[self.value]

    @property
    def label(self) -> str:
        return self.value.upper()

    @property
    def badge(self) -> str:
        """'✓ GOOD', '? UNDECIDED', '✗ BAD': a mark as well as the word (and the window's colour), so
        the verdict reads in black and white and for colour-blind readers."""
        return {"good": "✓", "undecided": "?", "bad": "✗"}[self.value] + " " + self.label

    @staticmethod
    def worst(verdicts: list[Verdict] | tuple[Verdict, ...]) -> Verdict:
        return max(verdicts, key=lambda v: v.rank)

    @staticmethod
    def combine(a: Verdict, b: Verdict) -> Verdict:
        """Step 6: BAD if either is BAD, GOOD if both are GOOD, otherwise UNDECIDED."""
        return Verdict.worst([a, b])


@dataclass(frozen=True)
class Preprocessing:
    n_raw: int
    n_trimmed: int  # dropped before t0 + trim
    n_excluded: int  # dropped in user-excluded intervals
    n_nonfinite: int
    n_used: int
    trim_start: float
    excluded: tuple[tuple[float, float], ...]
    detrend: str
    detrend_params: dict[str, float]
    detrend_removed_ptp: float  # peak-to-peak of the removed drift, in the result unit
    t_start: float  # elapsed seconds of the first and last used samples (from the run's first sample)
    t_end: float
    steps: tuple[str, ...]  # what was done, in words


@dataclass(frozen=True)
class PairingEffect:
    """What the pairing of the TS and RS samples may have done to D̃x (issue 22), over the samples
    used: the paper's D̃x and verdict are those of the pairs; the conservative figures (σ_TS's
    upper bound, the GOOD verdict's risk, the risk-guarded rule) use D̃x + max_removed.

    Linear interpolation at a fraction f multiplies the variance of the interpolated sensor's
    uncorrelated error by g = (1 − f)² + f²; ḡ is its mean over the pairs. Interpolating the RS can
    thus remove at most (1 − ḡ)·σ_ref,max²; interpolating the TS at most (1 − ḡ)·σ_TS², with
    σ_TS² ≤ (D̃x − σ_ref,min²)/ḡ (σ_ref,min: the known σ_ref, else M·σ_ref,max), i.e.
    (1 − ḡ)/ḡ·(D̃x − σ_ref,min²)."""

    method: str  # "identical", "interpolate" or "nearest"
    epochs: str  # whose epochs the pairs keep: "ts" or "rs"
    other: str | None  # the sensor interpolated (or taken nearest) onto them; None when identical
    mean_offset_s: float  # mean distance of a pair's epoch to the other sensor's nearest sample
    white_variance_factor: float  # ḡ (1 when nothing was interpolated)
    max_removed: float  # the most interpolation can have removed from D̃x, in the result's unit²
    max_removed_deg2: float  # the same in °²
    basis: str  # what the bound rests on, in words
    motion_rms: float | None = None  # nearest: RMS heading change within the offsets (result unit)
    motion_above: int | None = None  # nearest: pairs whose heading change exceeds σ_max/3

    def summary(self, unit: str) -> str:
        """How the pairs were made and what it may do to D̃x, in one sentence (window, protocol)."""
        from .units import format_number, with_unit

        kept = self.epochs.upper()
        other = (self.other or "").upper()
        off = format_number(self.mean_offset_s, 3)
        if self.method == "identical":
            return "the TS and RS share their time stamps: paired as they are, nothing interpolated"
        if self.method == "nearest":
            text = (
                f"the nearest {other} sample to each of the {kept}'s epochs, within half a period, taken as "
                f"it is (mean offset {off} s; nothing interpolated, so D̃x keeps every noise variance)"
            )
            if self.motion_rms is not None:
                moved = with_unit(format_number(self.motion_rms, 3), unit)
                text += f"; the heading moved {moved} RMS within the offsets, which adds to D̃x"
            return text
        removed = with_unit(format_number(self.max_removed, 3), unit, 2)
        return (
            f"the {other} interpolated linearly onto the {kept}'s epochs (mean offset {off} s to its nearest "
            f"sample; white-noise variance factor ḡ = {format_number(self.white_variance_factor, 4)}): "
            f"interpolation may have removed up to {removed} of D̃x ({self.basis}); the conservative "
            "figures (σ_TS's upper bound, the GOOD verdict's risk) include it"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "epochs": self.epochs,
            "other": self.other,
            "mean_offset_s": self.mean_offset_s,
            "white_variance_factor": self.white_variance_factor,
            "max_removed": self.max_removed,
            "max_removed_deg2": self.max_removed_deg2,
            "basis": self.basis,
            "motion_rms": self.motion_rms,
            "motion_above_sigma_max_3": self.motion_above,
        }


@dataclass(frozen=True)
class Criterion5:
    """Variance criterion (5): BAD if D > sigma_max^2 + sigma_ref,max^2; GOOD if D <= ... M^2 ..."""

    variance: float
    limit_bad: float
    limit_good: float
    verdict: Verdict


@dataclass(frozen=True)
class Criterion6:
    """Count criterion (6) with the bands (*) and (**) about the center c."""

    k_star: float
    k_star_star: float
    limit_star: float
    limit_star_star: float
    center: float
    n_plus: int
    n_plus_plus: int
    allowed: float
    verdict: Verdict


@dataclass(frozen=True)
class ConfidenceLimits:
    """Confidence limits (7) of the TS total error: center ± K_TS·sigma_TS."""

    k: float
    center: float
    sigma_ts: float
    low: float
    up: float


@dataclass(frozen=True)
class DistributionCheck:
    name: str
    n: int
    skewness: float
    excess_kurtosis: float
    test: str
    statistic: float
    p_value: float
    reading: str


@dataclass(frozen=True)
class Stationarity:
    segments: int
    segment_means: tuple[float, ...]
    segment_stds: tuple[float, ...]
    mean_spread: float  # (max - min) of the segment means, in units of the run's std
    variance_ratio: float  # largest / smallest segment variance
    reading: str


@dataclass(frozen=True)
class Diagnostics:
    distributions: tuple[DistributionCheck, ...]
    stationarity: Stationarity | None
    lag1_autocorrelation: float
    effective_n: float  # ν_eff of D̃x (Bartlett, risk.effective_dof): the sample size for a variance
    moving_average_window: int
    summary: str


@dataclass(frozen=True, eq=False)
class Series:
    """The preprocessed arrays behind a result, for plots (never serialised)."""

    t_source: np.ndarray  # the used samples' times in the run's own clock (seconds)
    t0: float  # the run's first sample in that clock
    x: np.ndarray  # differences after preprocessing, in the result unit
    ts: np.ndarray  # headings (deg) of the used samples
    rs: np.ndarray
    drift: np.ndarray | None  # the removed drift at each used sample (result unit), if any
    epoch0: float | None = None  # POSIX time of elapsed 0, when the run's clock is absolute

    @functools.cached_property
    def t(self) -> np.ndarray:
        """Elapsed seconds from the run's first sample (made when first asked for: the verdict
        does not need it, the plots do)."""
        return self.t_source - self.t0


@dataclass(frozen=True)
class RunResult:
    name: str
    unit: str
    n: int
    mean: float
    variance: float
    std: float
    sigma_ts: float
    criterion5: Criterion5
    criterion6: Criterion6
    confidence_limits: ConfidenceLimits
    verdict: Verdict
    reason: str
    preprocessing: Preprocessing
    diagnostics: Diagnostics | None
    warnings: tuple[str, ...]
    source: dict[str, Any] = field(default_factory=dict, compare=False)
    series: Series | None = field(default=None, compare=False, repr=False)
    risk: Any = None  # RiskResult (risk.py) when settings.risk, else None
    decision_rule: str = "paper"
    paper_verdict: Verdict | None = None  # the paper's verdict (differs only under risk-guarded)
    pairing: PairingEffect | None = None  # how the pairs were made, and what it may do to D̃x
    #: why the decision risk is not available although asked for (risk is then None), e.g. too few
    #: samples for a verdict; None when it was computed or not asked for
    risk_reason: str | None = None
    #: the noise of x by time scale (analysis.noise.NoiseResult), made after the verdict by
    #: noise.attach_noise; None until then (noise.NoNoise: looked at, none to show, and why)
    noise: Any = field(default=None, compare=False, repr=False)

    @property
    def variance_conservative(self) -> float:
        """D̃x plus the most the pairing may have removed from it: what the conservative figures use."""
        return self.variance + (self.pairing.max_removed if self.pairing is not None else 0.0)

    def to_dict(self) -> dict[str, Any]:
        d = _plain(self, skip={"series", "source", "risk", "pairing", "risk_reason", "noise"})
        d["noise"] = self.noise.to_dict() if self.noise is not None else None
        if self.risk is not None:
            d["risk"] = self.risk.to_dict()
        elif self.risk_reason is not None:
            from .risk import unavailable_dict

            d["risk"] = unavailable_dict(self.risk_reason)
        else:
            d["risk"] = None
        src = self.source or {}
        files = src.get("files") or []
        d["file"] = files[0]["path"] if files else src.get("file")
        d["sha256"] = files[0]["sha256"] if files else src.get("sha256")
        d["files"] = files
        if "import" in src:
            d["import"] = src["import"]
        if "alignment" in src:
            d["alignment"] = dict(src["alignment"])
        if self.pairing is not None:
            d.setdefault("alignment", {})
            d["alignment"]["pairing"] = _plain(self.pairing.to_dict())
        # the run as a time window on its files, seconds from their first common sample
        # (t_start <= t < t_end), and the sensor under test it judges (issue 12)
        d["window"] = src.get("window")
        d["sensor"] = src.get("sensor_name") or src.get("sensor")
        return d


@dataclass(frozen=True)
class WorstCase:
    variance: float
    variance_run: str
    sigma_ts: float
    sigma_ts_run: str
    verdict: Verdict
    verdict_runs: tuple[str, ...]  # the runs that carry the worst verdict
    low: float
    up: float
    reason: str
    #: RiskResult of risk_run: the run that carries the trial verdict's risk (TrialRisk.riskiest_run:
    #: a GOOD trial's riskiest run, a BAD trial's surest BAD run), else the largest D̃x of the verdict
    risk: Any = None
    risk_run: str | None = None
    #: why no risk is given although asked for (no run with the trial's verdict has one), else None
    risk_reason: str | None = None
    #: the largest upper bound of σ_TS over the runs (issue 24: the worst case is the loosest bound)
    sigma_ts_upper: float | None = None
    sigma_ts_upper_run: str | None = None


#: TrialRisk.method, in words (the JSON's trial_risk.method).
TRIAL_RISK_GOOD = (
    "GOOD trial: 1 − Π(1 − r_i) over its runs' consumer's risks r_i = P(D_x > GOOD limit), the runs "
    "assumed independent (the trial's GOOD is wrong if any run's is)"
)
TRIAL_RISK_BAD = (
    "BAD trial: the smallest producer's risk P(D_x ≤ BAD limit) among its BAD runs (the trial's BAD "
    "is wrong only if every BAD run's is)"
)


@dataclass(frozen=True)
class TrialRisk:
    """The decision risk of the trial's verdict (issue 24, item 5); None on the TrialResult for an
    UNDECIDED trial or when no risk was asked for. verdict_risk is None, with the reason, when a
    run the figure needs has no risk (never skipped)."""

    verdict: Verdict
    verdict_risk: float | None
    riskiest_run: str | None  # GOOD: the largest r_i; BAD: the BAD run with the smallest
    run_risk: float | None  # that run's own risk
    runs: int  # the runs the figure combines (GOOD: all; BAD: the BAD ones with a risk)
    method: str
    reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        v = self.verdict_risk
        d: dict[str, Any] = {
            "verdict_risk": float(v) if v is not None and math.isfinite(v) else None,
            "riskiest_run": self.riskiest_run,
            "method": self.method,
        }
        if self.reason is not None:
            d["reason"] = self.reason
        return d


@dataclass(frozen=True)
class TrialResult:
    settings: Any  # Settings (typed loosely to keep this module free of import cycles)
    runs: tuple[RunResult, ...]
    worst: WorstCase
    pooled_mean: float
    warnings: tuple[str, ...]
    software: dict[str, str]
    trial_risk: TrialRisk | None = None  # the trial verdict's risk (issue 24); None: UNDECIDED or off
    imo_a424: Any = None  # imo.ImoConformity when settings.imo_a424, else None

    @property
    def verdict(self) -> Verdict:
        return self.worst.verdict

    def run(self, name: str) -> RunResult:
        for r in self.runs:
            if r.name == name:
                return r
        raise KeyError(name)

    def to_frame(self, units: str | None = None) -> pd.DataFrame:
        """The results table: one row per run, then the worst case (its "Run" cell "worst case").

        Columns, in this order: Run, n, x̄, D̃x, σ̂_TS, n+, n++, allowed, K*, K**, the verdicts of
        (5) and (6), the run's Verdict ("good", "undecided", "bad"), the limits (7) low and up;
        angle columns carry their unit in the name ("x̄ [°]", "D̃x [°²]"). Every value at full
        precision, in `units` (default: the result's own). ``attrs`` holds what the table was made
        with: units, norms (as the criteria used them), limit_star/limit_star_star, pooled_mean,
        verdict, settings (as in the JSON), settings_sha256, software, and the inputs (run, path,
        sha256). Imports pandas on first use.
        """
        from .table import trial_frame

        return trial_frame(self, units)

    def to_dict(self) -> dict[str, Any]:
        worst = _plain(self.worst, skip={"risk", "risk_reason"})
        worst["risk"] = self.worst.risk.to_dict() if self.worst.risk is not None else None
        if self.worst.risk is None and self.worst.risk_reason is not None:
            from .risk import unavailable_dict

            worst["risk"] = unavailable_dict(self.worst.risk_reason)
        worst["confidence_limits"] = {"low": self.worst.low, "up": self.worst.up}
        d = {
            "software": dict(self.software),
            "settings": self.settings.to_dict(),
            "settings_sha256": self.settings.digest(),
            "runs": [r.to_dict() for r in self.runs],
            "worst": worst,
            "pooled_mean": self.pooled_mean,
            "verdict": self.verdict.value,
            "trial_risk": self.trial_risk.to_dict() if self.trial_risk is not None else None,
            "warnings": list(self.warnings),
        }
        if getattr(self.settings, "imo_a424", False):
            d["imo_a424"] = _plain(self.imo_a424.to_dict()) if self.imo_a424 is not None else None
        return d


def _plain(obj: Any, skip: set[str] | None = None) -> Any:
    """Dataclasses to JSON-able dicts; enums to their values; non-finite floats to None."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: _plain(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if not (skip and f.name in skip)
        }
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
