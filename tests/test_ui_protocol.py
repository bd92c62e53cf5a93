"""File → Export protocol PDF… and File → Print… in the window (offscreen, every dialog patched).

The protocol must print the result object the window shows: its text is extracted with pypdf and
compared with ``window.results_panel.result``, and the limits of criterion (5) are computed here from
the norms typed into the settings panel.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pypdf
import pytest
from PySide6.QtCore import QPoint, QSizeF, Qt
from PySide6.QtGui import QColor, QPageSize, QPainter
from PySide6.QtPrintSupport import QPrinter
from PySide6.QtWidgets import QDialog, QLineEdit

from heading_gui.analysis.method import fmt
from heading_gui.report.content import DIGITS
from heading_gui.report.protocol import ProtocolInfo
from heading_gui.ui import dialogs, state

OUTPUT = Path(__file__).parent / "output"
WAIT_MS = 30_000


# -- helpers -----------------------------------------------------------------------------------------


def count(n: int) -> str:
    """A count as the protocol prints it, in the extracted text: thousands apart ("27 000")."""
    return f"{n:,}".replace(",", " ")


def num(v: float) -> str:
    """The protocol's number format (report.content): fmt() at DIGITS significant digits."""
    return fmt(float(v), DIGITS).replace("-", "\u2212")  # the minus sign U+2212


def pdf_text(path: Path) -> tuple[str, int]:
    pages = pypdf.PdfReader(path).pages
    return " ".join(re.sub(r"\s+", " ", p.extract_text()) for p in pages), len(pages)


@dataclass
class Patched:
    """What the patched dialogs were asked, and what they answer."""

    number: str = "T-1"
    operator: str = "A. Tester"
    page_size: str = "A4"
    save_path: str = ""
    asked: list[dict[str, Any]] = field(default_factory=list)
    saves: list[str] = field(default_factory=list)
    errors: list[tuple[str, str, str]] = field(default_factory=list)
    cancel: bool = False
    exec_dialog: Any = None


@pytest.fixture
def patched(monkeypatch, gui_home) -> Patched:
    p = Patched()

    def ask_protocol_info(parent, info, page_size="A4", **kw):
        p.asked.append({"info": info, "page_size": page_size, **kw})
        if p.cancel:
            return None
        return replace(info, protocol_number=p.number, operator=p.operator), p.page_size

    def get_save_path(parent, caption, suggested, filters):
        p.saves.append(suggested)
        return p.save_path

    def show_error(parent, title, message, details=""):
        p.errors.append((title, message, details))

    def exec_dialog(dialog):
        assert p.exec_dialog is not None, "a dialog was executed that the test did not expect"
        return p.exec_dialog(dialog)

    monkeypatch.setattr(dialogs, "ask_protocol_info", ask_protocol_info)
    monkeypatch.setattr(dialogs, "get_save_path", get_save_path)
    monkeypatch.setattr(dialogs, "show_error", show_error)
    monkeypatch.setattr(dialogs, "exec_dialog", exec_dialog)
    monkeypatch.setattr(dialogs, "ask_unsaved", lambda parent, name: "discard")
    monkeypatch.setattr(dialogs, "ask_yes_no", lambda *a: False)

    def unexpected(*args, **kw):
        raise AssertionError(f"an unexpected question: {args[1:]}")

    for name in ("ask_unusable", "confirm_changed_input", "ask_save_conflict", "ask_open_locked"):
        monkeypatch.setattr(dialogs, name, unexpected)
    monkeypatch.setattr(dialogs, "ask_leave_out_reason", lambda parent, run, default, problem="": default)
    return p


def make_window(qtbot):
    from heading_gui.ui.mainwindow import MainWindow

    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    return w


def wait_result(qtbot, w, check=None) -> None:
    qtbot.waitUntil(
        lambda: not w.busy and w.result is not None and (check is None or bool(check(w.result))),
        timeout=WAIT_MS,
    )


@pytest.fixture
def demo(qtbot, patched):
    w = make_window(qtbot)
    assert w.open_demo()
    wait_result(qtbot, w)
    return w


def type_into(qtbot, edit: QLineEdit, text: str) -> None:
    edit.setFocus()
    edit.selectAll()
    qtbot.keyClick(edit, Qt.Key.Key_Backspace)
    qtbot.keyClicks(edit, text)


def export(w, patched: Patched, path: Path) -> Path:
    """File → Export protocol PDF… with `path` answered in the file dialog; the file written."""
    patched.save_path = str(path)
    w.act_pdf.trigger()
    assert not patched.errors, patched.errors
    out = path if path.suffix else path.with_name(path.name + ".pdf")
    assert out.is_file()
    return out


def limits(trial) -> tuple[float, float]:
    """Criterion (5)'s limits from the norms the result was computed with: σ_max² + M²σ_ref,max²
    (GOOD at or below) and σ_max² + σ_ref,max² (BAD above)."""
    e = trial.settings.effective()
    return e.sigma_max**2 + trial.settings.m**2 * e.sigma_ref_max**2, e.sigma_max**2 + e.sigma_ref_max**2


def assert_pdf_shows(text: str, trial) -> None:
    """The protocol's tables hold the numbers of this result object."""
    for r in trial.runs:
        head = r.name if r.name.lower().startswith("run") else f"Run {r.name}"  # never "Run run3"
        assert f"{head} — {r.verdict.label}" in text
        assert f"Verdict of {head[0].lower()}{head[1:]}: {r.verdict.label}." in text
        # The "All runs" table of section 7: n, x̄, D̃x, σ̂_TS, n+, n++, allowed, (5), (6), verdict.
        row = (
            f"{r.name} {count(r.n)} {num(r.mean)} {num(r.variance)} {num(r.sigma_ts)} "
            f"{count(r.criterion6.n_plus)} {count(r.criterion6.n_plus_plus)} {num(r.criterion6.allowed)} "
            f"{r.criterion5.verdict.label} {r.criterion6.verdict.label} {r.verdict.label}"
        )
        assert row in text, row
    w = trial.worst
    m = re.search(r"Largest \S+ ?x (\S+)°² \((\S+)\)", text)  # "(run3)", never "(run run3)"
    assert m and m.groups() == (num(w.variance), w.variance_run)
    assert f"Overall verdict: {trial.verdict.label}" in text
    good, bad = limits(trial)
    # D̃x comes out of the PDF with or without its combining tilde, as in test_report.
    assert re.search(rf"BAD if \S+ ?x > σmax² \+ σref,max² = {re.escape(num(bad))}°²", text)
    assert re.search(rf"GOOD if \S+ ?x ≤ σmax² \+ M²·σref,max² = {re.escape(num(good))}°²", text)
    assert f"Settings SHA-256 {trial.settings.digest()}" in text


# -- tests -------------------------------------------------------------------------------------------


def test_export_prints_the_result_on_screen_and_follows_the_norms(qtbot, demo, patched, tmp_path):
    w = demo
    assert w.act_pdf.isEnabled() and w.toolbar.widgetForAction(w.act_pdf).isEnabled()
    shown = w.results_panel.result
    assert shown is w.result

    out = export(w, patched, tmp_path / "first.pdf")
    text, pages = pdf_text(out)
    assert "Test protocol No. T-1" in text and "Operator A. Tester" in text
    assert "Organisation heading-gui demo" in text  # empty in the dialog's answer: the trial's metadata
    assert_pdf_shows(text, shown)
    assert w.statusBar().currentMessage() == f"Protocol written: {out} ({pages} pages)"
    # The dialog was told which result it reports; the file dialog proposed a name from the number.
    asked = patched.asked[-1]
    assert (
        asked["note"] == "" and "run3 BAD" in asked["summary"] and "overall verdict BAD" in asked["summary"]
    )
    assert asked["info"].organisation == "heading-gui demo" and asked["page_size"] == "A4"
    assert Path(patched.saves[-1]).name == "protocol T-1.pdf"
    # The number is this trial's (its metadata), not a preference that a next trial would inherit.
    assert w.project.meta.protocol_number == "T-1" and "protocol_number" not in state.protocol_info()
    assert state.protocol_info()["operator"] == "A. Tester"

    # New norms: the re-analysed result is the one printed, with the limits of the new norms.
    type_into(qtbot, w.settings_panel.sigma_max, "0.2")
    wait_result(qtbot, w, lambda r: r.settings.norms.sigma_max == 0.2)
    assert w.results_panel.result is not shown
    patched.number = "T-2"
    out2 = export(w, patched, tmp_path / "second")  # no suffix given: .pdf added
    assert out2.name == "second.pdf" and not (tmp_path / "second").exists()
    text2, _ = pdf_text(out2)
    good, bad = limits(w.results_panel.result)
    assert bad == pytest.approx(0.2**2 + 0.08**2) and good == pytest.approx(0.2**2 + 0.7**2 * 0.08**2)
    assert_pdf_shows(text2, w.results_panel.result)
    assert "Test protocol No. T-2" in text2
    old_good, old_bad = limits(shown)
    assert f"= {num(old_bad)}°²" not in text2 and f"= {num(old_good)}°²" not in text2
    # The fields typed last time in this trial come back in the dialog, the metadata's organisation
    # is not stored.
    again = patched.asked[-1]["info"]
    assert (again.protocol_number, again.operator) == ("T-1", "A. Tester")
    assert state.protocol_info()["organisation"] == ""
    assert not patched.errors


def test_export_waits_for_a_running_analysis_and_says_when_results_are_stale(qtbot, demo, patched, tmp_path):
    w = demo
    type_into(qtbot, w.settings_panel.sigma_max, "0.15")
    assert w.analysis.busy  # the export is triggered while the re-analysis has not finished
    out = export(w, patched, tmp_path / "waited.pdf")
    assert w.results_panel.result.settings.norms.sigma_max == 0.15
    assert patched.asked[-1]["note"] == ""
    text, _ = pdf_text(out)
    assert_pdf_shows(text, w.results_panel.result)
    assert f"= {num(0.15**2 + 0.08**2)}°²" in text

    # An invalid value typed: the protocol prints the last valid result and the dialog says so.
    valid = w.results_panel.result
    type_into(qtbot, w.settings_panel.sigma_max, "abc")
    assert w.settings_panel.error is not None
    out = export(w, patched, tmp_path / "stale.pdf")
    assert w.results_panel.result is valid
    note = patched.asked[-1]["note"]
    assert "last valid settings" in note
    text, _ = pdf_text(out)
    assert_pdf_shows(text, valid)
    assert "not of the values typed" in w.statusBar().currentMessage()


def test_export_errors_are_shown_and_inputs_never_overwritten(qtbot, demo, patched, tmp_path):
    w = demo
    run1 = w.project.folder / "run1.csv"
    before = hashlib.sha256(run1.read_bytes()).hexdigest()
    patched.save_path = str(run1)
    assert w.export_protocol() is None
    assert len(patched.errors) == 1
    title, message, details = patched.errors[0]
    assert title == "Cannot write the protocol" and "refusing to overwrite an input" in message
    assert "Traceback" not in message + details
    assert hashlib.sha256(run1.read_bytes()).hexdigest() == before
    assert not list(w.project.folder.glob("*.tmp")) and not list(w.project.folder.glob(".run1*"))

    patched.errors.clear()
    assert w.export_protocol(tmp_path / "no such folder" / "p.pdf") is None
    assert len(patched.errors) == 1 and "does not exist" in patched.errors[0][1]

    patched.errors.clear()
    patched.cancel = True
    assert w.export_protocol(tmp_path / "cancelled.pdf") is None
    assert not (tmp_path / "cancelled.pdf").exists() and not patched.errors
    assert w.isVisible()


def test_print_preview_paints_the_same_protocol(qtbot, demo, patched, tmp_path):
    w = demo
    assert w.act_print.isEnabled() and w.act_print.shortcut().toString() == "Ctrl+P"
    out = tmp_path / "printed.pdf"
    seen: dict[str, Any] = {}

    def exec_to_pdf(dialog):
        """What the preview does when shown: paintRequested on a printer (here a PDF file)."""
        printer = QPrinter(QPrinter.PrinterMode.HighResolution)
        printer.setOutputFormat(QPrinter.OutputFormat.PdfFormat)
        printer.setOutputFileName(str(out))
        printer.setPageLayout(dialog.printer().pageLayout())  # the page size chosen in the dialog
        seen["title"] = dialog.windowTitle()
        dialog.paintRequested.emit(printer)
        seen["error"] = dialog.protocol_error
        return QDialog.DialogCode.Rejected  # closed without printing

    patched.exec_dialog = exec_to_pdf
    patched.page_size = "Letter"
    assert w.print_protocol() is True
    assert not patched.errors and seen["error"] is None and seen["title"] == "Print the test protocol"
    text, pages = pdf_text(out)
    assert pages >= 5 and f"Page {pages} of {pages}" in text
    assert_pdf_shows(text, w.results_panel.result)
    assert "Test protocol No. T-1" in text
    box = pypdf.PdfReader(out).pages[0].mediabox
    assert (round(float(box.width)), round(float(box.height))) == (612, 792)  # Letter, as chosen
    assert patched.asked[-1]["ok_text"] == "Preview…"
    assert state.protocol_page_size() == "Letter"

    # A failure inside paintRequested (Qt would swallow it) is shown after the dialog closes.
    def exec_tiny_page(dialog):
        printer = QPrinter(QPrinter.PrinterMode.HighResolution)
        printer.setOutputFormat(QPrinter.OutputFormat.PdfFormat)
        printer.setOutputFileName(str(tmp_path / "tiny.pdf"))
        printer.setPageSize(QPageSize(QSizeF(60, 60), QPageSize.Unit.Millimeter))
        dialog.paintRequested.emit(printer)
        return QDialog.DialogCode.Rejected

    patched.exec_dialog = exec_tiny_page
    assert w.print_protocol() is False
    assert len(patched.errors) == 1
    title, message, _ = patched.errors[0]
    assert title == "Cannot print the protocol" and "too small" in message


def test_protocol_actions_follow_the_result(qtbot, patched):
    w = make_window(qtbot)
    for a in (w.act_pdf, w.act_print):
        assert not a.isEnabled() and "No results to report yet" in a.toolTip()
    assert not w.toolbar.widgetForAction(w.act_pdf).isEnabled()
    assert w.export_protocol() is None and not patched.asked  # no dialog without a result
    assert w.print_protocol() is False and not patched.asked
    assert w.open_demo()
    wait_result(qtbot, w)
    assert w.act_pdf.isEnabled() and "PDF" in w.act_pdf.toolTip()
    assert w.act_print.isEnabled() and "Print" in w.act_print.toolTip()
    w.remove_runs(["run1", "run2", "run3", "run4"])
    qtbot.waitUntil(lambda: not w.busy, timeout=WAIT_MS)
    assert w.results_panel.result is None
    assert not w.act_pdf.isEnabled() and not w.act_print.isEnabled()
    assert "No results" in w.act_pdf.toolTip()


def test_protocol_dialog_fields(qtbot):
    info = ProtocolInfo(protocol_number="HG-1", operator="A. Tester", remarks="first\nsecond")
    dlg = dialogs.ProtocolDialog(None, info, "letter", summary="3 runs", note="stale!")
    qtbot.addWidget(dlg)
    assert dlg.chosen_page_size() == "Letter"
    assert dlg.note_label.text() == "stale!" and not dlg.note_label.isHidden()
    assert dlg.ok_button.isEnabled()
    dlg.edits["date_of_issue"].setText("2024-13-01")
    assert not dlg.ok_button.isEnabled() and "YYYY-MM-DD" in dlg.problem.text()
    dlg.edits["date_of_issue"].setText("2024-06-01")
    dlg.edits["checked_by"].setText("  B. Checker ")
    assert dlg.ok_button.isEnabled()
    assert dlg.info() == replace(info, date_of_issue="2024-06-01", checked_by="B. Checker")
    plain = dialogs.ProtocolDialog(None, ProtocolInfo())
    qtbot.addWidget(plain)
    assert plain.chosen_page_size() == "A4" and plain.note_label.isHidden()


def test_ask_protocol_info_runs_the_dialog(qtbot):
    """The unpatched modal function: the dialog's answer, or None when cancelled."""
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    def answer(accept: bool) -> None:
        dlg = QApplication.activeModalWidget()
        try:
            assert isinstance(dlg, dialogs.ProtocolDialog)
            dlg.edits["protocol_number"].setText(" X-9 ")
            dlg.page_size.setCurrentText("Letter")
        finally:  # never leave a modal dialog open: the test would hang
            (dlg.accept if accept else dlg.reject)()

    QTimer.singleShot(0, lambda: answer(True))
    got = dialogs.ask_protocol_info(None, ProtocolInfo(operator="Op"), "A4")
    assert got == (ProtocolInfo(protocol_number="X-9", operator="Op"), "Letter")
    QTimer.singleShot(0, lambda: answer(False))
    assert dialogs.ask_protocol_info(None, ProtocolInfo(), "A4") is None


def test_screenshot_of_the_export_dialog(qtbot, demo, patched, monkeypatch):
    """The window with the real export dialog open over it, as the user sees it (composited: the
    dialog is a window of its own, which QWidget.grab of the main window leaves out)."""
    w = demo
    w.runs_panel.select("run2")
    qtbot.waitUntil(lambda: w._shown_run == "run2", timeout=WAIT_MS)
    state.save_protocol_info({"checked_by": "B. Checker"})
    w.project.meta.protocol_number = "HG-2024-017"  # this trial's number, as typed in its last protocol
    shots: list[Any] = []

    def ask_and_grab(parent, info, page_size="A4", **kw):
        dlg = dialogs.ProtocolDialog(parent, info, page_size, **kw)
        dlg.show()
        qtbot.waitExposed(dlg)
        qtbot.wait(50)
        shots.append((w.grab(), dlg.grab(), dict(kw), info))
        dlg.reject()
        return None

    monkeypatch.setattr(dialogs, "ask_protocol_info", ask_and_grab)
    w.act_pdf.trigger()
    type_into(qtbot, w.settings_panel.sigma_max, "-1")  # an invalid norm: the dialog says what is printed
    w.act_pdf.trigger()
    assert len(shots) == 2 and not patched.saves  # cancelled: no file dialog
    (win1, first, kw1, info1), (win2, second, kw2, _info2) = shots
    assert info1.protocol_number == "HG-2024-017" and info1.organisation == "heading-gui demo"
    assert kw1["note"] == "" and "last valid" in kw2["note"]
    OUTPUT.mkdir(exist_ok=True)
    for name, pixmap, dialog_pixmap in (
        ("protocol_dialog.png", win1, first),
        ("protocol_dialog_stale.png", win2, second),
    ):
        painter = QPainter(pixmap)
        at = QPoint(
            (pixmap.width() - dialog_pixmap.width()) // 2, (pixmap.height() - dialog_pixmap.height()) // 3
        )
        painter.fillRect(dialog_pixmap.rect().translated(at + QPoint(5, 5)), QColor(0, 0, 0, 80))  # shadow
        painter.drawPixmap(at, dialog_pixmap)
        painter.setPen(QColor("#555555"))
        painter.drawRect(dialog_pixmap.rect().translated(at).adjusted(-1, -1, 0, 0))
        painter.end()
        assert pixmap.save(str(OUTPUT / name))
    assert first.width() >= 560
