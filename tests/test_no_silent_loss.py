"""No silent loss: data the app keeps, or warns about, where it used to drop it or decide on it unseen.

The ±180° heading convention keeps every sample; a pairing that uses few samples, or too few for a
verdict, says so; an exponential drift fitted beyond the run does not report an extrapolated bias.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from heading_gui import cli
from heading_gui.analysis import Norms, Settings, analyze_run
from heading_gui.analysis.run import Run
from heading_gui.io.pairing import load_run


def _signed_csv(path: Path, n: int = 2000) -> np.ndarray:
    """An INS in the ±180° convention against a gyro in 0–360°, 0.1° apart; the true differences."""
    h = np.linspace(-179.5, 179.5, n)
    gyro = np.mod(h + 0.1, 360.0)
    lines = ["t,ins,gyro"] + [
        f"{i * 0.5:.1f},{a:.4f},{b:.4f}" for i, (a, b) in enumerate(zip(h, gyro, strict=True))
    ]
    path.write_text("\n".join(lines) + "\n")
    return np.full(n, 0.1)


def test_signed_headings_keep_every_sample(tmp_path: Path) -> None:
    f = tmp_path / "yaw.csv"
    _signed_csv(f)
    loaded = load_run([f], ts="gyro", rs="ins")
    assert loaded.run.n_raw == 2000
    assert np.all((loaded.run.rs >= 0) & (loaded.run.rs < 360))
    negative = np.linspace(-179.5, 179.5, 2000) < 0
    np.testing.assert_allclose(
        loaded.run.rs[negative], np.linspace(-179.5, 179.5, 2000)[negative] + 360, atol=1e-3
    )
    x = (loaded.run.ts - loaded.run.rs + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(x, 0.1, atol=2e-4)
    details = loaded.report["files"][0]["details"]
    assert details["signed_headings"]["columns"] == ["ins"]
    assert loaded.report["rejected"] == {}


def test_signed_headings_on_the_slow_path_and_out_of_range_counted(tmp_path: Path) -> None:
    """A bad cell sends the file down the row-by-row path: negatives are still kept, and values
    outside [-180, 360] are counted with their lines."""
    rows = ["t,ins,gyro", "0,-10.0,350.1", "1,-20.0,340.1", "2,-190.0,170.1", "3,abc,1.0", "4,400,40.1"]
    rows += [f"{5 + i},{-30.0 + i},{330.1 + i}" for i in range(10)]
    f = tmp_path / "mixed.csv"
    f.write_text("\n".join(rows) + "\n")
    loaded = load_run([f], ts="gyro", rs="ins")
    rej = loaded.report["rejected"]
    assert rej["heading outside [-180, 360]"]["count"] == 2
    assert [e["line"] for e in rej["heading outside [-180, 360]"]["first_lines"]] == [4, 6]
    assert loaded.run.n_raw == 12  # rows 0, 1 and the ten at the end
    np.testing.assert_allclose(loaded.run.rs[:2], [350.0, 340.0])


def _run(n: int, *, source: dict | None = None) -> Run:
    rng = np.random.default_rng(3)
    t = np.arange(n, dtype=float)
    rs = np.full(n, 100.0)
    return Run("r", t, rs + rng.normal(0, 0.01, n), rs, source=source or {})


def _settings(**kw) -> Settings:
    return Settings(norms=Norms(sigma_max=0.1, sigma_ref_max=0.05), **kw)


def test_too_few_samples_warn_but_keep_the_paper_verdict() -> None:
    r = analyze_run(_run(3), _settings())
    # no verdict from 3 samples (issue 22): UNDECIDED, the paper's criteria kept in paper_verdict
    assert r.verdict.label == "UNDECIDED" and r.paper_verdict.label == "GOOD"
    assert any("only 3 samples were used, fewer than 30" in w for w in r.warnings)
    assert analyze_run(_run(30), _settings()).verdict.label == "GOOD"
    assert not any("fewer than 30" in w for w in analyze_run(_run(30), _settings()).warnings)


def test_pairing_that_used_few_samples_warns() -> None:
    src = {
        "import": {
            "channels": [{"name": "HEHDT", "count": 5000}, {"name": "INHDT", "count": 3}],
            "ts": {"channel": "HEHDT"},
            "rs": {"channel": "INHDT"},
        }
    }
    r = analyze_run(_run(40, source=src), _settings())
    hits = [w for w in r.warnings if "pairing used only" in w]
    assert hits == [
        "the pairing used only 40 of the 5\u202f000 samples of the TS (HEHDT, 0.8 %): check the channels and "
        "their time stamps."
    ]


def _nmea_line(stamp: str, body: str) -> str:
    cs = 0
    for ch in body.encode():
        cs ^= ch
    return f"{stamp} ${body}*{cs:02X}"


def test_cli_three_sample_pairing_says_so(tmp_path: Path, capsys) -> None:
    """The issue's case: a log whose second channel appears 3 times gets a verdict with exit 0, and
    now a warning on the same output."""
    lines = []
    for i in range(600):
        stamp = f"2024-05-01T12:{i // 60:02d}:{i % 60:02d}Z"
        lines.append(_nmea_line(stamp, f"HEHDT,{20.0 + 0.001 * (i % 7):.3f},T"))
        if i in (100, 101, 102):
            lines.append(_nmea_line(stamp, "INHDT,20.000,T"))
    f = tmp_path / "two.log"
    f.write_text("\n".join(lines) + "\n")
    code = cli.main(
        [
            "analyze",
            str(f),
            "--ts",
            "HEHDT",
            "--rs",
            "INHDT",
            "--sigma-max",
            "0.1",
            "--sigma-ref-max",
            "0.05",
            "--json",
            "-",
        ]
    )
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    run_warnings = " ".join(out["runs"][0]["warnings"])
    assert "only 3 samples were used" in run_warnings
    assert "pairing used only 3 of the 600 samples of the TS" in run_warnings


def test_exponential_drift_beyond_the_run_reports_the_observed_bias() -> None:
    """The issue's case: a linear drift from 0.2° to 0.3° fitted as an exponential gave a 'bias'
    of 1.26° (the asymptote). The bias is now the value at the last sample, with a warning."""
    t = np.arange(3600.0)
    drift = 0.2 + 0.1 * t / t[-1]
    rng = np.random.default_rng(5)
    run = Run("lin", t, 50.0 + drift + rng.normal(0, 0.005, t.size), np.full(t.size, 50.0))
    r = analyze_run(run, _settings(detrend="exp"))
    params = r.preprocessing.detrend_params
    assert params["tau_s"] > 3600 / 3
    assert params["a"] > 0.5  # the asymptote is far outside the data, as the issue found
    assert r.mean == pytest.approx(0.3, abs=2e-3)
    assert params["bias_at_s"] == pytest.approx(3599.0)
    assert any("not well inside the run" in w for w in r.warnings)


def test_exponential_drift_inside_the_run_is_unchanged_and_quiet() -> None:
    t = np.arange(0, 7200.0, 0.5)
    rng = np.random.default_rng(6)
    x = -0.1 + 0.8 * np.exp(-t / 600.0) + rng.normal(0, 0.02, t.size)
    r = analyze_run(Run("e", t, np.mod(10 + x, 360), np.full(t.size, 10.0)), _settings(detrend="exp"))
    # The value at the last sample is the asymptote to within 0.8·e^-12.
    assert r.mean == pytest.approx(-0.1, abs=2e-3)
    assert not any("not well inside" in w for w in r.warnings)
