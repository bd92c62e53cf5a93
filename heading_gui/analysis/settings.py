"""Norms and analysis settings: validated, frozen, serialisable, with a reproducible digest."""

from __future__ import annotations

import hashlib
import json
import math
import numbers
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import numpy as np

from .kfactor import MODELS
from .units import PER_DEGREE, convert_norm

Variant = Literal["A", "B", "C"]
Detrend = Literal["none", "poly1", "poly2", "poly3", "exp"]
DETRENDS: tuple[str, ...] = ("none", "poly1", "poly2", "poly3", "exp")
VARIANTS: dict[str, str] = {
    "A": "no systematic error: deviations are taken about zero (a = 0)",
    "B": "constant bias over the whole trial: deviations about the pooled mean of all runs (a = const)",
    "C": "bias may change from run to run: deviations about each run's own mean (a in [a_low, a_up])",
}
DECISION_RULES: dict[str, str] = {
    "paper": "the paper's criteria (5) and (6) alone",
    "risk-guarded": "GOOD or BAD only when the verdict's risk is at most the acceptable risk, else UNDECIDED",
}
#: The acceptable decision risk (settings.risk_limit) by default, and its largest value: above one
#: half a verdict would be more likely wrong than right.
RISK_LIMIT_DEFAULT = 0.05
RISK_LIMIT_MAX = 0.5
MAX_LATITUDE = 85.0  # sec(phi) explodes towards the pole; no gyrocompass norm is given beyond this
#: Every standard deviation (the norms and the known sigma_ref) lies in [SIGMA_MIN, SIGMA_LIMIT)
#: in the settings' unit: far beyond any heading sensor either way, far from the squares'
#: overflow (1e154) and underflow, where the criteria's limits and K's solver break down.
SIGMA_MIN = 1e-6
SIGMA_LIMIT = 1e6
#: sigma_max / sigma_ref_max lies in [1/NORM_RATIO_LIMIT, NORM_RATIO_LIMIT], and M >= M_MIN: the
#: N*U band factor's closed-form tail cancels as the uniform's width goes to zero against the
#: normal's (or the reverse), and fails beyond a ratio of about 1e12 (band ** uses M·sigma_ref_max).
#: Within these limits the ratio stays within 1e-9 .. 1.2e7 (with sec 85°), where K is accurate.
NORM_RATIO_LIMIT = 1e6
M_MIN = 1e-3
#: The largest confidence probability. K(P) takes the two-sided normal quantile at (1 + P)/2, and
#: 0.5 + 0.5·P carries 1 - P only to the float spacing near 1 (1.1e-16): K's relative error is
#: about 1e-16 / (1 - P), 3e-9 at this limit, 2e-6 at 1 - 1e-12, and K is infinite at
#: 1 - 1.1e-16 (where the N*U solver fails). 1 - 1e-9 keeps every composition's K finite and
#: accurate to 8 digits.
P_MAX = 1.0 - 1e-9


class SettingsError(ValueError):
    """An invalid norm or setting; the message says which and why."""

    def __init__(self, field_name: str, problem: str) -> None:
        self.field = field_name
        self.problem = problem
        super().__init__(f"{field_name}: {problem}")


def describe(value: Any) -> str:
    """A value as an error message shows it: short, whatever its size or depth."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, int) and value.bit_length() > 64:
        # str() of an int beyond 4300 digits raises; the bit length gives the size at no cost.
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return repr(value) if len(value) <= 40 else f"{value[:37]!r}… ({len(value)} characters)"
    kind = {dict: "an object", list: "a list", tuple: "a list"}.get(type(value))
    if kind is not None:
        return f"{kind} of {len(value)} items"
    return f"a {type(value).__name__}"


def describe_keys(keys: Any) -> str:
    """Unknown keys for a message: a few, each cut short (a project may hold a megabyte-long key)."""
    names = sorted(str(k) for k in keys)
    shown = [repr(k)[1:-1] if len(k) <= 40 else repr(k[:37])[1:-1] + "…" for k in names[:5]]
    return ", ".join(shown) + (f" and {len(names) - 5} more" if len(names) > 5 else "")


def finite_number(name: str, value: Any) -> float:
    """A finite float from a JSON or Python number; never from a bool or a string."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SettingsError(name, f"must be a number, got {describe(value)}")
    try:
        v = float(value)
    except OverflowError:
        raise SettingsError(name, f"must be a number of ordinary size, got {describe(value)}") from None
    if not math.isfinite(v):
        raise SettingsError(name, f"must be a finite number, got {v}")
    return v


def _flag(name: str, value: Any) -> bool:
    """true or false; a string ("false") or a number is never read as a boolean."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise SettingsError(name, f"must be true or false, got {describe(value)}")


def _choice(name: str, value: Any, allowed: tuple[str, ...] | list[str], *, upper: bool = False) -> str:
    v = value.upper() if upper and isinstance(value, str) else value
    if not isinstance(v, str) or v not in allowed:
        raise SettingsError(name, f"must be one of {', '.join(allowed)}, got {describe(value)}")
    return v


def _sigma(name: str, value: Any) -> float:
    v = finite_number(name, value)
    if not SIGMA_MIN <= v < SIGMA_LIMIT:
        raise SettingsError(
            name,
            f"must be a standard deviation >= {SIGMA_MIN:g} and < {SIGMA_LIMIT:g} (in the unit), got {v:g}",
        )
    return v


@dataclass(frozen=True)
class Norms:
    """Standard-deviation norms, in the settings' unit (``Settings.units``: a project, a preset and
    the JSON state it with the norms, as ``norms.unit``; ``Settings.in_units`` converts them).

    sigma_ref is the RS's known standard deviation used for sigma_TS (default: its norm, the paper's
    assumption (c) that sigma_ref,max is close to the true sigma_ref).
    """

    sigma_max: float
    sigma_ref_max: float
    sigma_ref: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma_max", _sigma("sigma_max", self.sigma_max))
        object.__setattr__(self, "sigma_ref_max", _sigma("sigma_ref_max", self.sigma_ref_max))
        if self.sigma_ref is not None:
            object.__setattr__(self, "sigma_ref", _sigma("sigma_ref", self.sigma_ref))
        ratio = self.sigma_max / self.sigma_ref_max
        if not 1.0 / NORM_RATIO_LIMIT <= ratio <= NORM_RATIO_LIMIT:
            raise SettingsError(
                "sigma_ref_max",
                f"σ_max / σ_ref,max = {ratio:.3g}: the two norms must lie within a factor "
                f"{NORM_RATIO_LIMIT:g} of each other",
            )


@dataclass(frozen=True)
class EffectiveNorms:
    """The norms as the criteria use them, after the X·sec(phi) scaling of the TS norm."""

    sigma_max: float
    sigma_ref_max: float
    sigma_ref: float
    secant: float  # the factor applied to sigma_max (1.0 when no scaling)


@dataclass(frozen=True)
class Settings:
    norms: Norms
    m: float = 1.0
    p: float = 0.997
    ts_model: str = "normal"
    rs_model: str = "normal"
    variant: str = "C"
    units: str = "deg"
    trim_start: float = 0.0  # seconds dropped after each run's first sample (thermal stabilization)
    detrend: str = "none"
    latitude: float | None = None  # degrees, for norms given as X·sec(phi)
    secant_norms: bool = False  # sigma_max is X and the TS norm is X·sec(latitude)
    diagnostics: bool = True
    extra: dict[str, Any] = field(default_factory=dict, compare=False)
    risk: bool = True  # the decision risk of each verdict (risk.py): reported, never changes it
    decision_rule: str = "paper"  # or "risk-guarded" (ISO/IEC 17025 7.8.6: the rule is stated)
    # the acceptable decision risk: the risk-guarded rule and the "uncertain verdict" warnings
    # compare a verdict's risk with it (issue 24); P keeps only the paper's roles
    risk_limit: float = RISK_LIMIT_DEFAULT
    # IMO A.424(XI) 4.1.2–4.1.3 conformity of a gyrocompass (analysis/imo.py); needs the latitude
    imo_a424: bool = False

    def __post_init__(self) -> None:
        # The one place where the ranges are enforced: the window, the CLI and the project file
        # all build a Settings, so none of them can let a bool pass as a number, a string as a
        # bool, or a number that overflows the criteria.
        if not isinstance(self.norms, Norms):
            raise SettingsError("norms", "must be a Norms instance")
        m = finite_number("m", self.m)
        if not 0 < m <= 1.0:
            raise SettingsError("m", f"the dead-zone coefficient M must lie in (0, 1], got {m:g}")
        if m < M_MIN:
            raise SettingsError(
                "m", f"the dead-zone coefficient M must lie in (0, 1] and be at least {M_MIN:g}, got {m:g}"
            )
        object.__setattr__(self, "m", m)
        p = finite_number("p", self.p)
        if not 0 < p < 1:
            raise SettingsError("p", f"the confidence probability P must lie in (0, 1), got {p!r}")
        if p > P_MAX:
            raise SettingsError(
                "p",
                f"the confidence probability P must lie in (0, 1) and be at most {P_MAX!r} (1 − 1e-9): "
                f"closer to 1 the band factor K(P) is not computable in double precision; got {p!r}",
            )
        object.__setattr__(self, "p", p)
        for name in ("ts_model", "rs_model"):
            _choice(name, getattr(self, name), MODELS)
        object.__setattr__(self, "variant", _choice("variant", self.variant, tuple(VARIANTS), upper=True))
        _choice("units", self.units, tuple(PER_DEGREE))
        trim = finite_number("trim_start", self.trim_start)
        if trim < 0:
            raise SettingsError("trim_start", f"must be a number of seconds >= 0, got {trim:g}")
        object.__setattr__(self, "trim_start", trim)
        _choice("detrend", self.detrend, DETRENDS)
        if self.latitude is not None:
            lat = finite_number("latitude", self.latitude)
            if abs(lat) > 90:
                raise SettingsError("latitude", f"must lie in [-90, 90] degrees, got {lat:g}")
            object.__setattr__(self, "latitude", lat)
        object.__setattr__(self, "secant_norms", _flag("secant_norms", self.secant_norms))
        object.__setattr__(self, "diagnostics", _flag("diagnostics", self.diagnostics))
        if self.secant_norms:
            if self.latitude is None:
                raise SettingsError("latitude", "norms given as X·sec(phi) need the trial's latitude")
            if abs(self.latitude) > MAX_LATITUDE:
                raise SettingsError(
                    "latitude",
                    f"sec(phi) norms are not defined beyond ±{MAX_LATITUDE:g}°, got {self.latitude}",
                )
        _choice("decision_rule", self.decision_rule, tuple(DECISION_RULES))
        if not isinstance(self.risk, bool):
            raise SettingsError("risk", f"must be true or false, got {describe(self.risk)}")
        limit = finite_number("risk_limit", self.risk_limit)
        if not 0 < limit <= RISK_LIMIT_MAX:
            raise SettingsError(
                "risk_limit",
                f"the acceptable decision risk must lie in (0, {RISK_LIMIT_MAX:g}], got {limit!r}",
            )
        object.__setattr__(self, "risk_limit", limit)
        object.__setattr__(self, "imo_a424", _flag("imo_a424", self.imo_a424))
        if self.imo_a424 and self.latitude is None:
            raise SettingsError("latitude", "the IMO A.424(XI) limits (× sec φ) need the trial's latitude")

    @property
    def per_degree(self) -> float:
        return PER_DEGREE[self.units]

    def effective(self) -> EffectiveNorms:
        secant = 1.0 / math.cos(math.radians(self.latitude)) if self.secant_norms else 1.0
        n = self.norms
        return EffectiveNorms(
            sigma_max=n.sigma_max * secant,
            sigma_ref_max=n.sigma_ref_max,
            sigma_ref=n.sigma_ref if n.sigma_ref is not None else n.sigma_ref_max,
            secant=secant,
        )

    def in_units(self, unit: str) -> Settings:
        """The same settings with the norms expressed in ``unit``: 0.1° becomes 6′, never 0.1′.

        As the window converts its norm fields when its unit changes (``units.convert_norm``), so
        the verdicts stay: the same physical norms. The latitude stays in degrees."""
        unit = _choice("units", unit, tuple(PER_DEGREE))
        if unit == self.units:
            return self
        n = self.norms

        def conv(v: float | None) -> float | None:
            return None if v is None else convert_norm(v, self.units, unit)

        try:
            norms = Norms(conv(n.sigma_max), conv(n.sigma_ref_max), conv(n.sigma_ref))
        except SettingsError as e:
            raise SettingsError(e.field, f"{e.problem} (converted from {self.units} to {unit})") from None
        return replace(self, norms=norms, units=unit)

    def with_changes(self, **changes: Any) -> Settings:
        """A copy with some settings (or norms: sigma_max, sigma_ref_max, sigma_ref) changed."""
        norm_keys = {"sigma_max", "sigma_ref_max", "sigma_ref"}
        norms = replace(self.norms, **{k: changes.pop(k) for k in list(changes) if k in norm_keys})
        return replace(self, norms=norms, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The settings as the JSON, the project and the table write them; the norms (as given and
        as the criteria use them) each state their unit, ``unit`` (always ``units``)."""
        d = asdict(self)
        d.pop("extra")
        d["norms"]["unit"] = self.units
        eff = self.effective()
        d["effective_norms"] = {**asdict(eff), "unit": self.units}
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Settings:
        """Inverse of to_dict; unknown keys are an error so a typo in a project is never ignored.

        The norms are read in their own ``norms.unit`` and expressed in ``units`` (converted as the
        window converts them when they differ); without ``norms.unit`` (the files written before
        the norms stated it) they are in ``units``, as they always were."""
        if not isinstance(d, dict):
            raise SettingsError("settings", "must be a JSON object")
        d = dict(d)
        d.pop("effective_norms", None)
        norms = d.pop("norms", None)
        if not isinstance(norms, dict):
            raise SettingsError("norms", "missing or not an object with sigma_max and sigma_ref_max")
        unknown = set(norms) - {"sigma_max", "sigma_ref_max", "sigma_ref", "unit"}
        if unknown:
            raise SettingsError("norms", f"unknown keys: {describe_keys(unknown)}")
        norms = dict(norms)
        norm_unit = norms.pop("unit", None)
        if norm_unit is not None:
            _choice("norms.unit", norm_unit, tuple(PER_DEGREE))
        for key in ("sigma_max", "sigma_ref_max"):
            if key not in norms:
                raise SettingsError(f"norms.{key}", "missing")
        allowed = {f for f in cls.__dataclass_fields__ if f not in ("norms", "extra")}
        unknown = set(d) - allowed
        if unknown:
            raise SettingsError("settings", f"unknown keys: {describe_keys(unknown)}")
        try:
            n = Norms(**norms)
        except SettingsError as e:
            raise SettingsError(f"norms.{e.field}", e.problem) from None
        units = d.get("units", "deg")
        if norm_unit is None or norm_unit == units:
            return cls(norms=n, **d)
        stored = cls(norms=n, **{**d, "units": norm_unit})
        try:
            return stored.in_units(units)
        except SettingsError as e:
            raise SettingsError(e.field if e.field == "units" else f"norms.{e.field}", e.problem) from None

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of the settings: printed on the protocol for reproduction.

        Without the norms' ``unit`` keys of to_dict: they repeat ``units``, which the digest holds,
        so the same settings keep the digest they had before the norms stated their unit (every
        settings SHA-256 on an earlier protocol can still be reproduced). For the same reason
        ``risk_limit`` is left out at its default: a project from before it existed loads with the
        default and keeps its digest; any other value is in it. ``imo_a424`` off is left out too."""
        d = self.to_dict()
        del d["norms"]["unit"], d["effective_norms"]["unit"]
        if d["risk_limit"] == RISK_LIMIT_DEFAULT:
            del d["risk_limit"]
        if not d["imo_a424"]:
            del d["imo_a424"]
        blob = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(blob.encode()).hexdigest()
