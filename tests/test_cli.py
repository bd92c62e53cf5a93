"""The command line: exactly the specified JSON, readable tables, exit status 2 on bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from heading_gui import __version__
from heading_gui.analysis import Norms, Run, Settings, analyze_trial
from heading_gui.cli import main
from heading_gui.io.demo import write_demo_trial

REQUIRED_RUN_KEYS = {
    "name",
    "file",
    "sha256",
    "n",
    "mean",
    "variance",
    "std",
    "sigma_ts",
    "criterion5",
    "criterion6",
    "confidence_limits",
    "verdict",
    "diagnostics",
    "warnings",
}


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    write_demo_trial(out)
    return out


def _csv(path: Path, t, ts, rs, header="t,ts,rs"):
    lines = [header] + [f"{a:.3f},{b:.6f},{c:.6f}" for a, b, c in zip(t, ts, rs, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"heading-gui {__version__}"


def test_analyze_json_has_the_specified_structure_and_the_analysis_values(demo, tmp_path, capsys):
    out = tmp_path / "r.json"
    files = [demo / f"run{i}.csv" for i in (1, 2, 3)]
    code = main(
        [
            "analyze",
            *map(str, files),
            "--sigma-max",
            "0.1",
            "--sigma-ref-max",
            "0.08",
            "--m",
            "0.7",
            "--trim-start",
            "900",
            "--json",
            str(out),
        ]
    )
    assert code == 0
    d = json.loads(out.read_text())
    assert d["software"] == {"name": "heading-gui", "version": __version__}
    assert set(d) >= {"software", "settings", "runs", "worst"}
    assert set(d["worst"]) >= {"variance", "sigma_ts", "sigma_ts_run", "verdict", "confidence_limits"}
    assert set(d["worst"]["confidence_limits"]) == {"low", "up"}
    assert [r["verdict"] for r in d["runs"]] == ["good", "undecided", "bad"]
    assert d["worst"]["verdict"] == "bad"
    for r in d["runs"]:
        assert set(r) >= REQUIRED_RUN_KEYS
        assert set(r["criterion5"]) >= {"limit_bad", "limit_good", "verdict"}
        assert set(r["criterion6"]) >= {
            "k_star",
            "k_star_star",
            "limit_star",
            "limit_star_star",
            "n_plus",
            "n_plus_plus",
            "allowed",
            "verdict",
        }
        assert set(r["confidence_limits"]) >= {"k", "center", "low", "up"}
        assert "import" in r and "alignment" in r
        assert set(r["alignment"]) >= {"lag_s", "lag_applied", "std_at_lag", "epochs"}
    # Independently: read the CSV with numpy and run the analysis directly.
    runs = []
    for f in files:
        a = np.loadtxt(f, delimiter=",", skiprows=1)
        runs.append(Run(f.stem, a[:, 0] - a[0, 0], a[:, 1], a[:, 2]))
    ref = analyze_trial(runs, Settings(Norms(0.1, 0.08), m=0.7, trim_start=900))
    for got, exp in zip(d["runs"], ref.runs, strict=True):
        assert got["n"] == exp.n
        assert got["variance"] == pytest.approx(exp.variance, rel=1e-12)
        assert got["mean"] == pytest.approx(exp.mean, rel=1e-12, abs=1e-15)
        assert got["criterion6"]["n_plus"] == exp.criterion6.n_plus
        assert got["criterion6"]["n_plus_plus"] == exp.criterion6.n_plus_plus
        import hashlib

        assert got["sha256"] == hashlib.sha256((demo / f"{got['name']}.csv").read_bytes()).hexdigest()
    assert d["worst"]["variance"] == pytest.approx(ref.worst.variance, rel=1e-12)
    assert d["worst"]["sigma_ts_run"] == "run3"
    table = capsys.readouterr().out
    assert "BAD" in table and "UNDECIDED" in table and "worst" in table


def test_analyze_json_to_stdout_and_units(demo, capsys):
    code = main(
        [
            "analyze",
            str(demo / "run1.csv"),
            "--sigma-max",
            "6",
            "--sigma-ref-max",
            "4.8",
            "--units",
            "arcmin",
            "--trim-start",
            "900",
            "--json",
            "-",
        ]
    )
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    assert d["settings"]["units"] == "arcmin"
    code = main(
        [
            "analyze",
            str(demo / "run1.csv"),
            "--sigma-max",
            "0.1",
            "--sigma-ref-max",
            "0.08",
            "--trim-start",
            "900",
            "--json",
            "-",
        ]
    )
    d_deg = json.loads(capsys.readouterr().out)
    assert d["runs"][0]["variance"] == pytest.approx(d_deg["runs"][0]["variance"] * 3600, rel=1e-12)
    assert d["runs"][0]["verdict"] == d_deg["runs"][0]["verdict"]


def test_project_input_with_overrides(demo, capsys):
    code = main(["analyze", str(demo / "demo.hgtrial"), "--json", "-"])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    assert [r["verdict"] for r in d["runs"]] == ["good", "undecided", "bad", "good"]
    code = main(["analyze", str(demo / "demo.hgtrial"), "--m", "1.0", "--json", "-"])
    d1 = json.loads(capsys.readouterr().out)
    assert d1["settings"]["m"] == 1.0 and d1["settings"]["trim_start"] == 900.0
    assert d1["runs"][1]["criterion5"]["limit_good"] == pytest.approx(0.1**2 + 0.08**2)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["analyze", "nonexistent.csv", "--sigma-max", "1", "--sigma-ref-max", "1"], "nonexistent.csv"),
        (["analyze", "{f}", "--sigma-max", "0", "--sigma-ref-max", "1"], "sigma_max"),
        (["analyze", "{f}", "--sigma-max", "-1", "--sigma-ref-max", "1"], "sigma_max"),
        (
            ["analyze", "{f}", "--sigma-max", "1", "--sigma-ref-max", "1", "--m", "1.5"],
            "M must lie in (0, 1]",
        ),
        (["analyze", "{f}", "--sigma-max", "1", "--sigma-ref-max", "1", "--m", "0"], "m:"),
        (["analyze", "{f}", "--sigma-max", "1", "--sigma-ref-max", "1", "--p", "1"], "P must lie in (0, 1)"),
        (["analyze", "{f}", "--sigma-max", "1"], "--sigma-ref-max"),
        (
            ["analyze", "{f}", "--sigma-max", "1", "--sigma-ref-max", "1", "--trim-start", "1e6"],
            "samples left",
        ),
        (["analyze", "{bad}", "--sigma-max", "1", "--sigma-ref-max", "1"], "bad.csv"),
        (["analyze", "{f}", "--sigma-max", "1", "--sigma-ref-max", "1", "--ts", "nosuch"], "nosuch"),
        (["analyze", "--sigma-max", "1", "--sigma-ref-max", "1"], "no run files"),
    ],
)
def test_bad_input_exit_2_with_a_clear_message(tmp_path, capsys, args, message):
    f = _csv(tmp_path / "ok.csv", np.arange(10.0), np.full(10, 10.0), np.full(10, 10.1))
    bad = tmp_path / "bad.csv"
    bad.write_text("t,ts,rs\n0,1,2\n1,abc,3\n2,x,y\n")
    args = [a.format(f=f, bad=bad) for a in args]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert "Traceback" not in err and err.startswith("heading-gui: error:")


def test_subprocess_entry_point_and_no_traceback(tmp_path):
    bad = tmp_path / "garbage.csv"
    bad.write_bytes(bytes(range(256)) * 10)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "heading_gui",
            "analyze",
            str(bad),
            "--sigma-max",
            "1",
            "--sigma-ref-max",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "garbage.csv" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "heading_gui", "--version"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0 and proc.stdout.strip() == f"heading-gui {__version__}"


def test_demo_data_writes_a_trial(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["demo-data", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["README.txt", "demo.hgtrial", "run1.csv", "run2.csv", "run3.csv", "run4.csv"]
    assert "GOOD" in (out / "README.txt").read_text()
    # Same data as the committed demo trial in resources/ (the simulator is reproducible by seed).
    from heading_gui.resources import demo_dir

    for name in ("run1.csv", "run2.csv", "run3.csv", "run4.csv"):
        assert (out / name).read_bytes() == (demo_dir() / name).read_bytes()
