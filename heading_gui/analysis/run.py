"""The analysis input: one trial run of synchronous TS/RS heading samples."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

#: How the pairs were made (io.pairing): the same time stamps, one sensor linearly interpolated onto
#: the other's epochs, or the nearest sample of the other sensor taken as it is.
PairingMethod = Literal["identical", "interpolate", "nearest"]


@dataclass(frozen=True, eq=False)
class Pairing:
    """How a run's pairs were made, per pair: what the analysis needs to bound the pairing's effect
    on D̃x (``method.pairing_effect``).

    Linear interpolation at a fraction f between two samples multiplies the variance of that
    sensor's *uncorrelated* error by g = (1 − f)² + f² (0.5 at f = ½) and leaves smooth errors and
    the ship's motion almost untouched: D̃x can be low by up to (1 − ḡ)·σ² of the interpolated
    sensor. ``g`` holds each pair's factor (None: 1 for every pair, nothing interpolated);
    ``offset`` each pair's distance in seconds to the other sensor's nearest sample (None: 0);
    ``motion`` (nearest pairing) the heading change over that offset, in degrees, from the other
    sensor's heading rate: what taking a sample that far off adds to x."""

    method: PairingMethod
    epochs: Literal["ts", "rs"]  # whose time stamps the pairs keep
    #: the sensor whose values were interpolated (or taken nearest) onto those epochs; None: identical
    other: Literal["ts", "rs"] | None = None
    g: np.ndarray | None = None
    offset: np.ndarray | None = None
    motion: np.ndarray | None = None

    def arrays(self) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        return self.g, self.offset, self.motion

    def take(self, sel: Any) -> Pairing:
        """The pairs selected by ``sel`` (a slice or a boolean mask of the run's samples)."""
        g, off, mo = (None if a is None else a[sel] for a in self.arrays())
        return Pairing(self.method, self.epochs, self.other, g, off, mo)


@dataclass(frozen=True, eq=False)
class Run:
    """Synchronous samples (t_i, phi_i, phi_ref_i) of one trial run.

    ``t`` is in seconds (any origin; ``t_epoch0`` is the POSIX time of t == 0 when known, so the
    window can show time of day). ``ts`` and ``rs`` are headings in degrees. ``source`` carries
    provenance (files, hashes, import report, alignment) as plain JSON-able data; the analysis
    copies it to the result untouched.
    """

    name: str
    t: np.ndarray
    ts: np.ndarray
    rs: np.ndarray
    t_epoch0: float | None = None
    #: Intervals (start, end) in seconds from the run's first sample that the user excluded.
    excluded: tuple[tuple[float, float], ...] = ()
    source: dict[str, Any] = field(default_factory=dict)
    #: How the pairs were made (None: samples given as pairs, e.g. by a simulation or a test).
    pairing: Pairing | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        ts = np.asarray(self.ts, dtype=np.float64)
        rs = np.asarray(self.rs, dtype=np.float64)
        if not (t.ndim == ts.ndim == rs.ndim == 1) or not (t.size == ts.size == rs.size):
            raise ValueError(
                f"run {self.name!r}: t, ts and rs must be 1-D arrays of equal length "
                f"(got {t.shape}, {ts.shape}, {rs.shape})"
            )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "ts", ts)
        object.__setattr__(self, "rs", rs)
        excluded = tuple((float(a), float(b)) for a, b in self.excluded)
        for a, b in excluded:
            if not (a < b) or not (np.isfinite(a) and np.isfinite(b)):
                raise ValueError(f"run {self.name!r}: excluded interval ({a}, {b}) must have start < end")
        object.__setattr__(self, "excluded", excluded)
        if self.pairing is not None:
            for a in self.pairing.arrays():
                if a is not None and a.shape != t.shape:
                    raise ValueError(
                        f"run {self.name!r}: the pairing's per-pair arrays must have one value per sample "
                        f"(got {a.shape} for {t.shape})"
                    )

    @property
    def n_raw(self) -> int:
        return int(self.t.size)
