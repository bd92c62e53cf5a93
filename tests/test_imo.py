"""IMO A.424(XI) 4.1.2–4.1.3 (issue 27): the readings, settle point error, RMS, pass flags and
repeatability recomputed here from the files the tests write, by hand formulas."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from heading_gui.analysis import Norms, Settings, SettingsError
from heading_gui.analysis.imo import conformity_run, secant
from heading_gui.cli import main

TRIM = 600.0
LAT = 60.0
NORMS = ["--sigma-max", "0.2", "--sigma-ref-max", "0.05", "--no-risk", "--no-diagnostics"]


def _write_run(path: Path, hours: float, *, bias: float, seed: int, start: float = 359.5, drift=0.0):
    """A 1 Hz run crossing north, the TS with a bias, a drift, noise and a Schuler-like swing."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(hours * 3600), dtype=float)
    truth = start + 0.5 * np.sin(2 * np.pi * t / 3000.0)
    ts = (
        truth
        + bias
        + drift * t / 3600
        + 0.1 * np.sin(2 * np.pi * t / 5064 + seed)
        + rng.normal(0, 0.05, t.size)
    )
    rs = truth + rng.normal(0, 0.03, t.size)
    lines = ["t,ts,rs"] + [f"{a:.1f},{b % 360:.6f},{c % 360:.6f}" for a, b, c in zip(t, ts, rs, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _wrap(d: float) -> float:
    if d >= 180.0:
        d -= 360.0
    if d < -180.0:
        d += 360.0
    return d


def _expected(path: Path, trim: float, lat: float, excluded=()):
    """The readings by hand: the kept rows (after the trim, outside the excluded intervals), the one
    nearest each t0 + 1200 k by brute force (the earlier on a tie), x = ts − rs wrapped."""
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    rows = [r for r in data.tolist() if r[0] >= data[0, 0] + trim]
    rows = [r for r in rows if not any(a <= r[0] - data[0, 0] <= b for a, b in excluded)]
    t0 = rows[0][0]
    times, readings = [], []
    for k in range(10):
        target = t0 + 1200.0 * k
        best = min(rows, key=lambda r: (abs(r[0] - target), r[0]))
        times.append(best[0] - data[0, 0])
        readings.append(_wrap(best[1] - best[2]))
    spe = sum(readings) / 10
    rms = math.sqrt(sum((r - spe) ** 2 for r in readings) / 10)
    sec = 1 / math.cos(math.radians(lat))
    return {
        "times": times,
        "readings": readings,
        "spe": spe,
        "rms": rms,
        "pass": abs(spe) <= 0.75 * sec and rms < 0.25 * sec,
    }


def _run(path: Path):
    from heading_gui.analysis import Run

    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return Run(path.stem, data[:, 0], data[:, 1], data[:, 2])


def _analyze(tmp_path: Path, files, *extra: str) -> dict:
    out = tmp_path / "out.json"
    code = main(["analyze", *map(str, files), *NORMS, "--trim-start", str(TRIM), *extra, "--json", str(out)])
    assert code == 0
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def runups(tmp_path_factory):
    d = tmp_path_factory.mktemp("runups")
    return [
        _write_run(d / "a.csv", 4, bias=0.30, seed=1),
        _write_run(d / "b.csv", 3.5, bias=0.40, seed=2, start=10.0, drift=0.05),
        _write_run(d / "c.csv", 4, bias=0.10, seed=3, start=180.0),
    ]


def test_limits_at_60_degrees_are_1_5_0_5_0_5():
    assert secant(60.0) == pytest.approx(2.0, abs=1e-12)
    run = conformity_run("r", np.arange(20000.0), np.zeros(20000), np.zeros(20000), 60.0)
    assert run.applicable and run.passed
    from heading_gui.analysis.imo import conformity

    c = conformity([], 60.0)
    assert c.limit_settle_point_error == pytest.approx(1.5, abs=1e-9)
    assert c.limit_rms == pytest.approx(0.5, abs=1e-9)
    assert c.limit_repeatability == pytest.approx(0.5, abs=1e-9)


def test_readings_settle_point_error_rms_and_repeatability_match_the_hand_computation(runups, tmp_path):
    d = _analyze(tmp_path, runups, "--imo-a424", "--latitude", str(LAT), "--detrend", "poly1")
    imo = d["imo_a424"]
    assert set(imo) == {
        "standard",
        "latitude_deg",
        "sec_latitude",
        "limit_settle_point_error",
        "limit_rms",
        "limit_repeatability",
        "runs",
        "repeatability",
        "pass",
    }
    assert imo["standard"] == "IMO A.424(XI) 4.1.2–4.1.3"
    assert imo["latitude_deg"] == LAT
    assert imo["limit_settle_point_error"] == pytest.approx(1.5, abs=1e-9)
    assert imo["limit_rms"] == pytest.approx(0.5, abs=1e-9)
    assert imo["limit_repeatability"] == pytest.approx(0.5, abs=1e-9)
    spes = []
    for path, run in zip(runups, imo["runs"], strict=True):
        assert set(run) == {
            "name",
            "applicable",
            "reason",
            "reading_times_s",
            "readings",
            "settle_point_error",
            "rms",
            "pass",
        }
        exp = _expected(path, TRIM, LAT)
        assert run["applicable"] is True and run["reason"] is None
        # raw: neither the drift removal (poly1 here) nor any centring touches the readings
        np.testing.assert_allclose(run["reading_times_s"], exp["times"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(run["readings"], exp["readings"], rtol=0, atol=1e-9)
        assert run["settle_point_error"] == pytest.approx(exp["spe"], abs=1e-9)
        assert run["rms"] == pytest.approx(exp["rms"], abs=1e-9)
        assert run["pass"] is exp["pass"] is True
        spes.append(exp["spe"])
    rep = imo["repeatability"]
    assert rep["runs"] == ["a", "b", "c"]
    assert rep["range"] == pytest.approx(max(spes) - min(spes), abs=1e-9)
    # the biases 0.30, 0.40 and 0.10 (b drifts a little more): within 0.5 of each other
    assert rep["pass"] is (max(spes) - min(spes) <= 0.5) is True
    assert imo["pass"] is True
    # one TS: the same object in its sensors entry
    assert d["sensors"][0]["imo_a424"] == imo


def test_a_run_outside_the_limits_fails_and_so_does_the_trial(tmp_path):
    good = _write_run(tmp_path / "good.csv", 3.5, bias=0.2, seed=4)
    bad = _write_run(tmp_path / "bad.csv", 3.5, bias=1.6, seed=5)
    d = _analyze(tmp_path, [good, bad], "--imo-a424", "--latitude", str(LAT))
    imo = d["imo_a424"]
    exp = _expected(bad, TRIM, LAT)
    assert exp["spe"] > 1.5 and exp["pass"] is False
    assert imo["runs"][1]["settle_point_error"] == pytest.approx(exp["spe"], abs=1e-9)
    assert imo["runs"][1]["pass"] is False
    assert imo["runs"][0]["pass"] is True
    assert imo["repeatability"]["pass"] is False  # 1.4 apart
    assert imo["pass"] is False
    # the paper's verdicts are those without the option
    plain = _analyze(tmp_path, [good, bad])
    assert "imo_a424" not in plain
    assert [r["verdict"] for r in plain["runs"]] == [r["verdict"] for r in d["runs"]]


def test_a_two_hour_run_is_not_applicable_with_its_reason(tmp_path):
    short = _write_run(tmp_path / "short.csv", 2, bias=0.2, seed=6)
    long = _write_run(tmp_path / "long.csv", 4, bias=0.2, seed=7)
    imo = _analyze(tmp_path, [short, long], "--imo-a424", "--latitude", str(LAT))["imo_a424"]
    s, ok = imo["runs"]
    assert s["applicable"] is False and s["pass"] is None
    assert s["reason"].startswith("needs 3 h after the trim")
    assert "6600 s" in s["reason"]  # 7200 − 600 s of trim
    assert s["readings"] == [] and s["settle_point_error"] is None
    assert ok["applicable"] is True
    assert imo["repeatability"] is None  # one applicable run-up
    assert imo["pass"] is ok["pass"] is True


def test_latitude_75_makes_every_run_not_applicable(runups, tmp_path):
    d = _analyze(tmp_path, runups, "--imo-a424", "--latitude", "75")
    assert d["imo_a424"] is None  # nothing applicable
    from heading_gui.analysis.imo import conformity
    from heading_gui.analysis.method import analyze_trial

    runs = [_run(p) for p in runups]
    s = Settings(Norms(0.2, 0.05), trim_start=TRIM, latitude=75.0, imo_a424=True)
    c = analyze_trial(runs, s).imo_a424
    assert [r.applicable for r in c.runs] == [False] * 3
    assert all("75° is beyond ±70°" in r.reason for r in c.runs)
    assert c.passed is None and c.repeatability is None
    assert conformity(analyze_trial(runs, s).runs, -70.0).runs[0].applicable  # ±70° itself holds


def test_an_excluded_interval_over_a_reading_takes_the_nearest_kept_sample(runups, tmp_path):
    from heading_gui.analysis.method import analyze_trial

    path = runups[0]
    run = _run(path)
    # the third reading would be at 600 + 2400 = 3000 s: excluded 2950–3100 s, the nearest kept is 2949 s
    excluded = ((2950.0, 3100.0),)
    from dataclasses import replace

    run = replace(run, excluded=excluded)
    s = Settings(Norms(0.2, 0.05), trim_start=TRIM, latitude=LAT, imo_a424=True)
    r = analyze_trial([run], s).imo_a424.runs[0]
    exp = _expected(path, TRIM, LAT, excluded)
    assert exp["times"][2] == 2949.0
    np.testing.assert_allclose(r.reading_times_s, exp["times"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.readings, exp["readings"], rtol=0, atol=1e-9)
    assert r.settle_point_error == pytest.approx(exp["spe"], abs=1e-9)
    # an exclusion so long that no kept sample is within 600 s of a reading: not applicable
    far = replace(run, excluded=((1800.0, 4300.0),))
    r = analyze_trial([far], s).imo_a424.runs[0]
    assert not r.applicable and "excluded interval or a gap" in r.reason


def test_every_unit_gives_the_same_readings_and_flags(runups, tmp_path):
    deg = _analyze(tmp_path, runups, "--imo-a424", "--latitude", str(LAT))["imo_a424"]
    amin = _analyze(tmp_path, runups, "--imo-a424", "--latitude", str(LAT), "--units", "arcmin")["imo_a424"]
    assert amin["limit_settle_point_error"] == pytest.approx(90.0, abs=1e-9)
    assert amin["latitude_deg"] == LAT
    for a, b in zip(deg["runs"], amin["runs"], strict=True):
        np.testing.assert_allclose(np.array(a["readings"]) * 60, b["readings"], rtol=0, atol=1e-9)
        assert b["settle_point_error"] == pytest.approx(60 * a["settle_point_error"], abs=1e-9)
        assert a["pass"] == b["pass"]
    assert amin["repeatability"]["range"] == pytest.approx(60 * deg["repeatability"]["range"], abs=1e-9)


def test_the_demo_trial_is_not_applicable_and_nothing_fails(tmp_path, capsys):
    from heading_gui.io.demo import write_demo_trial

    write_demo_trial(tmp_path)
    project = tmp_path / "demo.hgtrial"
    assert main(["analyze", str(project)]) == 0
    plain = capsys.readouterr().out
    # the latitude of the trial's metadata (59.9°) serves when the settings have none
    assert main(["analyze", str(project), "--imo-a424"]) == 0
    text = capsys.readouterr().out
    for name in ("run1", "run2", "run3", "run4"):
        assert f"  {name}: not applicable: needs 3 h after the trim" in text
    assert "IMO A.424(XI): not applicable: needs 3 h after the trim" in text  # the sentence
    assert "FAIL" not in text and "Does not conform" not in text
    assert text.startswith(plain.split("\nwarning:")[0])  # the paper's part as it was
    out = tmp_path / "d.json"
    assert main(["analyze", str(project), "--imo-a424", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["imo_a424"] is None
    assert [r["verdict"] for r in d["runs"]] == ["good", "undecided", "bad", "good"]


def test_several_sensors_have_one_object_each(tmp_path):
    rng = np.random.default_rng(9)
    t = np.arange(4 * 3600, dtype=float)
    truth = 20 + 0.3 * np.sin(t / 500)
    a = truth + 0.2 + rng.normal(0, 0.05, t.size)
    b = truth - 0.4 + rng.normal(0, 0.05, t.size)
    ref = truth + rng.normal(0, 0.03, t.size)
    path = tmp_path / "three.csv"
    rows = ["t,a,b,ref"] + [
        f"{x:.1f},{y:.6f},{z:.6f},{w:.6f}" for x, y, z, w in zip(t, a, b, ref, strict=True)
    ]
    path.write_text("\n".join(rows) + "\n")
    d = _analyze(tmp_path, [path], "--ts", "a,b", "--rs", "ref", "--imo-a424", "--latitude", str(LAT))
    assert "imo_a424" not in d
    objs = [s["imo_a424"] for s in d["sensors"]]
    assert len(objs) == 2
    spe = [o["runs"][0]["settle_point_error"] for o in objs]
    for col, got in zip((a, b), spe, strict=True):
        t0 = TRIM
        idx = [int(t0 + 1200 * k) for k in range(10)]
        # from the file as written (six decimals)
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        ci = 1 if col is a else 2
        exp = np.mean([_wrap(data[i, ci] - data[i, 3]) for i in idx])
        assert got == pytest.approx(exp, abs=1e-9)


def test_settings_need_a_latitude_and_old_projects_load_with_it_off(tmp_path):
    with pytest.raises(SettingsError, match="latitude"):
        Settings(Norms(0.1, 0.05), imo_a424=True)
    with pytest.raises(SettingsError, match="imo_a424"):
        Settings(Norms(0.1, 0.05), latitude=50.0, imo_a424="yes")
    off = Settings(Norms(0.1, 0.05), latitude=50.0)
    on = Settings(Norms(0.1, 0.05), latitude=50.0, imo_a424=True)
    d = off.to_dict()
    d.pop("imo_a424")
    # a project from before the option loads with it off, and the digest stays what it was
    assert Settings.from_dict(d) == off and not off.imo_a424
    assert Settings.from_dict(on.to_dict()) == on
    assert on.digest() != off.digest()
    import hashlib

    base = off.to_dict()
    del base["norms"]["unit"], base["effective_norms"]["unit"], base["risk_limit"], base["imo_a424"]
    blob = json.dumps(base, sort_keys=True, separators=(",", ":"))
    assert off.digest() == hashlib.sha256(blob.encode()).hexdigest()


def test_the_project_keeps_the_switch(tmp_path):
    from heading_gui.io.demo_imo import IMO_FOLDER, write_imo_trial
    from heading_gui.io.project import load_project

    files = write_imo_trial(tmp_path / IMO_FOLDER)
    assert [f.name for f in files] == ["runup1.csv", "runup2.csv", "runup3.csv"]
    assert all(f.stat().st_size < 500_000 for f in files)
    p = load_project(tmp_path / IMO_FOLDER / "imo_a424.hgtrial")
    assert p.settings.imo_a424 and p.settings.latitude == 59.9
    out = tmp_path / "imo.json"
    assert main(["analyze", str(p.path), "--json", str(out)]) == 0
    imo = json.loads(out.read_text())["imo_a424"]
    assert [r["applicable"] for r in imo["runs"]] == [True] * 3
    assert imo["pass"] is True and imo["repeatability"]["pass"] is True
    for f, r in zip(files, imo["runs"], strict=True):
        exp = _expected(f, 1800.0, 59.9)
        assert r["settle_point_error"] == pytest.approx(exp["spe"], abs=1e-9)
        assert r["rms"] == pytest.approx(exp["rms"], abs=1e-9)


def test_three_hours_at_1_hz_are_enough_and_one_sample_less_is_not():
    t = np.arange(10800.0)  # 0 … 10 799 s: three hours, the last lasting to 10 800 s
    z = np.zeros_like(t)
    full = conformity_run("full", t, z + 1.0, z, 60.0)
    assert full.applicable and full.reading_times_s[-1] == 10799.0
    assert full.settle_point_error == 1.0 and full.rms == 0.0
    short = conformity_run("short", t[:-1], z[:-1], z[:-1], 60.0)
    assert not short.applicable
    assert short.reason == (
        "needs 3 h after the trim (10 readings 20 min apart); the run has 2 h 59 min (10799 s) after it"
    )


def test_unsorted_times_give_the_same_readings_and_indices_into_the_arrays_given():
    rng = np.random.default_rng(3)
    t = np.arange(12000.0)
    ts, rs = rng.uniform(0, 360, t.size), rng.uniform(0, 360, t.size)
    order = rng.permutation(t.size)
    a = conformity_run("a", t, ts, rs, 30.0)
    b = conformity_run("b", t[order], ts[order], rs[order], 30.0)
    assert a.readings == b.readings and a.reading_times_s == b.reading_times_s
    assert [t[order][i] for i in b.indices] == list(a.reading_times_s)
    # by hand: the wrapped differences at 0, 1200, … 10 800 s
    exp = [_wrap(ts[int(1200 * k)] - rs[int(1200 * k)]) for k in range(10)]
    np.testing.assert_allclose(a.readings, exp, rtol=0, atol=1e-9)
