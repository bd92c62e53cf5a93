"""load_run: formats, several files, roles, report and alignment dictionaries, hashes."""

from __future__ import annotations

import functools
import hashlib
import json
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from heading_gui.io.loader import describe_files, sha256_file, sniff_format
from heading_gui.io.model import HeadingImportError
from heading_gui.io.pairing import load_run

UTC = UTC
T0 = datetime(2024, 5, 1, 12, 0, 0, tzinfo=UTC)
LAG = 0.3  # the TS (gyro) lags the RS


def cs(body: str) -> str:
    return f"{functools.reduce(lambda a, c: a ^ ord(c), body, 0):02X}"


def stamp(t: float) -> str:
    d = T0 + timedelta(seconds=t)
    return d.strftime("%Y-%m-%dT%H:%M:%S.") + f"{d.microsecond // 1000:03d}Z"


def truth(t: np.ndarray) -> np.ndarray:
    return np.mod(355.0 + 40.0 * np.sin(2 * np.pi * t / 90.0) + 3.0 * np.sin(2 * np.pi * t / 11.0), 360.0)


def nmea_lines(talker: str, t: np.ndarray, lag: float = 0.0, seed: int = 0) -> list[tuple[float, str]]:
    rng = np.random.default_rng(seed)
    h = np.mod(truth(t - lag) + rng.normal(0, 0.03, t.size), 360.0)
    out = []
    for ti, hi in zip(t.tolist(), h.tolist(), strict=True):
        body = f"{talker},{hi:.2f},T"
        out.append((ti, f"{stamp(ti)} ${body}*{cs(body)}"))
    return out


def write(path: Path, rows: list[tuple[float, str]]) -> Path:
    rows = sorted(rows)
    path.write_text("".join(line + "\r\n" for _, line in rows), encoding="ascii")
    return path


DURATION = 300.0
T_RS = np.round(np.arange(0, DURATION, 0.1), 3)
T_TS = np.round(np.arange(0, DURATION, 0.2) + 0.05, 3)  # 5 Hz gyro, interleaved with the 10 Hz RS


@pytest.fixture
def interleaved(tmp_path: Path) -> Path:
    rows = nmea_lines("HEHDT", T_TS, lag=LAG, seed=1) + nmea_lines("GPHDT", T_RS, seed=2)
    return write(tmp_path / "trial.log", rows)


def test_interleaved_single_file(interleaved: Path) -> None:
    loaded = load_run([interleaved])
    run, rep, al = loaded.run, loaded.report, loaded.alignment
    assert run.name == "trial"
    assert rep["ts"] == {"channel": "HEHDT", "guessed": True, "how": rep["ts"]["how"]}
    assert rep["rs"]["channel"] == "GPHDT" and rep["rs"]["guessed"] is True
    assert any("guessed" in w for w in rep["warnings"])
    # the slower sensor (the 5 Hz TS) gives the epochs; the first TS sample precedes no RS sample? no:
    # RS starts at 0.0, TS at 0.05, so every TS epoch is bracketed
    assert al["epochs"] == "ts"
    assert run.t.size == T_TS.size
    assert run.t[0] == 0.0
    assert run.t_epoch0 == pytest.approx((T0 + timedelta(seconds=0.05)).timestamp(), abs=1e-6)
    assert np.diff(run.t) == pytest.approx(np.full(run.t.size - 1, 0.2), abs=1e-6)
    assert al["lag_s"] == pytest.approx(LAG, abs=0.02) and al["lag_applied"] is False
    assert al["std_at_lag"] < al["std_at_zero"]
    assert al["max_gap_s"] == pytest.approx(0.4)
    assert al["dropped"] == {"outside_span": 0, "in_gap": 0}
    # report layout
    assert rep["lines_read"] == T_TS.size + T_RS.size == rep["lines_used"]
    assert {c["name"]: c["count"] for c in rep["channels"]} == {"HEHDT": T_TS.size, "GPHDT": T_RS.size}
    assert rep["files"][0]["format"] == "nmea"
    assert rep["files"][0]["sha256"] == hashlib.sha256(interleaved.read_bytes()).hexdigest()
    assert rep["lag"]["lag_s"] == al["lag_s"]
    assert rep["gaps"] == [] and rep["rejected"] == {}
    json.dumps(rep)
    json.dumps(al)
    # provenance for the analysis
    assert run.source["files"] == [{"path": str(interleaved), "sha256": sha256_file(interleaved)}]
    assert run.source["alignment"] is al and run.source["import"] is rep


def test_ts_and_rs_are_headings_of_the_right_sensor(interleaved: Path) -> None:
    loaded = load_run([interleaved], ts="HEHDT", rs="GPHDT")
    t_abs = loaded.run.t + loaded.run.t_epoch0 - T0.timestamp()
    assert loaded.report["ts"]["guessed"] is False
    err_ts = np.abs(((loaded.run.ts - truth(t_abs - LAG)) + 180) % 360 - 180)
    assert err_ts.max() < 0.2
    err_rs = np.abs(((loaded.run.rs - truth(t_abs)) + 180) % 360 - 180)
    assert err_rs.max() < 0.2


def test_applying_the_lag(interleaved: Path) -> None:
    plain = load_run([interleaved])
    shifted = load_run([interleaved], align_lag=True)
    assert shifted.alignment["lag_applied"] is True
    d0 = np.std(((plain.run.ts - plain.run.rs) + 180) % 360 - 180)
    d1 = np.std(((shifted.run.ts - shifted.run.rs) + 180) % 360 - 180)
    assert d1 < 0.3 * d0
    assert d1 == pytest.approx(shifted.alignment["std_at_lag"], rel=0.1)


def test_one_file_per_sensor(tmp_path: Path) -> None:
    gyro = write(tmp_path / "gyro.log", nmea_lines("HEHDT", T_TS, lag=LAG, seed=1))
    ins = write(tmp_path / "ins.log", nmea_lines("INHDT", T_RS, seed=2))
    loaded = load_run([gyro, ins])
    assert loaded.report["ts"]["channel"] == "HEHDT" and loaded.report["rs"]["channel"] == "INHDT"
    assert [f["path"] for f in loaded.run.source["files"]] == [str(gyro), str(ins)]
    assert loaded.alignment["lag_s"] == pytest.approx(LAG, abs=0.02)
    assert len(loaded.imports) == 2


def test_log_split_by_the_logger(tmp_path: Path, interleaved: Path) -> None:
    lines = interleaved.read_text().splitlines(keepends=True)
    cut = len(lines) // 2 + 7
    a, b = tmp_path / "part1.log", tmp_path / "part2.log"
    a.write_text("".join(lines[:cut]))
    b.write_text("".join(lines[cut - 3 :]))  # the logger repeated 3 lines at the join
    whole = load_run([interleaved])
    split = load_run([b, a], name="split")
    assert split.run.name == "split"
    assert np.array_equal(split.run.t, whole.run.t)
    assert np.array_equal(split.run.ts, whole.run.ts) and np.array_equal(split.run.rs, whole.run.rs)
    counts = {c["name"]: (c["count"], sorted(c["files"])) for c in split.report["channels"]}
    assert counts["HEHDT"] == (T_TS.size, ["part1.log", "part2.log"])
    assert any("repeated at the joins" in w for w in split.report["warnings"])


def test_same_talker_in_two_files_at_the_same_time_kept_apart(tmp_path: Path) -> None:
    g1 = write(tmp_path / "gyro1.log", nmea_lines("HEHDT", T_TS, lag=LAG, seed=1))
    g2 = write(tmp_path / "gyro2.log", nmea_lines("HEHDT", T_RS, seed=2))
    with pytest.raises(HeadingImportError, match="cannot tell the TS from the RS"):
        load_run([g1, g2])
    loaded = load_run([g1, g2], ts="gyro1:HEHDT", rs="gyro2:HEHDT")
    assert loaded.alignment["lag_s"] == pytest.approx(LAG, abs=0.02)


def test_ambiguous_channels_error_lists_them(tmp_path: Path) -> None:
    rows = nmea_lines("HEHDT", T_TS, seed=1) + nmea_lines("GPHDT", T_RS, seed=2)
    rows += nmea_lines("INHDT", T_RS + 0.02, seed=3)
    p = write(tmp_path / "three.log", rows)
    with pytest.raises(HeadingImportError) as err:
        load_run([p])
    msg = str(err.value)
    for name, n in (("HEHDT", T_TS.size), ("GPHDT", T_RS.size), ("INHDT", T_RS.size)):
        assert f"{name} ({n} sentences)" in msg
    loaded = load_run([p], ts="HEHDT", rs="INHDT")
    assert loaded.report["rs"]["channel"] == "INHDT"
    one = load_run([p], ts="hehdt")  # case-insensitive; the RS is the most likely of the rest
    assert one.report["rs"]["channel"] == "INHDT" and one.report["rs"]["guessed"] is True
    with pytest.raises(HeadingImportError, match="no channel or column named 'XXHDT'"):
        load_run([p], ts="XXHDT", rs="GPHDT")


def test_only_one_heading_source(tmp_path: Path) -> None:
    p = write(tmp_path / "one.log", nmea_lines("HEHDT", T_TS[:12], seed=1))
    with pytest.raises(
        HeadingImportError, match=r"only one heading source \(HEHDT, 12 sentences\); need the TS and the RS"
    ):
        load_run([p])


def test_too_few_aligned_samples(tmp_path: Path) -> None:
    rows = nmea_lines("HEHDT", np.array([0.0, 0.2, 0.4]), seed=1) + nmea_lines(
        "GPHDT", np.array([100.0, 100.1, 100.2, 100.3])
    )
    p = write(tmp_path / "apart.log", rows)
    with pytest.raises(HeadingImportError, match="aligned samples"):
        load_run([p])


def test_csv_through_the_delimited_reader(tmp_path: Path) -> None:
    t = np.arange(0, 60, 0.5)
    p = tmp_path / "trial.csv"
    with open(p, "w", encoding="utf-8") as fh:
        fh.write("time,gyro,ref\n")
        for ti in t:
            fh.write(f"{ti:.1f},{(100 + 0.5 * ti + 0.2) % 360:.3f},{(100 + 0.5 * ti) % 360:.3f}\n")
    assert sniff_format(p) == "delimited"
    loaded = load_run([p])
    assert loaded.report["ts"]["channel"] == "gyro" and loaded.report["rs"]["channel"] == "ref"
    assert loaded.report["files"][0]["format"] == "delimited"
    assert (
        loaded.alignment["epochs"] == "ts" and loaded.run.t.size == t.size
    )  # one time column: no interpolation
    assert loaded.run.t_epoch0 is None
    assert np.allclose(((loaded.run.ts - loaded.run.rs) + 180) % 360 - 180, 0.2, atol=1e-9)
    assert loaded.report["files"][0]["sha256"] == hashlib.sha256(p.read_bytes()).hexdigest()


def test_sniffing(tmp_path: Path, interleaved: Path) -> None:
    assert sniff_format(interleaved) == "nmea"
    gpsd = tmp_path / "gpsd.log"
    gpsd.write_text("# a comment\n# another\n$GPHDT,1.0,T*00\n$GPHDT,2.0,T*00\n")
    assert sniff_format(gpsd) == "nmea"
    csv = tmp_path / "x.txt"
    csv.write_text("t;gyro;ref\n0;1;2\n1;2;3\n")
    assert sniff_format(csv) == "delimited"
    assert sniff_format(tmp_path / "book.xlsx", b"") == "excel"


def test_describe_files_previews_without_alignment(tmp_path: Path, interleaved: Path) -> None:
    imports = describe_files([interleaved], ts="ignored", epochs="rs", align_lag=True)
    assert len(imports) == 1 and imports[0].format == "nmea"
    assert sorted(c.name for c in imports[0].channels) == ["GPHDT", "HEHDT"]


def test_sha256_file_matches_hashlib(interleaved: Path) -> None:
    assert sha256_file(interleaved) == hashlib.sha256(interleaved.read_bytes()).hexdigest()


def test_missing_file_is_a_heading_import_error(tmp_path: Path) -> None:
    with pytest.raises(HeadingImportError, match="file not found"):
        load_run([tmp_path / "nope.log"])
    with pytest.raises(HeadingImportError, match="no input file"):
        load_run([])
