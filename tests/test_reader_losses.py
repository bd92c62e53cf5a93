"""What a reader loses is never hidden (issue 22, items 4 and 5): a rejected row never costs the
valid row at its time, line ends may change inside an NMEA log, an encoding that changes inside a
delimited file is an error at its line, and one reason dropping more than 1 % of a file's lines
says how many of how many. The files are written here; the expected values come from the rows
written, not from the readers."""

from __future__ import annotations

import functools
from datetime import UTC, datetime, timedelta
from pathlib import Path

from heading_gui.io.delimited import read_delimited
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
