"""The trial's time line (issue 12): runs dragged, split, per-sensor verdicts, save and reopen."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from test_ui_window import WAIT_MS, calls, make_window, wait_result  # noqa: F401

from heading_gui.analysis import analyze_trial
from heading_gui.analysis import split as splitting
from heading_gui.io.pairing import cut_window, load_run
from heading_gui.io.project import Project, load_project

OUTPUT = Path(__file__).parent / "output"
DEMO = Path(__file__).parents[1] / "resources" / "demo" / "demo.hgtrial"


def _save(widget, name: str) -> None:
    OUTPUT.mkdir(exist_ok=True)
    widget.grab().save(str(OUTPUT / name))


def _settle(qtbot, w) -> None:
    qtbot.waitUntil(lambda: not w.busy and w._import_job is None and not w.timeline.loading, timeout=WAIT_MS)
    qtbot.wait(50)
    qtbot.waitUntil(lambda: not w.busy, timeout=WAIT_MS)


def gap_csv(path: Path) -> Path:
    """3 h at 1 Hz with two 60 s gaps (after 3600 s and after 7200 s); the ship on 218°."""
    t = np.arange(0.0, 10800.0, 1.0)
    t = t[~(((t > 3600) & (t < 3661)) | ((t > 7200) & (t < 7261)))]
    rng = np.random.default_rng(7)
    rs = 218.0 + 2.0 * np.sin(t / 300.0)
    ts = rs + 0.3 + rng.normal(0.0, 0.2, t.size)
    with open(path, "w") as fh:
        fh.write("time,ts,rs\n")
        for a, b, c in zip(t, ts % 360, rs % 360, strict=True):
            fh.write(f"{a:.1f},{b:.4f},{c:.4f}\n")
    return path


@pytest.fixture
def gap_window(qtbot, calls, tmp_path):  # noqa: F811
    path = gap_csv(tmp_path / "long.csv")
    project = Project()
    project.path = tmp_path / "long.hgtrial"
    project.add_run("long", [path], {"ts": "ts", "rs": "rs"})
    project.save()
    w = make_window(qtbot)
    w.open_project(project.path)
    wait_result(qtbot, w)
    _settle(qtbot, w)
    return w, path


def test_headings_plot_fits_the_data(qtbot, gap_window):
    w, _ = gap_window
    hd = w.plot_panel.headings
    hd.set_result(w.result.runs[0], w.result.settings)
    lo, hi = hd.plot_item.viewRange()[1]
    data = np.concatenate([w.loaded[id(w.project.runs[0])].run.ts, w.loaded[id(w.project.runs[0])].run.rs])
    # the ship on 218 ± 2.5°: the axis spans the data and a margin, not 0-360°
    assert lo <= data.min() and hi >= data.max()
    assert hi - lo < 1.5 * (data.max() - data.min()) + 2.0


def test_the_time_line_legend_sits_outside_the_curves(qtbot, gap_window):
    """A run that fills the view had its curves' ends under the legend (top right, inside)."""
    w, _ = gap_window
    tl = w.timeline
    tl.plot.resize(900, 400)
    qtbot.wait(50)
    names = [label.text for _, label in tl.legend.items]
    assert names == ["ts (TS)", "rs (RS)"]
    view = tl.view_box.sceneBoundingRect()
    legend = tl.legend.sceneBoundingRect()
    assert legend.height() > 0 and legend.top() >= view.bottom()
    _save(tl, "timeline_legend.png")


def test_drag_a_run_cuts_that_window(qtbot, gap_window):
    w, path = gap_window
    tl = w.timeline
    assert len(tl.regions) == 1  # the whole source
    # the time line: unwrapped, autoscaled, a NaN at each of the two gaps
    t, y = tl.curves[0].getOriginalDataset()
    assert sorted(t[np.isnan(y)].tolist()) == [3661.0, 7261.0]  # the NaN at the first sample after each gap
    assert np.count_nonzero(np.isnan(y)) == 2
    lo, hi = tl.y_range()
    assert 210 < lo < 216 and 220 < hi < 226
    # a user's drag: the draft's region, then the drag's finish
    tl.create_run((5000.0, 6000.0))
    _settle(qtbot, w)
    wait_result(qtbot, w, lambda r: len(r.runs) == 2)
    new = w.project.runs[-1]
    assert new.window == (5000.0, 6000.0)
    expected = cut_window(load_run([path], ts="ts", rs="rs"), (5000.0, 6000.0))
    assert expected.run.n_raw == 1000
    assert w.result.run(new.name).n == analyze_trial([expected.run], w.result.settings).runs[0].n
    # drag its right edge to 6500 s
    reg = next(r for r in tl.regions if r.group.entries[0].name == new.name)
    reg.setRegion((5000.0, 6500.0))
    reg.sigRegionChangeFinished.emit(reg)
    _settle(qtbot, w)
    cut = cut_window(load_run([path], ts="ts", rs="rs"), (5000.0, 6500.0)).run
    assert cut.n_raw == 1500
    n = analyze_trial([cut], w.result.settings).runs[0].n
    wait_result(qtbot, w, lambda r: any(x.name == new.name and x.n == n for x in r.runs))
    assert w.project.runs[-1].window == (5000.0, 6500.0)
    w.timeline_dock.raise_()
    qtbot.wait(50)
    _save(w, "timeline_window.png")
    # rename, delete through the same entry point
    tl.ask_text = lambda title, current: "station A"
    tl.rename_region(next(r for r in tl.regions if r.group.window == (5000.0, 6500.0)))
    assert [e.name for e in w.project.runs] == ["long", "station A"]
    tl.delete_region(next(r for r in tl.regions if r.group.window == (5000.0, 6500.0)))
    assert [e.name for e in w.project.runs] == ["long"]
    # each edit on the time line is one undo step, back to the exact window and its analysis
    w.act_undo.trigger()  # the delete
    assert [e.name for e in w.project.runs] == ["long", "station A"]
    w.act_undo.trigger()  # the rename
    assert [e.name for e in w.project.runs] == ["long", new.name]
    w.act_undo.trigger()  # the edge dragged to 6500 s
    assert w.project.runs[-1].window == (5000.0, 6000.0)
    _settle(qtbot, w)
    n = analyze_trial([expected.run], w.result.settings).runs[0].n
    wait_result(qtbot, w, lambda r: any(x.name == new.name and x.n == n for x in r.runs))
    w.act_undo.trigger()  # the run created
    assert [e.name for e in w.project.runs] == ["long"]
    _settle(qtbot, w)
    wait_result(qtbot, w, lambda r: len(r.runs) == 1)
    assert not w.isWindowModified()  # back at the state opened


def test_split_by_gaps_gives_three_runs(qtbot, gap_window):
    w, path = gap_window
    dlg = w.split_dialog()
    try:
        dlg.gap_s.setValue(10.0)
        assert len(w.timeline.preview_regions) == 3
        qtbot.wait(50)
        _save(w, "timeline_split_preview.png")
        _save(dlg, "timeline_split_dialog.png")
        dlg.finish(replace=True)
    finally:
        dlg.close()
    assert not w.timeline.preview_regions
    _settle(qtbot, w)
    wait_result(qtbot, w, lambda r: len(r.runs) == 3)
    loaded = load_run([path], ts="ts", rs="rs")
    windows = splitting.split_gaps(loaded.run.t, 10.0)
    assert [tuple(e.window) for e in w.project.runs] == windows
    counts = [loaded.run.t[splitting.select(loaded.run.t, win)].size for win in windows]
    assert counts == [3601, 3540, 3539]
    assert [w.loaded[id(e)].run.n_raw for e in w.project.runs] == counts
    cuts = [cut_window(loaded, win, name=f"r{k}").run for k, win in enumerate(windows)]
    assert [r.n for r in w.result.runs] == [r.n for r in analyze_trial(cuts, w.result.settings).runs]
    # save and reopen: the windows stay
    assert w.save()
    again = load_project(w.project.path)
    assert [tuple(e.window) for e in again.runs] == windows
    w.open_project(w.project.path)
    wait_result(qtbot, w, lambda r: len(r.runs) == 3)
    assert [w.loaded[id(e)].run.n_raw for e in w.project.runs] == counts
    cuts = [cut_window(loaded, win, name=f"r{k}").run for k, win in enumerate(windows)]
    assert [r.n for r in w.result.runs] == [r.n for r in analyze_trial(cuts, w.result.settings).runs]


def test_old_format_trial_still_opens(qtbot, calls, tmp_path):  # noqa: F811
    # A copy: a window holds a lock beside the project it opens, which must never be in the checkout
    # (other tests copy resources/demo/, a lock with them, while this one runs beside them).
    shutil.copytree(DEMO.parent, tmp_path / "demo")
    demo = tmp_path / "demo" / DEMO.name
    w = make_window(qtbot)
    w.open_project(demo)
    wait_result(qtbot, w)
    assert len(w.result.runs) == len(load_project(demo).runs)
    _settle(qtbot, w)
    assert w.timeline.source_combo.count() == len(load_project(demo).runs)  # one source per run file


@pytest.fixture(scope="module")
def three(tmp_path_factory) -> Path:
    from heading_gui.io.demo import write_three_sensor_trial

    out = tmp_path_factory.mktemp("three")
    write_three_sensor_trial(out)
    return out / "three_sensors.hgtrial"


def test_two_sensors_under_test_have_their_own_verdicts(qtbot, calls, three, tmp_path):  # noqa: F811
    from heading_gui.trial import analyze_sensors, group_by_sensor, project_hat

    w = make_window(qtbot)
    w.open_project(three)
    wait_result(qtbot, w)
    qtbot.waitUntil(
        lambda: w.trial_analysis is not None and w.trial_analysis.hat is not None, timeout=WAIT_MS
    )
    _settle(qtbot, w)
    # independently: the project's runs loaded and judged per sensor
    p = load_project(three)
    runs = []
    for e in p.runs:
        r = p.load_run(e).run
        runs.append(type(r)(**{**r.__dict__, "source": {**r.source, "sensor_name": e.sensor}}))
    expected = analyze_sensors(group_by_sensor(runs, p.sensors), w.project.settings)
    got = w.trial_analysis
    assert [s.sensor.name for s in got.sensors] == ["HEHDT", "GPHDT"]
    for a, b in zip(got.sensors, expected.sensors, strict=True):
        assert a.result.verdict == b.result.verdict
        assert a.result.worst.variance == pytest.approx(b.result.worst.variance, rel=1e-12)
        assert [r.n for r in a.result.runs] == [r.n for r in b.result.runs]
    bar = w.sensor_bar
    assert bar.isVisible() and bar.combo.count() == 2
    # the time line: three sensors, one region per window for the two TS' entries
    tl = w.timeline
    assert len(tl.curves) == 3 and [r.group.window for r in tl.regions] == [(0.0, 1800.0), (1800.0, 3600.0)]
    assert [e.name for e in tl.regions[0].group.entries] == ["HEHDT 1", "GPHDT 1"]
    w.timeline_dock.raise_()
    qtbot.wait(50)
    _save(w.timeline, "timeline_three_sensors.png")
    # the results panel shows the chosen sensor's own table
    assert [r.name for r in w.results_panel.result.runs] == ["HEHDT 1", "HEHDT 2"]
    bar.combo.setCurrentIndex(1)
    qtbot.waitUntil(lambda: w.results_panel.result is got.sensors[1].result, timeout=WAIT_MS)
    assert [r.name for r in w.result.runs] == ["GPHDT 1", "GPHDT 2"]
    # every run's verdict badge in the Runs panel, both sensors'
    badges = {row.name: row.verdict for row in w.runs_panel.rows()}
    assert all(badges[r.name] == r.verdict for r in got.runs)
    # the hat: one row per sensor, the negative raw estimate flagged
    hat = project_hat(p, w.project.settings)
    assert bar.hat_table.rowCount() == 3
    for i, s in enumerate(hat.sensors):
        assert bar.hat_table.item(i, 0).text() == s.name
        assert ("negative" in bar.hat_table.item(i, 4).text()) == s.negative
    bar.hat_button.setChecked(True)
    w.results_dock.raise_()
    qtbot.wait(50)
    _save(w, "timeline_sensors.png")
    _save(bar, "timeline_sensor_bar.png")
    # the RS's raw estimate is significantly negative in this demo (correlated INS): independence
    # rejected, so no intervals and no one-click σ_ref; the limitations are said in words
    assert hat.sensor("INHDT").negative_significant and not bar.use_button.isEnabled()
    assert "independence rejected" in bar.use_button.text() and "Use σ̂" not in bar.use_button.text()
    for i in range(3):
        assert bar.hat_table.item(i, 3).text() == "withheld (independence rejected)"
    assert "significantly negative" in bar.hat_table.item(2, 4).text()
    shown = bar.hat_warnings.toPlainText()
    assert "cannot be detected from the hat alone" in shown and "Independence is rejected" in shown
    assert bar.hat_limits.isVisible() and "cannot be detected from the hat alone" in bar.hat_limits.text()
    assert "Independence of the errors is rejected" in bar.hat_limits.text()
    # a split every 20 min makes one run per TS on each window, each sensor judged on its own
    dlg = w.split_dialog()
    try:
        dlg.by_every.setChecked(True)
        dlg.minutes.setValue(20.0)
        assert len(tl.preview_regions) == 3
        dlg.finish(replace=True)
    finally:
        dlg.close()
    _settle(qtbot, w)
    qtbot.waitUntil(lambda: w.trial_analysis is not None and len(w.trial_analysis.runs) == 6, timeout=WAIT_MS)
    assert [e.name for e in w.project.runs] == [f"{s} run {k}" for k in (1, 2, 3) for s in ("HEHDT", "GPHDT")]
    assert [len(s.result.runs) for s in w.trial_analysis.sensors] == [3, 3]
    assert sorted({tuple(e.window) for e in w.project.runs}) == [
        (0.0, 1200.0),
        (1200.0, 2400.0),
        (2400.0, 3600.0),
    ]


def test_hat_estimate_as_known_sigma_ref(qtbot, calls, tmp_path, monkeypatch):  # noqa: F811
    """Independent errors: the RS's σ̂ set as known σ_ref in one click, its origin in the protocol."""
    import pypdf

    from heading_gui.ui import dialogs

    monkeypatch.setattr(dialogs, "ask_protocol_info", lambda parent, info, page_size="A4", **kw: (info, "A4"))

    from heading_gui.analysis.simulate import ShipLogSpec
    from heading_gui.io.demo import write_three_sensor_trial
    from heading_gui.trial import project_hat

    write_three_sensor_trial(tmp_path, ShipLogSpec(common_sigma=1e-4, ins2_common_gain=0.0))
    path = tmp_path / "three_sensors.hgtrial"
    w = make_window(qtbot)
    w.open_project(path)
    qtbot.waitUntil(
        lambda: w.trial_analysis is not None and w.trial_analysis.hat is not None, timeout=WAIT_MS
    )
    _settle(qtbot, w)
    p = load_project(path)
    rs = project_hat(p, w.project.settings).sensor("INHDT")
    assert not rs.negative and 0.015 < rs.sigma < 0.04  # simulated 0.02° (plus what the gyro adds)
    bar = w.sensor_bar
    assert bar.use_button.isEnabled() and bar.use_button.text().startswith("Use σ̂ of INHDT")
    assert all(bar.hat_table.item(i, 3).text().startswith("[") for i in range(3))
    assert "cannot be detected from the hat alone" in bar.hat_warnings.toPlainText()
    assert "cannot be detected" in bar.hat_limits.text() and "rejected" not in bar.hat_limits.text()
    bar.hat_button.setChecked(True)
    w.results_dock.raise_()
    qtbot.wait(50)
    _save(bar, "timeline_sensor_bar_independent.png")
    bar.use_button.click()
    assert w.project.settings.norms.sigma_ref == pytest.approx(rs.sigma, rel=1e-5)
    assert w.settings_panel.settings().norms.sigma_ref == pytest.approx(rs.sigma, rel=1e-5)
    origin = w.project.meta.sigma_ref_origin
    assert origin.startswith("the N-cornered hat of") and "INHDT" in origin
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_ref is not None)
    _settle(qtbot, w)
    assert all(
        s.result.settings.norms.sigma_ref == w.project.settings.norms.sigma_ref
        for s in w.trial_analysis.sensors
    )
    # saved and reopened: σ_ref and its origin stay; the protocol in parts says where it came from
    assert w.save_as(tmp_path / "with_ref.hgtrial")
    again = load_project(tmp_path / "with_ref.hgtrial")
    assert again.meta.sigma_ref_origin == origin
    out = w.export_protocol(OUTPUT / "timeline_hat_protocol.pdf")
    assert out is not None, calls.errors
    text = " ".join(" ".join(pg.extract_text().split()) for pg in pypdf.PdfReader(str(out)).pages)
    assert "3 Sensor under test HEHDT" in text and "4 Sensor under test GPHDT" in text
    assert "from the N-cornered hat of" in text
    # the value and its origin are one undo step: undone, no origin is claimed for the old σ_ref
    assert w.act_undo.text().startswith("Undo known σ_ref")
    w.act_undo.trigger()
    assert w.project.settings.norms.sigma_ref is None and w.project.meta.sigma_ref_origin == ""
    w.act_redo.trigger()
    assert w.project.meta.sigma_ref_origin == origin
    assert w.project.settings.norms.sigma_ref == pytest.approx(rs.sigma, rel=1e-5)
    # typing another σ_ref by hand drops the hat's origin
    w.settings_panel.set_settings(w.project.settings.with_changes(sigma_ref=0.03), w.project.meta.latitude)
    w._on_settings_changed(w.settings_panel.settings())
    assert w.project.meta.sigma_ref_origin == ""


def _drag(qtbot, widget, points, modifiers) -> None:
    """A left-button drag through the points (QTest keeps the button held between the events)."""
    from PySide6.QtCore import Qt

    left = Qt.MouseButton.LeftButton
    first, *rest = [p.toPoint() for p in points]
    qtbot.mousePress(widget, left, modifiers, first)
    for p in rest:
        qtbot.mouseMove(widget, p, delay=5)
    qtbot.mouseRelease(widget, left, modifiers, rest[-1])


def test_mouse_drag_in_new_run_mode_creates_a_run(qtbot, gap_window):
    """Real mouse events: in "New run" mode a drag draws a run over the dragged time span (over
    the run of the whole source, too); without it the drag pans."""
    from PySide6.QtCore import QPointF, Qt

    w, path = gap_window
    w.timeline_dock.raise_()
    qtbot.wait(50)
    tl = w.timeline
    vb = tl.view_box
    port = tl.plot.viewport()

    def at(t: float) -> QPointF:
        scene = vb.mapViewToScene(QPointF(t, float(np.mean(tl.y_range()))))
        return QPointF(tl.plot.mapFromScene(scene))

    # "New run" mode (QTest's mouse moves carry no modifiers, so Shift is tested by the mode's
    # twin: both make TimelineView.creating true)
    tl.new_button.setChecked(True)
    _drag(
        qtbot, port, [at(float(t)) for t in np.linspace(2000.0, 4000.0, 12)], Qt.KeyboardModifier.NoModifier
    )
    assert not tl.new_button.isChecked()  # one run per click of the button
    _settle(qtbot, w)
    assert len(w.project.runs) == 2
    a, b = w.project.runs[-1].window
    # to the pixel: a pixel is a few seconds wide here
    px = (tl.plot_item.viewRange()[0][1] - tl.plot_item.viewRange()[0][0]) / vb.width()
    assert abs(a - 2000.0) < 3 * px and abs(b - 4000.0) < 3 * px
    wait_result(qtbot, w, lambda r: len(r.runs) == 2)
    cut = cut_window(load_run([path], ts="ts", rs="rs"), (a, b)).run
    assert w.loaded[id(w.project.runs[-1])].run.n_raw == cut.n_raw
    # out of the mode the same drag pans: no new run
    _drag(qtbot, port, [at(float(t)) for t in np.linspace(6000.0, 7000.0, 8)], Qt.KeyboardModifier.NoModifier)
    _settle(qtbot, w)
    assert len(w.project.runs) == 2


def test_a_hat_that_cannot_be_computed_leaves_the_verdicts(tmp_path):
    """The hat re-reads the sources: a file changed since it was added is said in a warning, and
    each sensor's verdict still comes (those were imported and hash-checked before)."""
    from heading_gui.io.demo import write_three_sensor_trial
    from heading_gui.trial import analyze_sensors, group_by_sensor
    from heading_gui.ui.sensors import analyzer

    write_three_sensor_trial(tmp_path)
    p = load_project(tmp_path / "three_sensors.hgtrial")
    runs = [p.load_run(e).run for e in p.runs]
    analyze = analyzer(p)
    with open(tmp_path / "INS1.log", "a") as fh:
        fh.write("$INHDT,218.0,T*00\n")  # the log changed after the runs were imported
    got = analyze(runs, p.settings)
    assert got.hat is None and any("N-cornered hat not computed" in w for w in got.warnings)
    named = [
        type(r)(**{**r.__dict__, "source": {**r.source, "sensor_name": e.sensor}})
        for r, e in zip(runs, p.runs, strict=True)
    ]
    expected = analyze_sensors(group_by_sensor(named, p.sensors), p.settings)
    assert [s.result.verdict for s in got.sensors] == [s.result.verdict for s in expected.sensors]


def test_the_time_line_draws_the_run_import_without_reading_the_file_again(
    qtbot,
    calls,  # noqa: F811
    tmp_path,
    monkeypatch,
):
    """Opening a trial imports each source once: the time line takes the channels of the run's
    import (same bytes, same hash), and draws what a fresh import of the file gives."""
    from dataclasses import replace

    import heading_gui.trial as trial_mod
    from heading_gui.ui.timeline import heading_curve

    path = gap_csv(tmp_path / "long.csv")
    project = Project()
    project.path = tmp_path / "long.hgtrial"
    project.add_run("long", [path], {"ts": "ts", "rs": "rs"})
    project.save()
    reads: list[object] = []
    real = trial_mod.import_files
    monkeypatch.setattr(trial_mod, "import_files", lambda *a, **k: reads.append(a) or real(*a, **k))
    w = make_window(qtbot)
    w.open_project(project.path)
    wait_result(qtbot, w)
    _settle(qtbot, w)
    assert reads == []  # no second read for the time line
    fresh = load_run([path], ts="ts", rs="rs")
    t, y = w.timeline.curves[0].getOriginalDataset()
    ch = fresh.imported.channel("ts")
    t_ref, y_ref = heading_curve(ch.t - w.timeline.source.origin, ch.heading)
    assert np.array_equal(t, t_ref) and np.array_equal(y, y_ref, equal_nan=True)
    # a source whose hashes are not the run's import's is read again
    entry = w.project.runs[0]
    w.timeline.forget_sources()
    other = replace(fresh, imported=replace(fresh.imported, hashes=["0" * 64]))
    w.timeline._start_load(w.project, [entry], other, ("x",))
    qtbot.waitUntil(lambda: not w.timeline.loading, timeout=WAIT_MS)
    assert len(reads) == 1


def test_the_time_line_draws_a_run_whose_channels_were_chosen_automatically(qtbot, calls, tmp_path):  # noqa: F811
    """No ts/rs in the run's options (the import chose them): the time line still draws both
    sensors, those the run's import paired."""
    path = gap_csv(tmp_path / "auto.csv")
    project = Project()
    project.path = tmp_path / "auto.hgtrial"
    project.add_run("auto", [path], {})
    project.save()
    w = make_window(qtbot)
    w.open_project(project.path)
    wait_result(qtbot, w)
    _settle(qtbot, w)
    names = sorted(c.name() for c in w.timeline.curves)
    assert names == ["rs (RS)", "ts (TS)"]
    loaded = w.loaded[id(w.project.runs[0])]
    ts_curve = next(c for c in w.timeline.curves if c.name() == "ts (TS)")
    _, y = ts_curve.getOriginalDataset()
    assert np.nanmin(y) < 217.0 and np.nanmax(y) > 219.0  # the ship on 218 ± 2°
    assert loaded.report["ts"]["channel"] == "ts"
