"""What a reader loses is never hidden (issue 22, items 4 and 5): a rejected row never costs the
valid row at its time, line ends may change inside an NMEA log, an encoding that changes inside a
delimited file is an error at its line, and one reason dropping more than 1 % of a file's lines
says how many of how many. The files are written here; the expected values come from the rows
written, not from the readers."""

from __future__ import annotations

import functools
import random
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import openpyxl
import pytest

from heading_gui.io.delimited import read_delimited
from heading_gui.io.excel import read_excel
from heading_gui.io.loader import STREAM_MIN_BYTES, import_files
from heading_gui.io.model import HeadingImportError
from heading_gui.io.nmea import parse_nmea_bytes

T0 = datetime(2024, 5, 1, 12, 0, 0, tzinfo=UTC)
NNBSP = "\u202f"  # the thousands separator of the reports


def _sentence(body: str) -> str:
    check = functools.reduce(lambda acc, ch: acc ^ ord(ch), body, 0)
    return f"${body}*{check:02X}"


def _stamp(i: int, step_s: float = 0.1) -> str:
    t = T0 + timedelta(seconds=i * step_s)
    return t.strftime("%Y-%m-%dT%H:%M:%S.") + f"{t.microsecond // 1000:03d}Z"


def _heading(i: int) -> float:
    return round((17.0 + 0.37 * i) % 360.0, 2)


def _epoch(i: int, step_s: float = 0.1) -> float:
    return (T0 + timedelta(seconds=i * step_s)).timestamp()


def _nmea_lines(n: int) -> list[str]:
    return [f"{_stamp(i)} {_sentence(f'HEHDT,{_heading(i):.2f},T')}" for i in range(n)]


def _joined(lines: list[str], eols: list[str]) -> bytes:
    return "".join(line + eol for line, eol in zip(lines, eols, strict=True)).encode("ascii")


def _rows(n: int) -> list[str]:
    return [f"{0.1 * i:.1f},{_heading(i):.2f},{_heading(i + 3):.2f}\n" for i in range(n)]


def _csv(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_bytes(text.encode("utf-8"))
    return p


# ----------------------------------------------------------------------------------------------
# NMEA: line ends detected per line
# ----------------------------------------------------------------------------------------------


def _check_all_read(data: bytes, n: int, generic: bool) -> None:
    imp = parse_nmea_bytes(data, "switch.log", _force_generic=generic)
    ch = imp.channel("HEHDT")
    assert ch.count == n
    np.testing.assert_allclose(ch.t, [_epoch(i) for i in range(n)], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(ch.heading, [_heading(i) for i in range(n)])
    assert imp.lines_read == n and imp.lines_used == n
    assert imp.rejected.total() == 0 and imp.warnings == []


@pytest.mark.parametrize("generic", [False, True])
@pytest.mark.parametrize(
    ("first", "second", "label"),
    [
        ("\n", "\r", f"mixed (LF 3{NNBSP}000, CR 3{NNBSP}000)"),
        ("\r\n", "\r", f"mixed (CRLF 3{NNBSP}000, CR 3{NNBSP}000)"),
        ("\r", "\n", f"mixed (LF 3{NNBSP}000, CR 3{NNBSP}000)"),
    ],
)
def test_nmea_line_ends_changing_halfway_read_every_sentence(
    first: str, second: str, label: str, generic: bool
) -> None:
    # The log of the issue: 3000 sentences with one line end, then 3000 with a bare CR. Read at
    # LF alone, the CR half was one "line", dropped as one malformed sentence.
    n = 6000
    data = _joined(_nmea_lines(n), [first] * 3000 + [second] * 3000)
    _check_all_read(data, n, generic)
    assert parse_nmea_bytes(data, "switch.log").details["line_endings"] == label


@pytest.mark.parametrize("generic", [False, True])
def test_nmea_few_cr_lines_at_the_end(generic: bool) -> None:
    # Three CR lines after the LF ones: a "line" no longer than a few sentences, which only the
    # lines the fast path leaves over show.
    n = 3003
    data = _joined(_nmea_lines(n), ["\n"] * 3000 + ["\r"] * 3)
    _check_all_read(data, n, generic)


@pytest.mark.parametrize(("n", "generic"), [(6000, False), (6000, True), (12000, True)])
def test_nmea_line_ends_mixed_line_by_line(n: int, generic: bool) -> None:
    # Every line its own end (12 000 generic lines: more left-over lines than are looked at one
    # by one, so the whole buffer is searched for a lone CR).
    rnd = random.Random(n)
    eols = [rnd.choice(["\n", "\r\n", "\r"]) for _ in range(n)]
    data = _joined(_nmea_lines(n), eols)
    _check_all_read(data, n, generic)
    kinds = {"LF": eols.count("\n"), "CRLF": eols.count("\r\n"), "CR": eols.count("\r")}
    expected = "mixed (" + ", ".join(f"{k} {v:,}".replace(",", NNBSP) for k, v in kinds.items()) + ")"
    assert parse_nmea_bytes(data, "mix.log").details["line_endings"] == expected


def test_nmea_line_numbers_count_cr_lines() -> None:
    # A bad sentence after CR lines is named at its line as an editor counts it.
    lines = _nmea_lines(10)
    lines[7] = f"{_stamp(7)} $HEHDT,{_heading(7):.2f},T*ZZ"  # a garbled checksum: malformed
    data = _joined(lines, ["\n"] * 4 + ["\r"] * 6)
    imp = parse_nmea_bytes(data, "cr.log")
    assert imp.rejected.counts == {"malformed sentence": 1}
    assert imp.rejected.lines["malformed sentence"] == [8]
    assert imp.channel("HEHDT").count == 9


def test_nmea_doubled_cr_before_lf_is_one_line_end() -> None:
    # CR CR LF (a text-mode conversion done twice) ends one line, as it always did.
    n = 200
    data = _joined(_nmea_lines(n), ["\r\r\n"] * n)
    imp = parse_nmea_bytes(data, "crcr.log")
    assert imp.channel("HEHDT").count == n and imp.lines_read == n
    assert imp.rejected.total() == 0


def test_delimited_line_ends_changing_halfway_read_every_row(tmp_path: Path) -> None:
    rows = _rows(6000)
    text = "t,ts,rs\n" + "".join(rows[:3000]) + "".join(r.replace("\n", "\r") for r in rows[3000:])
    fi = read_delimited(_csv(tmp_path, "mixed.csv", text))
    np.testing.assert_allclose(
        fi.channel("ts").t, [round(0.1 * i, 1) for i in range(6000)], rtol=0, atol=1e-9
    )
    np.testing.assert_array_equal(fi.channel("rs").heading, [_heading(i + 3) for i in range(6000)])
    assert fi.lines_read == 6000 and fi.rejected.total() == 0


# ----------------------------------------------------------------------------------------------
# A rejected row never enters the duplicate-time check
# ----------------------------------------------------------------------------------------------


def test_nmea_rejected_heading_keeps_the_valid_one_at_its_time() -> None:
    lines = [
        f"{_stamp(0)} {_sentence('HEHDT,10.00,T')}",
        f"{_stamp(1)} {_sentence('HEHDT,400.00,T')}",  # rejected: out of range
        f"{_stamp(1)} {_sentence('HEHDT,11.00,T')}",  # valid, same time
        f"{_stamp(2)} {_sentence('HEHDT,12.00,T')}",
        f"{_stamp(3)} {_sentence('HEHDT,13.00,T')}",
        f"{_stamp(3)} {_sentence('HEHDT,,T')}",  # rejected after the valid one: empty field
    ]
    imp = parse_nmea_bytes(_joined(lines, ["\n"] * len(lines)), "rej.log")
    ch = imp.channel("HEHDT")
    assert ch.heading.tolist() == [10.0, 11.0, 12.0, 13.0]
    np.testing.assert_allclose(ch.t, [_epoch(i) for i in range(4)], rtol=0, atol=1e-6)
    assert imp.rejected.counts == {"heading outside [0, 360)": 1, "empty heading field": 1}
    assert imp.rejected.lines == {"heading outside [0, 360)": [2], "empty heading field": [6]}


@pytest.mark.parametrize("rejected_first", [True, False])
def test_delimited_rejected_row_keeps_the_valid_row_at_its_time(tmp_path: Path, rejected_first: bool) -> None:
    bad, good = "1,400,12", "1,13,14"
    pair = [bad, good] if rejected_first else [good, bad]
    text = "t,ts,rs\n" + "\n".join(["0,10,11", *pair, "2,15,16"]) + "\n"
    fi = read_delimited(_csv(tmp_path, "rej.csv", text))
    np.testing.assert_array_equal(fi.channel("ts").t, [0, 1, 2])
    np.testing.assert_array_equal(fi.channel("ts").heading, [10, 13, 15])
    np.testing.assert_array_equal(fi.channel("rs").t, [0, 1, 2])
    # the valid row gives the RS at t = 1, not the rejected row's 12
    np.testing.assert_array_equal(fi.channel("rs").heading, [11, 14, 16])
    bad_line = 3 if rejected_first else 4
    assert fi.rejected.counts == {"heading outside [-180, 360]": 1}
    assert fi.rejected.lines == {"heading outside [-180, 360]": [bad_line]}
    assert fi.lines_read == 4 and fi.lines_used == 3
    assert not any("duplicated" in w for w in fi.warnings)


def test_delimited_row_rejected_in_every_heading_is_no_duplicate(tmp_path: Path) -> None:
    # one heading column: the rejected row gives nothing at all
    text = "t,heading\n0,10\n1,400\n1,11\n2,12\n2,-200\n3,13\n"
    fi = read_delimited(_csv(tmp_path, "one.csv", text), min_headings=1)
    ch = fi.channel("heading")
    np.testing.assert_array_equal(ch.t, [0, 1, 2, 3])
    np.testing.assert_array_equal(ch.heading, [10, 11, 12, 13])
    assert fi.rejected.counts == {"heading outside [-180, 360]": 2}
    assert fi.rejected.lines == {"heading outside [-180, 360]": [3, 6]}
    assert fi.lines_read == 6 and fi.lines_used == 4


def test_delimited_real_duplicates_still_dropped_beside_a_rejected_row(tmp_path: Path) -> None:
    # two valid rows at t = 1 (the second a duplicate) and a rejected one between them; rows out
    # of order are sorted first
    text = "t,ts,rs\n0,10,11\n1,13,14\n1,400,12\n1,15,16\n3,19,20\n2,17,18\n"
    fi = read_delimited(_csv(tmp_path, "dup.csv", text))
    np.testing.assert_array_equal(fi.channel("ts").t, [0, 1, 2, 3])
    np.testing.assert_array_equal(fi.channel("ts").heading, [10, 13, 17, 19])
    np.testing.assert_array_equal(fi.channel("rs").heading, [11, 14, 18, 20])
    assert fi.rejected.counts == {
        "heading outside [-180, 360]": 1,
        "duplicated time (dropped)": 1,
        "time not increasing (sorted)": 1,
    }
    assert fi.rejected.lines["heading outside [-180, 360]"] == [4]
    assert fi.rejected.lines["duplicated time (dropped)"] == [5]
    assert fi.rejected.lines["time not increasing (sorted)"] == [7]


def test_delimited_rejected_rows_give_their_valid_headings_where_no_row_does(tmp_path: Path) -> None:
    # two rows at t = 1, each rejected in another column: each gives the heading it has
    text = "t,ts,rs\n0,10,11\n1,400,12\n1,13,500\n2,15,16\n"
    fi = read_delimited(_csv(tmp_path, "half.csv", text))
    np.testing.assert_array_equal(fi.channel("ts").heading, [10, 13, 15])
    np.testing.assert_array_equal(fi.channel("rs").heading, [11, 12, 16])
    assert fi.rejected.counts == {"heading outside [-180, 360]": 2}
    assert fi.lines_used == 4


def test_delimited_repeated_time_among_rows_missing_a_column_is_still_counted(tmp_path: Path) -> None:
    # The RS logged more slowly, its cells empty in between: two rows at t = 1 with an empty RS
    # are a repeated time of the TS, counted as before, never dropped unsaid.
    text = "t,ts,rs\n0,10,11\n1,12,\n1,13,\n2,14,15\n2,16,17\n3,18,19\n"
    fi = read_delimited(_csv(tmp_path, "sparse.csv", text))
    np.testing.assert_array_equal(fi.channel("ts").t, [0, 1, 2, 3])
    np.testing.assert_array_equal(fi.channel("ts").heading, [10, 12, 14, 18])
    np.testing.assert_array_equal(fi.channel("rs").t, [0, 2, 3])
    np.testing.assert_array_equal(fi.channel("rs").heading, [11, 15, 19])
    assert fi.rejected.counts == {"missing value": 2, "duplicated time (dropped)": 2}
    assert fi.rejected.lines == {"missing value": [3, 4], "duplicated time (dropped)": [4, 6]}


def test_excel_rejected_row_keeps_the_valid_row_at_its_time(tmp_path: Path) -> None:
    wb = openpyxl.Workbook()
    ws = wb.active
    for row in [["t", "ts", "rs"], [0, 10, 11], [1, 400, 12], [1, 13, 14], [2, 15, 16]]:
        ws.append(row)
    p = tmp_path / "rej.xlsx"
    wb.save(p)
    fi = read_excel(p)
    np.testing.assert_array_equal(fi.channel("ts").heading, [10, 13, 15])
    np.testing.assert_array_equal(fi.channel("rs").heading, [11, 14, 16])
    assert fi.rejected.counts == {"heading outside [-180, 360]": 1}
    assert fi.rejected.lines == {"heading outside [-180, 360]": [3]}


# ----------------------------------------------------------------------------------------------
# Delimited text: an encoding that changes inside the file
# ----------------------------------------------------------------------------------------------


HALF = 1500
SWITCH_LINE = 1 + HALF + 1  # the header, 1500 rows, then the second encoding


@pytest.mark.parametrize(
    ("first", "second", "before", "after"),
    [
        ("utf-16", "utf-8", "UTF-16 (little-endian)", "UTF-8 or 8-bit text"),  # the file
        ("utf-16-be", "utf-8", "UTF-16 (big-endian)", "UTF-8 or 8-bit text"),
        ("utf-16", "utf-16-be", "UTF-16 (little-endian)", "UTF-16 of the other byte order"),
        ("utf-8", "utf-16-le", "ASCII", "UTF-16"),
        ("utf-8", "utf-16", "ASCII", "UTF-16"),  # with its BOM
    ],
)
def test_encoding_switch_is_an_error_at_its_line(
    tmp_path: Path, first: str, second: str, before: str, after: str
) -> None:
    rows = _rows(2 * HALF)
    data = ("t,ts,rs\n" + "".join(rows[:HALF])).encode(first) + "".join(rows[HALF:]).encode(second)
    p = tmp_path / "joined.csv"
    p.write_bytes(data)
    with pytest.raises(HeadingImportError) as err:
        read_delimited(p)
    e = err.value
    assert e.file == "joined.csv" and e.line == SWITCH_LINE
    assert f"{before} before, {after} from here on" in e.problem
    assert str(e).startswith(f"joined.csv, line {SWITCH_LINE}: the text changes encoding")


def test_encoding_switch_in_a_file_read_as_a_stream(tmp_path: Path) -> None:
    # Big enough for the streamed read, whose head is plain ASCII: the switch is past the head.
    n_rows = STREAM_MIN_BYTES // 20 + 1000
    rows = _rows(n_rows)
    tail = 1000
    data = ("t,ts,rs\n" + "".join(rows[:-tail])).encode("ascii") + "".join(rows[-tail:]).encode("utf-16-le")
    assert len(data) > STREAM_MIN_BYTES
    p = tmp_path / "big.csv"
    p.write_bytes(data)
    with pytest.raises(HeadingImportError) as err:
        import_files([p])
    assert err.value.line == 1 + n_rows - tail + 1
    assert "ASCII before, UTF-16 from here on" in err.value.problem


def test_one_encoding_throughout_is_no_switch(tmp_path: Path) -> None:
    # UTF-16 with long Cyrillic notes (no ASCII units for a while) and UTF-8 with a power cut's
    # NULs read as before.
    note = "Курс гирокомпаса после поворота на новый галс"  # 45 letters, no ASCII
    text = "t,ts,rs,note\n" + "".join(r.rstrip("\n") + f",{note}\n" for r in _rows(100))
    p16 = tmp_path / "notes16.csv"
    p16.write_bytes(text.encode("utf-16"))
    fi = read_delimited(p16)
    assert fi.channel("ts").count == 100 and fi.rejected.total() == 0
    rows = _rows(100)
    p8 = tmp_path / "cut.csv"
    cut = b"\x00" * 40 + b"\n"
    p8.write_bytes(("t,ts,rs\n" + "".join(rows[:50])).encode() + cut + "".join(rows[50:]).encode())
    fi = read_delimited(p8)
    assert fi.channel("ts").count == 100


def test_one_stray_line_in_another_encoding_is_a_bad_line(tmp_path: Path) -> None:
    # One UTF-16 line amid UTF-8 ones: it and the line after it (which its line end's NUL
    # begins) are rejected, as they were before.
    rows = _rows(100)
    stray = "0.05,1.00,2.00\n".encode("utf-16-le")
    p1 = tmp_path / "stray.csv"
    p1.write_bytes(("t,ts,rs\n" + "".join(rows[:50])).encode() + stray + "".join(rows[50:]).encode())
    fi = read_delimited(p1)
    assert fi.channel("ts").count == 99
    assert fi.rejected.counts == {"non-numeric value": 2}
    assert fi.rejected.lines["non-numeric value"] == [52, 53]
    # one long UTF-8 line (more than 32 code units of no ASCII) amid UTF-16 ones
    text = "t,ts,rs,note\n" + "".join(r.rstrip("\n") + ",ok\n" for r in rows)
    long_line = "1.05,3.00,4.00,a note in UTF-8 longer than sixty-four bytes of the file\n"
    p2 = tmp_path / "stray16.csv"
    p2.write_bytes(text.encode("utf-16") + long_line.encode() + "15.0,1.0,2.0,ok\n".encode("utf-16-le"))
    fi = read_delimited(p2)
    assert fi.channel("ts").count == 100  # the line after it is read into its garbled text
    assert fi.rejected.lines == {"non-numeric value": [102]}


# ----------------------------------------------------------------------------------------------
# A large loss states its count
# ----------------------------------------------------------------------------------------------


def test_nmea_large_loss_states_the_count() -> None:
    n = 6000
    lines = _nmea_lines(n)
    bad = list(range(100, n, 90))[:61]  # 61 of 6000 lines: more than 1 %
    for i in bad:
        lines[i] = f"{_stamp(i)} $HEHDT,{_heading(i):.2f},T*ZZ"
    imp = parse_nmea_bytes(_joined(lines, ["\n"] * n), "loss.log")
    assert imp.channel("HEHDT").count == n - len(bad)
    assert imp.warnings == [
        f"61 of 6{NNBSP}000 lines (1.0 %) dropped: malformed sentence (first at line {bad[0] + 1})"
    ]
    # exactly 1 %: a small loss, said as before
    for i in bad[60:]:
        lines[i] = f"{_stamp(i)} {_sentence(f'HEHDT,{_heading(i):.2f},T')}"
    imp = parse_nmea_bytes(_joined(lines, ["\n"] * n), "loss.log")
    assert imp.warnings == [f"60 lines dropped: malformed sentence (first at line {bad[0] + 1})"]


def test_delimited_large_loss_states_the_count(tmp_path: Path) -> None:
    rows = _rows(3000)
    bad = list(range(10, 3000, 20))  # 150 of 3000 rows: 5 %
    for i in bad:
        rows[i] = f"{0.1 * i:.1f},x,{_heading(i):.2f}\n"
    fi = read_delimited(_csv(tmp_path, "loss.csv", "t,ts,rs\n" + "".join(rows)))
    shown = ", ".join(str(i + 2) for i in bad[:5])
    assert fi.warnings == [
        f"150 of 3{NNBSP}000 rows (5.0 %) dropped: non-numeric value in 'ts', e.g. 'x' (lines {shown}, ...)"
    ]
    assert fi.channel("ts").count == 3000 - 150 and fi.channel("rs").count == 3000
