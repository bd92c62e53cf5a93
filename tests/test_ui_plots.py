"""The plot widgets draw exactly what the analysis decided (bands, marked samples, trim, verdicts),
switch time axes, report a dragged trim and save PNGs. Pictures go to tests/output/ for a look."""

from __future__ import annotations

import dataclasses
import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtCore, QtGui, QtWidgets
from scipy import stats

from heading_gui.analysis.kfactor import composition_pdf, composition_ppf
from heading_gui.analysis.method import analyze_trial
from heading_gui.analysis.settings import Settings
from heading_gui.analysis.simulate import DEMO_SETTINGS, demo_runs
from heading_gui.ui import plots_common as pc
from heading_gui.ui.plots import (
    MAX_QQ_POINTS,
    DifferencePlot,
    HeadingsPlot,
    HistogramPlot,
    OverviewPlot,
    PlotPanel,
    QQPlot,
)

OUTPUT = Path(__file__).parent / "output"
# demo_runs(scale=0.2) lasts 720 s, all of it inside DEMO_SETTINGS' 900 s trim (the analysis then
# refuses the run); at 0.5 each run keeps 900 s and the demo's GOOD / UNDECIDED / BAD verdicts.
SCALE = 0.5
EXCLUDED = ((1200.0, 1320.0),)


@pytest.fixture(scope="module")
def settings() -> Settings:
    return Settings.from_dict(DEMO_SETTINGS)


@pytest.fixture(scope="module")
def trial(settings):
    runs = demo_runs(scale=SCALE)
    # One excluded interval in run2, so the shading and the line break are exercised too.
    runs[1] = dataclasses.replace(runs[1], excluded=EXCLUDED)
    return analyze_trial(runs, settings)


@pytest.fixture
def shown(qtbot):
    """Add a widget, show it at a fixed size and wait until it is exposed."""

    def _show(widget: QtWidgets.QWidget, size: tuple[int, int] = (1200, 700)) -> QtWidgets.QWidget:
        qtbot.addWidget(widget)
        widget.resize(*size)
        widget.show()
        qtbot.waitExposed(widget)
        QtWidgets.QApplication.processEvents()
        return widget

    return _show


def _save(widget, name: str) -> Path:
    OUTPUT.mkdir(exist_ok=True)
    QtWidgets.QApplication.processEvents()
    return widget.save_png(OUTPUT / name)


# --- DifferencePlot ------------------------------------------------------------------------------


def test_trial_fixture_has_the_demo_verdicts(trial):
    assert [r.verdict.label for r in trial.runs] == ["GOOD", "UNDECIDED", "BAD", "GOOD"]


@pytest.mark.parametrize("i", [0, 1, 2])
def test_band_lines_are_the_analysis_limits(shown, trial, settings, i):
    r = trial.runs[i]
    w = shown(DifferencePlot())
    w.set_result(r, settings)
    c6 = r.criterion6
    c = c6.center
    assert w.center_line.value() == c
    assert w.band_star_upper.value() == c + c6.limit_star
    assert w.band_star_lower.value() == c - c6.limit_star
    assert w.band_star_star_upper.value() == c + c6.limit_star_star
    assert w.band_star_star_lower.value() == c - c6.limit_star_star
    for ln in (w.center_line, w.band_star_upper, w.band_star_star_lower):
        assert ln.isVisible() and ln.angle == 0
    # Labels carry the limit and its unit.
    assert w.band_star_upper.label.format == f"(*) c + L*, L* = {pc.fmt_value(c6.limit_star, 'deg')}"
    assert "°" in w.band_star_star_upper.label.format
    assert "[°]" in w.plot_item.getAxis("left").labelText
    assert "h:mm:ss" in w.plot_item.getAxis("bottom").labelText


@pytest.mark.parametrize("i", [0, 1, 2])
def test_marked_samples_are_exactly_those_beyond_band_star_star(shown, trial, settings, i):
    r = trial.runs[i]
    w = shown(DifferencePlot())
    w.set_result(r, settings)
    c6 = r.criterion6
    t, x = r.series.t, r.series.x
    dev = np.abs(x - c6.center)
    assert not w.highlight_capped
    assert w.highlight_total == w.highlight_drawn == c6.n_plus_plus
    ts_star, xs_star = w.beyond_star.getData()
    ts_only, xs_only = w.beyond_star_star_only.getData()
    assert ts_star.size == c6.n_plus  # beyond L*: the n+ of criterion (6)
    assert ts_star.size + ts_only.size == c6.n_plus_plus
    marked = np.sort(np.concatenate([ts_star, ts_only]))
    np.testing.assert_array_equal(marked, t[dev > c6.limit_star_star])
    np.testing.assert_array_equal(np.sort(ts_star), t[dev > c6.limit_star])
    # The marks sit on the samples themselves.
    np.testing.assert_array_equal(xs_star, x[dev > c6.limit_star])
    only = (dev > c6.limit_star_star) & (dev <= c6.limit_star)
    np.testing.assert_array_equal(xs_only, x[only])


def test_marks_are_capped_with_a_tooltip(shown, trial, settings):
    r = trial.runs[2]
    w = shown(DifferencePlot(max_highlight=50))
    w.set_result(r, settings)
    assert r.criterion6.n_plus_plus > 50
    assert w.highlight_capped and w.highlight_drawn == 50
    assert w.highlight_total == r.criterion6.n_plus_plus
    tip = w.plot_widget.toolTip()
    assert "only 50" in tip and str(r.criterion6.n_plus_plus) in tip.replace("\u202f", "")
    # The subset still only holds samples beyond (**).
    ts_star, _ = w.beyond_star.getData()
    ts_only, _ = w.beyond_star_star_only.getData()
    dev = np.abs(r.series.x - r.criterion6.center)
    allowed = set(r.series.t[dev > r.criterion6.limit_star_star].tolist())
    assert set(np.concatenate([ts_star, ts_only]).tolist()) <= allowed


def test_trimmed_and_excluded_intervals_are_shaded(shown, trial, settings):
    r = trial.runs[1]
    w = shown(DifferencePlot())
    w.set_result(r, settings)
    assert r.preprocessing.trim_start == 900.0
    assert w.trim_region.isVisible()
    assert tuple(w.trim_region.getRegion()) == (0.0, r.preprocessing.trim_start)
    assert not w.trim_region.movable
    assert [tuple(reg.getRegion()) for reg in w.excluded_regions] == list(EXCLUDED)
    assert all(not reg.movable for reg in w.excluded_regions)
    # The curve is not drawn across the excluded interval.
    connect = w.curve.opts["connect"]
    assert isinstance(connect, np.ndarray)
    t = r.series.t
    i = int(np.searchsorted(t, EXCLUDED[0][0])) - 1
    assert not connect[i] and connect[:i].all() and connect[i + 1 :].all()
    # Another run: the excluded regions go away.
    w.set_result(trial.runs[0], settings)
    assert w.excluded_regions == []


def test_large_series_settings_follow_pyqtgraph_practice(shown, trial, settings):
    w = shown(DifferencePlot())
    w.set_result(trial.runs[0], settings)
    opts = w.curve.opts
    assert opts["autoDownsample"] is True and opts["downsampleMethod"] == "peak"
    assert opts["clipToView"] is True and opts["skipFiniteCheck"] is True
    assert opts["symbol"] is None
    p = w.curve.opts["pen"]
    assert p.isCosmetic() and p.widthF() == 1.0
    # The initial view starts at t = 0 so the trimmed interval shows.
    (x0, x1), _ = w.plot_item.viewRange()
    assert x0 <= 0.0 and x1 >= r_end(trial.runs[0])


def r_end(r) -> float:
    return float(r.series.t[-1])


def test_time_mode_switches_tick_strings(shown, trial, settings):
    r = trial.runs[0]
    w = shown(DifferencePlot())
    w.set_result(r, settings)
    axis = w.time_axis
    assert w.time_mode == "elapsed"
    assert axis.tickStrings([3600.0], 1.0, 600.0) == ["01:00:00"]
    assert axis.tickStrings([0.5], 1.0, 0.1) == ["00:00:00.5"]
    w.set_time_mode("clock")
    assert w.time_mode == "clock"
    expected = datetime.fromtimestamp(r.series.epoch0 + 3600.0, tz=UTC).strftime("%H:%M:%S")
    assert axis.tickStrings([3600.0], 1.0, 600.0) == [expected]
    assert expected == "09:00:00"  # the demo starts at 2024-05-01 08:00:00 UTC
    assert "UTC" in w.plot_item.getAxis("bottom").labelText
    assert "UTC" in w.readout_text(3600.0, 0.1)
    w.set_time_mode("elapsed")
    assert axis.tickStrings([3600.0], 1.0, 600.0) == ["01:00:00"]
    # Without an epoch "clock" falls back to elapsed.
    no_clock = dataclasses.replace(r, series=dataclasses.replace(r.series, epoch0=None))
    w.set_result(no_clock, settings)
    w.set_time_mode("clock")
    assert w.time_mode == "elapsed"
    assert axis.tickStrings([3600.0], 1.0, 600.0) == ["01:00:00"]
    with pytest.raises(ValueError):
        w.set_time_mode("local")  # type: ignore[arg-type]


def test_clock_ticks_fall_on_round_utc_times():
    axis = pc.TimeAxisItem()
    epoch0 = 1_714_550_407.0  # 08:00:07 UTC
    axis.set_time_mode("clock", epoch0)
    (major, off), _minor = axis.tickSpacing(0.0, 3600.0, 1200.0)
    assert major in (300.0, 600.0)
    first = off
    assert (epoch0 + first) % major == pytest.approx(0.0, abs=1e-6)
    axis.set_time_mode("elapsed", epoch0)
    (major_e, off_e), _ = axis.tickSpacing(0.0, 3600.0, 1200.0)
    assert off_e == 0.0 and major_e == major


def test_time_formatting():
    assert pc.format_elapsed(3600) == "01:00:00"
    assert pc.format_elapsed(59.96, 1) == "00:01:00.0"  # rounded once, never "00:00:60.0"
    assert pc.format_elapsed(-300) == "\u221200:05:00"  # the minus sign U+2212
    assert pc.format_elapsed(90061.25, 2) == "25:01:01.25"
    assert pc.format_clock(0.0, 1_714_550_400.0) == "08:00:00"
    assert pc.format_clock(0.25, 1_714_550_400.0, 2, with_date=True) == "2024-05-01 08:00:00.25"


def _send_mouse(widget, etype, pos: QtCore.QPointF, button, buttons) -> None:
    ev = QtGui.QMouseEvent(
        etype, pos, widget.mapToGlobal(pos), button, buttons, QtCore.Qt.KeyboardModifier.NoModifier
    )
    QtWidgets.QApplication.sendEvent(widget, ev)


def test_crosshair_readout(shown, trial, settings, qtbot):
    w = shown(DifferencePlot())
    w.set_result(trial.runs[0], settings)
    text = w.readout_text(4000.0, 0.0123)
    assert text.startswith("t = 01:06:40.0 (elapsed)") and "x = 0.0123°" in text
    assert "nearest sample" in text
    # A real mouse move over the plot puts the crosshair there.
    vb = w.plot_item.vb
    target = vb.mapViewToScene(QtCore.QPointF(1500.0, float(trial.runs[0].mean)))
    pos = QtCore.QPointF(w.plot_widget.mapFromScene(target))
    none = QtCore.Qt.MouseButton.NoButton
    _send_mouse(w.plot_widget.viewport(), QtCore.QEvent.Type.MouseMove, pos, none, none)
    qtbot.waitUntil(lambda: w.vline.isVisible(), timeout=2000)
    assert w.vline.value() == pytest.approx(1500.0, abs=5.0)
    assert w.readout.text().startswith("t = 00:2")  # 00:25:00 ± a pixel


def test_dragging_the_trim_line_emits_the_new_trim(shown, trial, settings, qtbot):
    r = trial.runs[0]
    w = shown(DifferencePlot())
    w.set_result(r, settings)
    assert w.trim_line.value() == r.preprocessing.trim_start and w.trim_line.movable
    vb = w.plot_item.vb
    view = w.plot_widget
    y = float(r.mean)

    def to_viewport(t: float) -> QtCore.QPointF:
        return QtCore.QPointF(view.mapFromScene(vb.mapViewToScene(QtCore.QPointF(t, y))))

    left = QtCore.Qt.MouseButton.LeftButton
    none = QtCore.Qt.MouseButton.NoButton
    vp = view.viewport()
    start, end = to_viewport(900.0), to_viewport(1200.0)
    with qtbot.waitSignal(w.trim_region_changed, timeout=2000) as blocker:
        _send_mouse(vp, QtCore.QEvent.Type.MouseMove, start, none, none)
        _send_mouse(vp, QtCore.QEvent.Type.MouseButtonPress, start, left, left)
        for k in range(1, 11):
            # pyqtgraph's scene drops move events closer together than one display frame.
            qtbot.wait(25)
            p = start + (end - start) * (k / 10)
            _send_mouse(vp, QtCore.QEvent.Type.MouseMove, p, none, left)
        _send_mouse(vp, QtCore.QEvent.Type.MouseButtonRelease, end, left, none)
    (value,) = blocker.args
    px_per_s = (end.x() - start.x()) / 300.0
    assert value == pytest.approx(1200.0, abs=2.0 / px_per_s)
    assert value == w.trim_line.value()
    # Live feedback: the shaded trim follows the line.
    assert w.trim_region.getRegion()[1] == pytest.approx(value)


def test_setting_the_trim_line_programmatically(shown, trial, settings, qtbot):
    w = shown(DifferencePlot())
    w.set_result(trial.runs[0], settings)
    with qtbot.assertNotEmitted(w.trim_region_changed):
        w.set_trim_line(1000.0)
    assert w.trim_line.value() == 1000.0 and "00:16:40" in w.trim_line.label.format
    # The end of a drag (pyqtgraph's sigPositionChangeFinished) emits the value.
    with qtbot.waitSignal(w.trim_region_changed) as blocker:
        w.trim_line.setValue(1100.0)
        w.trim_line.sigPositionChangeFinished.emit(w.trim_line)
    assert blocker.args == [1100.0]


def test_empty_and_unloaded_results(shown, trial, settings):
    r = trial.runs[0]
    unloaded = dataclasses.replace(r, series=None)
    for cls in (DifferencePlot, HistogramPlot, HeadingsPlot, QQPlot):
        w = shown(cls())
        w.set_result(None, settings)
        w.set_result(unloaded, settings)
        w.set_result(r, settings)
        w.set_result(None, settings)
    d = shown(DifferencePlot())
    d.set_result(unloaded, settings)
    assert d.band_star_upper.value() == r.criterion6.center + r.criterion6.limit_star
    assert d.highlight_total == 0
    o = shown(OverviewPlot())
    o.set_trial(None)
    assert o.verdict_texts() == []


# --- Histogram -----------------------------------------------------------------------------------


@pytest.mark.parametrize("i", [0, 1, 2])
def test_histogram_is_a_density_with_the_fitted_model(shown, trial, settings, i):
    r = trial.runs[i]
    w = shown(HistogramPlot())
    w.set_result(r, settings)
    edges, dens = w.hist_edges, w.hist_density
    integral = float(np.sum(dens * np.diff(edges)))
    assert integral == pytest.approx(1.0 - w.n_outside / r.n, abs=1e-12)
    assert integral == pytest.approx(1.0, abs=1e-3)
    xs, ys = w.bars.getData()
    np.testing.assert_array_equal(xs, edges)
    np.testing.assert_array_equal(ys, dens)
    gx, gy = w.model_curve.getData()
    e = settings.effective()
    np.testing.assert_allclose(
        gy,
        composition_pdf(gx - r.mean, settings.ts_model, r.sigma_ts, settings.rs_model, e.sigma_ref),
        rtol=1e-12,
    )
    nx, ny = w.normal_curve.getData()
    np.testing.assert_allclose(ny, stats.norm.pdf(nx, loc=r.mean, scale=r.std), rtol=1e-12)
    c6 = r.criterion6
    assert w.band_star_upper.value() == c6.center + c6.limit_star
    assert w.band_star_lower.value() == c6.center - c6.limit_star
    assert w.band_star_star_upper.value() == c6.center + c6.limit_star_star
    assert w.band_star_star_lower.value() == c6.center - c6.limit_star_star
    assert w.center_line.value() == c6.center
    assert "[1/°]" in w.plot_item.getAxis("left").labelText
    assert "[°]" in w.plot_item.getAxis("bottom").labelText


def test_histogram_with_a_uniform_model(shown, trial, settings):
    st = settings.with_changes(ts_model="uniform")
    runs = demo_runs(scale=SCALE)
    r = analyze_trial(runs[:1], st).runs[0]
    w = shown(HistogramPlot())
    w.set_result(r, st)
    gx, gy = w.model_curve.getData()
    np.testing.assert_allclose(
        gy,
        composition_pdf(gx - r.mean, "uniform", r.sigma_ts, "normal", st.effective().sigma_ref),
        rtol=1e-12,
    )
    assert "U∗N" in w.legend.getLabel(w.model_curve).text


# --- Headings ------------------------------------------------------------------------------------


def test_headings_have_no_wrap_strokes(shown, trial, settings, qtbot):
    w = shown(HeadingsPlot())
    total_wraps = 0
    for r in trial.runs:
        w.set_result(r, settings)
        qtbot.waitUntil(lambda: not w.rs_pending, timeout=5000)  # the RS curve follows one event later
        for curve, raw in ((w.ts_curve, r.series.ts), (w.rs_curve, r.series.rs)):
            t, y = curve.getOriginalDataset()
            assert np.all(np.diff(t) >= 0)  # clipToView needs a sorted x
            finite = np.isfinite(y)
            # Neighbouring finite samples never jump by more than 180°: every wrap is a NaN break.
            both = finite[1:] & finite[:-1]
            assert np.all(np.abs(np.diff(y))[both] <= 180.0)
            wraps = int(np.count_nonzero(np.abs(np.diff(raw)) > 180.0))
            total_wraps += wraps
            assert np.count_nonzero(~finite) >= wraps
            np.testing.assert_array_equal(y[finite], raw)  # every sample drawn, none altered
            assert curve.opts["connect"] == "finite"
            assert curve.opts["autoDownsample"] and curve.opts["clipToView"]
    assert total_wraps > 0  # the demo crosses north
    names = [lab.text for _, lab in w.plot_item.legend.items]
    assert names == ["TS", "RS"]
    w.set_result(trial.runs[1], settings)
    assert tuple(w.trim_region.getRegion()) == (0.0, 900.0)
    assert [tuple(reg.getRegion()) for reg in w.excluded_regions] == list(EXCLUDED)
    t, y = w.ts_curve.getOriginalDataset()
    i = int(np.searchsorted(t, EXCLUDED[0][1]))
    assert np.isnan(y[i])  # the line breaks across the excluded interval
    assert "[°]" in w.plot_item.getAxis("left").labelText
    w.set_time_mode("clock")
    assert w.time_axis.tickStrings([3600.0], 1.0, 600.0) == ["09:00:00"]


# --- Q-Q -----------------------------------------------------------------------------------------


def test_qq_against_the_normal_model(shown, trial, settings):
    r = trial.runs[2]
    w = shown(QQPlot())
    w.set_result(r, settings)
    mq, sq = w.model_quantiles, w.sample_quantiles
    assert mq.size == sq.size == min(MAX_QQ_POINTS, r.n)
    u = (np.arange(mq.size) + 0.5) / mq.size
    np.testing.assert_allclose(
        mq, stats.norm.ppf(u, scale=math.hypot(r.sigma_ts, settings.effective().sigma_ref))
    )
    np.testing.assert_allclose(sq, np.quantile(r.series.x, u) - r.mean, atol=1e-12)
    assert np.all(np.diff(sq) >= 0)
    ix, iy = w.identity_line.getData()
    np.testing.assert_array_equal(ix, iy)
    assert ix[0] <= mq[0] and ix[-1] >= mq[-1]
    assert "[°]" in w.plot_item.getAxis("left").labelText and "[°]" in w.plot_item.getAxis("bottom").labelText


def test_qq_against_a_composition_model(shown, settings):
    st = settings.with_changes(ts_model="uniform")
    r = analyze_trial(demo_runs(scale=SCALE)[:1], st).runs[0]
    w = shown(QQPlot())
    w.set_result(r, st)
    mq = w.model_quantiles
    u = (np.arange(mq.size) + 0.5) / mq.size
    sig_ref = st.effective().sigma_ref
    pick = np.array([0, 10, mq.size // 2, mq.size - 7, mq.size - 1])
    np.testing.assert_allclose(
        mq[pick], composition_ppf(u[pick], "uniform", r.sigma_ts, "normal", sig_ref), rtol=1e-9
    )
    np.testing.assert_allclose(mq, -mq[::-1], rtol=1e-12)


# --- Overview ------------------------------------------------------------------------------------


def test_overview_has_one_entry_per_run_with_verdict_labels(shown, trial, settings):
    w = shown(OverviewPlot())
    w.set_trial(trial)
    names = [r.name for r in trial.runs]
    assert w.run_names == names
    assert w.verdict_texts() == [r.verdict.label for r in trial.runs] == ["GOOD", "UNDECIDED", "BAD", "GOOD"]
    assert len(w.error_bars) == len(trial.runs)
    np.testing.assert_array_equal(w.bars.opts["height"], [r.sigma_ts for r in trial.runs])
    for eb, r in zip(w.error_bars, trial.runs, strict=True):
        cl = r.confidence_limits
        assert eb.opts["y"][0] == cl.center
        assert eb.opts["y"][0] + eb.opts["top"][0] == pytest.approx(cl.up, abs=1e-15)
        assert eb.opts["y"][0] - eb.opts["bottom"][0] == pytest.approx(cl.low, abs=1e-15)
    sigma_max = settings.effective().sigma_max
    k = trial.runs[0].confidence_limits.k
    assert w.sigma_max_line.value() == sigma_max
    assert w.k_sigma_upper.value() == k * sigma_max and w.k_sigma_lower.value() == -k * sigma_max
    ticks = w.plot_item.getAxis("bottom")._tickLevels[0]
    assert [name for _, name in ticks] == names
    legend = [lab.text for _, lab in w.legend.items]
    assert {"GOOD", "UNDECIDED", "BAD"} <= set(legend)
    # Colour per verdict as well as the text.
    fills = [lab.fill.color().name().upper() for lab in w.verdict_labels]
    assert fills == [pc.VERDICT_COLORS[r.verdict].upper() for r in trial.runs]
    w.set_trial(None)
    assert w.verdict_texts() == [] and w.run_names == []


# --- Panel, PNGs ---------------------------------------------------------------------------------


def test_panel_tabs_lazy_refresh_and_forwarding(shown, trial, settings, qtbot):
    p = shown(PlotPanel(), (1400, 850))
    assert [p.tabText(i) for i in range(p.count())] == [
        "Differences",
        "Histogram",
        "Headings",
        "Q-Q",
        "Overview",
        "Decision risk",
        "Noise",
    ]
    r = trial.runs[2]
    p.set_result(r, settings)
    p.set_trial(trial)
    assert p.differences.band_star_upper.value() == r.criterion6.center + r.criterion6.limit_star
    assert p.histogram.hist_edges.size == 0  # hidden: refreshed when shown
    p.setCurrentIndex(1)
    assert p.histogram.hist_edges.size > 0
    p.refresh_all()
    qtbot.waitUntil(lambda: not p.headings.rs_pending, timeout=5000)
    assert p.qq.model_quantiles.size > 0 and p.headings.ts_curve.getData()[0] is not None
    assert p.headings.rs_curve.getData()[0] is not None
    assert p.overview.verdict_texts() == ["GOOD", "UNDECIDED", "BAD", "GOOD"]
    p.set_time_mode("clock")
    assert p.differences.time_mode == p.headings.time_mode == "clock"
    with qtbot.waitSignal(p.trim_region_changed) as blocker:
        p.differences.trim_line.setValue(950.0)
        p.differences.trim_line.sigPositionChangeFinished.emit(p.differences.trim_line)
    assert blocker.args == [950.0]
    # Zoom in the differences, switch to headings: the same interval shows.
    p.setCurrentIndex(0)
    p.differences.plot_item.setXRange(1000.0, 1100.0, padding=0.0)
    p.setCurrentIndex(2)
    x0, x1 = p.headings.plot_item.viewRange()[0]
    assert (x0, x1) == pytest.approx((1000.0, 1100.0))


def test_save_png_writes_a_loadable_picture(shown, trial, settings, tmp_path):
    p = shown(PlotPanel(), (1300, 800))
    p.set_result(trial.runs[0], settings)
    p.set_trial(trial)
    for i in range(p.count()):
        p.setCurrentIndex(i)
        QtWidgets.QApplication.processEvents()
        out = p.save_png(tmp_path / f"tab{i}.png")
        img = QtGui.QImage(str(out))
        assert not img.isNull()
        pw = p.current_plot().plot_widget
        dpr = pw.devicePixelRatioF()
        assert (img.width(), img.height()) == (round(pw.width() * dpr), round(pw.height() * dpr))
    # No temp files left next to it; an existing file is replaced.
    out = p.save_png(tmp_path / "tab0.png")
    assert sorted(f.name for f in tmp_path.iterdir()) == sorted(f"tab{i}.png" for i in range(p.count()))
    wide = p.save_png(tmp_path / "wide.png", width=1600)
    assert QtGui.QImage(str(wide)).width() == 1600
    with pytest.raises(OSError):
        p.save_png(tmp_path / "missing-folder" / "x.png")


def test_render_every_widget_to_png(shown, trial, settings):
    """Pictures for a human look (tests/output/, git-ignored)."""
    r = trial.runs[2]
    d = shown(DifferencePlot(), (1400, 800))
    d.set_result(r, settings)
    _save(d, "plot_differences.png")
    d.set_result(trial.runs[1], settings)  # with an excluded interval
    d.set_time_mode("clock")
    _save(d, "plot_differences_clock_excluded.png")
    d.plot_item.setXRange(1500.0, 1560.0, padding=0.0)
    _save(d, "plot_differences_zoom.png")
    h = shown(HistogramPlot(), (1200, 750))
    h.set_result(r, settings)
    _save(h, "plot_histogram.png")
    hd = shown(HeadingsPlot(), (1400, 750))
    hd.set_result(trial.runs[1], settings)
    _save(hd, "plot_headings.png")
    q = shown(QQPlot(), (1000, 800))
    q.set_result(r, settings)
    _save(q, "plot_qq.png")
    o = shown(OverviewPlot(), (1200, 750))
    o.set_trial(trial)
    _save(o, "plot_overview.png")
    for name in (
        "plot_differences.png",
        "plot_differences_clock_excluded.png",
        "plot_differences_zoom.png",
        "plot_histogram.png",
        "plot_headings.png",
        "plot_qq.png",
        "plot_overview.png",
    ):
        assert not QtGui.QImage(str(OUTPUT / name)).isNull()


def test_helpers():
    t = np.arange(10.0)
    c = pc.gap_connect(t, ((3.5, 5.5),))
    assert isinstance(c, np.ndarray) and c.tolist() == [True] * 3 + [False] * 3 + [True] * 4
    assert pc.gap_connect(t, ()) == "all"
    tt, yy = pc.break_wraps(np.arange(4.0), np.array([358.0, 359.5, 0.5, 1.0]))
    assert np.isnan(yy[2]) and tt.tolist() == [0.0, 1.0, 2.0, 2.0, 3.0]
    idx = np.arange(100)
    assert pc.even_subset(idx, 10).size == 10 and pc.even_subset(idx, 10)[[0, -1]].tolist() == [0, 99]
    assert pc.fmt_value(0.380056, "deg") == "0.3801°" and pc.fmt_value(1.5, "mrad") == "1.5 mrad"


def test_plot_data_by_blocks_equal_the_whole_array_formulas(settings: Settings) -> None:
    """The out-of-band samples and the wrap breaks are found by blocks (issue 14: no full-size
    temporaries); the sets are those of the whole-array formulas, across block edges too."""
    from heading_gui.analysis.run import Run
    from heading_gui.ui.plots import prepare_difference_data

    rng = np.random.default_rng(11)
    n = 3 * (1 << 16) + 17
    t = np.arange(n) * 0.1
    rs = rng.uniform(0.0, 360.0, 1) + np.cumsum(rng.normal(0.0, 3.0, n))
    rs %= 360.0
    ts = (rs + rng.normal(0.0, 0.1, n)) % 360.0
    r = analyze_trial([Run("blocks", t, ts, rs)], settings).runs[0]
    d = prepare_difference_data(r)
    c6 = r.criterion6
    dev = np.abs(r.series.x - c6.center)
    inner, outer = sorted((c6.limit_star, c6.limit_star_star))
    want = np.flatnonzero(dev > inner)
    assert want.size > 100  # the bands are crossed, at many places
    np.testing.assert_array_equal(d["idx"], want)
    np.testing.assert_array_equal(d["outer"], dev[want] > outer)
    tt, hh = pc.break_wraps(t, ts)
    jumps = np.flatnonzero(np.abs(np.diff(ts)) > 180.0) + 1
    assert jumps.size > 10
    np.testing.assert_array_equal(tt, np.insert(t, jumps, t[jumps]))
    np.testing.assert_array_equal(hh, np.insert(ts, jumps, np.nan))
