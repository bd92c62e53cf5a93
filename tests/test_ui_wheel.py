"""The mouse wheel over the settings panel scrolls it and never changes a setting (issue: scrolling
the panel changed the drift removal, and the results, as the combo passed under the pointer)."""

from __future__ import annotations

from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QWheelEvent
from PySide6.QtWidgets import QAbstractSpinBox, QApplication, QComboBox, QScrollArea

from heading_gui.ui.panels import SettingsPanel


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


def _state(panel: SettingsPanel) -> list:
    out = [(c.objectName(), c.currentIndex(), c.currentText()) for c in panel.findChildren(QComboBox)]
    out += [(s.objectName(), s.text()) for s in panel.findChildren(QAbstractSpinBox)]
    return out


def _panel(qtbot, monkeypatch):
    from heading_gui.ui.mainwindow import MainWindow

    monkeypatch.setattr(MainWindow, "_maybe_save", lambda self: True)  # no "save changes?" on close
    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1200, 500)  # short: the settings panel must scroll
    w.show()
    qtbot.waitExposed(w)
    panel = w.findChild(SettingsPanel)
    assert panel is not None
    return w, panel


def test_wheel_over_unfocused_inputs_changes_nothing_and_scrolls(qtbot, monkeypatch) -> None:
    w, panel = _panel(qtbot, monkeypatch)
    combos = panel.findChildren(QComboBox)
    assert len(combos) >= 5  # units, P, the two models, drift removal
    w.setFocus()
    before, settings_before = _state(panel), panel.settings()
    scroll = panel.findChild(QScrollArea).verticalScrollBar()
    assert scroll.maximum() > 0
    scroll.setValue(0)
    for widget in combos + panel.findChildren(QAbstractSpinBox):
        assert not widget.hasFocus()
        for steps in (-1, -1, 1, -2, 3):
            _wheel(widget, steps)
        assert widget.focusPolicy() == Qt.FocusPolicy.StrongFocus
    assert _state(panel) == before
    assert panel.settings() == settings_before
    scroll.setValue(0)
    _wheel(panel.detrend if hasattr(panel, "detrend") else combos[-1], -3)  # towards the end
    assert scroll.value() > 0  # the panel scrolled instead


def test_wheel_still_works_in_a_focused_field(qtbot, monkeypatch) -> None:
    _w, panel = _panel(qtbot, monkeypatch)
    combo = panel.detrend
    combo.setFocus()
    qtbot.waitUntil(combo.hasFocus, timeout=2000)
    start = combo.currentIndex()
    _wheel(combo, -1)
    assert combo.currentIndex() == start + 1
