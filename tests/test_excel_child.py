"""The workbook reader process (heading_gui.io.excel_child): the columns it returns are those of a
read in the app's own process, and whatever happens to it (a crash, an abort, its memory or time
limit, a result that is not one) is a HeadingImportError naming the file, after which the next read
works. Tests make the reader misbehave through HEADING_GUI_TEST_CHILD."""

from __future__ import annotations

import datetime as dt
import io
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from heading_gui.io import excel_child
from heading_gui.io.excel import read_excel
from heading_gui.io.excel_child import MEMORY_ENV, SECONDS_ENV, TEST_ENV, ReaderLimits, default_limits
from heading_gui.io.model import FileImport, HeadingImportError

posix = pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_AS: POSIX")
linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the watchdog reads /proc here")


def _rows(n: int = 200) -> list[list[object]]:
    return [["t", "ts", "rs"]] + [
        [i * 0.5, round(100.0 + 0.01 * i, 6), round(100.5 + 0.01 * i, 6)] for i in range(n)
    ]


def _xlsx_bytes(rows: list[list[object]], sheets: dict[str, list[list[object]]] | None = None) -> bytes:
    import openpyxl

    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = "Run"
    for r in rows:
        ws.append(r)
    for name, more in (sheets or {}).items():
        other = wb.create_sheet(name)
        for r in more:
            other.append(r)
    buf = io.BytesIO()
    wb.save(buf)
    return buf.getvalue()


def _write(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def _same(a: FileImport, b: FileImport, *, same_file: bool = True) -> None:
    ra, rb = a.report(), b.report()
    if not same_file:
        ra.pop("file")
        rb.pop("file")
    assert ra == rb
    assert [c.name for c in a.channels] == [c.name for c in b.channels]
    for x, y in zip(a.channels, b.channels, strict=True):
        assert x.t.dtype == y.t.dtype == np.float64
        assert np.array_equal(x.t, y.t) and np.array_equal(x.heading, y.heading)
        assert (x.time_kind, x.reference) == (y.time_kind, y.reference)
        assert not y.t.flags.writeable and not y.heading.flags.writeable


# -- the same columns -------------------------------------------------------------------------


def test_columns_equal_an_in_process_read(tmp_path: Path) -> None:
    rows = _rows(300)
    rows[10][1] = "x"  # a text in a heading column: one row rejected
    rows[20][2] = 400.0  # out of range
    rows[30][0] = None  # no time
    dates = [["time", "gyro", "ref"]] + [
        [dt.datetime(2024, 5, 1, 12, 0, 0) + dt.timedelta(seconds=0.25 * i), 10.0 + i % 7, 10.2 + i % 7]
        for i in range(120)
    ]
    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(rows, {"Dates": dates}))
    for kwargs in ({}, {"sheet": "Dates"}, {"sheet": 1, "columns": ["gyro", "ref"]}, {"time": "t"}):
        here = read_excel(path, in_process=True, **kwargs)
        there = read_excel(path, **kwargs)
        _same(here, there)
    # ... and those columns are the ones written: sheet rows 11 (ts), 21 (rs) and 31 (time) lost
    # a value, data rows 9, 19 and 29.
    fi = read_excel(path)
    assert fi.rejected.total() == 3
    assert fi.channel("ts").heading.tolist() == [
        round(100.0 + 0.01 * i, 6) for i in range(300) if i not in (9, 29)
    ]
    assert fi.channel("rs").heading.tolist() == [
        round(100.5 + 0.01 * i, 6) for i in range(300) if i not in (19, 29)
    ]
    assert fi.channel("rs").t.tolist() == [0.5 * i for i in range(300) if i not in (19, 29)]
    # one time array for both channels, as in the app's own process, when no row is dropped
    clean = read_excel(_write(tmp_path / "clean.xlsx", _xlsx_bytes(_rows(50))))
    assert clean.channels[0].t is clean.channels[1].t


def test_a_reader_error_comes_back_as_it_is(tmp_path: Path) -> None:
    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(_rows(20)))
    for kwargs in ({"sheet": "nope"}, {"columns": ["nope"]}):
        with pytest.raises(HeadingImportError) as here:
            read_excel(path, in_process=True, **kwargs)
        with pytest.raises(HeadingImportError) as there:
            read_excel(path, **kwargs)
        assert str(there.value) == str(here.value) and there.value.file == "run.xlsx"
        assert there.value.line == here.value.line


def test_the_reader_process_of_windows_reads_the_same(tmp_path: Path, monkeypatch) -> None:
    """Where nothing forks (Windows), each read has a process of its own, started ahead: the same
    columns, the same failures."""
    monkeypatch.setattr(excel_child, "_forks", lambda: False)
    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(_rows(100)))
    _same(read_excel(path, in_process=True), read_excel(path))
    _same(read_excel(path, in_process=True), read_excel(path))  # the spare the first read left
    monkeypatch.setenv(TEST_ENV, "abort")
    with pytest.raises(
        HeadingImportError, match=r"^run\.xlsx: its reader process stopped \(signal SIGABRT\)"
    ):
        read_excel(path)
    monkeypatch.delenv(TEST_ENV)
    assert read_excel(path).channel("ts").count == 100


# -- a reader that fails ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("hook", "words"),
    [
        ("abort", r"its reader process stopped \(signal SIGABRT\) while parsing it: a damaged workbook"),
        ("crash", r"its reader process stopped \(signal SIGSEGV\) while parsing it"),
        ("garbage", r"its reader process gave an unusable result \(result\.json: "),
        ("pickle", r"its reader process gave an unusable result \(t0\.npy: Object arrays cannot be loaded"),
    ],
)
def test_a_failing_reader_is_a_clear_error_and_the_next_read_works(
    tmp_path: Path, monkeypatch, hook: str, words: str
) -> None:
    if sys.platform == "win32" and hook == "crash":
        pytest.skip("an access violation, not SIGSEGV")
    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(_rows(20)))
    monkeypatch.setenv(TEST_ENV, hook)
    with pytest.raises(HeadingImportError, match="^run\\.xlsx: " + words):
        read_excel(path)
    monkeypatch.delenv(TEST_ENV)
    assert read_excel(path).channel("rs").heading.tolist() == [round(100.5 + 0.01 * i, 6) for i in range(20)]


@posix
def test_memory_limit(tmp_path: Path, monkeypatch) -> None:
    """The reader's own address-space limit: its MemoryError is the memory limit, named."""
    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(_rows(20)))
    monkeypatch.setenv(TEST_ENV, "memory")
    with pytest.raises(
        HeadingImportError, match=r"^run\.xlsx: parsing it needs more than the 800 MB of memory"
    ):
        read_excel(path, limits=ReaderLimits(memory_bytes=800_000_000, seconds=120))
    monkeypatch.delenv(TEST_ENV)
    assert read_excel(path, limits=ReaderLimits(memory_bytes=800_000_000)).channel("ts").count == 20


@linux
def test_memory_watchdog(tmp_path: Path, monkeypatch) -> None:
    """The parent's watchdog alone (Windows and macOS have no RLIMIT_AS that holds): the reader,
    without an address-space limit, is killed once it holds more than the limit. Had the watchdog
    failed, the reader would stop at 4 GB and wait, and the time limit would say so instead."""
    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(_rows(20)))
    monkeypatch.setenv(TEST_ENV, "memory")
    limits = ReaderLimits(memory_bytes=800_000_000, seconds=120, watchdog=True, address_space=False)
    with pytest.raises(
        HeadingImportError, match=r"^run\.xlsx: parsing it needs more than the 800 MB of memory"
    ):
        read_excel(path, limits=limits)


def test_time_limit(tmp_path: Path, monkeypatch) -> None:
    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(_rows(20)))
    monkeypatch.setenv(TEST_ENV, "hang")
    with pytest.raises(HeadingImportError, match=r"^run\.xlsx: its reader did not finish within 1\.5 s"):
        read_excel(path, limits=ReaderLimits(seconds=1.5))
    monkeypatch.delenv(TEST_ENV)
    assert read_excel(path).channel("ts").count == 20


def test_limits_from_the_environment(monkeypatch) -> None:
    monkeypatch.setenv(MEMORY_ENV, "2500")
    monkeypatch.setenv(SECONDS_ENV, "30")
    assert default_limits() == ReaderLimits(memory_bytes=2_500_000_000, seconds=30.0)
    for bad in ("lots", "nan", "-1", "50"):  # not a number, or too small to start a reader
        monkeypatch.setenv(MEMORY_ENV, bad)
        monkeypatch.setenv(SECONDS_ENV, bad if bad != "50" else "0")
        assert default_limits() == ReaderLimits()


def test_the_test_hook_needs_a_test(tmp_path: Path) -> None:
    """A user's environment cannot make the reader misbehave: outside pytest the hook is ignored."""
    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(_rows(20)))
    code = (
        "import sys; from heading_gui.io.excel import read_excel; "
        "print(read_excel(sys.argv[1]).channel('ts').count)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, **{TEST_ENV: "abort"}),
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "20", proc.stderr


# -- pictures and macros ----------------------------------------------------------------------

# The start of a cell or row tag, as the byte scan before the reader process looked for it in
# every member: found in random bytes, it made that scan refuse a valid workbook as corrupt.
_OLD_SCAN_TAG = re.compile(rb"<(?:[A-Za-z_][\w.\-]*:)?(?:c|row)(?=[\s/>])")


def _with_members(data: bytes, extra: dict[str, bytes]) -> bytes:
    src = zipfile.ZipFile(io.BytesIO(data))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info))
        for name, payload in extra.items():
            dst.writestr(name, payload, compress_type=zipfile.ZIP_STORED)
    return out.getvalue()


def test_pictures_and_macros_read_like_the_workbook_without_them(tmp_path: Path) -> None:
    """20 of 20 workbooks with a random 1 MB picture, and workbooks with a vbaProject.bin, read
    exactly like the same workbook without them (seeded: the same 20 pictures every run)."""
    base = _xlsx_bytes(_rows(200))
    plain = read_excel(_write(tmp_path / "plain" / "run.xlsx", base))
    rng = np.random.default_rng(23)
    tags = 0
    for i in range(20):
        picture = b"\x89PNG\r\n\x1a\n" + rng.bytes(1_000_000)
        tags += _OLD_SCAN_TAG.search(picture) is not None
        path = _write(
            tmp_path / f"picture{i}" / "run.xlsx", _with_members(base, {"xl/media/image1.png": picture})
        )
        _same(plain, read_excel(path), same_file=False)
    assert tags >= 5, "the pictures should hold what the old byte scan took for cells"
    for i in range(5):
        macros = b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1" + rng.bytes(200_000)
        path = _write(
            tmp_path / f"macros{i}" / "run.xlsm", _with_members(base, {"xl/vbaProject.bin": macros})
        )
        _same(plain, read_excel(path), same_file=False)


def test_the_bundle_starts_its_reader_with_the_flag_the_reader_uses() -> None:
    """The bundled executable has no -m: installer/launcher.py turns into the reader on this flag."""
    launcher = (Path(__file__).resolve().parents[1] / "installer" / "launcher.py").read_text()
    assert f'sys.argv[1:2] == ["{excel_child.FROZEN_FLAG}"]' in launcher


@posix
def test_a_reader_killed_from_outside_is_lost_and_the_next_read_works(tmp_path: Path, monkeypatch) -> None:
    """The server killed (by the system's OOM killer, say) while its child parses: an error, not a
    wait for ever; the next read starts a new reader."""
    import signal
    import threading

    path = _write(tmp_path / "run.xlsx", _xlsx_bytes(_rows(20)))
    excel_child.wait_for_reader()
    server = excel_child._server
    assert server is not None
    monkeypatch.setenv(TEST_ENV, "hang")
    killer = threading.Timer(1.0, os.kill, (server.process.proc.pid, signal.SIGKILL))
    killer.start()
    with pytest.raises(
        HeadingImportError,
        match=r"^run\.xlsx: its reader process was lost while parsing it \(signal SIGKILL\)",
    ):
        read_excel(path, limits=ReaderLimits(seconds=60))
    killer.join()
    monkeypatch.delenv(TEST_ENV)
    assert read_excel(path).channel("ts").count == 20
