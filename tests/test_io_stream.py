"""Big delimited files are parsed as they are read, hashed block by block (issue 14).

What must not change: the values, the import report, and that the SHA-256 is of the bytes
analysed. What must: the file's bytes are never all in memory at once.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

import heading_gui.io.loader as loader_mod
from heading_gui.io.model import HeadingImportError
from heading_gui.io.pairing import LoadedRun, load_run

N = 200_000


def _rows(n: int = N) -> list[str]:
    t = np.arange(n) * 0.01
    ts = (100.0 + 30.0 * np.sin(t / 50.0)) % 360.0
    rs = (ts - 0.05 + 0.01 * np.cos(t)) % 360.0
    # an ignored comment column makes the file much larger than its three numeric columns
    return [f"{t[i]:.2f},{ts[i]:.6f},{rs[i]:.6f},logger note {i:08d} ok" for i in range(n)]


def _write(path: Path, rows: list[str]) -> bytes:
    data = ("t,ts,rs,note\n" + "\n".join(rows) + "\n").encode("ascii", errors="strict")
    path.write_bytes(data)
    return data


def _load(path: Path, monkeypatch: pytest.MonkeyPatch, stream: bool) -> LoadedRun:
    monkeypatch.setattr(loader_mod, "STREAM_MIN_BYTES", 0 if stream else 1 << 62)
    return load_run([path], ts="ts", rs="rs")


def _same(a: LoadedRun, b: LoadedRun) -> None:
    for k in ("t", "ts", "rs"):
        np.testing.assert_array_equal(getattr(a.run, k), getattr(b.run, k))
    assert a.report == b.report


def test_streamed_import_equals_the_whole_file_import_and_hashes_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "big.csv"
    data = _write(path, _rows())
    streamed = _load(path, monkeypatch, stream=True)
    assert streamed.report["files"][0]["sha256"] == hashlib.sha256(data).hexdigest()
    assert streamed.report["files"][0]["size_bytes"] == len(data)
    assert streamed.imports[0].details["parser"] == "fast"
    _same(streamed, _load(path, monkeypatch, stream=False))
    assert streamed.run.ts.size == N


def test_streamed_import_never_holds_the_whole_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No whole-file read, and the parser takes the file in blocks far smaller than the file."""
    from heading_gui.io.delimited import BLOCK_BYTES
    from heading_gui.io.model import InputStream

    path = tmp_path / "big.csv"
    size = len(_write(path, _rows(400_000)))
    assert size > 4 * BLOCK_BYTES
    reads: list[int] = []
    real = InputStream.read

    def recorded(self, n=-1):
        out = real(self, n)
        reads.append(len(out))
        return out

    monkeypatch.setattr(InputStream, "read", recorded)
    monkeypatch.setattr(loader_mod, "read_input", None)  # a whole-file read would fail here
    loaded = _load(path, monkeypatch, stream=True)
    assert loaded.run.ts.size == 400_000
    assert sum(reads) == size - len(b"t,ts,rs,note\n")  # every byte after the header, once
    assert max(reads) <= 2 * BLOCK_BYTES < size
    assert loaded.report["files"][0]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("bad", ["fields", "text", "latin1"])
def test_a_problem_past_the_head_reads_the_file_again_with_the_same_result(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, bad: str
) -> None:
    rows = _rows()
    k = N - 777
    path = tmp_path / f"{bad}.csv"
    if bad == "latin1":
        rows[k] = rows[k].replace("logger note", "Messfahrt \xfc")
        path.write_bytes(("t,ts,rs,note\n" + "\n".join(rows) + "\n").encode("latin-1"))
    else:
        rows[k] = {"fields": "1,2", "text": rows[k].replace(",", ",x", 1)}[bad]
        _write(path, rows)
    streamed = _load(path, monkeypatch, stream=True)
    whole = _load(path, monkeypatch, stream=False)
    _same(streamed, whole)
    assert streamed.report["files"][0]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    if bad != "latin1":
        assert streamed.report["rejected"], streamed.report["rejected"]


def test_a_file_changed_between_the_stream_and_the_second_read_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The second read (after a bad row past the head) must see the file the stream saw: a logger
    still appending, or a swap, is an error, never a run from one file with another's hash."""
    rows = _rows()
    rows[N - 10] = "1,2"
    path = tmp_path / "live.csv"
    _write(path, rows)
    real = loader_mod.read_input

    def appended_then_read(label, p, **kw):
        with open(p, "ab") as fh:
            fh.write(b"2000.00,1.0,1.0,late\n")
        return real(label, p, **kw)

    monkeypatch.setattr(loader_mod, "read_input", appended_then_read)
    with pytest.raises(HeadingImportError, match="changed while it was read"):
        _load(path, monkeypatch, stream=True)


def test_other_formats_over_the_threshold_are_read_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An NMEA log (or text times) found in the head: the rest of the same read, one open."""
    from test_io_loader import T_RS, T_TS, nmea_lines, write

    path = write(tmp_path / "log.nmea", nmea_lines("HEHDT", T_TS, seed=1) + nmea_lines("GPHDT", T_RS, seed=2))
    data = path.read_bytes()
    opened = []
    real_open = loader_mod.InputStream

    def counting(*a, **kw):
        opened.append(a)
        return real_open(*a, **kw)

    monkeypatch.setattr(loader_mod, "InputStream", counting)
    monkeypatch.setattr(loader_mod, "read_input", None)  # must not be needed
    monkeypatch.setattr(loader_mod, "STREAM_MIN_BYTES", 0)
    imp, digest, size = loader_mod._import_one(
        path,
        time=None,
        sheet=None,
        encoding=None,
        delimiter=None,
        decimal=None,
        modes="AE",
        columns=None,
        min_headings=1,
    )
    assert len(opened) == 1
    assert digest == hashlib.sha256(data).hexdigest() and size == len(data)
    assert imp.format == "nmea" and {ch.name for ch in imp.channels} == {"HEHDT", "GPHDT"}


@pytest.mark.parametrize("ending", ["crlf", "unterminated", "truncated", "semicolon_comma"])
def test_line_endings_and_a_cut_last_line_read_as_the_whole_file_way(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, ending: str
) -> None:
    rows = _rows(150_000)
    sep, head = "\n", "t,ts,rs,note"
    if ending == "crlf":
        sep = "\r\n"
    elif ending == "semicolon_comma":
        head = "t;ts;rs;note"
        rows = [r.replace(",", ";").replace(".", ",") for r in rows]
    text = head + sep + sep.join(rows)
    if ending == "truncated":
        text += sep + rows[-1][:9]  # the logger stopped in the middle of a row
    elif ending != "unterminated":
        text += sep
    path = tmp_path / f"{ending}.csv"
    path.write_bytes(text.encode("ascii"))
    streamed = _load(path, monkeypatch, stream=True)
    _same(streamed, _load(path, monkeypatch, stream=False))
    assert streamed.run.ts.size == 150_000
    if ending == "truncated":
        assert streamed.report["rejected"] != {}
    else:
        assert streamed.imports[0].details["parser"] == "fast"


@pytest.mark.parametrize("ending", ["\n", "\r\n"])
@pytest.mark.parametrize("stream", [True, False])
def test_blocks_parsed_in_parallel_give_the_rows_in_file_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, ending: str, stream: bool
) -> None:
    """Small blocks (hundreds of them, each cut after its last LF and parsed on a pool thread):
    every value, empty cells included, as Python's own float() reads the file's text."""
    import heading_gui.io.delimited as delim

    monkeypatch.setattr(delim, "BLOCK_BYTES", 1 << 14)
    rows = _rows(60_000)
    for i in range(5, len(rows), 997):  # an empty RS cell now and then: dropped, counted
        f = rows[i].split(",")
        rows[i] = ",".join([f[0], f[1], "", f[3]])
    path = tmp_path / "blocks.csv"
    path.write_bytes(("t,ts,rs,note" + ending + ending.join(rows)).encode("ascii"))  # last row unterminated
    loaded = _load(path, monkeypatch, stream=stream)
    fields = [r.split(",") for r in rows]
    keep = [f for f in fields if f[2] != ""]
    assert loaded.imports[0].details["parser"] == "fast"
    ts = loaded.imports[0].channel("ts")
    rs = loaded.imports[0].channel("rs")
    np.testing.assert_array_equal(ts.t, [float(f[0]) for f in fields])
    np.testing.assert_array_equal(ts.heading, [float(f[1]) for f in fields])
    np.testing.assert_array_equal(rs.t, [float(f[0]) for f in keep])
    np.testing.assert_array_equal(rs.heading, [float(f[2]) for f in keep])
    assert loaded.imports[0].lines_read == len(rows)
    assert loaded.report["files"][0]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


def test_cr_only_line_ends_are_read_by_arrows_serial_reader(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No LF in a block: the blocks cannot be cut, and the rows are still all read."""
    rows = _rows(50_000)
    path = tmp_path / "mac.csv"
    path.write_bytes(("t,ts,rs,note\r" + "\r".join(rows) + "\r").encode("ascii"))
    loaded = _load(path, monkeypatch, stream=True)
    ts = loaded.imports[0].channel("ts")
    np.testing.assert_array_equal(ts.heading, [float(r.split(",")[1]) for r in rows])
    assert loaded.report["files"][0]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    # the whole-file read of such a file is the serial streamed pass, not the careful one
    monkeypatch.setattr(loader_mod, "STREAM_MIN_BYTES", 1 << 62)
    assert load_run([path], ts="ts", rs="rs").imports[0].details["parser"] == "fast"


@pytest.mark.parametrize("stream", [True, False])
@pytest.mark.parametrize("ending", ["\n", "\r\n"])
def test_a_quote_left_open_rejects_its_line_and_no_other(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, stream: bool, ending: str
) -> None:
    """Arrow reads the lines after a quote that is not closed on its line as part of one value, to
    the end of its block: 76 597 rows of a 300 000-row file vanished without a word. The line is
    rejected, counted and named, and every other row is read."""
    rows = _rows(N)
    k = N // 2
    rows[k] = rows[k].replace("logger note", '"logger note')  # an ignored text column
    rows[k + 7] = rows[k + 7].split(",")[0] + ',"1.5,2.5,x'  # a heading opened and never closed
    rows[k + 9] = rows[k + 9].replace("logger note", '"quoted, ""fine"" note"')  # closed: kept
    path = tmp_path / "quote.csv"
    path.write_bytes(("t,ts,rs,note" + ending + ending.join(rows) + ending).encode("ascii"))
    loaded = _load(path, monkeypatch, stream=stream)
    rep = loaded.report["files"][0]
    assert rep["rejected"] == {"quote not closed on its line": {"count": 2, "first_lines": [k + 2, k + 9]}}
    assert rep["lines_read"] == N
    ts = loaded.imports[0].channel("ts")
    kept = [r.split(",") for i, r in enumerate(rows) if i not in (k, k + 7)]
    np.testing.assert_array_equal(ts.t, [float(f[0]) for f in kept])
    np.testing.assert_array_equal(ts.heading, [float(f[1]) for f in kept])
    assert rep["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


def test_well_formed_quotes_keep_the_fast_parse(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rows = [r.replace("logger note", '"logger, ""note""') + '"' for r in _rows(50_000)]
    rows[10] = rows[10].replace('"logger', '"the 12"" logger')  # a doubled quote in a quoted field
    rows[20] = rows[20].split(",")[0] + ',10.5,10.6,5" screen'  # a quote inside an unquoted field is text
    path = tmp_path / "quoted.csv"
    path.write_bytes(("t,ts,rs,note\n" + "\n".join(rows) + "\n").encode("ascii"))
    for stream in (True, False):
        loaded = _load(path, monkeypatch, stream=stream)
        assert loaded.report["files"][0]["rejected"] == {}
        assert loaded.imports[0].details["parser"] == "fast"
        assert loaded.imports[0].channel("ts").heading[20] == 10.5


def test_a_quote_left_open_in_utf16_text_is_rejected_too(tmp_path: Path) -> None:
    """Excel's "Unicode text" export: UTF-16 with a BOM, tab-separated."""
    from heading_gui.io.delimited import read_delimited

    lines = [f"{i * 0.1:.1f}\t{100 + i * 0.001:.3f}\t{100.05 + i * 0.001:.3f}\tnote {i}" for i in range(3000)]
    lines[1500] = lines[1500].replace("note", '"note')
    path = tmp_path / "unicode.txt"
    path.write_bytes(("t\tts\trs\tnote\r\n" + "\r\n".join(lines) + "\r\n").encode("utf-16"))
    imp = read_delimited(path)
    assert imp.rejected.as_dict() == {"quote not closed on its line": {"count": 1, "first_lines": [1502]}}
    assert imp.channel("ts").count == 2999
