"""The command line: exactly the specified JSON, readable tables, exit status 2 on bad input."""

import json
import os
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


def test_risk_limit_option_sets_the_acceptable_risk_of_the_guarded_rule(demo, capsys):
    """--risk-limit (issue 24): the guarded rule's reason and the warnings compare with it; the
    paper's verdicts never move."""
    project = str(demo / "demo.hgtrial")
    assert main(["analyze", project, "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["settings"]["risk_limit"] == 0.05  # the demo project has none: the default
    # run4's ν̂ is too small for a calibrated figure (issue 24, item 2): none, and the reason
    run4 = next(r for r in d["runs"] if r["name"] == "run4")
    assert run4["risk"]["verdict_risk"] is None and run4["verdict"] == "good"
    assert "too few independent stretches" in run4["risk"]["reason"]
    run1 = next(r for r in d["runs"] if r["name"] == "run1")
    tiny = run1["risk"]["verdict_risk"]
    assert 0 < tiny < 1e-50 and run1["verdict"] == "good"
    # an acceptable risk below run1's own: its GOOD is then not kept by the guarded rule
    limit = f"{tiny / 10:.3g}"
    args = ["analyze", project, "--decision-rule", "risk-guarded", "--risk-limit", limit, "--json", "-"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["risk_limit"] == float(limit)
    assert [r["paper_verdict"] for r in out["runs"]] == [r["verdict"] for r in d["runs"]]
    guarded1 = next(r for r in out["runs"] if r["name"] == "run1")
    assert guarded1["verdict"] == "undecided" and "above the acceptable risk < 0.01 %" in guarded1["reason"]
    guarded4 = next(r for r in out["runs"] if r["name"] == "run4")
    assert guarded4["verdict"] == "undecided" and "decision risk is not available" in guarded4["reason"]
    assert main(["analyze", project, "--risk-limit", "0.5"]) == 0
    assert "acceptable decision risk: 50 %" in capsys.readouterr().out


def test_trial_risk_in_the_json_and_the_overall_line(demo, capsys):
    """Issue 24, item 5: the trial's risk names the run it comes from, in the JSON and the text."""
    project = str(demo / "demo.hgtrial")
    assert main(["analyze", project, "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    bad = [r for r in d["runs"] if r["verdict"] == "bad"]
    surest = min(bad, key=lambda r: r["risk"]["verdict_risk"])
    assert d["trial_risk"]["verdict_risk"] == surest["risk"]["verdict_risk"]
    assert d["trial_risk"]["riskiest_run"] == surest["name"] == "run3"
    assert set(d["trial_risk"]) == {"verdict_risk", "riskiest_run", "method"}
    # the worst case's σ_TS bound is the largest over the runs
    rated = [r["risk"]["sigma_ts_upper"] for r in d["runs"] if r["risk"]["sigma_ts_upper"] is not None]
    assert len(rated) == 3 and d["worst"]["sigma_ts_upper"] == max(rated)
    assert main(["analyze", project]) == 0
    overall = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("overall: "))
    assert "Trial risk: BAD verdict risk < 0.01 %" in overall and "limit): run3;" in overall


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["analyze", "nonexistent.csv", "--sigma-max", "1", "--sigma-ref-max", "1"], "nonexistent.csv"),
        (["analyze", "{f}", "--sigma-max", "0", "--sigma-ref-max", "1"], "--sigma-max:"),
        (["analyze", "{f}", "--sigma-max", "-1", "--sigma-ref-max", "1"], "--sigma-max:"),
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
        (
            ["analyze", "{f}", "--sigma-max", "1", "--sigma-ref-max", "1", "--risk-limit", "0.6"],
            "--risk-limit: the acceptable decision risk must lie in (0, 0.5]",
        ),
        (
            ["analyze", "{f}", "--sigma-max", "1", "--sigma-ref-max", "1", "--risk-limit", "0"],
            "--risk-limit:",
        ),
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


def test_output_on_a_stream_without_sigma_is_utf8_not_a_traceback(demo):
    # What a Windows code page does to a pipe: "σ" cannot be encoded. The verdict must still print.
    env = {**os.environ, "PYTHONIOENCODING": "ascii"}
    proc = subprocess.run(
        [sys.executable, "-m", "heading_gui", "analyze", str(demo / "demo.hgtrial")],
        capture_output=True,
        env=env,
        timeout=300,
    )
    out = proc.stdout.decode("utf-8")
    assert proc.returncode == 0, proc.stderr.decode("utf-8", "replace")
    assert "σ" in out and "Traceback" not in proc.stderr.decode("utf-8", "replace")


def test_demo_data_writes_a_trial(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["demo-data", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "README.txt",
        "demo.hgtrial",
        "imo-a424",
        "run1.csv",
        "run2.csv",
        "run3.csv",
        "run4.csv",
        "three-sensors",
    ]
    second = sorted(p.name for p in (out / "three-sensors").iterdir())
    assert second == ["GYRO.log", "INS1.log", "INS2.log", "README.txt", "three_sensors.hgtrial"]
    third = sorted(p.name for p in (out / "imo-a424").iterdir())
    assert third == ["README.txt", "imo_a424.hgtrial", "runup1.csv", "runup2.csv", "runup3.csv"]
    assert "GOOD" in (out / "README.txt").read_text()
    # Same data as the committed demo trial in resources/ (the simulator is reproducible by seed).
    from heading_gui.resources import demo_dir

    for name in ("run1.csv", "run2.csv", "run3.csv", "run4.csv"):
        assert (out / name).read_bytes() == (demo_dir() / name).read_bytes()


# --- --table ------------------------------------------------------------------------------------

TABLE_ARGS = ["--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--m", "0.7", "--trim-start", "900"]


def _flat(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flat(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _table_equals_json(table, d, rel=0.0):
    """The table's rows against the JSON of the same analyze call (rel: the xlsx's 16 digits)."""

    def same(a, b):
        return a == (b if rel == 0 else pytest.approx(b, rel=rel, abs=0))

    assert table["Run"].tolist() == [r["name"] for r in d["runs"]] + ["worst case"]
    for (_, row), r in zip(table.iterrows(), d["runs"], strict=False):
        c6, cl = r["criterion6"], r["confidence_limits"]
        assert row["n"] == r["n"] and row["n+"] == c6["n_plus"] and row["n++"] == c6["n_plus_plus"]
        for col, value in (
            ("x̄ [°]", r["mean"]),
            ("D̃x [°²]", r["variance"]),
            ("σ̂_TS [°]", r["sigma_ts"]),
            ("allowed", c6["allowed"]),
            ("K*", c6["k_star"]),
            ("K**", c6["k_star_star"]),
            ("low (7) [°]", cl["low"]),
            ("up (7) [°]", cl["up"]),
        ):
            assert same(row[col], value), (r["name"], col, row[col], value)
        assert (row["(5)"], row["(6)"], row["Verdict"]) == (
            r["criterion5"]["verdict"],
            c6["verdict"],
            r["verdict"],
        )
    w = table.iloc[-1]
    assert same(w["D̃x [°²]"], d["worst"]["variance"]) and same(w["σ̂_TS [°]"], d["worst"]["sigma_ts"])
    assert same(w["low (7) [°]"], d["worst"]["confidence_limits"]["low"]) and w["Verdict"] == "bad"


def _items_equal_json(items, d, rel=0.0):
    """The norms and settings recorded with the table are those of the JSON."""
    settings = dict(_flat(d["settings"]))
    for key, value in settings.items():
        got = items[f"settings.{key}"]
        if value is None:
            assert got is None or got == "" or got != got, key  # an empty cell
        elif isinstance(value, bool):
            assert str(got) == str(value), key
        elif isinstance(value, float):
            assert float(got) == pytest.approx(value, rel=rel, abs=0), key
        else:
            assert str(got) == str(value), key
    assert items["settings_sha256"] == d["settings_sha256"]
    assert items["software.version"] == d["software"]["version"]


def test_analyze_table_xlsx_has_the_runs_the_worst_case_and_the_norms(demo, tmp_path, capsys):
    import pandas as pd

    files = [str(demo / f"run{i}.csv") for i in (1, 2, 3)]
    out, js = tmp_path / "out.xlsx", tmp_path / "r.json"
    assert main(["analyze", *files, *TABLE_ARGS, "--table", str(out), "--json", str(js)]) == 0
    assert "worst case" in capsys.readouterr().out  # the text table is still printed
    d = json.loads(js.read_text())
    sheets = pd.read_excel(out, sheet_name=None, engine="openpyxl")
    assert list(sheets) == ["Results", "Norms and settings"]
    _table_equals_json(sheets["Results"], d, rel=1e-15)  # openpyxl writes 16 significant digits
    meta = sheets["Norms and settings"]
    items = {k: (None if v != v else v) for k, v in zip(meta["Item"], meta["Value"], strict=True)}
    _items_equal_json(items, d, rel=1e-15)
    shas = set(meta.loc[meta["Item"] == "input.sha256", "Value"])
    assert shas == {r["sha256"] for r in d["runs"]}
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp file left


def test_analyze_table_csv_is_the_same_table_with_the_settings_in_a_header_block(demo, tmp_path, capsys):
    import csv

    import pandas as pd

    files = [str(demo / f"run{i}.csv") for i in (1, 2, 3)]
    out = tmp_path / "out.csv"
    assert main(["analyze", *files, *TABLE_ARGS, "--table", str(out), "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    _table_equals_json(pd.read_csv(out, comment="#"), d)  # every digit
    block = [r for r in csv.reader(out.read_text(encoding="utf-8-sig").splitlines()) if r[0].startswith("#")]
    items = {r[0][2:]: (r[1] or None) for r in block[2:]}
    _items_equal_json(items, d)


def test_analyze_table_wrong_suffix_is_exit_2_before_the_analysis(demo, tmp_path, capsys):
    out = tmp_path / "out.ods"
    code = main(["analyze", str(demo / "run1.csv"), *TABLE_ARGS, "--table", str(out)])
    assert code == 2
    captured = capsys.readouterr()
    assert "out.ods" in captured.err and ".csv or .xlsx" in captured.err and captured.out == ""
    assert not out.exists()
