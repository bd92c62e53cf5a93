"""read_delimited and guess_roles: small files written here, with expectations worked out by hand."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pytest

from heading_gui.io.delimited import guess_roles, is_time_name, read_delimited
from heading_gui.io.model import HeadingImportError

UTC = dt.UTC


def write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    p = tmp_path / name
    p.write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
    return p


def epoch(*args: int, tz: dt.tzinfo = UTC, us: int = 0) -> float:
    return dt.datetime(*args, microsecond=us, tzinfo=tz).timestamp()


# ----------------------------------------------------------------------------------------------
# Basic reading and the report
# ----------------------------------------------------------------------------------------------


def test_basic_csv_values_and_details(tmp_path: Path) -> None:
    p = write(tmp_path, "run1.csv", "t,ts,rs\n0.0,10.5,10.0\n0.1,11.0,10.75\n0.2,359.5,0.25\n0.3,1.0,0.5\n")
    fi = read_delimited(p)
    assert fi.format == "delimited"
    assert fi.file == str(p)
    assert [c.name for c in fi.channels] == ["ts", "rs"]
    ts, rs = fi.channel("ts"), fi.channel("rs")
    np.testing.assert_array_equal(ts.t, [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(ts.heading, [10.5, 11.0, 359.5, 1.0])
    np.testing.assert_array_equal(rs.heading, [10.0, 10.75, 0.25, 0.5])
    assert ts.time_kind == "relative"
    assert ts.t.dtype == np.float64 and ts.heading.dtype == np.float64
    assert fi.lines_read == 4 and fi.lines_used == 4
    assert fi.rejected.total() == 0 and fi.warnings == []
    d = fi.details
    assert d["delimiter"] == "," and d["decimal"] == "." and d["encoding"] == "utf-8"
    assert d["header_row"] == 1 and d["first_data_line"] == 2
    assert d["time_column"] == "t" and d["heading_columns"] == ["ts", "rs"]
    assert d["roles"] == {"t": "time", "ts": "heading", "rs": "heading"}
    assert d["time_format"] == "seconds"
    assert d["guess"] == {"ts": "ts", "rs": "rs"}
    assert d["parser"] == "fast"


def test_semicolon_decimal_comma(tmp_path: Path) -> None:
    p = write(tmp_path, "dc.csv", "t;ts;rs\n0;12,5;13,25\n1;12,75;13,5\n2;13;14\n")
    fi = read_delimited(p)
    assert fi.details["delimiter"] == ";" and fi.details["decimal"] == ","
    np.testing.assert_array_equal(fi.channel("ts").heading, [12.5, 12.75, 13.0])
    np.testing.assert_array_equal(fi.channel("rs").heading, [13.25, 13.5, 14.0])
    np.testing.assert_array_equal(fi.channel("rs").t, [0.0, 1.0, 2.0])


def test_tab_delimited(tmp_path: Path) -> None:
    p = write(tmp_path, "tab.txt", "time\tgyro\tref\n1.5\t100\t101\n2.5\t102\t103\n3.5\t104\t105\n")
    fi = read_delimited(p)
    assert fi.details["delimiter"] == "\t"
    assert fi.details["guess"] == {"ts": "gyro", "rs": "ref"}
    np.testing.assert_array_equal(fi.channel("gyro").t, [1.5, 2.5, 3.5])
    np.testing.assert_array_equal(fi.channel("ref").heading, [101.0, 103.0, 105.0])


def test_given_delimiter_decimal_and_skip_rows(tmp_path: Path) -> None:
    text = "exported by X\nvessel Y\nt;a;b\n0;1,5;2,5\n1;3,5;4,5\n2;5,5;6,5\n"
    p = write(tmp_path, "given.csv", text)
    fi = read_delimited(p, delimiter=";", decimal=",", skip_rows=2, columns=["a", "b"], time="t")
    assert fi.details["header_row"] == 3
    np.testing.assert_array_equal(fi.channel("a").heading, [1.5, 3.5, 5.5])
    assert fi.details["roles_from"] == {"time": "caller", "headings": "caller"}


def test_preamble_is_skipped_automatically(tmp_path: Path) -> None:
    p = write(tmp_path, "pre.csv", "Ship: Test\nTrial 3\n\nt,ts,rs\n0,1,2\n1,2,3\n2,3,4\n")
    fi = read_delimited(p)
    assert fi.details["header_row"] == 4
    assert fi.details["skipped_lines"] == 3
    assert fi.lines_read == 3


def test_utf8_bom(tmp_path: Path) -> None:
    p = write(tmp_path, "bom.csv", b"\xef\xbb\xbft,ts,rs\n0,1,2\n1,2,3\n2,3,4\n")
    fi = read_delimited(p)
    assert fi.details["time_column"] == "t"  # not "\ufefft"
    assert fi.details["encoding"] == "utf-8 (BOM)"


@pytest.mark.parametrize("codec", ["utf-16", "utf-16-be-bom", "utf-16-le"])
def test_utf16(tmp_path: Path, codec: str) -> None:
    text = "t,ts,rs\n0,1.5,2\n1,2.5,3\n2,3.5,4\n"
    if codec == "utf-16-be-bom":
        raw = b"\xfe\xff" + text.encode("utf-16-be")
    else:
        raw = text.encode(codec)
    fi = read_delimited(write(tmp_path, "u16.csv", raw))
    assert fi.details["encoding"].startswith("utf-16")
    np.testing.assert_array_equal(fi.channel("ts").heading, [1.5, 2.5, 3.5])


def test_cp1251_header(tmp_path: Path) -> None:
    raw = "Время;Гирокомпас;Эталон\r\n0,0;12,5;13,25\r\n0,1;12,6;13,5\r\n0,2;12,7;13,75\r\n".encode("cp1251")
    fi = read_delimited(write(tmp_path, "ru.csv", raw))
    assert fi.details["encoding"] == "cp1251"
    assert fi.details["time_column"] == "Время"
    assert [c.name for c in fi.channels] == ["Гирокомпас", "Эталон"]
    assert fi.details["guess"] == {"ts": "Гирокомпас", "rs": "Эталон"}
    np.testing.assert_array_equal(fi.channel("Эталон").heading, [13.25, 13.5, 13.75])
    np.testing.assert_allclose(fi.channel("Эталон").t, [0.0, 0.1, 0.2])


def test_latin1_header_and_given_encoding(tmp_path: Path) -> None:
    raw = "time;gyro (°);référence\n0;1,5;2\n1;2,5;3\n2;3,5;4\n".encode("latin-1")
    p = write(tmp_path, "fr.csv", raw)
    fi = read_delimited(p)
    assert fi.details["encoding"] == "latin-1"
    assert [c.name for c in fi.channels] == ["gyro (°)", "référence"]
    fi2 = read_delimited(p, encoding="cp1252")
    assert fi2.details["encoding"] == "cp1252" and not fi2.details["encoding_detected"]
    with pytest.raises(HeadingImportError, match="unknown encoding"):
        read_delimited(p, encoding="no-such-codec")


def test_latin1_text_in_data_goes_careful(tmp_path: Path) -> None:
    raw = "t;hdg_ts;hdg_rs\n0;1;2\n1;é;3\n2;3;4\n3;4;5\n".encode("latin-1")
    fi = read_delimited(write(tmp_path, "l1.csv", raw))
    assert fi.details["parser"] == "careful"
    assert fi.rejected.counts == {"non-numeric value": 1}
    assert fi.rejected.lines["non-numeric value"] == [3]
    assert "'é'" in fi.warnings[0]


# ----------------------------------------------------------------------------------------------
# Times
# ----------------------------------------------------------------------------------------------


def test_iso_times_with_zones(tmp_path: Path) -> None:
    text = (
        "utc,ts,rs\n"
        "2024-05-01T12:00:00Z,1,2\n"
        "2024-05-01 12:00:00.25,1,2\n"
        "2024-05-01T14:00:00.5+02:00,1,2\n"
        "2024-05-01T07:00:01-05:00,1,2\n"
        "2024-05-01T12:00:02+0000,1,2\n"
    )
    fi = read_delimited(write(tmp_path, "iso.csv", text))
    expect = [
        epoch(2024, 5, 1, 12, 0, 0),
        epoch(2024, 5, 1, 12, 0, 0, us=250000),  # naive = UTC
        epoch(2024, 5, 1, 14, 0, 0, tz=dt.timezone(dt.timedelta(hours=2)), us=500000),
        epoch(2024, 5, 1, 7, 0, 1, tz=dt.timezone(dt.timedelta(hours=-5))),
        epoch(2024, 5, 1, 12, 0, 2),
    ]
    ch = fi.channel("ts")
    assert ch.time_kind == "epoch"
    assert fi.details["time_kind"] == "epoch"
    np.testing.assert_allclose(ch.t, expect, rtol=0, atol=1e-6)
    assert ch.t[0] == 1714564800.0


def test_iso_times_with_impossible_dates_drop_only_those_rows(tmp_path: Path) -> None:
    text = "time,ts,rs\n2024-05-01 12:00:00,1,2\n2024-13-45 12:00:01,1,2\n2024-05-01 12:00:02,1,2\n"
    text += "2024-05-01 12:00:03,1,2\n"
    fi = read_delimited(write(tmp_path, "bad_iso.csv", text))
    np.testing.assert_allclose(fi.channel("ts").t - epoch(2024, 5, 1, 12, 0, 0), [0.0, 2.0, 3.0])
    assert fi.rejected.lines["non-numeric value"] == [3]


def test_impossible_dates_scattered_in_a_long_file_keep_every_other_time_exactly(tmp_path: Path) -> None:
    """Arrow's cast fails as a whole on one impossible date; pandas then reads the column cell by
    cell, and every other cell keeps its time exactly."""
    n = 50_000
    t0 = dt.datetime(2024, 5, 1, 12, tzinfo=UTC)
    bad = {7: "2024-02-30 12:00:00.5", 4_999: "2024-05-01 24:00:00", 31_337: "2024-05-01 12:61:00"}
    lines = ["time,ts,rs"]
    for i in range(n):
        stamp = bad.get(i) or (t0 + dt.timedelta(milliseconds=100 * i)).strftime("%Y-%m-%d %H:%M:%S.%f")
        lines.append(f"{stamp}+00:00,{i % 360},{(i + 1) % 360}")
    fi = read_delimited(write(tmp_path, "long_bad.csv", "\n".join(lines) + "\n"))
    keep = np.array([i for i in range(n) if i not in bad])
    np.testing.assert_array_equal(fi.channel("ts").t, epoch(2024, 5, 1, 12, 0, 0) + 0.1 * keep)
    assert sorted(fi.rejected.lines["non-numeric value"]) == sorted(i + 2 for i in bad)
    assert fi.rejected.counts["non-numeric value"] == 3


@pytest.mark.slow  # a million rows
def test_one_impossible_date_in_a_million_rows_keeps_arrows_own_parse(tmp_path: Path) -> None:
    """Nanosecond time stamps, one 30 February among 1 M rows: every other time is the one Arrow
    gives for that cell alone (the fast path's parse), to the nanosecond; the bad line is named."""
    import pyarrow as pa
    import pyarrow.compute as pc

    from heading_gui.io.delimited import _ns_to_seconds

    n = 1_000_000
    rng = np.random.default_rng(5)
    ns = np.datetime64("2024-05-01T12:00:00", "ns").astype(np.int64) + np.cumsum(
        rng.integers(1_001, 20_000_000, n)  # > 240 ns: distinct as float64 seconds
    )
    stamps = np.datetime_as_string(ns.astype("datetime64[ns]"), unit="ns")
    bad_row = 654_321
    stamps[bad_row] = "2024-02-30T12:00:00.000000001"
    heading = np.round(rng.uniform(0, 360, n), 3)
    body = "\n".join(f"{s}Z,{h},{h}" for s, h in zip(stamps.tolist(), heading.tolist(), strict=True))
    fi = read_delimited(write(tmp_path, "million.csv", "utc,ts,rs\n" + body + "\n"))
    good = np.delete(stamps, bad_row)
    arrow_ns = pc.cast(pc.cast(pa.array(good), pa.timestamp("ns")), pa.int64()).to_numpy()
    np.testing.assert_array_equal(arrow_ns, np.delete(ns, bad_row))  # the file holds what we meant
    ch = fi.channel("ts")
    assert fi.rejected.as_dict() == {"non-numeric value": {"count": 1, "first_lines": [bad_row + 2]}}
    np.testing.assert_array_equal(ch.t, _ns_to_seconds(arrow_ns))
    np.testing.assert_array_equal(ch.heading, np.delete(heading, bad_row) % 360.0)  # 360 reads as 0


def test_cells_only_pandas_reads_are_read() -> None:
    """ISO 8601 basic format: Arrow's cast refuses it, the cell-by-cell fallback reads it; a column
    with an impossible date and those cells keeps every readable one."""
    import pyarrow as pa

    from heading_gui.io.delimited import time_from_strings

    cells = [f"2024-05-01 12:00:{i:02d}" for i in range(10)]
    cells[3] = "20240501T120003"
    cells[6] = "2024-05-01 25:00:00"
    tv = time_from_strings(pa.array(cells), "datetime")
    expect = [epoch(2024, 5, 1, 12, 0, i) for i in range(10)]
    expect[6] = np.nan
    np.testing.assert_array_equal(tv.values, expect)
    assert np.flatnonzero(tv.nonnum_mask()).tolist() == [6]


def test_european_date_format(tmp_path: Path) -> None:
    text = (
        "date_time;ts;rs\n01.05.2024 12:00:00,5;1;2\n01.05.2024 12:00:01,5;1;2\n01.05.2024 12:00:02,5;1;2\n"
    )
    fi = read_delimited(write(tmp_path, "eu.csv", text))
    np.testing.assert_allclose(fi.channel("rs").t - epoch(2024, 5, 1, 12, 0, 0), [0.5, 1.5, 2.5])


def test_time_of_day_with_midnight_rollover(tmp_path: Path) -> None:
    text = "time,ts,rs\n23:59:58.5,1,2\n23:59:59.75,1,2\n00:00:00.25,1,2\n00:00:01,1,2\n"
    fi = read_delimited(write(tmp_path, "tod.csv", text))
    ch = fi.channel("ts")
    assert ch.time_kind == "relative"
    np.testing.assert_allclose(ch.t, [86398.5, 86399.75, 86400.25, 86401.0])
    assert fi.details["midnight_rollovers"] == 1
    assert fi.details["time_format"].startswith("time of day")
    assert any("midnight" in w for w in fi.warnings)


def test_epoch_seconds_column(tmp_path: Path) -> None:
    text = "timestamp,ts,rs\n1714564800.0,1,2\n1714564800.1,1,2\n1714564800.2,1,2\n"
    fi = read_delimited(write(tmp_path, "posix.csv", text))
    assert fi.channel("ts").time_kind == "epoch"
    assert fi.details["time_format"] == "POSIX seconds"


# ----------------------------------------------------------------------------------------------
# Row checks and line numbers
# ----------------------------------------------------------------------------------------------


def test_360_is_zero(tmp_path: Path) -> None:
    fi = read_delimited(write(tmp_path, "z.csv", "t,ts,rs\n0,360,359.5\n1,360.0,0\n2,1,360\n"))
    np.testing.assert_array_equal(fi.channel("ts").heading, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(fi.channel("rs").heading, [359.5, 0.0, 0.0])
    assert fi.rejected.total() == 0


def test_out_of_range_counted_with_physical_lines(tmp_path: Path) -> None:
    # Line 1 preamble, line 2 blank, header on line 3; blank line 6 between data rows.
    text = "trial 7\n\nt,ts,rs\n0,10,11\n1,400,12\n\n2,-185,13\n3,14,360.5\n4,15,16\n5,16,17\n"
    fi = read_delimited(write(tmp_path, "range.csv", text))
    assert fi.rejected.counts == {"heading outside [-180, 360]": 3}
    assert fi.rejected.lines["heading outside [-180, 360]"] == [5, 7, 8]
    # 3 of the 6 data rows: more than 1 % of the file, so the warning gives the share
    assert fi.warnings == [
        "3 of 6 rows (50.0 %) dropped: heading outside [-180, 360] in 'ts', 'rs' (lines 5, 7, 8)"
    ]
    np.testing.assert_array_equal(fi.channel("ts").t, [0, 3, 4, 5])
    np.testing.assert_array_equal(fi.channel("rs").t, [0, 1, 2, 4, 5])
    assert fi.lines_read == 6 and fi.lines_used == 6
    assert fi.details["blank_lines"] == 1
    assert fi.details["rejected_by_column"] == {
        "ts": {"heading outside [-180, 360]": 2},
        "rs": {"heading outside [-180, 360]": 1},
    }


def test_duplicates_dropped_and_unsorted_sorted(tmp_path: Path) -> None:
    text = "t,ts,rs\n0,1,2\n1,3,4\n1,5,6\n3,7,8\n2,9,10\n4,11,12\n4,13,14\n5,15,16\n"
    fi = read_delimited(write(tmp_path, "order.csv", text))
    ch = fi.channel("ts")
    np.testing.assert_array_equal(ch.t, [0, 1, 2, 3, 4, 5])
    np.testing.assert_array_equal(ch.heading, [1, 3, 9, 7, 11, 15])  # the first of equal times kept
    assert fi.rejected.counts == {"time not increasing (sorted)": 1, "duplicated time (dropped)": 2}
    assert fi.rejected.lines["time not increasing (sorted)"] == [6]
    assert fi.rejected.lines["duplicated time (dropped)"] == [4, 8]
    assert fi.lines_read == 8 and fi.lines_used == 6
    assert not ch.t.flags.writeable  # shared time arrays are read-only


def test_missing_nonnumeric_and_nonfinite(tmp_path: Path) -> None:
    text = "t,ts,rs\n0,1,2\n1,,3\n2,x,4\ninf,5,6\nnan,7,8\n5,9,inf\n6,10,11\n7,12,13\n"
    fi = read_delimited(write(tmp_path, "mix.csv", text))
    assert fi.rejected.counts == {
        "missing value": 2,  # line 3 (ts empty) and line 6 (time nan)
        "non-numeric value": 1,
        "non-finite time": 1,
        "heading outside [-180, 360]": 1,
    }
    assert fi.rejected.lines["missing value"] == [3, 6]
    assert fi.rejected.lines["non-numeric value"] == [4]
    assert fi.rejected.lines["non-finite time"] == [5]
    assert fi.rejected.lines["heading outside [-180, 360]"] == [7]
    np.testing.assert_array_equal(fi.channel("ts").t, [0, 5, 6, 7])
    np.testing.assert_array_equal(fi.channel("rs").t, [0, 1, 2, 6, 7])
    assert fi.details["parser"] == "careful"


def test_wrong_field_counts_and_truncated_last_line(tmp_path: Path) -> None:
    text = "t,ts,rs\n0,1,2\n\n1,2\n2,3,4,5\n3,4,5\n4,5,6\n5,6"
    fi = read_delimited(write(tmp_path, "fields.csv", text))
    assert fi.rejected.counts == {"wrong number of fields": 2, "truncated last line": 1}
    assert fi.rejected.lines["wrong number of fields"] == [4, 5]
    assert fi.rejected.lines["truncated last line"] == [8]
    np.testing.assert_array_equal(fi.channel("ts").t, [0, 3, 4])
    assert fi.lines_read == 6 and fi.lines_used == 3


def test_crlf_without_final_newline_is_fine(tmp_path: Path) -> None:
    fi = read_delimited(write(tmp_path, "crlf.csv", "t,ts,rs\r\n0,1,2\r\n1,2,3\r\n2,3,4"))
    assert fi.rejected.total() == 0 and fi.lines_used == 3


def test_header_less_file(tmp_path: Path) -> None:
    fi = read_delimited(write(tmp_path, "nohdr.csv", "0.0,10,20\n0.5,11,21\n1.0,12,22\n1.5,13,23\n"))
    assert fi.details["header_row"] is None
    assert fi.details["columns"] == ["col1", "col2", "col3"]
    assert fi.details["time_column"] == "col1"
    assert fi.details["roles_from"] == {"time": "content", "headings": "content"}
    np.testing.assert_array_equal(fi.channel("col2").heading, [10, 11, 12, 13])
    np.testing.assert_array_equal(fi.channel("col3").t, [0.0, 0.5, 1.0, 1.5])


def test_roles_by_content_and_overrides(tmp_path: Path) -> None:
    text = "sample,clock,a,b,speed,status\n1,0.0,10,20,900,OK\n2,0.1,11,21,901,OK\n3,0.2,12,22,902,OK\n"
    p = write(tmp_path, "content.csv", text)
    fi = read_delimited(p)
    assert fi.details["time_column"] == "clock"
    assert fi.details["heading_columns"] == ["a", "b"]
    assert set(fi.details["ignored_columns"]) == {"sample", "speed", "status"}
    fi2 = read_delimited(p, time="sample", columns=["b", "a"])
    assert fi2.details["time_column"] == "sample"
    assert [c.name for c in fi2.channels] == ["b", "a"]
    np.testing.assert_array_equal(fi2.channel("a").t, [1, 2, 3])
    with pytest.raises(HeadingImportError, match=r"no heading column named 'zz' \(columns: sample, clock"):
        read_delimited(p, columns=["a", "zz"])
    with pytest.raises(HeadingImportError, match="no time column named 'when'"):
        read_delimited(p, time="when")


def test_case_insensitive_column_choice(tmp_path: Path) -> None:
    p = write(tmp_path, "case.csv", "Time,TS,RS\n0,1,2\n1,2,3\n2,3,4\n")
    fi = read_delimited(p, time="time", columns=["ts", "rs"])
    assert [c.name for c in fi.channels] == ["TS", "RS"]


def test_min_headings_one(tmp_path: Path) -> None:
    p = write(tmp_path, "one.csv", "t,ts\n0,1\n1,2\n2,3\n")
    with pytest.raises(HeadingImportError, match=r"only one heading column \('ts'\); need the TS and the RS"):
        read_delimited(p)
    fi = read_delimited(p, min_headings=1)
    assert [c.name for c in fi.channels] == ["ts"]


def test_bad_value_beyond_sniff_window_found_with_line_number(tmp_path: Path) -> None:
    n = 20000  # ~300 KB: the bad cells are far past the 64 KB sample
    lines = ["t,ts,rs"] + [f"{i * 0.01:.2f},{(i * 0.01) % 360:.3f},{(i * 0.02) % 360:.3f}" for i in range(n)]
    lines[15001] = "150.00,oops,3.0"  # physical line 15002
    lines[18000] = "179.99,1.0"  # physical line 18001: wrong field count
    fi = read_delimited(write(tmp_path, "late.csv", "\n".join(lines) + "\n"))
    assert fi.details["parser"] == "careful"
    assert fi.rejected.lines["non-numeric value"] == [15002]
    assert fi.rejected.lines["wrong number of fields"] == [18001]
    assert fi.channel("ts").count == n - 2
    assert fi.channel("rs").count == n - 1


def test_wrong_field_count_beyond_sniff_window_uses_serial_reread(tmp_path: Path) -> None:
    n = 20000
    lines = ["t,ts,rs"] + [f"{i * 0.01:.2f},{(i * 0.01) % 360:.3f},1.0" for i in range(n)]
    lines.insert(12000, "")  # blank line 12001
    lines[17000] = "1,2,3,4"  # physical line 17001
    fi = read_delimited(write(tmp_path, "late2.csv", "\n".join(lines) + "\n"))
    assert fi.details["parser"] == "fast (serial)"
    assert fi.rejected.lines == {"wrong number of fields": [17001]}


# ----------------------------------------------------------------------------------------------
# Errors
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty.csv: empty file"),
        (b"\n \n", "empty file"),
        (bytes(range(256)) * 4, "binary data, not a text file"),
        (b"t,ts,rs\n", "header only, no data rows"),
        (b"a,b\n3,1\n1,2\n2,0\n", "no time column found (columns: a, b)"),
        (b"t,ts\n0,1\n1,2\n2,3\n", "only one heading column ('ts'); need the TS and the RS"),
        (b"t,ts,rs\n0,1,2\n1,2,3\n", "fewer than 3 valid rows"),
        (b"t|ts|rs\n0|1|2\n1|2|3\n", "only one column found"),
        (b"t,ts,rs\n0,abc,1\n1,abc,2\n2,abc,3\n", "line 2: text 'abc' in heading column 'ts'"),
        (b"PK\x03\x04" + bytes(100), "binary data, not a text file (a ZIP archive"),
    ],
)
def test_errors(tmp_path: Path, content: bytes, message: str) -> None:
    p = write(tmp_path, "empty.csv", content)
    with pytest.raises(HeadingImportError) as info:
        read_delimited(p)
    assert message in str(info.value)
    assert str(info.value).startswith("empty.csv")


def test_missing_file() -> None:
    with pytest.raises(HeadingImportError, match="file not found"):
        read_delimited("/nonexistent/run.csv")


def test_bad_options(tmp_path: Path) -> None:
    p = write(tmp_path, "o.csv", "t,ts,rs\n0,1,2\n1,2,3\n2,3,4\n")
    with pytest.raises(HeadingImportError, match="unusable delimiter"):
        read_delimited(p, delimiter="::")
    with pytest.raises(HeadingImportError, match="unusable decimal"):
        read_delimited(p, decimal="x")
    assert read_delimited(p, delimiter="comma").details["delimiter"] == ","


def test_single_huge_line_is_refused_quickly(tmp_path: Path) -> None:
    p = tmp_path / "huge.csv"
    p.write_bytes(b"1" * (50 * 1024 * 1024))
    with pytest.raises(HeadingImportError, match="line 1 is longer than 64 KB"):
        read_delimited(p)  # how fast: tests/benchmarks/bench_refusals.py


def test_huge_line_in_the_middle(tmp_path: Path) -> None:
    rows = "".join(f"{i},{i % 360},{i % 360}\n" for i in range(100))
    p = tmp_path / "middle.csv"
    p.write_bytes(b"t,ts,rs\n" + rows.encode() + b"1,2," + b"7" * (20 * 1024 * 1024) + b"\n" + rows.encode())
    with pytest.raises(HeadingImportError) as info:
        read_delimited(p)
    assert "line too long (21.0 MB)" in str(info.value)
    assert info.value.line == 102


def test_long_line_below_the_limit_is_one_bad_row(tmp_path: Path) -> None:
    rows = "".join(f"{i},{i % 360},{i % 360}\n" for i in range(100))
    p = tmp_path / "middle.csv"
    p.write_bytes(b"t,ts,rs\n" + rows.encode() + b"7" * (3 * 1024 * 1024) + b"\n")
    fi = read_delimited(p)
    assert fi.rejected.as_dict() == {"wrong number of fields": {"count": 1, "first_lines": [102]}}


# ----------------------------------------------------------------------------------------------
# Names
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("names", "expected"),
    [
        (["ts", "rs"], ("ts", "rs")),
        (["rs", "ts"], ("ts", "rs")),
        (["a", "b", "c"], ("a", "b")),
        (["reference", "gyrocompass"], ("gyrocompass", "reference")),
        (["hdg_ref", "hdg_ts"], ("hdg_ts", "hdg_ref")),
        (["phi", "phi_ref"], ("phi", "phi_ref")),
        (["GNSS heading", "Gyro 1"], ("Gyro 1", "GNSS heading")),
        (["x", "ref"], ("x", "ref")),
        (["DUT", "y"], ("DUT", "y")),
        (["Эталон", "Гирокомпас"], ("Гирокомпас", "Эталон")),
        (["only"], ("only", None)),
        (["t", "rs", "ts"], ("ts", "rs")),
        (["gyro_ref", "gyro"], ("gyro", "gyro_ref")),
        ([], (None, None)),
    ],
)
def test_guess_roles(names: list[str], expected: tuple[str | None, str | None]) -> None:
    assert guess_roles(names) == expected


@pytest.mark.parametrize(
    ("name", "is_time"),
    [
        ("t", True),
        ("Time [s]", True),
        ("UTC", True),
        ("date_time", True),
        ("Время", True),
        ("timestamp", True),
        ("sec", True),
        ("ts", False),
        ("heading_t", False),
        ("rs", False),
    ],
)
def test_time_names(name: str, is_time: bool) -> None:
    assert is_time_name(name) is is_time


def test_date_and_time_columns_combine_to_epoch(tmp_path: Path) -> None:
    text = "Date;Time;Gyro;Ref;Status\n"
    text += "2024-05-01;23:59:59,5;1,5;2;ok\n2024-05-02;00:00:00,5;1,5;2;ok\n2024-05-02;00:00:01;1,5;2;ok\n"
    text += "2024-05-02;;1;2;ok\n"
    fi = read_delimited(write(tmp_path, "dt.csv", text))
    assert fi.details["date_column"] == "Date" and fi.details["time_column"] == "Time"
    assert fi.details["roles"]["Date"] == "date" and fi.details["roles"]["Status"] == "ignored"
    ch = fi.channel("Gyro")
    assert ch.time_kind == "epoch"
    base = epoch(2024, 5, 2, 0, 0, 0)
    np.testing.assert_allclose(ch.t - base, [-0.5, 0.5, 1.0])
    assert fi.rejected.lines == {"missing value": [5]}


GOOD = Path(__file__).parent / "data" / "good"


@pytest.mark.parametrize(
    "name", sorted(p.name for p in GOOD.glob("*") if p.suffix in (".csv", ".tsv", ".txt"))
)
def test_good_samples(name: str) -> None:
    fi = read_delimited(GOOD / name)
    assert fi.rejected.total() == 0 and fi.warnings == []
    assert len(fi.channels) == 2 and all(c.count == 50 for c in fi.channels)
    assert all(np.all(np.diff(c.t) > 0) for c in fi.channels)


def test_long_preamble_without_table_in_sample(tmp_path: Path) -> None:
    # More free-text lines than the sniffer looks at, then the table: a clear error, no crash.
    text = "".join(f"note {i}\n" for i in range(3000)) + "t,ts,rs\n0,1,2\n1,2,3\n2,3,4\n"
    with pytest.raises(HeadingImportError, match="only one column found"):
        read_delimited(write(tmp_path, "notes.csv", text))
    fi = read_delimited(write(tmp_path, "notes.csv", text), skip_rows=3000)
    assert fi.details["header_row"] == 3001 and fi.channel("ts").count == 3


@pytest.mark.parametrize(
    ("raw", "complete", "codec"),
    [
        ("Время;Курс".encode("cp1251"), True, "cp1251"),
        ("Température;Größe".encode("latin-1"), True, "latin-1"),
        ("t,ts".encode("utf-16-le"), True, "utf-16-le"),
        ("t,ts".encode("utf-16-be"), True, "utf-16-be"),
        ("курс".encode()[:-1], False, "utf-8"),  # a character cut by the end of the sample
        (b"\xef\xbb\xbft,ts", True, "utf-8"),
    ],
)
def test_detect_encoding(raw: bytes, complete: bool, codec: str) -> None:
    from heading_gui.io.textdecode import detect_encoding

    assert detect_encoding(raw, complete=complete).codec == codec


def test_cp1251_data_decoded_by_arrow(tmp_path: Path) -> None:
    """Cyrillic in every row (no row is ASCII): pyarrow decodes CP1251 itself, on the fast path."""
    rows = [f"{i // 2},{5 * (i % 2)};{10 + i},25;{11 + i},5;курс ок" for i in range(200)]
    raw = ("время;гирокомпас;эталон;примечание\n" + "\n".join(rows) + "\n").encode("cp1251")
    fi = read_delimited(write(tmp_path, "ru.csv", raw))
    assert fi.details["encoding"] == "cp1251" and fi.details["parser"] == "fast"
    assert fi.details["columns"] == ["время", "гирокомпас", "эталон", "примечание"]
    np.testing.assert_array_equal(fi.channel("гирокомпас").heading, [10.25 + i for i in range(200)])
    np.testing.assert_array_equal(fi.channel("эталон").t, [i * 0.5 for i in range(200)])


def test_bytes_the_encoding_lacks_are_replaced(tmp_path: Path) -> None:
    """0x98 is no CP1251 character and pyarrow decodes strictly: the file is decoded once more with
    the byte replaced; the values stay, the bad text cell is named with its line."""
    rows = [f"{i};{10 + i};{11 + i};ок" for i in range(20)]
    rows[4] = "4;\x98;15;ок"
    raw = ("время;гирокомпас;эталон;примечание\n" + "\n".join(rows) + "\n").encode("latin-1", "ignore")
    raw = "время;гирокомпас;эталон;примечание\n".encode("cp1251") + "\n".join(rows).encode("cp1251", "ignore")
    raw = raw.replace(b"4;;15", b"4;\x98;15") + b"\n"
    fi = read_delimited(write(tmp_path, "ru98.csv", raw))
    assert fi.details["encoding"] == "cp1251"
    assert fi.rejected.lines == {"non-numeric value": [6]}
    assert "'\ufffd'" in fi.warnings[0]
    np.testing.assert_array_equal(fi.channel("эталон").heading, [11 + i for i in range(20)])


def test_invalid_utf8_in_the_data(tmp_path: Path) -> None:
    """Invalid UTF-8 past the sample (so the file is taken as UTF-8): replaced, the rest read."""
    n = 5_000
    rows = [f"{i},{i % 360},{(i + 1) % 360},ок".encode() for i in range(n)]
    rows[4_000] = b"4000,1\xfe0,1,\xff"  # line 4002
    fi = read_delimited(write(tmp_path, "bad8.csv", b"t,ts,rs,note\n" + b"\n".join(rows) + b"\n"))
    assert fi.details["encoding"] == "utf-8"
    assert fi.rejected.lines == {"non-numeric value": [4_002]}
    assert "'1\ufffd0'" in fi.warnings[0]
    rs = [(i + 1) % 360 for i in range(n)]
    rs[4_000] = 1
    np.testing.assert_array_equal(fi.channel("rs").heading, rs)


@pytest.mark.parametrize("codec", ["utf-16-le", "utf-16-be", "utf-32"])
def test_utf16_and_32_read_by_arrow_keep_line_numbers(tmp_path: Path, codec: str) -> None:
    """A preamble, a Cyrillic header, a bad cell on line 9 and a cut last line: the offsets found on
    the decoded sample are those of the file pyarrow decodes."""
    rows = [f"{i * 0.25},{100 + i},{101 + i},курс" for i in range(30)]
    rows[5] = "1.25,x,106,курс"
    text = "Судно: Тест\n\nвремя,гиро,эталон,примечание\n" + "\n".join(rows) + "\n7.5,1"
    raw = text.encode(codec)
    if codec != "utf-32":
        raw = ("\ufeff" + text).encode(codec)
    fi = read_delimited(write(tmp_path, "u16.csv", raw))
    assert fi.details["encoding"].startswith(codec[:6])
    assert fi.details["header_row"] == 3 and fi.details["columns"][:3] == ["время", "гиро", "эталон"]
    assert fi.rejected.lines == {"non-numeric value": [9], "truncated last line": [34]}
    np.testing.assert_array_equal(fi.channel("эталон").heading, [101 + i for i in range(30)])
    np.testing.assert_array_equal(fi.channel("гиро").t, [i * 0.25 for i in range(30) if i != 5])


def test_utf16_lone_surrogate_is_replaced(tmp_path: Path) -> None:
    body = "".join(f"{i},{10 + i},{11 + i},note\n" for i in range(20)).encode("utf-16-le")
    at = body.find("3,13,14,note".encode("utf-16-le")) + len("3,13,14,".encode("utf-16-le"))
    body = body[:at] + b"\x00\xd8" + body[at + 2 :]  # a high surrogate with no low one
    fi = read_delimited(write(tmp_path, "sur.csv", b"\xff\xfe" + "t,ts,rs,c\n".encode("utf-16-le") + body))
    assert fi.rejected.total() == 0
    np.testing.assert_array_equal(fi.channel("rs").heading, [11 + i for i in range(20)])


@pytest.mark.parametrize(
    ("head", "kind"),
    [
        (b"%PDF-1.4\n", "a PDF document"),
        (b"PK\x03\x04rest", "a ZIP archive (an Excel .xlsx file?)"),
        (bytes(range(32)) * 10, "binary data"),
        ("t,ts\n0,1\n".encode("utf-16"), None),
        ("t,ts\n0,1\n".encode("utf-16-le"), None),
        (b"t,ts,rs\n" + b"0.0,10.0,11.0\n" * 20 + b"\x00\x00\x00", None),
        (b"MZ is a ship name,1,2\n", None),
    ],
)
def test_binary_kind(head: bytes, kind: str | None) -> None:
    from heading_gui.io.textdecode import binary_kind

    assert binary_kind(head) == kind


def test_streamed_read_grows_past_a_low_estimate_and_keeps_every_value(tmp_path: Path) -> None:
    """The numeric columns are read block by block into arrays sized from the first 64 KiB's
    line length (issue 14). Long lines at the start make that estimate far too low: the arrays
    must grow and every value must still be there, in order, as written."""
    n_long, n_short = 2_000, 300_000
    t = np.arange(n_long + n_short) * 0.01
    ts = (t * 7.3) % 360.0
    rs = (t * 7.3 + 0.25) % 360.0
    lines = ["t,ts,rs"]
    lines += [f"{t[i]:.2f},{ts[i]:.6f}{'0' * 40},{rs[i]:.6f}" for i in range(n_long)]
    lines += [f"{t[i]:.2f},{ts[i]:.6f},{rs[i]:.6f}" for i in range(n_long, n_long + n_short)]
    p = tmp_path / "long_first.csv"
    p.write_text("\n".join(lines) + "\n")
    fi = read_delimited(p)
    assert fi.details["parser"] == "fast"
    assert fi.lines_used == n_long + n_short and fi.rejected.total() == 0
    by_name = {ch.name: ch for ch in fi.channels}
    np.testing.assert_array_equal(by_name["ts"].t, np.round(t, 2))
    np.testing.assert_array_equal(by_name["ts"].heading, np.round(ts, 6) % 360.0)
    np.testing.assert_array_equal(by_name["rs"].heading, np.round(rs, 6) % 360.0)


@pytest.mark.parametrize("bad", ["blank", "fields", "text"])
def test_a_bad_row_after_many_blocks_is_reported_with_its_line(tmp_path: Path, bad: str) -> None:
    """A bad row beyond the first blocks of the streamed pass: the file is read the full way and
    the row is reported with its physical line, the others kept (nothing silently lost)."""
    n = 400_000  # ~9 MB: several of pyarrow's 4 MB blocks before the bad row
    t = np.arange(n) * 0.01
    rows = [f"{t[i]:.2f},{(i % 3600) * 0.1:.1f},{(i % 3600) * 0.1 + 0.05:.2f}" for i in range(n)]
    k = n - 1234  # 0-based data row; its line is k + 2 (the header is line 1)
    rows[k] = {"blank": "", "fields": "1,2", "text": f"{t[k]:.2f},oops,3.0"}[bad]
    p = tmp_path / f"bad_{bad}.csv"
    p.write_text("t,ts,rs\n" + "\n".join(rows) + "\n")
    fi = read_delimited(p)
    counts = {ch.name: ch.count for ch in fi.channels}
    if bad == "blank":  # pyarrow reads it as a row of empty cells: a blank line, not rejected data
        assert fi.rejected.total() == 0
        assert counts == {"ts": n - 1, "rs": n - 1}
        return
    assert fi.details["parser"] != "fast"
    assert fi.rejected.total() == 1
    (lines,) = fi.rejected.lines.values()
    assert lines == [k + 2]
    # a text cell costs only its own column's sample; a short row the whole row
    assert counts == ({"ts": n - 1, "rs": n} if bad == "text" else {"ts": n - 1, "rs": n - 1})
