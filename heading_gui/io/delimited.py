"""Delimited text reader (comma, semicolon or tab separated), plus the column logic shared with Excel.

The first part of this module (column names, cell profiles, column roles, parsing of numbers and
times, row validation and channel assembly) is format-neutral and also used by ``excel.py``, so both
readers recognise columns and reject rows in exactly the same way.

Reading a delimited file: sniff encoding, delimiter, decimal mark, header and column roles on the
first 64 KiB; then one multi-threaded pyarrow pass over a memory map of the file, reading only the
time and heading columns as float64; then vectorised numpy checks. Only when that fast pass fails
(text in a numeric column, bad bytes...) is the file read again as strings and parsed carefully, to
find and count the bad values with their line numbers.
"""

from __future__ import annotations

import codecs
import csv
import datetime as _dt
import functools
import os
import re
from collections import Counter, deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from heading_gui.analysis.units import wrap360
from heading_gui.io.model import (
    HEAD_BYTES,
    PRELUDE_BYTES,
    Channel,
    FileImport,
    HeadingImportError,
    InputStream,
    NotAscii,
    RejectCounter,
    dropped_count,
    only_import_errors,
    read_input,
)
from heading_gui.io.textdecode import (
    BINARY_CONTROL_RATIO,
    TextEncoding,
    control_ratio,
    detect_encoding,
    encoding_switch,
    magic_kind,
)

__all__ = [
    "ColumnProfile",
    "ColumnValues",
    "Roles",
    "assemble",
    "choose_roles",
    "guess_roles",
    "is_heading_name",
    "is_time_name",
    "numbers_from_strings",
    "profile_cells",
    "read_delimited",
    "seconds_time",
    "time_from_strings",
]

# --------------------------------------------------------------------------------------------------
# Column names
# --------------------------------------------------------------------------------------------------

_TIME_WORDS = frozenset(
    "t time sec secs second seconds timestamp datetime utc gmt epoch unix posix tod clock время".split()
)
_TS_WORDS = (
    "ts test tested gyro gyrocompass hdg_ts heading_ts dut sut phi гирокомпас гиро гк испытуемый".split()
)
_RS_WORDS = "rs ref reference hdg_ref heading_ref phi_ref gnss gps эталон эталонный опорный снс".split()
# Words that may make up a heading column's name ("gyro_heading", "hdg_ts", "heading (deg)").
_HEADING_WORDS = frozenset(
    {w for name in _TS_WORDS + _RS_WORDS for w in name.split("_")}
    | set("heading hdg hdt yaw course psi deg degrees true курс".split())
)
_INDEX_WORDS = frozenset("index idx n no nr num number sample samples row rows id count №".split())

_UNITS = re.compile(r"[\[\(\{][^\]\)\}]*[\]\)\}]")


def _norm(name: str) -> str:
    """Lower-case name with units in brackets removed and separators turned into '_'."""
    s = _UNITS.sub(" ", str(name)).strip().lower()
    return re.sub(r"[^\w]+", "_", s).strip("_")


def _tokens(name: str) -> list[str]:
    # "gyro1" and "ref2" are the same kind of column as "gyro" and "ref".
    return [tok.rstrip("0123456789") or tok for tok in _norm(name).split("_") if tok]


def is_time_name(name: str) -> bool:
    """True for names like 't', 'Time [s]', 'UTC', 'date_time', 'Время'."""
    toks = _tokens(name)
    if not toks:
        return False
    if any(tok in _TIME_WORDS for tok in toks):
        return not any(tok in _HEADING_WORDS and tok not in _TIME_WORDS for tok in toks)
    return _norm(name) in ("date_time", "datetime")


def is_heading_name(name: str) -> bool:
    """True when every word of the name is a heading word ('ts', 'hdg_ref', 'Gyro heading (deg)')."""
    toks = _tokens(name)
    return bool(toks) and all(tok in _HEADING_WORDS for tok in toks) and not is_time_name(name)


def _is_index_name(name: str) -> bool:
    n = _norm(name)
    return n == "" or n in _INDEX_WORDS or str(name).strip() in ("#", "№")


def _score(name: str, words: Sequence[str]) -> int:
    """3: the name is one of the words; 2: one of its words is; 1: a long word is inside it."""
    n = _norm(name)
    if n in words or n.rstrip("0123456789") in words:
        return 3
    if any(tok in words for tok in _tokens(name)):
        return 2
    if any(len(w) >= 4 and w in n for w in words):
        return 1
    return 0


def guess_roles(names: list[str]) -> tuple[str | None, str | None]:
    """The most likely (TS, RS) among heading column names; else the first two in order."""
    cands = [n for n in names if not is_time_name(n)] or list(names)
    score = {n: (_score(n, _TS_WORDS), _score(n, _RS_WORDS)) for n in cands}
    # "phi_ref", "gyro_ref": a reference qualifier beats a sensor word.
    ts_c = [n for n in cands if score[n][0] > score[n][1]]
    rs_c = [n for n in cands if score[n][1] >= score[n][0] and score[n][1] > 0]
    ts = max(ts_c, key=lambda n: score[n][0], default=None)
    rs = max(rs_c, key=lambda n: score[n][1], default=None)
    others = [n for n in cands if n not in (ts, rs)]
    if ts is None and others:
        ts = others.pop(0)
    if rs is None and others:
        rs = others.pop(0)
    return ts, rs


# --------------------------------------------------------------------------------------------------
# Cells: what a single value looks like
# --------------------------------------------------------------------------------------------------

# The same set as pyarrow's default null strings, so fast and careful paths agree.
NULL_STRINGS = (
    "",
    "#N/A",
    "#N/A N/A",
    "#NA",
    "-1.#IND",
    "-1.#QNAN",
    "-NaN",
    "-nan",
    "1.#IND",
    "1.#QNAN",
    "N/A",
    "NA",
    "NULL",
    "NaN",
    "n/a",
    "nan",
    "null",
)
_NULL_SET = frozenset(NULL_STRINGS)

_NUM = {
    ".": r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:[iI][nN][fF](?:[iI][nN][iI][tT][yY])?)",
    ",": r"[+-]?(?:\d+(?:,\d*)?|,\d+)(?:[eE][+-]?\d+)?|[+-]?(?:[iI][nN][fF](?:[iI][nN][iI][tT][yY])?)",
}
_NUM_PY = {d: re.compile(rf"(?:{p})\Z", re.ASCII) for d, p in _NUM.items()}
_DATE = r"(?:\d{4}[-/]\d{2}[-/]\d{2}|\d{2}\.\d{2}\.\d{4})"
_CLOCK = r"\d{2}:\d{2}(?::\d{2}(?:[.,]\d+)?)?"
_ZONE = r"(?:\s*(?:Z|UTC|GMT)|\s*[+-]\d{2}(?::?\d{2})?)?"
_DATETIME_PY = re.compile(rf"{_DATE}[T ]\s*{_CLOCK}{_ZONE}\Z", re.ASCII | re.IGNORECASE)
_TOD_PY = re.compile(r"\d{1,2}:\d{2}:\d{2}(?:[.,]\d+)?\Z", re.ASCII)
_DECIMAL_COMMA_PY = re.compile(r"[+-]?\d+,\d+\Z", re.ASCII)
_DECIMAL_DOT_PY = re.compile(r"[+-]?\d*\.\d+\Z", re.ASCII)

_DATE_ONLY_PY = re.compile(rf"{_DATE}\Z", re.ASCII)
_EPOCH_MIN, _EPOCH_MAX = 946684800.0, 4102444800.0  # 2000-01-01 .. 2100-01-01: POSIX seconds

CellKind = Literal["empty", "number", "datetime", "date", "tod", "text"]


def string_kind(s: str, decimal: str) -> CellKind:
    """Kind of one text cell (already stripped)."""
    if s in _NULL_SET:
        return "empty"
    if _NUM_PY[decimal].match(s):
        return "number"
    if _DATETIME_PY.match(s):
        return "datetime"
    if _TOD_PY.match(s):
        return "tod"
    if _DATE_ONLY_PY.match(s):
        return "date"
    return "text"


def parse_number(s: str, decimal: str) -> float | None:
    """A number from text, or None when it is not one (nulls also give None)."""
    if s in _NULL_SET or not _NUM_PY[decimal].match(s):
        return None
    return float(s.replace(",", ".")) if decimal == "," else float(s)


@dataclass
class ColumnProfile:
    """What the first rows of a column look like; decides the column's role."""

    name: str
    counts: Counter[str]
    numbers: list[float]  # the numeric cells, in order
    first_text: tuple[int | None, str] | None  # (line, text) of the first text cell

    @property
    def kind(self) -> CellKind:
        """The majority kind of the non-empty cells ('empty' when there are none)."""
        filled = {k: v for k, v in self.counts.items() if k != "empty" and v}
        if not filled:
            return "empty"
        return max(filled, key=lambda k: (filled[k], k != "text"))  # type: ignore[return-value]

    def in_heading_range(self) -> bool:
        vals = np.asarray(self.numbers, dtype=np.float64)
        vals = vals[np.isfinite(vals)]
        return vals.size > 0 and float(np.mean((vals >= HEADING_MIN) & (vals <= 360))) >= 0.9

    def increasing(self) -> bool:
        """Non-decreasing for at least 95 % of the steps, and actually moving."""
        vals = np.asarray(self.numbers, dtype=np.float64)
        vals = vals[np.isfinite(vals)]
        if vals.size < 2:
            return False
        d = np.diff(vals)
        return bool(np.mean(d >= 0) >= 0.95 and np.count_nonzero(d > 0) >= max(1, d.size // 2))


def profile_cells(
    name: str, cells: Sequence[Any], lines: Sequence[int | None], decimal: str
) -> ColumnProfile:
    """Profile a column from its first cells (str from text files, Python objects from Excel)."""
    counts: Counter[str] = Counter()
    numbers: list[float] = []
    first_text: tuple[int | None, str] | None = None
    for cell, line in zip(cells, lines, strict=False):
        if cell is None:
            kind: str = "empty"
        elif isinstance(cell, str):
            s = cell.strip()
            kind = string_kind(s, decimal)
            if kind == "number":
                numbers.append(float(s.replace(",", ".")) if decimal == "," else float(s))
        elif isinstance(cell, bool):
            kind = "text"
        elif isinstance(cell, int | float):
            kind = "empty" if isinstance(cell, float) and np.isnan(cell) else "number"
            if kind == "number":
                numbers.append(float(cell))
        elif isinstance(cell, _dt.datetime):
            kind = "datetime"
        elif isinstance(cell, _dt.date):
            kind = "date"
        elif isinstance(cell, _dt.time):
            kind = "tod"
        elif isinstance(cell, _dt.timedelta):
            kind = "number"
            numbers.append(cell.total_seconds())
        else:
            kind = "text"
        counts[kind] += 1
        if kind == "text" and first_text is None:
            first_text = (line, str(cell))
    return ColumnProfile(name, counts, numbers, first_text)


# --------------------------------------------------------------------------------------------------
# Column roles
# --------------------------------------------------------------------------------------------------

TimeFormat = Literal["seconds", "datetime", "tod"]


@dataclass
class Roles:
    """Which column is the time, which are headings, and why."""

    time: str
    time_format: TimeFormat
    headings: list[str]
    ignored: list[str]
    time_from: str  # "caller", "name" or "content"
    headings_from: str
    date: str | None = None  # a date column completing a time-of-day column


def _clip(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def _find_column(file: str, names: list[str], wanted: str, what: str) -> str:
    if wanted in names:
        return wanted
    low = {n.strip().lower(): n for n in names}
    hit = low.get(str(wanted).strip().lower())
    if hit is not None:
        return hit
    raise HeadingImportError(file, f"no {what} column named {wanted!r} (columns: {', '.join(names)})")


def _time_format(p: ColumnProfile) -> TimeFormat | None:
    kind = p.kind
    if kind == "number":
        return "seconds"
    if kind == "datetime":
        return "datetime"
    if kind == "tod":
        return "tod"
    return None


def choose_roles(
    file: str,
    names: list[str],
    profiles: dict[str, ColumnProfile],
    *,
    time: str | None = None,
    columns: Sequence[str] | None = None,
    min_headings: int = 2,
) -> Roles:
    """Decide the time and heading columns: the caller's choice, else by name, else by content."""
    listing = ", ".join(names)
    # Time column.
    if time is not None:
        tname = _find_column(file, names, time, "time")
        time_from = "caller"
    else:
        tname = None
        time_from = "name"
        for n in names:
            if is_time_name(n) and _time_format(profiles[n]) is not None:
                tname = n
                break
        if tname is None:
            named = [n for n in names if is_time_name(n) and profiles[n].kind == "text"]
            if named and profiles[named[0]].first_text is not None:
                line, text = profiles[named[0]].first_text  # type: ignore[misc]
                raise HeadingImportError(file, f"text {_clip(text)!r} in time column {named[0]!r}", line)
            time_from = "content"
            for n in names:  # a date-time or time-of-day column anywhere
                if profiles[n].kind in ("datetime", "tod"):
                    tname = n
                    break
            else:
                for n in names:  # else the first numeric column that keeps increasing
                    p = profiles[n]
                    if p.kind == "number" and not is_heading_name(n) and not _is_index_name(n):
                        if p.increasing():
                            tname = n
                            break
        if tname is None:
            raise HeadingImportError(file, f"no time column found (columns: {listing})")
    tprof = profiles[tname]
    tfmt = _time_format(tprof)
    if tfmt is None:
        if tprof.kind == "empty":
            raise HeadingImportError(file, f"time column {tname!r} is empty")
        line, text = tprof.first_text or (None, "?")
        raise HeadingImportError(file, f"text {_clip(text)!r} in time column {tname!r}", line)

    # Heading columns.
    if columns is not None:
        heads = []
        for c in columns:
            h = _find_column(file, names, c, "heading")
            if h == tname:
                raise HeadingImportError(file, f"column {h!r} is the time column; it cannot be a heading")
            if h not in heads:
                heads.append(h)
        headings_from = "caller"
        by_name = set(heads)
    else:
        heads = []
        by_name = set()
        for n in names:
            if n == tname or _is_index_name(n):
                continue
            p = profiles[n]
            if is_heading_name(n) and p.kind in ("number", "empty", "text"):
                heads.append(n)
                by_name.add(n)
            elif p.kind == "number" and p.in_heading_range():
                heads.append(n)
        headings_from = "name" if heads and set(heads) == by_name else "content"
    for h in heads:
        p = profiles[h]
        if h in by_name and p.kind == "text" and p.first_text is not None:
            line, text = p.first_text
            raise HeadingImportError(file, f"text {_clip(text)!r} in heading column {h!r}", line)
    if not heads:
        raise HeadingImportError(
            file,
            f"no heading column found (columns: {listing}); headings are numeric columns "
            "with values in [-180, 360]",
        )
    if len(heads) < min_headings:
        raise HeadingImportError(file, f"only one heading column ({heads[0]!r}); need the TS and the RS")
    # "Date;Time;..." exports: a date column turns the time of day into an absolute time.
    date = None
    if tfmt == "tod":
        free = [n for n in names if n != tname and n not in heads]
        dated = [n for n in free if profiles[n].kind == "date"]
        dated += [n for n in free if _norm(n) in ("date", "дата") and profiles[n].kind == "datetime"]
        named = [n for n in dated if _norm(n) in ("date", "дата")]
        date = (named or dated or [None])[0]
    ignored = [n for n in names if n not in (tname, date) and n not in heads]
    return Roles(tname, tfmt, heads, ignored, time_from, headings_from, date)


# --------------------------------------------------------------------------------------------------
# Values: parsed columns with their problems
# --------------------------------------------------------------------------------------------------


@dataclass
class ColumnValues:
    """One parsed column: float64 values (NaN where unusable) and where they were missing / text."""

    values: np.ndarray
    missing: np.ndarray | None = None  # bool; None = computed as isnan(values) on demand
    nonnum: np.ndarray | None = None  # bool; None = no text in this column
    text_at: Callable[[int], str] | None = None  # the original text of a row, for messages

    def missing_mask(self) -> np.ndarray:
        if self.missing is None:
            self.missing = np.isnan(self.values)
        return self.missing

    def nonnum_mask(self) -> np.ndarray:
        if self.nonnum is None:
            self.nonnum = np.zeros(self.values.shape, dtype=bool)
        return self.nonnum

    def has_text(self) -> bool:
        return self.nonnum is not None and bool(self.nonnum.any())


@dataclass
class TimeValues(ColumnValues):
    """The parsed time column: seconds (epoch or relative) and how they were read."""

    kind: Literal["epoch", "relative"] = "relative"
    fmt: str = "seconds"
    rollovers: int = 0


def _to_numpy_f64(arr: pa.Array | pa.ChunkedArray) -> np.ndarray:
    if pa.types.is_float64(arr.type):
        out = np.empty(len(arr))
        _float64_into(arr, out)
        return out
    out = arr.to_numpy(zero_copy_only=False) if isinstance(arr, pa.Array) else arr.to_numpy()
    return np.asarray(out, dtype=np.float64)


def _to_numpy_bool(arr: pa.Array | pa.ChunkedArray) -> np.ndarray:
    filled = pc.fill_null(arr, False)
    out = filled.to_numpy(zero_copy_only=False) if isinstance(filled, pa.Array) else filled.to_numpy()
    return np.asarray(out, dtype=bool)


def _text_getter(arr: pa.Array | pa.ChunkedArray) -> Callable[[int], str]:
    def text_at(row: int) -> str:
        v = arr[int(row)].as_py()
        return "" if v is None else str(v)

    return text_at


@functools.cache
def _nulls_pa() -> pa.Array:
    """NULL_STRINGS as an Arrow array, made on first use: ``pa.array`` of a Python list imports
    pandas (to look for pandas objects), half a second the import of every file would pay."""
    return pa.array(list(NULL_STRINGS), type=pa.large_string())


def _flat(arr: pa.Array | pa.ChunkedArray) -> pa.Array:
    """One contiguous string array (large offsets, so a big careful read cannot overflow)."""
    if isinstance(arr, pa.ChunkedArray):
        arr = arr.cast(pa.large_string()).combine_chunks()
    elif not pa.types.is_large_string(arr.type):
        arr = arr.cast(pa.large_string())
    return arr


def numbers_from_strings(arr: pa.Array | pa.ChunkedArray, decimal: str = ".") -> ColumnValues:
    """Parse a string column into numbers, marking missing cells and text cells (vectorised)."""
    arr = _flat(arr)
    s = pc.utf8_trim_whitespace(arr)
    missing = _to_numpy_bool(pc.or_kleene(pc.is_null(s), pc.is_in(s, value_set=_nulls_pa())))
    isnum = pc.match_substring_regex(s, f"^(?:{_NUM[decimal]})$")
    if decimal == ",":
        s = pc.replace_substring(s, ",", ".")
    picked = pc.if_else(isnum, s, pa.scalar(None, s.type))
    try:
        values = _to_numpy_f64(pc.cast(picked, pa.float64()))
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        # Our pattern accepted something Arrow's parser does not (none known): pandas decides per cell.
        import pandas as pd

        values = pd.to_numeric(
            pd.Series(picked.to_numpy(zero_copy_only=False), dtype=object), errors="coerce"
        ).to_numpy(dtype=np.float64, na_value=np.nan)
    nonnum = np.isnan(values) & ~missing  # numbers (even inf) are never NaN here
    return ColumnValues(values, missing, nonnum if nonnum.any() else None, _text_getter(arr))


def _ns_to_seconds(ns: np.ndarray) -> np.ndarray:
    # Split whole and fractional seconds so float64 keeps sub-microsecond detail of epoch times.
    whole = np.floor_divide(ns, 1_000_000_000)
    return whole.astype(np.float64) + (ns - whole * 1_000_000_000).astype(np.float64) * 1e-9


_ARROW_ERRORS = (pa.ArrowInvalid, pa.ArrowNotImplementedError, OverflowError)


def _datetime_seconds(s: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """Epoch seconds (NaN where unreadable) of trimmed ISO-like date-time strings; naive = UTC."""
    s = _flat(s)
    s = pc.replace_substring_regex(s, r"^(\d{2})\.(\d{2})\.(\d{4})", r"\3-\2-\1")
    s = pc.replace_substring_regex(s, r"^(\d{4})/(\d{2})/(\d{2})", r"\1-\2-\3")
    s = pc.replace_substring_regex(s, r"(:\d{2}),(\d+)", r"\1.\2")
    s = pc.replace_substring_regex(s, r"(?i)\s*(?:Z|UTC|GMT)$", "Z")
    s = pc.replace_substring_regex(s, r"\s+([+-]\d{2}(?::?\d{2})?)$", r"\1")
    s = pc.replace_substring_regex(s, r"^(\S+)\s+(\d)", r"\1 \2")
    zoned = _to_numpy_bool(pc.match_substring_regex(s, r"(?:Z|[+-]\d{2}(?::?\d{2})?)$"))
    valid = ~_to_numpy_bool(pc.is_null(s))
    out = np.full(len(s), np.nan)
    try:
        for zone_mask, typ in ((zoned, pa.timestamp("ns", "UTC")), (~zoned, pa.timestamp("ns"))):
            idx = np.flatnonzero(zone_mask & valid)
            if idx.size == 0:
                continue
            part = s if idx.size == len(s) else s.take(pa.array(idx))
            ns, ok = _cast_ns_whole(part, typ)
            out[idx[ok]] = _ns_to_seconds(ns[ok])
    except _ARROW_ERRORS:
        # Arrow's cast fails as a whole on a single impossible date (Feb 30, 24:00:00): pandas
        # parses the column cell by cell instead, the impossible ones becoming NaT.
        return _datetime_seconds_coerced(s)
    return out


def _datetime_seconds_coerced(s: pa.Array) -> np.ndarray:
    import pandas as pd  # imported here: only files with impossible dates pay for it

    parsed = pd.to_datetime(
        pd.Series(s.to_numpy(zero_copy_only=False), dtype=object),
        errors="coerce",
        utc=True,  # naive cells are UTC, zoned ones are converted
        format="ISO8601",
    )
    ns = parsed.dt.as_unit("ns").dt.tz_convert(None).to_numpy(dtype="datetime64[ns]").view(np.int64)
    ok = ~np.isnat(ns.view("datetime64[ns]"))
    out = np.full(len(s), np.nan)
    out[ok] = _ns_to_seconds(ns[ok])
    return out


def _cast_ns_whole(s: pa.Array, typ: pa.DataType) -> tuple[np.ndarray, np.ndarray]:
    """(int64 nanoseconds, readable mask) of the cells cast to timestamp ``typ``; raises on the
    first cell Arrow cannot read."""
    ns = pc.cast(pc.cast(s, typ), pa.int64())
    ok = ~_to_numpy_bool(pc.is_null(ns))
    filled = pc.fill_null(ns, 0)
    return np.asarray(filled.to_numpy(zero_copy_only=False), dtype=np.int64), ok


def _tod_seconds(s: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """Seconds since midnight (NaN where unreadable) of trimmed 'hh:mm:ss(.sss)' strings."""
    st = pc.extract_regex(s, r"^(?P<h>\d{1,2}):(?P<m>\d{2}):(?P<s>\d{2}(?:[.,]\d*)?)$")
    h = _to_numpy_f64(pc.cast(pc.struct_field(st, "h"), pa.float64()))
    m = _to_numpy_f64(pc.cast(pc.struct_field(st, "m"), pa.float64()))
    sec = _to_numpy_f64(pc.cast(pc.replace_substring(pc.struct_field(st, "s"), ",", "."), pa.float64()))
    out = h * 3600.0 + m * 60.0 + sec
    out[(h >= 24) | (m >= 60) | (sec >= 61)] = np.nan
    return out


def apply_rollover(tv: TimeValues) -> None:
    """Times of day that jump back by more than 12 h passed midnight: add 86400 s after each."""
    values = tv.values
    idx = np.flatnonzero(np.isfinite(values))
    if idx.size < 2:
        return
    jumps = np.diff(values[idx]) < -43200.0
    n = int(np.count_nonzero(jumps))
    if n:
        values = values.copy()
        values[idx[1:]] += np.cumsum(jumps) * 86400.0
        tv.values = values
    tv.rollovers = n


def time_from_strings(
    arr: pa.Array | pa.ChunkedArray, fmt: TimeFormat, decimal: str = ".", *, rollover: bool = True
) -> TimeValues:
    """Parse a string time column: plain seconds, ISO date-times (epoch) or times of day
    (``rollover``: add 86400 s after each midnight)."""
    if fmt == "seconds":
        cv = numbers_from_strings(arr, decimal)
        return seconds_time(cv)
    arr = _flat(arr)
    s = pc.utf8_trim_whitespace(arr)
    missing = _to_numpy_bool(pc.or_kleene(pc.is_null(s), pc.is_in(s, value_set=_nulls_pa())))
    if fmt == "datetime":
        values = _datetime_seconds(s)
        kind: Literal["epoch", "relative"] = "epoch"
        label = "ISO 8601 date-time (UTC)"
    else:
        values = _tod_seconds(s)
        kind = "relative"
        label = "time of day (hh:mm:ss)"
    nonnum = np.isnan(values) & ~missing
    tv = TimeValues(values, missing, nonnum if nonnum.any() else None, _text_getter(arr), kind, label)
    if fmt == "tod" and rollover:
        apply_rollover(tv)
    return tv


def date_and_time_from_strings(
    date: pa.Array | pa.ChunkedArray, tod: pa.Array | pa.ChunkedArray
) -> TimeValues:
    """Epoch seconds from a date column and a time-of-day column (naive = UTC)."""
    d = pc.utf8_trim_whitespace(_flat(date))
    t = pc.utf8_trim_whitespace(_flat(tod))
    joined = pc.binary_join_element_wise(d.fill_null(""), t.fill_null(""), pa.scalar(" ", pa.large_string()))
    tv = time_from_strings(joined, "datetime")
    # A row is missing when its time of day is; a bad or missing date makes it unreadable.
    tmiss = _to_numpy_bool(pc.or_kleene(pc.is_null(t), pc.is_in(t, value_set=_nulls_pa())))
    tv.values = np.where(tmiss, np.nan, tv.values)  # "2024-05-02 " alone would read as midnight
    nonnum = np.isnan(tv.values) & ~tmiss
    tv.missing = tmiss
    tv.nonnum = nonnum if nonnum.any() else None
    tv.fmt = "date + time of day (UTC)"
    return tv


def seconds_time(cv: ColumnValues) -> TimeValues:
    # POSIX seconds or seconds from some start? Relative times never come near 2000-01-01 in
    # seconds, so every 1000th value (and the last) decide: no full pass over a big column.
    v = cv.values
    probe = np.concatenate((v[::1000], v[-1:]))
    fin = probe[np.isfinite(probe)]
    epoch = bool(fin.size and fin.min() >= _EPOCH_MIN and fin.max() <= _EPOCH_MAX)
    return TimeValues(
        cv.values,
        cv.missing,
        cv.nonnum,
        cv.text_at,
        "epoch" if epoch else "relative",
        "POSIX seconds" if epoch else "seconds",
    )


# --------------------------------------------------------------------------------------------------
# Assembly: validate rows, sort times, build channels, write the report
# --------------------------------------------------------------------------------------------------

K_NONNUM = "non-numeric value"
K_MISSING = "missing value"
#: Headings are accepted in [-180, 360]: both the 0-360° and the ±180° conventions (then wrapped).
HEADING_MIN = -180.0
K_RANGE = "heading outside [-180, 360]"
K_UNSORTED = "time not increasing (sorted)"
K_DUP = "duplicated time (dropped)"
K_NONFINITE = "non-finite time"
K_FIELDS = "wrong number of fields"
K_TRUNC = "truncated last line"
K_QUOTE = "quote not closed on its line"

_KIND_ORDER = [K_FIELDS, K_TRUNC, K_QUOTE, K_MISSING, K_NONNUM, K_NONFINITE, K_RANGE, K_UNSORTED, K_DUP]


def _lines_text(lines: list[int], count: int, unit: str) -> str:
    shown = ", ".join(str(x) for x in lines)
    more = ", ..." if count > len(lines) else ""
    word = unit if len(lines) == 1 and count == 1 else unit + "s"
    return f"{word} {shown}{more}" if lines else ""


def role_map(names: list[str], roles: Roles) -> dict[str, str]:
    """Column name -> 'time', 'date', 'heading' or 'ignored', for the import report."""

    def role(c: str) -> str:
        if c == roles.time:
            return "time"
        if c == roles.date:
            return "date"
        return "heading" if c in roles.headings else "ignored"

    return {c: role(c) for c in names}


def warning_sentences(
    rejected: RejectCounter, notes: dict[str, str], unit: str = "line", total: int = 0
) -> list[str]:
    """Plain sentences for the import report, one per kind of rejected row, with counts and lines;
    a kind that drops more than 1 % of the ``total`` rows read says so ('1 500 of 3 000 rows
    (50.0 %) dropped: ...')."""
    out = []
    kinds = sorted(rejected.counts, key=lambda k: _KIND_ORDER.index(k) if k in _KIND_ORDER else 99)
    for kind in kinds:
        n = rejected.counts[kind]
        where = _lines_text(rejected.lines.get(kind, []), n, unit)
        where = f" ({where})" if where else ""
        note = notes.get(kind, "")
        if kind == K_UNSORTED:  # sorted into place, not dropped: no share of a loss
            rows = dropped_count(n, 0, "row")
            out.append(f"{rows} out of time order, sorted into place: time not increasing{note}{where}")
        elif kind == K_DUP:
            out.append(f"{dropped_count(n, total, 'row')} dropped: duplicated time{note}{where}")
        else:
            out.append(f"{dropped_count(n, total, 'row')} dropped: {kind}{note}{where}")
    return out


def assemble(
    *,
    file: str,
    label: str,
    fmt: Literal["delimited", "excel", "nmea"],
    n_rows: int,
    line_of: Callable[[np.ndarray], np.ndarray],
    time_name: str,
    time: TimeValues,
    headings: dict[str, ColumnValues],
    rejected: RejectCounter,
    extra_rows_read: int,
    details: dict[str, Any],
    warnings: list[str],
    min_headings: int = 2,
    unit: str = "line",
    truncated_row: int | None = None,
) -> FileImport:
    """Validate rows and build one Channel per heading column on the common time.

    ``n_rows`` table rows (``line_of`` maps row indices to line numbers); ``rejected`` already holds
    rows dropped before parsing (wrong number of fields...), counted in ``extra_rows_read``;
    ``truncated_row`` is a row to drop whole as a truncated last line.
    Raises HeadingImportError when fewer than 3 valid rows remain.
    """
    t = time.values
    names = list(headings)
    hv = {n: headings[n].values for n in names}
    notes: dict[str, str] = {}
    by_column: dict[str, dict[str, int]] = {}

    def clean_heading(v: np.ndarray) -> bool:
        if v.size == 0:
            return True
        lo, hi = float(v.min()), float(v.max())  # NaN propagates and fails both tests
        return lo >= HEADING_MIN and hi <= 360.0

    signed: list[str] = []

    def to_0_360(name: str, h: np.ndarray) -> np.ndarray:
        """Headings of the ±180° convention (INS yaw) are the same angles: wrapped, never dropped."""
        if h.size and float(h.min()) < 0.0:
            signed.append(name)
            return wrap360(h)
        return np.where(h == 360.0, 0.0, h) if h.size and float(h.max()) == 360.0 else h

    # Common case first, with a few whole-array reductions: clean, strictly increasing data.
    fast = (
        n_rows >= 3
        and time.nonnum is None
        and all(cv.nonnum is None for cv in headings.values())
        and bool(np.isfinite(t[0]))
        and bool(np.isfinite(t[-1]))
        and bool(np.all(t[1:] > t[:-1]))  # NaN compares False
        and all(clean_heading(v) for v in hv.values())
    )
    blank_rows = 0
    if fast:
        t_shared = t
        t_shared.flags.writeable = False
        channels = []
        for n in names:
            channels.append(Channel(n, t_shared, to_0_360(n, hv[n]), time.kind))
        lines_used = n_rows
    else:
        tmiss = time.missing_mask()
        tnon = time.nonnum_mask()
        hmiss = {n: headings[n].missing_mask() for n in names}
        hnon = {n: headings[n].nonnum_mask() for n in names}
        # Rows with nothing at all in the used columns are blank lines, not rejected data.
        blank = tmiss.copy()
        for n in names:
            blank &= hmiss[n]
        blank_rows = int(np.count_nonzero(blank))
        valid_t = np.isfinite(t)
        kind_masks: dict[str, np.ndarray] = {
            K_MISSING: tmiss & ~blank,
            K_NONNUM: tnon & ~tmiss,
            K_NONFINITE: ~valid_t & ~tmiss & ~tnon,
        }
        if truncated_row is not None:
            valid_t[truncated_row] = False
            for m in kind_masks.values():
                m[truncated_row] = False
            rejected.add(K_TRUNC, int(line_of(np.asarray([truncated_row]))[0]))
        by_column[time_name] = {k: int(np.count_nonzero(m)) for k, m in kind_masks.items()}
        ok_h: dict[str, np.ndarray] = {}
        range_any = np.zeros(n_rows, dtype=bool)
        for n in names:
            v = hv[n]
            miss = hmiss[n] & valid_t
            non = hnon[n] & valid_t & ~miss
            with np.errstate(invalid="ignore"):
                inrange = (v >= HEADING_MIN) & (v <= 360.0)
            out = valid_t & ~miss & ~non & ~inrange
            ok_h[n] = valid_t & inrange
            kind_masks[K_MISSING] |= miss
            kind_masks[K_NONNUM] |= non
            range_any |= out
            by_column[n] = {
                K_MISSING: int(np.count_nonzero(miss)),
                K_NONNUM: int(np.count_nonzero(non)),
                K_RANGE: int(np.count_nonzero(out)),
            }
        kind_masks[K_RANGE] = range_any
        # Say which columns the bad values were in, and show one bad text, in the sentences.
        for kind in (K_MISSING, K_NONNUM, K_RANGE, K_NONFINITE):
            parts = [f"time column {time_name!r}"] if by_column[time_name].get(kind) else []
            cols = [repr(c) for c in names if by_column[c].get(kind)]
            if cols:
                parts.append(("heading columns " if parts else "") + ", ".join(cols))
            if parts:
                notes[kind] = " in " + " and ".join(parts)
        first_non = np.flatnonzero(kind_masks[K_NONNUM])
        if first_non.size:
            r = int(first_non[0])
            for cv in [time, *headings.values()]:
                if cv.nonnum is not None and cv.nonnum[r] and cv.text_at is not None:
                    notes[K_NONNUM] += f", e.g. {_clip(cv.text_at(r))!r}"
                    break
        for kind, mask in kind_masks.items():
            rows = np.flatnonzero(mask)
            if rows.size:
                rejected.add_many(kind, line_of(rows))

        # Time order: sort what is out of order, drop repeated times (the first value is kept).
        # Only rows that give a heading take part, and at one time the rows valid in every column
        # come first: a row rejected for one heading (400°) never costs the valid row at its
        # time, nor counts as its duplicate; its other headings count where no such row has one.
        full = valid_t.copy()
        gives = np.zeros(n_rows, dtype=bool)
        for n in names:
            full &= ok_h[n]
            gives |= ok_h[n]
        idx = np.flatnonzero(gives)
        tv = t[idx]
        back = np.flatnonzero(tv[1:] < tv[:-1]) + 1
        if back.size:
            rejected.add_many(K_UNSORTED, line_of(idx[back]))
        partial = ~full[idx]
        same = tv[1:] == tv[:-1]
        shared = partial.any() and bool((same & (partial[1:] | partial[:-1])).any())
        if back.size or shared:
            # by time, and at one time the full rows first (each group in the file's order)
            order = np.lexsort((partial, tv)) if shared else np.argsort(tv, kind="stable")
            idx, tv = idx[order], tv[order]
            same = tv[1:] == tv[:-1]
        dup_rows = []
        if not shared and same.any():  # only full rows share a time: the later ones are repeats
            dup = np.concatenate(([False], same))
            dup_rows.append(idx[dup])
            idx = idx[~dup]
        used = np.zeros(n_rows, dtype=bool)
        channels = []
        for n in names:
            sel = idx[ok_h[n][idx]]
            tc = t[sel]
            if shared:  # one value of this column per time, that of the first row (full first)
                first = np.concatenate(([True], tc[1:] != tc[:-1]))
                if not first.all():
                    at = np.maximum.accumulate(np.where(first, np.arange(first.size), 0))
                    kept_by = sel[at]  # the row whose value is kept at each one's time
                    repeat = ~first & ~(~full[sel] & full[kept_by])
                    dup_rows.append(sel[repeat])
                    sel, tc = sel[first], tc[first]
            used[sel] = True
            h = to_0_360(n, hv[n][sel])
            tc.flags.writeable = False
            channels.append(Channel(n, tc, h, time.kind))
        if dup_rows:
            repeats = np.unique(np.concatenate(dup_rows))
            if repeats.size:
                rejected.add_many(K_DUP, line_of(repeats))
        lines_used = int(np.count_nonzero(used))
    lines_read = n_rows - blank_rows + extra_rows_read
    details["blank_lines"] = blank_rows
    if signed:
        details["signed_headings"] = {
            "columns": signed,
            "note": "headings below 0° (the ±180° convention) read as the same angles in [0, 360)",
        }
    details["rejected_by_column"] = {
        c: {k: v for k, v in d.items() if v} for c, d in by_column.items() if any(d.values())
    }
    warnings.extend(warning_sentences(rejected, notes, unit, lines_read))
    if time.rollovers:
        warnings.append(f"the time of day passed midnight {time.rollovers} time(s): 86400 s added each time")

    summary = "; ".join(f"{c} {k}" for k, c in rejected.counts.items())
    tail = f"{lines_read} data rows read" + (f"; rejected: {summary}" if summary else "")
    if lines_used < 3:
        raise HeadingImportError(label, f"fewer than 3 valid rows ({tail})")
    kept = [ch for ch in channels if ch.count >= 3]
    for ch in channels:
        if ch.count < 3:
            warnings.append(f"heading column {ch.name!r} dropped: only {ch.count} valid values")
    if len(kept) < min(min_headings, len(channels)):
        short = next(ch.name for ch in channels if ch.count < 3)
        raise HeadingImportError(label, f"fewer than 3 valid rows in heading column {short!r} ({tail})")
    return FileImport(
        file=file,
        format=fmt,
        channels=kept,
        lines_read=lines_read,
        lines_used=lines_used,
        rejected=rejected,
        details=details,
        warnings=warnings,
    )


# --------------------------------------------------------------------------------------------------
# Delimited text: sniffing
# --------------------------------------------------------------------------------------------------

BLOCK_BYTES = 4 << 20  # pyarrow block: longer lines are refused with a clear message
_PROFILE_ROWS = 500
_DELIMS = {"\t": "tab", ";": "semicolon", ",": "comma"}
_LINE_END = re.compile(rb"\r\n|\n|\r")


@dataclass
class _Line:
    number: int  # physical, 1-based
    start: int  # byte offset in the buffer
    end: int  # byte offset of the line terminator
    after: int  # byte offset of the next line
    text: str


@dataclass
class _Sniff:
    enc: TextEncoding
    delimiter: str
    decimal: str
    names: list[str]
    header_line: int | None
    data_line: int  # physical line number of the first line given to pyarrow
    data_offset: int  # its byte offset in the buffer
    preamble: int
    profiles: dict[str, ColumnProfile]
    n_fields: int
    details: dict[str, Any] = field(default_factory=dict)


def _split_head(head: bytes, start: int, complete: bool, codec: str) -> tuple[list[_Line], int | None]:
    """Lines of the sample; also the start offset of a cut last line (None when all are whole)."""
    lines: list[_Line] = []
    pos = start
    number = 1
    for m in _LINE_END.finditer(head, start):
        lines.append(_Line(number, pos, m.start(), m.end(), ""))
        pos = m.end()
        number += 1
    cut = None
    if pos < len(head):
        if complete:
            lines.append(_Line(number, pos, len(head), len(head), ""))
        else:
            cut = pos
    for ln in lines:
        ln.text = head[ln.start : ln.end].decode(codec, errors="replace").replace("\x00", "")
    return lines, cut


def _fields(text: str, delimiter: str) -> list[str]:
    try:
        return next(csv.reader([text], delimiter=delimiter, quotechar='"', strict=False))
    except (csv.Error, StopIteration):
        return text.split(delimiter)


def _value_like(cells: Sequence[str], decimal: str | None) -> int:
    """How many cells hold a number or a time (``decimal`` None: either mark)."""
    decs = (".", ",") if decimal is None else (decimal,)
    return max(
        sum(1 for c in cells if string_kind(c.strip(), d) in ("number", "datetime", "tod")) for d in decs
    )


def _has_text(cells: Sequence[str], decimal: str) -> bool:
    return any(string_kind(c.strip(), decimal) == "text" for c in cells)


def _sniff_delimiter(texts: list[str]) -> str | None:
    """The delimiter giving the most consistent field count; then the one whose fields are values
    ('12,5;13,25' splits consistently on both, but only ';' gives numbers); then tab, ';', ','."""
    best: tuple[float, float, int, str] | None = None
    for rank, d in enumerate(_DELIMS):
        rows = [_fields(t, d) for t in texts]
        counts = [len(r) for r in rows]
        multi = [c for c in counts if c >= 2]
        if not multi:
            continue
        mode = Counter(multi).most_common(1)[0][0]
        support = sum(1 for c in counts if c == mode) / len(counts)
        cells = [c for r in rows[:200] if len(r) == mode for c in r]
        values = _value_like(cells, None) / len(cells) if cells else 0.0
        score = (round(support, 1), round(values, 1), -rank, d)
        if best is None or score > best:
            best = score
    return None if best is None else best[3]


def _sniff_decimal(rows: list[list[str]]) -> str:
    comma = dot = 0
    for cells in rows:
        for c in cells:
            s = c.strip()
            if _DECIMAL_COMMA_PY.match(s):
                comma += 1
            elif _DECIMAL_DOT_PY.match(s):
                dot += 1
    return "," if comma > dot else "."


def _unique_names(raw: list[str], n: int) -> list[str]:
    names: list[str] = []
    taken: set[str] = set()  # a set: a 64 KB header line can name 30 000 columns
    for i in range(n):
        base = raw[i].strip().strip('"').strip() if i < len(raw) else ""
        base = base or f"col{i + 1}"
        name, k = base, 2
        while name in taken:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
        taken.add(name)
    return names


def _sniff(
    label: str,
    head: bytes,
    complete: bool,
    enc: TextEncoding,
    *,
    delimiter: str | None,
    decimal: str | None,
    skip_rows: int | None,
) -> _Sniff:
    codec = "utf-8" if not enc.ascii_compatible else enc.codec  # non-ASCII ones were transcoded
    start = enc.bom if enc.ascii_compatible else 0
    lines, cut = _split_head(head, start, complete, codec)
    skip = max(0, skip_rows or 0)
    body = [ln for ln in lines[skip:] if ln.text.strip()]
    if not body:
        if cut is not None:
            number = lines[-1].number + 1 if lines else 1
            raise HeadingImportError(
                label, f"line {number} is longer than {HEAD_BYTES // 1024} KB; not a delimited text file"
            )
        if skip and any(ln.text.strip() for ln in lines):
            raise HeadingImportError(label, f"no lines left after skipping {skip} rows")
        raise HeadingImportError(label, "empty file")
    texts = [ln.text for ln in body[: _PROFILE_ROWS + 20]]

    if delimiter is None:
        delim = _sniff_delimiter(texts)
        if delim is None:
            raise HeadingImportError(
                label, "only one column found: fields must be separated by comma, semicolon or tab"
            )
    else:
        delim = delimiter

    field_rows = [_fields(t, delim) for t in texts]
    counts = [len(f) for f in field_rows]
    multi = [c for c in counts if c >= 2]
    if not multi:
        raise HeadingImportError(label, f"only one column found with delimiter {_DELIMS.get(delim, delim)!r}")
    # The commonest field count is the table's width; ties go to the wider one.
    freq = Counter(multi)
    width = max(freq, key=lambda c: (freq[c], c))

    # Find the first line of the table: skip a free-text preamble (unless the caller said how much).
    b = 0
    if skip_rows is None:
        while b < len(counts):
            if counts[b] == width:
                break
            nxt = b + 1 < len(field_rows) and counts[b + 1] == width and _value_like(field_rows[b + 1], None)
            if counts[b] >= 2 and nxt and _value_like(field_rows[b], None) == 0:
                break  # a header right above the data but with a different count: checked below
            b += 1
        if b == len(counts):
            b = 0
    first = field_rows[b]
    dec = decimal
    data_rows_for_decimal = [
        r for r, c in zip(field_rows[b + 1 :], counts[b + 1 :], strict=True) if c == width
    ]
    if dec is None:
        dec = "." if delim == "," else _sniff_decimal(data_rows_for_decimal or [first])
    ref_vl = Counter(_value_like(r, dec) for r in data_rows_for_decimal[:50]).most_common(1)
    ref = ref_vl[0][0] if ref_vl else 0
    vl_first = _value_like(first, dec)
    # A header has text where the data rows have values; a data row with a gap has no text.
    is_header = (vl_first < ref and _has_text(first, dec)) or (
        vl_first == 0 and any(c.strip() for c in first)
    )
    header_line = body[b].number if is_header else None
    if is_header:
        raw_names = list(first)
        while len(raw_names) > width and not raw_names[-1].strip():
            raw_names.pop()  # "t,ts,rs," over rows of 3 fields
        if len(raw_names) > width:
            raise HeadingImportError(
                label,
                f"the header names {len(raw_names)} columns ({', '.join(n.strip() for n in raw_names)}) "
                f"but the data rows have {width} fields",
                body[b].number,
            )
        names = _unique_names(raw_names, width)
        data_idx = b + 1
    else:
        names = _unique_names([], width)
        data_idx = b
    data_lines = body[data_idx:]
    if not data_lines:
        if cut is not None:
            number = lines[-1].number + 1 if lines else 1
            raise HeadingImportError(
                label, f"line {number} is longer than {HEAD_BYTES // 1024} KB; not a delimited text file"
            )
        raise HeadingImportError(label, "header only, no data rows")

    # Profile the columns on the first data rows with the table's width.
    cells: list[list[str]] = [[] for _ in names]
    cell_lines: list[int] = []
    for ln, row, c in zip(body[data_idx:], field_rows[data_idx:], counts[data_idx:], strict=False):
        if c != width:
            continue
        cell_lines.append(ln.number)
        for i in range(width):
            cells[i].append(row[i])
        if len(cell_lines) >= _PROFILE_ROWS:
            break
    profiles = {n: profile_cells(n, cells[i], cell_lines, dec) for i, n in enumerate(names)}

    # pyarrow starts right after the header (blank lines included, so its row numbers stay physical).
    if header_line is not None:
        data_line = body[b].number + 1
        data_offset = body[b].after
    else:
        data_line = body[b].number
        data_offset = body[b].start
    preamble = body[b].number - 1
    return _Sniff(
        enc=enc,
        delimiter=delim,
        decimal=dec,
        names=names,
        header_line=header_line,
        data_line=data_line,
        data_offset=data_offset,
        preamble=preamble,
        profiles=profiles,
        n_fields=width,
    )


# --------------------------------------------------------------------------------------------------
# Delimited text: reading
# --------------------------------------------------------------------------------------------------


@dataclass
class _Invalid:
    number: int | None  # 1-based row number in the stream given to pyarrow
    text: str
    actual: int


def _normalize_delimiter(label: str, delimiter: str | None) -> str | None:
    if delimiter is None:
        return None
    alias = {"tab": "\t", "\\t": "\t", "comma": ",", "semicolon": ";", "semi": ";"}
    d = alias.get(delimiter.strip().lower(), delimiter) if delimiter.strip() else delimiter
    if len(d) != 1 or d in '\r\n"':
        raise HeadingImportError(label, f"unusable delimiter {delimiter!r}; use comma, semicolon or tab")
    return d


def _find_long_line(data: Any, start: int, limit: int) -> tuple[int, int] | None:
    """(number of lines before, length) of the first line longer than ``limit`` bytes from ``start``."""
    arr = np.frombuffer(data, dtype=np.uint8)
    chunk = 16 << 20
    lines_before = 0
    last_nl = start - 1
    pos = start
    while pos < arr.size:
        block = arr[pos : pos + chunk]
        nl = np.flatnonzero(block == 10) + pos
        if nl.size:
            prev = np.concatenate(([last_nl], nl[:-1]))
            long = np.flatnonzero(nl - prev - 1 > limit)
            if long.size:
                k = int(long[0])
                return lines_before + k, int(nl[k] - prev[k] - 1)
            lines_before += nl.size
            last_nl = int(nl[-1])
        pos += chunk
    if arr.size - last_nl - 1 > limit:
        return lines_before, int(arr.size - last_nl - 1)
    return None


def _arrow_read(
    source: Any,
    sn: _Sniff,
    include: list[str],
    types: dict[str, pa.DataType],
    encoding: str,
    *,
    threads: bool,
) -> tuple[pa.Table, list[_Invalid]]:
    invalid: list[_Invalid] = []

    def on_invalid(row: Any) -> str:
        invalid.append(_Invalid(row.number, row.text or "", row.actual_columns))
        return "skip"

    table = pacsv.read_csv(source, **_csv_options(sn, include, types, encoding, threads, on_invalid))
    return table, invalid


def _csv_options(
    sn: _Sniff,
    include: list[str],
    types: dict[str, pa.DataType],
    encoding: str,
    threads: bool,
    on_invalid: Callable[[Any], str] | None,
) -> dict[str, Any]:
    """pyarrow's options for this file: one place, so the streamed pass and the full read parse
    alike (the streamed pass has no handler of bad rows: a bad row stops it)."""
    return {
        "read_options": pacsv.ReadOptions(
            column_names=sn.names, use_threads=threads, block_size=BLOCK_BYTES, encoding=encoding
        ),
        "parse_options": pacsv.ParseOptions(
            delimiter=sn.delimiter,
            quote_char='"',
            double_quote=True,
            escape_char=False,
            newlines_in_values=False,
            ignore_empty_lines=False,  # blank lines stay as empty rows: row numbers stay physical
            invalid_row_handler=on_invalid,
        ),
        "convert_options": pacsv.ConvertOptions(
            include_columns=include,
            column_types=types,
            decimal_point=sn.decimal,
            null_values=list(NULL_STRINGS),
            strings_can_be_null=True,
            quoted_strings_can_be_null=True,
        ),
    }


@dataclass
class _Columns:
    """Numeric columns read straight into numpy (``_arrow_stream``), in the shape ``_build`` reads
    from a pyarrow Table."""

    num_rows: int
    arrays: dict[str, np.ndarray]

    def column(self, name: str) -> np.ndarray:
        return self.arrays[name]


def _arrow_stream(
    source: Any,
    sn: _Sniff,
    include: list[str],
    types: dict[str, pa.DataType],
    encoding: str,
    text: memoryview,
    total: int | None = None,
) -> _Columns | None:
    """The common case, all-numeric columns and no bad row, block by block into numpy arrays.

    ``read_csv`` holds the whole table (and, while it parses, about as much again) before a column
    is copied out of it: on a 12 h run that is ~200 MB of memory touched for nothing. Here each
    block is copied into the growing result and dropped. Any problem (a bad row, a value that is
    no number, a line too long, an undecodable byte) returns None and the caller reads the file
    again the full way, which reports it with its line: this pass only decides what it can decide
    without a handler of bad rows (a Python call per row, and rows numbered only when serial)."""
    # Where the arrays start: the rows the file holds at the first 64 KiB's bytes per line. They
    # grow when it holds more; when it holds fewer, the pages never written are never touched.
    sample = bytes(text[: 1 << 16])
    lines = max(1, sample.count(b"\n"), sample.count(b"\r"))
    size = len(text) if total is None else total
    cap = int(size / (len(sample) / lines) * 1.02) + 1024 if sample else 1024
    out = {name: np.empty(cap) for name in include}
    k = 0

    def put(batch: Any) -> bool:
        """Append one parsed block's columns (False: a column is not all numbers)."""
        nonlocal k, cap, out
        m = batch.num_rows
        if k + m > cap:
            cap = max(2 * cap, k + m)
            out = {name: _grown(arr, k, cap) for name, arr in out.items()}
        for name in include:
            col = batch.column(name)
            if not pa.types.is_float64(col.type):
                return False
            _float64_into(col, out[name][k : k + m])
        k += m
        return True

    try:
        done = False
        if encoding == "utf8" and hasattr(source, "read"):
            cut = _parallel_blocks(source, sn, include, types, put)
            if cut is False:
                return None
            if cut is None:  # no LF to cut at (CR-only lines?): Arrow's serial reader, if it can
                if not isinstance(source, pa.BufferReader):
                    return None
                source.seek(0)
                k = 0
            done = bool(cut)
        if not done:
            reader = pacsv.open_csv(source, **_csv_options(sn, include, types, encoding, True, None))
            for batch in reader:
                if not put(batch):
                    return None
    except (pa.ArrowException, UnicodeError, NotAscii, _QuoteSpansLines):
        return None
    return _Columns(k, {name: arr[:k] for name, arr in out.items()})


class _QuoteSpansLines(Exception):
    """A block's rows are fewer than its lines: a quote opened and not closed on its line."""


def _records(buf: bytes, start: int, end: int) -> int:
    """The records Arrow makes of buf[start:end]: one per line (LF, CRLF or a lone CR; an empty
    line is a record of nulls, a blank one an invalid row), unless a quoted value spans lines."""
    n = buf.count(b"\n", start, end) + buf.count(b"\r", start, end) - buf.count(b"\r\n", start, end)
    if end > start and buf[end - 1 : end] not in (b"\n", b"\r"):
        n += 1
    return n


def _records_expected(src: _Text, sn: _Sniff) -> int | None:
    """The records pyarrow's input must give when every quote closes on its line; None when it
    holds no quote (then none can run over a line end)."""
    buf, start = src.buf, src.start
    if src.encoding == "utf8" or sn.enc.ascii_compatible:
        return _records(buf, start, len(buf)) if buf.find(b'"', start) >= 0 else None
    text = bytes(memoryview(buf)[start:]).decode(src.encoding, errors="replace").encode("utf-8")
    return _records(text, 0, len(text)) if b'"' in text else None


def _field_pattern(delimiter: str) -> re.Pattern[bytes]:
    """A line of fields as Arrow reads them (quote '"', doubled to escape it, no escape char): a
    field that opens a quote must close it on the line; a quote inside an unquoted field is text."""
    d = re.escape(delimiter.encode())
    field = rb'(?:"(?:[^"]|"")*"(?:(?!' + d + rb").)*|(?:(?!" + d + rb'|")[^\r\n])(?:(?!' + d + rb").)*|)"
    return re.compile(field + rb"(?:" + d + field + rb")*", re.DOTALL)


def _close_quotes(src: _Text, sn: _Sniff) -> tuple[_Text, list[int]]:
    """The text as UTF-8 with every line whose quote does not close on it blanked (spaces: the
    same bytes, read as a blank line), and those lines' numbers. Arrow would otherwise read the
    lines after such a quote as part of one value, to the end of its block, and drop them unsaid."""
    if src.encoding == "utf8":
        buf, start = bytearray(memoryview(src.buf)[src.start :]), 0
    else:
        fixed = _replaced(src.buf, sn)
        buf, start = bytearray(fixed.buf), fixed.start
    arr = np.frombuffer(buf, dtype=np.uint8)[start:]
    quotes = np.flatnonzero(arr == 34)
    nxt = np.empty_like(arr)
    nxt[:-1], nxt[-1:] = arr[1:], 0
    ends = np.flatnonzero((arr == 10) | ((arr == 13) & (nxt != 10)))
    del nxt
    pattern = _field_pattern(sn.delimiter)
    lines: list[int] = []
    for k in np.unique(np.searchsorted(ends, quotes)).tolist():
        b = int(ends[k - 1]) + 1 if k else 0
        e = int(ends[k]) if k < ends.size else arr.size
        text = bytes(arr[b:e])
        if text.endswith(b"\r"):
            text = text[:-1]
        if pattern.fullmatch(text) is None:
            arr[b:e] = 32  # (a CRLF's CR too: still one line end)
            lines.append(sn.data_line + k)
    return _Text(bytes(buf), start, "utf8"), lines


#: Blocks parsed at once (besides the one being read): enough to keep both cores parsing while
#: this thread reads and hashes the next block, few enough that the file is never held.
_IN_FLIGHT = 3


def _parallel_blocks(
    source: Any, sn: _Sniff, include: list[str], types: dict[str, pa.DataType], put: Callable[[Any], bool]
) -> bool | None:
    """Parse ``source`` (read through ``read``, UTF-8) in blocks of whole lines on two threads, and
    hand each block's table to ``put`` in file order. False when ``put`` refuses one, None when a
    block holds no LF to cut at (a line longer than a block, or CR-only line ends).

    Arrow's streaming reader parses one block after the other, on one core; its whole-table reader
    uses every core but holds the whole table. Here this thread reads (and, through the source,
    hashes) the file block by block while two others parse, so the file's bytes are still read
    once, front to back, and never all in memory. A block ends after its last LF, as Arrow's own
    blocks do when values hold no newline (``newlines_in_values`` is off): the rows are the same."""
    opts = _csv_options(sn, include, types, "utf8", False, None)

    def parse(buf: bytes, end: int) -> Any:
        table = pacsv.read_csv(pa.BufferReader(pa.py_buffer(memoryview(buf)[:end])), **opts)
        if buf.find(b'"', 0, end) >= 0 and table.num_rows != _records(buf, 0, end):
            raise _QuoteSpansLines
        return table

    pending: deque[Future[Any]] = deque()
    carry = b""
    with ThreadPoolExecutor(max_workers=2, thread_name_prefix="csv-parse") as pool:
        try:
            while True:
                chunk = source.read(BLOCK_BYTES)
                if not chunk:
                    if carry:
                        pending.append(pool.submit(parse, carry, len(carry)))
                    break
                buf = carry + chunk if carry else chunk
                cut = buf.rfind(b"\n") + 1
                if cut == 0:
                    return None
                pending.append(pool.submit(parse, buf, cut))
                carry = buf[cut:]
                while len(pending) > _IN_FLIGHT:
                    if not put(pending.popleft().result()):
                        return False
            while pending:
                if not put(pending.popleft().result()):
                    return False
            return True
        finally:
            for f in pending:
                f.cancel()


def _float64_into(col: pa.Array | pa.ChunkedArray, out: np.ndarray) -> None:
    """``out[:] = col.to_numpy(zero_copy_only=False)`` (NaN where null) for a float64 column,
    from its own buffers: Arrow's to_numpy goes through its pandas conversion and imports pandas,
    half a second that the window's first import would wait for."""
    j = 0
    for chunk in col.chunks if isinstance(col, pa.ChunkedArray) else (col,):
        n = len(chunk)
        if n:
            validity, values = chunk.buffers()[:2]
            part = out[j : j + n]
            part[:] = np.frombuffer(values, dtype=np.float64, count=n, offset=chunk.offset * 8)
            if chunk.null_count:
                bits = np.unpackbits(np.frombuffer(validity, dtype=np.uint8), bitorder="little")
                part[bits[chunk.offset : chunk.offset + n] == 0] = np.nan
        j += n


def _grown(arr: np.ndarray, used: int, cap: int) -> np.ndarray:
    new = np.empty(cap)
    new[:used] = arr[:used]
    return new


def _is_ascii(view: memoryview) -> bool:
    """True when every byte is below 128 (one vectorised pass, no copy)."""
    if len(view) == 0:
        return True
    return int(np.frombuffer(view, dtype=np.uint8).max()) < 128


def _is_long_line_error(exc: Exception) -> bool:
    msg = str(exc).lower()
    return "straddl" in msg or "block size" in msg


def read_delimited(
    path: str | os.PathLike[str],
    *,
    time: str | None = None,
    columns: list[str] | None = None,
    encoding: str | None = None,
    delimiter: str | None = None,
    decimal: str | None = None,
    skip_rows: int | None = None,
    min_headings: int = 2,
    data: bytes | None = None,
) -> FileImport:
    """Read a comma/semicolon/tab separated file into one Channel per heading column.

    Encoding, delimiter, decimal mark, header and column roles are detected unless given.
    ``min_headings`` (default 2: TS and RS) may be lowered when the other heading comes from
    another file. ``data``: the file's bytes when the caller has read (and hashed) them already.
    Raises only HeadingImportError.
    """
    p = Path(path)
    label = p.name or str(p)
    with only_import_errors(label):
        if data is None:
            data = read_input(label, p).data
        return _read_delimited(
            p, label, data, time, columns, encoding, delimiter, decimal, skip_rows, min_headings
        )


def _read_delimited(
    p: Path,
    label: str,
    data: bytes,
    time: str | None,
    columns: list[str] | None,
    encoding: str | None,
    delimiter: str | None,
    decimal: str | None,
    skip_rows: int | None,
    min_headings: int,
) -> FileImport:
    head, sn, roles = _prelude(
        label, data, len(data), time, columns, encoding, delimiter, decimal, skip_rows, min_headings
    )
    return _read_table(p, label, _text_source(data, head, sn), sn, roles, min_headings)


def _prelude(
    label: str,
    data: bytes,
    size: int,
    time: str | None,
    columns: list[str] | None,
    encoding: str | None,
    delimiter: str | None,
    decimal: str | None,
    skip_rows: int | None,
    min_headings: int,
) -> tuple[bytes, _Sniff, Roles]:
    """The checks and the sniffing from the head of the file (``data`` holds at least its first
    PRELUDE_BYTES, ``size`` is the file's): (the head as UTF-8, the sniff, the column roles)."""
    delim = _normalize_delimiter(label, delimiter)
    if decimal is not None and decimal not in (".", ","):
        raise HeadingImportError(label, f"unusable decimal mark {decimal!r}; use '.' or ','")
    if delim is not None and decimal == "," and delim == ",":
        raise HeadingImportError(label, "decimal comma needs a delimiter other than comma")
    if size == 0:
        raise HeadingImportError(label, "empty file")
    head_raw = bytes(data[:HEAD_BYTES])
    complete = size <= HEAD_BYTES
    try:
        enc = detect_encoding(head_raw, complete=complete, given=encoding)
    except LookupError:
        raise HeadingImportError(label, f"unknown encoding {encoding!r}") from None
    what = magic_kind(head_raw) if not enc.bom else None
    if what is not None:
        raise HeadingImportError(label, f"binary data, not a text file ({what})")
    # Read in one encoding, the part in another is a few garbled lines (or one long one): its rows
    # would go under a count of one. Looked for before the binary check, to which UTF-16 after
    # 8-bit text is control bytes. ``data`` is the whole file, or its head when it is streamed.
    switch = encoding_switch(bytes(data), enc)
    if switch is not None:
        raise HeadingImportError(label, switch.problem, switch.line)
    if enc.ascii_compatible:
        if control_ratio(head_raw[enc.bom :]) > BINARY_CONTROL_RATIO:
            raise HeadingImportError(label, "binary data, not a text file")
        head = head_raw
    else:
        # UTF-16/32: the sample is decoded here (lines are split on UTF-8 bytes); the file itself is
        # decoded by pyarrow while it parses (ReadOptions.encoding).
        raw_head = bytes(data[enc.bom : enc.bom + 2 * HEAD_BYTES])
        complete = size - enc.bom <= 2 * HEAD_BYTES
        decoder = codecs.getincrementaldecoder(enc.codec)(errors="replace")
        head = decoder.decode(raw_head, final=complete).encode("utf-8")
        if complete and not head.strip():
            raise HeadingImportError(label, "empty file")
        if control_ratio(head[:HEAD_BYTES]) > BINARY_CONTROL_RATIO:
            raise HeadingImportError(label, "binary data, not a text file")
    sn = _sniff(label, head, complete, enc, delimiter=delim, decimal=decimal, skip_rows=skip_rows)
    roles = choose_roles(label, sn.names, sn.profiles, time=time, columns=columns, min_headings=min_headings)
    return head, sn, roles


def read_delimited_stream(
    stream: InputStream,
    *,
    time: str | None = None,
    columns: list[str] | None = None,
    encoding: str | None = None,
    delimiter: str | None = None,
    decimal: str | None = None,
    min_headings: int = 2,
) -> FileImport | None:
    """``read_delimited`` of a file read once through ``stream`` (hashed as it is parsed), for
    the common case only: ASCII text, numeric time and heading columns, no bad row. Otherwise
    None, the stream's bytes are dropped, and the caller reads the file whole the usual way (which
    finds, and reports, the same things it always did). Raises only HeadingImportError (what the
    head alone shows: an empty file, binary data, no heading column...)."""
    label = stream.label
    with only_import_errors(label):
        head_data = stream.head(PRELUDE_BYTES)
        _, sn, roles = _prelude(
            label,
            head_data,
            stream.file_size,
            time,
            columns,
            encoding,
            delimiter,
            decimal,
            None,
            min_headings,
        )
        if not (sn.enc.ascii_compatible and sn.enc.bom == 0 and _is_ascii(memoryview(head_data))):
            return None
        include, types, numeric = _fast_columns(roles)
        if not numeric or stream.at_end:
            return None  # not numeric, or the whole file is in the head: nothing to stream
        stream.start(sn.data_offset)
        estimate = memoryview(head_data)[sn.data_offset :]
        columns_read = _arrow_stream(stream, sn, include, types, "utf8", estimate, stream.file_size)
        if columns_read is None or not stream.at_end:
            return None
        return _build(
            stream.path,
            label,
            _Text(stream.tail, 0, "utf8"),
            sn,
            roles,
            columns_read,
            [],
            "fast",
            min_headings,
        )


@dataclass
class _Text:
    """What pyarrow reads: ``buf[start:]`` in ``encoding`` (pyarrow decodes it to UTF-8 itself)."""

    buf: Any
    start: int
    encoding: str  # a Python codec name; "utf8": read as it is


def _utf8_valid(view: memoryview) -> bool:
    """Whether the bytes are valid UTF-8 (Arrow's validator, one pass in C++, no copy)."""
    if len(view) == 0:
        return True
    arr = pa.LargeStringArray.from_buffers(
        1, pa.py_buffer(np.array([0, len(view)], dtype=np.int64)), pa.py_buffer(view)
    )
    try:
        arr.validate(full=True)
    except pa.ArrowInvalid:
        return False
    return True


def _text_source(data: bytes, head: bytes, sn: _Sniff) -> _Text:
    enc = sn.enc
    if enc.ascii_compatible:
        view = memoryview(data)[sn.data_offset :]
        if _is_ascii(view):
            return _Text(data, sn.data_offset, "utf8")
        if enc.codec == "utf-8":
            # pyarrow reads UTF-8 unchecked, and its handler of bad rows fails on invalid bytes
            return _Text(data, sn.data_offset, "utf8") if _utf8_valid(view) else _replaced(data, sn)
        return _Text(data, sn.data_offset, enc.codec)
    prefix = head[: sn.data_offset]
    if b"\xef\xbf\xbd" in prefix:  # a replaced character: its length in the file is unknown
        return _replaced(data, sn)
    return _Text(data, enc.bom + len(prefix.decode("utf-8").encode(enc.codec)), enc.codec)


def _replaced(data: bytes, sn: _Sniff) -> _Text:
    """The fallback when the text does not decode strictly: decoded here once, bad bytes replaced,
    and given to pyarrow as UTF-8 (the sample's offsets are those of this UTF-8 text)."""
    enc = sn.enc
    if enc.ascii_compatible:
        view = memoryview(data)[sn.data_offset :]
        return _Text(bytes(view).decode(enc.codec, errors="replace").encode("utf-8"), 0, "utf8")
    text = bytes(memoryview(data)[enc.bom :]).decode(enc.codec, errors="replace").encode("utf-8")
    return _Text(text, sn.data_offset, "utf8")


def _fast_columns(roles: Roles) -> tuple[list[str], dict[str, pa.DataType], bool]:
    """The columns the fast pass reads, their types, and whether all are numbers (then the file
    can be read block by block straight into numpy: _arrow_stream)."""
    include = [roles.time, *roles.headings] + ([roles.date] if roles.date else [])
    types: dict[str, pa.DataType] = {h: pa.float64() for h in roles.headings}
    types[roles.time] = pa.float64() if roles.time_format == "seconds" else pa.string()
    if roles.date:
        types[roles.date] = pa.string()
    return include, types, all(pa.types.is_float64(t) for t in types.values())


def _read_table(
    p: Path,
    label: str,
    src: _Text,
    sn: _Sniff,
    roles: Roles,
    min_headings: int,
    quote_lines: list[int] | None = None,
) -> FileImport:
    """``quote_lines``: the lines _close_quotes blanked in ``src`` (they are rejected)."""
    include, fast_types, numeric = _fast_columns(roles)
    view = memoryview(src.buf)[src.start :]

    def source() -> Any:
        return pa.BufferReader(pa.py_buffer(view))

    parser = "fast"
    if numeric:
        streamed = _arrow_stream(source(), sn, include, fast_types, src.encoding, view)
        expected = _records_expected(src, sn) if streamed is not None else None
        if expected is not None and streamed.num_rows != expected:
            streamed = None  # a quote ran over line ends: the careful read says which lines
        if streamed is not None:
            return _build(p, label, src, sn, roles, streamed, [], parser, min_headings, quote_lines)
    table: pa.Table | None = None
    invalid: list[_Invalid] = []
    try:
        try:
            table, invalid = _arrow_read(source(), sn, include, fast_types, src.encoding, threads=True)
            if invalid:
                # Threaded parsing does not know the row numbers of bad rows: read again, serially.
                parser = "fast (serial)"
                table, invalid = _arrow_read(source(), sn, include, fast_types, src.encoding, threads=False)
        except pa.ArrowException as exc:
            if _is_long_line_error(exc):
                raise
            table = None
        if table is None:
            parser = "careful"
            str_types = {c: pa.string() for c in include}
            table, invalid = _arrow_read(source(), sn, include, str_types, src.encoding, threads=False)
    except UnicodeError:
        # pyarrow decodes strictly: bytes the encoding does not define (CP1251 has one), a lone
        # UTF-16 surrogate... Decoded once more here, with those bytes replaced.
        if src.encoding == "utf8":
            raise
        return _read_table(p, label, _replaced(src.buf, sn), sn, roles, min_headings, quote_lines)
    except pa.ArrowException as exc:
        if _is_long_line_error(exc):
            long_src = src if src.encoding == "utf8" else _replaced(src.buf, sn)
            found = _find_long_line(long_src.buf, long_src.start, BLOCK_BYTES // 4)
            if found is not None:
                before, length = found
                raise HeadingImportError(
                    label,
                    f"line too long ({length / 1e6:.1f} MB); not a delimited text file?",
                    sn.data_line + before,
                ) from None
            raise HeadingImportError(label, "a line is too long; not a delimited text file?") from None
        raise HeadingImportError(label, f"cannot read as delimited text: {_clip(str(exc), 200)}") from None
    expected = _records_expected(src, sn)
    if expected is not None and table.num_rows + len(invalid) != expected:
        # fewer records than lines: a quote opened on a line ran over its end and took the lines
        # after it as part of one value; those lines are said, never dropped unsaid
        if quote_lines is not None:
            raise HeadingImportError(
                label, "quoted values run over line ends and the lines cannot be told apart", sn.data_line
            )
        fixed, lines = _close_quotes(src, sn)
        return _read_table(p, label, fixed, sn, roles, min_headings, lines)
    return _build(p, label, src, sn, roles, table, invalid, parser, min_headings, quote_lines)


def _unterminated_tail(src: _Text, enc: TextEncoding) -> str:
    """The text of the last line when the file does not end with a line break, else ''."""
    buf = src.buf
    if src.encoding == "utf8" or enc.ascii_compatible:
        if len(buf) and buf[len(buf) - 1 : len(buf)] in (b"\n", b"\r"):
            return ""
        cut = max(buf.rfind(b"\n"), buf.rfind(b"\r")) + 1
        codec = "utf-8" if src.encoding == "utf8" else enc.codec
        return bytes(buf[cut:]).decode(codec, errors="replace").strip()
    # UTF-16/32 read by pyarrow: decode the end of the file (whole code units) to find the last line.
    unit = len("\n".encode(enc.codec))
    body = len(buf) - src.start
    take = min(body, 1 << 16) // unit * unit
    tail = bytes(buf[len(buf) - take :]).decode(enc.codec, errors="replace")
    if not tail or tail[-1] in "\n\r":
        return ""
    cut = max(tail.rfind("\n"), tail.rfind("\r")) + 1
    return tail[cut:].strip()


def _build(
    p: Path,
    label: str,
    src: _Text,
    sn: _Sniff,
    roles: Roles,
    table: pa.Table | _Columns,
    invalid: list[_Invalid],
    parser: str,
    min_headings: int,
    quote_lines: list[int] | None = None,
) -> FileImport:
    n = table.num_rows
    rejected = RejectCounter()
    if quote_lines:
        rejected.add_many(K_QUOTE, quote_lines)
    # Skipped rows (bad field count, whitespace-only lines) shift the table's rows against the lines.
    gaps = sorted(iv.number for iv in invalid if iv.number is not None)
    gap_rows = np.asarray(gaps, dtype=np.int64) - np.arange(len(gaps), dtype=np.int64) - 1
    base = sn.data_line - 1

    def line_of(rows: np.ndarray) -> np.ndarray:
        rows = np.asarray(rows, dtype=np.int64)
        return base + rows + 1 + np.searchsorted(gap_rows, rows, side="right")

    # The last line without a line break and with too few fields was cut off while writing.
    last_num = max((iv.number for iv in invalid if iv.number is not None), default=None)
    tail_text = _unterminated_tail(src, sn.enc)
    extra = len(quote_lines or ())  # read, and rejected: they are blank in the text parsed
    tail_is_invalid = False
    for iv in invalid:
        if not iv.text.strip():
            continue  # whitespace-only line: a blank line
        extra += 1
        line = base + iv.number if iv.number is not None else None
        is_tail = iv.number == last_num and bool(tail_text) and iv.text.strip() == tail_text
        tail_is_invalid |= is_tail
        if is_tail and iv.actual < sn.n_fields:
            rejected.add(K_TRUNC, line)
        else:
            rejected.add(K_FIELDS, line)

    tcol = table.column(roles.time)
    if roles.date:
        tv = date_and_time_from_strings(table.column(roles.date), tcol)
    elif isinstance(tcol, np.ndarray):
        tv = seconds_time(ColumnValues(tcol))
    elif pa.types.is_floating(tcol.type):
        tv = seconds_time(ColumnValues(_to_numpy_f64(tcol)))
    else:
        tv = time_from_strings(tcol, roles.time_format, sn.decimal)
    heads: dict[str, ColumnValues] = {}
    for h in roles.headings:
        col = table.column(h)
        if isinstance(col, np.ndarray):
            heads[h] = ColumnValues(col)
        elif pa.types.is_floating(col.type):
            heads[h] = ColumnValues(_to_numpy_f64(col))
        else:
            heads[h] = numbers_from_strings(col, sn.decimal)
    del table
    # An unterminated last line with an empty or broken value was most likely cut off too.
    truncated_row = None
    if tail_text and not tail_is_invalid and n:
        r = n - 1
        cvs = [tv, *heads.values()]
        flags = [bool(cv.missing_mask()[r]) or bool(cv.nonnum_mask()[r]) for cv in cvs]
        if any(flags) and not all(bool(cv.missing_mask()[r]) for cv in cvs):
            truncated_row = r

    ts_guess, rs_guess = guess_roles(roles.headings)
    details: dict[str, Any] = {
        "encoding": sn.enc.label,
        "encoding_detected": sn.enc.detected,
        "delimiter": sn.delimiter,
        "delimiter_name": _DELIMS.get(sn.delimiter, sn.delimiter),
        "decimal": sn.decimal,
        "header_row": sn.header_line,
        "first_data_line": sn.data_line,
        "skipped_lines": sn.preamble,
        "columns": sn.names,
        "time_column": roles.time,
        "date_column": roles.date,
        "heading_columns": roles.headings,
        "ignored_columns": roles.ignored,
        "roles": role_map(sn.names, roles),
        "roles_from": {"time": roles.time_from, "headings": roles.headings_from},
        "time_format": tv.fmt,
        "time_kind": tv.kind,
        "midnight_rollovers": tv.rollovers,
        "parser": parser,
        "guess": {"ts": ts_guess, "rs": rs_guess},
    }
    warnings: list[str] = []
    return assemble(
        file=str(p),
        label=label,
        fmt="delimited",
        n_rows=n,
        line_of=line_of,
        time_name=roles.time,
        time=tv,
        headings=heads,
        rejected=rejected,
        extra_rows_read=extra,
        details=details,
        warnings=warnings,
        min_headings=min_headings,
        truncated_row=truncated_row,
    )
