"""The dialogs and the window's persistent state, on their own (offscreen, nothing modal runs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtGui import QGuiApplication

from heading_gui.io.project import Project, TrialMeta, load_project
from heading_gui.ui import dialogs, state

WAIT_MS = 30_000


def write_csv(path: Path, n: int = 500) -> Path:
    rng = np.random.default_rng(3)
    t = np.arange(n) * 1.0
    rs = (350.0 + 0.05 * t) % 360.0
    ts = (rs + 0.2 + rng.normal(0, 0.05, n)) % 360.0
    lines = ["t,ts,rs"] + [f"{a:.1f},{b:.5f},{c:.5f}" for a, b, c in zip(t, ts, rs, strict=True)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_error_dialog_copies_the_details(qtbot):
    dlg = dialogs.ErrorDialog(None, "Cannot open", "run.csv, line 3: not a number", "Traceback: ...\nline 3")
    qtbot.addWidget(dlg)
    assert dlg.message_label.text() == "run.csv, line 3: not a number"
    assert not dlg.details.isVisible()
    dlg.toggle_button.click()
    assert dlg.details.isVisibleTo(dlg)
    dlg.copy_button.click()
    assert QGuiApplication.clipboard().text() == "Traceback: ...\nline 3"
    assert dlg.copy_button.text() == "Copied"


def test_import_dialog_previews_and_reports(qtbot, tmp_path, gui_home):
    path = write_csv(tmp_path / "leg 1.csv")
    dlg = dialogs.ImportDialog([path], existing_names=["run1"])
    qtbot.addWidget(dlg)
    qtbot.waitUntil(lambda: dlg.preview_ready, timeout=WAIT_MS)
    assert dlg.preview_error is None
    head = dlg.head_view.toPlainText().splitlines()
    assert head[0].split() == ["1", "t,ts,rs"] and len(head) == dialogs.PREVIEW_LINES
    report = dlg.report_view.toPlainText()
    assert "500 lines read, 500 used" in report and "Dropped lines: none" in report
    assert "TS (tested sensor): ts — guessed from column names" in report
    names = [dlg.ts_combo.itemText(i) for i in range(dlg.ts_combo.count())]
    assert names[0] == "(auto: ts)" and "ts" in names and "rs" in names  # says what the guess took
    assert dlg.name_edit.text() == "leg 1"
    assert dlg.ok_button.isEnabled()
    # The preview's import is reused when the options did not change since.
    (choice,) = dlg.choices()
    assert choice.name == "leg 1" and choice.files == [path] and choice.options == {}
    assert choice.loaded is not None and choice.loaded.run.n_raw == 500
    # A taken name is refused where it is typed.
    dlg.name_edit.setText("run1")
    assert not dlg.ok_button.isEnabled()
    assert "already has a run" in dlg.name_edit.toolTip()
    dlg.name_edit.setText("leg 1")
    # Choosing the channels explicitly re-runs the preview; the options are what the project stores.
    dlg.ts_combo.setCurrentText("ts")
    dlg.rs_combo.setCurrentText("rs")
    dlg.lag_check.setChecked(True)
    assert dlg.options() == {"ts": "ts", "rs": "rs", "align_lag": True}
    qtbot.waitUntil(
        lambda: dlg.ok_button.isEnabled() and dlg.choices()[0].loaded is not None, timeout=WAIT_MS
    )


def test_import_dialog_names_several_runs(qtbot, tmp_path, gui_home):
    a = write_csv(tmp_path / "a.csv")
    b = write_csv(tmp_path / "b.csv")
    dlg = dialogs.ImportDialog([a, b], existing_names=["a"])
    qtbot.addWidget(dlg)
    qtbot.waitUntil(lambda: dlg.preview_ready, timeout=WAIT_MS)
    assert [c.name for c in dlg.choices()] == ["a (2)", "b"]
    dlg.one_run.setChecked(True)
    (one,) = dlg.choices()
    assert one.files == [a, b]


def test_import_dialog_refuses_an_unreadable_file(qtbot, tmp_path, gui_home):
    bad = tmp_path / "notes.csv"
    bad.write_text("hello\nworld\n", encoding="utf-8")
    dlg = dialogs.ImportDialog([bad])
    qtbot.addWidget(dlg)
    qtbot.waitUntil(lambda: dlg.preview_ready, timeout=WAIT_MS)
    assert dlg.preview_error and "notes.csv" in dlg.preview_error
    assert "Cannot import" in dlg.report_view.toPlainText()
    assert not dlg.ok_button.isEnabled()


def test_report_html_lists_what_the_import_did():
    # The shape load_run reports (see heading_gui.io.loader).
    report = {
        "files": [
            {"path": "/x/run.nmea", "format": "nmea", "lines_read": 1200, "lines_used": 1190, "details": {}}
        ],
        "lines_read": 1200,
        "lines_used": 1190,
        "rejected": {
            "bad checksum": {"count": 7, "first_lines": [{"file": "/x/run.nmea", "line": 3}, 9]},
            "not a heading": {"count": 3},
        },
        "channels": [{"name": "HEHDT", "count": 600, "rate_hz": 10.0, "span_s": 59.9, "reference": "true"}],
        "ts": {"channel": "HEHDT", "guessed": False, "how": "given"},
        "aligned": {"samples": 590, "epochs": "ts", "dropped": {"in_gap": 10}, "span_s": 59.9},
        "gaps": [{"start_s": 12.0, "end_s": 14.5, "duration_s": 2.5, "sensor": "rs"}],
        "warnings": ["RS clock jumps back at line 800"],
    }
    alignment = {"lag_s": 0.25, "lag_applied": False, "std_at_lag": 0.05, "std_at_zero": 0.07}
    text = dialogs.report_html(report, alignment)
    for part in (
        "run.nmea",
        "1\u202f200 lines read, 1\u202f190 used",  # the one thousands separator, U+202F
        "7 × bad checksum",
        "lines 3, 9",
        "HEHDT",
        "10 Hz",
        "TS (tested sensor):</b> HEHDT — as chosen",
        "590",
        "10 epochs dropped",
        "Gaps (1)",
        "12 s to 14.5 s (2.5 s, rs)",
        "250 ms",
        "0.05 at that lag, 0.07 without",
        "not applied",
        "clock jumps back",
    ):
        assert part in text, part


def test_metadata_dialog_validates_the_latitude(qtbot):
    meta = TrialMeta(ship="MV Test", latitude=59.9)
    dlg = dialogs.MetadataDialog(meta)
    qtbot.addWidget(dlg)
    ok = dlg.buttons.button(dlg.buttons.StandardButton.Ok)
    assert dlg.edits["ship"].text() == "MV Test" and dlg.edits["latitude"].text() == "59.9"
    dlg.edits["latitude"].setText("95")
    assert not ok.isEnabled() and "[-90, 90]" in dlg.problem.text()
    dlg.edits["latitude"].setText("54,3")  # a decimal comma is fine
    assert ok.isEnabled()
    dlg.edits["operator"].setText("  A. Tester ")
    out = dlg.meta()
    assert out.latitude == pytest.approx(54.3) and out.operator == "A. Tester" and out.ship == "MV Test"


def test_metadata_edit_from_the_window(qtbot, gui_home, monkeypatch):
    from heading_gui.ui.mainwindow import MainWindow

    monkeypatch.setattr(dialogs, "ask_unsaved", lambda *a: "discard")
    monkeypatch.setattr(
        dialogs, "edit_metadata", lambda parent, meta: TrialMeta(ship="MV Other", latitude=45.0)
    )
    w = MainWindow()
    qtbot.addWidget(w)
    w.act_meta.trigger()
    assert w.project.meta.ship == "MV Other"
    assert w.settings_panel.latitude.text() == "45"
    assert w.settings_panel.settings().latitude == 45.0
    assert w.isWindowModified()


def test_about_names_the_version_and_the_method():
    from heading_gui import __version__

    text = dialogs.about_text()
    assert __version__ in text and "Criterion (5)" in text and "dead zone" in text


def test_state_files_live_in_the_data_dir(gui_home, tmp_path):
    assert state.data_dir() == gui_home
    assert state.recovery_path().parent == gui_home and state.crash_log_path().parent == gui_home
    ini = Path(state.qsettings().fileName())
    assert gui_home.parent in ini.parents  # QSettings points to the test folder, never the real home
    assert Path.home() not in ini.parents
    state.add_recent_file(tmp_path / "a.hgtrial")
    state.add_recent_file(tmp_path / "b.hgtrial")
    state.add_recent_file(tmp_path / "a.hgtrial")
    assert state.recent_files() == [
        str((tmp_path / "a.hgtrial").resolve()),
        str((tmp_path / "b.hgtrial").resolve()),
    ]


def test_recovery_round_trip_keeps_inputs_resolvable(gui_home, tmp_path):
    folder = tmp_path / "trial"
    folder.mkdir()
    csv_path = write_csv(folder / "r.csv")
    project = Project(meta=TrialMeta(ship="MV R"), path=folder / "t.hgtrial")
    project.add_run("r", [csv_path])
    project.runs[0].excluded = [(1.0, 2.0)]
    state.write_recovery(project)
    blob = json.loads(state.recovery_path().read_text(encoding="utf-8"))
    assert Path(blob["project"]["sources"][0]["files"][0]).is_absolute()
    back, _ = state.read_recovery()
    assert back.path == folder / "t.hgtrial"
    assert back.runs[0].files == ["r.csv"]  # relative to the project again
    assert back.resolve(back.runs[0].files[0]).resolve() == csv_path.resolve()
    assert back.runs[0].excluded == [(1.0, 2.0)] and back.meta.ship == "MV R"
    back.save()
    assert load_project(folder / "t.hgtrial").runs[0].sha256 == project.runs[0].sha256
    # A damaged recovery file never stops the start: it is moved aside.
    state.recovery_path().write_text("{", encoding="utf-8")
    assert state.read_recovery() is None
    assert not state.recovery_path().exists()


def test_crash_log_appends(gui_home):
    state.log_crash("Traceback one")
    state.log_crash("Traceback two")
    text = state.crash_log_path().read_text(encoding="utf-8")
    assert text.count("--- ") == 2 and "Traceback two" in text
