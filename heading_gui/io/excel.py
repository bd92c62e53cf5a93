"""Excel (.xlsx) reader: one sheet of a workbook, with the same column logic as delimited text.

Cells are read with openpyxl (read-only, values only), so line numbers are the spreadsheet's row
numbers; column roles, checks and channel assembly are the ones in ``delimited.py``.
"""

from __future__ import annotations

import datetime as dt
import os
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from heading_gui.io.delimited import (
    ColumnValues,
    TimeValues,
    apply_rollover,
    assemble,
    choose_roles,
    date_and_time_from_strings,
    guess_roles,
    parse_number,
    profile_cells,
    role_map,
    seconds_time,
    string_kind,
    time_from_strings,
)
from heading_gui.io.model import FileImport, HeadingImportError, RejectCounter, only_import_errors, read_input

__all__ = ["read_excel"]

_PROFILE_ROWS = 1000
_EPOCH = dt.datetime(1970, 1, 1)


def _open_workbook(label: str, data: bytes) -> Any:
    magic = data[:8]
    if not magic:
        raise HeadingImportError(label, "empty file")
    if magic.startswith(b"\xd0\xcf\x11\xe0"):
        raise HeadingImportError(label, "old Excel .xls format is not supported; save the sheet as .xlsx")
    if not magic.startswith(b"PK"):
        raise HeadingImportError(label, "not an Excel .xlsx file (no ZIP signature)")
    import io

    import openpyxl  # imported here: only Excel users pay for it

    try:
        return openpyxl.load_workbook(io.BytesIO(data), read_only=True, data_only=True)
    except Exception as exc:  # zipfile, XML and openpyxl errors of a damaged workbook
        raise HeadingImportError(label, f"corrupt or unreadable .xlsx file ({type(exc).__name__})") from None


def _pick_sheet(label: str, wb: Any, sheet: str | int | None) -> Any:
    names = list(wb.sheetnames)
    listing = ", ".join(repr(n) for n in names) or "none"
    if not names:
        raise HeadingImportError(label, "the workbook has no sheets")
    if sheet is None:
        return wb[names[0]]
    if isinstance(sheet, int) and not isinstance(sheet, bool):
        if 0 <= sheet < len(names):
            return wb[names[sheet]]
        raise HeadingImportError(label, f"no sheet number {sheet} (sheets, from 0: {listing})")
    if sheet in names:
        return wb[sheet]
    low = {n.lower(): n for n in names}
    if str(sheet).lower() in low:
        return wb[low[str(sheet).lower()]]
    raise HeadingImportError(label, f"no sheet named {sheet!r} (sheets: {listing})")


def _is_blank(cell: Any) -> bool:
    return cell is None or (isinstance(cell, str) and not cell.strip())


def _cell_value_like(cell: Any) -> bool:
    if cell is None or isinstance(cell, bool):
        return False
    if isinstance(cell, str):
        return string_kind(cell.strip(), ".") in ("number", "datetime", "tod")
    return isinstance(cell, int | float | dt.datetime | dt.date | dt.time | dt.timedelta)


def _epoch_seconds(cell: dt.datetime | dt.date) -> float:
    if isinstance(cell, dt.datetime):
        if cell.tzinfo is not None:
            return cell.timestamp()
        return (cell - _EPOCH).total_seconds()  # naive = UTC
    return (dt.datetime(cell.year, cell.month, cell.day) - _EPOCH).total_seconds()


def _numbers_from_cells(cells: list[Any]) -> ColumnValues:
    n = len(cells)
    values = np.full(n, np.nan)
    missing = np.zeros(n, dtype=bool)
    nonnum = np.zeros(n, dtype=bool)
    for i, c in enumerate(cells):
        if c is None:
            missing[i] = True
        elif isinstance(c, bool):
            nonnum[i] = True
        elif isinstance(c, int | float):
            if isinstance(c, float) and np.isnan(c):
                missing[i] = True
            else:
                values[i] = float(c)
        elif isinstance(c, str):
            s = c.strip()
            if string_kind(s, ".") == "empty":
                missing[i] = True
            else:
                v = parse_number(s, ".")
                if v is None:
                    nonnum[i] = True
                else:
                    values[i] = v
        else:
            nonnum[i] = True
    return ColumnValues(values, missing, nonnum if nonnum.any() else None, lambda r: str(cells[int(r)]))


def _time_from_cells(cells: list[Any], fmt: str) -> TimeValues:
    """Seconds from Excel cells: date-time cells give epoch, time cells and numbers relative seconds."""
    if fmt == "seconds":
        return seconds_time(_numbers_from_cells(cells))
    n = len(cells)
    values = np.full(n, np.nan)
    missing = np.zeros(n, dtype=bool)
    nonnum = np.zeros(n, dtype=bool)
    text_rows: list[int] = []
    texts: list[str] = []
    for i, c in enumerate(cells):
        if c is None:
            missing[i] = True
        elif fmt == "datetime" and isinstance(c, dt.datetime | dt.date):
            values[i] = _epoch_seconds(c)
        elif fmt == "tod" and isinstance(c, dt.time):
            values[i] = c.hour * 3600.0 + c.minute * 60.0 + c.second + c.microsecond * 1e-6
        elif fmt == "tod" and isinstance(c, dt.timedelta):
            values[i] = c.total_seconds()
        elif isinstance(c, str):
            text_rows.append(i)
            texts.append(c)
        else:
            nonnum[i] = True
    if texts:  # date-time text in cells: the same parser as text files
        parsed = time_from_strings(pa.array(texts, type=pa.string()), fmt, rollover=False)  # type: ignore[arg-type]
        rows = np.asarray(text_rows)
        values[rows] = parsed.values
        missing[rows] = parsed.missing_mask()
        nonnum[rows] = parsed.nonnum_mask()
    kind = "epoch" if fmt == "datetime" else "relative"
    label = "Excel date-time (UTC)" if fmt == "datetime" else "time of day (hh:mm:ss)"
    tv = TimeValues(
        values, missing, nonnum if nonnum.any() else None, lambda r: str(cells[int(r)]), kind, label
    )
    if fmt == "tod":
        apply_rollover(tv)
    return tv


def _as_text(cell: Any, part: str) -> str | None:
    """A date or time-of-day cell as ISO text, so date + time combine like in text files."""
    if cell is None:
        return None
    if part == "date" and isinstance(cell, dt.datetime | dt.date):
        return f"{cell.year:04d}-{cell.month:02d}-{cell.day:02d}"
    if part == "time" and isinstance(cell, dt.time):
        return cell.isoformat()
    if part == "time" and isinstance(cell, dt.timedelta):
        secs = cell.total_seconds()
        return f"{int(secs // 3600):02d}:{int(secs % 3600 // 60):02d}:{secs % 60:09.6f}"
    return str(cell)


def _date_and_time_from_cells(dates: list[Any], times: list[Any]) -> TimeValues:
    d = pa.array([_as_text(c, "date") for c in dates], type=pa.string())
    t = pa.array([_as_text(c, "time") for c in times], type=pa.string())
    tv = date_and_time_from_strings(d, t)
    tv.text_at = lambda r: f"{dates[int(r)]} {times[int(r)]}"
    return tv


def read_excel(
    path: str | os.PathLike[str],
    *,
    sheet: str | int | None = None,
    time: str | None = None,
    columns: list[str] | None = None,
    min_headings: int = 2,
    data: bytes | None = None,
) -> FileImport:
    """Read one sheet of an .xlsx workbook (the first unless ``sheet`` names one, by name or 0-based
    number) into one Channel per heading column. ``data``: the file's bytes when the caller has
    read (and hashed) them already. Raises only HeadingImportError.
    """
    p = Path(path)
    label = p.name or str(p)
    with only_import_errors(label):
        if data is None:
            data = read_input(label, p).data
        return _read_excel(p, data, label, sheet, time, columns, min_headings)


def _read_rows(label: str, wb: Any, ws: Any) -> list[tuple[Any, ...]]:
    try:
        ws.reset_dimensions()  # stored dimensions may be wrong; read every cell there is
        return [tuple(r) for r in ws.iter_rows(min_row=1, values_only=True)]
    except Exception as exc:  # damaged sheet XML surfaces only while iterating
        raise HeadingImportError(
            label, f"corrupt or unreadable sheet {ws.title!r} ({type(exc).__name__})"
        ) from None


def _read_excel(
    p: Path,
    data: bytes,
    label: str,
    sheet: str | int | None,
    time: str | None,
    columns: list[str] | None,
    min_headings: int,
) -> FileImport:
    wb = _open_workbook(label, data)
    try:
        ws = _pick_sheet(label, wb, sheet)
        title = ws.title
        sheets = list(wb.sheetnames)
        rows = _read_rows(label, wb, ws)
    finally:
        wb.close()

    # Row numbers are 1-based spreadsheet rows; trailing empty columns are not columns.
    nonblank = [(i + 1, r) for i, r in enumerate(rows) if any(not _is_blank(c) for c in r)]
    if not nonblank:
        raise HeadingImportError(label, f"sheet {title!r} is empty")
    width = max(max((j + 1 for j, c in enumerate(r) if not _is_blank(c)), default=0) for _, r in nonblank)

    def cells_of(r: tuple[Any, ...]) -> list[Any]:
        out = [None if _is_blank(c) else c for c in r[:width]]
        return out + [None] * (width - len(out))

    first_no, first_row = nonblank[0]
    first = cells_of(first_row)
    sample = [cells_of(r) for _, r in nonblank[1:51]]
    ref = max((sum(_cell_value_like(c) for c in r) for r in sample), default=0)
    vl_first = sum(_cell_value_like(c) for c in first)
    has_text = any(isinstance(c, str) and not _cell_value_like(c) for c in first)
    # A header has text where the data rows have values; a data row with a gap has no text.
    is_header = has_text and (vl_first < ref or vl_first == 0)
    if is_header:
        names: list[str] = []
        for j, c in enumerate(first):
            base = str(c).strip() if c is not None else ""
            base = base or f"col{j + 1}"
            name, k = base, 2
            while name in names:
                name, k = f"{base}_{k}", k + 1
            names.append(name)
        data = nonblank[1:]
        header_row: int | None = first_no
    else:
        names = [f"col{j + 1}" for j in range(width)]
        data = nonblank
        header_row = None
    if not data:
        raise HeadingImportError(label, "header only, no data rows")

    row_numbers = np.asarray([no for no, _ in data], dtype=np.int64)
    table = [cells_of(r) for _, r in data]
    cols = {n: [row[j] for row in table] for j, n in enumerate(names)}
    lines = row_numbers[:_PROFILE_ROWS].tolist()
    profiles = {n: profile_cells(n, cols[n][:_PROFILE_ROWS], lines, ".") for n in names}
    roles = choose_roles(label, names, profiles, time=time, columns=columns, min_headings=min_headings)

    if roles.date:
        tv = _date_and_time_from_cells(cols[roles.date], cols[roles.time])
    else:
        tv = _time_from_cells(cols[roles.time], roles.time_format)
    heads = {h: _numbers_from_cells(cols[h]) for h in roles.headings}

    def line_of(rows: np.ndarray) -> np.ndarray:
        return row_numbers[np.asarray(rows, dtype=np.int64)]

    ts_guess, rs_guess = guess_roles(roles.headings)
    details: dict[str, Any] = {
        "sheet": title,
        "sheets": sheets,
        "header_row": header_row,
        "first_data_line": int(row_numbers[0]),
        "columns": names,
        "time_column": roles.time,
        "heading_columns": roles.headings,
        "ignored_columns": roles.ignored,
        "date_column": roles.date,
        "roles": role_map(names, roles),
        "roles_from": {"time": roles.time_from, "headings": roles.headings_from},
        "time_format": tv.fmt,
        "time_kind": tv.kind,
        "midnight_rollovers": tv.rollovers,
        "guess": {"ts": ts_guess, "rs": rs_guess},
    }
    return assemble(
        file=str(p),
        label=label,
        fmt="excel",
        n_rows=len(table),
        line_of=line_of,
        time_name=roles.time,
        time=tv,
        headings=heads,
        rejected=RejectCounter(),
        extra_rows_read=0,
        details=details,
        warnings=[],
        min_headings=min_headings,
        unit="row",
    )
