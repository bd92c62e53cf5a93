"""read_excel: workbooks written here with openpyxl, read back and checked by hand."""

from __future__ import annotations

import datetime as dt
import io
import struct
import zipfile
from pathlib import Path

import numpy as np
import openpyxl
import pytest

from heading_gui.io.excel import read_excel
from heading_gui.io.model import HeadingImportError


def save(
    tmp_path: Path, sheets: dict[str, list[list[object]]], name: str = "run.xlsx", start_row: int = 1
) -> Path:
    wb = openpyxl.Workbook()
    for i, (title, rows) in enumerate(sheets.items()):
        ws = wb.active if i == 0 else wb.create_sheet(title)
        ws.title = title
        for r, row in enumerate(rows):
            for c, value in enumerate(row):
                ws.cell(row=start_row + r, column=c + 1, value=value)
    p = tmp_path / name
    wb.save(p)
    return p


def test_numbers(tmp_path: Path) -> None:
    p = save(tmp_path, {"Run": [["t", "ts", "rs"], [0, 10.5, 10.0], [0.5, 11, 11.25], [1.0, 359.75, 360]]})
    fi = read_excel(p)
    assert fi.format == "excel"
    assert [c.name for c in fi.channels] == ["ts", "rs"]
    np.testing.assert_array_equal(fi.channel("ts").t, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(fi.channel("ts").heading, [10.5, 11.0, 359.75])
    np.testing.assert_array_equal(fi.channel("rs").heading, [10.0, 11.25, 0.0])  # 360 -> 0
    assert fi.channel("ts").time_kind == "relative"
    assert fi.details["sheet"] == "Run" and fi.details["header_row"] == 1
    assert fi.details["roles"] == {"t": "time", "ts": "heading", "rs": "heading"}
    assert fi.lines_read == 3 and fi.lines_used == 3


def test_datetime_cells_are_epoch_seconds(tmp_path: Path) -> None:
    t0 = dt.datetime(2024, 5, 1, 12, 0, 0)
    rows = [["UTC", "gyro", "gnss"]] + [
        [t0 + dt.timedelta(seconds=0.25 * i), 100 + i, 101 + i] for i in range(4)
    ]
    fi = read_excel(save(tmp_path, {"S": rows}))
    ch = fi.channel("gyro")
    assert ch.time_kind == "epoch"
    expect = [dt.datetime(2024, 5, 1, 12, 0, 0, 250000 * i, tzinfo=dt.UTC).timestamp() for i in range(4)]
    np.testing.assert_allclose(ch.t, expect, rtol=0, atol=1e-3)  # Excel keeps milliseconds
    assert fi.details["guess"] == {"ts": "gyro", "rs": "gnss"}


def test_time_cells_with_midnight_rollover(tmp_path: Path) -> None:
    rows = [
        ["time", "ts", "rs"],
        [dt.time(23, 59, 59), 1, 2],
        [dt.time(0, 0, 0), 1, 2],
        [dt.time(0, 0, 1), 1, 2],
    ]
    fi = read_excel(save(tmp_path, {"S": rows}))
    np.testing.assert_array_equal(fi.channel("rs").t, [86399.0, 86400.0, 86401.0])
    assert fi.details["midnight_rollovers"] == 1


def test_iso_text_cells(tmp_path: Path) -> None:
    rows = [["time", "ts", "rs"]] + [[f"2024-05-01T12:00:0{i}+02:00", 1, 2] for i in range(3)]
    fi = read_excel(save(tmp_path, {"S": rows}))
    expect = dt.datetime(2024, 5, 1, 10, 0, 0, tzinfo=dt.UTC).timestamp()
    np.testing.assert_allclose(fi.channel("ts").t, [expect, expect + 1, expect + 2])


def test_chosen_sheet_by_name_and_number(tmp_path: Path) -> None:
    first = [["t", "a", "b"], [0, 1, 2], [1, 2, 3], [2, 3, 4]]
    second = [["t", "ts", "rs"], [0, 5, 6], [1, 6, 7], [2, 7, 8]]
    p = save(tmp_path, {"Notes": first, "Run 2": second})
    assert read_excel(p).details["sheet"] == "Notes"
    fi = read_excel(p, sheet="Run 2")
    np.testing.assert_array_equal(fi.channel("ts").heading, [5, 6, 7])
    assert read_excel(p, sheet=1).details["sheet"] == "Run 2"
    assert read_excel(p, sheet="run 2").details["sheet"] == "Run 2"
    with pytest.raises(HeadingImportError, match=r"no sheet named 'Run 3' \(sheets: 'Notes', 'Run 2'\)"):
        read_excel(p, sheet="Run 3")
    with pytest.raises(HeadingImportError, match="no sheet number 5"):
        read_excel(p, sheet=5)


def test_time_and_columns_override(tmp_path: Path) -> None:
    rows = [["n", "clock", "x", "y", "z"], [1, 0.0, 10, 20, 30], [2, 0.1, 11, 21, 31], [3, 0.2, 12, 22, 32]]
    p = save(tmp_path, {"S": rows})
    fi = read_excel(p)
    assert fi.details["time_column"] == "clock" and fi.details["heading_columns"] == ["x", "y", "z"]
    fi2 = read_excel(p, time="n", columns=["z", "x"])
    assert [c.name for c in fi2.channels] == ["z", "x"]
    np.testing.assert_array_equal(fi2.channel("x").t, [1, 2, 3])


def test_row_numbers_are_spreadsheet_rows(tmp_path: Path) -> None:
    rows = [
        ["t", "ts", "rs"],
        [0, 10, 11],
        [1, "bad", 12],
        [None, None, None],  # an empty row inside the data
        [2, 400, 13],
        [3, 14, 15],
        [3, 16, 17],
        [4, 18, None],
    ]
    p = save(tmp_path, {"S": rows}, start_row=3)  # header on row 3
    fi = read_excel(p)
    assert fi.details["header_row"] == 3
    assert fi.rejected.lines == {
        "non-numeric value": [5],
        "missing value": [10],
        "heading outside [-180, 360]": [7],
        "duplicated time (dropped)": [9],
    }
    assert any("rows" in w or "row" in w for w in fi.warnings)
    np.testing.assert_array_equal(fi.channel("ts").t, [0, 3, 4])
    np.testing.assert_array_equal(fi.channel("rs").t, [0, 1, 2, 3])
    assert fi.lines_read == 6  # the empty row is not a data row


def test_headerless_sheet(tmp_path: Path) -> None:
    p = save(tmp_path, {"S": [[0, 1, 2], [1, 2, 3], [2, 3, 4]]})
    fi = read_excel(p)
    assert fi.details["columns"] == ["col1", "col2", "col3"] and fi.details["header_row"] is None


def test_empty_sheet_error(tmp_path: Path) -> None:
    p = save(tmp_path, {"Data": [["t", "ts", "rs"], [0, 1, 2], [1, 2, 3], [2, 3, 4]], "Blank": []})
    with pytest.raises(HeadingImportError, match=r"run\.xlsx: sheet 'Blank' is empty"):
        read_excel(p, sheet="Blank")


def test_header_only_and_one_heading(tmp_path: Path) -> None:
    with pytest.raises(HeadingImportError, match="header only, no data rows"):
        read_excel(save(tmp_path, {"S": [["t", "ts", "rs"]]}, name="h.xlsx"))
    with pytest.raises(HeadingImportError, match="only one heading column"):
        read_excel(save(tmp_path, {"S": [["t", "ts"], [0, 1], [1, 2], [2, 3]]}, name="o.xlsx"))


def test_corrupt_and_wrong_files(tmp_path: Path) -> None:
    good = save(tmp_path, {"S": [["t", "ts", "rs"], [0, 1, 2], [1, 2, 3], [2, 3, 4]]})
    raw = good.read_bytes()
    cut = tmp_path / "cut.xlsx"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(HeadingImportError, match=r"cut\.xlsx: corrupt or unreadable workbook"):
        read_excel(cut)
    text = tmp_path / "text.xlsx"
    text.write_text("t,ts,rs\n0,1,2\n")
    with pytest.raises(HeadingImportError, match=r"not an Excel or OpenDocument workbook .*no ZIP or OLE2"):
        read_excel(text)
    old = tmp_path / "old.xls"
    old.write_bytes(b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1" + bytes(100))
    with pytest.raises(HeadingImportError, match=r"old\.xls: corrupt or unreadable \.xls file"):
        read_excel(old)
    old.write_bytes(b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1" + bytes(2000))
    with pytest.raises(HeadingImportError, match=r"old\.xls: corrupt or unreadable \.xls file"):
        read_excel(old)
    with pytest.raises(HeadingImportError, match="file not found"):
        read_excel(tmp_path / "missing.xlsx")
    empty = tmp_path / "empty.xlsx"
    empty.write_bytes(b"")
    with pytest.raises(HeadingImportError, match="empty file"):
        read_excel(empty)


def test_date_and_time_cells_combine(tmp_path: Path) -> None:
    rows = [
        ["Date", "Time", "ts", "rs"],
        [dt.datetime(2024, 5, 1), dt.time(23, 59, 59), 1, 2],
        [dt.datetime(2024, 5, 2), dt.time(0, 0, 0, 500000), 1, 2],
        [dt.datetime(2024, 5, 2), dt.time(0, 0, 1), 1, 2],
    ]
    fi = read_excel(save(tmp_path, {"S": rows}))
    base = dt.datetime(2024, 5, 2, tzinfo=dt.UTC).timestamp()
    assert fi.channel("ts").time_kind == "epoch"
    np.testing.assert_allclose(fi.channel("ts").t - base, [-1.0, 0.5, 1.0], atol=1e-3)


def test_good_sample() -> None:
    fi = read_excel(Path(__file__).parent / "data" / "good" / "basic.xlsx")
    assert [c.count for c in fi.channels] == [50, 50] and fi.rejected.total() == 0


# ----------------------------------------------------------------------------------------------
# The same sheet as .xlsx, .xls (xlwt) and .ods (odfpy): the same import
# ----------------------------------------------------------------------------------------------

T0 = dt.datetime(2024, 5, 1, 12, 0, 0)


def _table(with_dates: bool) -> list[list[object]]:
    """Header on row 3 (two empty rows above), a blank row, bad cells: every branch of the reader."""
    rows: list[list[object]] = [[None], [None], ["UTC" if with_dates else "t", "gyro", "gnss", "note"]]
    for i in range(40):
        t: object = T0 + dt.timedelta(milliseconds=250 * i) if with_dates else i * 0.25
        rows.append([t, (100 + 0.5 * i) % 360, (100.25 + 0.5 * i) % 360, "ok" if i % 7 else None])
    rows[10][1] = "broken"  # row 11: text in a heading
    rows[12][2] = 400.0  # row 13: out of range
    rows[20] = [None, None, None, None]  # row 21: a blank row
    rows[30][2] = None  # row 31: missing
    return rows


def _write_xlsx(path: Path, rows: list[list[object]]) -> None:
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = "Run"
    for r, row in enumerate(rows):
        for c, v in enumerate(row):
            if v is not None:
                ws.cell(row=r + 1, column=c + 1, value=v)
    wb.save(path)


def _write_xls(path: Path, rows: list[list[object]]) -> None:
    import xlwt

    wb = xlwt.Workbook()
    ws = wb.add_sheet("Run")
    stamp = xlwt.easyxf(num_format_str="YYYY-MM-DD hh:mm:ss.000")
    for r, row in enumerate(rows):
        for c, v in enumerate(row):
            if isinstance(v, dt.datetime):  # as a serial number: xlwt drops the fraction of a second
                ws.write(r, c, (v - dt.datetime(1899, 12, 30)).total_seconds() / 86400.0, stamp)
            elif v is not None:
                ws.write(r, c, v)
    wb.save(str(path))


def _write_ods(path: Path, rows: list[list[object]]) -> None:
    from odf.opendocument import OpenDocumentSpreadsheet
    from odf.table import Table, TableCell, TableRow
    from odf.text import P

    doc = OpenDocumentSpreadsheet()
    table = Table(name="Run")
    doc.spreadsheet.addElement(table)
    for row in rows:
        tr = TableRow()
        table.addElement(tr)
        for v in row:
            if v is None:
                cell = TableCell()
            elif isinstance(v, dt.datetime):
                cell = TableCell(valuetype="date", datevalue=v.isoformat())
                cell.addElement(P(text=v.isoformat()))
            elif isinstance(v, int | float):
                cell = TableCell(valuetype="float", value=repr(float(v)))
                cell.addElement(P(text=str(v)))
            else:
                cell = TableCell(valuetype="string")
                cell.addElement(P(text=str(v)))
            tr.addElement(cell)
    doc.save(str(path))


@pytest.mark.parametrize("with_dates", [False, True], ids=["seconds", "datetimes"])
def test_xls_and_ods_import_like_xlsx(tmp_path: Path, with_dates: bool) -> None:
    rows = _table(with_dates)
    paths = {}
    for ext, write in ((".xlsx", _write_xlsx), (".xls", _write_xls), (".ods", _write_ods)):
        paths[ext] = tmp_path / f"run{ext}"
        write(paths[ext], rows)
    got = {ext: read_excel(p) for ext, p in paths.items()}
    # The expected values, from the table itself.
    good = [i for i in range(40) if i + 3 not in (20,)]
    t_of = {
        i: (T0 + dt.timedelta(milliseconds=250 * i)).replace(tzinfo=dt.UTC).timestamp()
        if with_dates
        else i * 0.25
        for i in range(40)
    }
    gyro_rows = [i for i in good if i + 3 != 10]
    gnss_rows = [i for i in good if i + 3 not in (12, 30)]
    for ext, fi in got.items():
        assert fi.details["workbook"] == ext[1:]
        assert fi.details["header_row"] == 3, ext
        assert fi.details["time_kind"] == ("epoch" if with_dates else "relative"), ext
        assert fi.details["roles"] == {
            "UTC" if with_dates else "t": "time",
            "gyro": "heading",
            "gnss": "heading",
            "note": "ignored",
        }, ext
        assert fi.rejected.lines == {
            "non-numeric value": [11],
            "heading outside [-180, 360]": [13],
            "missing value": [31],
        }, ext
        gyro, gnss = fi.channel("gyro"), fi.channel("gnss")
        np.testing.assert_allclose(gyro.t, [t_of[i] for i in gyro_rows], rtol=0, atol=1e-6)
        np.testing.assert_array_equal(gyro.heading, [(100 + 0.5 * i) % 360 for i in gyro_rows])
        np.testing.assert_allclose(gnss.t, [t_of[i] for i in gnss_rows], rtol=0, atol=1e-6)
        np.testing.assert_array_equal(gnss.heading, [(100.25 + 0.5 * i) % 360 for i in gnss_rows])
        assert fi.lines_read == 39 and fi.lines_used == 39
    ref = got[".xlsx"]
    for ext in (".xls", ".ods"):
        for a, b in zip(ref.channels, got[ext].channels, strict=True):
            assert a.name == b.name
            np.testing.assert_array_equal(a.t, b.t)
            np.testing.assert_array_equal(a.heading, b.heading)
        assert got[ext].warnings == ref.warnings


def test_loader_routes_xls_and_ods(tmp_path: Path) -> None:
    from heading_gui.io.loader import sniff_format
    from heading_gui.io.pairing import load_run

    rows = _table(False)
    _write_xls(tmp_path / "a.xls", rows)
    _write_ods(tmp_path / "a.ods", rows)
    assert sniff_format(tmp_path / "a.xls") == "excel"
    assert sniff_format(tmp_path / "renamed.dat", (tmp_path / "a.xls").read_bytes()[:64]) == "excel"
    assert sniff_format(tmp_path / "a.ods") == "excel"
    for name in ("a.xls", "a.ods"):
        loaded = load_run([tmp_path / name])
        assert loaded.imports[0].format == "excel"
        assert [c.count for c in loaded.imports[0].channels] == [38, 37]  # 39 rows, 1 and 2 bad
    # A tab-separated text file saved as .xls (some loggers do) is read as text.
    (tmp_path / "text.xls").write_text("t\tgyro\tgnss\n0\t1\t2\n1\t2\t3\n2\t3\t4\n")
    assert sniff_format(tmp_path / "text.xls") == "delimited"
    assert load_run([tmp_path / "text.xls"]).imports[0].format == "delimited"


def test_excel_cell_types_from_calamine(tmp_path: Path) -> None:
    """Durations count as seconds in a seconds column; booleans and dates there are not numbers."""
    rows = [
        ["t", "ts", "rs"],
        [dt.timedelta(seconds=1.5), 10, 11],
        [dt.timedelta(seconds=2.5), True, 12],
        [dt.timedelta(seconds=3.5), 12, dt.datetime(2024, 1, 1)],
        [dt.timedelta(seconds=4.5), 13, 14],
        [dt.timedelta(seconds=5.5), "15.25", " 16 "],
    ]
    fi = read_excel(save(tmp_path, {"S": rows}))
    np.testing.assert_array_equal(fi.channel("ts").t, [1.5, 3.5, 4.5, 5.5])
    np.testing.assert_array_equal(fi.channel("ts").heading, [10, 12, 13, 15.25])
    np.testing.assert_array_equal(fi.channel("rs").heading, [11, 12, 14, 16])
    assert fi.rejected.lines == {"non-numeric value": [3, 4]}


# ----------------------------------------------------------------------------------------------
# .xlsb: no library here writes one, so the parts are written record by record (MS-XLSB: a record
# is its type and size as 7-bit varints, then the payload), just enough for a reader to open.
# ----------------------------------------------------------------------------------------------


def _rec(rtype: int, payload: bytes = b"") -> bytes:
    def varint(v: int) -> bytes:
        out = bytearray()
        while True:
            b, v = v & 0x7F, v >> 7
            out.append(b | (0x80 if v else 0))
            if not v:
                return bytes(out)

    return varint(rtype) + varint(len(payload)) + payload


def _wide(text: str) -> bytes:
    return struct.pack("<I", len(text)) + text.encode("utf-16-le")


_XLSB_TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    '<Default Extension="bin" ContentType="application/vnd.ms-excel.sheet.binary.macroEnabled.main"/>'
    '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
    '<Override PartName="/xl/worksheets/sheet1.bin" ContentType="application/vnd.ms-excel.worksheet"/>'
    "</Types>"
)
_RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    '<Relationship Id="rId1" Type="http://schemas.openxmlformats.org/officeDocument/2006/relationships/'
    '{kind}" Target="{target}"/></Relationships>'
)


def xlsb_bytes(
    rows: list[list[object]], extra: dict[str, bytes] | None = None, raw_sheet: bytes = b""
) -> bytes:
    """An .xlsb workbook of one sheet 'Run': numbers as BrtCellReal, text as BrtCellSt."""
    book = _rec(131) + _rec(143) + _rec(156, struct.pack("<II", 0, 1) + _wide("rId1") + _wide("Run"))
    book += _rec(144) + _rec(132)
    sheet = _rec(129) + _rec(148, struct.pack("<IIII", 0, max(len(rows) - 1, 0), 0, 3)) + _rec(145)
    for r, row in enumerate(rows):
        sheet += _rec(0, struct.pack("<IIHBBBI", r, 0, 300, 0, 0, 0, 0))
        for c, v in enumerate(row):
            if isinstance(v, str):
                sheet += _rec(6, struct.pack("<II", c, 0) + _wide(v))
            elif v is not None:
                sheet += _rec(5, struct.pack("<IId", c, 0, float(v)))
    sheet += raw_sheet + _rec(146) + _rec(130)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("[Content_Types].xml", _XLSB_TYPES)
        z.writestr("_rels/.rels", _RELS.format(kind="officeDocument", target="xl/workbook.bin"))
        z.writestr("xl/workbook.bin", book)
        z.writestr(
            "xl/_rels/workbook.bin.rels", _RELS.format(kind="worksheet", target="worksheets/sheet1.bin")
        )
        z.writestr("xl/worksheets/sheet1.bin", sheet)
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return buf.getvalue()


def test_xlsb_imports_like_xlsx(tmp_path: Path) -> None:
    rows = _table(False)
    _write_xlsx(tmp_path / "run.xlsx", rows)
    # Printer settings are a .bin part too, but no record stream: bytes that walked as records would
    # give a cell in column 4 294 967 296 must not refuse the workbook.
    printer = bytes([5, 16]) + b"\xff" * 16 + bytes(200)
    (tmp_path / "run.xlsb").write_bytes(
        xlsb_bytes(rows, {"xl/printerSettings/printerSettings1.bin": printer})
    )
    a, b = read_excel(tmp_path / "run.xlsx"), read_excel(tmp_path / "run.xlsb")
    assert b.details["workbook"] == "xlsb" and b.details["header_row"] == 3
    assert (
        b.rejected.lines
        == a.rejected.lines
        == {
            "non-numeric value": [11],
            "heading outside [-180, 360]": [13],
            "missing value": [31],
        }
    )
    for x, y in zip(a.channels, b.channels, strict=True):
        assert x.name == y.name
        np.testing.assert_array_equal(x.t, y.t)
        np.testing.assert_array_equal(x.heading, y.heading)


def test_xlsb_reader_panic_is_a_clear_error(tmp_path: Path) -> None:
    """A shared-string cell with no shared strings makes calamine panic (a BaseException in Python):
    a damaged file like any other."""
    raw = _rec(7, struct.pack("<III", 1, 0, 0))  # BrtCellIsst, string 0 of a table that is not there
    p = tmp_path / "panic.xlsb"
    p.write_bytes(xlsb_bytes([["t", "ts", "rs"], [0, 1, 2]], raw_sheet=raw))
    with pytest.raises(
        HeadingImportError, match=r"panic\.xlsb: corrupt or unreadable sheet 'Run' in the \.xlsb file"
    ):
        read_excel(p)
