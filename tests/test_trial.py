"""The trial model (issue 12, items 1-2): project format 2 with sources, sensors and run windows;
format 1 still opens; windows select exactly t_start <= t < t_end; splitting by gaps, every N s and
steady courses; the CLI's --split and --windows."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from heading_gui.analysis.split import parse_split, split_course, split_every, split_gaps
from heading_gui.cli import main
from heading_gui.io.demo import write_demo_trial
from heading_gui.io.project import FORMAT_VERSION, Project, ProjectError, SensorEntry, load_project
from heading_gui.trial import parse_windows


def run_cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def gapped_csv(path: Path, hours: float = 3.0, rate: float = 1.0, t_first: float = 1000.0) -> np.ndarray:
    """A CSV of `hours` at `rate` with two 60 s gaps (no rows at 3600-3660 and 7200-7260 s after the
    first row); returns its time column as written."""
    rng = np.random.default_rng(5)
    rel = np.arange(0.0, hours * 3600.0, 1.0 / rate)
    rel = rel[~(((rel >= 3600) & (rel < 3660)) | ((rel >= 7200) & (rel < 7260)))]
    true = (218.0 + 0.5 * np.sin(rel / 50.0)) % 360
    ts = (true + 0.05 + rng.normal(0, 0.05, rel.size)) % 360
    rs = (true + rng.normal(0, 0.03, rel.size)) % 360
    t = rel + t_first
    with open(path, "w") as fh:
        fh.write("t,ts,rs\n")
        np.savetxt(fh, np.column_stack([t, ts, rs]), fmt=("%.3f", "%.5f", "%.5f"), delimiter=",")
    return t


@pytest.fixture(scope="module")
def three_hours(tmp_path_factory) -> tuple[Path, np.ndarray]:
    path = tmp_path_factory.mktemp("gaps") / "three_hours.csv"
    return path, gapped_csv(path)


NORMS = ["--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--no-risk", "--no-diagnostics"]


# --- splitting, by hand ------------------------------------------------------------------------


def test_split_gaps_every_and_course_by_hand():
    t = np.array([0.0, 1, 2, 3, 20, 21, 22, 50])
    assert split_gaps(t, 10) == [(0.0, 4.0), (20.0, 23.0), (50.0, 51.0)]
    assert split_gaps(t, 100) == [(0.0, 51.0)]
    assert split_every(t, 10) == [(0.0, 10.0), (20.0, 30.0), (50.0, 60.0)]
    # a window never reaches into the next run: the last sample + one period, clipped
    assert split_gaps(np.array([0.0, 2.0, 4.0, 6.0, 6.5]), 0.4) == [
        (0.0, 2.0),
        (2.0, 4.0),
        (4.0, 6.0),
        (6.0, 6.5),
        (6.5, 8.5),
    ]
    # three legs: 10° for 1000 s, a 90° turn at 1°/s, 100° then a 5° correction and 105°
    tt = np.arange(0.0, 4000.0, 0.5)
    h = np.where(tt < 1000, 10.0, np.where(tt < 1090, 10 + (tt - 1000), 100.0))
    h = h + np.where(tt > 2500, 5 * np.clip((tt - 2500) / 20, 0, 1), 0.0)
    h = h + 1.5 * np.sin(2 * np.pi * tt / 9)  # yaw: not a course change
    legs = split_course(tt, h % 360, 20.0)
    assert len(legs) == 2
    assert legs[0][0] == 0.0 and 900 < legs[0][1] < 1000  # steady until the turn (60 s smoothing)
    assert 1090 < legs[1][0] < 1200 and legs[1][1] == 4000.0  # the 5° correction is not a new course
    assert len(split_course(tt, h % 360, 2.0)) == 3  # with a 2° threshold it is
    with pytest.raises(ValueError, match="gaps=SECONDS"):
        parse_split("gap=3")
    assert parse_split("every=3600") == ("every", 3600.0)


def test_windows_text():
    assert parse_windows("0-1800,1800-3600") == [(0.0, 1800.0), (1800.0, 3600.0)]
    assert parse_windows("1e3-2e3") == [(1000.0, 2000.0)]
    (a, b), (c, d) = parse_windows(
        "2024-05-01T10:00:00Z-2024-05-01T10:30:00Z,2024-05-01T11:00/2024-05-01T12:00"
    )
    assert (b - a).total_seconds() == 1800 and (d - c).total_seconds() == 3600
    assert a.utcoffset().total_seconds() == 0 and c.utcoffset().total_seconds() == 0  # naive: UTC
    with pytest.raises(ValueError):
        parse_windows("10")


# --- CLI: the acceptance cases of the 3-hour CSV -----------------------------------------------


def test_split_gaps_gives_the_three_runs(three_hours):
    path, t = three_hours
    code, out, err = run_cli(
        ["analyze", str(path), "--ts", "ts", "--rs", "rs", "--split", "gaps=10", "--json", "-", *NORMS]
    )
    assert code == 0, err
    d = json.loads(out)
    rel = t - t[0]
    expected = [
        int(np.count_nonzero(rel < 3600)),
        int(np.count_nonzero((rel >= 3660) & (rel < 7200))),
        int(np.count_nonzero(rel >= 7260)),
    ]
    assert expected == [3600, 3540, 3540]
    assert [r["n"] for r in d["runs"]] == expected
    assert [r["name"] for r in d["runs"]] == ["three_hours.1", "three_hours.2", "three_hours.3"]
    assert [r["window"]["t_start"] for r in d["runs"]] == [0.0, 3660.0, 7260.0]
    assert [r["window"]["t_end"] for r in d["runs"]] == [3600.0, 7200.0, 10800.0]
    assert {r["sensor"] for r in d["runs"]} == {"ts"}
    assert d["worst"]["verdict"] == d["verdict"] and len(d["sensors"]) == 1
    assert d["sensors"][0]["name"] == "ts" and d["sensors"][0]["worst"] == d["worst"]


def test_windows_select_exactly_their_samples(three_hours, tmp_path):
    path, t = three_hours
    code, out, err = run_cli(
        [
            "analyze",
            str(path),
            "--ts",
            "ts",
            "--rs",
            "rs",
            "--windows",
            "0-1800,1800-3600",
            "--json",
            "-",
            *NORMS,
        ]
    )
    assert code == 0, err
    d = json.loads(out)
    rel = t - t[0]
    assert (
        [r["n"] for r in d["runs"]]
        == [
            int(np.count_nonzero((rel >= 0) & (rel < 1800))),
            int(np.count_nonzero((rel >= 1800) & (rel < 3600))),
        ]
        == [1800, 1800]
    )
    assert [r["window"] for r in d["runs"]] == [
        {"t_start": 0.0, "t_end": 1800.0},
        {"t_start": 1800.0, "t_end": 3600.0},
    ]
    # the same samples as a CSV holding just those rows: the same mean and variance
    import pandas as pd

    df = pd.read_csv(path)
    part = df[(df.t - df.t[0] >= 1800) & (df.t - df.t[0] < 3600)]
    (tmp_path / "part.csv").write_text(part.to_csv(index=False))
    code, out2, err = run_cli(["analyze", str(tmp_path / "part.csv"), "--json", "-", *NORMS])
    assert code == 0, err
    whole = json.loads(out2)["runs"][0]
    assert d["runs"][1]["mean"] == pytest.approx(whole["mean"], rel=1e-12)
    assert d["runs"][1]["variance"] == pytest.approx(whole["variance"], rel=1e-12)
    # a window outside the data is a clear error
    code, _, err = run_cli(
        ["analyze", str(path), "--ts", "ts", "--rs", "rs", "--windows", "20000-30000", *NORMS]
    )
    assert code == 2 and "holds no samples" in err and err.count("\n") == 1


def test_split_every_and_an_unknown_split(three_hours):
    path, _ = three_hours
    code, out, err = run_cli(
        ["analyze", str(path), "--ts", "ts", "--rs", "rs", "--split", "every=3600", "--json", "-", *NORMS]
    )
    assert code == 0, err
    assert [r["n"] for r in json.loads(out)["runs"]] == [3600, 3540, 3540]
    code, _, err = run_cli(["analyze", str(path), "--ts", "ts", "--rs", "rs", "--split", "hours=1", *NORMS])
    assert code == 2 and "--split" in err and "gaps=SECONDS" in err


# --- project format 2, and format 1 still opens -----------------------------------------------


@pytest.fixture
def demo(tmp_path) -> Path:
    write_demo_trial(tmp_path / "demo")
    return tmp_path / "demo"


def test_version_1_projects_open_each_run_over_its_whole_files(demo):
    d2 = json.loads((demo / "demo.hgtrial").read_text())
    assert d2["format_version"] == FORMAT_VERSION == 2
    sources = {s["name"]: s for s in d2["sources"]}
    v1 = {
        "format_version": 1,
        "software": d2["software"],
        "meta": d2["meta"],
        "settings": d2["settings"],
        "runs": [
            {
                "name": r["name"],
                "files": sources[r["source"]]["files"],
                "sha256": sources[r["source"]]["sha256"],
                "options": sources[r["source"]]["options"],
                "excluded": r["excluded"],
                "include": r["include"],
                "left_out_reason": r["left_out_reason"],
            }
            for r in d2["runs"]
        ],
    }
    old = demo / "old.hgtrial"
    old.write_text(json.dumps(v1))
    p = load_project(old)
    assert [r.name for r in p.runs] == ["run1", "run2", "run3", "run4"]
    assert all(r.window is None and r.sensor is None for r in p.runs) and p.sensors == []
    code, out_old, err = run_cli(["analyze", str(old), "--json", "-"])
    assert code == 0, err
    code, out_new, err = run_cli(["analyze", str(demo / "demo.hgtrial"), "--json", "-"])
    assert code == 0, err
    a, b = json.loads(out_old), json.loads(out_new)
    assert [r["variance"] for r in a["runs"]] == [r["variance"] for r in b["runs"]]
    assert a["worst"] == b["worst"]
    # a version-1 file keeps version 1's keys: a "sources" list there is an unknown key
    v1["sources"] = []
    old.write_text(json.dumps(v1))
    with pytest.raises(ProjectError, match="unknown keys: sources"):
        load_project(old)
    # saved again, it is version 2 with one source per run
    v1.pop("sources")
    old.write_text(json.dumps(v1))
    p = load_project(old)
    p.save()
    d = json.loads(old.read_text())
    assert d["format_version"] == 2 and [s["name"] for s in d["sources"]] == ["run1", "run2", "run3", "run4"]


def test_windows_and_sensors_round_trip_and_cut_exactly(tmp_path, three_hours):
    path, t = three_hours
    p = Project(
        path=tmp_path / "t.hgtrial",
        sensors=[SensorEntry("gyro", "TS", "ts", serial="G-1"), SensorEntry("ref", "RS", "rs")],
    )
    a = p.add_run("first half hour", [path], options={"time": "t"})
    a.window, a.sensor = (0.0, 1800.0), "gyro"
    b = p.add_run("after the gap", [path], options={"time": "t"})
    b.window, b.sensor = (3660.0, 5000.0), "gyro"
    p.save()
    d = json.loads(p.path.read_text())
    assert len(d["sources"]) == 1 and [r["source"] for r in d["runs"]] == ["first half hour"] * 2
    assert d["sensors"][0] == {
        "name": "gyro",
        "role": "TS",
        "channel": "ts",
        "type": "",
        "serial": "G-1",
        "norm": None,
        "norm_unit": None,  # the unit of its own norm; none without one
    }
    q = load_project(p.path)
    assert q.runs[1].window == (3660.0, 5000.0) and q.runs[1].sensor == "gyro" and q.sensors == p.sensors
    rel = t - t[0]
    for entry, (lo, hi) in zip(q.runs, [(0.0, 1800.0), (3660.0, 5000.0)], strict=True):
        run = q.load_run(entry).run
        inside = rel[(rel >= lo) & (rel < hi)]
        assert run.t.size == inside.size
        np.testing.assert_allclose(run.t, inside, atol=1e-6)
        assert run.source["window"] == {"t_start": lo, "t_end": hi}
    code, out, err = run_cli(["analyze", str(q.path), "--json", "-", *NORMS])
    assert code == 0, err
    res = json.loads(out)
    assert [r["n"] for r in res["runs"]] == [1800, 1340]
    assert res["sensors"][0]["name"] == "gyro" and res["sensors"][0]["serial"] == "G-1"
    # a sensor's own norm is its σ_max
    q.sensors[0].norm = 0.2
    q.save()
    code, out, err = run_cli(["analyze", str(q.path), "--json", "-", *NORMS])
    assert code == 0, err
    res = json.loads(out)
    assert res["sensors"][0]["norm"] == 0.2 and res["settings"]["norms"]["sigma_max"] == 0.2
    assert res["runs"][0]["criterion5"]["limit_bad"] == pytest.approx(0.2**2 + 0.08**2)
    code, _, err = run_cli(["analyze", str(q.path), "--hat", *NORMS])
    assert code == 2 and "three or more sensors" in err


# --- several sensors under test -----------------------------------------------------------------


def three_column_csv(path: Path) -> None:
    rng = np.random.default_rng(9)
    t = np.arange(0.0, 3600.0, 0.5)
    true = (355.0 + 10 * np.sin(t / 300.0)) % 360  # crosses north
    cols = {
        "gyro": true + 0.1 + rng.normal(0, 0.05, t.size),
        "ins2": true - 0.2 + rng.normal(0, 0.16, t.size),
        "ins1": true + rng.normal(0, 0.03, t.size),
    }
    with open(path, "w") as fh:
        fh.write("t,gyro,ins2,ins1\n")
        np.savetxt(fh, np.column_stack([t, *(c % 360 for c in cols.values())]), fmt="%.5f", delimiter=",")


def test_each_sensor_is_judged_on_its_own(tmp_path):
    path = tmp_path / "three.csv"
    three_column_csv(path)
    opts = ["--time", "t", "--rs", "ins1", *NORMS, "--variant", "B"]
    code, out, err = run_cli(
        ["analyze", str(path), "--ts", "gyro,ins2", "--split", "every=1800", "--json", "-", *opts]
    )
    assert code == 0, err
    d = json.loads(out)
    assert "worst" not in d and [s["name"] for s in d["sensors"]] == ["gyro", "ins2"]
    assert [r["sensor"] for r in d["runs"]] == ["gyro", "gyro", "ins2", "ins2"]
    # the same sensor alone, run by run: the same numbers, its own pooled mean (variant B)
    for s in d["sensors"]:
        code, out1, err = run_cli(
            ["analyze", str(path), "--ts", s["name"], "--windows", "0-1800,1800-3600", "--json", "-", *opts]
        )
        assert code == 0, err
        alone = json.loads(out1)
        for key in ("variance", "sigma_ts", "verdict", "low", "up", "confidence_limits"):
            assert alone["worst"][key] == s["worst"][key], key
        assert alone["verdict"] == s["verdict"]
        # two sensors' runs of one file have the same names: the sensor is added to tell them apart
        assert s["worst"]["variance_run"] == alone["worst"]["variance_run"] + "/" + s["name"]
        assert alone["pooled_mean"] == s["pooled_mean"]
        mine = [r for r in d["runs"] if r["sensor"] == s["name"]]
        assert [r["variance"] for r in mine] == [r["variance"] for r in alone["runs"]]
    assert d["sensors"][0]["pooled_mean"] == pytest.approx(0.1, abs=0.01)
    assert d["sensors"][1]["pooled_mean"] == pytest.approx(-0.2, abs=0.01)
    # ins2: D ≈ 0.16² + 0.03² > σ_max² + σ_ref,max² = 0.0164: BAD; the gyro GOOD; the trial: the worst
    assert [s["verdict"] for s in d["sensors"]] == ["good", "bad"] and d["verdict"] == "bad"
    # text and tables per sensor
    code, out, err = run_cli(
        ["analyze", str(path), "--ts", "gyro,ins2", "--table", str(tmp_path / "t.csv"), *opts]
    )
    assert code == 0, err
    assert "== sensor under test gyro: GOOD" in out and "== sensor under test ins2: BAD" in out
    assert (tmp_path / "t-gyro.csv").is_file() and (tmp_path / "t-ins2.csv").is_file()
    code, _, err = run_cli(["analyze", str(path), "--ts", "gyro,ins1", *opts])
    assert code == 2 and "named twice" in err
