"""NMEA 0183 reader: checksums, sentence types, time sources, odd bytes, and the fast path.

Expected values are computed here independently: checksums with functools.reduce over ord(),
times with datetime, headings by hand.
"""

from __future__ import annotations

import bisect
import functools
import random
import re
import warnings
from dataclasses import dataclass, field
from datetime import UTC, date, datetime, timedelta
from datetime import time as dt_time
from decimal import Decimal
from pathlib import Path

import numpy as np
import pynmea2
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pynmea2.nmea_utils import timestamp as nmea_timestamp
from pynmea2.types.proprietary.ash import ASHRATT
from pynmea2.types.proprietary.sxn import SXN23

from heading_gui.io.loader import describe_files
from heading_gui.io.model import FileImport, HeadingImportError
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


# --- pynmea2 as a second, independent parser ---------------------------------------------------
#
# pynmea2 checks each sentence (checksum with check=True, address, fields); the rules the README
# states on top of that ("Importing runs") are applied here in plain Python, sentence by sentence:
# a channel is a (talker, sentence) pair, an empty / unreadable / out-of-range heading drops the
# sentence, THS keeps modes A and E, HDG adds deviation and variation (true when the variation is
# given, otherwise magnetic), time is the logger's when lines carry it, otherwise the last
# ZDA/RMC/GGA mark (PASHR and PSAT,HPR: their own time of day on that mark's date).
#
# Where pynmea2 does less than the app, the reference does it itself and says so:
# * pynmea2 has no THS class: parse() raises SentenceTypeError, but only after it has checked the
#   checksum, so the fields are split here;
# * $PSAT,HPR comes back as a bare ProprietarySentence: its heading is msg.data[3];
# * pynmea2 converts fields with Decimal()/float(), which also take "1e2", "NaN", "Infinity" and
#   "1_0", and returns the raw string when that fails; NMEA decimals have none of these, so the
#   reference reads the field text with NMEA_DECIMAL and range-checks it itself;
# * pynmea2 upper-cases the address ("$hehdt" is an HDT to it); NMEA 0183 addresses are upper-case;
# * pynmea2 reads a ZDA year "14" as the year 14; the app reads two-digit years as 19xx/20xx.

NMEA_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)")
ADDRESS = re.compile(r"\$[A-Z0-9]{2,}[,*]")
REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason=f"real NMEA logs not found at {REAL}")


@dataclass
class RefSample:
    line: int
    channel: str
    sentence: str  # HDT, HDM, THS, HDG, PASHR, PSXN, PSAT
    heading: float  # HDG: sensor + deviation + variation (when given), wrapped
    ref: str
    own: dt_time | None = None  # PASHR / PSAT,HPR time of day
    magnetic: float | None = None  # HDG: sensor + deviation
    has_var: bool = False
    logger: float | None = None


@dataclass
class RefMark:
    line: int
    tod: dt_time
    day: date | None


@dataclass
class RefChannel:
    heading: list[float] = field(default_factory=list)
    t: list[float | None] = field(default_factory=list)  # None: spread between marks (see below)
    mark: list[float] = field(default_factory=list)  # the time mark a sentence follows
    next_mark: list[float | None] = field(default_factory=list)
    refs: set[str] = field(default_factory=set)
    sentence: str = ""

    @property
    def reference(self) -> str:
        return next(iter(self.refs)) if len(self.refs) == 1 else "unknown"


def _ref_decimal(text: str) -> Decimal | None:
    # more than 15 digits is past a float's precision: the app calls such a field unreadable
    # (an 82-character sentence has no use for them)
    if not NMEA_DECIMAL.fullmatch(text) or sum(c.isdigit() for c in text) > 15:
        return None
    return Decimal(text)


def _ref_heading(text: str) -> Decimal | None:
    d = _ref_decimal(text)
    return d if d is not None and 0 <= d <= 360 else None


def _ref_correction(value: str, flag: str) -> tuple[Decimal, bool] | None:
    """HDG deviation / variation: (signed value, given), or None when malformed."""
    if value == "":
        return Decimal(0), False
    d = _ref_decimal(value)
    if d is None or d < 0 or flag not in ("E", "W"):
        return None
    return (d if flag == "E" else -d), True


def _wrap(d: Decimal) -> float:
    return float(d % 360) if d >= 0 else float(d % 360 + 360) % 360.0


def _ref_sentence(line: int, sentence: str, modes: str) -> RefSample | RefMark | None:
    try:
        msg = pynmea2.parse(sentence, check=True)
    except pynmea2.SentenceTypeError:
        body = sentence.strip()[1:].split("*")[0].split(",")
        if len(body) >= 3 and len(body[0]) == 5 and body[0][2:] == "THS":
            h = _ref_heading(body[1])
            if h is None or len(body[2]) != 1 or body[2] not in modes or body[2] == "V":
                return None
            return RefSample(line, body[0], "THS", _wrap(h), "true")
        return None
    except pynmea2.ParseError:  # ChecksumError is one: bad, missing or garbled checksums
        return None
    if not ADDRESS.match(sentence.strip()):
        return None  # pynmea2 upper-cases the address; NMEA 0183 has only upper-case ones
    if isinstance(msg, pynmea2.ZDA | pynmea2.RMC | pynmea2.GGA):
        if not isinstance(msg.timestamp, dt_time):
            return None
        day = None
        if isinstance(msg, pynmea2.RMC) and isinstance(msg.datestamp, date):
            day = msg.datestamp
        elif isinstance(msg, pynmea2.ZDA) and None not in (msg.day, msg.month, msg.year):
            year = msg.year + (2000 if msg.year < 80 else 1900 if msg.year < 100 else 0)
            day = date(year, msg.month, msg.day)
        return RefMark(line, msg.timestamp, day)
    if isinstance(msg, pynmea2.HDT | pynmea2.HDM):
        h = _ref_heading(msg.data[0])
        if h is None:
            return None
        assert msg.heading == h  # pynmea2's own conversion of the same field
        kind = type(msg).__name__
        return RefSample(line, msg.talker + kind, kind, _wrap(h), "true" if kind == "HDT" else "magnetic")
    if isinstance(msg, pynmea2.HDG):
        h = _ref_heading(msg.data[0])
        fields = [*msg.data, "", "", "", "", ""]
        dev = _ref_correction(fields[1], fields[2])
        var = _ref_correction(fields[3], fields[4])
        if h is None or dev is None or var is None:
            return None
        return RefSample(
            line,
            msg.talker + "HDG",
            "HDG",
            _wrap(h + dev[0] + var[0]),
            "true" if var[1] else "magnetic",
            magnetic=_wrap(h + dev[0]),
            has_var=var[1],
        )
    if isinstance(msg, ASHRATT):
        h = _ref_heading(msg.data[2])
        if h is None:
            return None
        assert msg.true_heading == float(h)
        ref = "true" if msg.is_true_heading == "T" else "unknown"
        return RefSample(line, "PASHR", "PASHR", _wrap(h), ref, own=msg.timestamp)
    if isinstance(msg, SXN23):
        h = _ref_heading(msg.data[4])
        return None if h is None else RefSample(line, "PSXN23", "PSXN", _wrap(h), "true")
    if type(msg) is pynmea2.ProprietarySentence and msg.manufacturer == "SAT" and msg.data[1:2] == ["HPR"]:
        h = _ref_heading(msg.data[3])
        own = nmea_timestamp(msg.data[2]) if re.fullmatch(r"\d{6}(\.\d+)?", msg.data[2]) else None
        return None if h is None else RefSample(line, "PSATHPR", "PSAT", _wrap(h), "true", own=own)
    return None


def _ref_hdg_channels(samples: list[RefSample]) -> list[RefSample]:
    """One HDG channel is true (variation given) or magnetic, by majority (ties: true)."""
    out = []
    by_channel: dict[str, list[RefSample]] = {}
    for smp in samples:
        by_channel.setdefault(smp.channel, []).append(smp)
    for chan_samples in by_channel.values():
        if chan_samples[0].sentence != "HDG":
            out += chan_samples
            continue
        n_var = sum(smp.has_var for smp in chan_samples)
        if 2 * n_var >= len(chan_samples):
            out += [smp for smp in chan_samples if smp.has_var]
        else:
            for smp in chan_samples:
                assert smp.magnetic is not None
                smp.heading, smp.ref = smp.magnetic, "magnetic"
            out += chan_samples
    return sorted(out, key=lambda smp: smp.line)


def pynmea2_reference(lines: list[str], *, modes: str = "AE", logger: bool = False) -> dict[str, RefChannel]:
    """Heading channels of a log by pynmea2 and the README's rules, line by line.

    ``logger``: every line starts with an ISO 8601 logger timestamp and a blank. Without one,
    a sentence's time is that of the last time mark before it; the first sentence of a channel
    after each mark has exactly the mark's time, the others (spread evenly by the app) are only
    known to lie between that mark and the next: their ``t`` is None.
    """
    samples: list[RefSample] = []
    marks: list[tuple[int, datetime]] = []
    first_day: date | None = None
    day: date | None = None
    pending: list[RefMark] = []
    for i, raw in enumerate(lines):
        stamp = None
        if logger:
            prefix, _, raw = raw.partition(" ")
            stamp = datetime.fromisoformat(prefix).timestamp()
        item = _ref_sentence(i, raw, modes)
        if isinstance(item, RefMark):
            pending.append(item)
            if item.day is not None:
                day = item.day
                first_day = first_day or day
            if day is not None:
                marks += [(m.line, datetime.combine(day, m.tod)) for m in pending]
                pending = []
        elif item is not None:
            item.logger = stamp
            samples.append(item)
    if pending and first_day is not None:  # marks before the first date: on the first date
        marks += [(m.line, datetime.combine(first_day, m.tod)) for m in pending]
    marks.sort()
    samples = _ref_hdg_channels(samples)
    channels: dict[str, RefChannel] = {}
    last_in_run: dict[tuple[str, datetime], int] = {}
    mark_lines = [ln for ln, _ in marks]
    for smp in samples:
        ch = channels.setdefault(smp.channel, RefChannel(sentence=smp.sentence))
        if logger:
            t: float | None = smp.logger
            assert t is not None
            mark_t, nxt = t, None
        else:
            k = bisect.bisect_right(mark_lines, smp.line) - 1
            mark = marks[max(k, 0)][1] if marks else None
            if mark is None or (k < 0 and smp.own is None):
                continue  # no time available yet
            if smp.own is not None:  # its own time of day, on the date of the mark
                own = datetime.combine(mark.date(), smp.own)
                own += timedelta(days=round((mark - own) / timedelta(days=1)))
                t, mark_t, nxt = own.timestamp(), own.timestamp(), None
            else:
                run = (smp.channel, mark)
                t = mark.timestamp() if run not in last_in_run else None
                last_in_run[run] = smp.line
                later = [m for _, m in marks[k + 1 :] if m != mark]
                mark_t, nxt = mark.timestamp(), (later[0].timestamp() if later else None)
        if t is not None and t in ch.t:
            continue  # a repeated time stamp in one channel: the first sentence is kept
        ch.heading.append(smp.heading)
        ch.t.append(t)
        ch.mark.append(mark_t)
        ch.next_mark.append(nxt)
        ch.refs.add(smp.ref)
    return {name: ch for name, ch in channels.items() if ch.heading}


def assert_same_as_reference(imp: FileImport, ref: dict[str, RefChannel]) -> None:
    assert sorted(c.name for c in imp.channels) == sorted(ref)
    for name, rc in ref.items():
        ch = imp.channel(name)
        assert ch.count == len(rc.heading), name
        assert ch.reference == rc.reference, name
        if rc.sentence == "HDG":  # a sum of three decimals: equal to the float's precision
            assert ch.heading.tolist() == pytest.approx(rc.heading, rel=0, abs=1e-9), name
        else:
            assert ch.heading.tolist() == rc.heading, name
        exact = [k for k, t in enumerate(rc.t) if t is not None]
        assert ch.t[exact].tolist() == [rc.t[k] for k in exact], name
        # spread sentences: after their mark, before the next one
        assert np.all(ch.t >= np.array(rc.mark)), name
        nxt = np.array([np.inf if x is None else x for x in rc.next_mark])
        assert np.all(ch.t < nxt), name


# The app compared with the reference: the real logs ------------------------------------------

REAL_LOGS = {  # file -> heading sentences the README counts (a check that the reference sees them)
    "hemi.log": {"GPHDT": 4},
    "rst39.log": {"PASHR": 100, "GPHDT": 4},
    "saab-r4.log": {"HEHDT": 12},
    "skytraq-PX1172RH_DS.log": {"GNTHS": 9, "GNHDT": 9},
    "gofree-merrimac.log": {"SDHDG": 1375},
    "plaka_first300.log": {},  # empty heading fields only
}


def _lines(data: bytes) -> list[str]:
    return data.decode("latin-1").split("\n")  # the app's line numbering: one line per LF


@needs_real
@pytest.mark.parametrize("name", sorted(REAL_LOGS))
def test_real_logs_agree_with_pynmea2(name: str) -> None:
    data = (REAL / name).read_bytes()
    ref = pynmea2_reference(_lines(data))
    assert {k: len(v.heading) for k, v in ref.items()} == REAL_LOGS[name]
    if not ref:
        with pytest.raises(HeadingImportError, match="no usable heading"):
            describe_files([REAL / name])
        return
    (imp,) = describe_files([REAL / name])  # through the loader, as the app reads it
    assert imp.format == "nmea"
    assert_same_as_reference(imp, ref)
    assert_same_as_reference(parse_nmea_bytes(data, name, _force_generic=True), ref)
    # the README's channel semantics, seen on the real data
    if "SDHDG" in ref:
        assert imp.channel("SDHDG").reference == "true"  # magnetic 181.7 + variation 0.6 E
        assert imp.channel("SDHDG").heading[0] == pytest.approx(182.3, abs=1e-9)
    if "PASHR" in ref:
        assert all(t is not None for t in ref["PASHR"].t)  # its own time field, all exact


# The app compared with the reference: generated logs -----------------------------------------

_ODD_HEADINGS = ["", "", "360.0", "360", "0.0", "-0.0", "360.5", "-0.5", "1e2", "NaN", "12.3.4", "+45.0",
                 ".5", "5.", "1_0", "Infinity", "0x10", "12,5"]  # fmt: skip


def _gen_heading(rng: random.Random) -> str:
    r = rng.random()
    h = rng.uniform(0.0, 360.0)
    if r < 0.5:
        return f"{h:.2f}"
    if r < 0.65:
        return f"{h:06.2f}"  # leading zeros, as many devices write
    if r < 0.75:
        return f"{h:.1f}"
    if r < 0.8:
        return f"{h:.3f}"
    if r < 0.85:
        return str(int(h))
    return rng.choice(_ODD_HEADINGS)


def _gen_correction(rng: random.Random, given: float) -> str:
    if rng.random() >= given:
        return ","
    r = rng.random()
    if r < 0.03:
        return rng.choice(["-1.0,E", "2.0,", "1.5,X", "abc,W"])  # malformed: the sentence is dropped
    return f"{rng.uniform(0, 25):.1f},{rng.choice('EW')}"


def _gen_body(rng: random.Random, t: datetime) -> str:
    kind = rng.choices(
        ["HDT", "HDM", "THS", "HDG", "PASHR", "PSXN", "PSAT", "other"], weights=[5, 2, 3, 3, 2, 2, 2, 2]
    )[0]
    h = _gen_heading(rng)
    if kind == "HDT":
        return f"{rng.choice(['HE', 'GP', 'IN', 'GN'])}HDT,{h},T"
    if kind == "HDM":
        return f"{rng.choice(['HC', 'II'])}HDM,{h},M"
    if kind == "THS":
        mode = rng.choice(["A", "A", "A", "E", "E", "M", "S", "V", "", "a"])
        return f"{rng.choice(['GN', 'IN'])}THS,{h},{mode}"
    if kind == "HDG":
        # SDHDG nearly always gives the variation (a true channel), HCHDG nearly never (magnetic)
        talker = rng.choice(["SD", "HC"])
        var = _gen_correction(rng, 0.95 if talker == "SD" else 0.05)
        return f"{talker}HDG,{h},{_gen_correction(rng, 0.5)},{var}"
    tod = f"{t:%H%M%S}.{t.microsecond // 1000:03d}"
    if kind == "PASHR":
        if rng.random() < 0.1:
            return "PASHR,LTN,12"  # another Ashtech message under the same address
        true = rng.choice(["T", "T", "T", ""])
        # the time field stays hhmmss.sss: pynmea2 only takes that for the attitude message
        return f"PASHR,{tod},{h},{true},+00.39,-00.79,-00.84,0.151,0.075,0.555,1,0"
    if kind == "PSXN":
        return rng.choice([f"PSXN,23,0.05,-0.20,{h},0.01"] * 4 + ["PSXN,20,0,0,0,0"])
    if kind == "PSAT":
        return rng.choice([f"PSAT,HPR,{tod[:-1]},{h},-1.20,0.50,N"] * 4 + ["PSAT,GBS,1,2,3"])
    return rng.choice([f"GPGGA,{tod},5310.8,N,00525.7,E,1,08,1.0,2.0,M,,M,,", "GPVTG,0.0,T,,M,0.0,N,0.0,K,A"])


def _gen_log(rng: random.Random, n: int, *, missing: bool = True) -> list[str]:
    """n logged lines; checksums upper- or lower-case hex, sometimes wrong, cut or garbled."""
    out = []
    t = T0
    for _ in range(n):
        t += timedelta(milliseconds=rng.choice([0, 10, 50, 50, 100, 100, 200]))
        body = _gen_body(rng, t)
        r = rng.random()
        if r < 0.2:
            sentence = s(body, lower=True)
        elif r < 0.25:
            sentence = s(body, bad=True)
        elif r < 0.26:
            sentence = f"${body}*G{cs(body)[1]}"
        elif r < 0.28 and missing:
            sentence = f"${body}"
        else:
            sentence = s(body)
        out.append(f"{iso(t)} {sentence}")
    return out


def _check_generated(lines: list[str]) -> dict[str, RefChannel]:
    data = ("\r\n".join(lines) + "\r\n").encode("ascii")
    ref = pynmea2_reference(lines, logger=True)
    for generic in (False, True):
        if not ref:
            with pytest.raises(HeadingImportError):
                parse_nmea_bytes(data, "gen.log", _force_generic=generic)
            continue
        imp = parse_nmea_bytes(data, "gen.log", _force_generic=generic)
        assert_same_as_reference(imp, ref)
    return ref


@pytest.mark.parametrize("seed", [11, 12])
def test_generated_log_agrees_with_pynmea2(seed: int) -> None:
    lines = _gen_log(random.Random(seed), 4000)
    ref = _check_generated(lines)
    # every supported heading sentence had valid samples
    assert {c.sentence for c in ref.values()} == {"HDT", "HDM", "THS", "HDG", "PASHR", "PSXN", "PSAT"}
    assert {"HEHDT", "GPHDT", "INHDT", "GNHDT", "SDHDG", "HCHDG"} <= set(ref)
    assert ref["SDHDG"].reference == "true" and ref["HCHDG"].reference == "magnetic"
    imp = parse_nmea_bytes(("\r\n".join(lines) + "\r\n").encode(), "gen.log")
    assert imp.details["template_lines"] > 1000  # the fast path was compared too
    assert imp.rejected.counts["bad checksum"] > 100 and imp.rejected.counts["missing checksum"] > 20


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.randoms(use_true_random=False), st.integers(1, 40))
def test_generated_sentences_agree_with_pynmea2(rng: random.Random, n: int) -> None:
    # no checksum-less lines here: in a short log they can be the majority, and then the app
    # (rightly, for a logger that strips checksums) stops requiring them, unlike check=True
    _check_generated(_gen_log(rng, n, missing=False))


# Where the two parsers part ways on purpose ---------------------------------------------------


def _app_headings(body: str, start: str = "$") -> dict[str, list[float]]:
    line = f"{iso(T0)} {start}{body}*{cs(body)}\n"
    try:
        imp = parse_nmea_bytes(line.encode(), "one.log")
    except HeadingImportError:
        return {}
    return {c.name: c.heading.tolist() for c in imp.channels}


@pytest.mark.parametrize(
    ("body", "pynmea2_value"),
    [
        ("HEHDT, 10.0,T", Decimal("10.0")),  # Decimal() strips blanks
        ("HEHDT,1e2,T", Decimal("100")),  # and takes exponents,
        ("HEHDT,NaN,T", None),  # NaN,
        ("HEHDT,1_0,T", Decimal("10")),  # and digit separators
        ("HEHDT,361.0,T", Decimal("361.0")),  # no range check
        ("HEHDT,10.500000000000000001,T", Decimal("10.500000000000000001")),  # past float precision
        ("hehdt,10.0,T", Decimal("10.0")),  # the address is upper-cased before the type lookup
    ],
)
def test_pynmea2_is_more_lenient_than_nmea(body: str, pynmea2_value: Decimal | None) -> None:
    """Fields NMEA 0183 does not allow: pynmea2 reads them, the app drops the sentence."""
    msg = pynmea2.parse(f"${body}*{cs(body)}", check=True)
    if pynmea2_value is None:
        assert msg.heading.is_nan()
    else:
        assert msg.heading == pynmea2_value
    assert _app_headings(body) == {}
    assert pynmea2_reference([f"{iso(T0)} ${body}*{cs(body)}"], logger=True) == {}


def test_app_is_more_lenient_than_pynmea2() -> None:
    """Sentences pynmea2 refuses and the app reads; each is still unambiguous."""
    body = "HEHDT,10.0,T"
    with pytest.raises(pynmea2.ParseError):  # pynmea2 knows only '$' as a start delimiter
        pynmea2.parse(f"!{body}*{cs(body)}", check=True)
    assert _app_headings(body, "!") == {"HEHDT": [10.0]}
    # an attitude message whose time has no fraction: pynmea2 wants hhmmss.ss(s) to recognise it
    body = "PASHR,120000,10.0,T,+0.1,-0.2,0.0,0.1,0.1,0.1,1,0"
    assert type(pynmea2.parse(f"${body}*{cs(body)}", check=True)) is not ASHRATT
    assert _app_headings(body) == {"PASHR": [10.0]}


# Defects found by the comparison (fixed in heading_gui/io/nmea.py) ----------------------------


def test_pashr_with_an_empty_time_field_does_not_sink_the_file() -> None:
    # The template path takes the regular lines; the odd one went alone through the general
    # path, where an empty time field left a zero-width block and blk[:, 0] raised: the whole
    # file was refused as "cannot read as NMEA 0183: index 0 is out of bounds".
    rest = "T,+0.1,-0.2,0.0,0.1,0.1,0.1,1,0"
    bodies = [f"PASHR,{120000 + i // 10}.{i % 10}00,{10 + i * 0.01:06.2f},{rest}" for i in range(300)]
    bodies[150] = f"PASHR,,011.50,{rest}"
    lines = logged(bodies)
    imp = parse_nmea_bytes(("\n".join(lines) + "\n").encode(), "pashr.log")
    assert imp.details["template_lines"] >= 299
    ch = imp.channel("PASHR")
    assert ch.count == 300 and ch.heading[150] == 11.5  # with its logger time (the README's rule)
    assert ch.t[150] == (T0 + timedelta(seconds=15)).timestamp()
    # pynmea2 leaves such a line unrecognised (a bare ASH), so the reference does not count it
    assert len(pynmea2_reference(lines, logger=True)["PASHR"].heading) == 299


def test_only_other_messages_under_heading_addresses() -> None:
    # $PSXN,20 / $PASHR,LTN / $PSAT,GBS carry no heading; the message was "no usable heading:
    #  heading sentences, all dropped ()"
    lines = logged(["PSXN,20,0,0,0,0", "PASHR,LTN,12", "PSAT,GBS,1,2,3", "GPVTG,0.0,T,,M,0.0,N,0.0,K,A"])
    with pytest.raises(HeadingImportError) as err:
        parse_nmea_bytes(("\n".join(lines) + "\n").encode(), "other.log")
    assert str(err.value) == (
        "other.log: no heading sentences found (sentences seen: GPVTG 1, PASHR 1, PSAT 1, PSXN 1)"
    )


def test_unreadable_long_field_gives_no_numpy_warning() -> None:
    # 15 digits followed by stray bytes: the digits' integer overflowed int64 and numpy warned
    # "invalid value encountered in cast" on the user's console
    lines = logged(["HEHDT,123456789012345xxxxxxxx,T", "HEHDT,10.0,T"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        imp = parse_nmea_bytes(("\n".join(lines) + "\n").encode(), "long.log")
    assert imp.channel("HEHDT").heading.tolist() == [10.0]
    assert imp.rejected.counts == {"unreadable heading field": 1}


def test_reference_of_a_channel_is_that_of_the_samples_kept() -> None:
    # Found by the property test: a repeated time stamp whose dropped repeat has no T flag made the
    # kept channel's reference "unknown", though every sample kept is a true heading.
    lines = _gen_log(random.Random(162), 5, missing=False)
    assert sum("$PASHR" in ln for ln in lines) == 3 and any(",99.017,," in ln for ln in lines)
    ref = _check_generated(lines)
    assert ref["PASHR"].reference == "true"
