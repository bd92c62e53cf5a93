"""Text encoding detection for run files: BOMs, UTF-16, UTF-8, CP1251 vs Latin-1, binary data."""

from __future__ import annotations

import codecs
import re
from dataclasses import dataclass

# Magic numbers of formats people drop onto the window by mistake: named in the error message.
_MAGIC: list[tuple[bytes, str]] = [
    (b"PK\x03\x04", "a ZIP archive (an Excel .xlsx file?)"),
    (b"\xd0\xcf\x11\xe0", "an old Office file (.xls/.doc)"),
    (b"%PDF", "a PDF document"),
    (b"\x89PNG", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"\x1f\x8b", "a gzip archive"),
    (b"BZh", "a bzip2 archive"),
    (b"7z\xbc\xaf", "a 7-Zip archive"),
    (b"SQLite format 3\x00", "an SQLite database"),
    (b"\x7fELF", "a program file"),
    (b"MZ", "a program file"),
]

# Control bytes that never occur in text (TAB, LF, CR, FF, ESC and SUB are tolerated); a sample with
# more than this share of them is binary (a few NULs from a logger's power cut are not).
BINARY_CONTROL_RATIO = 0.10
# Control bytes that never occur in text (TAB, LF, CR, FF, ESC and SUB are tolerated).
_CONTROL = bytes(b for b in range(32) if b not in (9, 10, 12, 13, 26, 27)) + b"\x7f"


@dataclass(frozen=True)
class TextEncoding:
    """How to decode a file: codec name for Python, BOM length, and whether it is ASCII compatible."""

    codec: str  # Python codec name used to decode (without BOM handling): "utf-8", "utf-16-le", ...
    label: str  # what the import report shows: "utf-8", "utf-8 (BOM)", "utf-16-le (BOM)", "cp1251"
    bom: int = 0  # bytes of byte-order mark at the start of the file
    detected: bool = True  # False when the caller named the encoding

    @property
    def ascii_compatible(self) -> bool:
        """True when bytes 0-127 mean ASCII, so lines can be split on raw bytes."""
        return not self.codec.startswith(("utf-16", "utf-32"))


def magic_kind(head: bytes) -> str | None:
    """What a file is when its first bytes are a known binary signature ('a PDF document'), else None."""
    for magic, what in _MAGIC:
        if head.startswith(magic):
            # "MZ" and "BZh" are also plausible starts of text; demand control bytes as well.
            if magic in (b"MZ", b"BZh") and control_ratio(head) < 0.05:
                continue
            return what
    return None


def binary_kind(head: bytes) -> str | None:
    """A short description when the first bytes are clearly not text ('a PDF document',
    'binary data'), else None. UTF-16/32 text (with or without BOM) counts as text."""
    if _bom(head) is not None:
        return None
    what = magic_kind(head)
    if what is not None:
        return what
    if _utf16_without_bom(head) is not None:
        return None
    return "binary data" if control_ratio(head) > BINARY_CONTROL_RATIO else None


def control_ratio(head: bytes) -> float:
    """Share of bytes that never occur in text (NUL, BEL, ...): above ~10 % it is binary data."""
    if not head:
        return 0.0
    kept = head.translate(None, _CONTROL)
    return (len(head) - len(kept)) / len(head)


def _bom(head: bytes) -> TextEncoding | None:
    if head.startswith(codecs.BOM_UTF8):
        return TextEncoding("utf-8", "utf-8 (BOM)", 3)
    if head.startswith(codecs.BOM_UTF32_LE):
        return TextEncoding("utf-32-le", "utf-32-le (BOM)", 4)
    if head.startswith(codecs.BOM_UTF32_BE):
        return TextEncoding("utf-32-be", "utf-32-be (BOM)", 4)
    if head.startswith(codecs.BOM_UTF16_LE):
        return TextEncoding("utf-16-le", "utf-16-le (BOM)", 2)
    if head.startswith(codecs.BOM_UTF16_BE):
        return TextEncoding("utf-16-be", "utf-16-be (BOM)", 2)
    return None


def _utf16_without_bom(head: bytes) -> TextEncoding | None:
    """ASCII text saved as UTF-16 has a NUL in every other byte."""
    sample = head[:4096]
    if len(sample) < 8:
        return None
    even, odd = sample[0::2], sample[1::2]
    zeros_even = even.count(0) / len(even)
    zeros_odd = odd.count(0) / len(odd)
    if zeros_odd > 0.4 and zeros_even < 0.05:
        return TextEncoding("utf-16-le", "utf-16-le")
    if zeros_even > 0.4 and zeros_odd < 0.05:
        return TextEncoding("utf-16-be", "utf-16-be")
    return None


def _is_utf8(head: bytes, complete: bool) -> bool:
    decoder = codecs.getincrementaldecoder("utf-8")("strict")
    try:
        # final=False tolerates a multi-byte character cut by the end of the sample.
        decoder.decode(head, final=complete)
    except UnicodeDecodeError:
        return False
    return True


_WORD = re.compile(r"[^\W\d_]{2,}")


def _cyrillic_looking(head: bytes) -> bool:
    """Decoded as CP1251, real Russian text gives all-Cyrillic words; Latin-1 text gives mixed words."""
    text = head.decode("cp1251", errors="replace")
    pure = mixed = 0
    for word in _WORD.findall(text):
        cyr = sum(1 for ch in word if "\u0400" <= ch <= "\u04ff")
        if cyr == len(word):
            pure += 1
        elif cyr:
            mixed += 1
    return pure > mixed


def normalize_codec(name: str) -> str:
    """The canonical Python codec name for ``name``; raises LookupError for unknown encodings."""
    return codecs.lookup(name).name


def detect_encoding(head: bytes, *, complete: bool, given: str | None = None) -> TextEncoding:
    """Pick the encoding of a file from its first bytes (``complete``: head is the whole file).

    Order: BOM, UTF-16 without BOM, strict UTF-8, then CP1251 if the text looks Cyrillic, else Latin-1.
    A caller-given encoding wins, but a BOM matching it is still skipped.
    """
    bom = _bom(head)
    if given is not None:
        codec = normalize_codec(given)
        if codec == "utf-8-sig":
            codec = "utf-8"
        skip = bom.bom if bom is not None and bom.codec == codec else 0
        if codec in ("utf-16", "utf-32"):  # byte order from the BOM, else little-endian
            codec = bom.codec if bom is not None and bom.codec.startswith(codec) else codec + "-le"
            skip = bom.bom if bom is not None and bom.codec == codec else 0
        return TextEncoding(codec, codec + (" (BOM)" if skip else ""), skip, detected=False)
    if bom is not None:
        return bom
    utf16 = _utf16_without_bom(head)
    if utf16 is not None:
        return utf16
    if _is_utf8(head, complete):
        return TextEncoding("utf-8", "utf-8")
    if _cyrillic_looking(head):
        return TextEncoding("cp1251", "cp1251")
    return TextEncoding("latin-1", "latin-1")


# --------------------------------------------------------------------------------------------------
# An encoding that changes inside a file (two files joined by a logger or by hand)
# --------------------------------------------------------------------------------------------------

#: How many of the lines holding NUL bytes (a logger's power cut) are looked at for UTF-16 text.
_NUL_LINES_LOOKED_AT = 1000
#: Units of UTF-16 text in a row none of which is ASCII: longer than any word, so foreign bytes.
_FOREIGN_RUN_UNITS = 32
#: The text before a switch: (nearly) free of control bytes, else the file is binary data.
_TEXT_CONTROL_RATIO = 0.01
#: The text looked at before a switch to tell it from binary data.
_BEFORE_BYTES = 1 << 16
_DIGITS = frozenset(b"0123456789")
_PLAIN_BYTE = bytes(range(32, 127)) + b"\x00\t\n\r"


@dataclass(frozen=True)
class EncodingSwitch:
    """Where a file's text changes encoding: the byte ``offset`` and physical ``line`` (1-based;
    a line ends at LF, CRLF or CR) where the second encoding starts."""

    offset: int
    line: int
    before: str
    after: str

    @property
    def problem(self) -> str:
        return (
            f"the text changes encoding at this line ({self.before} before, {self.after} from here on; "
            "two files joined?): save the file in one encoding"
        )


def _name(enc: TextEncoding) -> str:
    base = enc.codec.upper().replace("LATIN-1", "Latin-1").replace("ISO8859-1", "Latin-1")
    return base.replace("-LE", " (little-endian)").replace("-BE", " (big-endian)")


def _line_number(data: bytes, start: int, offset: int, unit: int = 1, big: bool = False) -> int:
    """The physical line of byte ``offset``; ``unit`` 2: the text from ``start`` is UTF-16."""
    if unit == 1:
        head = data[:offset]
        return head.count(b"\n") + head.count(b"\r") - head.count(b"\r\n") + 1
    import numpy as np

    n = (offset - start) // 2
    u = np.frombuffer(data, dtype=">u2" if big else "<u2", count=n, offset=start)
    lf, cr = u == 10, u == 13
    crlf = int(np.count_nonzero(cr[:-1] & lf[1:])) if n > 1 else 0
    return int(np.count_nonzero(lf)) + int(np.count_nonzero(cr)) - crlf + 1


def _segment(data: bytes, p: int, start: int) -> tuple[int, int]:
    """The bytes between the line-end bytes (LF or CR) around position p."""
    b = max(data.rfind(b"\n", start, p), data.rfind(b"\r", start, p), start - 1) + 1
    ends = [e for e in (data.find(b"\n", p), data.find(b"\r", p)) if e >= 0]
    return b, min(ends) if ends else len(data)


def _utf16_like(seg: bytes) -> bool:
    """A line of ASCII text written as UTF-16: a NUL in every other byte (on one side only: a
    power cut writes NULs on both)."""
    inner = seg[1:-1]  # the NUL of a line end's code unit may sit at either edge
    if len(inner) < 2:
        return False
    even, odd = inner[0::2], inner[1::2]
    ze, zo = even.count(0) / len(even), odd.count(0) / len(odd)
    return (ze >= 0.5 and zo <= 0.1) or (zo >= 0.5 and ze <= 0.1)


def _not_text(seg: bytes) -> bool:
    return bool(seg) and len(seg.translate(None, _CONTROL)) < len(seg)


def _utf16_in_8bit(data: bytes, start: int) -> int | None:
    """Where UTF-16 text starts after 8-bit text (UTF-8, Latin-1...), or None.

    Only lines holding NUL bytes are looked at (memchr finds them; most files have none): the
    first one written as UTF-16 and followed by more, and the lines just before it that are not
    text either (a UTF-16 line of Cyrillic has no NUL, but control bytes), are where it starts.
    Text before it, or it is no switch (binary data, or UTF-16 from the start, which the head
    shows)."""
    p = data.find(b"\x00", start)
    looked = 0
    while p >= 0 and looked < _NUL_LINES_LOOKED_AT:
        b, e = _segment(data, p, start)
        # UTF-16 that goes on past its first line (one stray line is a bad line, read as before)
        if _utf16_like(data[b:e]) and (e >= len(data) - 2 or _utf16_like(data[e : e + 256])):
            while b > start:
                pe = b - 1
                while pe > start and data[pe - 1] in b"\r\n":
                    pe -= 1
                pb = max(data.rfind(b"\n", start, pe), data.rfind(b"\r", start, pe), start - 1) + 1
                if pe <= pb or not _not_text(data[pb:pe]):
                    break
                b = pb
            before = data[max(start, b - _BEFORE_BYTES) : b]
            if b == start or control_ratio(before) > _TEXT_CONTROL_RATIO:
                return None
            return b
        looked += 1
        p = data.find(b"\x00", e)
    return None


def _foreign_in_utf16(data: bytes, start: int, big: bool, marks: bytes) -> int | None:
    """Where UTF-16 text stops being UTF-16 (UTF-8 or 8-bit text, or UTF-16 of the other byte
    order, after it), or None.

    Bytes that are not UTF-16, read as UTF-16, are code units none of which is ASCII (an ASCII
    byte pairs with another byte, not with a NUL), for longer than a word, whose bytes are
    printable ASCII with digits, delimiters and line ends. Real UTF-16 text has its delimiters,
    digits, blanks and line ends as ASCII units, and other scripts' units are not such bytes."""
    import numpy as np

    n = (len(data) - start) // 2
    if n == 0:
        return None
    u = np.frombuffer(data, dtype=">u2" if big else "<u2", count=n, offset=start)
    ascii_unit = u < 0x80
    if bool(ascii_unit.all()):
        return None
    edge = np.flatnonzero(ascii_unit[1:] != ascii_unit[:-1])
    run_start = np.concatenate(([0], edge + 1))
    run_end = np.concatenate((edge + 1, [n]))
    foreign = ~ascii_unit[run_start]
    long = foreign & ((run_end - run_start >= _FOREIGN_RUN_UNITS) | (run_end == n))
    for a, z in zip(run_start[long].tolist(), run_end[long].tolist(), strict=True):
        raw = data[start + 2 * a : start + 2 * z]
        # to the end, or at least two lines of it (one stray line is a bad line, read as before)
        if z < n and raw.count(b"\n") + raw.count(b"\r") - raw.count(b"\r\n") < 2:
            continue
        if not any(m in raw for m in marks) or not _DIGITS.intersection(raw):
            continue
        if len(raw.translate(None, _PLAIN_BYTE)) <= 0.1 * len(raw):
            return start + 2 * a
    return None


def encoding_switch(data: bytes, enc: TextEncoding, *, marks: bytes = b",;\t") -> EncodingSwitch | None:
    """Where the text of a file changes encoding, or None: UTF-16 text after 8-bit text, 8-bit
    text (UTF-8...) or the other byte order after UTF-16. Read as the first encoding, the rest
    of such a file is a few lines of garbage (or one long "line"): the rows it held would be
    lost under a small count. ``data`` may be the file's first bytes only; ``marks``: bytes the
    lines of the file's text hold (its delimiters). UTF-32 is not looked into.

    A file in one 8-bit encoding costs a search for a NUL byte; UTF-16 a few passes over its code
    units."""
    start = enc.bom
    if enc.codec.startswith("utf-32"):
        return None
    if enc.ascii_compatible:
        p = _utf16_in_8bit(data, start)
        if p is None:
            return None
        # the guess from the head may have seen the UTF-16 too: what the text before it is
        before = "ASCII" if data[start:p].isascii() else _name(enc)
        return EncodingSwitch(p, _line_number(data, start, p), before, "UTF-16")
    big = enc.codec.endswith("-be")
    p = _foreign_in_utf16(data, start, big, marks)
    if p is None:
        return None
    rest = data[p : p + 256]
    if rest.startswith((codecs.BOM_UTF16_BE, codecs.BOM_UTF16_LE)) or _utf16_like(rest):
        after = "UTF-16 of the other byte order"
    else:
        after = "UTF-8 or 8-bit text"
    return EncodingSwitch(p, _line_number(data, start, p, 2, big), _name(enc), after)
