"""Dialogs: the import dialog (preview and import report), trial metadata, the protocol's fields,
errors, about.

Every modal question the window asks goes through a module-level function here (``show_error``,
``ask_yes_no``, ``ask_unsaved``, ``get_open_paths``, ``get_open_path``, ``get_save_path``, ``get_folder``,
``show_about``, ``ask_protocol_info``, ``exec_dialog``, ``ask_unusable``, ``confirm_changed_input``,
``ask_leave_out_reason``, ``ask_save_conflict``, ``ask_open_locked``), so tests replace them with
monkeypatch and nothing ever blocks a test run.
"""

from __future__ import annotations

import html
import math
import platform
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from datetime import date
from pathlib import Path
from typing import Any

from PySide6.QtCore import Qt, QTimer, Signal, Slot
from PySide6.QtGui import QFont, QFontDatabase, QGuiApplication, QPalette
from PySide6.QtWidgets import (
    QButtonGroup,
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QFileDialog,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMessageBox,
    QPlainTextEdit,
    QProgressBar,
    QRadioButton,
    QSplitter,
    QStyle,
    QTextBrowser,
    QVBoxLayout,
    QWidget,
)

from .._version import __version__
from ..analysis.units import group_digits, plural, run_name_of
from ..io.project import MAX_LINE_CHARS, MAX_REMARKS_CHARS, SUFFIX, TrialMeta
from ..report.protocol import PAGE_SIZES, ProtocolInfo
from .guards import prefer_click_focus
from .workers import Progress, TaskRunner

AUTO = "(auto)"
PREVIEW_LINES = 30
PREVIEW_BYTES = 64 * 1024
EXCEL_SUFFIXES = (".xlsx", ".xlsm", ".xlsb", ".xls", ".ods")
RUN_FILE_FILTER = (
    "Run files (*.csv *.txt *.tsv *.dat *.log *.nmea *.nme *.xlsx *.xlsm *.xlsb *.xls *.ods);;All files (*)"
)
PROJECT_FILTER = f"Trial projects (*{SUFFIX})"
OPEN_FILTER = (
    f"Trial projects and run files (*{SUFFIX} *.csv *.txt *.tsv *.dat *.log *.nmea *.nme "
    "*.xlsx *.xlsm *.xlsb *.xls *.ods);;"
    f"{PROJECT_FILTER};;{RUN_FILE_FILTER}"
)
INVALID_STYLE = "border: 2px solid #c62828; border-radius: 3px;"
#: The import dialog's controls, as its messages name them.
TS_LABEL = "Tested sensor (TS)"
RS_LABEL = "Reference (RS)"
ONE_RUN_LABEL = "All files make one run"

#: The import dialog's pairing choices (label, the loader's ``pairing`` option).
PAIRING_CHOICES = (
    ("Interpolate the other sensor (default)", "interpolate"),
    ("Nearest sample, as it is (jittered stamps)", "nearest"),
)


# --- patchable modal helpers ------------------------------------------------------------------------


class ErrorDialog(QDialog):
    """A message, the details (traceback or full report) folded away, and a "Copy details" button."""

    def __init__(self, parent: QWidget | None, title: str, message: str, details: str = "") -> None:
        super().__init__(parent)
        self.setWindowTitle(title)
        self.setMinimumWidth(520)
        self._details_text = details or message
        icon = QLabel()
        icon.setPixmap(self.style().standardIcon(QStyle.StandardPixmap.SP_MessageBoxCritical).pixmap(40, 40))
        icon.setAlignment(Qt.AlignmentFlag.AlignTop)
        self.message_label = QLabel(message)
        self.message_label.setWordWrap(True)
        self.message_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.details = QPlainTextEdit(self._details_text)
        self.details.setReadOnly(True)
        self.details.setFont(QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont))
        self.details.setVisible(False)
        self.details.setMinimumHeight(180)
        buttons = QDialogButtonBox()
        self.copy_button = buttons.addButton("Copy details", QDialogButtonBox.ButtonRole.ActionRole)
        self.toggle_button = buttons.addButton("Show details", QDialogButtonBox.ButtonRole.ActionRole)
        close = buttons.addButton(QDialogButtonBox.StandardButton.Close)
        close.setDefault(True)
        self.copy_button.clicked.connect(self.copy_details)
        self.toggle_button.clicked.connect(self._toggle)
        buttons.rejected.connect(self.reject)
        close.clicked.connect(self.accept)
        top = QHBoxLayout()
        top.addWidget(icon)
        top.addWidget(self.message_label, 1)
        lay = QVBoxLayout(self)
        lay.addLayout(top)
        lay.addWidget(self.details, 1)
        lay.addWidget(buttons)

    @Slot()
    def copy_details(self) -> None:
        QGuiApplication.clipboard().setText(self._details_text)
        self.copy_button.setText("Copied")

    @Slot()
    def _toggle(self) -> None:
        show = not self.details.isVisible()
        self.details.setVisible(show)
        self.toggle_button.setText("Hide details" if show else "Show details")
        self.adjustSize()


def show_error(parent: QWidget | None, title: str, message: str, details: str = "") -> None:
    """Modal error dialog. Tests monkeypatch this function."""
    ErrorDialog(parent, title, message, details).exec()


def ask_yes_no(parent: QWidget | None, title: str, text: str) -> bool:
    answer = QMessageBox.question(
        parent,
        title,
        text,
        QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
        QMessageBox.StandardButton.Yes,
    )
    return answer == QMessageBox.StandardButton.Yes


def ask_unsaved(parent: QWidget | None, name: str) -> str:
    """'save', 'discard' or 'cancel' for a trial with unsaved changes."""
    box = QMessageBox(parent)
    box.setIcon(QMessageBox.Icon.Warning)
    box.setWindowTitle("Unsaved changes")
    box.setText(f"The trial “{name}” has unsaved changes.")
    box.setInformativeText("Save them before closing?")
    box.setStandardButtons(
        QMessageBox.StandardButton.Save
        | QMessageBox.StandardButton.Discard
        | QMessageBox.StandardButton.Cancel
    )
    box.setDefaultButton(QMessageBox.StandardButton.Save)
    answer = box.exec()
    return {
        QMessageBox.StandardButton.Save: "save",
        QMessageBox.StandardButton.Discard: "discard",
    }.get(QMessageBox.StandardButton(answer), "cancel")


def _start(suggested: str) -> str:
    """Where a file dialog opens: as suggested, else the last folder a file dialog chose."""
    from . import state

    if suggested:
        return suggested
    last = state.last_folder()
    return str(last) if last is not None else ""


def _chosen(path: str) -> str:
    """Remember the folder of a choice (not of a cancelled dialog) for the next dialog."""
    if path:
        from . import state

        state.remember_folder(path)
    return path


def get_open_paths(
    parent: QWidget | None, caption: str, folder: str = "", filters: str = OPEN_FILTER
) -> list[str]:
    paths, _ = QFileDialog.getOpenFileNames(parent, caption, _start(folder), filters)
    if paths:
        _chosen(paths[0])
    return list(paths)


def get_save_path(parent: QWidget | None, caption: str, suggested: str, filters: str) -> str:
    path, _ = QFileDialog.getSaveFileName(parent, caption, _start(suggested), filters)
    return _chosen(path)


def get_open_path(parent: QWidget | None, caption: str, suggested: str, filters: str) -> str:
    """One existing file ("" when cancelled); suggested may name a file that no longer exists."""
    path, _ = QFileDialog.getOpenFileName(parent, caption, _start(suggested), filters)
    return _chosen(path)


def get_folder(parent: QWidget | None, caption: str, folder: str | Path = "") -> str:
    """One existing folder ("" when cancelled)."""
    path = QFileDialog.getExistingDirectory(parent, caption, _start(str(folder)))
    return _chosen(path)


def _choose(
    parent: QWidget | None,
    icon: QMessageBox.Icon,
    title: str,
    text: str,
    informative: str,
    buttons: Sequence[tuple[str, str, QMessageBox.ButtonRole]],
    default: str,
) -> str:
    """A message box whose buttons answer with the given keys; closing it answers "cancel"."""
    box = QMessageBox(parent)
    box.setIcon(icon)
    box.setWindowTitle(title)
    box.setText(text)
    box.setInformativeText(informative)
    keys = {}
    for key, label, role in buttons:
        b = box.addButton(label, role)
        keys[b] = key
        if key == default:
            box.setDefaultButton(b)
    box.exec()
    return keys.get(box.clickedButton(), "cancel")


def ask_unusable(parent: QWidget | None, title: str, text: str, informative: str, run: str) -> str:
    """The protocol is refused while a run cannot be used: "locate", "leave_out" or "cancel"."""
    R = QMessageBox.ButtonRole
    return _choose(
        parent,
        QMessageBox.Icon.Warning,
        title,
        text,
        informative,
        [
            ("locate", f"Locate the input of {run}…", R.ActionRole),
            ("leave_out", f"Leave {run} out…", R.ActionRole),
            ("cancel", "Close", R.RejectRole),
        ],
        "cancel",
    )


def confirm_changed_input(parent: QWidget | None, run: str, text: str) -> bool:
    """Re-linking a run to a file with other contents: True only on an explicit "Use the changed file"."""
    R = QMessageBox.ButtonRole
    answer = _choose(
        parent,
        QMessageBox.Icon.Warning,
        f"Use a changed input for {run}?",
        text,
        "The trial then records the new file's SHA-256, and the analysis and the protocol use its "
        "contents. Choose this only if the change is intended.",
        [("use", "Use the changed file", R.AcceptRole), ("cancel", "Cancel", R.RejectRole)],
        "cancel",
    )
    return answer == "use"


def ask_save_conflict(parent: QWidget | None, name: str, what: str) -> str:
    """The project file changed on disk since it was opened or saved: "overwrite", "save_as",
    "reload" or "cancel"."""
    R = QMessageBox.ButtonRole
    return _choose(
        parent,
        QMessageBox.Icon.Warning,
        "The trial changed on disk",
        f"{name} {what} since this window opened or last saved it (another window or program?).",
        "Overwrite it with this window's trial (the other changes are lost), save this trial under "
        "another name, or reload the file from disk (this window's unsaved changes are lost)?",
        [
            ("save_as", "Save As…", R.AcceptRole),
            ("reload", "Reload from disk", R.DestructiveRole),
            ("overwrite", "Overwrite", R.DestructiveRole),
            ("cancel", "Cancel", R.RejectRole),
        ],
        "save_as",
    )


def ask_open_locked(parent: QWidget | None, name: str, where: str) -> str:
    """The project is open in another window: "read_only", "anyway" or "cancel"."""
    R = QMessageBox.ButtonRole
    return _choose(
        parent,
        QMessageBox.Icon.Warning,
        "The trial is open elsewhere",
        f"{name} is open in another heading-gui window {where}.",
        "Open it read-only here (Save then asks for another name), or open it anyway (saving warns "
        "when the other window saved in between)? If that heading-gui is no longer running, e.g. "
        "after a crash of that computer, open it anyway.",
        [
            ("read_only", "Open read-only", R.AcceptRole),
            ("anyway", "Open anyway", R.DestructiveRole),
            ("cancel", "Cancel", R.RejectRole),
        ],
        "read_only",
    )


#: The longest reason for leaving a run out that a project holds (heading_gui.io.project checks it).
MAX_REASON = 500


class LeaveOutDialog(QDialog):
    """Why a run is left out of the trial: required, printed in the protocol next to the verdict."""

    def __init__(self, parent: QWidget | None, run: str, default: str, problem: str = "") -> None:
        super().__init__(parent)
        self.setWindowTitle(f"Leave {run} out of the trial")
        self.setMinimumWidth(520)
        intro = QLabel(
            f"<b>{html.escape(run)}</b> will not count in the trial's verdict (the worst run's). "
            "The protocol lists it on page 1 as left out by the user, with this reason:"
        )
        intro.setWordWrap(True)
        self.problem_label = QLabel(html.escape(problem))
        self.problem_label.setWordWrap(True)
        self.problem_label.setStyleSheet(NOTE_STYLE)
        self.problem_label.setVisible(bool(problem))
        # Empty, to be typed: a prefilled reason took one Enter to drop a BAD run (issue 26, item 5).
        # What the window suggests (the input's problem) shows as the example only.
        self.reason = QLineEdit("")
        self.reason.setMaxLength(MAX_REASON)
        example = default.strip() or "RS lost its fix during the run"
        self.reason.setPlaceholderText(f"required, e.g. “{example}”")
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.ok_button = self.buttons.button(QDialogButtonBox.StandardButton.Ok)
        self.ok_button.setText("Leave out")
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        self.reason.textChanged.connect(self._check)
        lay = QVBoxLayout(self)
        lay.addWidget(intro)
        lay.addWidget(self.problem_label)
        lay.addWidget(self.reason)
        lay.addWidget(self.buttons)
        self._check()

    @Slot()
    def _check(self) -> None:
        ok = bool(self.reason.text().strip())
        self.ok_button.setEnabled(ok)
        self.reason.setStyleSheet("" if ok else INVALID_STYLE)
        self.reason.setToolTip("" if ok else "a reason is required: the protocol prints it")

    def value(self) -> str:
        return " ".join(self.reason.text().split())[:MAX_REASON]

    def accept(self) -> None:
        if self.value():  # never without a reason, however the dialog is accepted (Enter, a shortcut)
            super().accept()


def ask_leave_out_reason(parent: QWidget | None, run: str, default: str, problem: str = "") -> str | None:
    """The reason (non-empty) for leaving a run out, or None when cancelled. Tests monkeypatch this."""
    dlg = LeaveOutDialog(parent, run, default, problem)
    if dlg.exec() != QDialog.DialogCode.Accepted or not dlg.value():
        return None
    return dlg.value()


def about_text() -> str:
    from PySide6 import __version__ as pyside_version

    try:
        import pyqtgraph

        pg_version = pyqtgraph.__version__
    except ImportError:  # the about box must open even if plotting is broken
        pg_version = "not available"
    return (
        f"<h3>heading-gui {html.escape(__version__)}</h3>"
        "<p>Intercomparison of an inertial heading sensor under test (TS, e.g. a gyrocompass) with a "
        "reference sensor (RS) after sea trials.</p>"
        "<p><b>Method</b> (Granovskii &amp; Kudryavtsev): for each run the differences "
        "x<sub>i</sub> = φ<sub>i</sub> − φ<sub>ref,i</sub> give the sample variance D̃x (4). "
        "Criterion (5) compares D̃x with σ<sub>max</sub>² + σ<sub>ref,max</sub>² (BAD above) and "
        "σ<sub>max</sub>² + M²σ<sub>ref,max</sub>² (GOOD at or below), the dead zone between them is "
        "UNDECIDED. Criterion (6) counts the samples outside the bands ±L* (*) and ±L** (**) about the "
        "center (variant A: 0, B: the pooled mean, C: each run's mean) against n(1 − P). A run is GOOD when "
        "both criteria say GOOD, BAD when either says BAD. The paper's limits (7), c ± K_TS·σ̂_TS, "
        "bound the TS total error with probability P if σ̂_TS were the true σ_TS: plug-in values, not "
        "confidence limits; the trial's verdict is its worst run.</p>"
        f"<p>Python {html.escape(platform.python_version())}, PySide6 {html.escape(pyside_version)}, "
        f"pyqtgraph {html.escape(pg_version)}</p>"
    )


def show_about(parent: QWidget | None) -> None:
    QMessageBox.about(parent, "About heading-gui", about_text())


# --- import report --------------------------------------------------------------------------------


def _fmt(v: Any, digits: int = 4) -> str:
    if isinstance(v, bool) or v is None:
        return "—" if v is None else ("yes" if v else "no")
    if isinstance(v, int):
        return group_digits(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.{digits}g}".replace("-", "\u2212")  # for people: the minus sign
    return str(v)


def _file_name(f: Any) -> str:
    if isinstance(f, dict):
        f = f.get("path") or f.get("file") or ""
    return Path(str(f)).name or str(f)


def _line_ref(x: Any, several_files: bool) -> str:
    """A rejected line as the loader lists it: a number, or {"file", "line"} when several files."""
    if isinstance(x, dict):
        line = x.get("line")
        return f"{_file_name(x.get('file', ''))}:{line}" if several_files else f"{line}"
    return str(x)


def _lag(v: float) -> str:
    """A time offset: milliseconds below a second (a lag of 0.0019 s reads better as 1.9 ms)."""
    return f"{_fmt(v * 1000.0, 3)} ms" if abs(v) < 1.0 else f"{_fmt(v, 4)} s"


def _seconds(v: Any) -> str:
    return f"{_fmt(float(v), 6)} s" if isinstance(v, (int, float)) and not isinstance(v, bool) else "—"


def _lines_without_heading(f: dict[str, Any]) -> str:
    """What became of the lines read that were neither used nor dropped: they hold no heading
    (other NMEA sentences, rows without a heading value). Said, so that "5 000 read, 1 250 used"
    next to "Dropped lines: none" is no riddle."""
    read, used = f.get("lines_read"), f.get("lines_used")
    if not isinstance(read, int) or not isinstance(used, int):
        return ""
    rejected = f.get("rejected") or {}
    dropped = sum(int(v.get("count", 0)) for v in rejected.values() if isinstance(v, dict))
    other = read - used - dropped
    if other <= 0:
        return ""
    d = f.get("details") or {}
    seen = d.get("sentences_seen") if isinstance(d.get("sentences_seen"), dict) else {}
    headings = set((d.get("channels") or {}).keys()) if isinstance(d.get("channels"), dict) else set()
    others = [f"{k} {_fmt(v)}" for k, v in seen.items() if k not in headings]
    if others:
        what = f"other sentences, not needed: {', '.join(others)}"
    else:
        what = "no heading value in them (other columns or sentences), not needed"
    return f"; {_fmt(other)} hold no heading ({html.escape(what)})"


def report_html(report: dict[str, Any] | None, alignment: dict[str, Any] | None = None) -> str:
    """The loader's import report as readable HTML: what was read, dropped, found, paired, estimated."""
    report = report or {}
    alignment = alignment or {}
    e = html.escape
    out: list[str] = []
    files = [f for f in report.get("files") or [] if isinstance(f, dict)]
    several = len(files) > 1
    for f in files:
        d = f.get("details") or {}
        how = [str(f.get("format", ""))]
        if d.get("encoding"):
            how.append(f"encoding {d['encoding']}")
        if d.get("delimiter_name") or d.get("delimiter"):
            how.append(f"delimiter {d.get('delimiter_name') or repr(d.get('delimiter'))}")
        if d.get("decimal"):
            how.append(f"decimal “{d['decimal']}”")
        if d.get("time_column"):
            how.append(f"time column {d['time_column']} ({d.get('time_format', '?')})")
        if d.get("sheet") is not None:
            how.append(f"sheet {d['sheet']}")
        out.append(
            f"<b>{e(_file_name(f))}</b>: {e(', '.join(h for h in how if h))}; "
            f"{_fmt(f.get('lines_read'))} lines read, {_fmt(f.get('lines_used'))} used"
            + _lines_without_heading(f)
        )
    if not files and ("lines_read" in report or "lines_used" in report):
        out.append(
            f"<b>Lines:</b> {_fmt(report.get('lines_read'))} read, {_fmt(report.get('lines_used'))} used"
        )
    elif several:
        out.append(
            f"<b>All files:</b> {_fmt(report.get('lines_read'))} lines read, "
            f"{_fmt(report.get('lines_used'))} used"
        )
    for role, label in (("ts", "TS (tested sensor)"), ("rs", "RS (reference)")):
        info = report.get(role)
        if isinstance(info, dict) and info.get("channel"):
            why = str(info.get("how", ""))
            # "column names" reads "guessed from column names"; a reason in words after a colon
            how = (
                (f" — guessed: {e(why)}" if why.startswith("the ") else f" — guessed from {e(why)}")
                if info.get("guessed")
                else " — as chosen"
            )
            out.append(f"<b>{label}:</b> {e(str(info['channel']))}{how}")
    rejected = report.get("rejected") or {}
    if rejected:
        items = []
        for kind, info in rejected.items():
            if isinstance(info, dict):
                first = ", ".join(_line_ref(x, several) for x in info.get("first_lines", []))
                items.append(
                    f"{_fmt(info.get('count'))} × {e(str(kind))}"
                    + (f" (lines {e(first)}, …)" if first else "")
                )
            else:
                items.append(f"{_fmt(info)} × {e(str(kind))}")
        out.append(
            "<b>Dropped lines:</b><ul style='margin-top:0'>"
            + "".join(f"<li>{i}</li>" for i in items)
            + "</ul>"
        )
    else:
        out.append("<b>Dropped lines:</b> none (no line was unreadable or invalid)")
    channels = [c for c in report.get("channels") or [] if isinstance(c, dict)]
    roles = {
        (report.get(k) or {}).get("channel"): k.upper()
        for k in ("ts", "rs")
        if isinstance(report.get(k), dict)
    }
    if channels:
        rows = []
        for ch in channels:
            rate = ch.get("rate_hz")
            span = ch.get("span_s")
            if (
                span is None
                and isinstance(ch.get("t_start"), (int, float))
                and isinstance(ch.get("t_end"), (int, float))
            ):
                span = ch["t_end"] - ch["t_start"]
            rows.append(
                f"<tr><td>{e(str(ch.get('name', '?')))}</td><td align='right'>{_fmt(ch.get('count'))}</td>"
                f"<td align='right'>{_fmt(rate) + ' Hz' if rate else '—'}</td>"
                f"<td align='right'>{_seconds(span)}</td>"
                f"<td>{e(str(ch.get('reference', '')))} heading</td>"
                + (f"<td>{roles.get(ch.get('name'), 'not used')}</td>" if roles else "")
                + "</tr>"
            )
        out.append(
            "<b>Channels found:</b><table cellspacing='0' cellpadding='3'>"
            "<tr><th align='left'>name</th><th>samples</th><th>rate</th><th>span</th>"
            "<th align='left'>kind</th>"
            + ("<th align='left'>in this run</th>" if roles else "")
            + "</tr>"
            + "".join(rows)
            + "</table>"
        )
    aligned = report.get("aligned") or {}
    if aligned:
        dropped = aligned.get("dropped") or {}
        lost = sum(v for v in dropped.values() if isinstance(v, int))
        out.append(
            f"<b>Paired samples:</b> {_fmt(aligned.get('samples'))} on the {e(str(aligned.get('epochs')))} "
            f"epochs over {_seconds(aligned.get('span_s'))}"
            + (f", {plural(lost, 'epoch')} dropped" if lost else "")
        )
    gaps = report.get("gaps") or []
    if gaps:
        shown = gaps[:8]
        items = []
        for g in shown:
            if isinstance(g, dict) and "start_s" in g:
                items.append(
                    f"{_seconds(g.get('start_s'))} to {_seconds(g.get('end_s'))} "
                    f"({_seconds(g.get('duration_s'))}, {e(str(g.get('sensor', '')))})"
                )
            else:
                items.append(e(str(g)))
        more = f"<li>… and {len(gaps) - len(shown)} more</li>" if len(gaps) > len(shown) else ""
        out.append(
            f"<b>Gaps ({len(gaps)}):</b><ul style='margin-top:0'>"
            + "".join(f"<li>{i}</li>" for i in items)
            + more
            + "</ul>"
        )
    else:
        out.append("<b>Gaps:</b> none")
    lag_info = report.get("lag") if isinstance(report.get("lag"), dict) else {}
    lag = alignment.get("lag_s", lag_info.get("lag_s"))
    observable = alignment.get("lag_observable", lag_info.get("observable"))
    note = alignment.get("lag_note", lag_info.get("note"))
    if lag is not None:
        text = f"<b>Estimated TS–RS lag:</b> {_lag(float(lag))}"
        std, std0 = alignment.get("std_at_lag"), alignment.get("std_at_zero")
        if isinstance(std, (int, float)) and isinstance(std0, (int, float)):
            text += f" (spread of the differences {_fmt(std)} at that lag, {_fmt(std0)} without)"
        applied = alignment.get("lag_applied")
        if applied is not None:
            text += " — <b>applied</b>" if applied else " — not applied"
        out.append(text)
    elif observable is False or note:
        out.append(f"<b>Estimated TS–RS lag:</b> not observable{': ' + e(str(note)) if note else ''}")
    warnings = report.get("warnings") or []
    if warnings:
        out.append(
            "<b style='color:#b26a00'>Warnings:</b><ul style='margin-top:0'>"
            + "".join(f"<li>{e(str(w))}</li>" for w in warnings)
            + "</ul>"
        )
    return "<br>".join(out)


def error_html(message: str) -> str:
    return f"<p style='color:#c62828'><b>Cannot import:</b> {html.escape(message)}</p>"


class ReportDialog(QDialog):
    """The import report of a run already in the trial (non-modal, read-only)."""

    def __init__(
        self, parent: QWidget | None, title: str, report: dict[str, Any], alignment: dict[str, Any]
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle(title)
        self.resize(620, 480)
        view = QTextBrowser()
        view.setHtml(report_html(report, alignment))
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.reject)
        lay = QVBoxLayout(self)
        lay.addWidget(view)
        lay.addWidget(buttons)


# --- import dialog --------------------------------------------------------------------------------


@dataclass
class ImportChoice:
    """One run to add: its name, files, the import options to store in the project, and the data
    already imported by the preview when the options did not change since (None: import again)."""

    name: str
    files: list[Path]
    options: dict[str, Any]
    loaded: Any | None = None
    sha256: list[str] = field(default_factory=list)


def _read_head(path: Path) -> str:
    """The first lines of a file as text, for the preview; binary files are named, not shown."""
    from ..io.model import HeadingImportError, open_input

    try:
        # The import's own open: a FIFO or a device is refused, never waited on by the preview.
        with open_input(path.name, path) as fh:
            head = fh.read(PREVIEW_BYTES)
    except HeadingImportError as e:
        return f"(cannot read {path.name}: {e.problem})"
    except OSError as e:
        return f"(cannot read {path.name}: {e.strerror or e})"
    if path.suffix.lower() in EXCEL_SUFFIXES:
        return f"({path.name} is an Excel workbook: no text preview; see the channels and the report)"
    try:
        from ..io.textdecode import binary_kind, detect_encoding

        kind = binary_kind(head)
        if kind:
            return f"({path.name} looks like {kind}, not a text log)"
        enc = detect_encoding(head, complete=len(head) < PREVIEW_BYTES)
        text = head[enc.bom :].decode(enc.codec, errors="replace")
    except Exception:  # the preview is a courtesy: fall back to a lenient decode
        text = head.decode("utf-8", errors="replace")
    lines = text.splitlines()[:PREVIEW_LINES]
    return "\n".join(f"{i + 1:>4}  {line}" for i, line in enumerate(lines))


def _describe(paths: list[Path], options: dict[str, Any]) -> list[Any]:
    from ..io.loader import describe_files

    reader_opts = {
        k: v for k, v in options.items() if k in ("time", "sheet", "encoding", "delimiter", "decimal")
    }
    try:
        return list(describe_files(paths, **reader_opts))
    except TypeError:  # an older describe_files without reader options
        return list(describe_files(paths))


def _load(paths: list[Path], name: str, options: dict[str, Any]) -> Any:
    from ..io.pairing import load_run

    return load_run(paths, name=name, **options)


def _remembered_grouping() -> str:
    from . import state

    return state.import_grouping()


def _remember_grouping(value: str) -> None:
    from . import state

    state.save_import_grouping(value)


def _heading_sources(imp: Any) -> int:
    """How many distinct heading sources a file holds (a channel repeating another is the same)."""
    import numpy as np

    distinct: list[Any] = []
    for ch in getattr(imp, "channels", []):
        if not any(
            d.count == ch.count and np.array_equal(d.t, ch.t) and np.array_equal(d.heading, ch.heading)
            for d in distinct
        ):
            distinct.append(ch)
    return len(distinct)


def _names_found(channels: list[dict[str, Any]]) -> str:
    parts = []
    for c in channels:
        files = c.get("files") or []
        where = f" in {', '.join(Path(str(f)).name for f in files)}" if files else ""
        parts.append(
            f"{c.get('name')} ({group_digits(int(c.get('count') or 0))} {c.get('unit', 'samples')}{where})"
        )
    return ", ".join(parts) or "none"


def dialog_problem(exc: Any, *, several_files: bool = False, one_run: bool = True) -> str:
    """The loader's error said in terms of the import dialog's controls (the loader's own message
    speaks of the command line's --ts and --rs). Errors other than a RoleError are shown as they are."""
    kind = getattr(exc, "kind", None)
    channels = getattr(exc, "channels", None)
    if kind is None or channels is None:
        return str(exc)
    found = _names_found(channels)
    choose = f"choose the tested sensor's channel in “{TS_LABEL}” and the reference sensor's in “{RS_LABEL}”"
    if kind == "no_data":
        return f"{exc.file}: no heading data found in these files."
    if kind == "one_source":
        text = f"Only one heading source: {found}. A run needs the tested sensor (TS) and the reference (RS)."
        if several_files and not one_run:
            return text + f" If the other file holds the other sensor, choose “{ONE_RUN_LABEL}”."
        return text + " Add the file of the other sensor to this run."
    if kind == "not_found":
        box = TS_LABEL if exc.role == "TS" else RS_LABEL
        return (
            f"There is no channel or column named “{exc.wanted}” (chosen in “{box}”). "
            f"These files hold: {found}; choose one of them in “{box}”, or “{AUTO}”."
        )
    if kind == "ambiguous":
        box = TS_LABEL if exc.role == "TS" else RS_LABEL
        return f"“{exc.wanted}” in “{box}” matches several channels: {found}; choose one of them in “{box}”."
    if kind == "same_channel":
        return (
            f"“{TS_LABEL}” and “{RS_LABEL}” name the same channel ({exc.wanted}): "
            "choose another for one of them."
        )
    if kind == "cannot_tell":
        if exc.role == "RS":
            return f"Cannot tell which channel is the reference among {found}: choose it in “{RS_LABEL}”."
        return f"Cannot tell the tested sensor from the reference among {found}: {choose}."
    return str(exc)


class ImportDialog(QDialog):
    """Choose the columns or NMEA channels of new runs, with a preview and the import report.

    Opened window-modal but non-blocking (``open()``); the window reads ``choices()`` on accept. The
    preview runs in a worker: ``describe_files`` for the channels, then ``load_run`` of the first run
    for the full import report (dropped lines, rates, gaps, estimated lag).
    """

    preview_finished = Signal()

    def __init__(
        self,
        paths: Sequence[str | Path],
        parent: QWidget | None = None,
        *,
        existing_names: Sequence[str] = (),
        options: dict[str, Any] | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(parent)
        self.paths = [Path(p) for p in paths]
        self.setWindowTitle("Add runs" if len(self.paths) > 1 else f"Add run — {self.paths[0].name}")
        self.resize(1000, 640)
        self._existing = set(existing_names)
        self._tasks = TaskRunner(self)
        self._tasks.done.connect(self._on_preview_done)
        self._tasks.failed.connect(self._on_preview_failed)
        self._job: int | None = None
        self._job_key: tuple | None = None
        self._loaded: tuple[tuple, Any] | None = None  # (key, LoadedRun) of the first run
        self._channels_filled = False
        self.preview_ready = False  # True once a preview finished (successfully or not)
        self.preview_error: str | None = None
        self.preview_exception: Exception | None = None  # the loader's error behind preview_error
        self.grouping_guessed = False  # "All files make one run" chosen from the files' contents
        self._user_grouped = False
        self.imports: list[Any] = []
        self._build(options or {}, name)
        prefer_click_focus(self)  # the wheel never changes the pairing or a channel the user is not in
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(200)
        self._timer.timeout.connect(self._start_preview)
        self._show_head()
        self._start_preview()

    # layout
    def _build(self, options: dict[str, Any], name: str | None) -> None:
        files_label = QLabel(
            f"{len(self.paths)} file(s): "
            + ", ".join(p.name for p in self.paths[:6])
            + (" …" if len(self.paths) > 6 else "")
        )
        files_label.setWordWrap(True)
        files_label.setToolTip("\n".join(str(p) for p in self.paths))

        self.per_file = QRadioButton("One run per file")
        self.one_run = QRadioButton(f"{ONE_RUN_LABEL} (e.g. one log per sensor, or a split log)")
        remembered = _remembered_grouping()
        (self.one_run if remembered == "one_run" else self.per_file).setChecked(True)
        group = QButtonGroup(self)
        group.addButton(self.per_file)
        group.addButton(self.one_run)
        multi = len(self.paths) > 1
        self.per_file.setVisible(multi)
        self.one_run.setVisible(multi)
        self.per_file.toggled.connect(self._grouping_changed)
        # The user's own click (not the guess below): remembered, and never overridden by a guess.
        self.per_file.clicked.connect(self._grouping_chosen)
        self.one_run.clicked.connect(self._grouping_chosen)

        self.name_edit = QLineEdit(name or self._unique(run_name_of(str(self.paths[0]))))
        self.name_edit.setMaxLength(MAX_LINE_CHARS)
        self.name_edit.setToolTip("The run's name in the trial, the results and the protocol")
        self.name_edit.textChanged.connect(self._validate_name)

        self.time_combo = self._combo(options.get("time"), "Time column (delimited text and Excel)")
        self.ts_combo = self._combo(
            options.get("ts"), "Heading of the tested sensor (TS): a column or NMEA channel"
        )
        self.rs_combo = self._combo(
            options.get("rs"), "Heading of the reference sensor (RS): a column or NMEA channel"
        )
        self.delimiter_combo = self._combo(
            options.get("delimiter"), "Field delimiter of text files", [",", ";", "\\t", "space", "|"]
        )
        self.decimal_combo = self._combo(options.get("decimal"), "Decimal separator", [".", ","])
        self.encoding_edit = self._combo(
            options.get("encoding"),
            "Text encoding (auto: detected)",
            ["utf-8", "cp1251", "latin-1", "utf-16"],
        )
        self.sheet_edit = self._combo(options.get("sheet"), "Excel sheet name or number")
        self.lag_check = QCheckBox("Apply the estimated TS–RS time lag")
        self.lag_check.setToolTip(
            "Shift the TS time stamps by the lag estimated from the data before pairing"
        )
        self.lag_check.setChecked(bool(options.get("align_lag", False)))
        self.pairing_combo = QComboBox()
        for label, method in PAIRING_CHOICES:
            self.pairing_combo.addItem(label, method)
        self.pairing_combo.setCurrentIndex(
            max(self.pairing_combo.findData(options.get("pairing", "interpolate")), 0)
        )
        self.pairing_combo.setToolTip(
            "How TS and RS samples are paired where their time stamps differ. Interpolate (the default) "
            "follows the ship's motion, but may lower D̃x by up to (1 − ḡ)·σ_ref,max²: the results state "
            "that amount and the conservative figures include it. Nearest sample: for logs whose stamps "
            "are jittered copies of common epochs; it warns where the heading moves within the offsets."
        )
        self.pairing_combo.currentIndexChanged.connect(self._schedule_preview)

        form = QFormLayout()
        form.addRow("Run name:", self.name_edit)
        form.addRow(f"{TS_LABEL}:", self.ts_combo)
        form.addRow(f"{RS_LABEL}:", self.rs_combo)
        form.addRow("Time:", self.time_combo)
        form.addRow("", self.lag_check)
        form.addRow("Pairing:", self.pairing_combo)
        channels_box = QGroupBox("Run and channels")
        channels_box.setLayout(form)

        fmt = QGridLayout()
        fmt.addWidget(QLabel("Delimiter:"), 0, 0)
        fmt.addWidget(self.delimiter_combo, 0, 1)
        fmt.addWidget(QLabel("Decimal:"), 0, 2)
        fmt.addWidget(self.decimal_combo, 0, 3)
        fmt.addWidget(QLabel("Encoding:"), 1, 0)
        fmt.addWidget(self.encoding_edit, 1, 1)
        fmt.addWidget(QLabel("Sheet:"), 1, 2)
        fmt.addWidget(self.sheet_edit, 1, 3)
        format_box = QGroupBox("File format")
        format_box.setLayout(fmt)

        self.head_combo = QComboBox()
        self.head_combo.addItems([p.name for p in self.paths])
        self.head_combo.currentIndexChanged.connect(self._show_head)
        self.head_view = QPlainTextEdit()
        self.head_view.setReadOnly(True)
        self.head_view.setLineWrapMode(QPlainTextEdit.LineWrapMode.NoWrap)
        mono = QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont)
        self.head_view.setFont(mono)
        left = QWidget()
        ll = QVBoxLayout(left)
        ll.setContentsMargins(0, 0, 0, 0)
        hl = QHBoxLayout()
        hl.addWidget(QLabel(f"First {PREVIEW_LINES} lines of"))
        hl.addWidget(self.head_combo, 1)
        ll.addLayout(hl)
        ll.addWidget(self.head_view)

        self.report_view = QTextBrowser()
        self.report_view.setOpenLinks(False)
        right = QWidget()
        rl = QVBoxLayout(right)
        rl.setContentsMargins(0, 0, 0, 0)
        self.report_title = QLabel("<b>Import report</b>")
        rl.addWidget(self.report_title)
        rl.addWidget(self.report_view)
        split = QSplitter()
        split.addWidget(left)
        split.addWidget(right)
        split.setSizes([520, 480])

        self.status = QLabel("")
        self.status.setWordWrap(True)
        self.busy = QProgressBar()
        self.busy.setRange(0, 0)
        self.busy.setMaximumWidth(160)
        self.busy.setVisible(False)
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.ok_button = self.buttons.button(QDialogButtonBox.StandardButton.Ok)
        self.ok_button.setText("Add run" if len(self.paths) == 1 else "Add runs")
        self.ok_button.setEnabled(False)
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        bottom = QHBoxLayout()
        bottom.addWidget(self.busy)
        bottom.addWidget(self.status, 1)
        bottom.addWidget(self.buttons)

        top = QHBoxLayout()
        top.addWidget(channels_box, 3)
        top.addWidget(format_box, 2)
        lay = QVBoxLayout(self)
        lay.addWidget(files_label)
        lay.addWidget(self.per_file)
        lay.addWidget(self.one_run)
        lay.addLayout(top)
        lay.addWidget(split, 1)
        lay.addLayout(bottom)

    def _combo(self, value: Any, tip: str, items: Sequence[str] = ()) -> QComboBox:
        c = QComboBox()
        c.setEditable(True)
        c.lineEdit().setMaxLength(MAX_LINE_CHARS)
        c.addItem(AUTO)
        c.addItems(list(items))
        if value not in (None, ""):
            c.setCurrentText(str(value))
        c.setToolTip(tip)
        c.setMinimumContentsLength(10)
        c.currentTextChanged.connect(self._schedule_preview)
        return c

    def _unique(self, base: str) -> str:
        name, i = base, 2
        while name in self._existing:
            name = f"{base} ({i})"
            i += 1
        return name

    # options
    def options(self) -> dict[str, Any]:
        """The import options as stored in the project (only what differs from automatic)."""
        opts: dict[str, Any] = {}
        for key, combo in (
            ("time", self.time_combo),
            ("ts", self.ts_combo),
            ("rs", self.rs_combo),
            ("delimiter", self.delimiter_combo),
            ("decimal", self.decimal_combo),
            ("encoding", self.encoding_edit),
            ("sheet", self.sheet_edit),
        ):
            text = combo.currentText().strip()
            if text and not text.startswith(AUTO[:-1]):  # "(auto)" or "(auto: HEHDT)"
                if key == "delimiter":
                    text = {"\\t": "\t", "tab": "\t", "space": " "}.get(text, text)
                if key == "sheet" and text.isdigit():
                    opts[key] = int(text)
                else:
                    opts[key] = text
        if self.lag_check.isChecked():
            opts["align_lag"] = True
        if self.pairing_combo.currentData() != "interpolate":
            opts["pairing"] = self.pairing_combo.currentData()
        return opts

    def groups(self) -> list[list[Path]]:
        if self.one_run.isChecked():
            return [list(self.paths)]
        return [[p] for p in self.paths]

    def _names(self) -> list[str]:
        groups = self.groups()
        if len(groups) == 1:
            return [self.name_edit.text().strip()]
        taken = set(self._existing)
        names = []
        for g in groups:
            base = run_name_of(str(g[0]))
            name, i = base, 2
            while name in taken:
                name = f"{base} ({i})"
                i += 1
            taken.add(name)
            names.append(name)
        return names

    def choices(self) -> list[ImportChoice]:
        opts = self.options()
        out = []
        for i, (files, name) in enumerate(zip(self.groups(), self._names(), strict=True)):
            loaded = None
            if i == 0 and self._loaded is not None and self._loaded[0] == self._key():
                loaded = self._loaded[1]
            out.append(ImportChoice(name=name, files=list(files), options=dict(opts), loaded=loaded))
        return out

    def _key(self) -> tuple:
        first = self.groups()[0]
        return (tuple(str(p) for p in first), self._names()[0], tuple(sorted(self.options().items())))

    # preview
    @Slot()
    def _grouping_chosen(self) -> None:
        self.grouping_guessed = False
        self._user_grouped = True

    @Slot()
    def _grouping_changed(self) -> None:
        self.name_edit.setEnabled(len(self.groups()) == 1)
        if len(self.groups()) == 1 and not self.name_edit.text().strip():
            self.name_edit.setText(self._unique(run_name_of(str(self.paths[0]))))
        self._schedule_preview()

    @Slot()
    def _schedule_preview(self) -> None:
        self._timer.start()

    @Slot()
    def _show_head(self) -> None:
        i = max(self.head_combo.currentIndex(), 0)
        self.head_view.setPlainText(_read_head(self.paths[i]))

    @Slot()
    def _start_preview(self) -> None:
        key = self._key()
        if self._job is not None and self._job_key == key:
            return
        paths = list(self.paths)
        first = self.groups()[0]
        name = self._names()[0] or run_name_of(str(first[0]))
        opts = self.options()

        def work(progress: Progress) -> tuple[list[Any], Any, str | None]:
            # load_run reports every file it read, so one pass gives both the report and the
            # channels; the other files are described only when they make runs of their own.
            from ..io.model import HeadingImportError

            progress.report(0, 0, "importing the first run…")
            try:
                loaded = _load(first, name, opts)
            except HeadingImportError as e:
                # The files may be readable even if no run can be made with these options: list
                # their channels, so the user can choose the right ones.
                return _describe(paths, opts), None, e
            imports = list(loaded.imports)
            rest = [p for p in paths if p not in first]
            if rest:
                progress.check()
                progress.report(1, 2, "reading the other files…")
                imports += _describe(rest, opts)
            return imports, loaded, None

        self._job, _ = self._tasks.submit(work)
        self._job_key = key
        self.busy.setVisible(True)
        self.status.setText("Reading the files…")
        self.ok_button.setEnabled(False)

    @Slot(int, object)
    def _on_preview_done(self, job_id: int, result: tuple[list[Any], Any, Any]) -> None:
        if job_id != self._job:
            return  # superseded by a newer preview
        key = self._job_key
        self._job = None
        self.busy.setVisible(False)
        imports, loaded, problem = result
        self.imports = imports
        if loaded is None:
            self._loaded = None
            self._fill_channels(imports, None)
            if self._guess_one_run(imports, problem):
                return  # previewed again as one run
            for combo in (self.ts_combo, self.rs_combo, self.time_combo):
                # No run, no automatic choice: an "(auto: …)" of an earlier preview would mislead.
                combo.blockSignals(True)
                combo.setItemText(0, AUTO)
                combo.blockSignals(False)
            self.preview_exception = problem
            self.preview_error = (
                dialog_problem(problem, several_files=len(self.paths) > 1, one_run=len(self.groups()) == 1)
                if problem is not None
                else "cannot import"
            )
            self.preview_ready = True
            self.report_view.setHtml(error_html(self.preview_error))
            self.status.setText(
                f"No run can be made with these options: choose the channels in “{TS_LABEL}” and "
                f"“{RS_LABEL}”"
                + (f", or “{ONE_RUN_LABEL}”" if len(self.groups()) > 1 else "")
                + "; or cancel."
            )
            self.ok_button.setEnabled(False)
            if self._key() != key:
                self._schedule_preview()
            self.preview_finished.emit()
            return
        self._loaded = (key, loaded)
        self._fill_channels(imports, loaded)
        self._show_auto_choice(loaded)
        self.report_title.setText(
            f"<b>Import report</b> ({html.escape(', '.join(p.name for p in self.groups()[0]))})"
        )
        self.report_view.setHtml(report_html(getattr(loaded, "report", {}), getattr(loaded, "alignment", {})))
        self.preview_error = None
        self.preview_exception = None
        self.preview_ready = True
        n = getattr(getattr(loaded, "run", None), "n_raw", None)
        self.status.setText(
            (f"Ready: {_fmt(n)} paired samples in the first run." if n is not None else "Ready.")
            + (
                f" Each file holds one heading source, so “{ONE_RUN_LABEL}” was chosen; "
                "change it above if that is wrong."
                if self.grouping_guessed and len(self.groups()) == 1
                else ""
            )
        )
        self._validate_name()
        if self._key() != key:
            self._schedule_preview()
        self.preview_finished.emit()

    @Slot(int, object, str)
    def _on_preview_failed(self, job_id: int, exc: BaseException, tb: str) -> None:
        if job_id != self._job:
            return
        self._job = None
        self.busy.setVisible(False)
        self._loaded = None
        self.preview_error = str(exc)
        self.preview_ready = True
        self.report_view.setHtml(error_html(str(exc)))
        self.status.setText("The files cannot be imported with these options; change them or cancel.")
        self.ok_button.setEnabled(False)
        self.preview_finished.emit()

    def _fill_channels(self, imports: list[Any], loaded: Any) -> None:
        """Offer the channels and columns the readers found (once; the user's choice is kept)."""
        if self._channels_filled:
            return
        self._channels_filled = True
        names: list[str] = []
        columns: list[str] = []
        for imp in imports:
            for ch in getattr(imp, "channels", []):
                if ch.name not in names:
                    names.append(ch.name)
            cols = (getattr(imp, "details", {}) or {}).get("columns")
            if isinstance(cols, (list, tuple)):
                columns += [str(c) for c in cols if str(c) not in columns]
        for combo in (self.ts_combo, self.rs_combo):
            current = combo.currentText()
            combo.blockSignals(True)
            for n in names:
                if combo.findText(n) < 0:
                    combo.addItem(n)
            combo.setCurrentText(current)
            combo.blockSignals(False)
        self.time_combo.blockSignals(True)
        current = self.time_combo.currentText()
        for c in columns or names:
            if self.time_combo.findText(c) < 0:
                self.time_combo.addItem(c)
        self.time_combo.setCurrentText(current)
        self.time_combo.blockSignals(False)

    def _show_auto_choice(self, loaded: Any) -> None:
        """Say which channels the automatic choice took, so "(auto)" is never a mystery."""
        report = getattr(loaded, "report", {}) or {}
        details = {}
        for imp in self.imports:
            details = getattr(imp, "details", {}) or {}
            break
        picked = {
            "ts": (report.get("ts") or {}).get("channel"),
            "rs": (report.get("rs") or {}).get("channel"),
            "time": details.get("time_column"),
        }
        for role, combo in (("ts", self.ts_combo), ("rs", self.rs_combo), ("time", self.time_combo)):
            combo.blockSignals(True)
            combo.setItemText(0, f"(auto: {picked[role]})" if picked[role] else AUTO)
            combo.blockSignals(False)
        alignment = getattr(loaded, "alignment", {}) or {}
        lag = alignment.get("lag_s")
        if alignment.get("lag_observable") and lag is not None:
            self.lag_check.setText(f"Apply the estimated TS–RS time lag ({_lag(float(lag))})")
            self.lag_check.setEnabled(True)
            self.lag_check.setToolTip(
                "Shift the TS time stamps by the lag estimated from the turns before pairing"
            )
        else:
            self.lag_check.setText("Apply the estimated TS–RS time lag (not observable in these data)")
            self.lag_check.setEnabled(self.lag_check.isChecked())  # can still be switched off
            self.lag_check.setToolTip(str(alignment.get("lag_note") or "The lag could not be estimated"))

    @Slot()
    def _validate_name(self) -> None:
        names = self._names()
        problem = None
        if len(names) == 1:
            name = names[0]
            if not name:
                problem = "the run needs a name"
            elif name in self._existing:
                problem = f"the trial already has a run named “{name}”"
        self.name_edit.setStyleSheet(INVALID_STYLE if problem else "")
        self.name_edit.setToolTip(problem or "The run's name in the trial, the results and the protocol")
        if problem:
            self.status.setText(problem[0].upper() + problem[1:] + ".")
        self.ok_button.setEnabled(
            self.preview_ready and self.preview_error is None and problem is None and self._job is None
        )

    def _guess_one_run(self, imports: list[Any], problem: Any) -> bool:
        """One run per file failed because the first file holds one heading source, and so does
        every file: they are one log per sensor. Choose "All files make one run" (unless the user
        chose the grouping in this dialog) and preview again; True when it did."""
        if (
            self._user_grouped
            or len(self.paths) < 2
            or self.one_run.isChecked()
            or getattr(problem, "kind", None) != "one_source"
            or len(imports) != len(self.paths)
            or not all(_heading_sources(imp) == 1 for imp in imports)
        ):
            return False
        self.grouping_guessed = True
        self.one_run.setChecked(True)  # -> _grouping_changed -> a new preview
        return True

    def done(self, r: int) -> None:
        if r == QDialog.DialogCode.Accepted and len(self.paths) > 1:
            _remember_grouping("one_run" if self.one_run.isChecked() else "per_file")
        self._timer.stop()
        if self._job is not None:
            self._tasks.cancel(self._job)
        super().done(r)


# --- trial metadata -------------------------------------------------------------------------------

META_LABELS: dict[str, str] = {
    "title": "Trial title",
    "ship": "Ship",
    "ts_type": "TS type (tested sensor)",
    "ts_serial": "TS serial number",
    "rs_type": "RS type (reference)",
    "rs_serial": "RS serial number",
    "operator": "Operator",
    "organisation": "Organisation",
    "date_start": "Trial start date",
    "date_end": "Trial end date",
    "place": "Place / sea area",
    "latitude": "Latitude φ [°, north +]",
    "remarks": "Remarks",
    "protocol_number": "Test protocol No.",
    "sigma_ref_origin": "Known σ_ref taken from",
    "conditions": "Trial conditions",
    "sigma_ref_basis": "Basis of σ_ref",
}


def parse_number(text: str) -> float:
    """A number as typed: a decimal comma is accepted, as engineers write it in much of Europe."""
    t = text.strip().replace("\u2212", "-")
    if t.count(",") == 1 and "." not in t:
        t = t.replace(",", ".")
    return float(t)


def parse_latitude(text: str) -> float | None:
    """None for an empty field; ValueError with the reason otherwise."""
    if not text.strip():
        return None
    try:
        v = parse_number(text)
    except ValueError:
        raise ValueError(f"the latitude must be a number of degrees, got {text.strip()!r}") from None
    if not math.isfinite(v) or abs(v) > 90:
        raise ValueError(f"the latitude must lie in [-90, 90] degrees, got {text.strip()}")
    return v


def limit_plain_text(edit: QPlainTextEdit, limit: int) -> None:
    """QPlainTextEdit has no maximum length: cut what is typed or pasted beyond ``limit``."""

    def cut() -> None:
        if edit.document().characterCount() - 1 > limit:
            cursor = edit.textCursor()
            pos = min(cursor.position(), limit)
            edit.setPlainText(edit.toPlainText()[:limit])
            cursor = edit.textCursor()
            cursor.setPosition(pos)
            edit.setTextCursor(cursor)

    edit.textChanged.connect(cut)
    cut()


class MetadataDialog(QDialog):
    """Ship, sensors and serial numbers, operator, dates, place, latitude: saved in the project."""

    def __init__(self, meta: TrialMeta, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Trial metadata")
        self.setMinimumWidth(520)
        self.edits: dict[str, QLineEdit | QPlainTextEdit] = {}
        form = QFormLayout()
        for f in fields(TrialMeta):
            value = getattr(meta, f.name)
            if f.name == "remarks":
                w: QLineEdit | QPlainTextEdit = QPlainTextEdit(value or "")
                w.setFixedHeight(80)
                limit_plain_text(w, MAX_REMARKS_CHARS)
            else:
                w = QLineEdit(
                    "" if value is None else (f"{value:g}" if isinstance(value, float) else str(value))
                )
                w.setMaxLength(MAX_LINE_CHARS)  # the project file's limit: a longer title is refused
            if f.name == "latitude":
                w.setPlaceholderText("e.g. 59.9 (needed for norms given as X·sec φ)")
                w.textChanged.connect(self._check)
            if f.name in ("date_start", "date_end"):
                w.setPlaceholderText("YYYY-MM-DD")
            self.edits[f.name] = w
            form.addRow(META_LABELS.get(f.name, f.name) + ":", w)
        self.problem = QLabel("")
        self.problem.setStyleSheet("color: #c62828")
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addWidget(self.problem)
        lay.addWidget(self.buttons)
        self._check()

    @Slot()
    def _check(self) -> None:
        w = self.edits["latitude"]
        assert isinstance(w, QLineEdit)
        try:
            parse_latitude(w.text())
        except ValueError as e:
            w.setStyleSheet(INVALID_STYLE)
            w.setToolTip(str(e))
            self.problem.setText(str(e))
            self.buttons.button(QDialogButtonBox.StandardButton.Ok).setEnabled(False)
            return
        w.setStyleSheet("")
        w.setToolTip("")
        self.problem.setText("")
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setEnabled(True)

    def meta(self) -> TrialMeta:
        values: dict[str, Any] = {}
        for name, w in self.edits.items():
            text = w.toPlainText() if isinstance(w, QPlainTextEdit) else w.text()
            values[name] = parse_latitude(text) if name == "latitude" else text.strip()
        return TrialMeta(**values)


def edit_metadata(parent: QWidget | None, meta: TrialMeta) -> TrialMeta | None:
    """Modal metadata editor; None when cancelled. Tests monkeypatch this function."""
    dlg = MetadataDialog(meta, parent)
    return dlg.meta() if dlg.exec() == QDialog.DialogCode.Accepted else None


# --- the test protocol ----------------------------------------------------------------------------

PROTOCOL_LABELS = {
    "protocol_number": "Protocol No.",
    "operator": "Performed by (operator)",
    "organisation": "Organisation",
    "checked_by": "Checked by",
    "approved_by": "Approved by",
    "date_of_issue": "Date of issue",
    "conditions": "Trial conditions",
    "sigma_ref_basis": "Basis of σ_ref",
    "remarks": "Remarks",
}
PROTOCOL_PLACEHOLDERS = {
    "protocol_number": "e.g. HG-2024-017 (printed on every page)",
    "operator": "who performed the trial (signature line)",
    "organisation": "the testing organisation",
    "checked_by": "name for the signature line (optional)",
    "approved_by": "name for the signature line (optional)",
    "remarks": "printed under the title block (optional)",
    "conditions": "e.g. sea state 3, 12 kn (saved with the trial)",
    "sigma_ref_basis": "e.g. calibration certificate No. … (saved with the trial)",
}
NOTE_STYLE = "background: #fff3cd; color: #6b4e00; padding: 4px; border-radius: 3px;"


def parse_issue_date(text: str) -> str:
    """An empty field (today's date is printed) or a date as YYYY-MM-DD; ValueError otherwise."""
    t = text.strip()
    if not t:
        return ""
    try:
        return date.fromisoformat(t).isoformat()
    except ValueError:
        raise ValueError(f"the date of issue must be a date as YYYY-MM-DD, got {t!r}") from None


class ProtocolDialog(QDialog):
    """The protocol's own fields (number, operator, signatures, remarks) and the page size.

    ``summary`` says which results the protocol will print (those on screen); ``note``, when given,
    says why they are not those of the settings typed (shown as a warning).
    """

    def __init__(
        self,
        parent: QWidget | None,
        info: ProtocolInfo,
        page_size: str = "A4",
        *,
        title: str = "Export the test protocol",
        ok_text: str = "Export PDF…",
        summary: str = "",
        note: str = "",
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle(title)
        self.setMinimumWidth(560)
        self.summary_label = QLabel(summary)
        self.summary_label.setWordWrap(True)
        self.summary_label.setTextFormat(Qt.TextFormat.PlainText)
        self.summary_label.setVisible(bool(summary))
        self.note_label = QLabel(note)
        self.note_label.setWordWrap(True)
        self.note_label.setTextFormat(Qt.TextFormat.PlainText)
        self.note_label.setStyleSheet(NOTE_STYLE)
        self.note_label.setVisible(bool(note))

        self.edits: dict[str, QLineEdit | QPlainTextEdit] = {}
        form = QFormLayout()
        form.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        for name in PROTOCOL_LABELS:
            value = getattr(info, name)
            if name == "remarks":
                w: QLineEdit | QPlainTextEdit = QPlainTextEdit(value)
                w.setTabChangesFocus(True)
                w.setFixedHeight(84)
                limit_plain_text(w, MAX_REMARKS_CHARS)
            else:
                w = QLineEdit(value)
                w.setMaxLength(MAX_LINE_CHARS)
            w.setPlaceholderText(PROTOCOL_PLACEHOLDERS.get(name, ""))
            self.edits[name] = w
            form.addRow(PROTOCOL_LABELS[name] + ":", w)
        issue = self.edits["date_of_issue"]
        issue.setPlaceholderText(f"YYYY-MM-DD; empty: the day of printing ({date.today().isoformat()})")
        issue.textChanged.connect(self._check)
        self.page_size = QComboBox()
        self.page_size.addItems(list(PAGE_SIZES))
        i = self.page_size.findText(page_size, Qt.MatchFlag.MatchFixedString)
        self.page_size.setCurrentIndex(max(i, 0))
        form.addRow("Page size:", self.page_size)

        self.problem = QLabel("")
        self.problem.setStyleSheet("color: #c62828")
        self.problem.setWordWrap(True)
        self.problem.setVisible(False)
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.ok_button = self.buttons.button(QDialogButtonBox.StandardButton.Ok)
        self.ok_button.setText(ok_text)
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        hint = QLabel(
            "The protocol number, the conditions, the basis of σ_ref and the remarks belong to this trial "
            "(all but the remarks are saved with it); "
            "the names are remembered for the next protocol; the date of issue is not."
        )
        hint.setWordWrap(True)
        pal = hint.palette()
        pal.setColor(QPalette.ColorRole.WindowText, pal.color(QPalette.ColorRole.PlaceholderText))
        hint.setPalette(pal)
        lay = QVBoxLayout(self)
        lay.addWidget(self.summary_label)
        lay.addWidget(self.note_label)
        lay.addLayout(form)
        lay.addWidget(hint)
        lay.addWidget(self.problem)
        lay.addWidget(self.buttons)
        self._check()
        self.edits["protocol_number"].setFocus()

    @Slot()
    def _check(self) -> None:
        w = self.edits["date_of_issue"]
        assert isinstance(w, QLineEdit)
        try:
            parse_issue_date(w.text())
        except ValueError as e:
            w.setStyleSheet(INVALID_STYLE)
            w.setToolTip(str(e))
            self.problem.setText(str(e))
            self.problem.setVisible(True)
            self.ok_button.setEnabled(False)
            return
        w.setStyleSheet("")
        w.setToolTip("")
        self.problem.setText("")
        self.problem.setVisible(False)
        self.ok_button.setEnabled(True)

    def info(self) -> ProtocolInfo:
        values: dict[str, str] = {}
        for name, w in self.edits.items():
            text = w.toPlainText() if isinstance(w, QPlainTextEdit) else w.text()
            values[name] = parse_issue_date(text) if name == "date_of_issue" else text.strip()
        return ProtocolInfo(**values)

    def chosen_page_size(self) -> str:
        return self.page_size.currentText()


def ask_protocol_info(
    parent: QWidget | None,
    info: ProtocolInfo,
    page_size: str = "A4",
    *,
    title: str = "Export the test protocol",
    ok_text: str = "Export PDF…",
    summary: str = "",
    note: str = "",
) -> tuple[ProtocolInfo, str] | None:
    """Modal protocol dialog: (info, page size), or None when cancelled. Tests monkeypatch this."""
    dlg = ProtocolDialog(parent, info, page_size, title=title, ok_text=ok_text, summary=summary, note=note)
    if dlg.exec() != QDialog.DialogCode.Accepted:
        return None
    return dlg.info(), dlg.chosen_page_size()


def exec_dialog(dialog: QDialog) -> int:
    """Run a prepared modal dialog (the print preview). Tests monkeypatch this, so nothing blocks."""
    return dialog.exec()


def bold(font: QFont, size_delta: float = 0) -> QFont:
    f = QFont(font)
    f.setBold(True)
    if size_delta:
        f.setPointSizeF(max(f.pointSizeF(), 8) + size_delta)
    return f
