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
