"""Noise of x by time scale (issue 25, item 4): the overlapping Allan deviation of a run's x,
computed by allantools, its intervals, the dominant noise and the run warning it gives."""

from __future__ import annotations

import json
import math

import allantools as at
import numpy as np
import pytest
from scipy import stats

from heading_gui.analysis import Norms, Settings, analyze_trial
from heading_gui.analysis.noise import (
    CI_LEVEL,
    FULL_RESOLUTION_MAX,
    NO_NOISE,
    OVERLAPS_KEPT,
    SCHULER_PERIOD_S,
    allan_noise,
    attach_noise,
    block_means,
    noise_of,
    pending_runs,
)
from heading_gui.analysis.run import Run

RATE = 10.0


def _settings() -> Settings:
    return Settings(norms=Norms(sigma_max=0.1, sigma_ref_max=0.08), m=0.7)


def _run(name: str, x: np.ndarray, rate: float = RATE) -> Run:
    t = np.arange(x.size) / rate
    rs = np.full(x.size, 100.0)
    return Run(name, t, np.mod(rs + x, 360.0), rs)


def _flicker(n: int, seed: int) -> np.ndarray:
    # Kasdin's generator in allantools: b is the exponent of the series' own PSD, f^-1 here
    np.random.seed(seed)  # noqa: NPY002 - the generator draws from numpy's global state
    gen = at.Noise(nr=n, qd=1e-4, b=-1)
    gen.generateNoise()
    return np.asarray(gen.time_series)


def test_adev_equals_allantools_own_on_the_same_x():
    x = np.random.default_rng(1).normal(0.0, 0.05, 30_000)
    nr = allan_noise(x, RATE)
    # octave τ from 1/rate to a third of the run, by hand
    m = [2**k for k in range(40) if 2**k <= x.size // 3]
    assert nr.taus == pytest.approx([k / RATE for k in m], rel=1e-12)
    taus, dev, _, _ = at.oadev(x, rate=RATE, data_type="freq", taus=np.array(nr.taus))
    assert np.allclose(taus, nr.taus)
    assert np.max(np.abs(np.array(nr.adev) / dev - 1.0)) < 1e-6
    # and the ADEV at τ0 of white x is its standard deviation (σ²_A(τ0) = σ² for white "freq" data)
    assert nr.adev[0] == pytest.approx(np.std(x), rel=0.02)


def test_intervals_are_allantools_chi_square_intervals_from_greenhall_edf():
    x = np.random.default_rng(2).normal(0.0, 1.0, 20_000)
    nr = allan_noise(x, RATE)
    for k, tau in enumerate(nr.taus):
        m = round(tau * RATE)
        edf = at.edf_greenhall(alpha=nr.alphas[k], d=2, m=m, N=x.size + 1, overlapping=True, modified=False)
        assert nr.edf[k] == pytest.approx(edf, rel=1e-12)
        # NIST SP 1065 eqn (45), by hand with scipy's χ²
        lo_q, hi_q = (1 - CI_LEVEL) / 2, 1 - (1 - CI_LEVEL) / 2
        dev = nr.adev[k]
        assert nr.adev_lo[k] == pytest.approx(dev * math.sqrt(edf / stats.chi2.ppf(hi_q, edf)), rel=1e-9)
        assert nr.adev_hi[k] == pytest.approx(dev * math.sqrt(edf / stats.chi2.ppf(lo_q, edf)), rel=1e-9)
        assert nr.adev_lo[k] < dev < nr.adev_hi[k]


def test_a_long_run_is_decimated_only_where_enough_overlaps_remain():
    n = FULL_RESOLUTION_MAX + 100_000
    x = np.random.default_rng(3).normal(0.0, 1.0, n)
    nr = allan_noise(x, RATE)
    _, full, _, _ = at.oadev(x, rate=RATE, data_type="freq", taus=np.array(nr.taus))
    assert "block averages" in nr.method
    half = (np.array(nr.adev_hi) - np.array(nr.adev_lo)) / 2
    for k, tau in enumerate(nr.taus):
        m = round(tau * RATE)
        if m < 2 * OVERLAPS_KEPT:  # full resolution: allantools' value itself
            assert nr.adev[k] == pytest.approx(full[k], rel=1e-6)
            continue
        q = 2 ** math.floor(math.log2(m / OVERLAPS_KEPT))
        # exactly allantools' oadev of the q-averages (the values reported are allantools')
        y = x[: (n // q) * q].reshape(-1, q).mean(axis=1)
        _, dq, _, _ = at.oadev(y, rate=RATE / q, data_type="freq", taus=[tau])
        assert nr.adev[k] == pytest.approx(dq[0], rel=1e-6)
        # and within a small part of the interval of the full computation
        assert abs(nr.adev[k] - full[k]) < 0.5 * half[k], (tau, nr.adev[k], full[k])
    assert np.mean(np.abs(np.array(nr.adev) / full - 1)) < 0.01


def test_block_means_by_halving_are_the_block_means():
    x = np.random.default_rng(4).normal(size=1000 * 8 + 5)
    assert np.allclose(block_means(x, 8), x[:8000].reshape(-1, 8).mean(axis=1), rtol=0, atol=1e-12)


def test_white_x_is_white_and_gives_no_warning():
    x = np.random.default_rng(5).normal(0.0, 0.05, 36_000)
    trial = attach_noise(analyze_trial([_run("w", x)], _settings()))
    r = trial.runs[0]
    nr = noise_of(r)
    assert nr is not None and nr.noise_type == "white" and nr.alpha_int == 0
    assert not any("σ alone" in w for w in r.warnings)
    assert not any("σ alone" in w for w in trial.warnings)
    # white: the ADEV falls as τ^-1/2 (slope −0.5 within its scatter over three decades)
    slope = np.polyfit(np.log(nr.taus[:10]), np.log(nr.adev[:10]), 1)[0]
    assert slope == pytest.approx(-0.5, abs=0.05)


def test_a_random_walk_x_is_named_and_warned_about_in_the_run_the_trial_and_the_json():
    rng = np.random.default_rng(6)
    x = np.cumsum(rng.normal(0.0, 0.002, 36_000)) + rng.normal(0.0, 0.01, 36_000)
    white = rng.normal(0.0, 0.05, 36_000)
    trial = analyze_trial([_run("rw", x), _run("w", white)], _settings())
    assert trial.runs[0].noise is None  # not on the verdict's path
    before = len(trial.warnings)
    attach_noise(trial)
    rw = trial.run("rw")
    nr = noise_of(rw)
    assert nr.noise_type == "random walk" and nr.alpha_int <= -2
    text = [w for w in rw.warnings if "σ alone" in w]
    assert len(text) == 1 and "random walk" in text[0] and "depends on the run's length" in text[0]
    assert trial.warnings[before:] == (f"run rw: {text[0]}",)
    # a random walk grows as τ^+1/2 at long τ
    slope = np.polyfit(np.log(nr.taus[-6:]), np.log(nr.adev[-6:]), 1)[0]
    assert 0.3 < slope < 0.7
    blob = json.loads(json.dumps(trial.to_dict(), allow_nan=False))
    j = blob["runs"][0]["noise"]
    assert {"taus", "adev", "adev_lo", "adev_hi", "alpha", "noise_type", "method"} <= set(j)
    assert j["noise_type"] == "random walk" and j["adev"] == pytest.approx(list(nr.adev))
    assert blob["runs"][1]["noise"]["noise_type"] == "white"
    assert any("σ alone" in w for w in blob["warnings"])
    # attached once: a second call changes nothing
    attach_noise(trial)
    assert len([w for w in trial.run("rw").warnings if "σ alone" in w]) == 1
    assert pending_runs(trial) == []


def test_flicker_x_is_flicker_mostly_and_never_white():
    # Riley's lag-1 identification tells flicker from a random walk less surely than from white
    # noise: over 20 simulated flicker runs most are "flicker", the rest "random walk", none white
    names = [allan_noise(_flicker(2**14, seed), RATE).noise_type for seed in range(20)]
    assert names.count("white") == 0
    assert names.count("flicker") >= 11, names
    # flicker's ADEV is flat: slope about 0
    nr = allan_noise(_flicker(2**15, 99), RATE)
    slope = np.polyfit(np.log(nr.taus[2:-2]), np.log(nr.adev[2:-2]), 1)[0]
    assert abs(slope) < 0.2


def test_a_run_too_short_for_a_noise_analysis_has_none_and_json_null():
    x = np.random.default_rng(7).normal(0.0, 0.05, 60)
    trial = attach_noise(analyze_trial([_run("s", x)], _settings()))
    assert trial.runs[0].noise is NO_NOISE and noise_of(trial.runs[0]) is None
    assert trial.to_dict()["runs"][0]["noise"] is None


def test_gaps_are_said_in_the_method():
    x = np.random.default_rng(8).normal(0.0, 0.05, 5000)
    t = np.arange(x.size) / RATE
    t[2500:] += 100.0  # one gap of 100 s
    rs = np.full(x.size, 10.0)
    trial = attach_noise(analyze_trial([Run("g", t, rs + x, rs)], _settings()))
    nr = noise_of(trial.runs[0])
    assert nr.gaps == 1 and "1 gap(s) in time closed up" in nr.method
    assert nr.rate == pytest.approx(RATE)


def test_schuler_period():
    # 2π·√(R/g) with R = 6 371 km, g = 9.81 m/s²: 84.4 min
    assert 2 * math.pi * math.sqrt(6.371e6 / 9.81) == pytest.approx(SCHULER_PERIOD_S, rel=2e-3)


# --------------------------------------------------------------------------------------------
# The Noise tab (pytest-qt, offscreen)
# --------------------------------------------------------------------------------------------

OUTPUT = __import__("pathlib").Path(__file__).parent / "output"


def _log_points(item) -> tuple[np.ndarray, np.ndarray]:
    # PlotDataItem.getData() gives the displayed (log10) data in log mode
    x, y = item.getData()
    return np.asarray(x), np.asarray(y)


def test_noise_tab_draws_the_results_values(qtbot):
    from heading_gui.ui.noise_plot import NoisePlot

    rng = np.random.default_rng(9)
    x = np.cumsum(rng.normal(0.0, 0.002, 72_000)) + rng.normal(0.0, 0.01, 72_000)  # 2 h at 10 Hz
    trial = analyze_trial([_run("rw", x)], _settings())
    r = trial.runs[0]
    plot = NoisePlot()
    qtbot.addWidget(plot)
    plot.resize(900, 500)
    plot.show()
    plot.set_result(r, trial.settings)
    assert plot.shown is None and "computing" in plot.plot_item.titleLabel.text
    attach_noise(trial)
    plot.set_result(r, trial.settings)
    nr = r.noise
    assert plot.shown is nr
    px, py = _log_points(plot.adev_curve)
    assert np.allclose(px, np.log10(nr.taus)) and np.allclose(py, np.log10(nr.adev))
    ex, ey = _log_points(plot.error_bars)
    assert np.allclose(ex, np.log10(np.repeat(nr.taus, 2)))
    assert np.allclose(ey[0::2], np.log10(nr.adev_lo)) and np.allclose(ey[1::2], np.log10(nr.adev_hi))
    # the guides' slopes on the log–log axes are −1/2, 0, +1/2: white through the first point, the
    # others through the smallest ADEV of the first two thirds of the τ
    k_min = int(np.argmin(nr.adev[: 2 * len(nr.adev) // 3]))
    for name, slope, k in (("white", -0.5, 0), ("flicker", 0.0, k_min), ("random walk", 0.5, k_min)):
        gx, gy = _log_points(plot.guides[name])
        assert gx[0] == pytest.approx(math.log10(nr.taus[k]))
        assert gy[0] == pytest.approx(math.log10(nr.adev[k]))
        assert (gy[-1] - gy[0]) / (gx[-1] - gx[0]) == pytest.approx(slope, abs=1e-9)
    # 2 h: the longest τ (2 400 s) is short of the Schuler period (5 064 s)
    assert plot.schuler_line.value() == pytest.approx(math.log10(SCHULER_PERIOD_S))
    assert not plot.schuler_visible and "beyond this run's longest τ" in plot.readout.text()
    assert "random walk" in plot.plot_item.titleLabel.text and "σ alone" in plot.readout.text()


def test_noise_tab_marks_the_schuler_period_on_a_long_run(qtbot):
    from heading_gui.ui.noise_plot import NoisePlot

    # 8 h at 1 Hz: the longest octave τ is 8 192 s (a third of the run is 9 600 s)
    x = np.random.default_rng(10).normal(0.0, 0.05, 8 * 3600)
    trial = attach_noise(analyze_trial([_run("long", x, rate=1.0)], _settings()))
    plot = NoisePlot()
    qtbot.addWidget(plot)
    plot.set_result(trial.runs[0], trial.settings)
    assert plot.shown.taus[-1] > SCHULER_PERIOD_S
    assert plot.schuler_visible and plot.schuler_line.isVisible()


def test_window_shows_the_verdict_first_then_the_noise(qtbot, monkeypatch):
    from PySide6.QtWidgets import QApplication

    from heading_gui.ui import dialogs
    from heading_gui.ui.mainwindow import MainWindow

    monkeypatch.setattr(MainWindow, "_maybe_save", lambda self: True)
    monkeypatch.setattr(dialogs, "show_error", lambda *a, **k: pytest.fail(f"error dialog: {a[1:]}"))
    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    seen: list[tuple[str, bool]] = []
    w.analysis.result_ready.connect(lambda res, _req: seen.append(("verdict", res.runs[0].noise is None)))
    w.analysis.noise_ready.connect(lambda res: seen.append(("noise", res.runs[0].noise is not None)))
    assert w.open_demo()
    qtbot.waitUntil(lambda: not w.busy and w.result is not None and w.plots_current, timeout=60_000)
    qtbot.waitUntil(lambda: w.analysis.noise_generation == w.analysis.generation, timeout=60_000)
    # the verdict was delivered without the noise, the noise after it
    assert seen[0] == ("verdict", True) and ("noise", True) in seen
    assert seen.index(("noise", True)) > 0
    res = w.result
    w.runs_panel.select("run4")
    qtbot.waitUntil(lambda: w.plot_panel.noise.shown is res.run("run4").noise)
    w.plot_panel.setCurrentIndex(w.plot_panel.TAB_NAMES.index("Noise"))
    QApplication.processEvents()
    nr = res.run("run4").noise
    px, py = _log_points(w.plot_panel.noise.adev_curve)
    assert np.allclose(10**px, nr.taus) and np.allclose(10**py, nr.adev)
    # the demo's run4 wanders (its GOOD carries a large risk): a random walk, warned about
    assert nr.noise_type == "random walk"
    html = w.results_panel.diagnostics.toPlainText()
    assert "σ alone" in html and "Noise by time scale" in html
    # the paper's verdict of the demo is unchanged by the noise
    assert [r.verdict.value for r in res.runs] == ["good", "undecided", "bad", "good"]
    OUTPUT.mkdir(exist_ok=True)
    w.plot_panel.noise.save_png(OUTPUT / "noise_tab_demo_run4.png")
    w.grab().save(str(OUTPUT / "window_noise_tab.png"))


# --------------------------------------------------------------------------------------------
# CLI and protocol
# --------------------------------------------------------------------------------------------


def _write_csv(path, x: np.ndarray, rate: float = RATE) -> None:
    t = np.arange(x.size) / rate
    rs = np.full(x.size, 100.0)
    np.savetxt(
        path, np.column_stack([t, np.mod(rs + x, 360.0), rs]), delimiter=",", header="t,ts,rs", comments=""
    )


def test_cli_json_and_text_carry_the_noise_and_its_warning(tmp_path, capsys):
    from heading_gui.cli import main

    rng = np.random.default_rng(11)
    _write_csv(tmp_path / "rw.csv", np.cumsum(rng.normal(0.0, 0.002, 20_000)) + rng.normal(0.0, 0.01, 20_000))
    _write_csv(tmp_path / "w.csv", rng.normal(0.0, 0.05, 20_000))
    args = ["analyze", str(tmp_path / "rw.csv"), str(tmp_path / "w.csv"), "--sigma-max", "0.1"]
    args += ["--sigma-ref-max", "0.08", "--time", "t", "--ts", "ts", "--rs", "rs"]
    assert main([*args, "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    noise = {r["name"]: r["noise"] for r in d["runs"]}
    assert noise["rw"]["noise_type"] == "random walk" and noise["w"]["noise_type"] == "white"
    x = np.loadtxt(tmp_path / "rw.csv", delimiter=",", skiprows=1)
    _, dev, _, _ = at.oadev(x[:, 1] - x[:, 2], rate=RATE, data_type="freq", taus=noise["rw"]["taus"])
    assert np.max(np.abs(np.array(noise["rw"]["adev"]) / dev - 1)) < 1e-6
    assert any(w.startswith("run rw:") and "σ alone" in w for w in d["warnings"])
    assert not any(w.startswith("run w:") and "σ alone" in w for w in d["warnings"])
    assert main(args) == 0
    assert "random walk noise" in capsys.readouterr().out


def test_protocol_has_a_noise_figure_in_each_run_section(qapp, tmp_path):
    import re
    import shutil
    import subprocess

    import pypdf

    from heading_gui.report.protocol import write_protocol_pdf

    rng = np.random.default_rng(12)
    rw = np.cumsum(rng.normal(0.0, 0.002, 36_000)) + rng.normal(0.0, 0.01, 36_000)
    trial = analyze_trial([_run("rw", rw), _run("w", rng.normal(0.0, 0.05, 36_000))], _settings())
    out = write_protocol_pdf(tmp_path / "noise.pdf", trial, None)
    assert noise_of(trial.run("rw")) is not None  # the protocol computed what the window had not
    pages = [re.sub(r"\s+", " ", p.extract_text()) for p in pypdf.PdfReader(out).pages]
    text = " ".join(pages)
    for name, kind in (("rw", "random walk"), ("w", "white")):
        m = re.search(
            rf"Figure (\d+)\. Noise of x by time scale, run {name}: .*? Dominant noise {kind}", text
        )
        assert m, name
    assert "cannot be compared by σ alone" in text
    exe = shutil.which("pdftoppm")
    if exe is not None:  # for a human look, not an assertion
        OUTPUT.mkdir(exist_ok=True)
        page = next(i for i, p in enumerate(pages, 1) if "Noise of x by time scale, run rw" in p)
        args = [
            exe,
            "-r",
            "60",
            "-f",
            str(page),
            "-l",
            str(page),
            "-png",
            str(out),
            str(OUTPUT / "noise_protocol"),
        ]
        subprocess.run(args, check=True, timeout=120)


def test_a_constant_x_or_a_failure_never_fails_the_verdict_and_a_failure_is_said(monkeypatch):
    const = np.zeros(5000)
    trial = attach_noise(analyze_trial([_run("c", const)], _settings()))
    r = trial.runs[0]
    assert noise_of(r) is None and "constant" in r.noise.reason
    assert trial.to_dict()["runs"][0]["noise"] is None
    assert not any("Allan" in w for w in r.warnings)

    def broken(*_a, **_k):
        raise ValueError("cannot convert float NaN to integer")

    monkeypatch.setattr(at, "autocorr_noise_id", broken)
    x = np.random.default_rng(13).normal(0.0, 0.05, 5000)
    trial = attach_noise(analyze_trial([_run("f", x)], _settings()))
    r = trial.runs[0]
    assert noise_of(r) is None and r.noise.failed
    said = [w for w in r.warnings if "Allan deviation of x could not be computed" in w]
    assert len(said) == 1 and "NaN" in said[0]
    assert trial.warnings[-1] == f"run f: {said[0]}"
    assert r.verdict.value in ("good", "undecided", "bad")
