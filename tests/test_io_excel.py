"""read_excel: workbooks written here with openpyxl, read back and checked by hand."""

from __future__ import annotations

import datetime as dt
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
    with pytest.raises(HeadingImportError, match=r"cut\.xlsx: corrupt or unreadable \.xlsx file"):
        read_excel(cut)
    text = tmp_path / "text.xlsx"
    text.write_text("t,ts,rs\n0,1,2\n")
    with pytest.raises(HeadingImportError, match=r"not an Excel \.xlsx file"):
        read_excel(text)
    old = tmp_path / "old.xls"
    old.write_bytes(b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1" + bytes(100))
    with pytest.raises(HeadingImportError, match=r"old Excel \.xls format"):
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
