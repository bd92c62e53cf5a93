"""Excel and OpenDocument workbooks (.xlsx, .xlsm, .xlsb, .xls, .ods): one sheet, with the same
column logic as delimited text.

Cells are read with python-calamine itself, not through ``pandas.read_excel(engine="calamine")``:
``to_python(skip_empty_area=False)`` gives every cell at its own row and column counted from A1, so
row numbers in messages are the spreadsheet's, and each cell keeps the type calamine gives it from
the cell and its number format (float or int, str, bool, datetime, date, time, timedelta). pandas
would add a DataFrame we only take apart again, turn integral floats into ints and text such as
'NA' into NaN before our own checks see it. Column roles, checks and channel assembly are the ones
in ``delimited.py``.

The parse runs in a reader process with hard memory and time limits (``excel_child``); here, in
the app's process, only the cheap exact checks of ``excel_limits`` (file size, archive members and
their declared sizes) come first.
"""

from __future__ import annotations

import datetime as dt
import io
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
    numbers_from_strings,
    profile_cells,
    role_map,
    seconds_time,
    string_kind,
    time_from_strings,
)
from heading_gui.io.excel_child import ReaderLimits, read_in_child
from heading_gui.io.excel_limits import OLE_MAGIC, ZIP_MAGIC, checked_xls, checked_zip
from heading_gui.io.model import FileImport, HeadingImportError, RejectCounter, only_import_errors, read_input

__all__ = ["parse_workbook", "read_excel"]

_PROFILE_ROWS = 1000
_SUFFIX = {"xlsx": ".xlsx", "xlsb": ".xlsb", "ods": ".ods", "xls": ".xls"}
_type = np.frompyfunc(type, 1, 1)
_NONE = type(None)


def _of(kinds: np.ndarray, *types: type) -> np.ndarray:
    """Where the cell types in ``kinds`` (from ``_type``) are exactly one of ``types``."""
    out = np.zeros(kinds.shape, dtype=bool)
    for t in types:
        out |= np.asarray(kinds == t, dtype=bool)
    return out


def _checked_kind(label: str, data: bytes) -> str:
    """The kind of a workbook's bytes, its cheap bounds checked: 'xlsx' (also .xlsm), 'xlsb',
    'ods' or 'xls'."""
    if not data:
        raise HeadingImportError(label, "empty file")
    if data.startswith(ZIP_MAGIC):
        return checked_zip(label, data)
    if data.startswith(OLE_MAGIC):
        checked_xls(label, data)
        return "xls"
    raise HeadingImportError(
        label,
        "not an Excel or OpenDocument workbook (.xlsx, .xlsm, .xlsb, .xls, .ods): no ZIP or OLE2 signature",
    )


def _open_workbook(label: str, data: bytes, kind: str) -> Any:
    from python_calamine import CalamineWorkbook  # imported here: only Excel users pay for it

    try:
        return CalamineWorkbook.from_filelike(io.BytesIO(data))
    except BaseException as exc:  # calamine's errors of a damaged workbook, and its panics
        _reraise_interrupts(exc)
        raise HeadingImportError(label, f"corrupt or unreadable {_SUFFIX[kind]} file ({_why(exc)})") from None


def _reraise_interrupts(exc: BaseException) -> None:
    """A Rust panic in calamine arrives as pyo3's PanicException, a BaseException: it is a damaged
    file like any other; only a real interrupt, and running out of memory, go on up."""
    if isinstance(exc, KeyboardInterrupt | SystemExit | GeneratorExit | MemoryError):
        raise exc


def _why(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    first = text[0] if text else ""
    return f"{type(exc).__name__}: {first[:120]}" if first else type(exc).__name__


def _pick_sheet(label: str, names: list[str], sheet: str | int | None) -> int:
    listing = ", ".join(repr(n) for n in names) or "none"
    if not names:
        raise HeadingImportError(label, "the workbook has no sheets")
    if sheet is None:
        return 0
    if isinstance(sheet, int) and not isinstance(sheet, bool):
        if 0 <= sheet < len(names):
            return sheet
        raise HeadingImportError(label, f"no sheet number {sheet} (sheets, from 0: {listing})")
    if sheet in names:
        return names.index(sheet)
    low = [n.lower() for n in names]
    if str(sheet).lower() in low:
        return low.index(str(sheet).lower())
    raise HeadingImportError(label, f"no sheet named {sheet!r} (sheets: {listing})")


def _grid(label: str, wb: Any, index: int, title: str, kind: str) -> np.ndarray:
    """The sheet's cells from A1 as a 2-D object array (None where empty)."""
    try:
        rows = wb.get_sheet_by_index(index).to_python(skip_empty_area=False)
    except BaseException as exc:  # damaged sheet data surfaces only while reading it
        _reraise_interrupts(exc)
        raise HeadingImportError(
            label, f"corrupt or unreadable sheet {title!r} in the {_SUFFIX[kind]} file ({_why(exc)})"
        ) from None
    width = max((len(r) for r in rows), default=0)
    if any(len(r) != width for r in rows):  # calamine's ranges are rectangular; never trust it
        rows = [list(r) + [""] * (width - len(r)) for r in rows]
    grid = np.empty((len(rows), width), dtype=object)
    if rows and width:
        grid[:] = rows
    del rows
    if not grid.size:
        return grid
    blank = np.asarray(grid == "", dtype=bool)  # calamine's empty cell, compared in C
    text = _of(_type(grid), str) & ~blank
    if text.any():  # whitespace-only text is empty too
        idx = np.flatnonzero(text)
        blank.ravel()[idx] = [not s.strip() for s in grid.ravel()[idx]]
    grid[blank] = None
    return grid


def _cell_value_like(cell: Any) -> bool:
    if cell is None or isinstance(cell, bool):
        return False
    if isinstance(cell, str):
        return string_kind(cell.strip(), ".") in ("number", "datetime", "tod")
    return isinstance(cell, int | float | dt.datetime | dt.date | dt.time | dt.timedelta)


def _numbers_from_cells(cells: np.ndarray) -> ColumnValues:
    """Numbers from one column of cells (object array): numbers as they are, durations in seconds,
    text parsed like a text file's; booleans, dates and times are not numbers."""
    n = len(cells)
    values = np.full(n, np.nan)
    kinds = _type(cells) if n else cells
    missing = _of(kinds, _NONE)
    nonnum = np.zeros(n, dtype=bool)
    num = _of(kinds, float, int)
    if num.any():
        try:
            values[num] = cells[num].astype(np.float64)
        except OverflowError:  # an integer beyond float range: unusable as a number
            values[num] = [float(c) if abs(c) < 1e308 else np.nan for c in cells[num]]
        missing |= num & np.isnan(values)
    dur = _of(kinds, dt.timedelta)
    if dur.any():
        values[dur] = [c.total_seconds() for c in cells[dur]]
    text = _of(kinds, str)
    if text.any():
        cv = numbers_from_strings(pa.array(list(cells[text]), type=pa.string()), ".")
        values[text] = cv.values
        missing[text] = cv.missing_mask()
        nonnum[text] = cv.nonnum_mask()
    nonnum |= ~(missing | num | dur | text)
    return ColumnValues(values, missing, nonnum if nonnum.any() else None, lambda r: str(cells[int(r)]))


def _epoch_seconds(cells: np.ndarray) -> np.ndarray:
    """POSIX seconds of naive (UTC) datetime or date cells, to the microsecond."""
    us = np.asarray(list(cells), dtype="datetime64[us]").astype(np.int64)
    whole = np.floor_divide(us, 1_000_000)
    return whole.astype(np.float64) + (us - whole * 1_000_000).astype(np.float64) * 1e-6


def _time_from_cells(cells: np.ndarray, fmt: str) -> TimeValues:
    """Seconds from Excel cells: date-time cells give epoch, time cells and numbers relative seconds."""
    if fmt == "seconds":
        return seconds_time(_numbers_from_cells(cells))
    n = len(cells)
    values = np.full(n, np.nan)
    kinds = _type(cells) if n else cells
    missing = _of(kinds, _NONE)
    if fmt == "datetime":
        ok = _of(kinds, dt.datetime, dt.date)
        if ok.any():
            values[ok] = _epoch_seconds(cells[ok])
    else:
        ok = _of(kinds, dt.time)
        if ok.any():
            values[ok] = [
                c.hour * 3600.0 + c.minute * 60.0 + c.second + c.microsecond * 1e-6 for c in cells[ok]
            ]
        dur = _of(kinds, dt.timedelta)
        if dur.any():
            values[dur] = [c.total_seconds() for c in cells[dur]]
        ok |= dur
    nonnum = ~(missing | ok)
    text = _of(kinds, str)
    if text.any():  # date-time text in cells: the same parser as text files
        parsed = time_from_strings(pa.array(list(cells[text]), type=pa.string()), fmt, rollover=False)  # type: ignore[arg-type]
        values[text] = parsed.values
        missing[text] = parsed.missing_mask()
        nonnum[text] = parsed.nonnum_mask()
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


def _date_and_time_from_cells(dates: np.ndarray, times: np.ndarray) -> TimeValues:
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
    limits: ReaderLimits | None = None,
    in_process: bool = False,
) -> FileImport:
    """Read one sheet of a workbook (.xlsx, .xlsm, .xlsb, .xls or .ods; the first sheet unless
    ``sheet`` names one, by name or 0-based number) into one Channel per heading column. ``data``:
    the file's bytes when the caller has read (and hashed) them already; they are parsed, the
    file is not opened again. The parse runs in a reader process within ``limits`` (default:
    ``excel_child.default_limits()``); ``in_process``: here, without limits (tests, benchmarks).
    Raises only HeadingImportError.
    """
    p = Path(path)
    label = p.name or str(p)
    with only_import_errors(label):
        if data is None:
            data = read_input(label, p).data
        kind = _checked_kind(label, data)
        if in_process:
            return parse_workbook(
                label, str(p), data, kind, sheet=sheet, time=time, columns=columns, min_headings=min_headings
            )
        return read_in_child(
            label,
            str(p),
            data,
            kind,
            sheet=sheet,
            time=time,
            columns=columns,
            min_headings=min_headings,
            limits=limits,
        )


def parse_workbook(
    label: str,
    file: str,
    data: bytes,
    kind: str,
    *,
    sheet: str | int | None,
    time: str | None,
    columns: list[str] | None,
    min_headings: int,
) -> FileImport:
    """Parse a workbook's checked bytes (``kind`` from ``_checked_kind``), in this process, without
    limits: what the reader process runs (``excel_child``)."""
    wb = _open_workbook(label, data, kind)
    try:
        sheets = list(wb.sheet_names)
        index = _pick_sheet(label, sheets, sheet)
        title = sheets[index]
        grid = _grid(label, wb, index, title, kind)
    finally:
        wb.close()

    # Row numbers are 1-based spreadsheet rows; trailing empty columns are not columns.
    filled = grid != None  # noqa: E711 (element-wise)
    nonblank = np.flatnonzero(filled.any(axis=1)) if grid.size else np.zeros(0, dtype=np.int64)
    if nonblank.size == 0:
        raise HeadingImportError(label, f"sheet {title!r} is empty")
    width = int(np.flatnonzero(filled.any(axis=0))[-1]) + 1
    grid = grid[nonblank, :width]
    row_no = nonblank.astype(np.int64) + 1

    first = list(grid[0])
    sample = [list(r) for r in grid[1:51]]
    ref = max((sum(_cell_value_like(c) for c in r) for r in sample), default=0)
    vl_first = sum(_cell_value_like(c) for c in first)
    has_text = any(isinstance(c, str) and not _cell_value_like(c) for c in first)
    # A header has text where the data rows have values; a data row with a gap has no text.
    is_header = has_text and (vl_first < ref or vl_first == 0)
    if is_header:
        names: list[str] = []
        taken: set[str] = set()  # a set: a sheet may have thousands of columns
        for j, c in enumerate(first):
            base = str(c).strip() if c is not None else ""
            base = base or f"col{j + 1}"
            name, k = base, 2
            while name in taken:
                name, k = f"{base}_{k}", k + 1
            names.append(name)
            taken.add(name)
        body = grid[1:]
        row_numbers = row_no[1:]
        header_row: int | None = int(row_no[0])
    else:
        names = [f"col{j + 1}" for j in range(width)]
        body = grid
        row_numbers = row_no
        header_row = None
    if body.shape[0] == 0:
        raise HeadingImportError(label, "header only, no data rows")

    cols = {n: body[:, j] for j, n in enumerate(names)}
    lines = row_numbers[:_PROFILE_ROWS].tolist()
    profiles = {n: profile_cells(n, list(cols[n][:_PROFILE_ROWS]), lines, ".") for n in names}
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
        "workbook": _SUFFIX[kind].lstrip("."),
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
        file=file,
        label=label,
        fmt="excel",
        n_rows=int(body.shape[0]),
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
