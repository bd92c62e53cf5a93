"""The analysis input: one trial run of synchronous TS/RS heading samples."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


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

    @property
    def n_raw(self) -> int:
        return int(self.t.size)
