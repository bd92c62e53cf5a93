"""installer/icu_data.py: the ICU data package is read and written exactly as ICU's icupkg does, the
keep policy keeps what an English-only Qt app needs, and Qt behaves the same with the reduced
library, except for the locales and converters dropped on purpose.

The behaviour check runs this file as a script (``--probe``) twice, with LD_LIBRARY_PATH on a folder
of links to PySide6's Qt libraries that holds either the original libicudata or the reduced one,
and compares what Qt answered. Run with ``-s`` to see the sizes, the time and the differences.
"""

from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "installer"))

import icu_data  # noqa: E402

QT_LIB = None
try:
    import PySide6

    QT_LIB = Path(PySide6.__file__).parent / "Qt" / "lib"
except ImportError:  # pragma: no cover - PySide6 is a dependency
    pass


def _original() -> Path | None:
    if QT_LIB is None or not QT_LIB.is_dir():
        return None
    found = sorted(p for p in QT_LIB.glob("libicudata.so.*") if icu_data.ICU_DATA_LIB.match(p.name))
    return found[0] if found else None


ORIGINAL = _original()


# --- the probe: what Qt answers, run in a subprocess ------------------------------------------------


def probe(pdf_dir: str) -> dict[str, object]:
    """Everything Qt does with ICU (and a few things it might), as a flat dict of JSON values."""
    import functools
    import hashlib

    import pypdf
    from PySide6.QtCore import (
        QBuffer,
        QByteArray,
        QCollator,
        QDate,
        QDateTime,
        QIODevice,
        QLocale,
        QStringConverter,
        QStringDecoder,
        QStringEncoder,
        Qt,
        QTime,
        QTimeZone,
        QUrl,
        QXmlStreamReader,
    )
    from PySide6.QtGui import QImage, QPageSize, QPainter, QPdfWriter, QTextDocument
    from PySide6.QtSvg import QSvgRenderer
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication([])  # noqa: F841 - Qt needs it alive
    out: dict[str, object] = {}
    with open("/proc/self/maps", encoding="utf-8") as f:
        out["loaded_icudata"] = sorted({ln.split()[-1] for ln in f if "libicudata" in ln})

    # QCollator: ucol_open/strcoll/getSortKey.
    words = ["zebra", "Äpfel", "apple", "Zürich", "Ab", "äb", "résumé", "resume", "Straße", "strasse",
             "Ørsted", "öl", "Ol", "ıi", "Ii", "item10", "item9", "co-op", "coop", "Å", "z", "Ч", "ель",
             "Ёж", "ёлка", "Елка", "яма", "Аист", "中文", "日本"]  # fmt: skip
    for loc in ["en_US", "en_GB", "de_DE", "fr_FR", "ru_RU", "sv_SE", "C"]:
        c = QCollator(QLocale(loc))
        out[f"sort/{loc}"] = sorted(words, key=functools.cmp_to_key(c.compare))
        out[f"sortkey-order/{loc}"] = sorted(
            words, key=functools.cmp_to_key(lambda a, b, c=c: c.sortKey(a).compare(c.sortKey(b)))
        )
        c.setNumericMode(True)
        out[f"sort-numeric/{loc}"] = sorted(words, key=functools.cmp_to_key(c.compare))
        c.setNumericMode(False)
        c.setCaseSensitivity(Qt.CaseSensitivity.CaseInsensitive)
        out[f"compare-ci/{loc}"] = [c.compare("apple", "APPLE"), c.compare("straße", "STRASSE")]
        c.setIgnorePunctuation(True)
        out[f"compare-ignore-punctuation/{loc}"] = c.compare("co-op", "coop")

    # QLocale::toUpper/toLower: u_strToUpper/u_strToLower with the locale's special casing.
    samples = ["i", "I", "straße", "ǆ", "ﬁ", "άλφα ΆΛΦΑ", "İstanbul ıi", "Ĳsselmeer", "ŉ"]
    for loc in ["en_US", "tr_TR", "az_AZ", "lt_LT", "el_GR", "nl_NL", "de_DE"]:
        L = QLocale(loc)
        out[f"upper/{loc}"] = [L.toUpper(s) for s in samples]
        out[f"lower/{loc}"] = [L.toLower(s) for s in samples]

    # QStringConverter by name: ucnv_open. PySide6 wraps no decode(), QXmlStreamReader decodes.
    sample = bytes(range(0x80, 0x100)) + "Привет".encode("cp1251") + b"\x82\xa0\x93\xfa\x96\x7b"

    def xml_decode(codec: str, data: bytes) -> str:
        buf = QBuffer()
        buf.setData(QByteArray(f'<?xml version="1.0" encoding="{codec}"?><a>'.encode() + data + b"</a>"))
        buf.open(QIODevice.OpenModeFlag.ReadOnly)
        reader = QXmlStreamReader(buf)
        text = []
        while not reader.atEnd():
            if reader.readNext() == QXmlStreamReader.TokenType.Characters:
                text.append(reader.text())
        return f"error: {reader.errorString()}" if reader.hasError() else "".join(text)

    single_byte = [
        "windows-1251",
        "windows-1252",
        "ISO-8859-1",
        "ISO-8859-15",
        "ISO-8859-7",
        "KOI8-R",
        "IBM866",
    ]
    multi_byte = ["Shift_JIS", "EUC-JP", "GBK", "GB18030", "Big5", "EUC-KR"]
    for codec in [*single_byte, "macintosh", "UTF-8", *multi_byte]:
        dec = QStringDecoder(codec, QStringConverter.Flag.Default)
        out[f"codec/{codec}/decoder-valid"] = dec.isValid()
        out[f"codec/{codec}/encoder-valid"] = QStringEncoder(codec, QStringConverter.Flag.Default).isValid()
        out[f"codec/{codec}/name"] = dec.name()
        out[f"codec/{codec}/decoded"] = xml_decode(codec, sample)
    available = QStringConverter.availableCodecs()
    out["codecs/available-count"] = len(available)
    for name in ["windows-1251", "ISO-8859-15", "Shift_JIS", "GB18030"]:
        out[f"codecs/available/{name}"] = name in available

    # QTimeZone: rules from the system's tz database, names from ICU (ucal_getTimeZoneDisplayName).
    zones = ["Europe/Berlin", "America/New_York", "Asia/Tokyo", "Europe/Moscow", "UTC", "Australia/Lord_Howe"]
    times = [QTimeZone.TimeType.StandardTime, QTimeZone.TimeType.DaylightTime, QTimeZone.TimeType.GenericTime]
    kinds = [QTimeZone.NameType.LongName, QTimeZone.NameType.ShortName, QTimeZone.NameType.OffsetName]
    for zone in zones:
        tz = QTimeZone(zone.encode())
        winter = QDateTime(QDate(2024, 1, 15), QTime(12, 0), tz)
        summer = QDateTime(QDate(2024, 7, 15), QTime(12, 0), tz)
        out[f"tz/{zone}/valid"] = tz.isValid()
        out[f"tz/{zone}/abbreviations"] = [tz.abbreviation(winter), tz.abbreviation(summer)]
        out[f"tz/{zone}/offsets"] = [tz.offsetFromUtc(winter), tz.offsetFromUtc(summer)]
        for loc in ["en_US", "en_GB", "de_DE", "ru_RU"]:
            L = QLocale(loc)
            for t in times:
                for n in kinds:
                    out[f"tz/{zone}/{loc}/{t.name}/{n.name}"] = tz.displayName(t, n, L)
            out[f"tz/{zone}/{loc}/in-summer"] = tz.displayName(summer, QTimeZone.NameType.LongName, L)
    out["tz/available-count"] = len(QTimeZone.availableTimeZoneIds())
    out["tz/windows-id"] = bytes(QTimeZone.ianaIdToWindowsId(b"Europe/Berlin")).decode()

    # QUrl and IDNA (Qt's own code, no ICU).
    for s in ["bücher.example", "https://例え.テスト/パス?q=ü", "http://xn--bcher-kva.example/", "faß.de"]:
        u = QUrl.fromUserInput(s)
        out[f"url/{s}"] = [u.toString(), bytes(u.toEncoded()).decode(), u.host(), u.isValid()]
    out["url/toAce"] = bytes(QUrl.toAce("bücher.example")).decode()
    out["url/fromAce"] = QUrl.fromAce(b"xn--bcher-kva.example")

    # QDateTime/QLocale formatting: Qt's own CLDR tables, except time-zone names (ICU).
    dt = QDateTime(QDate(2024, 3, 5), QTime(14, 7, 9), QTimeZone(b"Europe/Berlin"))
    for loc in ["en_US", "en_GB", "de_DE", "ru_RU", "ja_JP", "ar_EG"]:
        L = QLocale(loc)
        out[f"format/{loc}/long"] = L.toString(dt, QLocale.FormatType.LongFormat)
        out[f"format/{loc}/short"] = L.toString(dt, QLocale.FormatType.ShortFormat)
        out[f"format/{loc}/date"] = L.toString(dt.date(), "dddd d MMMM yyyy")
        out[f"format/{loc}/zone"] = L.toString(dt, "yyyy-MM-dd HH:mm:ss t")
        out[f"format/{loc}/number"] = L.toString(1234567.891, "f", 2)
        out[f"format/{loc}/currency"] = L.toCurrencyString(1234.5)
        out[f"format/{loc}/names"] = [L.monthName(3), L.dayName(2), L.nativeLanguageName()]

    # An SVG icon, rendered.
    svg = QSvgRenderer(
        QByteArray(
            b'<svg xmlns="http://www.w3.org/2000/svg" width="32" height="32"><circle cx="16" cy="16" r="12" '
            b'fill="#2a6" stroke="#124" stroke-width="3"/><text x="8" y="21" font-size="12">Ab</text></svg>'
        )
    )
    image = QImage(32, 32, QImage.Format.Format_ARGB32)
    image.fill(0)
    painter = QPainter(image)
    svg.render(painter)
    painter.end()
    out["svg/pixels"] = hashlib.sha1(bytes(image.constBits())).hexdigest()

    # A QTextDocument printed to PDF with QPdfWriter: the text and the page content streams (the
    # file itself differs from run to run: dates, document id, font subsets).
    doc = QTextDocument()
    doc.setHtml(
        "<h1>Heading test</h1><p>Grüße — Привет — Ελληνικά — €1,234.50 — İstanbul — 0.12° −0.34°</p>"
        "<table border=1><tr><td>RS</td><td>TS</td></tr><tr><td>GOOD</td><td>BAD</td></tr></table>"
        + "<p>" + "Lorem ipsum dolor sit amet, consectetur adipiscing elit. " * 200 + "</p>"
    )  # fmt: skip
    pdf_path = Path(pdf_dir) / "document.pdf"
    writer = QPdfWriter(str(pdf_path))
    writer.setPageSize(QPageSize(QPageSize.PageSizeId.A4))
    writer.setResolution(300)
    doc.print_(writer)
    del writer
    pdf = pypdf.PdfReader(pdf_path)
    out["pdf/pages"] = len(pdf.pages)
    out["pdf/text"] = [p.extract_text() for p in pdf.pages]
    out["pdf/content"] = [hashlib.sha1(p.get_contents().get_data()).hexdigest() for p in pdf.pages]

    # The app's own protocol of the demo trial (QPainter on QPdfWriter), without its time stamp.
    sys.path.insert(0, str(ROOT))
    from heading_gui.cli import main

    report = Path(pdf_dir) / "protocol.pdf"
    assert main(["report", str(ROOT / "resources" / "demo" / "demo.hgtrial"), "-o", str(report)]) == 0
    protocol = pypdf.PdfReader(report)
    out["protocol/pages"] = len(protocol.pages)
    out["protocol/text"] = [
        re.sub(r"Generated\s+\S+\s+\S+", "Generated <time>", p.extract_text()) for p in protocol.pages
    ]
    return out


# What may differ with the reduced data: the converters and the locales dropped on purpose.
ALLOWED_DIFFERENCES = [
    # multi-byte CJK converters: QStringDecoder/QStringEncoder invalid, not listed as available
    (r"^codec/(Shift_JIS|EUC-JP|GBK|GB18030|Big5|EUC-KR)/", "CJK converter dropped"),
    (r"^codecs/available", "CJK converters no longer available"),
    # collation tailorings of dropped locales: root order (Latin before Cyrillic, å/ä/ö as a/o)
    (r"^(sort|sortkey-order|sort-numeric)/(ru_RU|sv_SE)$", "collation tailoring of a dropped locale"),
    # time-zone names of dropped locales: English names, or GMT offsets for short names
    (r"^tz/[^/]+(/[^/]+)?/(de_DE|ru_RU)/", "time-zone names of a dropped locale"),
    (r"^format/(de_DE|ru_RU|ja_JP|ar_EG)/(long|zone)$", "time-zone name in a dropped locale's format"),
]


def _allowed(key: str) -> str | None:
    return next((why for pattern, why in ALLOWED_DIFFERENCES if re.search(pattern, key)), None)


# --- unit tests: the package format -----------------------------------------------------------------

needs_original = pytest.mark.skipif(ORIGINAL is None, reason="PySide6's libicudata.so.* not found")
needs_binutils = pytest.mark.skipif(
    bool(icu_data.missing_tools()),
    reason=f"binutils missing: {', '.join(icu_data.missing_tools())} (needed to link the library)",
)


def _item(payload: bytes, fmt: bytes = b"ResB") -> bytes:
    """A minimal ICU data file: a 32-byte header (little endian, ASCII) and ``payload``."""
    info = struct.pack("<HHBBBB4s4s4s", 20, 0, 0, 0, 2, 0, fmt, bytes([3, 0, 0, 0]), bytes([1, 0, 0, 0]))
    head = struct.pack("<H2s", 32, b"\xda\x27") + info
    return head + b"\0" * (32 - len(head)) + payload


def _package_header() -> bytes:
    info = struct.pack("<HHBBBB4s4s4s", 20, 0, 0, 0, 2, 0, b"CmnD", bytes([1, 0, 0, 0]), bytes([3, 0, 0, 0]))
    head = struct.pack("<H2s", 32, b"\xda\x27") + info
    return head + b"\0" * (32 - len(head))


def _toc(blob: bytes) -> tuple[int, list[tuple[int, int]]]:
    (hs,) = struct.unpack_from("<H", blob, 0)
    (count,) = struct.unpack_from("<I", blob, hs)
    return hs, [struct.unpack_from("<II", blob, hs + 4 + 8 * i) for i in range(count)]


@pytest.fixture(scope="module")
def original_package() -> tuple[bytes, bytes, list[icu_data.Item]]:
    if ORIGINAL is None:
        pytest.skip("PySide6's libicudata.so.* not found")
    _, blob = icu_data.read_blob(ORIGINAL)
    header, items = icu_data.parse_package(blob, ORIGINAL)
    return blob, header, items


@needs_original
def test_original_is_read_from_its_symbol(original_package) -> None:
    blob, header, items = original_package
    name, _ = icu_data.read_blob(ORIGINAL)
    assert re.fullmatch(r"icudt\d+_dat", name)
    assert header[2:4] == b"\xda\x27" and header[12:16] == b"CmnD" and len(header) % 16 == 0
    assert len(items) > 3000
    names = [n for n, _ in items]
    assert f"{names[0].split('/')[0]}/coll/ucadata.icu" in names
    assert sum(len(d) for _, d in items) < len(blob)


@needs_original
def test_write_package_reproduces_the_original_byte_for_byte(original_package) -> None:
    blob, header, items = original_package
    assert icu_data.write_package(header, items) == blob
    # the item order of the input does not matter: names are sorted as ICU binary-searches them
    assert icu_data.write_package(header, list(reversed(items))) == blob


@needs_original
def test_subset_has_sorted_toc_and_aligned_items(original_package) -> None:
    _, header, items = original_package
    subset = [it for i, it in enumerate(items) if i % 7 == 0]
    blob = icu_data.write_package(header, subset)
    assert blob[: len(header)] == header
    hs, entries = _toc(blob)
    names = [blob[hs + n : blob.index(b"\0", hs + n)] for n, _ in entries]
    assert names == sorted(names) and len(names) == len(subset)
    assert all((hs + off) % 16 == 0 for _, off in entries)
    names_end = blob.index(b"\0", hs + entries[-1][0]) + 1
    assert set(blob[names_end : hs + entries[0][1]]) <= {0xAA}  # icupkg's padding
    assert icu_data.parse_package(blob)[1] == sorted(subset, key=lambda it: it[0].encode())


def test_write_pads_and_sorts_like_icupkg() -> None:
    items = [("icudt73l/b.res", _item(b"x" * 5)), ("icudt73l/a.cnv", _item(b"y" * 16, b"cnvt"))]
    blob = icu_data.write_package(_package_header(), items)
    hs, entries = _toc(blob)
    assert hs == 32 and len(entries) == 2
    # names right after the entries, NUL-terminated, sorted; then 0xaa up to 16 bytes
    names_at = 4 + 8 * 2
    assert entries[0][0] == names_at and blob[hs + names_at : hs + names_at + 15] == b"icudt73l/a.cnv\0"
    assert entries[1][0] == names_at + 15
    assert entries[0][1] == 64 and blob[hs + 50 : hs + 64] == b"\xaa" * 14
    # every item is padded with 0xaa to a multiple of 16
    assert entries[1][1] == 64 + 48
    assert blob[hs + entries[1][1] + 37 :] == b"\xaa" * 11
    header, back = icu_data.parse_package(blob)
    assert header == _package_header()
    assert back == [("icudt73l/a.cnv", items[1][1]), ("icudt73l/b.res", items[0][1] + b"\xaa" * 11)]


# in a package of two items with a 32-byte header: the TOC's uint32 fields
TOC_COUNT, FIRST_DATA_OFFSET, SECOND_DATA_OFFSET = 32, 32 + 4 + 4, 32 + 4 + 8 + 4


def _put(blob: bytes, at: int, value: int) -> bytes:
    return blob[:at] + struct.pack("<I", value) + blob[at + 4 :]


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda b: b"\x20\x00\x00\x00" + b[4:], "no ICU data header"),
        (lambda b: b[:12] + b"CmnX" + b[16:], "not an ICU common data package"),
        (lambda b: b[:16] + b"\x02" + b[17:], "not an ICU common data package"),
        (lambda b: b[:9] + b"\x01" + b[10:], "EBCDIC"),
        (lambda b: _put(b, TOC_COUNT, 10**6), "does not fit"),
        (lambda b: _put(b, FIRST_DATA_OFFSET, 8), "inside the table of contents"),
        (lambda b: _put(b, SECOND_DATA_OFFSET, 10**6), "out of the package"),
        (lambda b: _put(b, SECOND_DATA_OFFSET, 72), "aligned"),
        (lambda b: b.replace(b"icudt73l/a.cnv", b"icudt73l/z.cnv"), "not sorted"),
        (lambda b: b.replace(b"icudt73l/b.res", b"icudt74l/b.res"), "different package prefixes"),
        (lambda b: b[:96] + b"\0\0\0\0" + b[100:], "item icudt73l/a.cnv: no ICU data header"),
    ],
)
def test_parse_package_fails_loudly(damage, message) -> None:
    items = [("icudt73l/a.cnv", _item(b"y" * 16, b"cnvt")), ("icudt73l/b.res", _item(b"x" * 5))]
    good = icu_data.write_package(_package_header(), items)
    icu_data.parse_package(good)
    with pytest.raises(icu_data.IcuDataError, match=message):
        icu_data.parse_package(damage(good))


def test_read_package_rejects_what_is_not_an_icu_data_library(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(icu_data.IcuDataError, match="not an ELF file"):
        icu_data.read_package(text)
    python = Path(os.path.realpath(sys.executable))  # an ELF file without ICU data
    with pytest.raises(icu_data.IcuDataError, match="defines no symbol icudtNN_dat"):
        icu_data.read_package(python)
    with pytest.raises(icu_data.IcuDataError, match="defines no symbol icudt99_dat"):
        icu_data.read_package(python, "icudt99_dat")


@pytest.mark.skipif(QT_LIB is None or not any(QT_LIB.glob("libicuuc.so.*")), reason="no libicuuc in PySide6")
def test_read_package_names_the_missing_symbol() -> None:
    uc = next(QT_LIB.glob("libicuuc.so.*"))  # references icudtNN_dat but does not define it
    with pytest.raises(icu_data.IcuDataError, match="icudtNN_dat"):
        icu_data.read_package(uc)


# --- unit tests: the keep policy ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "size", "kept"),
    [
        # top-level data tables, not locales
        ("icudt73l/supplementalData.res", 241664, True),
        ("icudt73l/likelySubtags.res", 268496, True),
        ("icudt73l/metaZones.res", 43264, True),
        ("icudt73l/timezoneTypes.res", 20256, True),
        ("icudt73l/windowsZones.res", 22624, True),
        ("icudt73l/zoneinfo64.res", 151344, True),
        ("icudt73l/keyTypeData.res", 7216, True),
        ("icudt73l/pool.res", 159280, True),
        ("icudt73l/res_index.res", 8560, True),
        ("icudt73l/icuver.res", 144, True),
        ("icudt73l/icustd.res", 96, True),
        ("icudt73l/numberingSystems.res", 6032, True),
        ("icudt73l/plurals.res", 35296, True),
        ("icudt73l/pluralRanges.res", 3520, True),
        ("icudt73l/dayPeriods.res", 19712, True),
        ("icudt73l/langInfo.res", 148368, True),
        ("icudt73l/units.res", 16736, True),
        ("icudt73l/currencyNumericCodes.res", 3104, True),
        ("icudt73l/genderList.res", 544, True),
        ("icudt73l/grammaticalFeatures.res", 5008, True),
        ("icudt73l/metadata.res", 37728, True),
        ("icudt73l/curr/supplementalData.res", 27264, True),
        ("icudt73l/zone/tzdbNames.res", 8176, True),
        # properties, normalization, StringPrep, confusables, the root collation, break rules
        ("icudt73l/cnvalias.icu", 63984, True),
        ("icudt73l/unames.icu", 296000, True),
        ("icudt73l/uts46.nrm", 59760, True),
        ("icudt73l/nfkc.nrm", 55120, True),
        ("icudt73l/rfc3491.spp", 20528, True),
        ("icudt73l/confusables.cfu", 45648, True),
        ("icudt73l/coll/ucadata.icu", 570256, True),
        ("icudt73l/brkitr/word.brk", 22592, True),
        ("icudt73l/brkitr/line_cj.brk", 24928, True),
        # root and English in every tree, pool and res_index in every tree
        ("icudt73l/root.res", 105840, True),
        ("icudt73l/en.res", 4000, True),
        ("icudt73l/en_001.res", 4000, True),
        ("icudt73l/en_US_POSIX.res", 400, True),
        ("icudt73l/coll/root.res", 100, True),
        ("icudt73l/coll/en_US_POSIX.res", 100, True),
        ("icudt73l/zone/en_GB.res", 100, True),
        ("icudt73l/curr/pool.res", 186960, True),
        ("icudt73l/unit/res_index.res", 4512, True),
        ("icudt73l/translit/root.res", 1086544, True),
        ("icudt73l/brkitr/en.res", 1776, True),
        ("coll/en.res", 100, True),  # names without the package prefix work too
        # other locales, in every tree, legacy forms included
        ("icudt73l/de.res", 30000, False),
        ("icudt73l/enx.res", 100, False),  # a language that merely starts with "en"
        ("icudt73l/sr_Latn_BA.res", 100, False),
        ("icudt73l/es_419.res", 100, False),
        ("icudt73l/ca_ES_VALENCIA.res", 100, False),
        ("icudt73l/ja_JP_TRADITIONAL.res", 112, False),
        ("icudt73l/no_NO_NY.res", 96, False),
        ("icudt73l/coll/de__PHONEBOOK.res", 128, False),
        ("icudt73l/coll/de_.res", 80, False),
        ("icudt73l/coll/zh.res", 500000, False),
        ("icudt73l/zone/ru.res", 30000, False),
        ("icudt73l/rbnf/fr.res", 9000, False),
        ("icudt73l/brkitr/ja.res", 2784, False),
        ("icudt73l/translit/el.res", 160, False),
        # break dictionaries
        ("icudt73l/brkitr/cjdict.dict", 2007296, False),
        ("icudt73l/brkitr/thaidict.dict", 126144, False),
        # converters: single-byte code pages stay, multi-byte tables go
        ("icudt73l/ibm-5347_P100-1998.cnv", 3200, True),
        ("icudt73l/ibm-866_P100-1995.cnv", 3664, True),
        ("icudt73l/ibm-943_P15A-2003.cnv", 90992, False),
        ("icudt73l/gb18030.cnv", 232816, False),
        ("icudt73l/euc-tw-2014.cnv", 545632, False),
    ],
)
def test_keep_policy(name: str, size: int, kept: bool) -> None:
    assert icu_data.keep(name, size) is kept


def test_data_tables_are_not_locales() -> None:
    for stem in ["pool", "res_index", "supplementalData", "tzdbNames", "units", "icuver", "metadata"]:
        assert not icu_data.is_locale_bundle(f"icudt73l/{stem}.res"), stem
    for stem in ["root", "en", "de_CH", "zh_Hant_HK", "yue_Hans", "en_US_POSIX", "es__TRADITIONAL"]:
        assert icu_data.is_locale_bundle(f"icudt73l/coll/{stem}.res"), stem
    assert not icu_data.is_locale_bundle("icudt73l/coll/ucadata.icu")


@needs_original
def test_extension_only_converters_follow_their_base(original_package) -> None:
    _, _, items = original_package
    data = dict(items)
    prefix = items[0][0].split("/")[0]
    assert icu_data.cnv_base_name(data[f"{prefix}/windows-936-2000.cnv"]) == "ibm-1386_P100-2001"
    assert icu_data.cnv_base_name(data[f"{prefix}/ibm-943_P130-1999.cnv"]) == "ibm-943_P15A-2003"
    assert icu_data.cnv_base_name(data[f"{prefix}/ibm-5347_P100-1998.cnv"]) is None
    kept, summary = icu_data.select(items)
    kept_names = {n for n, _ in kept}
    assert f"{prefix}/ibm-5347_P100-1998.cnv" in kept_names
    assert f"{prefix}/windows-936-2000.cnv" not in kept_names  # 6 KB, but its base table is dropped
    for name, blob in kept:
        if name.endswith(".cnv"):
            base = icu_data.cnv_base_name(blob)
            assert base is None or f"{prefix}/{base}.cnv" in kept_names, name
    assert summary.kept_items + summary.dropped_items == len(items)
    assert f"{prefix}/coll/ucadata.icu" in kept_names


# --- the reduced library, linked and loaded by Qt -------------------------------------------------------


@pytest.fixture(scope="module")
def reduced(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest):
    if ORIGINAL is None:
        pytest.skip("PySide6's libicudata.so.* not found")
    if icu_data.missing_tools():
        pytest.skip(f"binutils missing: {', '.join(icu_data.missing_tools())}")
    out = tmp_path_factory.mktemp("icu") / ORIGINAL.name
    summary = icu_data.reduce_icu_data(ORIGINAL, out)
    _say(request, str(summary))
    return out, summary


def _say(request: pytest.FixtureRequest, text: str) -> None:
    capman = request.config.pluginmanager.getplugin("capturemanager")
    if capman is None:
        print(text)
        return
    with capman.global_and_fixture_disabled():
        print(f"\n[test_icu_data] {text}", flush=True)


@needs_binutils
@needs_original
def test_reduced_library_exports_the_symbol_and_reads_back(reduced) -> None:
    out, summary = reduced
    nm = subprocess.run(["nm", "-D", "--defined-only", str(out)], capture_output=True, text=True, check=True)
    symbol, _ = icu_data.read_blob(ORIGINAL)
    assert re.search(rf"\bR {symbol}$", nm.stdout, re.M), nm.stdout
    readelf = subprocess.run(["readelf", "-dlW", str(out)], capture_output=True, text=True, check=True).stdout
    assert f"Library soname: [{ORIGINAL.name}]" in readelf
    assert "(NEEDED)" not in readelf
    assert not re.search(r"GNU_STACK.*RWE", readelf)  # glibc >= 2.41 refuses an executable stack
    header, items = icu_data.read_package(out)
    _, original_items = icu_data.read_package(ORIGINAL)
    kept, _ = icu_data.select(original_items)
    assert items == kept
    assert header == icu_data.read_package(ORIGINAL)[0]
    assert summary.file_after < 8 * 2**20 < 25 * 2**20 < summary.file_before
    assert summary.seconds < 30


@needs_binutils
@needs_original
def test_reduce_is_atomic_and_fails_loudly(tmp_path: Path) -> None:
    target = tmp_path / "libicudata.so.73"
    target.write_bytes(b"old")
    with pytest.raises(icu_data.IcuDataError):
        icu_data.reduce_icu_data(tmp_path / "libicudata.so.73", tmp_path / "out.so")  # not ELF
    assert not (tmp_path / "out.so").exists()
    with pytest.raises(icu_data.IcuDataError, match="ucadata"):
        icu_data.reduce_icu_data(ORIGINAL, target, keep_fn=lambda name, size: "ucadata" not in name)
    assert target.read_bytes() == b"old"  # untouched
    assert [p.name for p in tmp_path.iterdir()] == ["libicudata.so.73"]  # no temporary left behind


@needs_binutils
@needs_original
def test_replace_icu_data_swaps_the_toc_entry(tmp_path: Path) -> None:
    toc = [
        ("PySide6/Qt/lib/libQt6Core.so.6", str(QT_LIB / "libQt6Core.so.6"), "BINARY"),
        (f"PySide6/Qt/lib/{ORIGINAL.name}", str(ORIGINAL), "BINARY"),
    ]
    new, summaries = icu_data.replace_icu_data(toc, tmp_path / "cache")
    assert new[0] == toc[0]
    assert new[1][0] == toc[1][0] and new[1][2] == "BINARY"
    assert Path(new[1][1]) == tmp_path / "cache" / "PySide6" / "Qt" / "lib" / ORIGINAL.name
    assert len(summaries) == 1 and Path(new[1][1]).stat().st_size == summaries[0].file_after


def _lib_dir(folder: Path, icudata: Path) -> Path:
    """A folder of links to PySide6's Qt libraries, with ``icudata`` as the ICU data library."""
    folder.mkdir()
    for lib in QT_LIB.iterdir():
        if ".so" in lib.name and lib.name != ORIGINAL.name:
            (folder / lib.name).symlink_to(lib)
    (folder / ORIGINAL.name).symlink_to(icudata)
    return folder


def _run_probe(lib_dir: Path, work: Path) -> dict[str, object]:
    work.mkdir()
    env = {
        k: v for k, v in os.environ.items() if not k.startswith(("LC_", "LANG", "LD_", "QT_", "TZ", "ICU_"))
    }
    env.update(
        LD_LIBRARY_PATH=str(lib_dir), QT_QPA_PLATFORM="offscreen", LANG="C.UTF-8", TZ="UTC", HOME=str(work)
    )
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--probe", str(work)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"probe failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
    return json.loads((work / "probe.json").read_text(encoding="utf-8"))


@needs_binutils
@needs_original
def test_qt_behaves_the_same_with_the_reduced_data(
    reduced, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    out, _ = reduced
    t0 = time.monotonic()
    full = _run_probe(_lib_dir(tmp_path / "lib-full", ORIGINAL), tmp_path / "run-full")
    small = _run_probe(_lib_dir(tmp_path / "lib-reduced", out), tmp_path / "run-reduced")
    # the loader really took the library asked for
    assert [os.path.realpath(p) for p in full.pop("loaded_icudata")] == [os.path.realpath(ORIGINAL)]
    assert [os.path.realpath(p) for p in small.pop("loaded_icudata")] == [os.path.realpath(out)]
    assert full.keys() == small.keys()

    differ = sorted(k for k in full if full[k] != small[k])
    unexpected = [k for k in differ if _allowed(k) is None]
    reasons: dict[str, int] = {}
    for k in differ:
        why = _allowed(k) or "UNEXPECTED"
        reasons[why] = reasons.get(why, 0) + 1
    _say(
        request,
        f"Qt probe ({time.monotonic() - t0:.1f} s for both runs): {len(full) - len(differ)} of {len(full)} "
        f"answers identical; differences: {reasons}",
    )
    assert not unexpected, "\n".join(f"{k}: {full[k]!r} -> {small[k]!r}" for k in unexpected)

    # English, and every locale kept or falling back to root the same way, is untouched
    for key in ["sort/en_US", "sort/de_DE", "sort/fr_FR", "upper/tr_TR", "lower/tr_TR", "upper/en_US",
                "tz/Europe/Berlin/en_US/StandardTime/LongName", "format/en_US/long", "format/de_DE/number",
                "url/bücher.example", "pdf/text", "pdf/content", "protocol/text", "svg/pixels",
                "codec/windows-1251/decoded", "codec/ISO-8859-1/decoded"]:  # fmt: skip
        assert full[key] == small[key], key
    assert small["upper/tr_TR"][0] == "İ" and small["upper/en_US"][0] == "I"
    assert small["tz/Europe/Berlin/en_US/StandardTime/LongName"] == "Central European Standard Time"
    assert small["url/toAce"] == "xn--bcher-kva.example"
    # what the reduction gives up, on purpose
    assert full["codec/Shift_JIS/decoder-valid"] is True
    assert small["codec/Shift_JIS/decoder-valid"] is False
    assert small["codec/windows-1251/decoder-valid"] is True
    assert small["protocol/pages"] == full["protocol/pages"] >= 1


if __name__ == "__main__" and sys.argv[1:2] == ["--probe"]:
    answers = probe(sys.argv[2])
    Path(sys.argv[2], "probe.json").write_text(json.dumps(answers, ensure_ascii=False), encoding="utf-8")
    os._exit(0)  # skip Qt's teardown: nothing to clean up in a throwaway process
