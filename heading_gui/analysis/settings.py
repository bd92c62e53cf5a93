"""Norms and analysis settings: validated, frozen, serialisable, with a reproducible digest."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

from .kfactor import check_model, check_probability
from .units import PER_DEGREE, check_unit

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
    "risk-guarded": "GOOD or BAD only when the verdict's risk is at most 1 − P, else UNDECIDED",
}
MAX_LATITUDE = 85.0  # sec(phi) explodes towards the pole; no gyrocompass norm is given beyond this


class SettingsError(ValueError):
    """An invalid norm or setting; the message says which and why."""

    def __init__(self, field_name: str, problem: str) -> None:
        self.field = field_name
        self.problem = problem
        super().__init__(f"{field_name}: {problem}")


def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SettingsError(name, f"must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise SettingsError(name, f"must be a finite number > 0, got {value}")
    return v


@dataclass(frozen=True)
class Norms:
    """Standard-deviation norms, in the settings' unit.

    sigma_ref is the RS's known standard deviation used for sigma_TS (default: its norm, the paper's
    assumption (c) that sigma_ref,max is close to the true sigma_ref).
    """

    sigma_max: float
    sigma_ref_max: float
    sigma_ref: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma_max", _positive("sigma_max", self.sigma_max))
        object.__setattr__(self, "sigma_ref_max", _positive("sigma_ref_max", self.sigma_ref_max))
        if self.sigma_ref is not None:
            object.__setattr__(self, "sigma_ref", _positive("sigma_ref", self.sigma_ref))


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

    def __post_init__(self) -> None:
        if not isinstance(self.norms, Norms):
            raise SettingsError("norms", "must be a Norms instance")
        m = _positive("m", self.m)
        if m > 1.0:
            raise SettingsError("m", f"the dead-zone coefficient M must lie in (0, 1], got {self.m}")
        object.__setattr__(self, "m", m)
        try:
            object.__setattr__(self, "p", check_probability(self.p))
        except (TypeError, ValueError):
            raise SettingsError(
                "p", f"the confidence probability P must lie in (0, 1), got {self.p}"
            ) from None
        for name in ("ts_model", "rs_model"):
            try:
                check_model(getattr(self, name))
            except ValueError as e:
                raise SettingsError(name, str(e)) from None
        variant = str(self.variant).upper()
        if variant not in VARIANTS:
            raise SettingsError("variant", f"must be A, B or C, got {self.variant!r}")
        object.__setattr__(self, "variant", variant)
        try:
            check_unit(self.units)
        except ValueError as e:
            raise SettingsError("units", str(e)) from None
        trim = float(self.trim_start)
        if not math.isfinite(trim) or trim < 0:
            raise SettingsError("trim_start", f"must be a number of seconds >= 0, got {self.trim_start}")
        object.__setattr__(self, "trim_start", trim)
        if self.detrend not in DETRENDS:
            raise SettingsError("detrend", f"must be one of {', '.join(DETRENDS)}, got {self.detrend!r}")
        if self.latitude is not None:
            lat = float(self.latitude)
            if not math.isfinite(lat) or abs(lat) > 90:
                raise SettingsError("latitude", f"must lie in [-90, 90] degrees, got {self.latitude}")
            object.__setattr__(self, "latitude", lat)
        if self.secant_norms:
            if self.latitude is None:
                raise SettingsError("latitude", "norms given as X·sec(phi) need the trial's latitude")
            if abs(self.latitude) > MAX_LATITUDE:
                raise SettingsError(
                    "latitude",
                    f"sec(phi) norms are not defined beyond ±{MAX_LATITUDE:g}°, got {self.latitude}",
                )
        if self.decision_rule not in DECISION_RULES:
            raise SettingsError(
                "decision_rule", f"must be one of {', '.join(DECISION_RULES)}, got {self.decision_rule!r}"
            )
        if not isinstance(self.risk, bool):
            raise SettingsError("risk", f"must be true or false, got {self.risk!r}")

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

    def with_changes(self, **changes: Any) -> Settings:
        """A copy with some settings (or norms: sigma_max, sigma_ref_max, sigma_ref) changed."""
        norm_keys = {"sigma_max", "sigma_ref_max", "sigma_ref"}
        norms = replace(self.norms, **{k: changes.pop(k) for k in list(changes) if k in norm_keys})
        return replace(self, norms=norms, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("extra")
        eff = self.effective()
        d["effective_norms"] = asdict(eff)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Settings:
        """Inverse of to_dict; unknown keys are an error so a typo in a project is never ignored."""
        if not isinstance(d, dict):
            raise SettingsError("settings", "must be a JSON object")
        d = dict(d)
        d.pop("effective_norms", None)
        norms = d.pop("norms", None)
        if not isinstance(norms, dict):
            raise SettingsError("norms", "missing or not an object with sigma_max and sigma_ref_max")
        unknown = set(norms) - {"sigma_max", "sigma_ref_max", "sigma_ref"}
        if unknown:
            raise SettingsError("norms", f"unknown keys: {', '.join(sorted(unknown))}")
        for key in ("sigma_max", "sigma_ref_max"):
            if key not in norms:
                raise SettingsError(f"norms.{key}", "missing")
        allowed = {f for f in cls.__dataclass_fields__ if f not in ("norms", "extra")}
        unknown = set(d) - allowed
        if unknown:
            raise SettingsError("settings", f"unknown keys: {', '.join(sorted(unknown))}")
        return cls(norms=Norms(**norms), **d)

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of the settings: printed on the protocol for reproduction."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(blob.encode()).hexdigest()
