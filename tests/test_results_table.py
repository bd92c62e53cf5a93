"""TrialResult.to_frame(): the one results table behind the window, Copy, CSV, Excel and the CLI.

Values are checked against the result object's fields and, on a small hand-made run, against
numbers worked out by hand; the formatting against strings written out here.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from heading_gui.analysis import Norms, Run, Settings, analyze_trial
from heading_gui.analysis import table as tbl
from heading_gui.analysis.units import fmt_count, format_number, group_digits
from heading_gui.io.project import load_project
from heading_gui.resources import demo_dir

NNBSP = "\u202f"


@pytest.fixture(scope="module")
def demo_result():
    project = load_project(demo_dir() / "demo.hgtrial")
    return analyze_trial([lr.run for lr in project.load_runs()], project.settings)


def hand_run() -> tuple[Run, Settings]:
    """Eight differences, variant A (center 0), normal models, P = 0.99, σ_max 0.3, σ_ref,max 0.4."""
    # Eight values, four times over: 32 samples, above the 30 a verdict needs (issue 22).
    x = np.tile([0.0, 0.1, -0.1, 0.2, -0.2, 1.2, -1.4, 0.6], 4)
    rs = np.full(x.size, 100.0)
    run = Run("hand", np.arange(x.size, dtype=float), rs + x, rs)
    s = Settings(Norms(0.3, 0.4), m=0.5, p=0.99, variant="A", diagnostics=False)
    return run, s


def test_frame_of_a_hand_made_run():
    run, s = hand_run()
    frame = analyze_trial([run], s.with_changes(risk=False)).to_frame()  # the paper's columns only
    assert list(frame.columns) == [
        "Run",
        "n",
        "x̄ [°]",
        "D̃x [°²]",
        "σ̂_TS [°]",
        "n+",
        "n++",
        "allowed",
        "K*",
        "K**",
        "(5)",
        "(6)",
        "Verdict",
        "low (7) [°]",
        "up (7) [°]",
    ]
    row = frame.iloc[0]
    # By hand: sum x = 1.6, sum x² = 15.44, so x̄ = 0.05 and D̃x = (15.44 − 32·0.05²)/31 = 15.36/31.
    variance = 15.36 / 31
    sigma_ts = math.sqrt(variance - 0.4**2)
    z = stats.norm.ppf(0.995)  # normal TS and RS: K* = K** = K_TS = z_(1+P)/2
    # L* = z·√(0.3² + 0.4²) = 1.288 and L** = z·√(0.3² + 0.5²·0.4²) = 0.929: |−1.4| is beyond both,
    # 1.2 beyond L** only (each four times); allowed = 32·(1 − 0.99) = 0.32.
    assert row["Run"] == "hand" and row["n"] == 32
    assert row["x̄ [°]"] == pytest.approx(0.05, rel=1e-13)
    assert row["D̃x [°²]"] == pytest.approx(variance, rel=1e-13)
    assert row["σ̂_TS [°]"] == pytest.approx(sigma_ts, rel=1e-13)
    assert (row["n+"], row["n++"]) == (4, 8)
    assert row["allowed"] == pytest.approx(0.32, rel=1e-12)
    assert row["K*"] == pytest.approx(z, rel=1e-12) and row["K**"] == pytest.approx(z, rel=1e-12)
    # D̃x = 0.495 > σ_max² + σ_ref,max² = 0.25: (5) BAD; n+ = 4 > 0.32: (6) BAD.
    assert (row["(5)"], row["(6)"], row["Verdict"]) == ("bad", "bad", "bad")
    assert row["low (7) [°]"] == pytest.approx(-z * sigma_ts, rel=1e-12)
    assert row["up (7) [°]"] == pytest.approx(z * sigma_ts, rel=1e-12)
    worst = frame.iloc[1]
    assert worst["Run"] == "worst case" and worst["D̃x [°²]"] == row["D̃x [°²]"]
    assert pd.isna(worst["n"]) and pd.isna(worst["x̄ [°]"]) and pd.isna(worst["(5)"])
    assert tbl.table_cells(frame) == [
        [
            *("hand", "32", "0.05", "0.4955", "0.5792", "4", "8", "0.32", "2.576", "2.576"),
            *("bad", "bad", "✗ BAD", "−1.492", "1.492"),
        ],
        ["worst case", "", "", "0.4955", "0.5792", "", "", "", "", "", "", "", "✗ BAD", "−1.492", "1.492"],
    ]


def test_frame_values_are_the_result_fields(demo_result):
    res = demo_result
    frame = res.to_frame()
    assert len(frame) == len(res.runs) + 1
    for (_, row), r in zip(frame.iterrows(), res.runs, strict=False):
        c5, c6, cl = r.criterion5, r.criterion6, r.confidence_limits
        rk = r.risk
        # a run whose risk is not available (demo run4: no calibrated ν_eff) has empty risk cells
        risk_cells = (
            [None] * 5
            if rk is None
            else [rk.nu_eff, rk.p_above_good_limit, rk.p_below_bad_limit, rk.verdict_risk, rk.sigma_ts_upper]
        )
        assert list(row)[15:] == pytest.approx(
            [math.nan if v is None else v for v in risk_cells], rel=0, abs=0, nan_ok=True
        )
        assert list(row)[:15] == [
            r.name,
            r.n,
            r.mean,
            r.variance,
            r.sigma_ts,
            c6.n_plus,
            c6.n_plus_plus,
            c6.allowed,
            c6.k_star,
            c6.k_star_star,
            c5.verdict.value,
            c6.verdict.value,
            r.verdict.value,
            cl.low,
            cl.up,
        ]
    w = frame.iloc[-1]
    wc = res.worst
    assert (w["D̃x [°²]"], w["σ̂_TS [°]"], w["Verdict"]) == (wc.variance, wc.sigma_ts, wc.verdict.value)
    assert (w["low (7) [°]"], w["up (7) [°]"]) == (wc.low, wc.up)
    # The worst-case row's risk is the run's that carries the trial's verdict (WorstCase.risk_run).
    assert w["ν_eff"] == wc.risk.nu_eff == res.run(wc.risk_run).risk.nu_eff
    assert w["verdict risk"] == wc.risk.verdict_risk and frame.attrs["risk_run"] == wc.risk_run
    assert str(frame["n"].dtype) == "Int64"  # counts stay integers, with a missing worst-case cell


def test_risk_columns_are_the_chi2_formulas_with_the_reported_nu():
    """Issue 11: the risk columns follow the paper's, and their values are the χ² formulas (scipy's
    chi2, not the analysis' kernels) with the ν_eff the result reports."""
    run, s = hand_run()
    res = analyze_trial([run], s)
    frame = res.to_frame(units="arcmin")
    assert list(frame.columns)[15:] == [
        "ν_eff",
        "P(D_x > G)",
        "P(D_x ≤ T)",
        "verdict risk",
        "σ_TS upper bound [′]",
    ]
    assert frame.attrs["columns"] == [*tbl.KEYS, *tbl.RISK_KEYS]
    row = frame.iloc[0]
    nu = res.runs[0].risk.nu_eff
    assert row["ν_eff"] == nu and 0 < nu <= 31
    b = res.runs[0].risk.bias_factor  # E[D̃x]/D_x: the χ² figures take D̃x/b (issue 24)
    assert 0 < b <= 1
    d = 15.36 / 31 / b  # D̃x by hand (deg²), as above
    good, bad = 0.3**2 + 0.5**2 * 0.4**2, 0.3**2 + 0.4**2
    assert row["P(D_x > G)"] == pytest.approx(stats.chi2.cdf(nu * d / good, nu), rel=1e-9)
    assert row["P(D_x ≤ T)"] == pytest.approx(stats.chi2.sf(nu * d / bad, nu), rel=1e-9)
    assert row["verdict risk"] == row["P(D_x ≤ T)"]  # BAD: the producer's risk
    # M = 0.5 and no known σ_ref: σ_ref may be as small as 0.5·0.4, the worst end for the bound
    upper = math.sqrt(max(nu * d / stats.chi2.ppf(1 - 0.99, nu) - (0.5 * 0.4) ** 2, 0.0))
    assert upper > math.sqrt(max(nu * d / stats.chi2.ppf(1 - 0.99, nu) - 0.4**2, 0.0))
    assert row["σ_TS upper bound [′]"] == pytest.approx(60 * upper, rel=1e-9)
    assert frame.attrs["limit_good"] == pytest.approx(3600 * good, rel=1e-12)
    assert frame.attrs["limit_bad"] == pytest.approx(3600 * bad, rel=1e-12)
    cells = tbl.table_cells(frame)
    assert cells[0][16:19] == [
        tbl.format_cell("p_above_good_limit", row["P(D_x > G)"]),
        tbl.format_cell("p_below_bad_limit", row["P(D_x ≤ T)"]),
        tbl.format_cell("verdict_risk", row["verdict risk"]),
    ]
    assert cells[1][15] == cells[0][15]  # the worst case is this run
    # the formats: percent for probabilities, grouped integers for a large ν
    assert (
        tbl.format_cell("verdict_risk", 0.0312) == "3.1 %"
        and tbl.format_cell("verdict_risk", 1e-9) == "< 0.01 %"
    )
    assert (
        tbl.format_cell("nu_eff", 26_998.4) == f"26{NNBSP}998" and tbl.format_cell("nu_eff", 8.2336) == "8.23"
    )
    assert tbl.format_cell("verdict_risk", math.nan) == ""  # UNDECIDED: no verdict to be wrong about
    # Risk off: the paper's columns only, and the metadata says nothing of G and T.
    off = analyze_trial([run], s.with_changes(risk=False)).to_frame()
    assert list(off.columns) == tbl.headers("deg") and "limit_good" not in off.attrs


def test_attrs_record_the_norms_settings_software_and_inputs(demo_result):
    res = demo_result
    a = res.to_frame().attrs
    e = res.settings.effective()
    assert a["units"] == "deg"
    assert a["norms"] == {
        "sigma_max": e.sigma_max,
        "sigma_ref_max": e.sigma_ref_max,
        "sigma_ref": e.sigma_ref,
        "secant": e.secant,
    }
    assert a["settings"] == res.settings.to_dict() and a["settings_sha256"] == res.settings.digest()
    assert a["software"] == res.software and a["verdict"] == "bad"
    assert a["limit_star"] == res.runs[0].criterion6.limit_star
    files = {f["path"]: f["sha256"] for f in a["inputs"]}
    assert sorted(Path(p).name for p in files) == ["run1.csv", "run2.csv", "run3.csv", "run4.csv"]
    for path, digest in files.items():
        assert digest == hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.mark.parametrize(
    ("unit", "sym", "k"), [("arcmin", "′", 60.0), ("mrad", "mrad", 1000 * math.pi / 180)]
)
def test_units_convert_the_angles_and_name_the_columns(demo_result, unit, sym, k):
    deg = demo_result.to_frame()
    other = demo_result.to_frame(units=unit)
    assert f"x̄ [{sym}]" in other.columns and f"D̃x [{sym}²]" in other.columns
    assert f"low (7) [{sym}]" in other.columns
    np.testing.assert_allclose(other.iloc[:, 2].dropna(), deg.iloc[:, 2].dropna() * k, rtol=1e-14)
    np.testing.assert_allclose(other.iloc[:, 3], deg.iloc[:, 3] * k * k, rtol=1e-14)
    assert other["n+"].tolist() == deg["n+"].tolist() and other["Verdict"].tolist() == deg["Verdict"].tolist()
    assert other.attrs["norms"]["sigma_max"] == pytest.approx(0.1 * k, rel=1e-14)
    # The same as analysing in that unit.
    s = demo_result.settings
    runs = [replace(lr.run) for lr in load_project(demo_dir() / "demo.hgtrial").load_runs()]
    direct = analyze_trial(
        runs,
        s.with_changes(units=unit, sigma_max=s.norms.sigma_max * k, sigma_ref_max=s.norms.sigma_ref_max * k),
    ).to_frame()
    np.testing.assert_allclose(other.iloc[:, 3], direct.iloc[:, 3], rtol=1e-9)


def test_the_one_thousands_separator_and_number_format():
    assert group_digits(4_320_000) == f"4{NNBSP}320{NNBSP}000" and group_digits(999) == "999"
    assert fmt_count(12_960.9) == f"12{NNBSP}960.9" and fmt_count(81.0) == "81"
    assert fmt_count(80.96) == "80.96"  # not "81.0", which n+ = 81 would seem to equal
    assert format_number(-0.0456789) == "\u22120.04568" and format_number(0) == "0"
    assert format_number(float("inf")) == "∞" and format_number(None) == "—"
    assert tbl.format_cell("n", 27_000) == f"27{NNBSP}000"
    assert tbl.format_cell("verdict", "undecided") == "? UNDECIDED"
    assert tbl.format_cell("mean", float("nan")) == "" and tbl.format_cell("n", pd.NA) == ""


def test_csv_reads_back_with_pandas_and_records_the_settings(demo_result, tmp_path):
    named = replace(demo_result.runs[0], name='# run 1, "a"')  # '#' opens the line: still data
    res = replace(demo_result, runs=(named, *demo_result.runs[1:]))
    frame = res.to_frame()
    out = tbl.write_table(frame, tmp_path / "t.csv")
    raw = out.read_bytes()
    assert raw.startswith(b"\xef\xbb\xbf# heading-gui results table")  # BOM: Excel reads x̄, °, ²
    back = pd.read_csv(out, comment="#")
    pd.testing.assert_frame_equal(back, frame, check_dtype=False)  # every digit, the '#' name too
    block = [r for r in csv.reader(io.StringIO(raw.decode("utf-8-sig"))) if r and r[0].startswith("#")]
    assert block[1] == ["# item", "value", "unit", "note"]
    meta = {r[0][2:]: r[1:] for r in block[2:] if r[0] != "# input.sha256"}
    assert meta["settings.norms.sigma_max"][:2] == ["0.1", "°"]
    assert meta["settings.m"][0] == "0.7" and meta["settings.variant"][0] == "C"
    assert meta["software.version"][0] == res.software["version"]
    shas = [r[1] for r in block if r[0] == "# input.sha256"]
    assert shas == [f["sha256"] for f in frame.attrs["inputs"]]


def test_xlsx_sheets_and_text_that_is_never_a_formula(demo_result, tmp_path):
    named = replace(demo_result.runs[0], name="=1+1\x01")
    frame = replace(demo_result, runs=(named, *demo_result.runs[1:])).to_frame()
    out = tbl.write_table(frame, tmp_path / "t.xlsx")
    sheets = pd.read_excel(out, sheet_name=None, engine="openpyxl")
    assert list(sheets) == ["Results", "Norms and settings"]
    got = sheets["Results"]
    # The name as text, not a formula; the control character, which xlsx cannot hold, replaced.
    assert got["Run"].tolist()[0] == "=1+1\ufffd"
    assert list(got.columns) == list(frame.columns)
    np.testing.assert_allclose(got["D̃x [°²]"], frame["D̃x [°²]"], rtol=1e-15)
    meta = sheets["Norms and settings"]
    assert list(meta.columns) == ["Item", "Value", "Unit", "Note"]
    items = dict(zip(meta["Item"], meta["Value"], strict=False))
    assert items["settings.norms.sigma_max"] == 0.1
    assert items["settings_sha256"] == demo_result.settings.digest()


def test_writing_is_atomic_and_the_suffix_chooses(demo_result, tmp_path, monkeypatch):
    frame = demo_result.to_frame()
    target = tmp_path / "t.xlsx"
    target.write_bytes(b"old")

    def boom(_frame):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(tbl, "xlsx_bytes", boom)
    with pytest.raises(RuntimeError):
        tbl.write_table(frame, target)
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["t.xlsx"]
    with pytest.raises(ValueError, match=r"\.csv or \.xlsx"):
        tbl.write_table(frame, tmp_path / "t.ods")
    assert not (tmp_path / "t.ods").exists()


def test_pandas_is_not_imported_with_the_analysis_or_the_window():
    code = (
        "import sys, heading_gui.analysis, heading_gui.cli, heading_gui.ui.mainwindow; "
        "print('pandas' in sys.modules, 'openpyxl' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**__import__("os").environ, "QT_QPA_PLATFORM": "offscreen"},
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]


def test_a_file_name_that_is_not_utf8_is_written_escaped_not_a_traceback(tmp_path):
    from heading_gui.cli import main

    src = demo_dir() / "run1.csv"
    name = os.fsdecode(b"r\xffn.csv")  # a logger's Latin-1 file name on a UTF-8 system
    (tmp_path / name).write_bytes(src.read_bytes())
    norms = ["--sigma-max", "0.2", "--sigma-ref-max", "0.05", "--trim-start", "900"]
    for out in ("t.csv", "t.xlsx"):
        assert main(["analyze", str(tmp_path / name), *norms, "--table", str(tmp_path / out)]) == 0
    text = (tmp_path / "t.csv").read_text(encoding="utf-8-sig")
    assert '"r\\xffn"' in text  # the run's row, its name with the byte as \xff
    assert f"r\\xffn: {tmp_path}/r\\xffn.csv" in text  # the input's SHA-256 row
    sheets = pd.read_excel(tmp_path / "t.xlsx", sheet_name=None, engine="openpyxl")
    assert "r\\xffn" in set(next(iter(sheets.values())).iloc[:, 0])


def test_a_run_named_from_a_non_utf8_file_name_is_printable_everywhere(tmp_path, capsys):
    import json

    from heading_gui.cli import main

    name = os.fsdecode(b"r\xffn.csv")
    (tmp_path / name).write_bytes((demo_dir() / "run1.csv").read_bytes())
    norms = ["--sigma-max", "0.2", "--sigma-ref-max", "0.05", "--trim-start", "900"]
    for extra in ([], ["--ts", "ts", "--rs", "rs"]):  # one run; a trial of one source
        assert main(["analyze", str(tmp_path / name), *norms, *extra, "--json", "-"]) == 0
        out = json.loads(capsys.readouterr().out)
        runs = out["runs"] if "runs" in out else out["sensors"][0]["runs"]
        assert runs[0]["name"] == "r\\xffn"
