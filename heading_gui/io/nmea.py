"""NMEA 0183 heading import, vectorised over the raw bytes of the log.

A 12-hour log of two 10 Hz channels has close to a million lines, so nothing here loops over lines
in Python except for the rare odd line. The file is read once into a byte buffer and handled as
numpy arrays:

* line boundaries come from one scan for ``\\n``; a lone ``\\r`` ends a line too (line ends may
  change anywhere in a log). Only a log that has one is split again, exactly, at every LF, CRLF
  and lone CR: the few lines longer than any sentence, and the lines the fast path leaves over,
  show it cheaply;
* lines of the same length that share one shape with a sample line (machine-written logs are
  nearly all like that) are checked against that shape as 2-D byte blocks and their fields are
  cut at fixed columns (the "template" fast path);
* every other line goes through a general vectorised tokenizer (first ``$``, checksum, address,
  commas), with a per-line Python fallback only for logger timestamps of an unusual shape.

Supported heading sentences: ``--HDT``, ``--HDM``, ``--THS``, ``--HDG``, ``PASHR``, ``PSXN,23``
and ``PSAT,HPR``; time comes from a logger timestamp at the start of each line when the file has
them, otherwise from ZDA/RMC/GGA time marks in the stream (or the sentence's own time field for
PASHR and PSAT,HPR).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided

from ..analysis.units import group_digits, wrap360
from .model import Channel, FileImport, HeadingImportError, RejectCounter, dropped_count

__all__ = ["parse_nmea_bytes", "read_nmea"]

_CHUNK = 1 << 14  # lines per vectorised block: keeps the temporaries in the CPU cache
_US = 1_000_000
_DAY_US = 86_400 * _US
_HALF_DAY_US = _DAY_US // 2
_NONE = np.iinfo(np.int64).min  # "no time" in int64 microsecond arrays
_MAX_SENTENCE = 256  # NMEA allows 82 characters; anything this long is not a sentence
_MAX_FIELD = 24
_HEAD = 48  # bytes looked at from the line start to find the '$' of the sentence
_MIN_TEMPLATE_ROWS = 64  # below this a template costs more than it saves
_TEMPLATES_PER_LENGTH = 4

HEADING_TYPES = ("HDT", "HDM", "THS", "HDG", "PASHR", "PSXN", "PSAT")
TIME_TYPES = ("ZDA", "RMC", "GGA")
_PROPRIETARY = ("PASHR", "PSXN", "PSAT")
_FIELDS: dict[str, tuple[int, ...]] = {
    "HDT": (1,),
    "HDM": (1,),
    "THS": (1, 2),
    "HDG": (1, 2, 3, 4, 5),
    "PASHR": (1, 2, 3),
    "PSXN": (1, 4),
    "PSAT": (1, 2, 3),
    "ZDA": (1, 2, 3, 4),
    "RMC": (1, 9),
    "GGA": (1,),
}

# Reject kinds. Codes index _KINDS; 0 means accepted, -1 "not a heading sentence after all".
_KINDS = [
    "",
    "malformed sentence",
    "bad checksum",
    "missing checksum",
    "empty heading field",
    "unreadable heading field",
    "heading outside [0, 360)",
    "THS mode V (invalid)",
    "THS mode M/S not requested",
    "THS mode A/E not requested",
    "THS mode missing or unknown",
    "HDG without variation",
    "no time available yet",
    "no logger timestamp",
    "unreadable logger timestamp",
    "duplicate time stamp",
    "unreadable time field",
]
(
    OK,
    R_MALFORMED,
    R_BADCS,
    R_NOCS,
    R_EMPTY,
    R_UNREAD,
    R_RANGE,
    R_THS_V,
    R_THS_MS,
    R_THS_AE,
    R_THS_UNK,
    R_HDG_NOVAR,
    R_NOTIME,
    R_NOLOGTS,
    R_BADLOGTS,
    R_DUP,
    R_BADTIME,
) = range(len(_KINDS))
_IGNORE = -1

# Line categories
_BLANK, _COMMENT, _NOTNMEA, _SENTENCE, _MALFORMED = range(5)
# Checksum status per line
_CS_UNKNOWN, _CS_OK, _CS_BAD, _CS_MISSING, _CS_MALFORMED = range(5)
# Reference codes per heading sample
_REF_TRUE, _REF_MAG, _REF_UNKNOWN = range(3)
_REF_NAMES = ("true", "magnetic", "unknown")

_HEX = np.full(256, 255, dtype=np.uint8)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i
_POW10F = 10.0 ** np.arange(24)
_POW10I = 10 ** np.arange(19, dtype=np.int64)


# ---------------------------------------------------------------------------------------------
# byte-buffer helpers


def _scan_byte(buf: np.ndarray, value: int) -> np.ndarray:
    """Positions of one byte value, scanned in cache-sized chunks (a whole-file mask is 1x the file)."""
    step = 1 << 22
    out = []
    for i in range(0, buf.size, step):
        idx = np.flatnonzero(buf[i : i + step] == value)
        if idx.size:
            out.append(idx + i)
    return np.concatenate(out) if out else np.empty(0, dtype=np.int64)


def _rows(buf: np.ndarray, pos: np.ndarray, width: int) -> np.ndarray:
    """``width`` bytes from each position as an (n, width) block; zeros past the end of the buffer."""
    pos = np.asarray(pos, dtype=np.int64)
    n = buf.size
    if width <= 0 or pos.size == 0:
        return np.zeros((pos.size, max(width, 0)), dtype=np.uint8)
    if n >= width:
        view = as_strided(buf, shape=(n - width + 1, width), strides=(1, 1), writeable=False)
        safe = pos <= n - width
        if safe.all():
            return view[pos]
    else:
        view = None
        safe = np.zeros(pos.size, dtype=bool)
    out = np.zeros((pos.size, width), dtype=np.uint8)
    if view is not None and safe.any():
        out[safe] = view[pos[safe]]
    base = max(n - width, 0)
    tail = np.zeros(n - base + width, dtype=np.uint8)
    tail[: n - base] = buf[base:]
    tview = as_strided(tail, shape=(n - base + 1, width), strides=(1, 1), writeable=False)
    uns = ~safe
    out[uns] = tview[np.clip(pos[uns] - base, 0, n - base)]
    return out


def _words(block: np.ndarray, fill: int) -> np.ndarray:
    """A byte block as (rows, w/8) uint64 words, padded with ``fill`` bytes."""
    m, w = block.shape
    if w % 8 or w == 0:
        pad = np.full((m, 8 - w % 8), fill, dtype=block.dtype)
        block = np.concatenate([block, pad], axis=1)
    return np.ascontiguousarray(block).view(np.uint64)


# numpy's axis=1 reductions cost ~30 ns per row whatever the width; a loop over 64-bit columns
# is several times faster for the narrow blocks used here.


def _all_rows(ok: np.ndarray) -> np.ndarray:
    """Row-wise all() of a boolean block."""
    words = _words(ok, 1)
    ones = np.uint64(0x0101010101010101)
    acc = words[:, 0] == ones
    for j in range(1, words.shape[1]):
        acc &= words[:, j] == ones
    return acc


def _xor_rows(block: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """XOR of the masked bytes of each row (the NMEA checksum), folded from 64-bit words."""
    words = _words(block if mask is None else block * mask, 0)
    acc = words[:, 0].copy()
    for j in range(1, words.shape[1]):
        acc ^= words[:, j]
    words = acc
    words ^= words >> np.uint64(32)
    words ^= words >> np.uint64(16)
    words ^= words >> np.uint64(8)
    return (words & np.uint64(0xFF)).astype(np.int16)


_LITTLE = sys.byteorder == "little"


class _WordView:
    """Bytes at fixed columns of a row block, read through 64-bit words.

    One contiguous copy of a word column serves all the bytes in it: extracting a byte is a
    shift and a mask on 8-byte integers instead of a strided pass over the whole block.
    """

    def __init__(self, block: np.ndarray) -> None:
        self.words = _words(block, 0)
        self._cols: dict[int, np.ndarray] = {}

    def _col(self, j: int) -> np.ndarray:
        col = self._cols.get(j)
        if col is None:
            col = self._cols[j] = np.ascontiguousarray(self.words[:, j])
        return col

    def byte(self, c: int) -> np.ndarray:
        shift = 8 * (c & 7) if _LITTLE else 8 * (7 - (c & 7))
        return (self._col(c >> 3) >> np.uint64(shift)) & np.uint64(0xFF)

    def number(self, cols_weights: Sequence[tuple[int, int]]) -> np.ndarray:
        """sum(digit(c) * w) over checked digit columns, as int64."""
        acc = np.zeros(self.words.shape[0], dtype=np.uint64)
        for c, w in cols_weights:
            shift = 8 * (c & 7) if _LITTLE else 8 * (7 - (c & 7))
            d = (self._col(c >> 3) >> np.uint64(shift)) & np.uint64(0x0F)
            if w != 1:
                d *= np.uint64(w)
            acc += d
        return acc.view(np.int64)


def _pack_key(block: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """Up to 8 address bytes per row packed big-endian into uint64 (bytes past ``lens`` zeroed)."""
    m = block.shape[0]
    b = np.zeros((m, 8), dtype=np.uint8)
    w = min(8, block.shape[1])
    b[:, :w] = block[:, :w]
    b[np.arange(8) >= lens[:, None]] = 0
    return b.view(">u8").ravel().astype(np.uint64)


def _key_name(key: int) -> str:
    return int(key).to_bytes(8, "big").rstrip(b"\0").decode("latin-1")


# ---------------------------------------------------------------------------------------------
# numbers


@dataclass
class _Dec:
    value: np.ndarray  # float64
    mant: np.ndarray  # int64: the digits as one integer
    nfrac: np.ndarray  # digits after the decimal point
    nint: np.ndarray  # digits before it
    neg: np.ndarray
    status: np.ndarray  # 0 ok, 1 empty, 2 unreadable


def _lens_mask(lens: np.ndarray, width: int) -> np.ndarray:
    """(n, width) uint8 mask of the first ``lens`` columns of each row, gathered from a small table."""
    table = np.tri(width + 1, width, -1, dtype=np.uint8)
    return table[np.clip(lens, 0, width)]


def _parse_decimal(field: np.ndarray, lens: np.ndarray) -> _Dec:
    """Parse fixed-width byte fields as decimals ([+-]digits[.digits]), exactly like ``float()``.

    The digits are summed as an exact integer (float64 is exact below 2**53) and divided once by a
    power of ten, which IEEE division rounds correctly, so the result equals ``float(text)``.
    Works on the transposed block so that every operation runs along the long axis.
    """
    m, fw = field.shape
    lens = np.minimum(lens.astype(np.int64), fw)
    if fw == 0 or m == 0:
        z = np.zeros(m, dtype=np.int64)
        st = np.where(lens > 0, 2, 1).astype(np.int8) if fw else np.ones(m, dtype=np.int8)
        return _Dec(np.zeros(m), z, z, z, np.zeros(m, bool), st)
    ft = np.ascontiguousarray(field.T)
    col = np.arange(fw)[:, None]
    inside = col < lens[None, :]
    dig = ft - np.uint8(48)
    isd = (dig < 10) & inside
    isdot = (ft == 46) & inside
    c0 = ft[0]
    nonempty = lens > 0
    neg = (c0 == 45) & nonempty
    hassign = neg | ((c0 == 43) & nonempty)
    illegal = inside & ~(isd | isdot)
    illegal[0] &= ~hassign
    ndig = isd.sum(axis=0)
    ndot = isdot.sum(axis=0)
    nbad = illegal.sum(axis=0)
    hasdot = ndot > 0
    p = np.where(hasdot, (isdot * col).sum(axis=0), lens)  # the dot's column (when there is one)
    expo = lens[None, :] - 1 - col - (hasdot[None, :] & (col < p[None, :]))
    np.clip(expo, 0, 23, out=expo)
    mant_f = np.where(isd, dig * _POW10F[expo], 0.0).sum(axis=0)
    nfrac = np.where(hasdot, lens - p - 1, 0)
    value = mant_f / _POW10F[np.clip(nfrac, 0, 23)]
    value = np.where(neg, -value, value)
    status = np.where(
        ~nonempty, 1, np.where((nbad > 0) | (ndot > 1) | (ndig == 0) | (ndig > 15), 2, 0)
    ).astype(np.int8)
    # an unreadable field's digits (more than 15, or shifted by stray characters) may not fit an int64
    mant = np.where(status == 0, mant_f, 0.0).astype(np.int64)
    return _Dec(value, mant, nfrac, p - hassign, neg, status)


def _fixed_dec(mant: np.ndarray, nfrac: int, nint: int, neg: bool) -> _Dec:
    """Decimals that all share one layout (template rows): only the digits differ."""
    m = mant.size
    value = mant / _POW10F[nfrac]
    if neg:
        value = -value
    full = np.full
    return _Dec(
        value, mant, full(m, nfrac, np.int64), full(m, nint, np.int64), full(m, neg), np.zeros(m, np.int8)
    )


def _tod_us(dec: _Dec) -> tuple[np.ndarray, np.ndarray]:
    """hhmmss[.s...] fields -> (microseconds of day, ok)."""
    ok = (dec.status == 0) & ~dec.neg & (dec.nint == 6) & (dec.nfrac <= 9)
    nfrac = np.where(ok, dec.nfrac, 0)
    scale = _POW10I[nfrac]
    ip = dec.mant // scale
    fp = dec.mant % scale
    frac_us = np.where(
        nfrac <= 6, fp * _POW10I[np.clip(6 - nfrac, 0, 6)], fp // _POW10I[np.clip(nfrac - 6, 0, 9)]
    )
    hh, mm, ss = ip // 10000, (ip // 100) % 100, ip % 100
    ok &= (hh < 24) & (mm < 60) & (ss <= 60)
    return ((hh * 3600 + mm * 60 + ss) * _US + frac_us), ok


def _days_from_civil(y: np.ndarray, m: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Days since 1970-01-01 of proleptic Gregorian dates (H. Hinnant's algorithm)."""
    y = y - (m <= 2)
    era = np.floor_divide(y, 400)
    yoe = y - era * 400
    doy = (153 * ((m + 9) % 12) + 2) // 5 + d - 1
    doe = yoe * 365 + yoe // 4 - yoe // 100 + doy
    return era * 146097 + doe - 719468


def _valid_date(y: np.ndarray, m: np.ndarray, d: np.ndarray) -> np.ndarray:
    leap = (y % 4 == 0) & ((y % 100 != 0) | (y % 400 == 0))
    mdays = np.array([31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31])[np.clip(m - 1, 0, 11)]
    mdays = mdays + ((m == 2) & leap)
    return (m >= 1) & (m <= 12) & (d >= 1) & (d <= mdays)


def _full_year(y: np.ndarray) -> np.ndarray:
    # two-digit years (seen in the wild in ZDA, always in RMC): 80..99 -> 19xx, else 20xx
    return np.where(y < 80, y + 2000, np.where(y < 100, y + 1900, y))


# ---------------------------------------------------------------------------------------------
# logger timestamps

_SEP = rb"[ \t,;]+"
_ISO_RE = re.compile(
    rb"(\d{4})-(\d{2})-(\d{2})[T ](\d{2}):(\d{2}):(\d{2})(?:[.,](\d{1,12}))?(Z|[+-]\d{2}(?::?\d{2})?)?" + _SEP
)
_EPOCH_RE = re.compile(rb"(\d{9,10})(?:\.(\d{1,12}))?" + _SEP)
_TOD_RE = re.compile(rb"(\d{2}):(\d{2}):(\d{2})(?:[.,](\d{1,12}))?" + _SEP)


def _frac_us_py(frac: bytes | None) -> int:
    if not frac:
        return 0
    return int(frac[:6].ljust(6, b"0"))  # digits past microseconds are cut, as datetime does


def _prefix_slow(pre: bytes) -> tuple[int, str] | None:
    """One logger timestamp -> (microseconds, "epoch" | "relative"), or None if it is not one."""
    m = _ISO_RE.fullmatch(pre)
    if m:
        y, mo, d, hh, mi, ss = (int(g) for g in m.groups()[:6])
        try:
            dt = datetime(y, mo, d, hh, mi, ss, tzinfo=UTC)
        except ValueError:
            return None
        off = 0
        tz = m.group(8)
        if tz and tz != b"Z":
            digits = tz[1:].replace(b":", b"")
            th, tm = int(digits[:2]), int(digits[2:4] or b"0")
            if th > 23 or tm > 59:
                return None
            off = (th * 3600 + tm * 60) * (1 if tz[:1] == b"+" else -1)
        secs = int(dt.timestamp()) - off
        return secs * _US + _frac_us_py(m.group(7)), "epoch"
    m = _EPOCH_RE.fullmatch(pre)
    if m:
        return int(m.group(1)) * _US + _frac_us_py(m.group(2)), "epoch"
    m = _TOD_RE.fullmatch(pre)
    if m:
        hh, mi, ss = (int(g) for g in m.groups()[:3])
        if hh > 23 or mi > 59 or ss > 59:
            return None
        return (hh * 3600 + mi * 60 + ss) * _US + _frac_us_py(m.group(4)), "relative"
    return None


@dataclass
class _PrefixFormat:
    """The shape of one logger timestamp (digits at fixed columns) for vectorised parsing."""

    kind: str  # "iso" | "epoch" | "tod"
    label: str
    width: int
    lo: np.ndarray  # per column: allowed bytes are lo..lo+span
    span: np.ndarray
    digit_cols: np.ndarray
    weights: np.ndarray  # (n digit cols, n fields) of powers of ten
    fields: tuple[str, ...]
    tz_sign: int
    fast: tuple[tuple[int, int], ...]  # (column, microseconds per unit) of the fast digits
    slow_spans: tuple[tuple[int, int], ...]  # column ranges holding all the other digits
    _bases: dict[bytes, tuple[int, bool]] = field(default_factory=dict)

    @classmethod
    def from_sample(cls, pre: bytes) -> _PrefixFormat | None:
        kind, names, m = "", (), None
        for k, rx, nm in (
            ("iso", _ISO_RE, ("year", "month", "day", "hh", "mm", "ss", "frac", "tz")),
            ("epoch", _EPOCH_RE, ("sec", "frac")),
            ("tod", _TOD_RE, ("hh", "mm", "ss", "frac")),
        ):
            m = rx.fullmatch(pre)
            if m:
                kind, names = k, nm
                break
        if m is None:
            return None
        width = len(pre)
        lo = np.frombuffer(pre, dtype=np.uint8).copy()
        span = np.zeros(width, dtype=np.uint8)
        groups: dict[str, list[int]] = {}
        tz_sign = 0
        for gi, name in enumerate(names, start=1):
            a, b = m.span(gi)
            if a < 0:
                continue
            if name == "tz":
                text = pre[a:b]
                if text == b"Z":
                    continue
                tz_sign = 1 if text[:1] == b"+" else -1
                digit_pos = [a + i for i in range(1, b - a) if pre[a + i : a + i + 1] != b":"]
                groups["tzh"] = digit_pos[:2]
                if digit_pos[2:4]:
                    groups["tzm"] = digit_pos[2:4]
            else:
                groups[name] = list(range(a, b))
        if kind == "iso":
            # the date as one number, so that it is checked and converted once per day, not per line
            groups["ymd"] = groups["year"] + groups["month"] + groups["day"]
        fields = tuple(groups)
        digit_cols = np.array(sorted({c for cols in groups.values() for c in cols}), dtype=np.int64)
        where = {c: i for i, c in enumerate(digit_cols.tolist())}
        weights = np.zeros((digit_cols.size, len(fields)))
        for fi, (fname, cols) in enumerate(groups.items()):
            for i, c in enumerate(cols):
                if fname == "frac":
                    w = 10.0 ** (5 - i) if i < 6 else 0.0  # digits past microseconds are cut
                else:
                    w = 10.0 ** (len(cols) - 1 - i)
                weights[where[c], fi] = w
        lo[digit_cols] = 48
        span[digit_cols] = 9
        # Seconds and fractions change from line to line; everything else (date, hour, minute,
        # offset; leading epoch digits) changes rarely, so it is decoded once per run of lines.
        if kind == "epoch":
            sec = groups["sec"]
            fast = {c: 10 ** (len(sec[-2:]) - 1 - i) * _US for i, c in enumerate(sec[-2:])}
        else:
            fast = {c: 10 ** (1 - i) * _US for i, c in enumerate(groups["ss"])}
        for i, c in enumerate(groups.get("frac", [])[:6]):
            fast[c] = 10 ** (5 - i)
        busy = set(fast) | set(groups.get("frac", []))
        slow = [c for c in digit_cols.tolist() if c not in busy]
        slow_spans: list[tuple[int, int]] = []
        for c in slow:  # contiguous ranges of slow columns not interrupted by fast ones
            if slow_spans and not any(slow_spans[-1][1] <= x < c for x in busy):
                slow_spans[-1] = (slow_spans[-1][0], c + 1)
            else:
                slow_spans.append((c, c + 1))
        label = {"iso": "ISO 8601 date and time", "epoch": "POSIX seconds", "tod": "time of day only"}[kind]
        if kind == "iso":
            tz = m.group(8)
            label += ", UTC" if tz == b"Z" else (", with UTC offset" if tz else ", no zone (UTC)")
        return cls(
            kind, label, width, lo, span, digit_cols, weights, fields, tz_sign,
            tuple(fast.items()), tuple(slow_spans),
        )  # fmt: skip

    def check(self, block: np.ndarray) -> np.ndarray:
        """Rows of ``block`` (n, width) that have this exact shape."""
        return _all_rows((block - self.lo) <= self.span)

    def fast_values(self, block: np.ndarray, view: _WordView | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Rows that passed check(), in file order -> (microseconds, ok).

        ``block`` may be wider than the prefix (a whole line); ``view`` is its word view.
        """
        m = block.shape[0]
        if m == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
        change = np.zeros(m - 1, dtype=bool)
        for a, b in self.slow_spans:
            keys = _words(block[:, a:b], 0)
            for j in range(keys.shape[1]):
                change |= keys[1:, j] != keys[:-1, j]
        run = np.concatenate(([0], np.flatnonzero(change) + 1))
        if view is None:
            view = _WordView(np.ascontiguousarray(block[:, : (self.width + 7) // 8 * 8]))
        fast = view.number(self.fast)
        # the slow part is the same for a whole run of lines: decode it once per distinct value
        base = np.empty(run.size, dtype=np.int64)
        ok_run = np.empty(run.size, dtype=bool)
        zeros = bytes(48 for _ in self.fast)
        for i, row in enumerate(run.tolist()):
            raw = bytearray(block[row, : self.width].tobytes())
            for (c, _), z in zip(self.fast, zeros, strict=True):
                raw[c] = z
            key = bytes(raw)
            hit = self._bases.get(key)
            if hit is None:
                res = _prefix_slow(key)
                hit = (res[0], True) if res is not None else (0, False)
                if len(self._bases) > 4096:
                    self._bases.clear()
                self._bases[key] = hit
            base[i], ok_run[i] = hit
        reps = np.diff(np.append(run, m))
        us = np.repeat(base, reps) + fast
        ok = np.repeat(ok_run, reps)
        if self.kind != "epoch":
            ok &= view.byte(self.fast[0][0]) <= ord("5")  # seconds 00..59
        return us, ok

    def values(self, block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows that passed check() -> (microseconds, ok). Epoch for iso/epoch, of day for tod."""
        digits = (block[:, self.digit_cols] - np.uint8(48)).astype(np.float64)
        v = (digits @ self.weights).astype(np.int64)
        return self.from_values({name: v[:, i] for i, name in enumerate(self.fields)}, block.shape[0])

    def from_values(self, f: dict[str, np.ndarray], m: int) -> tuple[np.ndarray, np.ndarray]:
        zero = np.zeros(m, dtype=np.int64)
        frac = f.get("frac", zero)
        if self.kind == "epoch":
            return f["sec"] * _US + frac, np.ones(m, dtype=bool)
        hh, mm, ss = f["hh"], f["mm"], f["ss"]
        ok = (hh <= 23) & (mm <= 59) & (ss <= 59)
        if self.kind == "tod":
            return (hh * 3600 + mm * 60 + ss) * _US + frac, ok
        ymd = f["ymd"]
        if m == 0:
            return zero, ok
        run = np.concatenate(([0], np.flatnonzero(ymd[1:] != ymd[:-1]) + 1))
        val = ymd[run]
        y, mo, d = val // 10000, (val // 100) % 100, val % 100
        reps = np.diff(np.append(run, m))
        days = np.repeat(_days_from_civil(y, mo, d), reps)
        ok &= np.repeat(_valid_date(y, mo, d), reps)
        secs = days * 86400 + hh * 3600 + mm * 60 + ss
        if self.tz_sign:
            tzh, tzm = f.get("tzh", zero), f.get("tzm", zero)
            ok &= (tzh <= 23) & (tzm <= 59)
            secs -= self.tz_sign * (tzh * 3600 + tzm * 60)
        return secs * _US + frac, ok


# ---------------------------------------------------------------------------------------------
# full-line templates (the fast path)

_NUM_RE = re.compile(rb"([+-]?)(\d*)(\.?)(\d*)")
_CLS_LETTER = (65, 122 - 65)  # 'A'..'z': a letter-valued field (T, M, A, E, W...)
_CLS_HEX = (48, ord("f") - 48)


@dataclass
class _LineTemplate:
    """The shape of one machine-written line; rows with the same shape are parsed at fixed columns."""

    length: int
    width: int  # length rounded up to 8
    lo: np.ndarray
    span: np.ndarray
    dcol: int
    prefix: _PrefixFormat | None
    addr: tuple[int, int]  # address columns [a, b)
    talker_cols: tuple[int, ...]  # address columns that vary (standard talker)
    star: int
    fields: list[tuple[int, int]]  # field k -> columns [a, b), field 0 is the address
    # field k -> (digit columns with their weights, nfrac, nint, negative)
    numeric: dict[int, tuple[tuple[tuple[int, int], ...], int, int, bool]]
    body_mask: np.ndarray
    _tiles: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @classmethod
    def from_sample(cls, raw: bytes) -> _LineTemplate | None:
        """Template from one raw line (line ending included: it is checked like any literal)."""
        line = raw.rstrip(b" \t\r")
        n = len(line)
        if b"\r" in raw[n:].rstrip(b"\r"):
            return None  # a CR before a blank ends a line by itself: never inside a template
        dcol = -1
        for i, c in enumerate(line[:_HEAD]):
            if c in (36, 33):
                dcol = i
                break
        if dcol < 0 or n < dcol + 6 or n > _MAX_SENTENCE + _HEAD:
            return None
        prefix = None
        if dcol > 0:
            prefix = _PrefixFormat.from_sample(line[:dcol])
            if prefix is None:
                return None
        star = n - 3
        if line[star] != 42 or _HEX[line[star + 1]] > 15 or _HEX[line[star + 2]] > 15:
            return None
        body = line[dcol + 1 : star]
        if b"*" in body or b"$" in body or any(c < 32 or c > 126 for c in body):
            return None
        parts = body.split(b",")
        addr = parts[0]
        if len(parts) < 2 or not (2 <= len(addr) <= 8) or not addr.isalnum():
            return None
        width = (len(raw) + 7) // 8 * 8
        lo = np.zeros(width, dtype=np.uint8)
        span = np.full(width, 255, dtype=np.uint8)
        lo[: len(raw)] = np.frombuffer(raw, dtype=np.uint8)
        span[: len(raw)] = 0
        if prefix is not None:
            lo[:dcol] = prefix.lo
            span[:dcol] = prefix.span
        fields = []
        pos = dcol + 1
        for part in parts:
            fields.append((pos, pos + len(part)))
            pos += len(part) + 1
        talker: tuple[int, ...] = ()
        a0 = dcol + 1
        if len(addr) == 5 and addr[:1] != b"P":
            talker = (a0, a0 + 1)
            for c in talker:
                lo[c], span[c] = 65, 90 - 65  # 'A'..'Z'
        numeric: dict[int, tuple[tuple[tuple[int, int], ...], int, int, bool]] = {}
        for k, (a, b) in enumerate(fields[1:], start=1):
            for c in range(a, b):
                ch = line[c]
                if 48 <= ch <= 57:
                    lo[c], span[c] = 48, 9
                elif 65 <= ch <= 122:
                    lo[c], span[c] = _CLS_LETTER
            m = _NUM_RE.fullmatch(line[a:b])
            if m and m.group(2) + m.group(4) and len(m.group(2) + m.group(4)) <= 15:
                digits = [c for c in range(a, b) if 48 <= line[c] <= 57]
                cw = tuple((c, 10 ** (len(digits) - 1 - i)) for i, c in enumerate(digits))
                numeric[k] = (cw, len(m.group(4)), len(m.group(2)), m.group(1) == b"-")
        for c in (star + 1, star + 2):
            lo[c], span[c] = _CLS_HEX
        body_mask = np.zeros(width, dtype=np.uint8)
        body_mask[dcol + 1 : star] = 1
        return cls(
            n, width, lo, span, dcol, prefix, (a0, a0 + len(addr)), talker, star, fields, numeric, body_mask
        )

    def check(self, block: np.ndarray) -> np.ndarray:
        # flat operands: a broadcast over rows of ~48 bytes runs numpy's inner loop per row
        m = block.shape[0]
        lo, span = self._tiled()[:2]
        size = m * self.width
        diff = np.subtract(block.reshape(-1), lo[:size])
        return _all_rows(np.less_equal(diff, span[:size]).reshape(m, self.width))

    def checksum(self, block: np.ndarray) -> np.ndarray:
        m = block.shape[0]
        mask = self._tiled()[2]
        body = np.multiply(block.reshape(-1), mask[: m * self.width]).reshape(m, self.width)
        return _xor_rows(body, None)

    def _tiled(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._tiles is None:
            self._tiles = (
                np.tile(self.lo, _CHUNK),
                np.tile(self.span, _CHUNK),
                np.tile(self.body_mask, _CHUNK),
            )
        return self._tiles


# ---------------------------------------------------------------------------------------------
# sentence parsers: fields -> heading or time records


@dataclass
class _Fields:
    """Field k of a set of sentences as (bytes block, lengths, present), and parsed as a decimal."""

    get: Callable[[int], tuple[np.ndarray, np.ndarray, np.ndarray]]
    n: int
    fast_dec: Callable[[int], _Dec | None] | None = None

    def dec(self, k: int) -> _Dec:
        if self.fast_dec is not None:
            d = self.fast_dec(k)
            if d is not None:
                return d
        blk, lens, _ = self.get(k)
        return _parse_decimal(blk, lens)


def _field_is(fields: _Fields, k: int, text: bytes) -> np.ndarray:
    blk, lens, present = fields.get(k)
    ok = present & (lens == len(text))
    if blk.shape[1] < len(text):
        return np.zeros(fields.n, dtype=bool)
    return ok & (blk[:, : len(text)] == np.frombuffer(text, dtype=np.uint8)).all(axis=1)


def _char(fields: _Fields, k: int) -> np.ndarray:
    """First byte of field k when the field is exactly one byte long, else 0."""
    blk, lens, present = fields.get(k)
    if blk.shape[1] == 0:
        return np.zeros(fields.n, dtype=np.uint8)
    return np.where(present & (lens == 1), blk[:, 0], np.uint8(0))


def _heading_field(fields: _Fields, k: int) -> tuple[np.ndarray, np.ndarray]:
    _, _, present = fields.get(k)
    dec = fields.dec(k)
    code = np.full(fields.n, OK, dtype=np.int8)
    if dec.status.any():
        code[dec.status == 2] = R_UNREAD
        code[dec.status == 1] = R_EMPTY
    if not present.all():
        code[~present] = R_MALFORMED
    val = dec.value
    out = (val < 0) | (val >= 360)
    if out.any():
        code[(code == OK) & out & (val != 360.0)] = R_RANGE
        val = np.where(val == 360.0, 0.0, val)
    if dec.neg.any():
        val = val + 0.0  # turns -0.0 into 0.0
    return val, code


@dataclass
class _HeadRec:
    line: np.ndarray  # line index (0-based)
    sid: np.ndarray  # sentence address id
    heading: np.ndarray
    alt: np.ndarray | None  # HDG: the magnetic heading (sensor + deviation); NaN otherwise
    code: np.ndarray
    ref: np.ndarray
    own_us: np.ndarray | None  # the sentence's own time of day (PASHR, PSAT), _NONE if absent


@dataclass
class _TimeRec:
    line: np.ndarray
    sod_us: np.ndarray
    days: np.ndarray  # -1 if the sentence carries no date
    code: np.ndarray  # OK, R_BADTIME, or _IGNORE for an empty time field


def _parse_heading(typ: str, f: _Fields, modes: str) -> tuple[np.ndarray, ...]:
    n = f.n
    alt: np.ndarray | None = None
    own: np.ndarray | None = None
    ref = np.full(n, _REF_TRUE, dtype=np.int8)
    if typ in ("HDT", "HDM"):
        hdg, code = _heading_field(f, 1)
        if typ == "HDM":
            ref[:] = _REF_MAG
    elif typ == "THS":
        hdg, code = _heading_field(f, 1)
        mode = _char(f, 2)
        ok = code == OK
        allowed = np.frombuffer(modes.encode(), dtype=np.uint8)
        known = np.isin(mode, np.frombuffer(b"AEMSV", dtype=np.uint8))
        code[ok & ~known] = R_THS_UNK
        code[ok & (mode == ord("V"))] = R_THS_V
        notreq = ok & known & (mode != ord("V")) & ~np.isin(mode, allowed)
        code[notreq & np.isin(mode, np.frombuffer(b"MS", dtype=np.uint8))] = R_THS_MS
        code[notreq & np.isin(mode, np.frombuffer(b"AE", dtype=np.uint8))] = R_THS_AE
    elif typ == "HDG":
        hdg, code = _heading_field(f, 1)
        total = hdg.copy()
        mag = hdg.copy()
        has_var = np.zeros(n, dtype=bool)
        for kv, kf in ((2, 3), (4, 5)):
            _, _, present = f.get(kv)
            dec = f.dec(kv)
            flag = _char(f, kf)
            given = present & (dec.status != 1)
            sign = np.where(flag == ord("E"), 1.0, np.where(flag == ord("W"), -1.0, np.nan))
            bad = given & ((dec.status == 2) | np.isnan(sign) | dec.neg)
            code[(code == OK) & bad] = R_MALFORMED
            corr = np.where(given & ~bad, dec.value * np.nan_to_num(sign), 0.0)
            total += corr
            if kv == 2:
                mag += corr
            else:
                has_var = given & ~bad
        hdg = wrap360(total)
        alt = wrap360(mag)
        ref[~has_var] = _REF_MAG
    elif typ == "PASHR":
        blk, lens, present = f.get(1)
        # Ashtech's $PASHR,ATT / POS / ... share the address but are other messages. The block has
        # no column at all when the time field is empty in every row of it.
        lead = (blk[:, 0] if blk.shape[1] else np.zeros(n, dtype=np.uint8)) | 32
        alpha = present & (lens > 0) & (lead >= ord("a")) & (lead <= ord("z"))
        hdg, code = _heading_field(f, 2)
        own_t, ok_t = _tod_us(f.dec(1))
        own = np.where(ok_t, own_t, _NONE)
        ref[_char(f, 3) != ord("T")] = _REF_UNKNOWN
        code[alpha] = _IGNORE
    elif typ == "PSXN":
        hdg, code = _heading_field(f, 4)
        code[~_field_is(f, 1, b"23")] = _IGNORE
    elif typ == "PSAT":
        hdg, code = _heading_field(f, 3)
        own_t, ok_t = _tod_us(f.dec(2))
        own = np.where(ok_t, own_t, _NONE)
        code[~_field_is(f, 1, b"HPR")] = _IGNORE
    else:  # pragma: no cover - callers only pass heading types
        raise AssertionError(typ)
    return hdg, alt, code, ref, own


def _parse_time(typ: str, f: _Fields) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    _, _, present = f.get(1)
    dec = f.dec(1)
    sod, ok = _tod_us(dec)
    code = np.where(ok, OK, np.where(present & (dec.status == 1) | ~present, _IGNORE, R_BADTIME))
    days = np.full(f.n, -1, dtype=np.int64)
    if typ == "ZDA":
        parts = []
        for k in (2, 3, 4):
            _, _, pr = f.get(k)
            d = f.dec(k)
            parts.append(np.where((d.status == 0) & pr & ~d.neg & (d.nfrac == 0), d.mant, -1))
        day, month, year = parts
        year = _full_year(year)
        good = (day >= 0) & (month >= 0) & (year >= 0)
        good &= _valid_date(year, month, day)
        days = np.where(good, _days_from_civil(year, month, day), -1)
    elif typ == "RMC":
        _, _, pr = f.get(9)
        d = f.dec(9)
        v = d.mant
        good = (d.status == 0) & pr & (d.nint == 6) & (d.nfrac == 0) & ~d.neg
        day, month, year = v // 10000, (v // 100) % 100, _full_year(v % 100)
        good &= _valid_date(year, month, day)
        days = np.where(good, _days_from_civil(year, month, day), -1)
    return sod, days, code.astype(np.int8)


# ---------------------------------------------------------------------------------------------
# the parser


def _lone_cr(buf: np.ndarray, cr: np.ndarray) -> np.ndarray:
    """The CRs of ``cr`` that end a line by themselves: followed by a byte other than LF or CR (a
    run of CRs before an LF, as a doubled text-mode conversion writes, is part of that line end; a
    CR that ends the buffer ends its last line anyway)."""
    cr = cr[cr + 1 < buf.size]
    nxt = buf[cr + 1]
    return cr[(nxt != 10) & (nxt != 13)]


def _holds_lone_cr(data: bytes, starts: np.ndarray, ends: np.ndarray) -> bool:
    """Whether one of the byte ranges [start, end) (a few) holds a lone CR (see _lone_cr)."""
    for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
        p = data.find(b"\r", s, e)
        while p >= 0:
            if p + 1 < len(data) and data[p + 1] not in (10, 13):
                return True
            p = data.find(b"\r", p + 1, e)
    return False


class _Parser:
    def __init__(
        self, data: bytes, file: str, modes: str, force_generic: bool, exact_eol: bool = False
    ) -> None:
        self.file = file
        self.modes = modes
        self.force_generic = force_generic
        self.exact_eol = exact_eol
        self.details: dict[str, Any] = {}
        self.warnings: list[str] = []
        self._prepare_buffer(data)
        self.names: dict[int, int] = {}  # address key -> sid
        self.name_list: list[str] = []
        # heading results by line (compact: a 12-hour log has a million lines)
        self.hcode = np.full(self.n, -2, dtype=np.int8)  # -2: not a heading sentence
        self.hdg = np.full(self.n, np.nan)
        self.href = np.zeros(self.n, dtype=np.int8)
        self.halt: np.ndarray | None = None
        self.hown: np.ndarray | None = None
        self.time: list[_TimeRec] = []
        self.prefix_labels: dict[str, int] = {}

    # -- buffer and lines --------------------------------------------------------------------

    def _prepare_buffer(self, data: bytes) -> None:
        if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
            # a log saved as UTF-16 by a Windows tool: NMEA is ASCII, so transcode once
            data = data.decode("utf-16", errors="replace").encode("ascii", errors="replace")
            self.details["encoding"] = "UTF-16 (converted)"
        offset = 3 if data[:3] == b"\xef\xbb\xbf" else 0
        if offset:
            self.details["bom"] = "UTF-8"
        buf = np.frombuffer(data, dtype=np.uint8)
        self.data = data
        self.buf = buf
        nl = _scan_byte(buf, 10)
        if not self.exact_eol and nl.size:
            # A log whose line ends change to CR halfway is one "line" of thousands of sentences
            # from there: a line longer than any sentence is looked into before any parsing.
            most = _MAX_SENTENCE + _HEAD
            long = np.flatnonzero(np.diff(nl) > most + 1)
            a, z = nl[long] + 1, nl[long + 1]
            if nl[0] - offset > most:
                a, z = np.append(a, offset), np.append(z, nl[0])
            if buf.size - nl[-1] - 1 > most:
                a, z = np.append(a, nl[-1] + 1), np.append(z, buf.size)
            self.exact_eol = a.size > 0 and _holds_lone_cr(data, a, z)
        eol_label = None
        if self.exact_eol or nl.size == 0:
            # every LF, and every lone CR: the exact line ends of a log whose line ends change
            lone = _lone_cr(buf, _scan_byte(buf, 13))
            n_crlf = int(np.count_nonzero(buf[nl[nl > 0] - 1] == 13)) if nl.size else 0
            end_cr = int(buf.size > 0 and buf[-1] == 13)  # ends the last line, though no lone CR
            kinds = {"LF": nl.size - n_crlf, "CRLF": n_crlf, "CR": lone.size + end_cr}
            found = [k for k, v in kinds.items() if v]
            if len(found) > 1:
                eol_label = "mixed (" + ", ".join(f"{k} {group_digits(kinds[k])}" for k in found) + ")"
            elif found:
                eol_label = found[0]
            if lone.size:
                nl = np.sort(np.concatenate((nl, lone)))
        pos_t = np.int32 if buf.size < 2**31 - 1 else np.int64  # halves these two arrays
        starts = np.empty(nl.size + 1, dtype=pos_t)
        starts[0] = offset
        np.add(nl, 1, out=starts[1:], casting="unsafe")
        ends = np.empty(nl.size + 1, dtype=pos_t)
        ends[:-1] = nl
        ends[-1] = buf.size
        if starts[-1] >= buf.size and starts.size > 1:
            starts, ends = starts[:-1], ends[:-1]
        # line ends still include CR and trailing blanks: templates check them as literals, and
        # the general path strips them for its own (few) lines
        self.starts, self.ends = starts, ends
        self.n = starts.size
        head = data[:65536]
        if eol_label is not None:
            self.details["line_endings"] = eol_label
        else:
            self.details["line_endings"] = "CRLF" if head.count(b"\r\n") * 2 > head.count(b"\n") else "LF"
        self.cat = np.full(self.n, _BLANK, dtype=np.int8)
        self.sid = np.full(self.n, -1, dtype=np.int32)
        self.cs = np.full(self.n, _CS_UNKNOWN, dtype=np.int8)
        self.tlog = np.full(self.n, _NONE, dtype=np.int64)
        self.tlog_st = np.zeros(self.n, dtype=np.int8)  # 0 none, 1 epoch, 2 relative, 3 unreadable

    def _register(self, keys: np.ndarray) -> np.ndarray:
        uniq, inv = np.unique(keys, return_inverse=True)
        ids = np.empty(uniq.size, dtype=np.int32)
        for i, k in enumerate(uniq.tolist()):
            sid = self.names.get(k)
            if sid is None:
                sid = len(self.name_list)
                self.names[k] = sid
                self.name_list.append(_key_name(k))
            ids[i] = sid
        return ids[inv.ravel()]

    def _count_prefix(self, label: str, m: int) -> None:
        self.prefix_labels[label] = self.prefix_labels.get(label, 0) + m

    def _sentence_type(self, sid: int) -> str | None:
        name = self.name_list[sid]
        if name in _PROPRIETARY:
            return name
        if len(name) == 5 and name[0] != "P" and name[2:] in _FIELDS:
            return name[2:]
        return None

    # -- fast path ----------------------------------------------------------------------------

    def _template_pass(self, lo: int, hi: int) -> np.ndarray:
        """Handle lines that share a shape with a sample line; returns the lines left over.

        Works through the file in order, one block of lines at a time, so that the bytes of a
        block are still in the CPU cache for every template tried on it.
        """
        templates: dict[int, list[_LineTemplate]] = {}
        tried: dict[int, int] = {}
        rest = []
        for i in range(lo, hi, _CHUNK):
            j = min(i + _CHUNK, hi)
            lens = (self.ends[i:j] - self.starts[i:j]).astype(np.int64)
            counts = np.bincount(lens)
            left_parts = []
            for length in np.flatnonzero(counts).tolist():
                if length == 0:
                    continue
                rows = np.flatnonzero(lens == length) + i
                for tpl in templates.get(length, []):
                    rows = self._apply_template(tpl, rows)
                    if rows.size == 0:
                        break
                # a new shape, frequent enough to be worth a template
                while rows.size >= _MIN_TEMPLATE_ROWS and tried.get(length, 0) < _TEMPLATES_PER_LENGTH:
                    tried[length] = tried.get(length, 0) + 1
                    s0 = int(self.starts[rows[0]])
                    tpl = _LineTemplate.from_sample(self.data[s0 : s0 + length])
                    if tpl is None:
                        break
                    templates.setdefault(length, []).append(tpl)
                    rows = self._apply_template(tpl, rows)
                if rows.size:
                    left_parts.append(rows)
            if left_parts:
                rest.append(np.sort(np.concatenate(left_parts)))
        return np.concatenate(rest) if rest else np.zeros(0, dtype=np.int64)

    def _apply_template(self, tpl: _LineTemplate, rows: np.ndarray) -> np.ndarray:
        block = _rows(self.buf, self.starts[rows], tpl.width)
        ok = tpl.check(block)
        if ok.all():
            blk, r = block, rows
        elif ok.any():
            blk, r = block[ok], rows[ok]
        else:
            return rows
        m = r.size
        self.cat[r] = _SENTENCE
        view = _WordView(blk)
        if tpl.prefix is not None:
            pf = tpl.prefix
            us, good = pf.fast_values(blk, view)
            self.tlog[r] = np.where(good, us, _NONE)
            self.tlog_st[r] = np.where(good, 2 if pf.kind == "tod" else 1, 3)
            self._count_prefix(pf.label, m)
        # checksum
        h1, h2 = _HEX[view.byte(tpl.star + 1)], _HEX[view.byte(tpl.star + 2)]
        given = h1.astype(np.int16) * 16 + h2
        calc = tpl.checksum(blk)
        cs = np.where(given == calc, _CS_OK, _CS_BAD).astype(np.int8)
        cs[(h1 > 15) | (h2 > 15)] = _CS_MALFORMED
        self.cs[r] = cs
        # address: only the talker bytes vary inside one template
        a0, a1 = tpl.addr
        s0 = int(self.starts[r[0]])
        if tpl.talker_cols:
            # talker bytes are 'A'..'Z' (checked): a code below 26 * 26
            code = (view.byte(tpl.talker_cols[0]) * np.uint64(26) + view.byte(tpl.talker_cols[1])).astype(
                np.int64
            )
            code -= 65 * 26 + 65
            present = np.flatnonzero(np.bincount(code, minlength=676))
            base = bytearray(self.data[s0 + a0 : s0 + a1])
            keys = []
            for c in present.tolist():
                base[0], base[1] = 65 + c // 26, 65 + c % 26
                keys.append(int.from_bytes(bytes(base).ljust(8, b"\0"), "big"))
            lut = np.zeros(676, dtype=np.int32)
            lut[present] = self._register(np.array(keys, dtype=np.uint64))
            sid = lut[code]
        else:
            key = int.from_bytes(self.data[s0 + a0 : s0 + a1].ljust(8, b"\0"), "big")
            sid = np.full(m, self._register(np.array([key], dtype=np.uint64))[0], dtype=np.int32)
        self.sid[r] = sid
        typ = self._sentence_type(int(sid[0]))
        if typ is not None:
            nf = len(tpl.fields)

            def get(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
                if k >= nf:
                    return (np.zeros((m, 0), np.uint8), np.zeros(m, np.int64), np.zeros(m, bool))
                a, b = tpl.fields[k]
                return blk[:, a:b], np.full(m, b - a, dtype=np.int64), np.ones(m, dtype=bool)

            def fast_dec(k: int) -> _Dec | None:
                if k not in tpl.numeric:
                    return None
                cw, nfrac, nint, neg = tpl.numeric[k]
                return _fixed_dec(view.number(cw), nfrac, nint, neg)

            self._emit(typ, r, sid, _Fields(get, m, fast_dec))
        return rows[~ok]

    # -- general path -------------------------------------------------------------------------

    def _generic_pass(self, rows: np.ndarray) -> None:
        buf = self.buf
        for i in range(0, rows.size, _CHUNK):
            r = rows[i : i + _CHUNK]
            st, en = self.starts[r], self.ends[r].copy()
            for _ in range(8):  # CR and trailing blanks
                last = buf[np.maximum(en - 1, 0)]
                strip = (en > st) & ((last == 13) | (last == 32) | (last == 9))
                if not strip.any():
                    break
                en -= strip
            nonblank = en > st
            r, st, en = r[nonblank], st[nonblank], en[nonblank]
            if r.size == 0:
                continue
            ln = en - st
            w = int(min(_HEAD, ln.max()))
            blk = _rows(buf, st, w)
            isd = (blk == 36) | (blk == 33)
            dcol = isd.argmax(axis=1)
            # a hit past the end of the line belongs to the next line
            found = isd[np.arange(r.size), dcol] & (dcol < ln)
            dcol = np.where(found, dcol, -1)
            # a '$' beyond the first bytes: only for very long prefixes, look per line
            for j in np.flatnonzero(~found & (ln > w)).tolist():
                line = self.data[int(st[j]) : int(en[j])]
                cand = [p for p in (line.find(b"$"), line.find(b"!")) if p >= 0]
                if cand:
                    dcol[j] = min(cand)
            first = blk[:, 0]
            nf = dcol < 0
            self.cat[r[nf & (first == ord("#"))]] = _COMMENT
            self.cat[r[nf & (first != ord("#"))]] = _NOTNMEA
            ok = ~nf
            r, st, en, dcol = r[ok], st[ok], en[ok], dcol[ok]
            if r.size == 0:
                continue
            self._generic_prefix(r, st, dcol)
            self._generic_sentence(r, st + dcol, en)

    def _generic_prefix(self, r: np.ndarray, st: np.ndarray, dcol: np.ndarray) -> None:
        for L in np.flatnonzero(np.bincount(dcol)).tolist():  # rows of one prefix length at a time
            if L == 0:
                continue
            sel = np.flatnonzero(dcol == L)
            blk = _rows(self.buf, st[sel], L)
            s0 = int(st[sel[0]])
            sample = self.data[s0 : s0 + L]
            if not sample.strip(b" \t"):
                continue  # only blanks before the '$': no timestamp
            fmt = _PrefixFormat.from_sample(sample)
            good = np.zeros(sel.size, dtype=bool)
            if fmt is not None:
                match = fmt.check(blk)
                us, okv = fmt.fast_values(blk[match])
                idx = sel[match]
                self.tlog[r[idx]] = np.where(okv, us, _NONE)
                self.tlog_st[r[idx]] = np.where(okv, 2 if fmt.kind == "tod" else 1, 3)
                self._count_prefix(fmt.label, int(idx.size))
                good = match
            for j in sel[~good].tolist():
                s = int(st[j])
                res = _prefix_slow(self.data[s : s + L])
                li = r[j]
                if res is None:
                    self.tlog_st[li] = 3
                else:
                    self.tlog[li] = res[0]
                    self.tlog_st[li] = 1 if res[1] == "epoch" else 2

    def _generic_sentence(self, r: np.ndarray, d: np.ndarray, en: np.ndarray) -> None:
        buf = self.buf
        slen = en - d
        # checksum: '*hh' at the very end is the normal case
        tail = _rows(buf, np.maximum(en - 3, 0), 3)
        star_end = (slen >= 4) & (tail[:, 0] == 42)
        h1, h2 = _HEX[tail[:, 1]], _HEX[tail[:, 2]]
        given = np.where(star_end, h1.astype(np.int16) * 16 + h2, -1)
        cs = np.where(star_end, _CS_UNKNOWN, _CS_MISSING).astype(np.int8)
        cs[star_end & ((h1 > 15) | (h2 > 15))] = _CS_MALFORMED
        se = np.where(star_end, en - 3, en)
        for j in np.flatnonzero(~star_end).tolist():
            p = self.data.rfind(b"*", int(d[j]), int(en[j]))
            if p >= 0:  # '*' not followed by exactly two hex digits: cut or garbled
                cs[j] = _CS_MALFORMED
                se[j] = p
        slen = se - d
        # address: alphanumeric, up to the first ',' (or the end of the sentence)
        ab = _rows(buf, d + 1, 10)
        term = (ab == 44) | (ab == 42)
        a = term.argmax(axis=1)
        alen = np.minimum(np.where(term[np.arange(r.size), a], a, 10), slen - 1)
        nonalnum = ~(((ab >= 48) & (ab <= 57)) | ((ab >= 65) & (ab <= 90)) | ((ab >= 97) & (ab <= 122)))
        b = nonalnum.argmax(axis=1)
        first_bad = np.where(nonalnum[np.arange(r.size), b], b, 10)
        aok = (alen >= 2) & (alen <= 8) & (slen <= _MAX_SENTENCE) & (first_bad >= alen)
        bad = ~aok
        self.cat[r[bad]] = _MALFORMED
        cs[bad] = _CS_MALFORMED
        self.cs[r] = cs
        good = np.flatnonzero(aok)
        if good.size == 0:
            return
        r, d, se, given = r[good], d[good], se[good], given[good]
        self.cat[r] = _SENTENCE
        sid = self._register(_pack_key(ab[good], alen[good]))
        self.sid[r] = sid
        for s in self._sids(sid):
            typ = self._sentence_type(s)
            if typ is None:
                continue
            sel = np.flatnonzero(sid == s)
            self._generic_fields(typ, r[sel], sid[sel], d[sel], se[sel], given[sel])

    def _generic_fields(
        self, typ: str, r: np.ndarray, sid: np.ndarray, d: np.ndarray, se: np.ndarray, given: np.ndarray
    ) -> None:
        slen = se - d
        m = r.size
        w = int(min(max(int(slen.max()), 1), _MAX_SENTENCE))
        w8 = (w + 7) // 8 * 8
        blk = _rows(self.buf, d, w8)
        # checksum over the bytes between '$' and '*'
        has_cs = given >= 0
        if has_cs.any():
            mask = _lens_mask(slen, w8)
            mask[:, 0] = 0
            calc = _xor_rows(blk, mask)
            cur = self.cs[r]
            upd = has_cs & (cur == _CS_UNKNOWN)
            cur[upd] = np.where(calc[upd] == given[upd], _CS_OK, _CS_BAD)
            self.cs[r] = cur
        # commas: all of them at once, then the k-th comma of each row by offset
        rr, cc = np.nonzero(blk == 44)
        inside = cc < slen[rr]
        rr, cc = rr[inside], cc[inside]
        cnt = np.bincount(rr, minlength=m)
        first = np.cumsum(cnt) - cnt

        def comma(j: int) -> np.ndarray:
            if cc.size == 0:
                return slen.copy()
            return np.where(cnt > j, cc[np.minimum(first + j, cc.size - 1)], slen)

        cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

        def get(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            if k in cache:
                return cache[k]
            start = np.zeros(m, dtype=np.int64) if k == 0 else comma(k - 1) + 1
            present = cnt >= k
            lens = np.where(present, comma(k) - start, 0)
            fw = int(min(int(lens.max()) if m else 0, _MAX_FIELD))
            fb = _rows(self.buf, d + start, fw) * _lens_mask(lens, fw)
            # a field longer than the block can hold is garbage: make it unparsable
            long = lens > fw
            if long.any() and fw:
                fb[long, 0] = ord("?")
            cache[k] = (fb, np.minimum(lens, fw), present)
            return cache[k]

        self._emit(typ, r, sid, _Fields(get, m))

    # -- records ------------------------------------------------------------------------------

    def _emit(self, typ: str, r: np.ndarray, sid: np.ndarray, f: _Fields) -> None:
        if typ in TIME_TYPES:
            sod, days, code = _parse_time(typ, f)
            self.time.append(_TimeRec(r, sod, days, code))
        else:
            hdg, alt, code, ref, own = _parse_heading(typ, f, self.modes)
            self.hcode[r] = code
            self.hdg[r] = hdg
            self.href[r] = ref
            if alt is not None:
                if self.halt is None:
                    self.halt = np.full(self.n, np.nan)
                self.halt[r] = alt
            if own is not None:
                if self.hown is None:
                    self.hown = np.full(self.n, _NONE, dtype=np.int64)
                self.hown[r] = own

    # -- putting it together ------------------------------------------------------------------

    def run(self) -> FileImport | None:
        """The import; None when lines split at LF alone hold a lone CR (then parse again with
        ``exact_eol``)."""
        if self.force_generic:
            lens = self.ends - self.starts
            rest = np.flatnonzero(lens > 0)
        else:
            rest = self._template_pass(0, self.n)
        if not self.exact_eol and self._lone_cr_in(rest):
            return None
        self._rest = rest
        self._generic_pass(rest)
        return self._finish()

    def _lone_cr_in(self, rows: np.ndarray) -> bool:
        """Whether these lines (split at LF) hold a lone CR, which ends a line too. A line the
        template pass took holds none (a template's bytes are printable up to its trailing
        blanks and CRs), so only the lines left over are looked at: usually none or a few."""
        if rows.size == 0:
            return False
        if rows.size > 4096:
            return _lone_cr(self.buf, _scan_byte(self.buf, 13)).size > 0
        return _holds_lone_cr(self.data, self.starts[rows], self.ends[rows])

    def _finish(self) -> FileImport:
        self.starts = self.ends = np.zeros(0, dtype=np.int64)  # not needed any more: free them
        rej = RejectCounter()
        cat = self.cat
        n_lines = int(np.count_nonzero(cat != _BLANK))
        self.details["template_lines"] = self.n - int(self._rest.size)
        rej.add_many("comment", np.flatnonzero(cat == _COMMENT) + 1)
        rej.add_many("not NMEA", np.flatnonzero(cat == _NOTNMEA) + 1)
        rej.add_many(_KINDS[R_MALFORMED], np.flatnonzero(cat == _MALFORMED) + 1)
        sent = cat == _SENTENCE
        n_sent = int(np.count_nonzero(sent))
        if n_sent == 0:
            raise HeadingImportError(self.file, self._no_nmea_problem(n_lines))
        counts = np.bincount(self.sid[sent], minlength=len(self.name_list))
        seen = {self.name_list[i]: int(c) for i, c in enumerate(counts) if c}
        seen = dict(sorted(seen.items(), key=lambda kv: (-kv[1], kv[0])))
        self.details["sentences_seen"] = seen
        self.details["modes"] = self.modes

        n_missing = int(np.count_nonzero(self.cs[sent] == _CS_MISSING))
        require_cs = n_missing < n_sent - n_missing
        self.details["checksums"] = {
            "required": require_cs,
            "without_checksum": n_missing,
        }
        head = self._concat_head()
        # $PSXN,20, $PASHR,POS, $PSAT,GBS ... share an address with a heading sentence but carry none
        if head is None or head.line.size == 0 or bool(np.all(head.code == _IGNORE)):
            listed = ", ".join(f"{k} {v}" for k, v in seen.items())
            raise HeadingImportError(self.file, f"no heading sentences found (sentences seen: {listed})")

        # checksum outcome first: a corrupt sentence says nothing reliable about its fields
        cs_h = self.cs[head.line]
        code = head.code.copy()
        keep = code != _IGNORE
        code[keep & (cs_h == _CS_MISSING) & require_cs] = R_NOCS
        code[keep & (cs_h == _CS_BAD)] = R_BADCS
        code[keep & (cs_h == _CS_MALFORMED)] = R_MALFORMED
        n_checked = int(np.count_nonzero(keep & ((cs_h == _CS_OK) | (cs_h == _CS_BAD))))
        n_bad = int(np.count_nonzero(keep & (cs_h == _CS_BAD)))
        self.details["checksums"].update({"checked": n_checked, "bad": n_bad})
        if n_checked and n_bad == n_checked:
            first = int(head.line[keep & (cs_h == _CS_BAD)][0]) + 1
            raise HeadingImportError(
                self.file,
                f"all {n_bad} heading sentences have a wrong checksum (first at line {first}): "
                "the log is corrupt or not NMEA 0183",
                first,
            )
        self._hdg_majority(head, code)

        t, code, kind = self._assign_times(head, code)
        for k in range(1, len(_KINDS)):
            sel = code == k
            if sel.any():
                rej.add_many(_KINDS[k], head.line[sel] + 1)
        time_rej = self._time_rejects()
        if time_rej is not None:
            rej.add_many(_KINDS[R_BADTIME], time_rej + 1)

        channels, used, chan_details = self._channels(head, code, t, kind, rej)
        self.details["channels"] = chan_details
        if not channels:
            raise HeadingImportError(self.file, self._no_usable_problem(head, code))
        self._warn(rej, n_lines)
        return FileImport(
            file=self.file,
            format="nmea",
            channels=channels,
            lines_read=n_lines,
            lines_used=used,
            rejected=rej,
            details=self.details,
            warnings=self.warnings,
        )

    def _concat_head(self) -> _HeadRec | None:
        line = np.flatnonzero(self.hcode != -2)
        if line.size == 0:
            return None
        if line.size == self.hcode.size:
            # every line is a heading sentence (a plain heading log): the arrays are the record
            alt = self.halt
            own = self.hown
            rec = _HeadRec(line, self.sid, self.hdg, alt, self.hcode, self.href, own)
            self.hdg = np.zeros(0)
            self.halt = self.hown = None
            return rec
        rec = _HeadRec(
            line,
            self.sid[line],
            self.hdg[line],
            None if self.halt is None else self.halt[line],
            self.hcode[line],
            self.href[line],
            None if self.hown is None else self.hown[line],
        )
        self.hdg = np.zeros(0)  # the per-line copies are no longer needed
        self.halt = self.hown = None
        return rec

    def _hdg_majority(self, head: _HeadRec, code: np.ndarray) -> None:
        """One HDG channel is either true (variation given) or magnetic, never a mix."""
        if not any(self._sentence_type(i) == "HDG" for i in range(len(self.name_list))):
            return
        for s in self._sids(head.sid):
            if self._sentence_type(s) != "HDG":
                continue
            sel = (head.sid == s) & (code == OK)
            n_var = int(np.count_nonzero(sel & (head.ref == _REF_TRUE)))
            n_mag = int(np.count_nonzero(sel & (head.ref == _REF_MAG)))
            if n_var >= n_mag:
                code[sel & (head.ref == _REF_MAG)] = R_HDG_NOVAR
            else:
                mag = sel & (head.ref == _REF_TRUE)
                assert head.alt is not None
                head.heading[mag] = head.alt[mag]
                head.ref[mag] = _REF_MAG
                if n_var:
                    self.warnings.append(
                        f"{self.name_list[s]}: {n_var} sentences gave a magnetic variation but most did not; "
                        "the channel is read as magnetic heading"
                    )

    def _assign_times(self, head: _HeadRec, code: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        n_sent = int(np.count_nonzero(self.cat == _SENTENCE))
        st = self.tlog_st[self.cat == _SENTENCE]
        n_epoch = int(np.count_nonzero(st == 1))
        n_rel = int(np.count_nonzero(st == 2))
        if n_epoch + n_rel >= 0.5 * n_sent:
            want = 1 if n_epoch >= n_rel else 2
            kind = "epoch" if want == 1 else "relative"
            hs = self.tlog_st[head.line]
            ok = code == OK
            code[ok & (hs == 0)] = R_NOLOGTS
            code[ok & (hs != 0) & (hs != want)] = R_BADLOGTS
            good = (code == OK) & (hs == want)
            t = np.full(head.line.size, np.nan)
            if kind == "relative":
                t[good] = self._rollover(self.tlog[head.line[good]]) / _US
            elif good.all():
                np.divide(self.tlog[head.line], _US, out=t)
            else:
                t[good] = self.tlog[head.line[good]] / _US
            self.tlog = np.zeros(0, dtype=np.int64)  # per-line copy no longer needed
            labels = sorted(self.prefix_labels.items(), key=lambda kv: -kv[1])
            self.details["time_source"] = "logger timestamps"
            self.details["timestamp_format"] = labels[0][0] if labels else None
            if labels and "no zone" in labels[0][0]:
                self.warnings.append("logger timestamps carry no time zone; they were taken as UTC")
            self.details["time_kind"] = kind
            return t, code, kind
        return self._stream_times(head, code)

    @staticmethod
    def _rollover(sod: np.ndarray) -> np.ndarray:
        """Times of day in stream order -> continuous times, one day added at each midnight."""
        if sod.size < 2:
            return sod
        days = np.concatenate(([0], np.cumsum(np.diff(sod) < -_HALF_DAY_US)))
        return sod + days * _DAY_US

    def _marks(self) -> tuple[np.ndarray, np.ndarray, str]:
        """Time marks from ZDA/RMC/GGA: (line, time in us, kind)."""
        if not self.time:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), "relative"
        line = np.concatenate([t.line for t in self.time])
        sod = np.concatenate([t.sod_us for t in self.time])
        days = np.concatenate([t.days for t in self.time])
        code = np.concatenate([t.code for t in self.time])
        cs = self.cs[line]
        require = bool(self.details["checksums"]["required"])
        good = (code == OK) & ((cs == _CS_OK) | ((cs == _CS_MISSING) & (not require)))
        order = np.argsort(line[good], kind="stable")
        line, sod, days = line[good][order], sod[good][order], days[good][order]
        if line.size == 0:
            return line, sod, "relative"
        rel = self._rollover(sod)
        dated = days >= 0
        if not dated.any():
            return line, rel, "relative"
        off_k = days * _DAY_US + sod - rel
        idx = np.where(dated, np.arange(line.size), -1)
        idx = np.maximum.accumulate(idx)
        idx[idx < 0] = int(np.flatnonzero(dated)[0])
        return line, rel + off_k[idx], "epoch"

    def _time_rejects(self) -> np.ndarray | None:
        if not self.time:
            return None
        line = np.concatenate([t.line for t in self.time])
        code = np.concatenate([t.code for t in self.time])
        sel = (code == R_BADTIME) & (self.cs[line] != _CS_BAD)
        return np.sort(line[sel]) if sel.any() else None

    def _stream_times(self, head: _HeadRec, code: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        mline, mt, kind = self._marks()
        t = np.full(head.line.size, np.nan)
        own_us = head.own_us if head.own_us is not None else np.full(head.line.size, _NONE, dtype=np.int64)
        own = (own_us != _NONE) & (code == OK)
        spread_info: dict[str, str] = {}
        names = sorted({self.name_list[s] for s in self._sids(head.sid[own])})
        src = "ZDA/RMC/GGA time marks"
        if mline.size:
            m = np.searchsorted(mline, head.line, side="right") - 1
            # sentences with their own time of day: put them on the day of the nearest mark
            if own.any():
                mm = np.maximum(m[own], 0)
                tm = mt[mm]
                base = tm - np.mod(tm, _DAY_US)
                tt = base + own_us[own]
                tt = np.where(tt - tm > _HALF_DAY_US, tt - _DAY_US, tt)
                tt = np.where(tt - tm < -_HALF_DAY_US, tt + _DAY_US, tt)
                t[own] = tt / _US
            plain = (code == OK) & ~own
            code[plain & (m < 0)] = R_NOTIME
            plain &= m >= 0
            new_run = np.concatenate(([True], np.diff(mt) != 0))
            run_of_mark = np.cumsum(new_run) - 1
            run_t = mt[new_run]
            gaps = np.diff(run_t)
            typical = float(np.median(gaps[gaps > 0])) if (gaps > 0).any() else 0.0
            nxt = np.concatenate((run_t[1:], [_NONE]))
            for s in self._sids(head.sid[plain]):
                sel = np.flatnonzero(plain & (head.sid == s))
                runs = run_of_mark[m[sel]]
                uniq, first, cnt = np.unique(runs, return_index=True, return_counts=True)
                pos = np.searchsorted(uniq, runs)
                n_in = cnt[pos]
                rank = np.arange(sel.size) - first[pos]
                t0 = run_t[runs]
                t1 = nxt[runs]
                interval = (t1 - t0).astype(np.float64)
                normal = (t1 != _NONE) & (interval > 0) & (interval <= 3 * typical)
                step = np.where(normal, interval / n_in, np.nan)
                full = normal & (n_in > 1)
                fallback = float(np.median(step[full])) if full.any() else 0.0
                step = np.where(normal, step, fallback)
                t[sel] = (t0 + rank * step) / _US
                name = self.name_list[s]
                if (n_in > 1).any():
                    spread_info[name] = (
                        f"{float(np.mean(cnt)):.1f} sentences per time mark on average; "
                        "spread evenly between consecutive marks"
                    )
        else:
            plain = (code == OK) & ~own
            code[plain] = R_NOTIME
            if own.any():
                kind = "relative"
                for s in self._sids(head.sid[own]):
                    sel = own & (head.sid == s)
                    t[sel] = self._rollover(own_us[sel]) / _US
        if names:
            src += f"; own time field for {', '.join(names)}"
        self.details["time_source"] = src
        self.details["time_kind"] = kind
        if spread_info:
            self.details["spread"] = spread_info
        good = (code == OK) & np.isfinite(t)
        code[(code == OK) & ~good] = R_NOTIME
        return np.where(good, t, np.nan), code, kind

    def _sids(self, sid: np.ndarray) -> list[int]:
        """The distinct sentence ids in an array (few of them: bincount beats a sort)."""
        return np.flatnonzero(np.bincount(sid, minlength=len(self.name_list))).tolist()

    def _channel_name(self, sid: int) -> str:
        name = self.name_list[sid]
        return {"PSXN": "PSXN23", "PSAT": "PSATHPR"}.get(name, name)

    def _channels(
        self, head: _HeadRec, code: np.ndarray, t: np.ndarray, kind: str, rej: RejectCounter
    ) -> tuple[list[Channel], int, dict[str, Any]]:
        tt = t
        channels = []
        info: dict[str, Any] = {}
        used = 0
        dup_lines = []
        ok = code == OK
        for s in self._sids(head.sid[ok]):
            sel = np.flatnonzero((head.sid == s) & ok)
            ts = tt[sel]
            step = np.diff(ts)
            out_of_order = int(np.count_nonzero(step < 0))
            n_dup = 0
            refs = head.ref[sel]
            if out_of_order or not (step > 0).all():
                del step
                order = np.argsort(ts, kind="stable")
                ts = ts[order]
                hd = head.heading[sel][order]
                refs = refs[order]
                lines = head.line[sel][order]
                dup = np.concatenate(([False], np.diff(ts) == 0))
                n_dup = int(np.count_nonzero(dup))
                if n_dup:
                    dup_lines.append(lines[dup])
                    # the channel's reference is that of the samples kept, not of the repeats dropped
                    ts, hd, refs = ts[~dup], hd[~dup], refs[~dup]
            else:  # the usual case: already in order, no repeats
                del step
                hd = head.heading[sel]
            n_true = int(np.count_nonzero(refs == _REF_TRUE))
            n_mag = int(np.count_nonzero(refs == _REF_MAG))
            ref = _REF_NAMES[_REF_TRUE if n_true >= max(n_mag, 1) else (_REF_MAG if n_mag else _REF_UNKNOWN)]
            if ref == "true" and n_true < refs.size:
                ref = "unknown"
            name = self._channel_name(s)
            typ = self._sentence_type(s)
            channels.append(Channel(name, ts, hd, time_kind=kind, reference=ref))  # type: ignore[arg-type]
            used += int(ts.size)
            info[name] = {
                "sentence": typ,
                "count": int(ts.size),
                "out_of_order": out_of_order,
                "duplicates_dropped": n_dup,
            }
            if out_of_order:
                self.warnings.append(
                    f"{name}: {out_of_order} time stamps out of order; the samples were sorted"
                )
        if dup_lines:
            rej.add_many(_KINDS[R_DUP], np.sort(np.concatenate(dup_lines)) + 1)
        channels.sort(key=lambda c: c.name)
        return channels, used, info

    def _no_nmea_problem(self, n_lines: int) -> str:
        sample = self.buf[: 1 << 16]
        if sample.size:
            ctrl = np.count_nonzero((sample < 32) & (sample != 10) & (sample != 13) & (sample != 9))
            high = np.count_nonzero(sample > 126)
            if ctrl + high > 0.1 * sample.size:
                return "binary data, not an NMEA 0183 text log (no '$' or '!' sentences found)"
        return f"no NMEA 0183 sentences ('$' or '!') found in {n_lines} non-empty lines"

    def _no_usable_problem(self, head: _HeadRec, code: np.ndarray) -> str:
        keep = code != _IGNORE
        parts = []
        for s in self._sids(head.sid[keep]):
            parts.append(f"{self._channel_name(s)} {int(np.count_nonzero(keep & (head.sid == s)))}")
        reasons = {}
        for k in np.unique(code[keep]).tolist():
            reasons[_KINDS[k]] = int(np.count_nonzero(code == k))
        why = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
        extra = ""
        if _KINDS[R_NOTIME] in reasons and self._marks()[0].size == 0:
            extra = " (the lines have no logger timestamps and the stream has no ZDA/RMC/GGA time)"
        return f"no usable heading: {', '.join(parts)} heading sentences, all dropped ({why}){extra}"

    def _warn(self, rej: RejectCounter, n_lines: int) -> None:
        for kind, count in rej.counts.items():
            if kind in ("comment",):
                continue
            lines = rej.lines.get(kind, [])
            at = f" (first at line {lines[0]})" if lines else ""
            self.warnings.append(f"{dropped_count(count, n_lines)} dropped: {kind}{at}")


def parse_nmea_bytes(
    data: bytes, file: str, *, modes: str = "AE", _force_generic: bool = False
) -> FileImport:
    """Parse an NMEA 0183 log already read into memory (the loader hashes the same bytes)."""
    modes = _check_modes(file, modes)
    try:
        imp = _Parser(data, str(file), modes, _force_generic).run()
        if imp is None:  # a lone CR ends lines too: the rare log whose line ends change
            imp = _Parser(data, str(file), modes, _force_generic, exact_eol=True).run()
        assert imp is not None
        return imp
    except HeadingImportError:
        raise
    except (ValueError, IndexError, MemoryError) as exc:  # never let a numpy error escape a reader
        raise HeadingImportError(str(file), f"cannot read as NMEA 0183: {exc}") from exc


def _check_modes(file: str, modes: str) -> str:
    m = "".join(sorted(set(str(modes).upper()), key="AEMS".find))
    if not m or any(c not in "AEMS" for c in m):
        raise HeadingImportError(str(file), f"THS modes must be letters from 'AEMS' (got {modes!r})")
    return m


def read_nmea(path: str | Path, *, modes: str = "AE") -> FileImport:
    """Read an NMEA 0183 log (read-only) and return its heading channels.

    ``modes``: THS mode indicators accepted (A autonomous and E estimated by default; add M manual
    and/or S simulator to accept those; V, invalid, is never used).
    """
    from .model import read_input

    label = Path(path).name or str(path)
    return parse_nmea_bytes(read_input(label, path).data, label, modes=modes)
