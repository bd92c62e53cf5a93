"""A new trial (issue 13, item 3): it starts from the documented defaults or a norm preset, never
from the last trial's trim, intervals or protocol number; settings that leave a run without
samples are marked at the field, and the mark and the status bar clear once fixed."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from PySide6.QtCore import Qt
from test_ui_window import (  # the window's own test helpers (patched dialogs, typing, waiting)
    OUTPUT,
    WAIT_MS,
    assert_table_matches,
    calls,  # noqa: F401  (a fixture)
    demo,  # noqa: F401  (a fixture)
    drop_files,
    type_into,
    wait_result,
    window,  # noqa: F401  (a fixture)
    write_run_csv,
)

from heading_gui.analysis import Norms, Settings, analyze_trial
from heading_gui.io import presets as io_presets
from heading_gui.io.pairing import load_run
from heading_gui.io.project import load_project
from heading_gui.report.protocol import ProtocolInfo
from heading_gui.ui import dialogs, presets_ui, state

TEN_MINUTES = 1200  # samples at 2 Hz: t = 0 … 599.5 s


def add_run(qtbot, w, path: Path, n_runs: int) -> None:
    drop_files(w, [path])
    qtbot.waitUntil(lambda: w.import_dialog is not None and w.import_dialog.preview_ready, timeout=WAIT_MS)
    qtbot.waitUntil(lambda: w.import_dialog.ok_button.isEnabled(), timeout=WAIT_MS)
    qtbot.mouseClick(w.import_dialog.ok_button, Qt.MouseButton.LeftButton)
    wait_result(qtbot, w, lambda r: len(r.runs) == n_runs)


def test_new_trial_after_the_demo_analyses_a_ten_minute_log(qtbot, demo, tmp_path, calls):  # noqa: F811
    from heading_gui.ui.mainwindow import DEFAULT_SETTINGS

    w = demo
    assert w.project.settings.trim_start == 900.0  # the demo's stabilization trim
    w.runs_panel.select("run1")
    w.settings_panel.excluded_add.click()
    assert w.entry("run1").excluded
    w.act_new.trigger()  # the demo is discarded (the patched question answers so)
    assert w.project.settings == DEFAULT_SETTINGS
    assert (DEFAULT_SETTINGS.trim_start, DEFAULT_SETTINGS.detrend) == (0.0, "none")
    assert (DEFAULT_SETTINGS.norms.sigma_max, DEFAULT_SETTINGS.norms.sigma_ref_max) == (0.1, 0.08)
    assert w.settings_panel.trim.text() == "0" and w.settings_panel.m.text() == "1"
    assert not w.project.runs and w.undo_stack.count() == 0 and not w.isWindowModified()

    path = write_run_csv(tmp_path / "ten minutes.csv", n=TEN_MINUTES)
    add_run(qtbot, w, path, 1)
    r = w.result.runs[0]
    assert r.n == TEN_MINUTES  # every sample analysed: no trim taken over from the demo
    assert w.project.runs[0].excluded == []
    expected = analyze_trial([load_run([path], name="ten minutes").run], DEFAULT_SETTINGS)
    assert_table_matches(w, expected)
    assert w.settings_panel.status.text().startswith("✓ Settings valid")
    assert not calls.errors


def test_a_trim_longer_than_the_run_is_marked_at_the_field_until_fixed(qtbot, window, tmp_path, calls):  # noqa: F811
    w = window
    sp = w.settings_panel
    path = write_run_csv(tmp_path / "short.csv", n=TEN_MINUTES)
    add_run(qtbot, w, path, 1)
    good = w.result
    type_into(qtbot, sp.trim, "900")
    qtbot.waitUntil(lambda: not w.busy and sp.analysis_problem is not None, timeout=WAIT_MS)
    assert w.result is good  # the last result that could be computed stays
    assert sp.trim.property("invalid") is True
    reason = sp.trim.toolTip()
    assert "only 0 samples left" in reason and "the stabilization trim of 900 s drops 1\u202f200" in reason
    assert "the run lasts 599.5 s" in reason and "'short'" in reason
    assert "✓" not in sp.status.text() and "Stabilization trim" in sp.status.text()
    assert w.statusBar().currentMessage().startswith("Cannot analyse:")
    OUTPUT.mkdir(exist_ok=True)
    assert w.grab().save(str(OUTPUT / "trim_longer_than_run.png"))
    assert sp.grab().save(str(OUTPUT / "trim_longer_than_run_panel.png"))

    type_into(qtbot, sp.trim, "0")
    wait_result(qtbot, w, lambda r: r is not good and r.runs[0].n == TEN_MINUTES)
    assert sp.analysis_problem is None and sp.trim.property("invalid") is False
    assert sp.status.text().startswith("✓ Settings valid")
    assert w.statusBar().currentMessage() == ""
    assert not calls.errors


def test_an_exclusion_over_the_whole_run_is_marked_at_the_intervals(qtbot, window, tmp_path, calls):  # noqa: F811
    w = window
    sp = w.settings_panel
    path = write_run_csv(tmp_path / "short.csv", n=TEN_MINUTES)
    add_run(qtbot, w, path, 1)
    w.runs_panel.select("short")
    sp.excluded_add.click()  # 0 … 60 s
    assert w.entry("short").excluded == [(0.0, 60.0)]
    run = replace(load_run([path], name="short").run, excluded=((0.0, 60.0),))
    n_left = analyze_trial([run], w.project.settings).runs[0].n
    assert TEN_MINUTES - 122 <= n_left <= TEN_MINUTES - 119
    wait_result(qtbot, w, lambda r: r.runs[0].n == n_left)
    sp.excluded_table.item(0, 1).setText("700")
    qtbot.waitUntil(lambda: not w.busy and sp.analysis_problem is not None, timeout=WAIT_MS)
    assert sp.analysis_problem[0] == "excluded"
    assert "excluded intervals drop 1\u202f200" in sp.excluded_status.text()
    assert "✓" not in sp.status.text()
    w.act_undo.trigger()  # back to 0 … 60 s
    assert w.entry("short").excluded == [(0.0, 60.0)]
    wait_result(qtbot, w, lambda r: r.runs[0].n == n_left)
    assert sp.analysis_problem is None and sp.status.text().startswith("✓ Settings valid")
    assert "1 interval(s) excluded" in sp.excluded_status.text()


def test_the_protocol_number_belongs_to_the_trial(qtbot, demo, tmp_path, calls, monkeypatch):  # noqa: F811
    w = demo
    w._remember_protocol(
        ProtocolInfo(protocol_number="T-1", checked_by="B. Checker", remarks="sea state 3", operator="A. T"),
        "A4",
    )
    assert w.project.meta.protocol_number == "T-1"
    again = w._protocol_defaults()  # the same trial: its number and remarks come back
    assert (again.protocol_number, again.remarks, again.checked_by) == ("T-1", "sea state 3", "B. Checker")
    remembered = state.protocol_info()
    assert "protocol_number" not in remembered and "remarks" not in remembered
    saved = tmp_path / "with number.hgtrial"
    assert w.save_as(saved)
    assert json.loads(saved.read_text(encoding="utf-8"))["meta"]["protocol_number"] == "T-1"
    from heading_gui.report.protocol import _resolve_text

    # A protocol written without a number (the command line's report) prints the trial's.
    assert _resolve_text(load_project(saved), ProtocolInfo()).protocol_number == "T-1"

    w.act_new.trigger()
    add_run(qtbot, w, write_run_csv(tmp_path / "next.csv", n=TEN_MINUTES), 1)
    asked = []

    def ask_protocol_info(parent, info, page_size="A4", **kw):
        asked.append(info)
        return None  # cancelled

    monkeypatch.setattr(dialogs, "ask_protocol_info", ask_protocol_info)
    w.act_pdf.trigger()
    assert len(asked) == 1
    info = asked[0]
    assert info.protocol_number == "" and info.remarks == ""  # never the other trial's
    assert (info.checked_by, info.operator) == ("B. Checker", "A. T")  # names may be remembered

    assert w.open_project(saved)  # the trial's own number comes back with it
    wait_result(qtbot, w)
    assert w._protocol_defaults().protocol_number == "T-1"


def test_a_norm_preset_saved_and_loaded_into_a_new_trial(qtbot, demo, tmp_path, calls, monkeypatch):  # noqa: F811
    from heading_gui.ui.mainwindow import DEFAULT_SETTINGS

    w = demo
    sp = w.settings_panel
    type_into(qtbot, sp.sigma_max, "0.25")
    sp.rs_model.setCurrentIndex(sp.rs_model.findData("uniform"))
    sp.p.setCurrentText("0.99")
    wait_result(qtbot, w, lambda r: r.settings.p == 0.99 and r.settings.rs_model == "uniform")
    source = w.project.settings
    monkeypatch.setattr(
        presets_ui, "ask_preset_name", lambda parent, title, default="": "IMO A.424 gyrocompass"
    )
    w.presets_menu.aboutToShow.emit()
    save = next(a for a in w.presets_menu.actions() if a.text().startswith("&Save current norms"))
    save.trigger()
    path = state.data_dir() / io_presets.FILE_NAME
    stored = json.loads(path.read_text(encoding="utf-8"))["presets"]
    assert [p["name"] for p in stored] == ["IMO A.424 gyrocompass"]
    assert stored[0]["settings"]["sigma_max"] == 0.25 and stored[0]["settings"]["m"] == 0.7

    w.new_from_preset_menu.aboutToShow.emit()
    item = next(a for a in w.new_from_preset_menu.actions() if a.text() == "IMO A.424 gyrocompass")
    item.trigger()  # File → New trial from preset → IMO A.424 gyrocompass (the demo discarded)
    expected = replace(
        DEFAULT_SETTINGS,
        norms=Norms(0.25, 0.08),
        m=0.7,
        p=0.99,
        rs_model="uniform",
    )
    assert w.project.settings == expected and w.settings_panel.settings() == expected
    # The norms of the preset, with the new trial's own defaults for the rest.
    assert io_presets.preset_values(w.project.settings) == io_presets.preset_values(source)
    assert w.project.settings.trim_start == 0.0 and source.trim_start == 900.0
    assert not w.project.runs and not w.isWindowModified()

    # Loading it into a trial is one command: Undo gives the trial its norms back.
    w._apply_settings(DEFAULT_SETTINGS)
    w.undo_stack.clear()
    assert w.load_norm_preset("imo a.424 GYROCOMPASS")  # the name as typed, whatever its case
    assert w.project.settings == expected
    assert w.act_undo.text() == "Undo load norm preset 'imo a.424 GYROCOMPASS'"
    w.act_undo.trigger()
    assert w.project.settings == DEFAULT_SETTINGS


def test_a_secant_preset_in_a_new_trial_asks_for_the_latitude(qtbot, demo, tmp_path, calls):  # noqa: F811
    w = demo
    sp = w.settings_panel
    sp.secant.setChecked(True)  # the demo has a latitude (59.9°)
    wait_result(qtbot, w, lambda r: r.settings.secant_norms)
    assert w.save_norm_preset("gyro X·sec φ")
    assert w.new_trial("gyro X·sec φ")
    assert sp.secant.isChecked() and sp.latitude.property("invalid") is True
    assert "latitude" in sp.latitude.toolTip() and "✗ Latitude" in sp.status.text()
    type_into(qtbot, sp.latitude, "60")
    assert sp.settings().secant_norms and sp.settings().latitude == 60.0
    assert sp.settings().effective().sigma_max == pytest.approx(0.2)  # 0.1 / cos 60°


def test_a_damaged_preset_file_is_said_and_kept(qtbot, window, calls):  # noqa: F811
    w = window
    path = state.data_dir() / io_presets.FILE_NAME
    good = io_presets.preset_from_settings("good", Settings(Norms(0.2, 0.1)))
    blob = {
        "format": io_presets.FORMAT,
        "format_version": 1,
        "presets": [good.to_dict(), {"name": "bad", "settings": {"sigma_max": "x", "sigma_ref_max": 0.1}}],
    }
    path.write_text(json.dumps(blob), encoding="utf-8")
    w.presets_menu.aboutToShow.emit()
    names = [a.text() for a in w.presets_menu.actions()]
    assert "good" in names and "bad" not in names
    assert "preset 2 'bad': sigma_max: must be a number" in w.statusBar().currentMessage()
    assert w.save_norm_preset("another")
    assert [p.name for p in io_presets.read_presets(path)[0]] == ["good", "another"]
    assert "bad" in path.with_suffix(".broken.json").read_text(encoding="utf-8")  # not lost
    assert w.delete_norm_preset("good") and w.rename_norm_preset("another", "renamed")
    assert [p.name for p in io_presets.read_presets(path)[0]] == ["renamed"]
    dlg = presets_ui.ManagePresetsDialog(w, w)
    assert dlg.list.count() == 1 and "σ_max 0.1" in dlg.details.text()
    dlg.deleteLater()


def test_screenshot_of_the_presets_menu(qtbot, demo):  # noqa: F811
    w = demo
    assert w.save_norm_preset("IMO A.424 gyrocompass")
    w.presets_menu.aboutToShow.emit()
    w.edit_menu.popup(w.mapToGlobal(w.menuBar().geometry().bottomLeft()))
    qtbot.waitExposed(w.edit_menu)
    w.presets_menu.popup(w.edit_menu.mapToGlobal(w.edit_menu.rect().topRight()))
    qtbot.waitExposed(w.presets_menu)
    qtbot.wait(50)
    assert w.presets_menu.grab().save(str(OUTPUT / "norm_presets_menu.png"))
    assert "IMO A.424 gyrocompass" in [a.text() for a in w.presets_menu.actions()]
    w.presets_menu.close()
    w.edit_menu.close()
