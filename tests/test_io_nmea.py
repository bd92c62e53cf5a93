"""NMEA 0183 reader: checksums, sentence types, time sources, odd bytes, and the fast path.

Expected values are computed here independently: checksums with functools.reduce over ord(),
times with datetime, headings by hand.
"""

from __future__ import annotations

import functools
import random
import re
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from heading_gui.io.model import HeadingImportError
from heading_gui.io.nmea import parse_nmea_bytes, read_nmea

UTC = UTC


def cs(body: str) -> str:
    return f"{functools.reduce(lambda acc, ch: acc ^ ord(ch), body, 0):02X}"


def s(body: str, *, lower: bool = False, bad: bool = False) -> str:
    c = cs(body)
    if bad:
        c = f"{(int(c, 16) ^ 0x5A):02X}"
    return f"${body}*{c.lower() if lower else c}"


def write(
    tmp_path: Path, lines: list[str], *, name: str = "log.nmea", eol: str = "\n", bom: bool = False
) -> Path:
    p = tmp_path / name
    data = (eol.join(lines) + eol).encode("ascii")
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + data)
    return p


def iso(t: datetime) -> str:
    return t.strftime("%Y-%m-%dT%H:%M:%S.") + f"{t.microsecond // 1000:03d}Z"


T0 = datetime(2024, 5, 1, 12, 0, 0, tzinfo=UTC)


def logged(bodies: list[str], step_s: float = 0.1, t0: datetime = T0) -> list[str]:
    return [f"{iso(t0 + timedelta(seconds=i * step_s))} {s(b)}" for i, b in enumerate(bodies)]


def chan(imp, name):
    return imp.channel(name)


# --- checksums ---------------------------------------------------------------------------------


def test_checksum_upper_and_lower_hex_accepted_wrong_rejected(tmp_path: Path) -> None:
    lines = [
        f"{iso(T0)} {s('HEHDT,10.00,T')}",
        f"{iso(T0 + timedelta(seconds=1))} {s('HEHDT,11.00,T', lower=True)}",
        f"{iso(T0 + timedelta(seconds=2))} {s('HEHDT,12.00,T', bad=True)}",
        f"{iso(T0 + timedelta(seconds=3))} {s('HEHDT,13.00,T')}",
    ]
    imp = read_nmea(write(tmp_path, lines))
    ch = chan(imp, "HEHDT")
    assert ch.heading.tolist() == [10.0, 11.0, 13.0]
    assert imp.rejected.counts == {"bad checksum": 1}
    assert imp.rejected.lines["bad checksum"] == [3]
    assert imp.lines_read == 4 and imp.lines_used == 3


def test_sentences_without_checksum_accepted_when_the_file_has_none(tmp_path: Path) -> None:
    lines = [f"{iso(T0 + timedelta(seconds=i))} $HEHDT,{20 + i}.5,T" for i in range(3)]
    imp = read_nmea(write(tmp_path, lines))
    assert chan(imp, "HEHDT").heading.tolist() == [20.5, 21.5, 22.5]
    assert imp.details["checksums"]["required"] is False


def test_missing_checksum_rejected_when_most_lines_have_one(tmp_path: Path) -> None:
    lines = logged(["HEHDT,1.0,T", "HEHDT,2.0,T", "HEHDT,3.0,T"])
    lines.insert(2, f"{iso(T0 + timedelta(seconds=0.15))} $HEHDT,9")  # cut short by the logger
    imp = read_nmea(write(tmp_path, lines))
    assert chan(imp, "HEHDT").heading.tolist() == [1.0, 2.0, 3.0]
    assert imp.rejected.counts == {"missing checksum": 1}
    assert imp.rejected.lines["missing checksum"] == [3]


def test_garbled_checksum_field_is_malformed(tmp_path: Path) -> None:
    lines = logged(["HEHDT,1.0,T", "HEHDT,2.0,T"])
    lines.append(f"{iso(T0 + timedelta(seconds=5))} $HEHDT,3.0,T*G1")
    imp = read_nmea(write(tmp_path, lines))
    assert imp.rejected.counts == {"malformed sentence": 1}
    assert chan(imp, "HEHDT").count == 2


# --- heading fields ----------------------------------------------------------------------------


def test_empty_and_out_of_range_headings(tmp_path: Path) -> None:
    bodies = ["GPHDT,,T", "GPHDT,360.0,T", "GPHDT,361.0,T", "GPHDT,-1.0,T", "GPHDT,0.5,T", "GPHDT,abc,T"]
    imp = read_nmea(write(tmp_path, logged(bodies)))
    assert chan(imp, "GPHDT").heading.tolist() == [0.0, 0.5]  # 360.0 reads as 0
    assert imp.rejected.counts == {
        "empty heading field": 1,
        "heading outside [0, 360)": 2,
        "unreadable heading field": 1,
    }
    assert imp.rejected.lines["heading outside [0, 360)"] == [3, 4]


def test_ths_modes(tmp_path: Path) -> None:
    bodies = ["GNTHS,10.0,A", "GNTHS,11.0,E", "GNTHS,12.0,M", "GNTHS,13.0,S", "GNTHS,14.0,V", "GNTHS,15.0,"]
    path = write(tmp_path, logged(bodies))
    imp = read_nmea(path)
    assert chan(imp, "GNTHS").heading.tolist() == [10.0, 11.0]
    assert imp.rejected.counts == {
        "THS mode M/S not requested": 2,
        "THS mode V (invalid)": 1,
        "THS mode missing or unknown": 1,
    }
    wide = read_nmea(path, modes="AEMS")
    assert chan(wide, "GNTHS").heading.tolist() == [10.0, 11.0, 12.0, 13.0]
    assert wide.rejected.counts["THS mode V (invalid)"] == 1
    only_a = read_nmea(path, modes="A")
    assert chan(only_a, "GNTHS").heading.tolist() == [10.0]
    with pytest.raises(HeadingImportError, match="modes"):
        read_nmea(path, modes="AX")


def test_hdg_deviation_and_variation(tmp_path: Path) -> None:
    bodies = [
        "SDHDG,181.7,,,0.6,E",  # 181.7 + 0.6 = 182.3 true
        "SDHDG,181.7,1.5,W,2.0,E",  # 181.7 - 1.5 + 2.0 = 182.2
        "SDHDG,359.5,0.0,E,1.0,E",  # 360.5 -> 0.5
        "SDHDG,10.0,,,3.0,W",  # 7.0
    ]
    imp = read_nmea(write(tmp_path, logged(bodies)))
    ch = chan(imp, "SDHDG")
    assert ch.reference == "true"
    assert ch.heading == pytest.approx([182.3, 182.2, 0.5, 7.0], abs=1e-9)


def test_hdg_without_variation_is_magnetic(tmp_path: Path) -> None:
    bodies = ["HCHDG,100.0,2.0,E,,", "HCHDG,100.0,2.0,W,,", "HCHDG,100.0,,,,"]
    imp = read_nmea(write(tmp_path, logged(bodies)))
    ch = chan(imp, "HCHDG")
    assert ch.reference == "magnetic"
    assert ch.heading == pytest.approx([102.0, 98.0, 100.0])


def test_hdm_is_magnetic(tmp_path: Path) -> None:
    imp = read_nmea(write(tmp_path, logged(["IIHDM,45.5,M", "IIHDM,46.5,M"])))
    ch = chan(imp, "IIHDM")
    assert ch.reference == "magnetic" and ch.heading.tolist() == [45.5, 46.5]


def test_pashr_psxn_psat_fields(tmp_path: Path) -> None:
    bodies = [
        "PASHR,120000.000,010.51,T,+00.39,-00.79,-00.84,0.151,0.075,0.555,1,0",
        "PSXN,23,0.05,-0.20,89.40,0.01",  # roll, pitch, heading, heave
        "PSXN,20,0,0,0,0",  # quality message: not a heading
        "PSAT,HPR,120000.20,274.11,-1.20,0.50,N",  # time, heading, pitch, roll, type
        "PSAT,GBS,1,2,3",  # other Hemisphere message
    ]
    imp = read_nmea(write(tmp_path, logged(bodies)))
    assert [c.name for c in imp.channels] == ["PASHR", "PSATHPR", "PSXN23"]
    assert chan(imp, "PASHR").heading.tolist() == [10.51]
    assert chan(imp, "PSXN23").heading.tolist() == [89.40]
    assert chan(imp, "PSATHPR").heading.tolist() == [274.11]
    assert imp.rejected.total() == 0


def test_pashr_and_psat_use_their_own_time_field_without_logger(tmp_path: Path) -> None:
    lines = [
        s("GPZDA,115959.00,01,05,2024,00,00"),
        s("PASHR,120000.040,010.00,T,+00.00,+00.00,+00.00,0.1,0.1,0.1,1,0"),
        s("PASHR,120000.080,010.50,T,+00.00,+00.00,+00.00,0.1,0.1,0.1,1,0"),
        s("PSAT,HPR,120001.25,20.00,0.0,0.0,N"),
    ]
    imp = read_nmea(write(tmp_path, lines))
    t_expect = datetime(2024, 5, 1, 12, 0, 0, 40000, tzinfo=UTC).timestamp()
    assert chan(imp, "PASHR").t.tolist() == pytest.approx([t_expect, t_expect + 0.04], abs=1e-6)
    assert chan(imp, "PSATHPR").t[0] == pytest.approx(
        datetime(2024, 5, 1, 12, 0, 1, 250000, tzinfo=UTC).timestamp()
    )
    assert chan(imp, "PASHR").time_kind == "epoch"


# --- logger timestamps -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("stamp", "expected"),
    [
        ("2024-05-01T12:00:00.123Z", datetime(2024, 5, 1, 12, 0, 0, 123000, tzinfo=UTC)),
        ("2024-05-01 12:00:00.123", datetime(2024, 5, 1, 12, 0, 0, 123000, tzinfo=UTC)),
        ("2024-05-01T14:00:00.5+02:00", datetime(2024, 5, 1, 12, 0, 0, 500000, tzinfo=UTC)),
        ("2024-05-01T07:30:00-0430", datetime(2024, 5, 1, 12, 0, 0, tzinfo=UTC)),
        ("2024-02-29T23:59:59.999999Z", datetime(2024, 2, 29, 23, 59, 59, 999999, tzinfo=UTC)),
    ],
)
@pytest.mark.parametrize("sep", [" ", "\t", ",", ";"])
def test_iso_logger_timestamps(tmp_path: Path, stamp: str, expected: datetime, sep: str) -> None:
    lines = [f"{stamp}{sep}{s('HEHDT,123.40,T')}"]
    imp = read_nmea(write(tmp_path, lines))
    ch = chan(imp, "HEHDT")
    assert ch.time_kind == "epoch"
    assert ch.t[0] == pytest.approx(expected.timestamp(), abs=1e-6)


def test_epoch_logger_timestamps(tmp_path: Path) -> None:
    lines = [f"1714564800.123 {s('HEHDT,1.0,T')}", f"1714564800.223,{s('HEHDT,2.0,T')}"]
    imp = read_nmea(write(tmp_path, lines))
    assert chan(imp, "HEHDT").t.tolist() == pytest.approx([1714564800.123, 1714564800.223], abs=1e-6)
    assert datetime.fromtimestamp(1714564800, tz=UTC) == datetime(2024, 5, 1, 12, tzinfo=UTC)


def test_invalid_logger_timestamp_is_counted(tmp_path: Path) -> None:
    lines = logged(["HEHDT,1.0,T", "HEHDT,2.0,T", "HEHDT,3.0,T"])
    lines.append(f"2024-02-30T12:00:00.000Z {s('HEHDT,4.0,T')}")  # no 30 February
    lines.append(s("HEHDT,5.0,T"))  # no timestamp at all
    imp = read_nmea(write(tmp_path, lines))
    assert chan(imp, "HEHDT").heading.tolist() == [1.0, 2.0, 3.0]
    assert imp.rejected.counts == {"unreadable logger timestamp": 1, "no logger timestamp": 1}


def test_out_of_order_sorted_and_duplicates_dropped(tmp_path: Path) -> None:
    lines = [
        f"{iso(T0 + timedelta(seconds=2))} {s('HEHDT,2.0,T')}",
        f"{iso(T0)} {s('HEHDT,0.0,T')}",
        f"{iso(T0 + timedelta(seconds=1))} {s('HEHDT,1.0,T')}",
        f"{iso(T0 + timedelta(seconds=1))} {s('HEHDT,1.5,T')}",
    ]
    imp = read_nmea(write(tmp_path, lines))
    ch = chan(imp, "HEHDT")
    assert ch.heading.tolist() == [0.0, 1.0, 2.0]
    assert np.all(np.diff(ch.t) > 0)
    assert imp.details["channels"]["HEHDT"]["out_of_order"] == 1
    assert imp.details["channels"]["HEHDT"]["duplicates_dropped"] == 1
    assert imp.rejected.counts == {"duplicate time stamp": 1}
    assert imp.rejected.lines["duplicate time stamp"] == [4]


# --- time from the stream ----------------------------------------------------------------------


def test_zda_time_and_spreading_between_marks(tmp_path: Path) -> None:
    lines = [s("HEHDT,99.0,T")]  # before any time: dropped
    for sec in range(3):
        lines.append(s(f"GPZDA,1200{sec:02d}.00,01,05,2024,00,00"))
        lines += [s(f"HEHDT,{sec * 25 + k}.0,T") for k in range(25)]  # 25 Hz between 1 Hz marks
    imp = read_nmea(write(tmp_path, lines))
    ch = chan(imp, "HEHDT")
    base = datetime(2024, 5, 1, 12, 0, 0, tzinfo=UTC).timestamp()
    expected = base + np.arange(75) / 25.0  # the last second continues at the same spacing
    assert ch.time_kind == "epoch"
    assert ch.t == pytest.approx(expected, abs=1e-6)
    assert ch.heading.tolist() == [float(x) for x in range(75)]
    assert imp.rejected.counts == {"no time available yet": 1}
    assert "spread" in imp.details and "HEHDT" in imp.details["spread"]


def test_gga_only_is_relative_with_midnight_rollover(tmp_path: Path) -> None:
    lines = []
    for i, hhmmss in enumerate(["235958.00", "235959.00", "000000.00", "000001.00"]):
        lines.append(s(f"GPGGA,{hhmmss},5310.8,N,00525.7,E,1,08,1.0,2.0,M,,M,,"))
        lines.append(s(f"HEHDT,{i}.0,T"))
    imp = read_nmea(write(tmp_path, lines))
    ch = chan(imp, "HEHDT")
    assert ch.time_kind == "relative"
    assert ch.t.tolist() == [86398.0, 86399.0, 86400.0, 86401.0]


def test_gga_combined_with_last_rmc_date(tmp_path: Path) -> None:
    lines = [
        s("GPRMC,235959.00,A,5310.8,N,00525.7,E,0.0,0.0,010524,,,A"),
        s("HEHDT,1.0,T"),
        s("GPGGA,000000.50,5310.8,N,00525.7,E,1,08,1.0,2.0,M,,M,,"),  # after midnight, no new date yet
        s("HEHDT,2.0,T"),
    ]
    imp = read_nmea(write(tmp_path, lines))
    ch = chan(imp, "HEHDT")
    t1 = datetime(2024, 5, 1, 23, 59, 59, tzinfo=UTC).timestamp()
    t2 = datetime(2024, 5, 2, 0, 0, 0, 500000, tzinfo=UTC).timestamp()
    assert ch.time_kind == "epoch"
    assert ch.t.tolist() == pytest.approx([t1, t2])


def test_two_digit_zda_year(tmp_path: Path) -> None:
    lines = [s("GPZDA,195719,16,04,14,-02,00"), s("SDHDG,181.7,,,0.6,E")]
    imp = read_nmea(write(tmp_path, lines))
    assert chan(imp, "SDHDG").t[0] == datetime(2014, 4, 16, 19, 57, 19, tzinfo=UTC).timestamp()


def test_no_time_at_all_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(HeadingImportError, match="no logger timestamps"):
        read_nmea(write(tmp_path, [s("HEHDT,1.0,T"), s("HEHDT,2.0,T")]))


# --- bytes, line endings, errors ---------------------------------------------------------------


def test_crlf_bom_comments_and_invalid_bytes(tmp_path: Path) -> None:
    lines = ["# logger v1.0", *logged(["HEHDT,1.0,T", "HEHDT,2.0,T"])]
    p = write(tmp_path, lines, eol="\r\n", bom=True)
    p.write_bytes(p.read_bytes() + b"\xff\xfe\x80garbage\r\n$HE\xffDT,3.0,T*00\r\n")
    imp = read_nmea(p)
    assert chan(imp, "HEHDT").heading.tolist() == [1.0, 2.0]
    assert imp.details["line_endings"] == "CRLF"
    assert imp.details["bom"] == "UTF-8"
    assert imp.rejected.counts == {"comment": 1, "not NMEA": 1, "malformed sentence": 1}
    assert not any("comment" in w for w in imp.warnings)


def test_no_heading_sentences(tmp_path: Path) -> None:
    lines = [s("GPGGA,120000.00,5310.8,N,00525.7,E,1,08,1.0,2.0,M,,M,,")] * 12 + [
        s("GPVTG,0.0,T,,M,0.0,N,0.0,K,A")
    ]
    with pytest.raises(
        HeadingImportError, match=r"no heading sentences found \(sentences seen: GPGGA 12, GPVTG 1\)"
    ):
        read_nmea(write(tmp_path, lines))


def test_all_checksums_wrong(tmp_path: Path) -> None:
    lines = [f"{iso(T0 + timedelta(seconds=i))} {s(f'HEHDT,{i}.0,T', bad=True)}" for i in range(5)]
    with pytest.raises(HeadingImportError, match="wrong checksum"):
        read_nmea(write(tmp_path, lines))


def test_binary_garbage(tmp_path: Path) -> None:
    p = tmp_path / "garbage.bin"
    rng = random.Random(3)
    p.write_bytes(bytes(rng.randrange(256) for _ in range(20000)).replace(b"$", b"").replace(b"!", b""))
    with pytest.raises(HeadingImportError, match="binary data"):
        read_nmea(p)


def test_input_file_is_not_modified(tmp_path: Path) -> None:
    p = write(tmp_path, logged(["HEHDT,1.0,T", "HEHDT,2.0,T"]))
    before, mtime = p.read_bytes(), p.stat().st_mtime_ns
    read_nmea(p)
    assert p.read_bytes() == before and p.stat().st_mtime_ns == mtime


# --- the fast path agrees with the general one -------------------------------------------------


def _mixed_log(n: int, seed: int) -> bytes:
    """A long log with templates to find (many lines of one shape) and random damage."""
    rng = random.Random(seed)
    out = []
    t = T0
    for _ in range(n):
        t += timedelta(milliseconds=rng.choice([50, 50, 50, 100, 0]))
        h = rng.uniform(0, 360)
        kind = rng.random()
        if kind < 0.35:
            body = f"HEHDT,{h:.2f},T"
        elif kind < 0.6:
            body = f"GPHDT,{h:.2f},T"
        elif kind < 0.7:
            body = f"GNTHS,{h:.2f},{rng.choice('AAAEMSV')}"
        elif kind < 0.78:
            body = f"SDHDG,{h:.1f},{rng.choice(['', '1.5'])},{rng.choice(['E', 'W'])},0.6,E"
        elif kind < 0.84:
            body = f"PSXN,23,0.05,-0.20,{h:.2f},0.01"
        elif kind < 0.9:
            body = f"GPGGA,{t:%H%M%S}.00,5310.8,N,00525.7,E,1,08,1.0,2.0,M,,M,,"
        else:
            body = f"HEHDT,{rng.choice(['', '361.0', '-2.0', '1e2', '12.3.4'])},T"
        line = f"{iso(t)} {s(body, lower=rng.random() < 0.2, bad=rng.random() < 0.03)}"
        r = rng.random()
        if r < 0.01:
            line = line[: rng.randrange(5, len(line))]  # cut
        elif r < 0.02:
            line = "# comment " + line
        elif r < 0.03:
            line = line.replace("Z ", "Q ")  # odd timestamp
        out.append(line)
    return ("\r\n".join(out) + "\r\n").encode()


@pytest.mark.parametrize("seed", [1, 2])
def test_fast_path_equals_general_path(seed: int) -> None:
    data = _mixed_log(3000, seed)
    fast = parse_nmea_bytes(data, "mixed.log")
    slow = parse_nmea_bytes(data, "mixed.log", _force_generic=True)
    assert fast.details["template_lines"] > 1500  # the fast path really ran
    assert slow.details["template_lines"] == 0
    assert [c.name for c in fast.channels] == [c.name for c in slow.channels]
    for a, b in zip(fast.channels, slow.channels, strict=True):
        assert np.array_equal(a.t, b.t), a.name
        assert np.array_equal(a.heading, b.heading), a.name
        assert a.reference == b.reference
    assert fast.rejected.as_dict() == slow.rejected.as_dict()
    assert fast.lines_used == slow.lines_used


def test_fast_path_values_match_the_text() -> None:
    data = _mixed_log(2000, 7)
    imp = parse_nmea_bytes(data, "mixed.log")
    # recompute HEHDT independently, line by line, with the same acceptance rules
    want = {}
    for raw in data.decode().splitlines():
        if " $HEHDT," not in raw or raw.startswith("#"):
            continue
        stamp, sentence = raw.split(" ", 1)
        if not stamp.endswith("Z") or "*" not in sentence:
            continue
        body, c = sentence[1:].rsplit("*", 1)
        if len(c) != 2 or int(c, 16) != int(cs(body), 16):
            continue
        field = body.split(",")[1]
        if not re.fullmatch(r"[+-]?(\d+\.?\d*|\.\d+)", field):  # NMEA decimals: no exponent
            continue
        h = float(field)
        if not 0 <= h <= 360:
            continue
        t = datetime.fromisoformat(stamp).timestamp()
        want.setdefault(t, h % 360.0)
    ch = imp.channel("HEHDT")
    assert ch.t.tolist() == pytest.approx(sorted(want), abs=1e-6)
    assert ch.heading.tolist() == [want[k] for k in sorted(want)]
