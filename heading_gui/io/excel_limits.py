"""The cheap, exact checks made on a workbook's bytes before its reader process sees them.

What a workbook's cells and strings cost once parsed cannot be told from its bytes without parsing
them: the parse (calamine) runs in a child process with hard memory and time limits
(``excel_child``), which is what bounds cell-range bombs, shared-strings bombs and the like. Here,
in the app's own process, only what the archive declares is checked, without decompressing
anything:

* ZIP workbooks (.xlsx, .xlsm, .xlsb, .ods): the central directory: at most 10 000 members, no name
  twice, no member cut off, a workbook inside, and the declared sizes: at most 1 GiB unpacked, and
  above 100 MB at most 100 times the packed size.
* .xls (OLE2/BIFF, not compressed): the file size, at most 1 GiB.

Limits (module constants, documented in the README).
"""

from __future__ import annotations

import io
import zipfile
from typing import Literal

from heading_gui.io.model import HeadingImportError

MAX_UNPACKED_BYTES = 1 << 30
RATIO_FLOOR_BYTES = 100_000_000  # below this, any ratio (small workbooks compress very well)
MAX_RATIO = 100
MAX_MEMBERS = 10_000
MAX_XLS_BYTES = 1 << 30

OLE_MAGIC = b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1"
ZIP_MAGIC = b"PK\x03\x04"

Kind = Literal["xlsx", "xlsb", "ods", "xls"]


def _mb(n: float) -> str:
    return f"{n / 1e6:,.0f} MB" if n >= 1e6 else f"{n / 1e3:,.0f} KB"


def _kind_of_zip(names: set[str]) -> Kind | None:
    if "xl/workbook.bin" in names:
        return "xlsb"
    if any(n.startswith("xl/") for n in names):
        return "xlsx"
    if "content.xml" in names:
        return "ods"
    return None


def checked_zip(label: str, data: bytes) -> Kind:
    """The workbook's kind, its archive's central directory checked (nothing is decompressed)."""
    try:
        src = zipfile.ZipFile(io.BytesIO(data))
        infos = src.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
        raise HeadingImportError(label, f"corrupt or unreadable workbook ({exc})") from None
    if len(infos) > MAX_MEMBERS:
        raise HeadingImportError(
            # grouped with the thin space (analysis.units.THOUSANDS_SEP; not imported: this module
            # is light, for the reader's child process)
            label,
            f"the archive has {len(infos):,} members (at most {MAX_MEMBERS:,}); not a workbook".replace(
                ",", "\u202f"
            ),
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
    return kind


def checked_xls(label: str, data: bytes) -> None:
    """Bound an .xls file by its size."""
    if len(data) > MAX_XLS_BYTES:
        raise HeadingImportError(
            label, f"the .xls file is {_mb(len(data))}; at most {_mb(MAX_XLS_BYTES)} are read"
        )
