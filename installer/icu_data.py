"""A smaller ICU data library for the Linux bundle: what is kept of Qt's ICU data, and why.

PySide6's Qt ships ICU, whose data library ``libicudata.so.NN`` (32 MB for ICU 73) is one read-only
symbol ``icudtNN_dat``: an ICU *common data package*. Its layout (ICU's ucmndata.h, and
tools/toolutil/package.cpp, the ``icupkg`` tool that writes it):

* a data header: ``uint16 headerSize``, the magic bytes ``0xda 0x27``, a ``UDataInfo`` (its
  ``isBigEndian`` and ``charsetFamily`` say how the rest is stored; data format ``"CmnD"``,
  format version 1), then a copyright comment, padded to ``headerSize``;
* at ``headerSize`` the table of contents: ``uint32 count``, then ``count`` pairs
  ``(uint32 nameOffset, uint32 dataOffset)``, both relative to the TOC's start, then the item
  names (``"icudt73l/coll/root.res"``, NUL-terminated, sorted by ``strcmp``: ICU finds an item by
  binary search), padded with 0xaa to 16 bytes;
* the items, each a complete ICU data file, one after the other, 16-byte aligned; an item's length
  is the distance to the next item, the last one runs to the end of the package.

Qt uses little of it. Of ICU's API, libQt6Core imports only ``ucol_*`` (QCollator), ``ucnv_*``
(QStringConverter for codecs other than UTF-8/16/32 and Latin-1), ``ucal_getTimeZoneDisplayName``
and ``ucal_getCanonicalTimeZoneID`` (QTimeZone's names and ids, also the zone names in QLocale's
date-time formats) and ``u_strToUpper/Lower`` (QLocale::toUpper/toLower); no other Qt library and
no plugin imports ICU (``objdump -T``).
Qt formats dates and numbers with its own CLDR tables, and does IDNA (QUrl) itself.

The app is English-only, so ``keep`` (below) keeps the root and English locale bundles of every
tree and all the data that is not a locale bundle; other locales fall back to root in ICU, which is
what an English-only app wants. ``reduce_icu_data`` rewrites the package exactly as ``icupkg``
would, links it into a new shared library with the same SONAME and symbol (binutils' objcopy and
ld) and checks the result by reading it back.

Only the standard library is used: the spec imports this module inside PyInstaller's process.
"""

from __future__ import annotations

import os
import platform
import re
import shutil
import struct
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

Item = tuple[str, bytes]  # (full TOC name such as "icudt73l/coll/root.res", the data file)
Entry = tuple[str, str, str]  # a PyInstaller TOC entry (dest_name, src_name, typecode)

ALIGN = 16  # icupkg pads every item (and the name table) to 16 bytes
PAD_BYTE = b"\xaa"  # icupkg's padding byte
CNV_MAX_KEPT = 16 * 1024  # converters up to this size (single-byte code pages) are kept
ICU_DATA_LIB = re.compile(r"^libicudata\.so\.\d+$")
DATA_SYMBOL = re.compile(r"^icudt\d+_dat$")


class IcuDataError(ValueError):
    """The ICU data library or package is not what this module expects (or could not be built)."""


# --- ELF: where the package is ------------------------------------------------------------------------

SHT_SYMTAB, SHT_DYNSYM, SHT_NOBITS = 2, 11, 8
ET_REL = 1
STB_GLOBAL, STT_OBJECT = 1, 1


@dataclass(frozen=True)
class _Section:
    name: str
    type: int
    addr: int
    offset: int
    size: int
    link: int
    align: int
    entsize: int


@dataclass(frozen=True)
class _Symbol:
    name: str
    value: int
    size: int
    shndx: int
    info: int
    table_offset: int  # file offset of the Elf_Sym entry, for patching


@dataclass(frozen=True)
class _Elf:
    is64: bool
    endian: str  # "<" or ">"
    type: int
    machine: int
    sections: list[_Section]


def _parse_elf(data: bytes | bytearray | memoryview, path: object) -> _Elf:
    if len(data) < 52 or bytes(data[:4]) != b"\x7fELF":
        raise IcuDataError(f"{path}: not an ELF file")
    if data[4] not in (1, 2) or data[5] not in (1, 2):
        raise IcuDataError(f"{path}: unknown ELF class {data[4]} or byte order {data[5]}")
    is64 = data[4] == 2
    e = "<" if data[5] == 1 else ">"
    try:
        e_type, e_machine = struct.unpack_from(e + "HH", data, 16)
        if is64:
            (shoff,) = struct.unpack_from(e + "Q", data, 40)
            shentsize, shnum, shstrndx = struct.unpack_from(e + "HHH", data, 58)
            sh_fmt = e + "IIQQQQIIQQ"
        else:
            (shoff,) = struct.unpack_from(e + "I", data, 32)
            shentsize, shnum, shstrndx = struct.unpack_from(e + "HHH", data, 46)
            sh_fmt = e + "IIIIIIIIII"
        raw = []
        for k in range(shnum if shoff else 0):
            f = struct.unpack_from(sh_fmt, data, shoff + k * shentsize)
            # name, type, flags, addr, offset, size, link, info, addralign, entsize
            raw.append((f[0], f[1], f[3], f[4], f[5], f[6], f[8], f[9]))
    except struct.error as exc:
        raise IcuDataError(f"{path}: truncated ELF section headers") from exc
    if not raw:
        raise IcuDataError(f"{path}: ELF file without section headers")
    if not 0 <= shstrndx < len(raw):
        raise IcuDataError(f"{path}: bad ELF section name table index {shstrndx}")
    names_at = raw[shstrndx][3]
    sections = [
        _Section(_cstr(data, names_at + n, path), t, a, o, s, link, al, es)
        for n, t, a, o, s, link, al, es in raw
    ]
    return _Elf(is64, e, e_type, e_machine, sections)


def _cstr(data: bytes | bytearray | memoryview, at: int, path: object) -> str:
    end = bytes(data[at : at + 4096]).find(b"\0")
    if at < 0 or end < 0:
        raise IcuDataError(f"{path}: unterminated string at offset {at}")
    return bytes(data[at : at + end]).decode("ascii", "replace")


def _symbols(data: bytes | bytearray | memoryview, elf: _Elf, table_type: int, path: object) -> list[_Symbol]:
    out: list[_Symbol] = []
    fmt = elf.endian + ("IBBHQQ" if elf.is64 else "IIIBBH")
    step = struct.calcsize(fmt)
    for sec in elf.sections:
        if sec.type != table_type:
            continue
        if not 0 <= sec.link < len(elf.sections):
            raise IcuDataError(f"{path}: symbol table {sec.name} links to no string table")
        strtab = elf.sections[sec.link].offset
        for k in range(sec.size // step):
            at = sec.offset + k * step
            f = struct.unpack_from(fmt, data, at)
            if elf.is64:
                name, info, _other, shndx, value, size = f
            else:
                name, value, size, info, _other, shndx = f
            out.append(_Symbol(_cstr(data, strtab + name, path), value, size, shndx, info, at))
    return out


def _find_symbol(
    data: bytes | bytearray | memoryview, path: object, symbol: str | None
) -> tuple[_Elf, _Symbol, int]:
    """The ELF, the data symbol (named ``symbol``, or the one ``icudtNN_dat``) and its file offset."""
    elf = _parse_elf(data, path)
    found: dict[str, _Symbol] = {}
    for table in (SHT_DYNSYM, SHT_SYMTAB):  # the dynamic table is what the loader uses
        for sym in _symbols(data, elf, table, path):
            wanted = sym.name == symbol if symbol else DATA_SYMBOL.match(sym.name)
            if wanted and sym.shndx != 0 and sym.name not in found:
                found[sym.name] = sym
    if not found:
        raise IcuDataError(
            f"{path}: defines no symbol {symbol or 'icudtNN_dat'} (.dynsym, .symtab): not an ICU data library"
        )
    if len(found) > 1:
        raise IcuDataError(f"{path}: several ICU data symbols ({', '.join(sorted(found))}); name one")
    sym = next(iter(found.values()))
    if sym.shndx >= len(elf.sections):
        raise IcuDataError(f"{path}: {sym.name} is not in a section (index {sym.shndx:#x})")
    sec = elf.sections[sym.shndx]
    if sec.type == SHT_NOBITS:
        raise IcuDataError(f"{path}: {sym.name} is in {sec.name}, which has no bytes in the file")
    if sym.size == 0:
        raise IcuDataError(f"{path}: {sym.name} has size 0")
    rel = sym.value if elf.type == ET_REL else sym.value - sec.addr
    if rel < 0 or rel + sym.size > sec.size or sec.offset + sec.size > len(data):
        raise IcuDataError(f"{path}: {sym.name} ({sym.size} bytes) does not lie inside {sec.name}")
    return elf, sym, sec.offset + rel


def read_blob(so_path: str | os.PathLike[str], symbol: str | None = None) -> tuple[str, bytes]:
    """The name of the ICU data symbol in ``so_path`` and its bytes (the whole package)."""
    data = Path(so_path).read_bytes()
    _, sym, offset = _find_symbol(data, so_path, symbol)
    return sym.name, data[offset : offset + sym.size]


def _soname(data: bytes, path: object) -> str | None:
    elf = _parse_elf(data, path)
    dyn = next((s for s in elf.sections if s.name == ".dynamic"), None)
    dynstr = next((s for s in elf.sections if s.name == ".dynstr"), None)
    if dyn is None or dynstr is None:
        return None
    fmt = elf.endian + ("qQ" if elf.is64 else "iI")
    step = struct.calcsize(fmt)
    for k in range(dyn.size // step):
        tag, val = struct.unpack_from(fmt, data, dyn.offset + k * step)
        if tag == 0:
            break
        if tag == 14:  # DT_SONAME
            return _cstr(data, dynstr.offset + val, path)
    return None


# --- the common data package ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Header:
    size: int  # headerSize: where the TOC starts
    endian: str  # "<" or ">"
    data_format: bytes
    format_version: tuple[int, ...]


def _data_header(blob: bytes, what: object) -> _Header:
    """The standard ICU data header (udata.h's DataHeader) at the start of ``blob``."""
    if len(blob) < 4 + 20:
        raise IcuDataError(f"{what}: {len(blob)} bytes, too short for an ICU data header")
    if blob[2:4] != b"\xda\x27":
        raise IcuDataError(f"{what}: no ICU data header (magic {blob[2:4].hex()} instead of da27)")
    endian = ">" if blob[8] else "<"  # UDataInfo.isBigEndian
    (size,) = struct.unpack_from(endian + "H", blob, 0)
    (info_size,) = struct.unpack_from(endian + "H", blob, 4)
    if info_size < 20 or size < 4 + info_size or size > len(blob):
        raise IcuDataError(f"{what}: bad ICU data header (headerSize {size}, info size {info_size})")
    return _Header(size, endian, bytes(blob[12:16]), tuple(blob[16:20]))


def _package_header(blob: bytes, what: object) -> _Header:
    head = _data_header(blob, what)
    if head.data_format != b"CmnD" or head.format_version[0] != 1:
        raise IcuDataError(
            f"{what}: data format {head.data_format!r} version {head.format_version[0]}, "
            "not an ICU common data package (CmnD version 1)"
        )
    if blob[9] != 0:  # UDataInfo.charsetFamily: 0 ASCII, 1 EBCDIC
        raise IcuDataError(f"{what}: an EBCDIC package (charset family {blob[9]}) is not supported")
    return head


def parse_package(blob: bytes, what: object = "ICU data package") -> tuple[bytes, list[Item]]:
    """(header, [(name, item bytes)]) of a common data package, in TOC order; checked throughout."""
    head = _package_header(blob, what)
    toc = head.size
    e = head.endian
    if toc + 4 > len(blob):
        raise IcuDataError(f"{what}: no room for the table of contents")
    (count,) = struct.unpack_from(e + "I", blob, toc)
    names_start = 4 + 8 * count
    if count == 0 or toc + names_start > len(blob):
        raise IcuDataError(f"{what}: table of contents with {count} items does not fit the package")
    entries = [struct.unpack_from(e + "II", blob, toc + 4 + 8 * i) for i in range(count)]
    first_data = entries[0][1]
    if first_data < names_start or toc + first_data > len(blob):
        raise IcuDataError(f"{what}: first item at {first_data}, inside the table of contents")
    names: list[str] = []
    for name_off, _ in entries:
        if not names_start <= name_off < first_data:
            raise IcuDataError(f"{what}: item name at {name_off} lies outside the name table")
        end = blob.find(b"\0", toc + name_off, toc + first_data)
        if end < 0:
            raise IcuDataError(f"{what}: unterminated item name at {name_off}")
        raw = blob[toc + name_off : end]
        try:
            names.append(raw.decode("ascii"))
        except UnicodeDecodeError as exc:
            raise IcuDataError(f"{what}: item name {raw!r} is not ASCII") from exc
    _check_names(names, what)
    bounds = []
    for i, (_, data_off) in enumerate(entries):
        end = entries[i + 1][1] if i + 1 < count else len(blob) - toc
        if not data_off < end <= len(blob) - toc:
            raise IcuDataError(
                f"{what}: item {names[i]} at {data_off}..{end}: offsets not increasing or out of the package"
            )
        if (toc + data_off) % ALIGN:
            raise IcuDataError(f"{what}: item {names[i]} at {toc + data_off} is not {ALIGN}-byte aligned")
        bounds.append((toc + data_off, toc + end))
    items: list[Item] = []
    for name, (start, end) in zip(names, bounds, strict=True):
        data = blob[start:end]
        _data_header(data, f"{what}: item {name}")  # each item is an ICU data file, as icupkg checks
        items.append((name, data))
    return blob[:toc], items


def _check_names(names: list[str], what: object) -> None:
    if not names:
        raise IcuDataError(f"{what}: no items")
    keys = [n.encode("ascii") for n in names]
    for a, b, name in zip(keys, keys[1:], names[1:], strict=False):
        if a >= b:
            raise IcuDataError(f"{what}: item names not sorted by strcmp (or repeated) at {name}")
    prefixes = {n.split("/", 1)[0] for n in names}
    if len(prefixes) != 1 or not all("/" in n for n in names):
        raise IcuDataError(f"{what}: items with different package prefixes {sorted(prefixes)[:5]}")
    prefix = prefixes.pop()
    if not re.fullmatch(r"icudt\d+[lbe]", prefix):
        raise IcuDataError(f"{what}: item prefix {prefix!r} is not icudtNN[lbe]")


def read_package(so_path: str | os.PathLike[str], symbol: str | None = None) -> tuple[bytes, list[Item]]:
    """(header, [(name, item bytes)]) of the ICU data package in the library ``so_path``.

    The package is the symbol ``symbol`` (by default the one ``icudtNN_dat``) found in .dynsym or
    .symtab; anything unexpected (not ELF, no such symbol, not a CmnD package, a broken TOC, unsorted
    names, an item without an ICU data header) raises ``IcuDataError``.
    """
    _, blob = read_blob(so_path, symbol)
    return parse_package(blob, so_path)


def write_package(header: bytes, items: Iterable[Item]) -> bytes:
    """The common data package of ``items`` with ``header``, laid out exactly as icupkg writes it.

    Items are sorted by name (``strcmp``), the name table is padded with 0xaa to 16 bytes and every
    item to a multiple of 16 bytes (icupkg pads each file it reads the same way); items taken from
    a package already are, so ``write_package(*parse_package(blob)) == blob``.
    """
    head = _package_header(header, "package header")
    if head.size != len(header):
        raise IcuDataError(f"package header: headerSize {head.size} but {len(header)} header bytes")
    e = head.endian
    ordered = sorted(items, key=lambda item: item[0].encode("ascii"))
    names = [name for name, _ in ordered]
    _check_names(names, "write_package")
    strings = b"".join(n.encode("ascii") + b"\0" for n in names)
    names_start = 4 + 8 * len(ordered)
    offset = names_start + len(strings)
    pad = -offset % ALIGN
    strings += PAD_BYTE * pad
    offset += pad
    toc = [struct.pack(e + "I", len(ordered))]
    body: list[bytes] = []
    name_off = names_start
    for name, data in ordered:
        _data_header(data, f"write_package: item {name}")
        data = data + PAD_BYTE * (-len(data) % ALIGN)
        toc.append(struct.pack(e + "II", name_off, offset))
        body.append(data)
        name_off += len(name) + 1
        offset += len(data)
    if head.size + offset > 0xFFFFFFFF:
        raise IcuDataError("write_package: the package would exceed 4 GiB")
    return header + b"".join(toc) + strings + b"".join(body)


# --- what is kept -----------------------------------------------------------------------------------

# A locale bundle is named by a locale ID: root, or language[_Script][_REGION][_VARIANT...], ICU's
# legacy forms included ("de__PHONEBOOK", "de_", "no_NO_NY", "ja_JP_TRADITIONAL", "es_419").
# Languages in ICU's data have 2 or 3 letters, so no data table (pool, units, plurals, icuver,
# res_index, supplementalData, tzdbNames...) looks like one.
LOCALE = re.compile(r"^(?:root|[a-z]{2,3}(?:_[A-Z][a-z]{3})?(?:_(?:[A-Z]{2}|[0-9]{3})?)?(?:_[A-Z0-9]+)*)$")
KEPT_LOCALES = re.compile(r"^(?:root|en|en_.*)$")


def split_name(name: str) -> tuple[str, str, str]:
    """(tree, stem, extension) of an item name, with or without the package prefix:
    "icudt73l/coll/de.res" -> ("coll", "de", "res"); "icudt73l/cnvalias.icu" -> ("", "cnvalias", "icu")."""
    path = PurePosixPath(re.sub(r"^icudt\d+[lbe]/", "", name))
    stem, dot, ext = path.name.rpartition(".")
    if not dot:
        stem, ext = path.name, ""
    tree = "" if str(path.parent) == "." else str(path.parent)
    return tree, stem, ext


def is_locale_bundle(name: str) -> bool:
    """A resource bundle of one locale (not one of ICU's data tables such as pool or res_index)."""
    _, stem, ext = split_name(name)
    return ext == "res" and bool(LOCALE.match(stem))


def verdict(name: str, size: int) -> tuple[bool, str]:
    """(kept?, category) of one item of the package; the categories are the summary's rows."""
    tree, stem, ext = split_name(name)
    if ext == "res" and LOCALE.match(stem):
        # Locale bundles, in every tree (top level: calendars, number symbols; coll: collation
        # tailorings; zone, curr, lang, region, unit: names; rbnf: spelled-out numbers; brkitr:
        # break-rule choices; translit). The app is English-only: root and English stay; any other
        # locale falls back to root, e.g. QCollator(QLocale("sv")) sorts by the root order, and
        # time-zone names in German come out in English or as GMT offsets.
        if KEPT_LOCALES.match(stem):
            return True, "locale bundles: root and English"
        return False, "locale bundles: other languages (fall back to root)"
    if ext == "res":
        # Data tables that are not locales, all kept: pool.res (the strings a tree's bundles
        # share) and res_index.res (a tree's list of locales) in every tree; supplementalData,
        # likelySubtags, metaZones, timezoneTypes, windowsZones, zoneinfo64 (the time-zone rules),
        # keyTypeData, icuver, icustd, numberingSystems, plurals, pluralRanges, dayPeriods,
        # langInfo, units, currencyNumericCodes, genderList, grammaticalFeatures, metadata,
        # curr/supplementalData, zone/tzdbNames.
        return True, "data tables (.res that are not locales)"
    if tree == "brkitr" and ext == "dict":
        # Word-break dictionaries for CJK, Thai, Lao, Khmer and Burmese (2.9 MB), used only by ICU's
        # break iterators; Qt breaks text itself (no ubrk_* import) and never asks for them.
        return False, "word-break dictionaries (CJK, Thai, Lao, Khmer, Burmese)"
    if ext == "cnv":
        # Code-page converters. The single-byte ones (windows-125x, ISO-8859-x, KOI8, IBM/DOS and
        # Mac code pages: 1-5 KB each) stay; the multi-byte CJK tables (Shift_JIS, EUC-JP, GB18030,
        # Big5, EUC-KR, EBCDIC DBCS: up to 0.5 MB each) go, and QStringDecoder for them is invalid.
        # UTF-8/16/32, Latin-1 and US-ASCII need no table (Qt and ICU convert them in code).
        if size <= CNV_MAX_KEPT:
            return True, f"converters up to {CNV_MAX_KEPT // 1024} KiB (single-byte code pages)"
        return False, f"converters over {CNV_MAX_KEPT // 1024} KiB (multi-byte CJK tables)"
    # Everything else stays: properties and normalization (*.icu: cnvalias, ulayout, uemoji,
    # unames; coll/ucadata.icu, the root collation; *.nrm), StringPrep profiles (*.spp),
    # confusables (*.cfu) and the break rules (brkitr/*.brk).
    return True, "other data (.icu, .nrm, .spp, .cfu, .brk)"


def keep(name: str, size: int) -> bool:
    """Whether the item ``name`` (``size`` bytes) stays in the package; see ``verdict`` for why."""
    return verdict(name, size)[0]


MBCS_OUTPUT_EXT_ONLY = 14  # ucnvmbcs.h: an extension-only table, based on another converter's table


def cnv_base_name(data: bytes) -> str | None:
    """For an extension-only converter (.cnv, MBCS_OUTPUT_EXT_ONLY) the converter whose base table
    it extends, else None. ICU cannot open it without its base (ucnvmbcs.cpp, ucnv_MBCSLoad)."""
    head = _data_header(data, "converter")
    if head.data_format != b"cnvt":
        return None
    e, at = head.endian, head.size
    (static_size,) = struct.unpack_from(e + "i", data, at)  # UConverterStaticData.structSize
    mbcs = at + static_size
    if static_size < 100 or mbcs + 32 > len(data) or data[at + 69] != 2:  # conversionType UCNV_MBCS
        return None
    version = data[mbcs : mbcs + 2]
    (flags,) = struct.unpack_from(e + "I", data, mbcs + 24)
    if flags & 0xFF != MBCS_OUTPUT_EXT_ONLY:
        return None
    if version[0] == 4:
        words = 8  # MBCS_HEADER_V4_LENGTH
    elif version[0] == 5:
        words = struct.unpack_from(e + "I", data, mbcs + 32)[0] & 0x3F  # options & MBCS_OPT_LENGTH_MASK
    else:
        raise IcuDataError(f"converter with unknown MBCS header version {version[0]}.{version[1]}")
    start = mbcs + 4 * words
    end = data.find(b"\0", start)
    if end < 0:
        raise IcuDataError("extension-only converter without a base table name")
    return data[start:end].decode("ascii")


@dataclass
class IcuSummary:
    """What ``reduce_icu_data`` kept and dropped (counts and item bytes by category)."""

    src: str = ""
    out: str = ""
    file_before: int = 0  # library sizes
    file_after: int = 0
    package_before: int = 0  # package (symbol) sizes
    package_after: int = 0
    seconds: float = 0.0
    kept: dict[str, list[int]] = field(default_factory=dict)  # category -> [count, bytes]
    dropped: dict[str, list[int]] = field(default_factory=dict)
    dropped_names: list[tuple[str, str]] = field(default_factory=list)  # (name, category)

    def add(self, name: str, size: int, kept: bool, category: str) -> None:
        row = (self.kept if kept else self.dropped).setdefault(category, [0, 0])
        row[0] += 1
        row[1] += size
        if not kept:
            self.dropped_names.append((name, category))

    @property
    def kept_items(self) -> int:
        return sum(n for n, _ in self.kept.values())

    @property
    def dropped_items(self) -> int:
        return sum(n for n, _ in self.dropped.values())

    def __str__(self) -> str:
        mib = 2**20
        lines = [
            f"ICU data {Path(self.src).name}: {self.file_before / mib:.1f} -> "
            f"{self.file_after / mib:.1f} MiB ({self.kept_items} items kept, {self.dropped_items} "
            f"dropped, {self.seconds:.1f} s)"
        ]
        for verb, table in (("kept", self.kept), ("dropped", self.dropped)):
            for category, (n, size) in sorted(table.items(), key=lambda kv: -kv[1][1]):
                lines.append(f"  {verb:7} {n:5} items {size / mib:6.2f} MiB  {category}")
        return "\n".join(lines)


def select(
    items: list[Item], keep_fn: Callable[[str, int], bool] | None = None
) -> tuple[list[Item], IcuSummary]:
    """The items to keep and a summary. ``keep_fn`` (default ``verdict``'s rule) decides item by
    item; then an extension-only converter whose base converter is dropped is dropped too (icupkg
    checks the same dependency): ICU could not open it anyway."""
    summary = IcuSummary()
    decided: dict[str, tuple[bool, str]] = {}
    for name, data in items:
        ok, category = verdict(name, len(data))
        if keep_fn is not None and keep_fn(name, len(data)) != ok:
            ok = not ok
            category = f"{'kept' if ok else 'dropped'} by the caller's rule"
        decided[name] = (ok, category)
    by_stem = {split_name(n)[1]: n for n, _ in items if split_name(n)[2] == "cnv"}
    for name, data in items:
        if decided[name][0] and split_name(name)[2] == "cnv":
            base = cnv_base_name(data)
            base_item = by_stem.get(base) if base else None
            if base and (base_item is None or not decided[base_item][0]):
                decided[name] = (False, "extension-only converters whose base table is dropped (CJK)")
    kept = []
    for name, data in items:
        ok, category = decided[name]
        summary.add(name, len(data), ok, category)
        if ok:
            kept.append((name, data))
    return kept, summary


# --- building the library -----------------------------------------------------------------------------

TOOLS = ("objcopy", "ld", "objdump", "nm")
# uname -m -> (objcopy's BFD output target, BFD architecture), when objdump cannot say
_BFD_BY_MACHINE = {
    "x86_64": ("elf64-x86-64", "i386:x86-64"),
    "aarch64": ("elf64-littleaarch64", "aarch64"),
}


def missing_tools() -> list[str]:
    """The binutils programs this module needs and PATH lacks (empty: everything is there)."""
    return [t for t in TOOLS if shutil.which(t) is None]


def _run(cmd: list[str], cwd: str | os.PathLike[str] | None = None) -> str:
    try:
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    except FileNotFoundError as exc:
        raise IcuDataError(f"{cmd[0]} is missing (install binutils)") from exc
    if proc.returncode != 0:
        raise IcuDataError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return proc.stdout


def bfd_target(reference: str | os.PathLike[str] | None = None) -> tuple[str, str]:
    """(BFD output target, BFD architecture) for objcopy: those of ``reference`` (``objdump -f``),
    else of this machine (``uname -m``); IcuDataError for a machine not known here."""
    if reference is not None and shutil.which("objdump"):
        out = _run(["objdump", "-f", str(reference)])
        fmt = re.search(r"file format (\S+)", out)
        arch = re.search(r"architecture: ([^,\s]+)", out)
        if fmt and arch:
            return fmt.group(1), arch.group(1)
    machine = platform.machine()
    if machine not in _BFD_BY_MACHINE:
        raise IcuDataError(
            f"no objcopy target known for machine {machine!r} (known: {', '.join(_BFD_BY_MACHINE)}); "
            "pass reference= a library of this machine"
        )
    return _BFD_BY_MACHINE[machine]


def _patch_symbol(path: Path, name: str, size: int) -> None:
    """Make ``name`` a global data object of ``size`` bytes, as in ICU's own library (objcopy's
    _binary_*_start symbols have no type and no size)."""
    data = bytearray(path.read_bytes())
    elf = _parse_elf(data, path)
    hits = 0
    for table in (SHT_DYNSYM, SHT_SYMTAB):
        for sym in _symbols(data, elf, table, path):
            if sym.name != name:
                continue
            info = (STB_GLOBAL << 4) | STT_OBJECT
            if elf.is64:  # st_name I, st_info B, st_other B, st_shndx H, st_value Q, st_size Q
                struct.pack_into(elf.endian + "B", data, sym.table_offset + 4, info)
                struct.pack_into(elf.endian + "Q", data, sym.table_offset + 16, size)
            else:  # st_name I, st_value I, st_size I, st_info B, st_other B, st_shndx H
                struct.pack_into(elf.endian + "I", data, sym.table_offset + 8, size)
                struct.pack_into(elf.endian + "B", data, sym.table_offset + 12, info)
            hits += 1
    if not hits:
        raise IcuDataError(f"{path}: {name} not found after linking")
    path.write_bytes(data)


def build_library(
    items_blob: bytes,
    out_path: str | os.PathLike[str],
    soname: str = "libicudata.so.73",
    symbol: str = "icudt73_dat",
    *,
    reference: str | os.PathLike[str] | None = None,
) -> None:
    """Link the package ``items_blob`` into the shared library ``out_path``, whose only export is
    the read-only, 16-byte aligned data object ``symbol``; SONAME ``soname``.

    objcopy -I binary wraps the bytes in an object file for this machine (or ``reference``'s: its
    BFD target from ``objdump -f``), its .data becomes .rodata and its _binary_*_start symbol
    ``symbol``; ld -shared links it (no executable stack, symbols stripped: .dynsym stays). The
    result is checked: ``nm -D`` lists ``symbol`` and the bytes read back are ``items_blob``.
    """
    missing = [t for t in ("objcopy", "ld", "nm") if shutil.which(t) is None]
    if missing:
        raise IcuDataError(f"cannot build the ICU data library: {', '.join(missing)} missing (binutils)")
    target, arch = bfd_target(reference)
    out = Path(out_path)
    with tempfile.TemporaryDirectory(prefix="icudata-") as tmp:
        Path(tmp, "icudata.bin").write_bytes(items_blob)
        _run(
            [
                "objcopy", "-I", "binary", "-O", target, "-B", arch,
                "--rename-section", ".data=.rodata,alloc,load,readonly,data,contents",
                # (binutils versions differ in whether the old or the new name is matched)
                "--set-section-alignment", f".data={ALIGN}",
                "--set-section-alignment", f".rodata={ALIGN}",
                "--redefine-sym", f"_binary_icudata_bin_start={symbol}",
                "--strip-symbol", "_binary_icudata_bin_end",
                "--strip-symbol", "_binary_icudata_bin_size",
                "icudata.bin", "icudata.o",
            ],
            cwd=tmp,
        )  # fmt: skip
        linked = Path(tmp, "icudata.so")
        _run(
            [
                "ld", "-shared", "-soname", soname, "-z", "noexecstack", "--hash-style=gnu",
                "--build-id", "-s", "-o", str(linked), "icudata.o",
            ],
            cwd=tmp,
        )  # fmt: skip
        _patch_symbol(linked, symbol, len(items_blob))
        exported = _run(["nm", "-D", "--defined-only", "--format=posix", str(linked)]).split()
        if symbol not in exported:
            raise IcuDataError(f"{linked}: nm -D does not list {symbol}")
        so = linked.read_bytes()
        elf, sym, _ = _find_symbol(so, linked, symbol)
        sec = elf.sections[sym.shndx]
        if sec.name != ".rodata" or sec.align < ALIGN or sym.value % ALIGN:
            raise IcuDataError(
                f"{linked}: {symbol} at {sym.value:#x} in {sec.name} (aligned {sec.align}), "
                f"expected a {ALIGN}-byte aligned .rodata"
            )
        if read_blob(linked, symbol)[1] != items_blob:
            raise IcuDataError(f"{linked}: {symbol} does not read back as the package written")
        got_soname = _soname(so, linked)
        if got_soname != soname:
            raise IcuDataError(f"{linked}: SONAME {got_soname!r}, expected {soname!r}")
        os.chmod(linked, 0o755)
        part = out.with_name(f".{out.name}.{os.getpid()}.part")
        try:
            shutil.move(str(linked), part)
            os.replace(part, out)
        finally:
            part.unlink(missing_ok=True)


def reduce_icu_data(
    src_so: str | os.PathLike[str],
    out_so: str | os.PathLike[str],
    keep_fn: Callable[[str, int], bool] | None = None,
) -> IcuSummary:
    """Write to ``out_so`` the ICU data library ``src_so`` with only the items ``keep`` keeps.

    Same SONAME and symbol as the original; written to a temporary file beside ``out_so`` and
    renamed into place once read back and compared, so ``out_so`` is never half-written. Returns the
    summary (``str()`` of it is a short report). Raises IcuDataError on anything unexpected.
    """
    start = time.monotonic()
    src = Path(src_so)
    out = Path(out_so)
    data = src.read_bytes()
    _, sym, offset = _find_symbol(data, src, None)
    header, items = parse_package(data[offset : offset + sym.size], src)
    kept, summary = select(items, keep_fn)
    if not any(split_name(n)[:2] == ("coll", "ucadata") for n, _ in kept):
        raise IcuDataError(f"{src}: coll/ucadata.icu (the root collation) would be dropped")
    blob = write_package(header, kept)
    soname = _soname(data, src) or src.name
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        build_library(blob, tmp, soname=soname, symbol=sym.name, reference=src)
        _, again = read_package(tmp, sym.name)
        if again != sorted(kept, key=lambda item: item[0].encode("ascii")):
            raise IcuDataError(f"{tmp}: the items read back differ from those kept")
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    summary.src, summary.out = str(src), str(out)
    summary.file_before, summary.file_after = len(data), out.stat().st_size
    summary.package_before, summary.package_after = sym.size, len(blob)
    summary.seconds = time.monotonic() - start
    return summary


def replace_icu_data(
    binaries: list[Entry], cache_dir: str | os.PathLike[str]
) -> tuple[list[Entry], list[IcuSummary]]:
    """The spec's entry point (Linux): every ``libicudata.so.NN`` in the Analysis TOC ``binaries``
    is replaced by its reduced copy under ``cache_dir`` (same destination). Returns the new TOC and
    one summary per library replaced. Raises IcuDataError when a reduction fails (binutils missing:
    check ``missing_tools()`` first to build without the reduction)."""
    out: list[Entry] = []
    summaries: list[IcuSummary] = []
    for dest, src, typecode in binaries:
        name = PurePosixPath(dest.replace("\\", "/")).name
        if typecode != "SYMLINK" and ICU_DATA_LIB.match(name) and os.path.isfile(src):
            target = Path(cache_dir) / dest.replace("\\", "/")
            summaries.append(reduce_icu_data(src, target))
            src = str(target)
        out.append((dest, src, typecode))
    return out, summaries
