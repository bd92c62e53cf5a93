"""Bounds checked on a workbook's bytes before calamine sees them (zip bombs, cell-range bombs).

calamine builds a sheet as one dense block of (last row - first row + 1) x (last column - first
column + 1) cells of 32 bytes, and a failed allocation aborts the whole process (Rust), it raises
nothing Python could catch: a 5 KB .xlsx or .xls holding one cell at XFD1048576 kills the app. So
the bounds are ours and are checked first, on the bytes in memory:

* ZIP workbooks (.xlsx, .xlsm, .xlsb, .ods): the central directory (members, declared sizes, total
  and ratio) is checked before anything is decompressed; then every member is decompressed by
  ``zipfile`` (which stops at the declared size and checks the CRC, so forged sizes end as a CRC
  error after at most the declared bytes) and copied, uncompressed, into a new archive. calamine
  reads only that archive: it parses exactly the bytes that were measured and scanned here, never
  its own reading of a crafted archive (a second central directory, trailing deflate data after
  the declared size). Each member is scanned for the cell positions calamine would use.
* .xls (OLE2/BIFF, not compressed): the file size is bounded and the cell records of the workbook
  stream are scanned for their row and column numbers.

Limits (module constants, documented in the README): a workbook unpacks to at most 1 GiB; above
100 MB it may be at most 100 times its packed size; at most 10 000 members; a sheet's cells may span
at most 20 million cells (rows x columns) and 16 384 columns: a 1 048 576-row sheet (Excel's
maximum) of up to 19 columns. A 12-hour run at 100 Hz (4.32 M rows) does not fit in one Excel sheet
at all: such runs come as CSV or NMEA.
"""

from __future__ import annotations

import io
import posixpath
import re
import struct
import zipfile
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import IO, Literal
from xml.parsers import expat

from heading_gui.io.model import HeadingImportError

MAX_UNPACKED_BYTES = 1 << 30
RATIO_FLOOR_BYTES = 100_000_000  # below this, any ratio (small workbooks compress very well)
MAX_RATIO = 100
MAX_MEMBERS = 10_000
MAX_CELLS = 20_000_000
MAX_COLS = 16_384  # Excel's and LibreOffice's last column (XFD)
MAX_XLS_BYTES = 1 << 30
MAX_TEXT_CHARS = 256_000_000  # text of all the cells handed to Python (or expanded in .ods)
_CHUNK = 4 << 20

OLE_MAGIC = b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1"
ZIP_MAGIC = b"PK\x03\x04"

Kind = Literal["xlsx", "xlsb", "ods", "xls"]


def _mb(n: float) -> str:
    return f"{n / 1e6:,.0f} MB" if n >= 1e6 else f"{n / 1e3:,.0f} KB"


# ---------------------------------------------------------------------------------------------
# cell extents


@dataclass
class Extent:
    """The largest 1-based row and column a sheet's cells reach (0: no cell)."""

    rows: int = 0
    cols: int = 0

    def add(self, row: int, col: int) -> None:
        self.rows = max(self.rows, row)
        self.cols = max(self.cols, col)

    @property
    def cells(self) -> int:
        return self.rows * self.cols


def _check_extent(label: str, where: str, ext: Extent) -> None:
    if ext.cells > MAX_CELLS or ext.cols > MAX_COLS:
        raise HeadingImportError(
            label,
            f"{where}: its cells span {ext.rows:,} rows x {ext.cols:,} columns "
            f"({ext.cells / 1e6:,.1f} million cells); at most {MAX_CELLS / 1e6:.0f} million cells "
            f"and {MAX_COLS:,} columns are read",
        )


def _col_number(letters: bytes) -> int:
    n = 0
    for ch in letters.upper():
        n = n * 26 + (ch - 64)
    return n


# SpreadsheetML (.xlsx): every writer puts r="A1" first in <c> and <row>; the one regex pass counts
# the <c>/<row> start tags and reads that reference when it comes first. Any tag without it (r later,
# or none: positions then count on from the previous cell) sends the member to the exact scan.
_XLSX_TAG = re.compile(rb"<(?:[A-Za-z_][\w.\-]*:)?(?:c|row)(?=[\s/>])(\s+r\s*=\s*[\"']\s*([A-Za-z]*)(\d*))?")


class _XlsxQuick:
    def __init__(self) -> None:
        self.ext = Extent()
        self.exact = True  # False: some tag had no leading r="..."
        self._letters: set[bytes] = set()

    def feed(self, text: bytes) -> None:
        if not self.exact:
            return
        rows = 0
        for has_r, letters, digits in _XLSX_TAG.findall(text):
            if not has_r:
                self.exact = False
                return
            if letters:
                self._letters.add(letters)
            if len(digits) > 12:
                rows = 10**12
            elif digits:
                rows = max(rows, int(digits))
        self.ext.rows = max(self.ext.rows, rows)

    def extent(self) -> Extent:
        cols = max((_col_number(s[:8]) if len(s) <= 7 else 26**8 for s in self._letters), default=0)
        return Extent(self.ext.rows, max(self.ext.cols, cols))


def _split_ref(ref: str) -> tuple[int, int] | None:
    m = re.fullmatch(r"\s*([A-Za-z]*)(\d*)\s*", ref)
    if m is None:
        return None
    letters, digits = m.groups()
    row = int(digits[:13]) if digits else 0
    col = _col_number(letters[:8].encode()) if letters else 0
    return row, col


def _local(name: str) -> str:
    return name.rsplit(" ", 1)[-1].rsplit(":", 1)[-1]


def _expat(handlers: dict[str, object]) -> expat.XMLParserType:
    """A namespace-aware expat parser that refuses DTDs and entity declarations (no expansion)."""
    p = expat.ParserCreate(namespace_separator=" ")
    p.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)

    def no_dtd(*_: object) -> None:
        raise ValueError("a DTD in a workbook member")

    p.StartDoctypeDeclHandler = no_dtd
    p.EntityDeclHandler = no_dtd
    for k, v in handlers.items():
        setattr(p, k, v)
    return p


class _XlsxExact:
    """Positions as a SpreadsheetML reader computes them: r="..." where given, else counting on."""

    def __init__(self) -> None:
        self.ext = Extent()
        self._row = 0
        self._col = 0
        self._parser = _expat({"StartElementHandler": self._start})

    def _start(self, name: str, attrs: dict[str, str]) -> None:
        local = _local(name)
        if local == "row":
            r = attrs.get("r")
            self._row = int(r[:13]) if r and r.strip().isdigit() else self._row + 1
            self._col = 0
            self.ext.add(self._row, 0)
        elif local == "c":
            ref = _split_ref(attrs["r"]) if "r" in attrs else None
            if ref is not None:
                row, col = ref
                self._row = max(row, self._row) if row else self._row
                self._col = col if col else self._col + 1
                self.ext.add(max(row, self._row), self._col)
            else:
                self._col += 1
                self.ext.add(max(self._row, 1), self._col)

    def feed(self, text: bytes, final: bool = False) -> None:
        self._parser.Parse(text, final)


class _OdsScan:
    """Extent of the cells with content in an OpenDocument content.xml, repeats expanded, and the
    text those cells hold once expanded (a reader copies a repeated cell's text into every cell it
    stands for, and expands <text:s text:c="n"/> into n spaces)."""

    def __init__(self) -> None:
        self.ext = Extent()
        self.text = 0  # characters of cell text after expanding every repeat
        self._row = 0
        self._row_rep = 1
        self._col = 0
        self._row_last_col = 0
        self._row_text = 0
        self._cell_rep = 0  # 0: not inside a cell
        self._cell_valued = False
        self._cell_text = 0
        self._depth = 0  # elements open inside the current cell
        self._parser = _expat(
            {
                "StartElementHandler": self._start,
                "EndElementHandler": self._end,
                "CharacterDataHandler": self._chars,
            }
        )

    @staticmethod
    def _count(attrs: dict[str, str], key: str) -> int:
        for k, v in attrs.items():
            if _local(k) == key:
                v = v.strip()
                return max(1, int(v[:13])) if v.isdigit() else 1
        return 1

    def _chars(self, data: str) -> None:
        if self._cell_rep:
            self._cell_text += len(data)

    def _start(self, name: str, attrs: dict[str, str]) -> None:
        local = _local(name)
        if self._cell_rep:
            self._depth += 1
            self._cell_valued = True  # a child (text:p...) is content
            if local == "s":
                self._cell_text += self._count(attrs, "c")
            return
        if local == "table":
            self._row = 0
        elif local == "table-row":
            self._row_rep = self._count(attrs, "number-rows-repeated")
            self._col = 0
            self._row_last_col = 0
            self._row_text = 0
        elif local in ("table-cell", "covered-table-cell"):
            self._cell_rep = self._count(attrs, "number-columns-repeated")
            self._cell_valued = any(_local(k) in ("value-type", "value", "formula") for k in attrs)
            self._cell_text = sum(len(v) for v in attrs.values())

    def _end(self, name: str) -> None:
        if self._cell_rep and self._depth:
            self._depth -= 1
            return
        local = _local(name)
        if local in ("table-cell", "covered-table-cell") and self._cell_rep:
            self._col += self._cell_rep
            if self._cell_valued:
                self._row_last_col = self._col
                self._row_text += self._cell_rep * self._cell_text
            self._cell_rep = 0
        elif local == "table-row":
            self._row += self._row_rep
            if self._row_last_col:
                self.ext.add(self._row, self._row_last_col)
                self.text += self._row_rep * self._row_text

    def feed(self, text: bytes, final: bool = False) -> None:
        self._parser.Parse(text, final)


# ---------------------------------------------------------------------------------------------
# ZIP workbooks


def _kind_of_zip(names: set[str]) -> Kind | None:
    if "xl/workbook.bin" in names:
        return "xlsb"
    if any(n.startswith("xl/") for n in names):
        return "xlsx"
    if "content.xml" in names:
        return "ods"
    return None


def _chunks(src: zipfile.ZipFile, info: zipfile.ZipInfo) -> Iterator[bytes]:
    with src.open(info) as fh:
        while True:
            block = fh.read(_CHUNK)
            if not block:
                return
            yield block


def _xlsb_sheet_parts(label: str, src: zipfile.ZipFile, names: set[str]) -> set[str]:
    """The members of an .xlsb that may be sheets: those in the sheet folders and every target the
    workbook's relationships name, resolved each way a reader might (other .bin parts, such as
    printer settings, are not record streams: walked as records they would give false cells)."""
    parts = {n for n in names if n.startswith(_XLSB_SHEET_DIRS) and n.lower().endswith(".bin")}
    rels = "xl/_rels/workbook.bin.rels"
    if rels not in names:
        return parts
    with src.open(rels) as fh:
        raw = fh.read(_MAX_RELS_BYTES + 1)
    if len(raw) > _MAX_RELS_BYTES:
        raise HeadingImportError(label, f"corrupt workbook: {rels} is larger than {_mb(_MAX_RELS_BYTES)}")
    targets: list[str] = []

    def start(name: str, attrs: dict[str, str]) -> None:
        if _local(name) == "Relationship" and "Target" in attrs:
            targets.append(attrs["Target"])

    try:
        _expat({"StartElementHandler": start}).Parse(raw, True)
    except (expat.ExpatError, ValueError) as exc:
        raise HeadingImportError(label, f"corrupt or unreadable .xlsb file ({rels}: {exc})") from None
    for t in targets:
        t = t.replace("\\", "/")
        for cand in (
            t.lstrip("/"),
            "xl/" + t,
            posixpath.normpath("xl/" + t),
            posixpath.normpath(t.lstrip("/")),
        ):
            if cand in names:
                parts.add(cand)
    return parts


def _scan_member(label: str, kind: Kind, name: str, chunks: Iterable[bytes], sheets: set[str]) -> bool:
    """Feed one member to the scanner of its kind; False when the quick xlsx scan was not enough."""
    if kind == "xlsx":
        quick = _XlsxQuick()
        tail = b""
        for block in chunks:
            # Cut before the last '<': no tag is ever split between two feeds.
            text = tail + block
            cut = text.rfind(b"<")
            cut = len(text) if cut < 0 else cut
            quick.feed(text[:cut])
            tail = text[cut:]
        quick.feed(tail)
        if quick.exact:
            _check_extent(label, f"sheet data in {name}", quick.extent())
        return quick.exact
    if kind == "ods":
        if name == "content.xml":
            ods = _OdsScan()
            try:
                for block in chunks:
                    ods.feed(block)
                ods.feed(b"", True)
            except (expat.ExpatError, ValueError) as exc:
                raise HeadingImportError(label, f"corrupt or unreadable .ods file ({exc})") from None
            _check_extent(label, "a table in content.xml", ods.ext)
            if ods.text > MAX_TEXT_CHARS:
                raise HeadingImportError(
                    label,
                    f"the cells' text comes to {ods.text / 1e6:,.0f} million characters once repeated "
                    f"cells are expanded; at most {MAX_TEXT_CHARS / 1e6:.0f} million are read",
                )
        return True
    if kind == "xlsb" and name in sheets:
        _check_extent(label, f"sheet data in {name}", xlsb_extent(b"".join(chunks)))
    return True


def _tee(src: zipfile.ZipFile, info: zipfile.ZipInfo, sink: IO[bytes]) -> Iterator[bytes]:
    """The member's decompressed blocks, each also written to ``sink`` (the uncompressed copy)."""
    for block in _chunks(src, info):
        sink.write(block)
        yield block


def _exact_xlsx(label: str, name: str, chunks: Iterable[bytes]) -> None:
    scan = _XlsxExact()
    try:
        for block in chunks:
            scan.feed(block)
        scan.feed(b"", True)
    except (expat.ExpatError, ValueError) as exc:
        raise HeadingImportError(label, f"corrupt or unreadable .xlsx file ({name}: {exc})") from None
    _check_extent(label, f"sheet data in {name}", scan.ext)


def checked_zip(label: str, data: bytes) -> tuple[Kind, bytes]:
    """The workbook's kind and an uncompressed copy of its archive, every bound checked."""
    try:
        src = zipfile.ZipFile(io.BytesIO(data))
        infos = src.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
        raise HeadingImportError(label, f"corrupt or unreadable workbook ({exc})") from None
    if len(infos) > MAX_MEMBERS:
        raise HeadingImportError(
            label, f"the archive has {len(infos):,} members (at most {MAX_MEMBERS:,}); not a workbook"
        )
    names = [i.filename for i in infos]
    if len(set(names)) != len(names):
        raise HeadingImportError(label, "corrupt workbook: the archive names a member twice")
    kind = _kind_of_zip(set(names))
    if kind is None:
        raise HeadingImportError(
            label, "corrupt or unreadable workbook: a ZIP archive with no Excel or OpenDocument workbook"
        )
    total = sum(i.file_size for i in infos)
    packed = max(1, sum(i.compress_size for i in infos))
    for i in infos:
        if i.header_offset + i.compress_size > len(data):
            raise HeadingImportError(label, f"corrupt workbook: member {i.filename!r} is cut off")
    if total > MAX_UNPACKED_BYTES or (total > RATIO_FLOOR_BYTES and total > MAX_RATIO * packed):
        raise HeadingImportError(
            label,
            f"the workbook unpacks to {_mb(total)} from {_mb(len(data))} "
            f"({total / max(1, len(data)):,.0f} times its size): refused as a possible zip bomb "
            f"(at most {MAX_UNPACKED_BYTES / 2**30:g} GiB, and at most {MAX_RATIO} times the file above "
            f"{_mb(RATIO_FLOOR_BYTES)})",
        )
    out = io.BytesIO()
    try:
        sheets = _xlsb_sheet_parts(label, src, set(names)) if kind == "xlsb" else set()
        with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED, allowZip64=True) as dst:
            for info in infos:
                copy = zipfile.ZipInfo(info.filename, date_time=info.date_time)
                copy.external_attr = info.external_attr
                if info.is_dir():
                    dst.writestr(copy, b"")
                    continue

                with dst.open(copy, "w", force_zip64=info.file_size >= 1 << 31) as w:
                    blocks = _tee(src, info, w)
                    exact = _scan_member(label, kind, info.filename, blocks, sheets)
                    for _ in blocks:  # members not scanned are copied all the same
                        pass
                if not exact:
                    _exact_xlsx(label, info.filename, _chunks(src, info))
    except (
        zipfile.BadZipFile,
        zipfile.LargeZipFile,
        EOFError,
        NotImplementedError,
        ValueError,
        zlib.error,
    ) as exc:
        # zlib.error: a damaged deflate stream
        raise HeadingImportError(label, f"corrupt or unreadable workbook ({exc})") from None
    except RuntimeError as exc:  # encrypted members
        raise HeadingImportError(label, f"unreadable workbook ({exc})") from None
    return kind, out.getvalue()


# ---------------------------------------------------------------------------------------------
# .xlsb records


# BIFF12 records whose payload starts with the column (u32) of a cell: BrtCellBlank .. BrtFmlaError,
# BrtCellRString, BrtCellRkList... (1..13 and the shared-formula cells 0x3E..0x3F are not cells).
_XLSB_CELLS = frozenset(range(1, 14))
_XLSB_ROW = 0  # BrtRowHdr: row (u32) first
_XLSB_SHEET_DIRS = ("xl/worksheets/", "xl/chartsheets/", "xl/macrosheets/", "xl/dialogsheets/")
_MAX_RELS_BYTES = 10_000_000


def _varint(data: bytes, pos: int, max_bytes: int) -> tuple[int, int]:
    value = shift = 0
    for k in range(max_bytes):
        if pos >= len(data):
            raise ValueError("record cut off")
        b = data[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, pos
        if k == max_bytes - 1:
            raise ValueError("bad record header")
    return value, pos


def xlsb_extent(data: bytes) -> Extent:
    """Rows and columns reached by the cell records of one .xlsb part (a BIFF12 record stream).

    Parts that are not record streams stop the walk at the first malformed header; the cells read
    up to there still count.
    """
    ext = Extent()
    pos = 0
    row = 0
    n = len(data)
    while pos < n:
        try:
            rtype, pos = _varint(data, pos, 2)
            size, pos = _varint(data, pos, 4)
        except ValueError:
            break
        end = pos + size
        if end > n:
            break
        if rtype == _XLSB_ROW and size >= 4:
            row = struct.unpack_from("<I", data, pos)[0] + 1
            ext.add(row, 0)
        elif rtype in _XLSB_CELLS and size >= 4:
            col = struct.unpack_from("<I", data, pos)[0] + 1
            ext.add(max(row, 1), col)
        pos = end
    return ext


# ---------------------------------------------------------------------------------------------
# .xls: OLE2 compound file, BIFF records

_FREE, _END = 0xFFFFFFFF, 0xFFFFFFFE


class _Ole:
    """The streams of an OLE2 compound file (MS-CFB), read from memory, every chain bounded."""

    def __init__(self, label: str, data: bytes) -> None:
        self.label = label
        self.data = data
        if len(data) < 512 or not data.startswith(OLE_MAGIC):
            self._bad("not an OLE2 file")
        shift, mini_shift = struct.unpack_from("<HH", data, 0x1E)
        if shift not in (9, 12) or mini_shift != 6:
            self._bad("bad sector size")
        self.ss = 1 << shift
        (n_fat, dir_start, _, self.cutoff, minifat_start, n_minifat, difat_start, n_difat) = (
            struct.unpack_from("<IIIIIIII", data, 0x2C)
        )
        self.n_sectors = (len(data) - 512) // self.ss + 1
        fat_sectors = [s for s in struct.unpack_from("<109I", data, 0x4C) if s < _END]
        sec, seen = difat_start, 0
        per = self.ss // 4 - 1
        while sec < _END and seen <= n_difat and len(fat_sectors) < n_fat + per:
            block = self._sector(sec)
            fat_sectors += [s for s in struct.unpack_from(f"<{per}I", block) if s < _END]
            sec = struct.unpack_from("<I", block, per * 4)[0]
            seen += 1
        fat = bytearray()
        for s in fat_sectors[: max(n_fat, 1)]:
            fat += self._sector(s)
        self.fat = struct.unpack(f"<{len(fat) // 4}I", fat)
        self.dir = self._chain_bytes(dir_start, self.fat, self.ss, self._sector)
        root_start, root_size = self._entry(0)[2:4]
        self.ministream = self._chain_bytes(root_start, self.fat, self.ss, self._sector)[:root_size]
        minifat = self._chain_bytes(minifat_start, self.fat, self.ss, self._sector) if n_minifat else b""
        self.minifat = struct.unpack(f"<{len(minifat) // 4}I", minifat)

    def _bad(self, why: str) -> None:
        raise HeadingImportError(self.label, f"corrupt or unreadable .xls file ({why})")

    def _sector(self, s: int) -> bytes:
        off = (s + 1) * self.ss
        if s >= self.n_sectors or off + self.ss > len(self.data):
            self._bad("sector outside the file")
        return self.data[off : off + self.ss]

    def _mini(self, s: int) -> bytes:
        off = s * 64
        if off + 64 > len(self.ministream):
            self._bad("mini sector outside the mini stream")
        return self.ministream[off : off + 64]

    def _chain_bytes(self, start: int, fat: tuple[int, ...], size: int, get: object) -> bytes:
        out = bytearray()
        sec, steps = start, 0
        limit = len(fat) + 1
        while sec < _END:
            if sec >= len(fat) or steps > limit:
                self._bad("broken sector chain")
            out += get(sec)  # type: ignore[operator]
            sec = fat[sec]
            steps += 1
        return bytes(out)

    def _entry(self, i: int) -> tuple[str, int, int, int]:
        off = i * 128
        if off + 128 > len(self.dir):
            self._bad("directory entry outside the directory")
        raw = self.dir[off : off + 128]
        nlen = min(struct.unpack_from("<H", raw, 64)[0], 64)
        name = raw[: max(0, nlen - 2)].decode("utf-16-le", errors="replace")
        etype = raw[66]
        start, size = struct.unpack_from("<IQ", raw, 116)
        if self.ss == 512:
            size &= 0xFFFFFFFF
        return name, etype, start, size

    def streams(self, wanted: set[str]) -> Iterator[bytes]:
        for i in range(len(self.dir) // 128):
            name, etype, start, size = self._entry(i)
            if etype != 2 or name.lower() not in wanted:
                continue
            if size < self.cutoff:
                raw = self._chain_bytes(start, self.minifat, 64, self._mini)
            else:
                raw = self._chain_bytes(start, self.fat, self.ss, self._sector)
            yield raw[:size]


# BIFF2..8 cell records: (row u16, col u16) first; MULRK/MULBLANK also end with the last column.
_BIFF_CELLS = frozenset(
    {0x0001, 0x0002, 0x0003, 0x0004, 0x0005, 0x0006, 0x0201, 0x0203, 0x0204, 0x0205, 0x0206}
    | {0x027E, 0x00FD, 0x00D6, 0x0406}
)
_BIFF_MULTI = frozenset({0x00BD, 0x00BE})  # MULRK, MULBLANK
_BIFF_BOF = frozenset({0x0009, 0x0209, 0x0409, 0x0809})


def biff_extents(stream: bytes) -> list[Extent]:
    """Extent of the cells of each substream (sheet) of a BIFF workbook stream."""
    exts: list[Extent] = []
    ext = Extent()
    pos, n = 0, len(stream)
    while pos + 4 <= n:
        rtype, size = struct.unpack_from("<HH", stream, pos)
        body = pos + 4
        if body + size > n:
            break
        if rtype in _BIFF_BOF:
            ext = Extent()
            exts.append(ext)
        elif rtype in _BIFF_CELLS and size >= 4:
            row, col = struct.unpack_from("<HH", stream, body)
            ext.add(row + 1, col + 1)
        elif rtype in _BIFF_MULTI and size >= 6:
            row, first = struct.unpack_from("<HH", stream, body)
            (last,) = struct.unpack_from("<H", stream, body + size - 2)
            width = 6 if rtype == 0x00BD else 2
            count = max(0, (size - 6) // width)
            ext.add(row + 1, max(last, first + count - 1) + 1)
        pos = body + size
    return exts


def checked_xls(label: str, data: bytes) -> None:
    """Bound an .xls file: its size and the cells of every sheet of its workbook stream."""
    if len(data) > MAX_XLS_BYTES:
        raise HeadingImportError(
            label, f"the .xls file is {_mb(len(data))}; at most {_mb(MAX_XLS_BYTES)} are read"
        )
    ole = _Ole(label, data)
    found = False
    for stream in ole.streams({"workbook", "book"}):
        found = True
        for k, ext in enumerate(biff_extents(stream)):
            _check_extent(label, f"sheet {k}" if k else "the workbook globals", ext)
    if not found:
        raise HeadingImportError(
            label, "corrupt or unreadable .xls file (no workbook stream: a Word or other Office file?)"
        )
