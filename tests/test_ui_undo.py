"""Undo and redo in the main window (issue 13, item 2): every change of a setting, a run, an
excluded interval or the metadata is one named command; undo restores the exact values and the
results computed with them (checked against an analysis the test runs itself), and the title's
``*`` follows the undo stack back to the state saved."""

from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence
from test_ui_window import (  # the window's own test helpers (patched dialogs, typing, waiting)
    OUTPUT,
    WAIT_MS,
    assert_table_matches,
    calls,  # noqa: F401  (a fixture)
    demo,  # noqa: F401  (a fixture)
    demo_settings,
    trial_runs,
    type_into,
    wait_result,
    window,  # noqa: F401  (a fixture)
)

from heading_gui.analysis import analyze_trial


def edit_menu(w):
    return w.edit_menu


def test_undo_a_norm_restores_the_value_and_the_result(qtbot, demo):  # noqa: F811
    w = demo
    sp = w.settings_panel
    original = w.project.settings
    assert original == demo_settings()  # the demo's own σ_max 0.1 and trim 900 s
    shown = w.results_panel.table_text()
    assert not w.isWindowModified() and not w.act_undo.isEnabled()
    assert w.act_undo.text() == "Undo" and w.act_undo.shortcut() == QKeySequence(
        QKeySequence.StandardKey.Undo
    )
    assert w.act_redo.shortcut() == QKeySequence(QKeySequence.StandardKey.Redo)
    assert w.act_undo in edit_menu(w).actions() and w.act_redo in edit_menu(w).actions()

    type_into(qtbot, sp.sigma_max, "0.13")  # backspace and 4 keys: "0", "0.", "0.1", "0.13"
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_max == 0.13)
    # One command for the typing, named with the value before and after it.
    assert w.undo_stack.count() == 1
    assert w.act_undo.text() == "Undo σ_max 0.1 → 0.13"
    assert w.isWindowModified() and "*" in w.windowTitle().replace("[*]", "*")
    assert_table_matches(w, analyze_trial(trial_runs(w), demo_settings(sigma_max=0.13)))

    w.act_undo.trigger()
    assert sp.sigma_max.text() == "0.1"
    assert w.project.settings == original and sp.settings() == original  # the exact Settings
    assert w.undo_stack.count() == 1, "the undo itself must not push a command"
    wait_result(qtbot, w, lambda r: r.settings == original)
    assert w.results_panel.table_text() == shown
    assert_table_matches(w, analyze_trial(trial_runs(w), demo_settings()))
    assert not w.isWindowModified()  # back at the state opened: nothing unsaved
    assert w.act_redo.text() == "Redo σ_max 0.1 → 0.13"

    w.act_redo.trigger()
    assert sp.sigma_max.text() == "0.13" and w.project.settings.norms.sigma_max == 0.13
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_max == 0.13)
    assert w.isWindowModified()


def test_typing_in_two_fields_gives_two_commands_and_undo_takes_each_back(qtbot, demo):  # noqa: F811
    w = demo
    sp = w.settings_panel
    type_into(qtbot, sp.sigma_max, "0.125")
    sp.m.setFocus()  # another field: a new command, not merged into σ_max's
    w._on_focus_changed()  # offscreen focus changes may not be reported: as Qt does on a click
    type_into(qtbot, sp.m, "0.5")
    wait_result(qtbot, w, lambda r: r.settings.m == 0.5 and r.settings.norms.sigma_max == 0.125)
    assert w.undo_stack.count() == 2
    assert w.act_undo.text() == "Undo M 0.7 → 0.5"
    w.act_undo.trigger()
    assert (sp.m.text(), sp.sigma_max.text()) == ("0.7", "0.125")
    assert w.act_undo.text() == "Undo σ_max 0.1 → 0.125"
    w.act_undo.trigger()
    assert sp.sigma_max.text() == "0.1" and w.project.settings == demo_settings()
    wait_result(qtbot, w, lambda r: r.settings == demo_settings())
    assert not w.isWindowModified()


def test_typing_back_the_old_value_leaves_nothing_to_undo(qtbot, demo):  # noqa: F811
    w = demo
    type_into(qtbot, w.settings_panel.sigma_max, "0.2")
    type_into(qtbot, w.settings_panel.sigma_max, "0.1")
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_max == 0.1)
    assert w.undo_stack.count() == 0 and not w.isWindowModified()


def test_undo_after_save_marks_the_trial_modified_again(qtbot, demo, tmp_path, calls):  # noqa: F811
    w = demo
    type_into(qtbot, w.settings_panel.trim, "600")
    wait_result(qtbot, w, lambda r: r.settings.trim_start == 600)
    assert w.save_as(tmp_path / "t.hgtrial")
    assert not w.isWindowModified()
    w.act_undo.trigger()  # to the demo's 900 s: not what the file holds
    assert w.project.settings.trim_start == 900 and w.isWindowModified()
    w.act_redo.trigger()
    assert w.project.settings.trim_start == 600 and not w.isWindowModified()


def test_units_change_is_one_command_and_undo_restores_the_exact_norms(qtbot, demo):  # noqa: F811
    w = demo
    sp = w.settings_panel
    sp.units.setCurrentIndex(sp.units.findData("arcmin"))
    wait_result(qtbot, w, lambda r: r.settings.units == "arcmin")
    assert w.project.settings.norms.sigma_max == pytest.approx(6.0)
    assert w.act_undo.text() == "Undo units ° → ′"
    w.act_undo.trigger()
    assert w.project.settings == demo_settings()  # 0.1°, not 6′/60 rounded
    assert sp.units.currentData() == "deg" and sp.sigma_max.text() == "0.1"


def test_runs_rename_remove_leave_out_and_intervals_are_undone(qtbot, demo, calls):  # noqa: F811
    w = demo
    names = [e.name for e in w.project.runs]
    full = analyze_trial(trial_runs(w), demo_settings())

    assert w.rename_run("run2", "second")
    assert w.act_undo.text() == "Undo rename run 'run2' → 'second'"
    wait_result(qtbot, w, lambda r: "second" in [x.name for x in r.runs])
    w.act_undo.trigger()
    assert [e.name for e in w.project.runs] == names
    wait_result(qtbot, w, lambda r: [x.name for x in r.runs] == names)

    w.remove_runs(["run3"])
    assert w.act_undo.text() == "Undo remove run 'run3'"
    wait_result(qtbot, w, lambda r: len(r.runs) == 3)
    w.act_undo.trigger()
    assert [e.name for e in w.project.runs] == names
    # The removed run's data come back with it: analysed at once, no re-import, same numbers.
    wait_result(qtbot, w, lambda r: len(r.runs) == 4)
    assert_table_matches(w, full)

    assert w.leave_out_run("run1", "sensor warming up")
    assert w.act_undo.text() == "Undo leave out run 'run1'"
    wait_result(qtbot, w, lambda r: len(r.runs) == 3)
    w.act_undo.trigger()
    e = w.entry("run1")
    assert e.include and e.left_out_reason == ""
    wait_result(qtbot, w, lambda r: len(r.runs) == 4)

    w.move_run("run4", -1)
    assert [e.name for e in w.project.runs] == ["run1", "run2", "run4", "run3"]
    w.act_undo.trigger()
    assert [e.name for e in w.project.runs] == names

    w.runs_panel.select("run2")
    sp = w.settings_panel
    sp.excluded_add.click()  # 900..960 s (the trim's end + 60 s, not zoomed)
    assert w.entry("run2").excluded == [(900.0, 960.0)]
    assert w.act_undo.text() == "Undo excluded intervals of 'run2'"
    wait_result(qtbot, w, lambda r: r.run("run2").n < full.run("run2").n)
    w.act_undo.trigger()
    assert w.entry("run2").excluded == [] and sp.excluded_table.rowCount() == 0
    wait_result(qtbot, w, lambda r: r.run("run2").n == full.run("run2").n)
    assert_table_matches(w, full)
    assert not w.isWindowModified()
    assert not calls.errors


def test_adding_a_run_is_undone_and_redone(qtbot, demo, tmp_path, calls):  # noqa: F811
    from test_ui_window import drop_files, write_run_csv

    w = demo
    path = write_run_csv(tmp_path / "extra.csv")
    drop_files(w, [path])
    qtbot.waitUntil(lambda: w.import_dialog is not None and w.import_dialog.preview_ready, timeout=WAIT_MS)
    qtbot.waitUntil(lambda: w.import_dialog.ok_button.isEnabled(), timeout=WAIT_MS)
    qtbot.mouseClick(w.import_dialog.ok_button, Qt.MouseButton.LeftButton)
    wait_result(qtbot, w, lambda r: len(r.runs) == 5)
    assert w.act_undo.text() == "Undo add run 'extra'"
    w.act_undo.trigger()
    assert [e.name for e in w.project.runs] == ["run1", "run2", "run3", "run4"]
    wait_result(qtbot, w, lambda r: len(r.runs) == 4)
    assert not w.isWindowModified()
    w.act_redo.trigger()
    wait_result(qtbot, w, lambda r: len(r.runs) == 5)
    assert w.runs_panel.rows()[-1].samples == 3000  # its data came back with it


def test_metadata_edit_with_latitude_is_one_command(qtbot, demo, monkeypatch):  # noqa: F811
    from dataclasses import replace

    from heading_gui.ui import dialogs

    w = demo
    monkeypatch.setattr(
        dialogs, "edit_metadata", lambda parent, meta: replace(meta, ship="MV Other", latitude=45.0)
    )
    w.edit_metadata()
    assert w.project.meta.ship == "MV Other" and w.project.settings.latitude == 45.0
    assert w.act_undo.text() == "Undo edit trial metadata" and w.undo_stack.count() == 1
    w.act_undo.trigger()
    assert w.project.meta.ship == "MV Demonstrator" and w.project.meta.latitude == 59.9
    assert w.project.settings.latitude == 59.9 and w.settings_panel.latitude.text() == "59.9"
    assert not w.isWindowModified()


def test_screenshot_of_the_edit_menu(qtbot, demo):  # noqa: F811
    w = demo
    type_into(qtbot, w.settings_panel.sigma_max, "0.13")
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_max == 0.13)
    menu = edit_menu(w)
    menu.popup(w.mapToGlobal(w.menuBar().geometry().bottomLeft()))
    qtbot.waitExposed(menu)
    qtbot.wait(50)
    OUTPUT.mkdir(exist_ok=True)
    shot = menu.grab()
    assert shot.save(str(Path(OUTPUT) / "edit_menu_undo.png"))
    assert any(a.text() == "Undo σ_max 0.1 → 0.13" for a in menu.actions())
    menu.close()


def test_ctrl_z_in_a_field_without_typing_of_its_own_undoes_the_last_change(qtbot, demo):  # noqa: F811
    w = demo
    sp = w.settings_panel
    type_into(qtbot, sp.sigma_max, "0.13")
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_max == 0.13)
    w.activateWindow()
    sp.m.setFocus()  # nothing typed in M: Ctrl+Z there is Edit → Undo, not M's own (empty) undo
    qtbot.keyClick(sp.m, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    assert sp.sigma_max.text() == "0.1" and w.project.settings == demo_settings()
    assert sp.m.text() == "0.7"
    wait_result(qtbot, w, lambda r: r.settings == demo_settings())
    assert not w.isWindowModified()
