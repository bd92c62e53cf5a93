"""Issue 26, items 4 and 5: state that follows the trial, small screens and the keyboard.

What is checked on screen is compared with values taken independently: the trial files' own
settings, the README's text, criterion (5)'s operating characteristic evaluated here on a grid."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication, QDialog, QScrollArea

from heading_gui.io.project import load_project
from heading_gui.ui import dialogs

ROOT = Path(__file__).parents[1]
DEMO = ROOT / "resources" / "demo" / "demo.hgtrial"
OUTPUT = Path(__file__).parent / "output"
WAIT_MS = 60_000


@pytest.fixture
def window(qtbot, monkeypatch):
    from heading_gui.ui.mainwindow import MainWindow

    monkeypatch.setattr(MainWindow, "_maybe_save", lambda self: True)
    monkeypatch.setattr(dialogs, "show_error", lambda *a, **k: pytest.fail(f"error dialog: {a[1:]}"))
    monkeypatch.setattr(dialogs, "show_about", lambda *a, **k: pytest.fail("the About box opened"))

    def make(size=(1600, 1000), restore_layout=False):
        w = MainWindow(restore_layout=restore_layout)
        qtbot.addWidget(w)
        w.show()
        qtbot.waitExposed(w)
        for _ in range(5):  # offscreen, the first resize may come before the layout is made
            w.resize(*size)
            qtbot.wait(20)
            if w.size().toTuple() == size:
                break
        return w

    return make


def _done(qtbot, w) -> None:
    qtbot.waitUntil(lambda: not w.busy and w.result is not None and w.plots_current, timeout=WAIT_MS)


@pytest.fixture(scope="module")
def three(tmp_path_factory) -> Path:
    from heading_gui.io.demo import write_three_sensor_trial

    out = tmp_path_factory.mktemp("three")
    write_three_sensor_trial(out)
    return out / "three_sensors.hgtrial"


# --- item 4 -----------------------------------------------------------------------------------


def test_new_trial_clears_the_sensor_selector_and_the_hat(qtbot, window, three):
    w = window()
    assert w.open_project(three)
    qtbot.waitUntil(
        lambda: w.trial_analysis is not None and w.trial_analysis.hat is not None, timeout=WAIT_MS
    )
    _done(qtbot, w)
    bar = w.sensor_bar
    n_sensors = len(load_project(three).sensors)
    assert bar.isVisible() and bar.combo.count() == 2 and bar.hat_table.rowCount() == n_sensors == 3
    assert w.new_trial()
    assert not bar.isVisible()
    assert bar.combo.count() == 0 and bar.hat_table.rowCount() == 0 and bar.analysis is None
    assert bar.hat_warnings.toPlainText() == "" and w.trial_analysis is None
    # and the demo after it shows no sensor bar either (one TS, two sensors: no hat)
    assert w.open_demo()
    _done(qtbot, w)
    assert not bar.isVisible() and bar.combo.count() == 0


def test_the_planner_follows_the_trial(qtbot, window, three):
    import shiboken6

    w = window()
    assert w.open_demo()
    _done(qtbot, w)
    w.act_plan.trigger()
    d = w.plan_dialog
    demo = load_project(DEMO).settings
    assert d.sigma_ref_max.text() == f"{demo.effective().sigma_ref_max:.10g}"
    assert w.open_project(three)
    assert w.plan_dialog is None
    qtbot.waitUntil(lambda: not shiboken6.isValid(d), timeout=5000)
    qtbot.waitUntil(lambda: w.trial_analysis is not None, timeout=WAIT_MS)
    _done(qtbot, w)
    w.act_plan.trigger()
    fresh = w.plan_dialog
    p = load_project(three)
    # the new trial's own norms and runs, from its file
    assert fresh.sigma_ref_max.text() == f"{p.settings.effective().sigma_ref_max:.10g}"
    assert p.settings.effective().sigma_ref_max != demo.effective().sigma_ref_max
    offered = [fresh.run_combo.itemText(i) for i in range(fresh.run_combo.count())]
    assert offered == [e.name for e in p.runs if e.include]
    assert "three_sensors" in fresh.windowTitle()
    fresh.close()


def test_a_planner_opened_while_the_trial_loads_offers_its_runs_once_loaded(qtbot, window):
    w = window()
    assert w.open_demo()
    w.act_plan.trigger()  # at once: nothing imported yet
    d = w.plan_dialog
    assert d.run_combo.count() == 0 and not d.use_run.isEnabled()
    _done(qtbot, w)
    names = [e.name for e in load_project(DEMO).runs]
    assert [d.run_combo.itemText(i) for i in range(d.run_combo.count())] == names
    assert d.use_run.isEnabled()
    d.use_run.setChecked(True)
    d.run_combo.setCurrentText("run2")
    d.replan()
    assert d.plan is not None and d.measured is not None
    d.close()


def test_a_trial_still_loading_says_loading_not_cannot_be_used(qtbot, window):
    w = window()
    assert w.open_demo()
    n = len(load_project(DEMO).runs)
    # at once, before the worker has imported anything
    title = w.results_dock.windowTitle()
    assert "loading…" in title and "cannot be used" not in title and "covers" not in title
    assert f"0 of {n}" in title
    assert "Loading the runs" in w.results_panel.reason_label.text()
    assert "cannot be used" not in w.act_pdf.toolTip()
    _done(qtbot, w)
    assert w.results_dock.windowTitle() == "Results"


def test_a_unit_change_fits_the_differences_view_again(qtbot, window):
    w = window()
    assert w.open_demo()
    _done(qtbot, w)
    w.runs_panel.select("run2")
    _done(qtbot, w)
    diff = w.plot_panel.differences
    qtbot.wait(100)
    diff.plot_item.setXRange(1200.0, 1800.0, padding=0.0)  # the user's zoom in time
    qtbot.wait(50)
    (x0, x1), (y0, y1) = diff.plot_item.viewRange()
    assert (x0, x1) == pytest.approx((1200.0, 1800.0), abs=5.0)
    sp = w.settings_panel
    sp.units.setCurrentIndex(sp.units.findData("arcmin"))
    qtbot.waitUntil(lambda: w.result is not None and w.result.settings.units == "arcmin", timeout=WAIT_MS)
    _done(qtbot, w)
    (a0, a1), (b0, b1) = diff.plot_item.viewRange()
    # the new unit's own fit (60 arcmin to the degree), not the old degrees' range
    fit = diff._fit
    assert b0 <= fit[2] < fit[3] <= b1 and (b1 - b0) < 1.2 * (fit[3] - fit[2])
    assert (b1 - b0) == pytest.approx(60 * (y1 - y0), rel=0.05)
    # the bands are inside the view
    c6 = w.result.run("run2").criterion6
    assert b0 < c6.center - c6.limit_star and c6.center + c6.limit_star < b1
    assert (a0, a1) == pytest.approx((1200.0, 1800.0), abs=5.0)  # the time span stays


def test_the_decision_risk_view_fits_the_estimate_its_bound_and_the_transition(qtbot):
    from heading_gui.analysis import analyze_trial
    from heading_gui.analysis.risk import oc_criterion5
    from heading_gui.analysis.settings import Settings
    from heading_gui.analysis.simulate import DEMO_SETTINGS, RunSpec, simulate_run
    from heading_gui.ui.plots import DecisionRiskPlot

    settings = Settings.from_dict({**DEMO_SETTINGS, "trim_start": 0.0})
    # a TS far better than its norm: σ̂_TS/σ_max near 0.3, below the old fixed range 0.5 .. 2
    run = simulate_run(RunSpec("fine", duration_s=1800, rate_hz=10, sigma_ts=0.03, sigma_rs=0.08, seed=5))
    r = analyze_trial([run], settings).runs[0]
    est, upper = r.risk.oc.estimate_ratio, r.risk.sigma_ts_upper / settings.effective().sigma_max
    assert est < 0.5
    plot = DecisionRiskPlot()
    qtbot.addWidget(plot)
    plot.resize(1100, 560)
    plot.show()
    qtbot.waitExposed(plot)
    plot.set_result(r, settings)
    QApplication.processEvents()
    lo, hi = plot.plot_item.viewRange()[0]
    # the transition of criterion (5) by hand: where neither P(GOOD) nor P(BAD) reaches 0.99
    grid = np.linspace(0.0, 4.0, 4001)
    c5 = oc_criterion5(r.risk.nu_eff, settings, tuple(grid))
    moving = grid[(np.asarray(c5.p_good) < 0.99) & (np.asarray(c5.p_bad) < 0.99)]
    for v in (est, upper, moving.min(), moving.max(), 1.0):
        assert lo <= v <= hi, (v, lo, hi)
    assert hi - lo < 3.0  # fitted, not the widest view
    # the estimate's label whole, inside the view
    mark = plot.marks[0]
    assert mark.label.toPlainText() == f"estimate {est:.3g}"
    view = plot.plot_item.vb.sceneBoundingRect()
    assert view.contains(mark.label.sceneBoundingRect())
    # the criterion (5) curve is drawn over the fitted range
    x5, _ = plot.curve_data["criterion5"][next(iter(plot.curve_data["criterion5"]))]
    assert x5.min() == pytest.approx(lo) and x5.max() == pytest.approx(hi)
    OUTPUT.mkdir(exist_ok=True)
    plot.grab().save(str(OUTPUT / "decision_risk_fitted.png"))


# --- item 5 -----------------------------------------------------------------------------------


def test_ctrl_tab_in_the_runs_table_keeps_the_run(qtbot, window):
    w = window()
    assert w.open_demo()
    _done(qtbot, w)
    w.runs_panel.select("run2")
    _done(qtbot, w)
    table = w.runs_panel.table
    table.setFocus()
    QTest.keyClick(table, Qt.Key.Key_Tab, Qt.KeyboardModifier.ControlModifier)
    QTest.keyClick(
        QApplication.focusWidget() or table, Qt.Key.Key_Backtab, Qt.KeyboardModifier.ControlModifier
    )
    _done(qtbot, w)
    assert w.runs_panel.selected_name() == "run2"
    assert w._shown_run == "run2" and w.plot_panel.differences._result is w.result.run("run2")


def test_the_leave_out_reason_starts_empty_and_must_be_typed(qtbot):
    dlg = dialogs.LeaveOutDialog(None, "run3", "not part of this evaluation")
    qtbot.addWidget(dlg)
    dlg.show()
    qtbot.waitExposed(dlg)
    assert dlg.reason.text() == ""
    assert "not part of this evaluation" in dlg.reason.placeholderText()  # offered as an example only
    assert not dlg.ok_button.isEnabled()
    QTest.keyClick(dlg.reason, Qt.Key.Key_Return)  # one Enter leaves nothing out
    assert dlg.isVisible() and dlg.result() != QDialog.DialogCode.Accepted
    dlg.accept()  # nor does accepting it by any other way
    assert dlg.isVisible()
    QTest.keyClicks(dlg.reason, "   ")
    assert not dlg.ok_button.isEnabled()
    dlg.reason.clear()
    QTest.keyClicks(dlg.reason, "RS lost its fix")
    assert dlg.ok_button.isEnabled()
    QTest.keyClick(dlg.reason, Qt.Key.Key_Return)
    assert dlg.result() == QDialog.DialogCode.Accepted and dlg.value() == "RS lost its fix"


def test_f1_opens_the_user_guide_from_the_readme(qtbot, window):
    from heading_gui.ui.help import DEVELOPERS_HEADING, HelpWindow, readme_path

    w = window()
    assert w.act_help.shortcut() == QKeySequence(QKeySequence.StandardKey.HelpContents)
    assert w.act_about.shortcut().isEmpty()
    w.activateWindow()
    QTest.keyClick(w, Qt.Key.Key_F1)
    if w.help_window is None:  # an offscreen window may not be active: the action F1 triggers
        w.act_help.trigger()
    win = w.help_window
    assert isinstance(win, HelpWindow) and win.isVisible()
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert readme_path() is not None and readme_path().read_text(encoding="utf-8") == readme
    text = win.browser.toPlainText()
    users, developers = readme.split(f"\n{DEVELOPERS_HEADING}\n", 1)
    # every user heading is in the page, rendered (no '#'), and nothing of the developers' part
    headings = [line.lstrip("#").strip() for line in users.splitlines() if line.startswith("## ")]
    assert headings and all(h in text for h in headings)
    assert "## " not in text
    dev_headings = [line.lstrip("#").strip() for line in developers.splitlines() if line.startswith("### ")]
    assert dev_headings and not any(h in text for h in dev_headings)
    # F1 again raises the same window
    assert w.show_help() is win
    OUTPUT.mkdir(exist_ok=True)
    win.grab().save(str(OUTPUT / "help_window.png"))


def test_the_readme_ships_with_the_wheel_and_the_bundle():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    include = pyproject["tool"]["hatch"]["build"]["targets"]["wheel"]["force-include"]
    assert include["README.md"] == "heading_gui/README.md"
    spec = (ROOT / "installer" / "heading-gui.spec").read_text(encoding="utf-8")
    assert '(str(ROOT / "README.md"), ".")' in spec


@pytest.mark.parametrize("size", [(1366, 768), (1024, 700)])
def test_small_screens_keep_every_dock_and_plot_usable(qtbot, window, size):
    from heading_gui.ui.mainwindow import PLOT_MIN_HEIGHT

    w = window(size)
    assert w.open_demo()
    _done(qtbot, w)
    w.runs_panel.select("run2")
    _done(qtbot, w)
    qtbot.wait(50)
    assert w.width() <= size[0] and w.height() <= size[1]  # the window fits the screen
    assert PLOT_MIN_HEIGHT >= 200
    panel = w.plot_panel
    for i in range(panel.count()):
        assert panel.widget(i).plot_widget.minimumHeight() >= 200
    assert panel.differences.plot_widget.height() >= 200
    # the runs table shows every column, the Verdict one included, and at least three runs
    table = w.runs_panel.table
    last = table.columnCount() - 1
    assert table.columnViewportPosition(last) + table.columnWidth(last) <= table.viewport().width()
    assert table.viewport().height() >= 3 * table.rowHeight(0)
    # the settings scroll, they are not clipped: every field is reachable and shown whole
    scroll = w.settings_panel.findChild(QScrollArea)
    inner = scroll.widget()
    assert inner.width() >= inner.minimumSizeHint().width()
    assert scroll.verticalScrollBar().maximum() > 0 or inner.height() <= scroll.viewport().height()
    for dock in (w.runs_dock, w.settings_dock, w.results_dock):
        assert dock.width() >= dock.widget().minimumSizeHint().width()
        assert dock.height() >= dock.minimumSizeHint().height()
    OUTPUT.mkdir(exist_ok=True)
    w.grab().save(str(OUTPUT / f"window_{size[0]}x{size[1]}.png"))


def test_a_cramped_dock_saved_by_an_earlier_start_is_not_brought_back(qtbot, window):
    w = window((1366, 768))
    w.resizeDocks([w.runs_dock], [120], Qt.Orientation.Horizontal)
    qtbot.wait(20)
    w._save_layout()
    w.close()
    again = window((1366, 768), restore_layout=True)
    qtbot.wait(50)
    QApplication.processEvents()
    need = again.runs_panel.minimumSizeHint().width()
    assert again.runs_dock.width() >= need
    assert math.isfinite(need) and need >= 300  # the Verdict column's room, not a sliver


def test_the_results_table_data_made_in_the_worker_are_the_frames():
    """Issue 26, item 8: the table's cells and tints, made off the GUI thread from the result,
    are what the result's frame holds."""
    import pandas as pd

    from heading_gui.analysis import analyze_trial
    from heading_gui.analysis.settings import Settings
    from heading_gui.analysis.simulate import DEMO_SETTINGS, demo_runs
    from heading_gui.analysis.table import table_cells
    from heading_gui.ui.panels import ResultsPanel, table_data

    result = analyze_trial(demo_runs(scale=0.5), Settings.from_dict(DEMO_SETTINGS))
    frame, rows, keys, tints = table_data(result)
    assert table_data(result)[0] is frame  # made once per result
    assert rows == table_cells(result.to_frame())
    assert sorted(keys[j] for j in tints) == sorted(ResultsPanel.VERDICT_KEYS)
    for j, values in tints.items():
        assert values == [None if pd.isna(v) else v for v in frame.iloc[:, j].tolist()]


def test_a_norm_edit_is_analysed_at_once_and_a_trim_after_the_debounce(qtbot, window):
    """Issue 26, item 8: a norm, M or P re-evaluates from the memo, so its analysis starts without
    the debounce that coalesces the keystrokes of a re-preparation (trim, drift, unit, variant)."""
    from heading_gui.ui.mainwindow import same_preprocessing

    w = window()
    assert w.open_demo()
    _done(qtbot, w)
    s = w.project.settings
    assert same_preprocessing(s, s.with_changes(sigma_max=0.2, m=0.5, p=0.99))
    assert not same_preprocessing(s, s.with_changes(trim_start=s.trim_start + 1))
    assert not same_preprocessing(s, s.with_changes(units="arcmin"))
    w.settings_panel.sigma_max.setText("0.12")
    assert w.analysis._running is not None and not w.analysis._timer.isActive()
    _done(qtbot, w)
    assert w.result.settings.norms.sigma_max == 0.12
    w.settings_panel.trim.setText(f"{s.trim_start + 60:g}")
    assert w.analysis._running is None and w.analysis._timer.isActive()
    _done(qtbot, w)
    assert w.result.settings.trim_start == s.trim_start + 60
