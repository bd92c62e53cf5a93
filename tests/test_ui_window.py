"""The main window, driven as a user would (offscreen). Every number checked on screen is compared
with an analysis the test runs itself on the same runs (analyze_trial, band_limits)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QMimeData, QPointF, Qt, QUrl
from PySide6.QtGui import QDragEnterEvent, QDropEvent, QGuiApplication
from PySide6.QtWidgets import QApplication, QLineEdit

from heading_gui.analysis import Norms, Settings, SettingsError, Verdict, analyze_trial, band_limits
from heading_gui.io.project import load_project
from heading_gui.ui import dialogs, state
from heading_gui.ui.panels import num

OUTPUT = Path(__file__).parent / "output"
WAIT_MS = 30_000


class Calls:
    """Records the patched modal dialogs."""

    def __init__(self) -> None:
        self.errors: list[tuple[str, str, str]] = []
        self.unsaved: list[str] = []
        self.unsaved_answer = "discard"
        self.yes_no: list[str] = []
        self.yes_no_answer = False
        self.save_path = ""
        self.reasons: list[tuple[str, str]] = []
        self.reason_answer: str | None = "not needed here"


@pytest.fixture
def calls(monkeypatch, gui_home) -> Calls:
    c = Calls()

    def show_error(parent, title, message, details=""):
        c.errors.append((title, message, details))

    def ask_unsaved(parent, name):
        c.unsaved.append(name)
        return c.unsaved_answer

    def ask_yes_no(parent, title, text):
        c.yes_no.append(text)
        return c.yes_no_answer

    monkeypatch.setattr(dialogs, "show_error", show_error)
    monkeypatch.setattr(dialogs, "ask_unsaved", ask_unsaved)
    monkeypatch.setattr(dialogs, "ask_yes_no", ask_yes_no)
    monkeypatch.setattr(dialogs, "get_save_path", lambda *a, **k: c.save_path)
    monkeypatch.setattr(dialogs, "get_open_paths", lambda *a, **k: [])
    monkeypatch.setattr(dialogs, "show_about", lambda parent: None)

    def ask_leave_out_reason(parent, run, default, problem=""):
        c.reasons.append((run, default))
        return c.reason_answer

    def unexpected(*args, **kw):
        raise AssertionError(f"an unexpected question: {args[1:]}")

    monkeypatch.setattr(dialogs, "ask_leave_out_reason", ask_leave_out_reason)
    for name in ("ask_unusable", "confirm_changed_input", "ask_save_conflict", "ask_open_locked"):
        monkeypatch.setattr(dialogs, name, unexpected)
    monkeypatch.setattr(dialogs, "get_open_path", lambda *a, **k: "")
    return c


def make_window(qtbot):
    from heading_gui.ui.mainwindow import MainWindow

    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    return w


@pytest.fixture
def window(qtbot, calls):
    return make_window(qtbot)


def wait_result(qtbot, w, check=None) -> None:
    qtbot.waitUntil(
        lambda: not w.busy and w.result is not None and (check is None or bool(check(w.result))),
        timeout=WAIT_MS,
    )


@pytest.fixture
def demo(qtbot, window):
    assert window.open_demo()
    wait_result(qtbot, window)
    return window


def trial_runs(w):
    """The runs imported independently of the window (same project, same loader)."""
    project = load_project(w.project.path)
    by_name = {e.name: e for e in w.project.runs}
    runs = []
    for e in project.runs:
        cur = by_name[e.name]
        if not cur.include:
            continue
        lr = project.load_run(e)
        from dataclasses import replace

        runs.append(replace(lr.run, excluded=tuple(tuple(x) for x in cur.excluded)))
    return runs


def demo_settings(**changes) -> Settings:
    project = load_project(Path(__file__).parents[1] / "resources" / "demo" / "demo.hgtrial")
    s = project.settings.with_changes(latitude=project.meta.latitude)
    return s.with_changes(**changes) if changes else s


def cell(w, row: int, col: int) -> str:
    return w.results_panel.table.item(row, col).text()


def as_float(text: str) -> float:
    return float(text.replace("\u2212", "-").replace("\u202f", ""))


def as_int(text: str) -> int:
    """A count on screen: thousands apart by U+202F, the application's one separator."""
    return int(text.replace("\u202f", ""))


def type_into(qtbot, edit: QLineEdit, text: str) -> None:
    """Select all and type, as a user would (each key is a change the window reacts to)."""
    edit.setFocus()
    edit.selectAll()
    qtbot.keyClick(edit, Qt.Key.Key_Backspace)
    qtbot.keyClicks(edit, text)


def assert_table_matches(w, expected) -> None:
    assert w.results_panel.table.rowCount() == len(expected.runs) + 1
    for i, r in enumerate(expected.runs):
        assert cell(w, i, 0) == r.name
        assert as_int(cell(w, i, 1)) == r.n
        assert as_float(cell(w, i, 2)) == pytest.approx(r.mean, rel=1e-3, abs=1e-12)
        assert as_float(cell(w, i, 3)) == pytest.approx(r.variance, rel=1e-3)
        assert as_float(cell(w, i, 4)) == pytest.approx(r.sigma_ts, rel=1e-3, abs=1e-12)
        assert as_int(cell(w, i, 5)) == r.criterion6.n_plus
        assert as_int(cell(w, i, 6)) == r.criterion6.n_plus_plus
        assert as_float(cell(w, i, 7)) == pytest.approx(r.criterion6.allowed, rel=1e-3)
        assert as_float(cell(w, i, 8)) == pytest.approx(r.criterion6.k_star, rel=1e-3)
        assert as_float(cell(w, i, 9)) == pytest.approx(r.criterion6.k_star_star, rel=1e-3)
        assert cell(w, i, 10) == r.criterion5.verdict.value
        assert cell(w, i, 11) == r.criterion6.verdict.value
        assert r.verdict.label in cell(w, i, 12)
        assert as_float(cell(w, i, 13)) == pytest.approx(r.confidence_limits.low, rel=1e-3, abs=1e-12)
        assert as_float(cell(w, i, 14)) == pytest.approx(r.confidence_limits.up, rel=1e-3, abs=1e-12)
    last = len(expected.runs)
    worst = expected.worst
    assert cell(w, last, 0) == "worst case"
    assert as_float(cell(w, last, 3)) == pytest.approx(worst.variance, rel=1e-3)
    assert as_float(cell(w, last, 4)) == pytest.approx(worst.sigma_ts, rel=1e-3)
    assert worst.verdict.label in cell(w, last, 12)
    assert as_float(cell(w, last, 13)) == pytest.approx(worst.low, rel=1e-3)
    assert as_float(cell(w, last, 14)) == pytest.approx(worst.up, rel=1e-3)
    assert worst.verdict.label in w.results_panel.verdict_label.text()
    assert w.results_panel.reason_label.text() == worst.reason
    badges = {row.name: row.verdict for row in w.runs_panel.rows() if row.include}
    assert badges == {r.name: r.verdict for r in expected.runs}
    assert all(row.verdict is None for row in w.runs_panel.rows() if not row.include)


def write_run_csv(
    path: Path, n: int = 3000, sigma_ts: float = 0.05, sigma_rs: float = 0.04, seed: int = 1
) -> Path:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.5
    truth = (10.0 + 0.01 * t) % 360.0
    ts = (truth + 0.1 + rng.normal(0, sigma_ts, n)) % 360.0
    rs = (truth + rng.normal(0, sigma_rs, n)) % 360.0
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("t,ts,rs\n")
        for row in zip(t, ts, rs, strict=True):
            fh.write(f"{row[0]:.2f},{row[1]:.5f},{row[2]:.5f}\n")
    return path


def set_excluded(w, name: str, a: float, b: float) -> None:
    """Exclude one interval of a run through the settings panel, as a user would."""
    w.runs_panel.select(name)
    sp = w.settings_panel
    assert name in sp.excluded_box.title()
    sp.excluded_add.click()
    row = sp.excluded_table.rowCount() - 1
    sp.excluded_table.item(row, 0).setText(f"{a}")
    sp.excluded_table.item(row, 1).setText(f"{b}")


def drop_files(w, paths: list[Path]) -> None:
    md = QMimeData()
    md.setUrls([QUrl.fromLocalFile(str(p)) for p in paths])
    pos = QPointF(w.width() / 2, w.height() / 2)
    enter = QDragEnterEvent(
        pos, Qt.DropAction.CopyAction, md, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier
    )
    QApplication.sendEvent(w, enter)
    assert enter.isAccepted()
    drop = QDropEvent(
        pos, Qt.DropAction.CopyAction, md, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier
    )
    QApplication.sendEvent(w, drop)
    assert drop.isAccepted()


# --- tests ------------------------------------------------------------------------------------------


def test_demo_trial_shows_the_analysis(qtbot, demo, calls):
    w = demo
    assert [e.name for e in w.project.runs] == ["run1", "run2", "run3", "run4"]
    assert w.project.path.parent != Path(__file__).parents[1] / "resources" / "demo"  # a copy, not resources/
    expected = analyze_trial(trial_runs(w), demo_settings())
    assert [r.verdict for r in expected.runs] == [Verdict.GOOD, Verdict.UNDECIDED, Verdict.BAD, Verdict.GOOD]
    assert_table_matches(w, expected)
    heads = [w.results_panel.table.horizontalHeaderItem(i).text() for i in range(15)]
    assert "D̃x [°²]" in heads and "σ̂_TS [°]" in heads and "x̄ [°]" in heads
    assert not calls.errors
    assert not w.isWindowModified()


def test_sigma_max_moves_bands_and_verdicts(qtbot, demo):
    w = demo
    diff = w.plot_panel.differences
    runs = trial_runs(w)
    before = analyze_trial(runs, demo_settings())
    _, _, l1_before, _ = band_limits(before.settings)
    w.runs_panel.select("run3")
    qtbot.waitUntil(lambda: w._shown_run == "run3", timeout=WAIT_MS)
    c3 = before.run("run3").criterion6.center
    assert diff.band_star_upper.value() == pytest.approx(c3 + l1_before, rel=1e-12)

    type_into(qtbot, w.settings_panel.sigma_max, "0.2")
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_max == 0.2)
    s = demo_settings(sigma_max=0.2)
    expected = analyze_trial(runs, s)
    assert_table_matches(w, expected)
    assert [r.verdict for r in expected.runs] != [r.verdict for r in before.runs]
    # The band lines sit at c ± L* and c ± L** of band_limits, about the run's center.
    _, _, l1, l2 = band_limits(s)
    assert l1 != pytest.approx(l1_before)
    c = expected.run("run3").criterion6.center
    assert diff.center_line.value() == pytest.approx(c, rel=1e-12)
    assert diff.band_star_upper.value() == pytest.approx(c + l1, rel=1e-12)
    assert diff.band_star_lower.value() == pytest.approx(c - l1, rel=1e-12)
    assert diff.band_star_star_upper.value() == pytest.approx(c + l2, rel=1e-12)
    assert diff.band_star_star_lower.value() == pytest.approx(c - l2, rel=1e-12)
    assert w.isWindowModified()


def test_variant_switch_moves_the_center(qtbot, demo):
    w = demo
    runs = trial_runs(w)
    w.runs_panel.select("run1")
    diff = w.plot_panel.differences
    w.settings_panel.variant_buttons["A"].click()
    wait_result(qtbot, w, lambda r: r.settings.variant == "A")
    qtbot.waitUntil(lambda: w._shown_run == "run1", timeout=WAIT_MS)
    expected = analyze_trial(runs, demo_settings(variant="A"))
    assert diff.center_line.value() == 0.0
    _, _, l1, _ = band_limits(expected.settings)
    assert diff.band_star_upper.value() == pytest.approx(l1, rel=1e-12)
    assert_table_matches(w, expected)

    w.settings_panel.variant_buttons["B"].click()
    wait_result(qtbot, w, lambda r: r.settings.variant == "B")
    expected = analyze_trial(runs, demo_settings(variant="B"))
    assert diff.center_line.value() == pytest.approx(expected.pooled_mean, rel=1e-12)
    assert_table_matches(w, expected)
    assert any("variant B" in warning for warning in expected.warnings)
    assert "variant B assumes one constant bias" in w.results_panel.diagnostics.toPlainText()


def test_drop_a_csv_adds_a_run(qtbot, demo, tmp_path, calls):
    w = demo
    path = write_run_csv(tmp_path / "extra run.csv")
    drop_files(w, [path])
    qtbot.waitUntil(lambda: w.import_dialog is not None and w.import_dialog.preview_ready, timeout=WAIT_MS)
    dlg = w.import_dialog
    assert dlg.preview_error is None
    report = dlg.report_view.toPlainText()
    assert "3 000 lines read" in report and "Gaps: none" in report and "lag" in report
    qtbot.waitUntil(lambda: dlg.ok_button.isEnabled(), timeout=WAIT_MS)
    qtbot.mouseClick(dlg.ok_button, Qt.MouseButton.LeftButton)
    wait_result(qtbot, w, lambda r: len(r.runs) == 5)
    assert [e.name for e in w.project.runs][-1] == "extra run"
    assert w.runs_panel.selected_name() == "extra run"
    from heading_gui.io.pairing import load_run

    extra = load_run([path], name="extra run").run
    expected = analyze_trial([*trial_runs(w), extra], demo_settings())  # the saved demo has the 4 runs
    assert_table_matches(w, expected)
    row = next(r for r in w.runs_panel.rows() if r.name == "extra run")
    assert row.samples == 3000
    assert row.duration_s == pytest.approx(1499.5)
    assert not calls.errors


def test_invalid_files_show_the_error_and_the_window_goes_on(qtbot, window, tmp_path, calls):
    w = window
    bad = tmp_path / "broken.hgtrial"
    bad.write_text("{ not json", encoding="utf-8")
    w.open_paths([bad])
    assert len(calls.errors) == 1
    _title, message, _ = calls.errors[0]
    assert "broken.hgtrial" in message and "JSON" in message
    # A run file that cannot be read: the import dialog says why and refuses to add it.
    junk = tmp_path / "junk.csv"
    junk.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    drop_files(w, [junk])
    qtbot.waitUntil(lambda: w.import_dialog is not None and w.import_dialog.preview_ready, timeout=WAIT_MS)
    assert w.import_dialog.preview_error
    assert not w.import_dialog.ok_button.isEnabled()
    w.import_dialog.reject()
    qtbot.waitUntil(lambda: w.import_dialog is None, timeout=WAIT_MS)
    # Still usable: the demo opens and analyses.
    assert w.open_demo()
    wait_result(qtbot, w)
    assert len(w.result.runs) == 4


def test_a_workbook_whose_reader_aborts_is_an_error_and_the_window_goes_on(
    qtbot, demo, tmp_path, calls, monkeypatch
):
    """The workbook's reader process dies (calamine's abort on a failed allocation, here made by
    the test hook): the import dialog says so, naming the file, and the window keeps its trial."""
    import openpyxl

    w = demo
    path = tmp_path / "aborts.xlsx"
    wb = openpyxl.Workbook()
    for row in [["t", "ts", "rs"], *[[i * 0.5, 100.0 + i, 100.5 + i] for i in range(50)]]:
        wb.active.append(row)
    wb.save(path)
    monkeypatch.setenv("HEADING_GUI_TEST_CHILD", "abort")
    drop_files(w, [path])
    qtbot.waitUntil(lambda: w.import_dialog is not None and w.import_dialog.preview_ready, timeout=WAIT_MS)
    error = w.import_dialog.preview_error or ""
    assert "aborts.xlsx: its reader process stopped" in error, error
    assert not w.import_dialog.ok_button.isEnabled()
    w.import_dialog.reject()
    qtbot.waitUntil(lambda: w.import_dialog is None, timeout=WAIT_MS)
    assert [e.name for e in w.project.runs] == ["run1", "run2", "run3", "run4"]
    assert len(w.result.runs) == 4 and not calls.errors


def test_save_close_and_reopen(qtbot, demo, tmp_path, calls):
    w = demo
    type_into(qtbot, w.settings_panel.sigma_max, "0.12")
    w.settings_panel.variant_buttons["B"].click()
    set_excluded(w, "run2", 1000, 1300)
    wait_result(qtbot, w, lambda r: r.settings.variant == "B" and r.run("run2").preprocessing.excluded)
    shown = w.results_panel.table_text()
    target = tmp_path / "saved" / "my trial.hgtrial"
    target.parent.mkdir()
    calls.save_path = str(target)
    w.act_save.trigger()  # the demo is saved under a new name, never in place
    assert target.is_file()
    assert not w.isWindowModified()
    w.close()
    assert not calls.unsaved  # nothing unsaved: no question
    data = json.loads(target.read_text(encoding="utf-8"))
    assert data["settings"]["norms"]["sigma_max"] == 0.12
    assert data["runs"][1]["excluded"] == [[1000.0, 1300.0]]

    w2 = make_window(qtbot)
    assert w2.open_project(target)
    wait_result(qtbot, w2)
    assert w2.results_panel.table_text() == shown
    assert w2.settings_panel.settings() == w.settings_panel.settings()
    assert w2.project.runs[1].excluded == [(1000.0, 1300.0)]
    expected = analyze_trial(trial_runs(w2), demo_settings(sigma_max=0.12, variant="B"))
    assert_table_matches(w2, expected)
    assert str(target.resolve()) in state.recent_files()


def test_autosave_and_recovery_after_a_crash(qtbot, calls, gui_home):
    from heading_gui.ui.mainwindow import MainWindow

    w1 = MainWindow()
    w1.show()
    assert w1.open_demo()
    wait_result(qtbot, w1)
    type_into(qtbot, w1.settings_panel.m, "0.8")
    set_excluded(w1, "run1", 2000, 2100)
    rec1 = state.recovery_path(w1.window_id)
    qtbot.waitUntil(lambda: rec1.is_file(), timeout=WAIT_MS)
    qtbot.waitUntil(
        lambda: json.loads(rec1.read_text(encoding="utf-8"))["project"]["settings"]["m"] == 0.8,
        timeout=WAIT_MS,
    )
    wait_result(qtbot, w1, lambda r: r.settings.m == 0.8)
    shown = w1.results_panel.table_text()
    # The crash: the window goes away without closeEvent, so nothing cleans the recovery file up.
    w1.hide()
    w1.deleteLater()
    qtbot.wait(50)
    assert rec1.is_file()

    calls.yes_no_answer = True
    w2 = MainWindow()  # not handed to qtbot: it "crashes" below too
    w2.show()
    assert w2.offer_recovery()
    # Adopted: now in w2's own recovery file, the crashed window's is gone.
    assert not rec1.exists() and state.recovery_path(w2.window_id).is_file()
    assert len(calls.yes_no) == 1 and "did not close properly" in calls.yes_no[0]
    wait_result(qtbot, w2)
    assert w2.settings_panel.settings().m == 0.8
    assert [e.name for e in w2.project.runs] == ["run1", "run2", "run3", "run4"]
    assert w2.project.runs[0].excluded == [(2000.0, 2100.0)]
    assert w2.isWindowModified()  # recovered, not saved
    assert w2.results_panel.table_text() == shown
    expected = analyze_trial(trial_runs(w2), demo_settings(m=0.8))
    assert_table_matches(w2, expected)

    # A running window's recovery file is no crash: never offered (w2 is alive).
    w3 = make_window(qtbot)
    assert not w3.offer_recovery() and len(calls.yes_no) == 1
    # Declining forgets the recovery file of a window that crashed.
    rec2 = state.recovery_path(w2.window_id)
    w2.hide()
    w2.deleteLater()
    qtbot.wait(50)
    calls.yes_no_answer = False
    assert not w3.offer_recovery()
    assert len(calls.yes_no) == 2
    assert not rec2.exists()


def test_invalid_value_is_marked_and_last_result_stays(qtbot, demo):
    w = demo
    sp = w.settings_panel
    type_into(qtbot, sp.m, "1.5")  # "1" and "1." are valid on the way: M = 1 is the last valid value
    with pytest.raises(SettingsError) as info:
        Settings(norms=Norms(0.1, 0.08), m=1.5)
    reason = info.value.problem
    assert sp.error is not None and sp.error.field == "m"
    assert sp.m.property("invalid") is True
    assert "c62828" in sp.m.styleSheet()
    assert sp.m.toolTip() == reason
    assert reason in sp.status.text()
    assert sp.sigma_max.property("invalid") is False
    wait_result(qtbot, w)
    before = w.result
    assert before.settings.m == 1.0
    shown = w.results_panel.table_text()
    assert_table_matches(w, analyze_trial(trial_runs(w), demo_settings(m=1.0)))
    qtbot.wait(400)  # longer than the debounce: nothing may be re-analysed
    assert not w.busy
    assert w.result is before
    assert w.results_panel.table_text() == shown
    assert w.results_panel.stale_label.isVisibleTo(w.results_panel)
    assert "last valid" in w.results_panel.stale_label.text()

    type_into(qtbot, sp.m, "0.9")
    wait_result(qtbot, w, lambda r: r.settings.m == 0.9)
    assert sp.m.property("invalid") is False
    assert not w.results_panel.stale_label.isVisibleTo(w.results_panel)
    assert_table_matches(w, analyze_trial(trial_runs(w), demo_settings(m=0.9)))


def test_analysis_error_keeps_the_last_result(qtbot, demo, calls):
    w = demo
    before = w.result
    type_into(qtbot, w.settings_panel.trim, "99999")
    qtbot.waitUntil(
        lambda: not w.busy and w.results_panel.stale_label.isVisibleTo(w.results_panel), timeout=WAIT_MS
    )
    assert w.result is before
    assert "samples left" in w.results_panel.stale_label.text()
    assert not calls.errors  # said in the window, not in a dialog at every keystroke


def test_closing_with_unsaved_changes_asks(qtbot, demo, calls):
    w = demo
    type_into(qtbot, w.settings_panel.sigma_ref, "0.07")
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_ref == 0.07)
    assert w.isWindowModified()
    calls.unsaved_answer = "cancel"
    w.close()
    assert calls.unsaved == ["demo trial"]
    assert w.isVisible()
    qtbot.waitUntil(lambda: state.recovery_path(w.window_id).is_file(), timeout=WAIT_MS)
    calls.unsaved_answer = "discard"
    w.close()
    assert not w.isVisible()
    assert not state.recovery_path(w.window_id).exists()  # a clean end leaves nothing to recover


def test_trim_dragged_on_the_plot(qtbot, demo):
    w = demo
    w.runs_panel.select("run1")
    w.plot_panel.differences.trim_region_changed.emit(1200.0)
    wait_result(qtbot, w, lambda r: r.settings.trim_start == 1200.0)
    assert w.settings_panel.trim.text() == "1200"
    expected = analyze_trial(trial_runs(w), demo_settings(trim_start=1200.0))
    assert_table_matches(w, expected)
    assert w.result.run("run1").preprocessing.trim_start == 1200.0


def test_excluded_interval_from_the_panel(qtbot, demo):
    w = demo
    sp = w.settings_panel
    set_excluded(w, "run3", 1500, 1800)
    wait_result(qtbot, w, lambda r: r.run("run3").preprocessing.excluded == ((1500.0, 1800.0),))
    assert w.project.runs[2].excluded == [(1500.0, 1800.0)]
    assert_table_matches(w, analyze_trial(trial_runs(w), demo_settings()))
    # A bad interval is flagged; the previous one stays in force.
    sp.excluded_table.item(0, 1).setText("1400")
    assert sp.excluded_error and "start < end" in sp.excluded_error
    assert w.project.runs[2].excluded == [(1500.0, 1800.0)]


def test_units_convert_the_norms_and_label_the_table(qtbot, demo):
    w = demo
    sp = w.settings_panel
    sp.units.setCurrentIndex(sp.units.findData("arcmin"))
    wait_result(qtbot, w, lambda r: r.settings.units == "arcmin")
    assert as_float(sp.sigma_max.text()) == pytest.approx(6.0)
    assert as_float(sp.sigma_ref_max.text()) == pytest.approx(4.8)
    heads = [w.results_panel.table.horizontalHeaderItem(i).text() for i in range(15)]
    assert "D̃x [′²]" in heads and "σ̂_TS [′]" in heads
    expected = analyze_trial(trial_runs(w), demo_settings(units="arcmin", sigma_max=6.0, sigma_ref_max=4.8))
    assert_table_matches(w, expected)


def test_secant_norms_use_the_trial_latitude(qtbot, demo):
    w = demo
    sp = w.settings_panel
    assert sp.latitude.text() == "59.9"  # from the trial metadata
    sp.secant.setChecked(True)
    wait_result(qtbot, w, lambda r: r.settings.secant_norms)
    s = demo_settings(secant_norms=True)
    assert w.result.settings == s
    assert w.result.settings.effective().sigma_max == pytest.approx(0.1 / math.cos(math.radians(59.9)))
    assert "sec" in sp.effective_label.text() and num(s.effective().sigma_max) in sp.effective_label.text()
    assert_table_matches(w, analyze_trial(trial_runs(w), s))
    type_into(qtbot, sp.latitude, "89")
    assert sp.error is not None and sp.error.field == "latitude"
    assert sp.latitude.property("invalid") is True


def test_runs_panel_include_rename_reorder_remove(qtbot, demo, calls):
    w = demo
    rp = w.runs_panel
    rp.table.item(2, 0).setCheckState(Qt.CheckState.Unchecked)  # run3 not used
    assert calls.reasons == [("run3", "not part of this evaluation")]  # leaving out asks why
    assert w.project.runs[2].left_out_reason == "not needed here"
    wait_result(qtbot, w, lambda r: len(r.runs) == 3)
    assert_table_matches(w, analyze_trial(trial_runs(w), demo_settings()))
    rp.table.item(2, 0).setCheckState(Qt.CheckState.Checked)
    wait_result(qtbot, w, lambda r: len(r.runs) == 4)
    rp.table.item(1, 1).setText("leg B")  # rename run2 in place
    wait_result(qtbot, w, lambda r: r.runs[1].name == "leg B")
    assert w.project.runs[1].name == "leg B"
    assert "run leg B" in w.result.run("leg B").reason
    rp.table.item(0, 1).setText("run3")  # a taken name is refused
    assert w.project.runs[0].name == "run1"
    rp.select("run3")
    rp.up_button.click()
    assert [e.name for e in w.project.runs] == ["run1", "run3", "leg B", "run4"]
    wait_result(qtbot, w, lambda r: [x.name for x in r.runs] == ["run1", "run3", "leg B", "run4"])
    rp.select("run1")
    rp.remove_button.click()
    wait_result(qtbot, w, lambda r: len(r.runs) == 3)
    assert [e.name for e in w.project.runs] == ["run3", "leg B", "run4"]


def test_copy_table_and_export_csv(qtbot, demo, tmp_path):
    w = demo
    w.act_copy.trigger()
    text = QGuiApplication.clipboard().text()
    lines = text.strip("\n").split("\n")
    assert len(lines) == 6  # header, 4 runs, worst case
    head = lines[0].split("\t")
    assert head[3] == "D̃x [°²]"
    expected = analyze_trial(trial_runs(w), demo_settings())
    # Every digit of the result (the frame's), ASCII minus signs, no thousands separators.
    for line, exp in zip(lines[1:5], expected.runs, strict=True):
        cells = line.split("\t")
        assert cells[0] == exp.name and int(cells[1]) == exp.n
        assert float(cells[2]) == exp.mean and float(cells[3]) == exp.variance
        assert int(cells[6]) == exp.criterion6.n_plus_plus and cells[12] == exp.verdict.value
        assert float(cells[13]) == exp.confidence_limits.low
    worst = lines[5].split("\t")
    assert worst[0] == "worst case" and float(worst[14]) == expected.worst.up and worst[1] == ""
    out = w.export_csv(tmp_path / "results.csv")
    assert out == tmp_path / "results.csv"
    raw = out.read_text(encoding="utf-8-sig")
    # The norms and settings used, in '#' lines above the table.
    block = [row for row in csv.reader(raw.splitlines()) if row and row[0].startswith("#")]
    meta = {row[0][2:]: row[1] for row in block[2:]}  # after the title and the "# item,value,..." line
    assert float(meta["settings.norms.sigma_max"]) == 0.1 and float(meta["settings.m"]) == 0.7
    assert meta["settings_sha256"] == expected.settings.digest()
    rows = list(csv.DictReader(line for line in raw.splitlines() if not line.startswith("#")))
    assert [r["Run"] for r in rows] == ["run1", "run2", "run3", "run4", "worst case"]
    for r, exp in zip(rows, expected.runs, strict=False):
        assert float(r["D̃x [°²]"]) == exp.variance  # full precision in the file
        assert int(r["n++"]) == exp.criterion6.n_plus_plus
        assert r["Verdict"] == exp.verdict.value
    assert float(rows[4]["up (7) [°]"]) == expected.worst.up
    assert not list(tmp_path.glob(".results.csv.*"))  # no temp file left behind
    png = w.save_png(tmp_path / "plot.png")
    assert png is not None and png.stat().st_size > 1000


def test_copied_table_is_the_frame_and_the_screen_is_the_command_line_table(qtbot, demo):
    import io

    import pandas as pd

    from heading_gui.cli import format_table

    w = demo
    w.act_copy.trigger()
    frame = w.result.to_frame()
    pasted = pd.read_csv(io.StringIO(QGuiApplication.clipboard().text()), sep="\t")
    assert list(pasted.columns) == list(frame.columns)
    pd.testing.assert_frame_equal(pasted, frame, check_dtype=False)
    # The window's cells are the command line's, string for string, row by row.
    shown = [[cell(w, i, j) for j in range(15)] for i in range(w.results_panel.table.rowCount())]
    heads = [w.results_panel.table.horizontalHeaderItem(j).text() for j in range(15)]
    lines = format_table(w.result).split("\n")
    start = next(i for i, line in enumerate(lines) if line.startswith("Run "))
    for line, row in zip(lines[start:], [heads, *shown], strict=False):
        at = 0
        for text in row:
            found = line.find(text, at)
            assert found >= 0, (text, line)
            at = found + len(text)
    assert shown[4][0] == "worst case" and shown[0][1] == "27\u202f000"  # 27 000: U+202F apart
    assert len(lines) > start + len(shown)


def test_export_excel_from_the_menu(qtbot, demo, tmp_path, calls):
    import pandas as pd

    w = demo
    assert w.act_xlsx in w.menuBar().actions()[0].menu().actions() and w.act_xlsx.isEnabled()
    calls.save_path = str(tmp_path / "trial results")  # typed without the suffix
    w.act_xlsx.trigger()
    out = tmp_path / "trial results.xlsx"
    sheets = pd.read_excel(out, sheet_name=None, engine="openpyxl")
    assert list(sheets) == ["Results", "Norms and settings"]
    expected = analyze_trial(trial_runs(w), demo_settings())
    table = sheets["Results"]
    assert table["Run"].tolist() == ["run1", "run2", "run3", "run4", "worst case"]
    # openpyxl writes numbers with 16 significant digits (the CSV and the JSON: every digit).
    sigma = [r.sigma_ts for r in expected.runs] + [expected.worst.sigma_ts]
    assert table["σ̂_TS [°]"].tolist() == pytest.approx(sigma, rel=1e-15, abs=0)
    meta = sheets["Norms and settings"]
    items = dict(zip(meta["Item"], meta["Value"], strict=True))
    assert items["settings.norms.sigma_ref_max"] == 0.08 and items["settings.variant"] == "C"
    assert not calls.errors and not list(tmp_path.glob(".*.tmp"))


def test_protocol_actions_disabled_with_a_reason(window):
    for a in (window.act_pdf, window.act_print):
        assert not a.isEnabled()
        assert "later" in a.toolTip()
    assert window.act_open.shortcut().toString() == "Ctrl+O"
    assert window.act_save.shortcut().toString() == "Ctrl+S"


def test_unhandled_exception_dialog_and_log(qtbot, window, calls):
    from heading_gui.ui.app import handle_exception

    try:
        raise RuntimeError("boom in a slot")
    except RuntimeError as e:
        handle_exception(type(e), e, e.__traceback__)
    assert len(calls.errors) == 1
    _title, message, details = calls.errors[0]
    assert "boom in a slot" in message and "Traceback" in details
    log = state.crash_log_path().read_text(encoding="utf-8")
    assert "RuntimeError: boom in a slot" in log
    assert window.isVisible()
    assert window.open_demo()  # the app goes on
    wait_result(qtbot, window)


def test_window_layout_is_remembered_and_a_new_trial_starts_from_the_defaults(qtbot, calls):
    from heading_gui.ui.mainwindow import DEFAULT_SETTINGS

    w = make_window(qtbot)
    type_into(qtbot, w.settings_panel.sigma_max, "0.25")
    w.results_dock.hide()
    w.close()
    w2 = make_window(qtbot)
    # The last trial's norms are not taken over (norms for reuse are norm presets): the defaults.
    assert w2.settings_panel.settings() == DEFAULT_SETTINGS
    assert w2.settings_panel.settings().norms.sigma_max == 0.1
    assert not w2.results_dock.isVisible()


def test_demo_from_the_command_line(qtbot, calls):
    from heading_gui.ui.mainwindow import open_main_window

    w = open_main_window([], demo=True)
    qtbot.addWidget(w)
    wait_result(qtbot, w)
    assert w.is_demo and len(w.result.runs) == 4


def test_screenshot_of_the_main_window(qtbot, demo):
    w = demo
    w.resize(1600, 1000)
    w.runs_panel.select("run2")
    qtbot.waitUntil(lambda: w._shown_run == "run2", timeout=WAIT_MS)
    qtbot.wait(100)
    OUTPUT.mkdir(exist_ok=True)
    pixmap = w.grab()
    assert pixmap.width() >= 1600 and pixmap.height() >= 1000
    assert pixmap.save(str(OUTPUT / "main_window.png"))


def test_a_changed_input_file_is_reported_and_the_rest_analysed(qtbot, window, tmp_path, calls):
    import shutil

    from heading_gui.resources import demo_dir

    folder = tmp_path / "trial"
    shutil.copytree(demo_dir(), folder)
    with open(folder / "run2.csv", "a", encoding="utf-8") as fh:
        fh.write("3600.00,10.00000,10.00000\n")  # edited after it was added: the hash no longer matches
    w = window
    assert w.open_project(folder / "demo.hgtrial")
    wait_result(qtbot, w)
    assert len(calls.errors) == 1
    assert "run2" in calls.errors[0][1] and "changed since it was added" in calls.errors[0][1]
    assert "Locate input file" in calls.errors[0][1]  # and the way out
    assert [r.name for r in w.result.runs] == ["run1", "run3", "run4"]
    row = next(r for r in w.runs_panel.rows() if r.name == "run2")
    assert "changed since" in row.status and row.unusable
    assert w.runs_panel.table.item(1, 5).text() == "⚠ unusable"
    assert w.runs_panel.problem_box.isVisible() and "run2" in w.runs_panel.problem_label.text()


def test_app_icon_uses_the_drawn_small_sizes_and_the_svg_for_the_rest(qapp) -> None:
    from PySide6.QtCore import QSize
    from PySide6.QtGui import QImage

    from heading_gui.resources import resources_dir
    from heading_gui.ui.mainwindow import app_icon

    icon = app_icon()
    sizes = {(s.width(), s.height()) for s in icon.availableSizes()}
    assert {(16, 16), (32, 32), (48, 48), (256, 256)} <= sizes
    for size in (16, 32):
        got = icon.pixmap(QSize(size, size)).toImage().convertToFormat(QImage.Format.Format_ARGB32)
        want = QImage(str(resources_dir() / "icons" / f"heading-gui-{size}.png"))
        assert got == want.convertToFormat(QImage.Format.Format_ARGB32), f"{size} px is not the drawn PNG"
    big = icon.pixmap(QSize(100, 100))
    assert big.width() == 100 and not big.toImage().isNull()
