"""Malformed inputs: the committed corpus (tests/data/bad/) and fuzzed bytes and mutations.

Each corpus file goes through the top-level loader (heading_gui.io.loader.load_run); the fuzzers
call the delimited, Excel and NMEA readers directly. Whatever happens, only HeadingImportError may
escape, its message names the file, and the file is left exactly as it was.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import re
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from heading_gui.io.delimited import read_delimited
from heading_gui.io.excel import read_excel
from heading_gui.io.model import HeadingImportError
from heading_gui.io.nmea import parse_nmea_bytes
from heading_gui.io.pairing import LoadedRun, load_run

BAD = Path(__file__).parent / "data" / "bad"
EXPECTED: dict[str, dict[str, Any]] = json.loads((BAD / "EXPECTED.json").read_text(encoding="utf-8"))


def _load(path: Path) -> LoadedRun:
    return load_run([path])


def _rejected_total(result: LoadedRun) -> int:
    """Rejected lines in the loader's report, which must agree with the readers' own counts."""
    total = sum(int(v["count"]) for v in result.report["rejected"].values())
    assert total == sum(i.rejected.total() for i in result.imports), result.report["rejected"]
    return total


def _check_decoded(name: str, result: LoadedRun, want: dict[str, Any]) -> None:
    """A clean file decodes to exactly what was encoded: names, times and headings, value by value."""
    (imp,) = result.imports
    assert imp.rejected.total() == 0, f"{name}: {imp.rejected.as_dict()}"
    assert imp.details["encoding"] == want["encoding"], name
    assert imp.details["columns"] == want["columns"], name
    assert [c.name for c in imp.channels] == want["columns"][1:], name
    for ch in imp.channels:
        assert ch.t.tolist() == want["t"], f"{name}: times of {ch.name}"
        assert ch.heading.tolist() == want["headings"][ch.name], f"{name}: headings of {ch.name}"
    assert result.report["ts"]["channel"] == want["columns"][1], name
    assert result.report["rs"]["channel"] == want["columns"][2], name


def _fingerprint(path: Path) -> tuple[str, int]:
    return hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns


def test_corpus_is_complete() -> None:
    files = {p.name for p in BAD.iterdir() if p.is_file() and p.name != "EXPECTED.json"}
    assert files == set(EXPECTED), "EXPECTED.json and tests/data/bad/ disagree; rerun make_bad_corpus.py"
    assert len(files) >= 30
    assert all(p.stat().st_size < 100_000 for p in BAD.iterdir())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_corpus_file(name: str) -> None:
    path = BAD / name
    expect = EXPECTED[name]
    before = _fingerprint(path)
    try:
        result = _load(path)
    except HeadingImportError as exc:
        message = str(exc)
        assert path.name in message, f"message does not name the file: {message}"
        assert expect["outcome"] == "error", f"{name}: unexpected error: {message}"
        wanted = expect["contains"]
        wanted = [wanted] if isinstance(wanted, str) else wanted
        assert any(w in message for w in wanted), f"{name}: {message!r} lacks any of {wanted}"
        assert "unexpected error" not in message
    else:
        assert expect["outcome"] == "ok", f"{name}: loaded, but expected an error with {expect['contains']!r}"
        total = _rejected_total(result)
        assert total >= expect["dropped_at_least"], f"{name}: only {total} rows rejected"
        if "decoded" in expect:
            _check_decoded(name, result, expect["decoded"])
    finally:
        assert _fingerprint(path) == before, f"{name} was modified"


# ----------------------------------------------------------------------------------------------
# Fuzzing: random bytes and mutations of valid files
# ----------------------------------------------------------------------------------------------

VALID_CSV = (
    "t,ts,rs\n"
    + "".join(f"{i * 0.1:.1f},{(100 + i * 0.5) % 360:.2f},{(100.3 + i * 0.5) % 360:.2f}\n" for i in range(30))
).encode()


def _valid_xlsx() -> bytes:
    import openpyxl

    wb = openpyxl.Workbook()
    ws = wb.active
    ws.append(["t", "ts", "rs"])
    for i in range(20):
        ws.append([i * 0.1, 100 + i, 101 + i])
    buf = io.BytesIO()
    wb.save(buf)
    return buf.getvalue()


VALID_XLSX = _valid_xlsx()
_TMP = tempfile.TemporaryDirectory(prefix="heading_fuzz_")
FUZZ_DIR = Path(_TMP.name)


def _check_reader(reader: Any, data: bytes, suffix: str) -> None:
    path = FUZZ_DIR / f"fuzz{suffix}"
    path.write_bytes(data)
    try:
        reader(path)
    except HeadingImportError as exc:
        assert path.name in str(exc)
        # The readers' catch-all turns bugs into this message: a fuzz hit is still a bug.
        assert "unexpected error" not in str(exc), str(exc)


@st.composite
def mutated(draw: st.DrawFn, base: bytes) -> bytes:
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "truncate", "dup_line", "junk", "delete"]))
        if not data:
            break
        pos = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[pos] ^= draw(st.integers(1, 255))
        elif op == "truncate":
            del data[pos:]
        elif op == "dup_line":
            start = data.rfind(b"\n", 0, pos) + 1
            end = data.find(b"\n", pos)
            end = len(data) if end < 0 else end + 1
            data[start:start] = data[start:end]
        elif op == "junk":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=40))
        else:
            del data[pos : pos + draw(st.integers(1, 50))]
    return bytes(data)


def _xlsx_with_mutated_sheet(sheet_mutation: bytes) -> bytes:
    """Rebuild the valid workbook with the sheet XML replaced, so openpyxl parses broken XML."""
    src = zipfile.ZipFile(io.BytesIO(VALID_XLSX))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for item in src.infolist():
            data = sheet_mutation if item.filename == "xl/worksheets/sheet1.xml" else src.read(item)
            z.writestr(item, data)
    return out.getvalue()


SHEET_XML = zipfile.ZipFile(io.BytesIO(VALID_XLSX)).read("xl/worksheets/sheet1.xml")

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(st.binary(max_size=2000))
def test_random_bytes_delimited(data: bytes) -> None:
    _check_reader(read_delimited, data, ".csv")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=2000))
def test_random_bytes_excel(data: bytes) -> None:
    _check_reader(read_excel, data, ".xlsx")


@FUZZ
@given(mutated(VALID_CSV))
def test_mutated_csv(data: bytes) -> None:
    _check_reader(read_delimited, data, ".csv")


@FUZZ
@given(st.text(alphabet='0123456789.,;\t -:TZe+\nabc\r"', max_size=400))
def test_csv_like_text(text: str) -> None:
    _check_reader(read_delimited, ("t,ts,rs\n" + text).encode(), ".csv")


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(VALID_XLSX))
def test_mutated_xlsx_bytes(data: bytes) -> None:
    _check_reader(read_excel, data, ".xlsx")


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(SHEET_XML))
def test_mutated_xlsx_sheet_xml(xml: bytes) -> None:
    _check_reader(read_excel, _xlsx_with_mutated_sheet(xml), ".xlsx")


def _nmea(body: str, i: int) -> str:
    checksum = functools.reduce(lambda acc, ch: acc ^ ord(ch), body, 0)
    return f"2024-05-01T12:00:{i // 10:02d}.{i % 10}00Z ${body}*{checksum:02X}\r\n"


# 70 lines of each shape (64 make a template): the fast path takes them, so a mutation sends the
# odd lines through the general one next to it. Every heading sentence type, with the fields they use.
VALID_NMEA = "".join(
    _nmea(body, i)
    for i in range(70)
    for body in (
        f"HEHDT,{(100 + i * 0.5) % 360:06.2f},T",
        f"GNTHS,{(100.3 + i * 0.5) % 360:06.2f},A",
        f"SDHDG,{(90 + i * 0.1) % 360:05.1f},1.5,W,0.6,E",
        f"PASHR,1200{i // 10:02d}.{i % 10}00,{(100 + i * 0.5) % 360:06.2f},T,+0.1,-0.2,0.0,0.1,0.1,0.1,1,0",
        f"PSXN,23,0.05,-0.20,{(100 + i * 0.5) % 360:.2f},0.01",
        f"PSAT,HPR,1200{i // 10:02d}.{i % 10}0,{(100 + i * 0.5) % 360:.2f},-1.20,0.50,N",
    )
).encode()


@FUZZ
@given(mutated(VALID_NMEA))
def test_mutated_nmea(data: bytes) -> None:
    for generic in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a numpy warning on a bad field is a bug too
            try:
                parse_nmea_bytes(data, "fuzz.log", _force_generic=generic)
            except HeadingImportError as exc:
                # the file, and the line where there is one
                assert re.match(r"fuzz\.log(, line \d+)?: ", str(exc)), str(exc)
                # the reader's catch-all turns numpy errors into this message: still a bug
                assert "cannot read as NMEA 0183" not in str(exc), str(exc)
