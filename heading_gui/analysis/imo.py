"""Conformity with the IMO performance standard for gyrocompasses, resolution A.424(XI), static
conditions: the settle point error and the RMS of its readings (4.1.2) and the repeatability of
the settle point error from one run-up to another (4.1.3).

Each run is taken as one run-up. Its readings are the raw differences x = TS − RS (wrapped into
[−180°, 180°), neither centred nor with drift removed: the RS stands for the true heading) at the
samples nearest t₀ + k·1200 s, k = 0…9, where t₀ is the first sample the analysis keeps after the
stabilization trim. Only samples the analysis keeps are read: an instant in an excluded interval
or a gap takes the nearest kept sample, whose time is reported.

Everything is computed in degrees (the limits are given in degrees) and then expressed in the
settings' unit, so that the pass flags are the same in every unit. Pure numpy, no Qt.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .units import PER_DEGREE, wrap180

STANDARD = "IMO A.424(XI) 4.1.2–4.1.3"
READINGS = 10
INTERVAL_S = 1200.0
#: From the first reading to the last: nine intervals of 20 minutes, 3 h.
SPAN_S = (READINGS - 1) * INTERVAL_S
#: 4.1.2 holds at latitudes up to 70°.
MAX_LATITUDE = 70.0
#: The limits, in degrees, each times sec φ.
SETTLE_POINT_ERROR_DEG = 0.75
RMS_DEG = 0.25
REPEATABILITY_DEG = 0.25
#: A reading taken from a sample further than this from its instant (a long excluded interval or
#: gap) would not be a reading of that instant: the run is then not applicable.
MAX_READING_OFFSET_S = INTERVAL_S / 2


def secant(latitude_deg: float) -> float:
    return 1.0 / math.cos(math.radians(latitude_deg))


@dataclass(frozen=True)
class ImoRun:
    """One run-up. Angles in the conformity's unit; None where the run is not applicable."""

    name: str
    applicable: bool
    reason: str | None  # why not applicable (None when it is)
    reading_times_s: tuple[float, ...]  # seconds from the run's first sample
    readings: tuple[float, ...]
    settle_point_error: float | None
    rms: float | None
    settle_point_error_pass: bool | None
    rms_pass: bool | None
    #: the readings' indices in the run's series of kept samples (for the plot's marks)
    indices: tuple[int, ...] = field(default=(), compare=False, repr=False)

    @property
    def passed(self) -> bool | None:
        if not self.applicable:
            return None
        return bool(self.settle_point_error_pass and self.rms_pass)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "applicable": self.applicable,
            "reason": self.reason,
            "reading_times_s": list(self.reading_times_s),
            "readings": list(self.readings),
            "settle_point_error": self.settle_point_error,
            "rms": self.rms,
            "pass": self.passed,
        }


@dataclass(frozen=True)
class Repeatability:
    """4.1.3 over the applicable run-ups: the range (max − min) of their settle point errors."""

    runs: tuple[str, ...]
    range: float
    passed: bool

    def to_dict(self) -> dict[str, Any]:
        return {"runs": list(self.runs), "range": self.range, "pass": self.passed}


@dataclass(frozen=True)
class ImoConformity:
    """IMO A.424(XI) 4.1.2–4.1.3 for one sensor under test; limits and angles in ``unit``."""

    latitude_deg: float
    sec_latitude: float
    unit: str
    limit_settle_point_error: float
    limit_rms: float
    limit_repeatability: float
    runs: tuple[ImoRun, ...]
    repeatability: Repeatability | None
    standard: str = STANDARD

    @property
    def applicable(self) -> tuple[ImoRun, ...]:
        return tuple(r for r in self.runs if r.applicable)

    @property
    def passed(self) -> bool | None:
        """Every applicable run passes and, where defined, so does the repeatability; None when
        no run is applicable."""
        ok = self.applicable
        if not ok:
            return None
        return all(r.passed for r in ok) and (self.repeatability is None or self.repeatability.passed)

    def run(self, name: str) -> ImoRun | None:
        return next((r for r in self.runs if r.name == name), None)

    def to_dict(self) -> dict[str, Any] | None:
        """The JSON's ``imo_a424``; None when no run is applicable."""
        if not self.applicable:
            return None
        return {
            "standard": self.standard,
            "latitude_deg": self.latitude_deg,
            "sec_latitude": self.sec_latitude,
            "limit_settle_point_error": self.limit_settle_point_error,
            "limit_rms": self.limit_rms,
            "limit_repeatability": self.limit_repeatability,
            "runs": [r.to_dict() for r in self.runs],
            "repeatability": self.repeatability.to_dict() if self.repeatability is not None else None,
            "pass": self.passed,
        }


def _hours(seconds: float) -> str:
    """Whole minutes, rounded down: 10 799 s is 2 h 59 min, never "3 h" short of three hours."""
    minutes = int(seconds // 60)
    h, m = divmod(minutes, 60)
    return f"{h} h {m} min" if h else f"{m} min"


def _not_applicable(name: str, reason: str) -> ImoRun:
    return ImoRun(name, False, reason, (), (), None, None, None, None)


def reading_indices(t: np.ndarray, instants: np.ndarray) -> np.ndarray:
    """The index of the sample nearest each instant in the sorted times t (the earlier on a tie)."""
    right = np.clip(np.searchsorted(t, instants, side="left"), 1, t.size - 1)
    left = right - 1
    take_right = (t[right] - instants) < (instants - t[left])
    return np.where(take_right, right, left)


def conformity_run(
    name: str,
    t: np.ndarray,
    ts: np.ndarray,
    rs: np.ndarray,
    latitude_deg: float,
    unit: str = "deg",
) -> ImoRun:
    """One run-up from its kept samples: t in seconds from the run's first sample, ts and rs
    headings in degrees. ``indices`` of the result index these arrays as given."""
    t = np.asarray(t, dtype=np.float64)
    order = None
    if t.size > 1 and not bool(np.all(t[1:] >= t[:-1])):
        order = np.argsort(t, kind="stable")
        t = t[order]
        ts, rs = np.asarray(ts)[order], np.asarray(rs)[order]
    run = _conformity_sorted(name, t, ts, rs, latitude_deg, unit)
    if order is not None and run.indices:
        run = replace(run, indices=tuple(int(order[i]) for i in run.indices))
    return run


def _conformity_sorted(
    name: str, t: np.ndarray, ts: np.ndarray, rs: np.ndarray, latitude_deg: float, unit: str
) -> ImoRun:
    if abs(latitude_deg) > MAX_LATITUDE:
        return _not_applicable(
            name,
            f"the latitude {latitude_deg:g}° is beyond ±{MAX_LATITUDE:g}° "
            f"(4.1.2 holds up to {MAX_LATITUDE:g}°)",
        )
    if t.size < 2:
        return _not_applicable(name, "needs 3 h after the trim: the run has fewer than two samples")
    # The run lasts one sample period beyond its last sample (as a run found in the data does):
    # three hours of samples at 1 Hz, 0 … 10 799 s, are three hours.
    t0 = float(t[0])
    length = float(t[-1]) - t0
    if length < SPAN_S:  # the median period only then: a long run's need not be looked for
        length += float(np.median(np.diff(t)))
    if length < SPAN_S:
        return _not_applicable(
            name,
            f"needs 3 h after the trim (10 readings 20 min apart); the run has {_hours(length)} "
            f"({length:.0f} s) after it",
        )
    instants = t0 + INTERVAL_S * np.arange(READINGS)
    idx = reading_indices(t, instants)
    offsets = np.abs(t[idx] - instants)
    worst = int(np.argmax(offsets))
    if offsets[worst] > MAX_READING_OFFSET_S:
        return _not_applicable(
            name,
            f"reading {worst + 1} at {instants[worst] - t0:.0f} s after t₀ falls in an excluded interval "
            f"or a gap: the nearest sample kept is {offsets[worst]:.0f} s away "
            f"(more than {MAX_READING_OFFSET_S:.0f} s)",
        )
    deg = wrap180(np.asarray(ts, dtype=np.float64)[idx] - np.asarray(rs, dtype=np.float64)[idx])
    if not np.all(np.isfinite(deg)):
        return _not_applicable(name, "a reading is not a finite number")
    spe = float(np.mean(deg))
    rms = float(np.sqrt(np.mean((deg - spe) ** 2)))
    sec = secant(latitude_deg)
    k = PER_DEGREE[unit]
    return ImoRun(
        name=name,
        applicable=True,
        reason=None,
        reading_times_s=tuple(float(v) for v in t[idx]),
        readings=tuple(float(v) * k for v in deg),
        settle_point_error=spe * k,
        rms=rms * k,
        settle_point_error_pass=abs(spe) <= SETTLE_POINT_ERROR_DEG * sec,
        rms_pass=rms < RMS_DEG * sec,
        indices=tuple(int(i) for i in idx),
    )


def repeatability(runs: Sequence[ImoRun], latitude_deg: float, unit: str = "deg") -> Repeatability | None:
    """4.1.3 over the applicable runs; None with fewer than two."""
    ok = [r for r in runs if r.applicable and r.settle_point_error is not None]
    if len(ok) < 2:
        return None
    k = PER_DEGREE[unit]
    spe_deg = [r.settle_point_error / k for r in ok]  # type: ignore[operator]
    span = max(spe_deg) - min(spe_deg)
    return Repeatability(
        runs=tuple(r.name for r in ok),
        range=span * k,
        passed=span <= REPEATABILITY_DEG * secant(latitude_deg),
    )


def conformity(runs: Sequence[Any], latitude_deg: float, unit: str = "deg") -> ImoConformity:
    """IMO A.424(XI) 4.1.2–4.1.3 of a sensor's analysed runs (RunResult, each with its series)."""
    sec = secant(latitude_deg)
    k = PER_DEGREE[unit]
    out = []
    for r in runs:
        s = r.series
        if s is None or s.t.size == 0:
            out.append(_not_applicable(r.name, "the run's samples are not loaded"))
            continue
        out.append(conformity_run(r.name, s.t, s.ts, s.rs, latitude_deg, unit))
    return ImoConformity(
        latitude_deg=float(latitude_deg),
        sec_latitude=sec,
        unit=unit,
        limit_settle_point_error=SETTLE_POINT_ERROR_DEG * sec * k,
        limit_rms=RMS_DEG * sec * k,
        limit_repeatability=REPEATABILITY_DEG * sec * k,
        runs=tuple(out),
        repeatability=repeatability(out, latitude_deg, unit),
    )


def summary(c: ImoConformity) -> str:
    """The result in one plain sentence (window, protocol, command line)."""
    from .units import format_number, with_unit

    def v(x: float) -> str:
        return with_unit(format_number(x, 4), c.unit)

    ok = c.applicable
    if not ok:
        reasons = sorted({r.reason or "" for r in c.runs})
        return f"IMO A.424(XI): not applicable: {'; '.join(reasons)}."
    failed = [r.name for r in ok if not r.passed]
    n = len(ok)
    text = f"IMO A.424(XI) 4.1.2–4.1.3 at φ = {c.latitude_deg:g}°: "
    if failed:
        text += f"{len(failed)} of {n} run-ups fail 4.1.2 ({', '.join(failed)})"
    else:
        text += (
            f"{'the' if n == 1 else 'all'} {n} run-up{'s' if n != 1 else ''} meet 4.1.2 "
            f"(settle point error within ±{v(c.limit_settle_point_error)}, RMS below {v(c.limit_rms)})"
        )
    rep = c.repeatability
    if rep is None:
        text += "; repeatability (4.1.3) not assessed: it needs two applicable run-ups"
    else:
        verb = "meets" if rep.passed else "fails"
        text += f"; the repeatability {verb} 4.1.3 (range {v(rep.range)}, limit {v(c.limit_repeatability)})"
    skipped = len(c.runs) - n
    if skipped:
        text += f"; {skipped} run{'s' if skipped != 1 else ''} not applicable"
    return text + ". " + ("Conforms." if c.passed else "Does not conform.")


def text_lines(c: ImoConformity) -> list[str]:
    """The command line's block: the limits, one line per run, the repeatability, the sentence."""
    from .units import format_number, with_unit

    def v(x: float | None) -> str:
        return with_unit(format_number(x, 4), c.unit)

    head = f"IMO A.424(XI) 4.1.2–4.1.3 at φ = {c.latitude_deg:g}°"
    if abs(c.latitude_deg) > MAX_LATITUDE:
        out = [head + f": beyond ±{MAX_LATITUDE:g}°, no limits"]
    else:
        out = [
            head + f" (sec φ = {format_number(c.sec_latitude, 5)}): "
            f"limits |settle point error| ≤ {v(c.limit_settle_point_error)}, RMS < {v(c.limit_rms)}, "
            f"repeatability ≤ {v(c.limit_repeatability)}"
        ]
    for r in c.runs:
        if not r.applicable:
            out.append(f"  {r.name}: not applicable: {r.reason}")
            continue
        verdict = "pass" if r.passed else "FAIL"
        out.append(f"  {r.name}: settle point error {v(r.settle_point_error)}, RMS {v(r.rms)}: {verdict}")
    rep = c.repeatability
    if rep is not None:
        verdict = "pass" if rep.passed else "FAIL"
        out.append(f"  repeatability: range {v(rep.range)} over {len(rep.runs)} run-ups: {verdict}")
    out.append(summary(c))
    return out


__all__ = [
    "INTERVAL_S",
    "MAX_LATITUDE",
    "READINGS",
    "SPAN_S",
    "STANDARD",
    "ImoConformity",
    "ImoRun",
    "Repeatability",
    "conformity",
    "conformity_run",
    "reading_indices",
    "repeatability",
    "secant",
    "summary",
    "text_lines",
]
