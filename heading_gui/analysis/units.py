"""Angle units. Headings are read in degrees; results are reported in the unit the user picks."""

from __future__ import annotations

import math
import re
from typing import Literal

import numpy as np

Unit = Literal["deg", "arcmin", "arcsec", "mrad"]

#: How many of each unit make one degree.
PER_DEGREE: dict[str, float] = {
    "deg": 1.0,
    "arcmin": 60.0,
    "arcsec": 3600.0,
    "mrad": 1000.0 * math.pi / 180.0,
}

SYMBOL: dict[str, str] = {"deg": "°", "arcmin": "′", "arcsec": "″", "mrad": "mrad"}


def check_unit(unit: str) -> str:
    if unit not in PER_DEGREE:
        raise ValueError(f"unknown unit {unit!r}: choose one of {', '.join(PER_DEGREE)}")
    return unit


def convert_norm(value: float, from_unit: str, to_unit: str) -> float:
    """A norm (a standard deviation) expressed in another unit: 0.1° is 6′, never 0.1′.

    To 10 significant digits, the number the window's norm field shows after a change of unit
    (6, not the product's 6.000000000000001): the window, the command line's --units and a project
    whose norms are stored in another unit then hold the same number, and the settings the same
    SHA-256. 10 digits are far below any norm's own precision (a relative 5e-11)."""
    if from_unit == to_unit:
        return float(value)
    factor = PER_DEGREE[to_unit] / PER_DEGREE[from_unit]
    return float(f"{value * factor:.10g}")


def wrap180(x: np.ndarray | float) -> np.ndarray:
    """Wrap angles in degrees into [-180, 180).

    x - 360·floor((x + 180)/360), then one correction step: for x just below 180 the sum x + 180
    can round up to 360 and the formula alone would give -180 - ε.
    """
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(invalid="ignore"):  # inf gives NaN, as it should; the caller counts it
        r = x - 360.0 * np.floor((x + 180.0) / 360.0)
    r = np.where(r >= 180.0, r - 360.0, r)
    return np.where(r < -180.0, r + 360.0, r)


def wrap360(x: np.ndarray | float) -> np.ndarray:
    """Headings into [0, 360): np.mod alone gives 360.0 for tiny negative inputs, and -0.0."""
    r = np.mod(np.asarray(x, dtype=np.float64), 360.0) + 0.0  # + 0.0 turns -0.0 into 0.0
    return np.where(r >= 360.0, 0.0, r)


def heading_difference(ts: np.ndarray, rs: np.ndarray) -> np.ndarray:
    """x_i = phi_i - phi_ref,i wrapped into [-180, 180): 359.9 vs 0.1 gives -0.2, never 359.8.

    Only the differences outside [-180, 180) are wrapped (for headings in [0, 360) that is the
    pairs on either side of north, a small minority): one full-size array and two comparisons,
    instead of the floor formula's extra array and five passes over millions of samples.
    """
    d = np.subtract(ts, rs, dtype=np.float64)
    out = np.greater_equal(d, 180.0)
    out |= np.less(d, -180.0)
    if out.any():
        d[out] = wrap180(d[out])
    return d


def unwrap_deg(heading: np.ndarray) -> np.ndarray:
    """Unwrap a heading series in degrees (steps beyond ±180° are taken as wraps).

    Same result as np.unwrap(period=360) for headings sampled fast enough to turn less than 180°
    per step, but several times faster: wraps are rare, so the correction is built from the few
    jump positions with one cumulative sum instead of np.unwrap's per-element modulo.
    """
    h = np.asarray(heading, dtype=np.float64)
    if h.size < 2:
        return h.copy()
    jumps = _jumps(h)
    if jumps.size == 0:
        return h.copy()
    d = h[jumps + 1] - h[jumps]  # np.diff(h) at the jumps
    corr = np.zeros(h.size)
    corr[jumps + 1] = -360.0 * np.round(d / 360.0)
    np.cumsum(corr, out=corr)
    corr += h
    return corr


def unwrap_at(heading: np.ndarray, index: np.ndarray, jumps: np.ndarray | None = None) -> np.ndarray:
    """``unwrap_deg(heading)[index]``, the same numbers, without the full-size unwrapped series.

    ``jumps``: ``wrap_jumps(heading)`` when the caller has it. The correction at i is the sum of
    the whole turns at the jumps before i (sums of multiples of 360, exact in floating point), added
    to the heading as unwrap_deg adds it."""
    h = np.asarray(heading, dtype=np.float64)
    index = np.asarray(index, dtype=np.intp)
    j = wrap_jumps(h) if jumps is None else jumps
    values = h[index]
    if j.size == 0:
        return values
    turns = np.concatenate(([0.0], np.cumsum(-360.0 * np.round((h[j + 1] - h[j]) / 360.0))))
    corr = turns[np.searchsorted(j + 1, index, side="right")]
    corr += values
    return corr


def wrap_jumps(heading: np.ndarray) -> np.ndarray:
    """Indices i where the heading steps by more than 180° from i to i + 1 (where unwrap_deg adds
    whole turns from i + 1 on)."""
    h = np.asarray(heading, dtype=np.float64)
    return _jumps(h) if h.size >= 2 else np.zeros(0, dtype=np.intp)


_BLOCK = 1 << 16  # samples per block of a scan: the temporaries stay in cache, none is full-size


def _jumps(h: np.ndarray) -> np.ndarray:
    """Indices i where |h[i+1] - h[i]| > 180, by blocks: no full-size difference array (on a
    12 h run each such array is 35 MB of fresh memory for the kernel to fault in and zero)."""
    n = h.size
    found = []
    for i in range(0, n - 1, _BLOCK):
        d = h[i + 1 : i + _BLOCK + 1] - h[i : min(i + _BLOCK, n - 1)]
        j = np.flatnonzero((d > 180.0) | (d < -180.0))  # |d| > 180, NaN never
        if j.size:
            found.append(j + i)
    return np.concatenate(found) if found else np.zeros(0, dtype=np.intp)


def with_unit(text: str, unit: str, power: int = 1) -> str:
    """'0.1' + unit: no space before °, ′, ″ (as written for angles), a space before mrad."""
    sym = SYMBOL[unit] + ("²" if power == 2 else "")
    return f"{text} {sym}" if unit == "mrad" else f"{text}{sym}"


def unit_label(unit: str, power: int = 1) -> str:
    """The unit as a column-header suffix, e.g. '°²' or 'mrad²'."""
    return SYMBOL[unit] + ("²" if power == 2 else "")


#: The one thousands separator of every number the application writes for people (window, plots,
#: protocol, command line): U+202F NARROW NO-BREAK SPACE, the thin space SI recommends, which
#: never breaks a number across lines. Files for programs (CSV, TSV, JSON, xlsx) carry no separator.
THOUSANDS_SEP = "\u202f"


def printable(text: str) -> str:
    """Text that UTF-8 can hold: a file name that is not valid UTF-8 reaches us with its bytes as lone
    surrogates (os.fsdecode); they are written as \\xNN, so the name stays recognisable and the
    writer does not fail."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    return text


def run_name_of(path: str) -> str:
    """A run's default name: its file's stem, printable (see printable)."""
    from pathlib import Path

    return printable(Path(path).stem)


def group_digits(n: int) -> str:
    """An integer with thousands separators: 4320000 -> '4 320 000' (minus as U+2212)."""
    text = f"{int(n):,}".replace(",", THOUSANDS_SEP)
    return text.replace("-", "\u2212")


# A hyphen-minus that starts a number (not one inside a date, a serial number, a name or a range:
# "2024-05-01", "GX1-0042", "HEHDT-INHDT", "100-110 s"), or that of an exponent ("1.9e-05").
_NEGATIVE = re.compile(r"(?<![\w.\-])-(?=\.?\d)|(?<=\de)-(?=\d)")


def minus_signs(text: str) -> str:
    """Human-readable text with the minus sign U+2212 in its negative numbers: "c = -0.049" ->
    "c = −0.049", "1.9e-05" -> "1.9e−05". Machine outputs (CSV, JSON values) keep ASCII '-'."""
    return _NEGATIVE.sub("\u2212", text)


def plural(n: int, word: str, words: str | None = None) -> str:
    """ "1 epoch", "3 599 epochs": the count grouped, the noun in the number the count asks for."""
    return f"{group_digits(n)} {word if n == 1 else (words or word + 's')}"


def fmt_count(v: float) -> str:
    """A count: grouped digits. A fractional count (an allowance n·(1 − P)) gets 4 significant
    digits, at least one decimal, and more (up to 6) if it would otherwise look whole: 80.96, never
    '81.0', which a count of 81 would seem to equal; 0.08, never '0.1'."""
    v = float(v)
    if not math.isfinite(v):
        return "—"
    if v.is_integer():
        return group_digits(int(v))
    decimals = max(1, 4 - len(str(int(abs(v)))))
    while decimals < 6 and round(v, decimals).is_integer():
        decimals += 1
    text = f"{v:,.{decimals}f}".rstrip("0")
    text += "0" if text.endswith(".") else ""
    return text.replace(",", THOUSANDS_SEP).replace("-", "\u2212")


def format_dof(v: float | None) -> str:
    """Degrees of freedom (ν_eff, an effective sample size) for people, the one format everywhere:
    3 significant digits ('1.77', '52.4', '860'), whole and grouped from 1000 ('4 320')."""
    if v is None or not math.isfinite(float(v)):
        return format_number(v)
    v = float(v)
    return group_digits(round(v)) if abs(v) >= 1000 else format_number(v, 3)


def format_number(v: float | None, digits: int = 4) -> str:
    """A result number for people: `digits` significant digits, U+2212 minus, ∞ and — for the rest.

    The one format of the results table (window and command line) and of the window's other
    numbers; counts go through group_digits / fmt_count instead.
    """
    if v is None:
        return "—"
    v = float(v)
    if not math.isfinite(v):
        return "∞" if v > 0 else ("−∞" if v < 0 else "—")
    if v == 0:
        return "0"
    return f"{v:.{digits}g}".replace("-", "\u2212")
