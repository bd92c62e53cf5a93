"""Issue 11 in the window: the "Decision risk" tab, the risk columns of the results table, the risk
sentence under the verdict and Tools → Plan a trial…. What is shown is checked against the result
object and, where possible, against the χ² formulas evaluated here with scipy.stats.chi2 on the ν
the result reports."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QWheelEvent
from PySide6.QtWidgets import QApplication, QComboBox
from scipy import stats

from heading_gui.analysis import Verdict
from heading_gui.analysis import table as tbl
from heading_gui.analysis.method import analyze_trial
from heading_gui.analysis.risk import (
    OC_RATIOS,
    measure_correlation,
    percent,
    plan_trial,
    risk_sentence,
    trial_risk_sentence,
)
from heading_gui.analysis.settings import Settings
from heading_gui.analysis.simulate import DEMO_SETTINGS, demo_runs
from heading_gui.analysis.units import group_digits
from heading_gui.ui.plots import FINE_RATIOS, DecisionRiskPlot, PlotPanel

OUTPUT = Path(__file__).parent / "output"
SCALE = 0.5  # demo runs of 30 min: each keeps 900 s after the trim, and the demo's verdicts
FIELDS = {Verdict.GOOD: "p_good", Verdict.UNDECIDED: "p_undecided", Verdict.BAD: "p_bad"}


@pytest.fixture(scope="module")
def settings() -> Settings:
    return Settings.from_dict(DEMO_SETTINGS)


@pytest.fixture(scope="module")
def runs():
    return demo_runs(scale=SCALE)


@pytest.fixture(scope="module")
def trial(runs, settings):
    return analyze_trial(runs, settings)


@pytest.fixture
def shown(qtbot):
    def _show(widget, size=(1150, 560)):
        qtbot.addWidget(widget)
        widget.resize(*size)
        widget.show()
        qtbot.waitExposed(widget)
        QApplication.processEvents()
        return widget

    return _show


def _limits(s: Settings) -> tuple[float, float, float, float]:
    """(σ_max, σ_ref, G, T) by hand from the norms: G = σ_max² + M²σ_ref,max², T = σ_max² + σ_ref,max²."""
    sm, srm = s.norms.sigma_max, s.norms.sigma_ref_max
    sr = srm if s.norms.sigma_ref is None else s.norms.sigma_ref
    return sm, sr, sm**2 + s.m**2 * srm**2, sm**2 + srm**2


def _chi2_oc(nu: float, s: Settings, ratios, bias: float = 1.0) -> dict[Verdict, np.ndarray]:
    """Criterion (5) by hand: D̃x ≈ b·D_x·χ²_ν/ν, b = E[D̃x]/D_x as reported."""
    sm, sr, g, t = _limits(s)
    d = ((np.asarray(ratios) * sm) ** 2 + sr**2) * bias
    good = stats.chi2.cdf(nu * g / d, nu)
    bad = stats.chi2.sf(nu * t / d, nu)
    return {Verdict.GOOD: good, Verdict.BAD: bad, Verdict.UNDECIDED: np.maximum(0.0, 1 - good - bad)}


# --- the Decision risk tab ------------------------------------------------------------------------


@pytest.mark.parametrize("i", [0, 1, 2])  # run4 has no figure (ν̂ too small to calibrate)
def test_tab_draws_the_runs_oc_with_its_estimate_marked(shown, trial, settings, i):
    r = trial.runs[i]
    w = shown(DecisionRiskPlot())
    w.set_trial(trial)
    w.set_result(r, settings)
    assert w.shown is r and not w.message.isVisible() and w.plot_widget.isVisible()
    nu = r.risk.nu_eff
    # criterion (5): the plotted points are the χ² formulas with the reported ν (scipy, not risk.py)
    # (drawn on a fine grid over the view, which fits the estimate, its bound and the transition:
    # issue 26, item 4)
    lo, hi = w.plot_item.viewRange()[0]
    for v in FIELDS:
        x, y = w.curve_data["criterion5"][v]
        assert x.size == len(FINE_RATIOS) and x[0] == pytest.approx(lo) and x[-1] == pytest.approx(hi)
        np.testing.assert_allclose(y, _chi2_oc(nu, settings, x, r.risk.bias_factor)[v], rtol=1e-9, atol=1e-12)
    # and at the result's own grid the formulas are the result's closed form
    on_grid = _chi2_oc(nu, settings, OC_RATIOS, r.risk.bias_factor)
    for v, name in FIELDS.items():
        np.testing.assert_allclose(on_grid[v], getattr(r.risk.oc.criterion5, name), rtol=1e-9, atol=1e-12)
    # criteria (5)+(6): the Monte Carlo curves are the result's, point for point
    for v, name in FIELDS.items():
        x, y = w.curve_data["combined"][v]
        np.testing.assert_array_equal(x, OC_RATIOS)
        np.testing.assert_array_equal(y, getattr(r.risk.oc.combined, name))
    legend = [lab.text for _, lab in w.legend.items]
    assert any(f"Monte Carlo ({r.risk.oc.combined.replicas} replicas)" in t for t in legend)
    assert r.risk.oc.combined.replicas >= 400
    # the run's estimate σ̂_TS/σ_max and its upper confidence bound at P, by hand
    sm, sr, _, _ = _limits(settings)
    est = math.sqrt(max(r.variance - sr**2, 0.0)) / sm
    # the bound's σ_ref: M·σ_ref,max without a known σ_ref (the worst end, issue 24 item 4)
    srb = (
        settings.norms.sigma_ref
        if settings.norms.sigma_ref is not None
        else settings.m * settings.norms.sigma_ref_max
    )
    # the bound from D̃x/b, b = E[D̃x]/D_x as reported
    d = r.variance / r.risk.bias_factor
    upper = math.sqrt(max(nu * d / stats.chi2.ppf(1 - settings.p, nu) - srb**2, 0.0)) / sm
    assert w.estimate_line.value() == pytest.approx(est, rel=1e-12)
    assert w.upper_line.value() == pytest.approx(upper, rel=1e-9)
    assert upper >= est
    assert lo <= min(est, 1.0) and hi >= min(max(1.0, upper), 4.0)  # both marks and the norm in view
    assert r.risk.sentence in w.readout.text()


def test_worst_case_choice_and_tab_in_the_panel(shown, trial, settings):
    p = shown(PlotPanel(), (1150, 560))
    p.set_trial(trial)
    p.set_result(trial.runs[0], settings)
    assert p.tabText(5) == "Decision risk" and p.risk.shown is trial.runs[0]
    p.setCurrentIndex(5)
    p.risk.show_worst.setChecked(True)
    worst = trial.run(trial.worst.risk_run)
    assert worst.verdict is trial.verdict and p.risk.shown is worst
    assert p.risk.shown_risk is trial.worst.risk
    assert trial.worst.risk_run in p.risk.show_worst.text()
    p.risk.show_run.setChecked(True)
    assert p.risk.shown is trial.runs[0]
    # No run selected: the worst case, whatever the choice says.
    p.set_result(None, settings)
    assert p.risk.shown is worst
    OUTPUT.mkdir(exist_ok=True)
    p.set_result(trial.runs[3], settings)
    QApplication.processEvents()
    p.grab().save(str(OUTPUT / "decision_risk_tab.png"))


def test_risk_off_says_so_instead_of_an_empty_plot(shown, runs, settings):
    off = settings.with_changes(risk=False)
    res = analyze_trial(runs[:1], off)
    assert res.runs[0].risk is None
    w = shown(DecisionRiskPlot())
    w.set_trial(res)
    w.set_result(res.runs[0], off)
    assert w.message.isVisible() and not w.plot_widget.isVisible()
    assert "switched off" in w.message.text()
    assert all(not d for d in w.curve_data.values())
    img = w.grab_plot()
    assert not img.isNull() and img.size() == w.message.size() * img.devicePixelRatio()


def test_risk_off_png_is_the_message(shown, runs, settings, tmp_path):
    from PySide6.QtGui import QImage

    off = settings.with_changes(risk=False)
    res = analyze_trial(runs[:1], off)
    w = shown(DecisionRiskPlot())
    w.set_result(res.runs[0], off)
    out = QImage(str(w.save_png(tmp_path / "off.png", width=1600)))
    assert not out.isNull() and out.width() == round(w.message.width() * w.message.devicePixelRatioF())


def test_legend_is_not_cut_off_at_the_default_size(shown, trial, settings):
    w = shown(DecisionRiskPlot(), (1150, 560))
    w.set_trial(trial)
    w.set_result(trial.runs[3], settings)
    QApplication.processEvents()
    legend = w.legend
    right = legend.mapRectToScene(legend.boundingRect()).right()
    assert right <= w.plot_widget.viewport().width()
    for _, lab in legend.items:
        assert lab.mapRectToScene(lab.boundingRect()).right() <= w.plot_widget.viewport().width()


# --- the risk sentence ----------------------------------------------------------------------------


def test_verdict_sentence_states_the_risk_and_the_rule(trial):
    w = trial.worst
    text = risk_sentence(w, trial.settings)
    assert percent(w.risk.verdict_risk) in text
    assert text.endswith("decision rule: the paper's.")
    guarded = risk_sentence(w, replace(trial.settings, decision_rule="risk-guarded"))
    assert guarded.endswith("decision rule: risk-guarded.")
    off = risk_sentence(replace(w, risk=None), replace(trial.settings, risk=False))
    assert off.startswith("Decision risk not computed (off in the settings)")


# --- the window: table columns and the sentence ---------------------------------------------------


@pytest.fixture
def demo_window(qtbot, monkeypatch):
    from heading_gui.ui import dialogs
    from heading_gui.ui.mainwindow import MainWindow

    monkeypatch.setattr(MainWindow, "_maybe_save", lambda self: True)
    monkeypatch.setattr(dialogs, "show_error", lambda *a, **k: pytest.fail(f"error dialog: {a[1:]}"))
    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    assert w.open_demo()
    qtbot.waitUntil(lambda: not w.busy and w.result is not None and w.plots_current, timeout=60_000)
    return w


def test_window_table_sentence_and_tab(qtbot, demo_window):
    w = demo_window
    res, panel = w.result, w.results_panel
    frame = res.to_frame()
    t = panel.table
    heads = [t.horizontalHeaderItem(j).text() for j in range(t.columnCount())]
    assert heads == list(frame.columns) == tbl.headers(res.settings.units, risk=True)
    assert heads[15:] == ["ν_eff", "P(D_x > G)", "P(D_x ≤ T)", "verdict risk", "σ_TS upper bound [°]"]
    shown = [[t.item(i, j).text() for j in range(t.columnCount())] for i in range(t.rowCount())]
    assert shown == tbl.table_cells(frame)
    for i, r in enumerate(res.runs):  # and those cells are the result object's risk
        rk = r.risk
        if rk is None:  # run4: ν̂ too small for a calibrated figure
            assert shown[i][15:] == tbl.table_cells(frame)[i][15:] and r.risk_reason
            continue
        assert shown[i][15:] == [
            tbl.format_cell("nu_eff", rk.nu_eff),
            percent(rk.p_above_good_limit),
            percent(rk.p_below_bad_limit),
            "" if rk.verdict_risk is None else percent(rk.verdict_risk),
            tbl.format_cell("sigma_ts_upper", rk.sigma_ts_upper),
        ]
    assert "decision risk of run" in t.item(len(res.runs), 18).toolTip()
    # the worst-case row: the trial's verdict risk, and the largest σ_TS bound over the runs
    loosest = max(r.risk.sigma_ts_upper for r in res.runs if r.risk is not None)
    assert shown[-1][18] == percent(res.trial_risk.verdict_risk)
    assert shown[-1][19] == tbl.format_cell("sigma_ts_upper", loosest)
    # the demo's fourth run: so strongly correlated that no calibrated figure exists for its GOOD
    r4 = res.run("run4")
    assert r4.verdict is Verdict.GOOD and r4.risk is None and "too few independent" in r4.risk_reason
    # the sentence under the big verdict: the trial's risk, naming its run, and the decision rule
    text = panel.risk_label.text()
    assert panel.risk_label.isVisible()
    assert text == trial_risk_sentence(res)
    assert res.trial_risk.riskiest_run == res.worst.risk_run == "run3"  # the demo is BAD by run3 alone
    assert "limit): run3;" in text  # the run named, never "run run3"
    assert percent(res.trial_risk.verdict_risk) in text and "decision rule: the paper's" in text
    assert panel.risk_label.toolTip() == res.worst.risk.sentence
    # the tab follows the selected run
    w.runs_panel.select("run4")
    qtbot.waitUntil(lambda: w.plot_panel.risk.shown is not None and w.plot_panel.risk.shown.name == "run4")
    w.plot_panel.setCurrentIndex(5)
    QApplication.processEvents()
    OUTPUT.mkdir(exist_ok=True)
    w.grab().save(str(OUTPUT / "window_decision_risk.png"))


# --- the plan dialog ------------------------------------------------------------------------------


def _wheel(widget, steps: int) -> None:
    centre = QPointF(widget.rect().center())
    glob = QPointF(widget.mapToGlobal(QPoint(int(centre.x()), int(centre.y()))))
    ev = QWheelEvent(
        centre,
        glob,
        QPoint(0, 0),
        QPoint(0, 120 * steps),
        Qt.MouseButton.NoButton,
        Qt.KeyboardModifier.NoModifier,
        Qt.ScrollPhase.NoScrollPhase,
        False,
    )
    QApplication.sendEvent(widget, ev)


def _plan_dialog(qtbot, settings, runs=None, selected=None):
    from heading_gui.ui.plan import PlanDialog

    d = PlanDialog(settings, runs, selected)
    qtbot.addWidget(d)
    d.show()
    qtbot.waitExposed(d)
    return d


def test_plan_dialog_equals_plan_trial_with_a_correlation_time(qtbot, settings):
    d = _plan_dialog(qtbot, settings)
    assert d.sigma_max.text() == "0.1" and d.sigma_ref_max.text() == "0.08" and d.m.text() == "0.7"
    assert d.p.currentText() == "0.997" and d.use_tau.isChecked() and not d.use_run.isEnabled()
    d.rate.setText("10")
    d.tau.setText("30")
    d.ratio_good.setText("0.75")
    d.replan()
    direct = plan_trial(
        settings.with_changes(diagnostics=False, risk=False), 10.0, correlation_time_s=30.0, ratio_good=0.75
    )
    assert d.plan == direct and direct.reachable
    v = d.values
    assert v["reachable"] == "yes" and v["n"] == group_digits(direct.n)
    assert v["p_good"].startswith(f"{percent(direct.p_good_at_ratio_good)} ± {percent(direct.mc_se_good)}")
    assert v["p_bad"].startswith(f"{percent(direct.p_bad_at_ratio_bad)} ± {percent(direct.mc_se_bad)}")
    assert f"criterion (5) alone: {percent(direct.p_good_criterion5)}" in v["p_good"]
    assert v["reason"] == direct.reason and direct.duration_s >= 120
    assert f"{group_digits(round(direct.duration_s))} s" in v["duration"]
    # the planned run's OC: criterion (5) at the planned ν, by scipy
    expected = _chi2_oc(direct.nu, settings, FINE_RATIOS, direct.bias_factor)
    for verdict in FIELDS:
        np.testing.assert_allclose(
            d.oc_plot.curve_data["criterion5"][verdict][1], expected[verdict], rtol=1e-9, atol=1e-12
        )
    # at ratio_good the curve reaches 1 − risk, at ratio_bad too (the plan's own numbers)
    g = _chi2_oc(direct.nu, settings, [0.75, 1.2], direct.bias_factor)
    assert g[Verdict.GOOD][0] >= 0.95 and g[Verdict.BAD][1] >= 0.95
    assert [ln.value() for ln in d.oc_plot.marks] == [0.75, 1.2]


def test_plan_dialog_says_a_plan_over_24_h_is_impractical(qtbot, settings):
    d = _plan_dialog(qtbot, settings)
    d.rate.setText("10")
    d.tau.setText("3000")
    d.replan()
    direct = plan_trial(settings.with_changes(diagnostics=False, risk=False), 10.0, correlation_time_s=3000.0)
    assert d.plan == direct and direct.reachable and direct.practical is False
    assert direct.duration_s > 86_400
    v = d.values
    assert v["reachable"] == "yes" and v["practical"].startswith("no")
    assert v["reason"] == direct.reason and "Impractical: longer than 24 h" in v["reason"]
    assert "impractical" in d.headline.text()
    d.tau.setText("5")  # 11 h at the demo's M = 0.7
    d.replan()
    assert d.plan.practical is True and d.plan.duration_s < 86_400 and d.values["practical"] == "yes"
    assert "impractical" not in d.headline.text()


def test_plan_dialog_from_a_run_and_an_unreachable_case(qtbot, settings, runs):
    named = {r.name: r for r in runs}
    d = _plan_dialog(qtbot, settings, named, "run4")
    assert d.use_run.isChecked() and d.run_combo.currentText() == "run4"
    assert float(d.rate.text()) == pytest.approx(10.0)  # the demo's 10 Hz
    measured = measure_correlation(named["run4"], settings)
    direct = plan_trial(settings.with_changes(diagnostics=False, risk=False), 10.0, measured=measured)
    assert d.measured == measured and d.plan == direct
    assert "autocorrelation of run4" in d.values["reason"]
    # GOOD at 0.99·σ_max lies in the dead zone (M = 0.7): unreachable, and the reason says what would do
    d.ratio_good.setText("0.99")
    d.replan()
    unreachable = plan_trial(
        settings.with_changes(diagnostics=False, risk=False), 10.0, measured=measured, ratio_good=0.99
    )
    assert not unreachable.reachable and d.plan == unreachable
    assert d.values["reachable"] == "no" and d.values["n"] == "—"
    assert d.values["reason"] == unreachable.reason and "GOOD is unreachable" in d.values["reason"]
    assert "ratio_good below" in d.values["reason"] and not d.oc_plot.isVisible()
    OUTPUT.mkdir(exist_ok=True)
    d.grab().save(str(OUTPUT / "plan_unreachable.png"))
    # an invalid input: named, nothing planned
    d.rate.setText("fast")
    d.replan()
    assert d.plan is None and "sample rate" in d.problem.text()


def test_plan_dialog_inputs_are_wheel_safe(qtbot, settings):
    from heading_gui.ui.guards import install_wheel_guard

    install_wheel_guard()
    d = _plan_dialog(qtbot, settings)
    combos = d.findChildren(QComboBox)
    assert len(combos) >= 3  # units, P, run
    d.sigma_max.setFocus()
    before = [(c.currentIndex(), c.currentText()) for c in combos]
    for c in combos:
        assert c.focusPolicy() == Qt.FocusPolicy.StrongFocus and not c.hasFocus()
        _wheel(c, -1)
        _wheel(c, 2)
    assert [(c.currentIndex(), c.currentText()) for c in combos] == before


def test_tools_plan_from_the_window_leaves_the_settings_alone(qtbot, demo_window):
    w = demo_window
    before = w.project.settings
    w.runs_panel.select("run2")
    w.act_plan.trigger()
    d = w.plan_dialog
    qtbot.waitExposed(d)
    assert d.isVisible() and not d.isModal()
    assert d.run_combo.currentText() == "run2" and d.use_run.isChecked()
    assert d.sigma_max.text() == f"{before.effective().sigma_max:.10g}"
    d.sigma_max.setText("0.2")
    d.m.setText("0.5")
    d.replan()
    assert d.plan is not None and d.plan_settings.norms.sigma_max == 0.2
    assert w.project.settings == before
    assert not w.busy
    OUTPUT.mkdir(exist_ok=True)
    d.grab().save(str(OUTPUT / "plan_dialog.png"))
    d.close()


def test_tools_plan_follows_the_trial_it_was_opened_for(qtbot, demo_window):
    """Issue 24, item 6: another trial (New, Open, the demo) closes the planner of the last one."""
    import shiboken6

    w = demo_window
    demo_names = [e.name for e in w.project.runs]
    w.act_plan.trigger()
    d = w.plan_dialog
    qtbot.waitExposed(d)
    assert "demo trial" in d.windowTitle()
    assert [d.run_combo.itemText(i) for i in range(d.run_combo.count())] == demo_names and demo_names
    # Tools → Plan again: one planner, not two
    w.act_plan.trigger()
    again = w.plan_dialog
    assert again is not d
    qtbot.waitUntil(lambda: not shiboken6.isValid(d), timeout=5000)
    assert w.new_trial()
    assert w.plan_dialog is None
    qtbot.waitUntil(lambda: not shiboken6.isValid(again), timeout=5000)
    # opened now, it is the new trial's: no runs to measure, its settings, its name
    w.act_plan.trigger()
    fresh = w.plan_dialog
    qtbot.waitExposed(fresh)
    assert fresh.run_combo.count() == 0 and not fresh.use_run.isEnabled() and fresh.use_tau.isChecked()
    new = w.project.settings.effective()
    assert (
        fresh.sigma_max.text() == f"{new.sigma_max:.10g}" and fresh.m.text() == f"{w.project.settings.m:.10g}"
    )
    assert "untitled trial" in fresh.windowTitle()
    # and the demo opened again closes that one too
    assert w.open_demo()
    assert w.plan_dialog is None
    qtbot.waitUntil(lambda: not shiboken6.isValid(fresh), timeout=5000)
    qtbot.waitUntil(lambda: not w.busy, timeout=60_000)


def test_plan_dialog_units_convert_the_norms_and_keep_the_plan(qtbot, settings):
    d = _plan_dialog(qtbot, settings)
    d.rate.setText("10")
    d.replan()
    deg = d.plan
    d.units.setCurrentIndex(d.units.findData("arcmin"))
    d.replan()
    assert float(d.sigma_max.text()) == pytest.approx(6.0, rel=1e-12)  # 0.1° is 6′, not 0.1′
    assert float(d.sigma_ref_max.text()) == pytest.approx(4.8, rel=1e-12)
    assert d.plan_settings.units == "arcmin" and [lab.text() for lab in d.unit_labels] == ["′"] * 3
    # the plan depends on the ratios of the norms only: the same run length in any unit
    assert (d.plan.n, d.plan.reachable) == (deg.n, deg.reachable)
    assert d.plan.nu == pytest.approx(deg.nu, rel=1e-12)


def test_diagnostics_text_shows_the_effective_n_as_the_table_does(trial):
    """ν_eff = 1.77 was shown as "2" in the diagnostics (issue 24, item 7): one format everywhere."""
    from heading_gui.analysis.table import format_cell
    from heading_gui.ui.panels import ResultsPanel

    r = next(r for r in trial.runs if r.diagnostics is not None)
    low = replace(r, diagnostics=replace(r.diagnostics, effective_n=1.77))
    text = ResultsPanel.diagnostics_html(replace(trial, runs=(low,)), low.name)
    assert "effective sample size ≈ 1.77 of" in text
    assert format_cell("nu_eff", 1.77) == "1.77"
