"""The decision rule and the risk switch in the settings panel (issue 11, item 3): chosen by the
user, undoable, and never reset behind the user's back by an edit of another field."""

from __future__ import annotations

from dataclasses import replace

from test_ui_window import (  # the window's own test helpers (patched dialogs, typing, waiting)
    calls,  # noqa: F401  (a fixture)
    demo,  # noqa: F401  (a fixture)
    trial_runs,
    type_into,
    wait_result,
    window,  # noqa: F401  (a fixture)
)

from heading_gui.analysis import Verdict, analyze_trial


def test_choosing_the_risk_guarded_rule_changes_run4_and_undo_takes_it_back(qtbot, demo):  # noqa: F811
    w = demo
    sp = w.settings_panel
    assert w.project.settings.decision_rule == "paper"
    assert sp.decision_rule.currentData() == "paper" and sp.risk.isChecked()
    assert w.result.run("run4").verdict is Verdict.GOOD  # the paper's GOOD, with a large risk
    sp.decision_rule.setCurrentIndex(sp.decision_rule.findData("risk-guarded"))
    wait_result(qtbot, w, lambda r: r.settings.decision_rule == "risk-guarded")
    expected = analyze_trial(trial_runs(w), w.project.settings)
    assert expected.settings.decision_rule == "risk-guarded"
    assert w.result.run("run4").verdict is expected.run("run4").verdict is Verdict.UNDECIDED
    assert w.act_undo.text() == "Undo decision rule paper → risk-guarded"
    w.act_undo.trigger()
    assert sp.decision_rule.currentData() == "paper"
    wait_result(qtbot, w, lambda r: r.settings.decision_rule == "paper")
    assert w.result.run("run4").verdict is Verdict.GOOD


def test_an_edit_of_another_field_keeps_the_rule_and_the_risk_switch(qtbot, demo):  # noqa: F811
    # A project saved with the risk-guarded rule and the risk off: typing a new σ_max must not
    # bring back the defaults of the fields the panel used not to have.
    w = demo
    sp = w.settings_panel
    guarded = replace(w.project.settings, decision_rule="risk-guarded", risk=False)
    w.project.settings = guarded
    sp.set_settings(guarded, guarded.latitude, exact=True)
    assert sp.decision_rule.currentData() == "risk-guarded" and not sp.risk.isChecked()
    type_into(qtbot, sp.sigma_max, "0.12")
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_max == 0.12)
    s = w.project.settings
    assert s.decision_rule == "risk-guarded" and s.risk is False
    assert w.result.settings.decision_rule == "risk-guarded"


def test_the_risk_switch_turns_the_risk_off_and_on(qtbot, demo):  # noqa: F811
    w = demo
    sp = w.settings_panel
    assert w.result.run("run1").risk is not None
    sp.risk.setChecked(False)
    wait_result(qtbot, w, lambda r: not r.settings.risk)
    assert all(r.risk is None for r in w.result.runs)
    # the paper's verdicts do not depend on the switch
    on = analyze_trial(trial_runs(w), replace(w.project.settings, risk=True))
    assert [r.verdict for r in w.result.runs] == [r.verdict for r in on.runs]
    w.act_undo.trigger()
    wait_result(qtbot, w, lambda r: r.settings.risk)
    assert w.result.run("run1").risk is not None


def test_acceptable_risk_field_next_to_the_rule_typed_checked_and_undone(qtbot, demo):  # noqa: F811
    """Issue 24, item 3: settings.risk_limit has its own field; the guarded rule's reasons and the
    uncertain-verdict warnings follow it, undo takes it back, a value outside (0, 0.5] is refused."""
    w = demo
    sp = w.settings_panel
    assert sp.risk_limit.currentText() == "0.05" and w.project.settings.risk_limit == 0.05
    # next to the decision rule, in the same box
    assert sp.risk_limit.parentWidget() is sp.decision_rule.parentWidget()
    type_into(qtbot, sp.risk_limit.lineEdit(), "0.2")
    wait_result(qtbot, w, lambda r: r.settings.risk_limit == 0.2)
    assert w.project.settings.risk_limit == 0.2
    run4 = w.result.run("run4")
    assert run4.verdict is Verdict.GOOD  # the paper's rule: the limit only flags the risk
    # (its risk is not available now, issue 24: ν̂ ≈ 12 cannot be calibrated; its warning says so)
    assert run4.risk is None and any("has no decision risk" in x for x in run4.warnings)
    assert w.act_undo.text() == "Undo acceptable risk 0.05 → 0.2"
    type_into(qtbot, sp.risk_limit.lineEdit(), "0.7")
    assert sp.error is not None and sp.error.field == "risk_limit"
    assert "Acceptable risk" in sp.status.text() and w.project.settings.risk_limit == 0.2
    type_into(qtbot, sp.risk_limit.lineEdit(), "0.2")
    w.act_undo.trigger()
    assert sp.risk_limit.currentText() == "0.05"
    wait_result(qtbot, w, lambda r: r.settings.risk_limit == 0.05)


def test_acceptable_risk_field_ignores_the_wheel_when_not_focused(qtbot, demo):  # noqa: F811
    from PySide6.QtCore import QPoint, QPointF, Qt
    from PySide6.QtGui import QWheelEvent
    from PySide6.QtWidgets import QApplication

    from heading_gui.ui.guards import install_wheel_guard

    install_wheel_guard()
    sp = demo.settings_panel
    sp.sigma_max.setFocus()
    assert sp.risk_limit.focusPolicy() == Qt.FocusPolicy.StrongFocus and not sp.risk_limit.hasFocus()
    before = sp.risk_limit.currentText()
    centre = QPointF(sp.risk_limit.rect().center())
    for steps in (-1, 2):
        ev = QWheelEvent(
            centre,
            QPointF(sp.risk_limit.mapToGlobal(centre.toPoint())),
            QPoint(0, 0),
            QPoint(0, 120 * steps),
            Qt.MouseButton.NoButton,
            Qt.KeyboardModifier.NoModifier,
            Qt.ScrollPhase.NoScrollPhase,
            False,
        )
        QApplication.sendEvent(sp.risk_limit, ev)
    assert sp.risk_limit.currentText() == before and demo.project.settings.risk_limit == 0.05
