"""The window shows how a run was paired and a too-few-samples verdict (issue 22): the import
dialog's pairing choice reaches the run's options and its result; the numbers are those of an
analysis the test runs itself on the same files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt
from test_pairing import jittered, small_csv, truth_slow
from test_ui_window import OUTPUT, WAIT_MS, calls, drop_files, make_window, wait_result  # noqa: F401

from heading_gui.analysis import analyze_trial
from heading_gui.io.pairing import load_run


@pytest.fixture
def window(qtbot, calls):  # noqa: F811
    return make_window(qtbot)


def import_with(qtbot, w, paths: list[Path], **choices: str):
    drop_files(w, paths)
    qtbot.waitUntil(lambda: w.import_dialog is not None and w.import_dialog.preview_ready, timeout=WAIT_MS)
    dlg = w.import_dialog
    if len(paths) > 1:
        dlg.one_run.click()
    for role, text in choices.items():
        if role == "pairing":
            dlg.pairing_combo.setCurrentIndex(dlg.pairing_combo.findData(text))
        else:
            getattr(dlg, f"{role}_combo").setCurrentText(text)
    qtbot.waitUntil(lambda: dlg.preview_ready and dlg.ok_button.isEnabled(), timeout=WAIT_MS)
    return dlg


def test_nearest_pairing_chosen_in_the_import_dialog(qtbot, window, tmp_path, calls):  # noqa: F811
    w = window
    files, (_, ts, _, rs) = jittered(tmp_path, truth_slow)
    dlg = import_with(qtbot, w, files, ts="gyro", rs="ref", pairing="nearest")
    assert dlg.options()["pairing"] == "nearest"
    OUTPUT.mkdir(exist_ok=True)
    dlg.grab().save(str(OUTPUT / "pairing-import-dialog.png"))  # for a look, not an assertion
    qtbot.mouseClick(dlg.ok_button, Qt.MouseButton.LeftButton)
    wait_result(qtbot, w, lambda r: len(r.runs) == 1)
    assert w.project.runs[0].options.get("pairing") == "nearest"
    got = w.result.runs[0]
    expected = analyze_trial(
        [load_run(files, ts="gyro", rs="ref", pairing="nearest").run], w.result.settings
    ).runs[0]
    assert got.pairing.method == "nearest" and got.variance == expected.variance
    # the nearest pairs are the samples as written: D̃x by hand
    assert got.variance == pytest.approx(np.var((ts - rs + 180) % 360 - 180, ddof=1), rel=1e-9)
    html = w.results_panel.diagnostics.toPlainText()
    assert "Pairing" in html and "nearest" in html
    w.grab().save(str(OUTPUT / "pairing-window.png"))
    assert not calls.errors


def test_a_ten_sample_run_shows_undecided_and_no_risk(qtbot, window, tmp_path, calls):  # noqa: F811
    w = window
    dlg = import_with(qtbot, w, [small_csv(tmp_path, 10)])
    qtbot.mouseClick(dlg.ok_button, Qt.MouseButton.LeftButton)
    wait_result(qtbot, w, lambda r: len(r.runs) == 1)
    r = w.result.runs[0]
    assert r.verdict.value == "undecided" and r.paper_verdict.value == "good" and r.risk is None
    panel = w.results_panel
    text = panel.reason_label.text()
    assert "too few samples for a verdict (n = 10" in text
    assert panel.risk_label.text().startswith("Decision risk not available: run n10: too few samples")
    assert "Decision risk not available" in panel.diagnostics.toPlainText()
    cells = [panel.table.item(0, c).text() for c in range(panel.table.columnCount())]
    assert "n/a" in cells and not any("< 0.01" in c for c in cells)
    OUTPUT.mkdir(exist_ok=True)
    w.grab().save(str(OUTPUT / "too-few-window.png"))
    assert not calls.errors
