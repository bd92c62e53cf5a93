"""The NMEA reader on real device logs from ../shared/data/real/ (see the README there).

The files are used where they are, never copied. Expected counts and values are taken from the
file text itself (grep-like, in the test) or from the README.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from heading_gui.io.model import HeadingImportError
from heading_gui.io.nmea import parse_nmea_bytes, read_nmea
from heading_gui.io.pairing import load_run

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"

pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason=f"real NMEA logs not found at {REAL}")


def text(name: str) -> list[str]:
    return (REAL / name).read_bytes().decode("latin-1").splitlines()


def sentences(name: str, address: str) -> list[list[str]]:
    """Fields of every '$ADDRESS,...' line (checksum cut off)."""
    out = []
    for ln in text(name):
        ln = ln.strip()
        if ln.startswith(f"${address},"):
            out.append(ln[1:].split("*", 1)[0].split(","))
    return out


def both_paths(name: str):
    data = (REAL / name).read_bytes()
    return parse_nmea_bytes(data, name), parse_nmea_bytes(data, name, _force_generic=True)


def test_readme_is_there() -> None:
    assert "hemi.log" in (REAL / "README.md").read_text(encoding="utf-8")


def test_hemi_mostly_empty_gphdt() -> None:
    hdt = sentences("hemi.log", "GPHDT")
    valid = [float(f[1]) for f in hdt if f[1]]
    assert len(hdt) == 215 and len(valid) == 4
    imp = read_nmea(REAL / "hemi.log")
    ch = imp.channel("GPHDT")
    assert ch.count == 4
    assert ch.heading.tolist() == valid
    assert np.all(np.abs(ch.heading - 274.1) < 0.1)
    assert imp.rejected.counts["empty heading field"] == 215 - 4
    assert imp.rejected.counts["comment"] == sum(1 for ln in text("hemi.log") if ln.startswith("#"))
    # the first ZDA fixes the date: 2018-09-07
    assert datetime.fromtimestamp(ch.t[0], tz=UTC).date().isoformat() == "2018-09-07"
    assert ch.time_kind == "epoch"


def test_rst39_pashr_and_gphdt() -> None:
    imp = read_nmea(REAL / "rst39.log")
    pashr = sentences("rst39.log", "PASHR")
    hdt = sentences("rst39.log", "GPHDT")
    assert len(pashr) == 100 and len(hdt) == 4
    p = imp.channel("PASHR")
    assert p.count == 100
    assert p.heading.tolist() == [float(f[2]) for f in pashr]
    assert p.heading[0] == pytest.approx(10.5, abs=0.05) and p.heading[-1] == pytest.approx(74.4, abs=0.05)
    # PASHR carries its own time: 25 Hz exactly
    assert np.diff(p.t) == pytest.approx(np.full(99, 0.04), abs=1e-6)
    first = pashr[0][1]  # hhmmss.sss on 19 Feb 2014 (RMC date 190214)
    t0 = datetime(2014, 2, 19, int(first[:2]), int(first[2:4]), int(first[4:6]), tzinfo=UTC)
    assert p.t[0] == pytest.approx(t0.timestamp() + float(first[6:]), abs=1e-6)
    g = imp.channel("GPHDT")
    assert g.heading.tolist() == [float(f[1]) for f in hdt]
    assert p.reference == g.reference == "true"


def test_saab_hehdt() -> None:
    imp = read_nmea(REAL / "saab-r4.log")
    hdt = sentences("saab-r4.log", "HEHDT")
    assert len(hdt) == 12
    ch = imp.channel("HEHDT")
    assert ch.count == 12
    assert ch.heading.tolist() == [float(f[1]) for f in hdt]
    assert np.all(np.abs(ch.heading - 4.0) <= 0.1)  # README: "4.0°" (the text has 4.0 and 4.1)
    assert [c.name for c in imp.channels] == ["HEHDT"]
    assert np.diff(ch.t) == pytest.approx(np.ones(11))  # 1 Hz, from the ZDA/RMC/GGA marks
    assert imp.details["sentences_seen"]["AIVDO"] == 12


def test_skytraq_ths_and_hdt() -> None:
    imp = read_nmea(REAL / "skytraq-PX1172RH_DS.log")
    ths = sentences("skytraq-PX1172RH_DS.log", "GNTHS")
    hdt = sentences("skytraq-PX1172RH_DS.log", "GNHDT")
    assert len(ths) == len(hdt) == 9
    a, b = imp.channel("GNTHS"), imp.channel("GNHDT")
    assert a.heading.tolist() == [float(f[1]) for f in ths]
    assert b.heading.tolist() == [float(f[1]) for f in hdt]
    assert np.all(np.abs(a.heading - 244.0) < 2.0)
    assert all(f[2] == "A" for f in ths)
    assert imp.rejected.counts["not NMEA"] == sum(
        1 for ln in text("skytraq-PX1172RH_DS.log") if ln.startswith("{")
    )


def test_gofree_hdg_magnetic_plus_variation() -> None:
    hdg = sentences("gofree-merrimac.log", "SDHDG")
    assert len(hdg) == 1375
    sensor, var, ew = float(hdg[0][1]), float(hdg[0][4]), hdg[0][5]
    assert (sensor, var, ew) == (181.7, 0.6, "E")
    imp = read_nmea(REAL / "gofree-merrimac.log")
    ch = imp.channel("SDHDG")
    assert ch.count == 1375
    assert ch.reference == "true"
    assert ch.heading[0] == pytest.approx(sensor + var)  # 182.3
    assert np.all(np.diff(ch.t) > 0)
    assert imp.details["line_endings"] == "CRLF"
    assert "SDHDG" in imp.details.get("spread", {})


def test_plaka_only_empty_fields_is_a_clear_error() -> None:
    n_hdt = len(sentences("plaka_first300.log", "IIHDT"))
    n_hdm = len(sentences("plaka_first300.log", "IIHDM"))
    assert n_hdt and n_hdm
    with pytest.raises(HeadingImportError) as err:
        read_nmea(REAL / "plaka_first300.log")
    msg = str(err.value)
    assert "no usable heading" in msg and "empty heading field" in msg
    assert f"IIHDT {n_hdt}" in msg and f"IIHDM {n_hdm}" in msg


@pytest.mark.parametrize(
    "name", ["hemi.log", "rst39.log", "saab-r4.log", "skytraq-PX1172RH_DS.log", "gofree-merrimac.log"]
)
def test_fast_and_general_paths_agree_on_real_logs(name: str) -> None:
    fast, slow = both_paths(name)
    assert [c.name for c in fast.channels] == [c.name for c in slow.channels]
    for a, b in zip(fast.channels, slow.channels, strict=True):
        assert np.array_equal(a.t, b.t) and np.array_equal(a.heading, b.heading)
    assert fast.rejected.as_dict() == slow.rejected.as_dict()


def test_checksums_of_real_logs_are_all_good() -> None:
    for name in ("hemi.log", "rst39.log", "gofree-merrimac.log"):
        imp = read_nmea(REAL / name)
        assert imp.details["checksums"]["bad"] == 0, name
        assert "bad checksum" not in imp.rejected.counts


def test_loader_on_rst39_guesses_roles() -> None:
    # two heading sources from one unit: PASHR (25 Hz) and GPHDT (1 Hz); neither talker is a gyro
    loaded = load_run([REAL / "rst39.log"])
    assert {loaded.report["ts"]["channel"], loaded.report["rs"]["channel"]} == {"PASHR", "GPHDT"}
    assert loaded.report["rs"]["guessed"] is True
    assert loaded.run.t.size >= 3
    assert re.fullmatch(r"[0-9a-f]{64}", loaded.run.source["files"][0]["sha256"])
