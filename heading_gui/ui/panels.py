"""The three docked panels: runs, settings (norms and method), results.

No statistics here: the settings panel builds a ``Settings`` (its validation names the bad field)
and the results panel shows the ``TrialResult``'s frame (``to_frame()``), cell by cell as
``analysis.table.table_cells`` formats it for the command line too; Copy and the exports write
that same frame.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import QEvent, QPoint, QSignalBlocker, Qt, Signal, Slot
from PySide6.QtGui import QColor, QFont, QGuiApplication, QPalette
from PySide6.QtWidgets import (
    QAbstractItemView,
    QButtonGroup,
    QCheckBox,
    QComboBox,
    QFormLayout,
    QFrame,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QMenu,
    QPushButton,
    QRadioButton,
    QScrollArea,
    QSizePolicy,
    QSplitter,
    QStyle,
    QTableWidget,
    QTableWidgetItem,
    QTextBrowser,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from ..analysis import Norms, Run, Settings, SettingsError, TrialResult, Verdict
from ..analysis.method import run_label
from ..analysis.settings import DECISION_RULES, DETRENDS, VARIANTS
from ..analysis.units import SYMBOL, convert_norm, format_dof, format_number, group_digits
from .dialogs import INVALID_STYLE, parse_latitude, parse_number
from .guards import prefer_click_focus
from .icons import EXPORT_CSV, EXPORT_EXCEL, resource_icon

# Verdict colours: the Okabe-Ito colours of the plots (colour-blind safe), a light tint for table
# cells so the black word stays readable, the full colour for the large overall label.
VERDICT_COLOR = {Verdict.GOOD: "#009E73", Verdict.UNDECIDED: "#E69F00", Verdict.BAD: "#D55E00"}
VERDICT_TINT = {Verdict.GOOD: "#bfe9dc", Verdict.UNDECIDED: "#fbe3b0", Verdict.BAD: "#f5cdb0"}
VERDICT_TEXT = {Verdict.GOOD: "#ffffff", Verdict.UNDECIDED: "#000000", Verdict.BAD: "#ffffff"}

UNIT_NAMES = {
    "deg": "degrees (°)",
    "arcmin": "arc minutes (′)",
    "arcsec": "arc seconds (″)",
    "mrad": "milliradians",
}
DETREND_NAMES = {
    "none": "none",
    "poly1": "linear drift",
    "poly2": "quadratic drift",
    "poly3": "cubic drift",
    "exp": "exponential (settling) drift",
}
P_PRESETS = ("0.95", "0.99", "0.997")
#: The acceptable decision risk's presets (settings.risk_limit; any value in (0, 0.5] may be typed).
RISK_LIMIT_PRESETS = ("0.01", "0.05", "0.1")


def badge(v: Verdict) -> str:
    return v.badge


# The one number format of the analysis (also the command line's table) and its thousands separator.
num = format_number
group = group_digits


def unit_sym(unit: str) -> str:
    return SYMBOL.get(unit, unit)


def with_unit(v: float | None, unit: str, digits: int = 4, squared: bool = False) -> str:
    """ "0.1°", "6′", "1.745 mrad", "0.0164°²": angle symbols hug the number, unit names do not."""
    sym = unit_sq(unit) if squared else unit_sym(unit)
    text = num(v, digits)
    return f"{text}{sym}" if sym[0] in "°′″" else f"{text} {sym}"


def unit_sq(unit: str) -> str:
    s = unit_sym(unit)
    return f"{s}²"


def light_selection(table: QTableWidget) -> None:
    """A pale selection with black text: the selected row stays visible without hiding the badges."""
    pal = table.palette()
    for group in (QPalette.ColorGroup.Active, QPalette.ColorGroup.Inactive):
        pal.setColor(group, QPalette.ColorRole.Highlight, QColor("#cfe0f3"))
        pal.setColor(group, QPalette.ColorRole.HighlightedText, QColor("#000000"))
    table.setPalette(pal)


def _mark(widget: QWidget, problem: str | None, tip: str = "") -> None:
    widget.setStyleSheet(INVALID_STYLE if problem else "")
    widget.setToolTip(problem or tip)
    widget.setProperty("invalid", bool(problem))


# --- runs -----------------------------------------------------------------------------------------


@dataclass
class RunRow:
    """What the runs table shows for one run (from the project entry and the imported data)."""

    name: str
    include: bool
    duration_s: float | None = None
    samples: int | None = None
    rate_hz: float | None = None
    status: str = ""  # "" when loaded; "loading…"; or an error message
    verdict: Verdict | None = None
    left_out_reason: str = ""

    @property
    def problem(self) -> str:
        """Why the run's data cannot be used ("" when they can, or are still loading)."""
        return "" if self.status == "loading…" else self.status

    @property
    def unusable(self) -> bool:
        """In the trial but without data: it would drop out of the verdict (the protocol is refused)."""
        return self.include and bool(self.problem)


UNUSABLE_STYLE = "background: #fdecea; color: #7f1d1d; border-radius: 3px;"


def short_problem(status: str, name: str) -> str:
    """The import error without the project's path and run name in front, nor the hash details
    (all in the tooltip): "input file run2.csv has changed since it was added to the trial"."""
    text = status
    for marker in (f"run {name!r}: ", f'run "{name}": '):
        if marker in text:
            text = text.split(marker, 1)[1]
            break
    for cut in (" (SHA-256", "; re-add", " (looked in"):
        text = text.split(cut, 1)[0]
    return text.strip() or status


#: The settings fields as the panel labels them: a problem is named the way the user sees it
#: (never the internal name "sigma_max").
FIELD_LABELS = {
    "sigma_max": "σ_max",
    "norms.sigma_max": "σ_max",
    "sigma_ref_max": "σ_ref,max",
    "norms.sigma_ref_max": "σ_ref,max",
    "sigma_ref": "known σ_ref",
    "norms.sigma_ref": "known σ_ref",
    "m": "M",
    "p": "P",
    "trim_start": "Stabilization trim",
    "latitude": "Latitude",
    "detrend": "Drift removal",
    "variant": "Variant",
    "units": "Units",
    "ts_model": "TS error model",
    "rs_model": "RS error model",
    "decision_rule": "Decision rule",
    "risk": "Decision risk",
    "risk_limit": "Acceptable risk",
    "imo_a424": "IMO A.424(XI) conformity",
}

#: The decision rules as the panel's combo names them (settings.DECISION_RULES says what each does).
DECISION_RULE_NAMES = {"paper": "the paper's (default)", "risk-guarded": "risk-guarded"}


SIGMA_TS_ZERO_TIP = (
    "σ̂_TS = 0: D̃x ≤ σ_ref², the RS's known scatter explains all of the differences — the limits (7) "
    "c ± K_TS·σ̂_TS reduce to the bias c (check σ_ref)"
)


def field_label(field: str) -> str:
    return FIELD_LABELS.get(field, field)


def dead_zone_text(limit_good: float, limit_bad: float, m: float, unit: str) -> str:
    """Criterion (5)'s dead zone in words; with M = 1 there is none (an empty range reads wrong)."""
    if not limit_bad > limit_good:
        return (
            f"No dead zone in (5): M = {num(m)}, so D̃x ≤ {with_unit(limit_good, unit, squared=True)} is GOOD "
            "and anything above it BAD."
        )
    return (
        f"Dead zone of (5): {num(limit_good)} < D̃x ≤ {with_unit(limit_bad, unit, squared=True)} is UNDECIDED."
    )


def fmt_duration(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "—"
    s = round(seconds)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}"


class RunsPanel(QWidget):
    """The trial's runs: include box, name (editable), duration, samples, rate, verdict badge."""

    selection_changed = Signal(str)
    include_changed = Signal(str, bool)
    rename_requested = Signal(str, str)
    remove_requested = Signal(list)
    move_requested = Signal(str, int)
    add_requested = Signal()
    report_requested = Signal(str)
    locate_requested = Signal(str)
    locate_all_requested = Signal()  # Locate all in folder…: every unusable run's files in one folder
    leave_out_requested = Signal(str)

    COLUMNS = ("Use", "Run", "Duration", "Samples", "Rate [Hz]", "Verdict")

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.table = QTableWidget(0, len(self.COLUMNS))
        self.table.setHorizontalHeaderLabels(list(self.COLUMNS))
        self.table.horizontalHeaderItem(0).setToolTip("Include the run in the analysis")
        self.table.horizontalHeaderItem(2).setToolTip("Duration of the run [h:mm:ss]")
        self.table.horizontalHeaderItem(3).setToolTip("Paired TS/RS samples imported (before trimming)")
        self.table.verticalHeader().setVisible(False)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(
            QAbstractItemView.EditTrigger.DoubleClicked | QAbstractItemView.EditTrigger.EditKeyPressed
        )
        self.table.setAlternatingRowColors(True)
        light_selection(self.table)
        hh = self.table.horizontalHeader()
        hh.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        hh.setSectionResizeMode(1, QHeaderView.ResizeMode.Stretch)
        self.table.itemChanged.connect(self._item_changed)
        self.table.itemSelectionChanged.connect(self._selection_changed)
        self.table.cellDoubleClicked.connect(self._double_clicked)
        self.table.setContextMenuPolicy(Qt.ContextMenuPolicy.CustomContextMenu)
        self.table.customContextMenuRequested.connect(self._context_menu)
        self.table.installEventFilter(self)  # Ctrl+Tab leaves the table with the run still selected
        # Above the table: a run that cannot be used is never only a tooltip.
        self.problem_label = QLabel("")
        self.problem_label.setWordWrap(True)
        self.problem_label.setTextFormat(Qt.TextFormat.RichText)
        self.locate_button = QPushButton("Locate input file…")
        self.locate_button.setToolTip(
            "Choose the run's input file again (moved, renamed or changed): the same contents are "
            "re-linked at once, changed contents only after you confirm"
        )
        self.locate_all_button = QPushButton("Locate all in folder…")
        self.locate_all_button.setToolTip(
            "Choose one folder: every input file the trial misses is looked for there by name; those "
            "with the recorded contents (SHA-256) are re-linked, and you are told which differ"
        )
        self.locate_all_button.clicked.connect(self.locate_all_requested)
        self.leave_out_button = QPushButton("Leave out of the trial…")
        self.leave_out_button.setToolTip(
            "Leave the run out of the trial's verdict, with a reason the protocol prints"
        )
        self.locate_button.clicked.connect(lambda: self._problem_action(self.locate_requested))
        self.leave_out_button.clicked.connect(lambda: self._problem_action(self.leave_out_requested))
        self.problem_box = QFrame()
        self.problem_box.setObjectName("unusable_runs")
        self.problem_box.setStyleSheet(f"QFrame#unusable_runs {{ {UNUSABLE_STYLE} }}")
        # Text and the two ways out side by side: the box must not squeeze the table it is about.
        pb = QHBoxLayout(self.problem_box)
        pb.setContentsMargins(6, 3, 4, 3)
        pb.addWidget(self.problem_label, 1)
        pr = QVBoxLayout()
        pr.setSpacing(2)
        pr.addWidget(self.locate_button)
        pr.addWidget(self.locate_all_button)
        pr.addWidget(self.leave_out_button)
        pb.addLayout(pr)
        self.problem_box.setVisible(False)
        self.empty_hint = QLabel(
            "No runs yet. Drop run files or folders onto the window, or use <b>Add runs…</b> "
            "(CSV / text, Excel, NMEA 0183 logs)."
        )
        self.empty_hint.setWordWrap(True)
        self.empty_hint.setStyleSheet("color: #555; padding: 6px;")

        st = self.style()
        self.add_button = QPushButton(
            st.standardIcon(QStyle.StandardPixmap.SP_FileDialogNewFolder), "Add runs…"
        )
        self.remove_button = QToolButton()
        self.remove_button.setIcon(st.standardIcon(QStyle.StandardPixmap.SP_TrashIcon))
        self.remove_button.setToolTip("Remove the selected run from the trial (its files are not touched)")
        self.up_button = QToolButton()
        self.up_button.setIcon(st.standardIcon(QStyle.StandardPixmap.SP_ArrowUp))
        self.up_button.setToolTip("Move the run up")
        self.down_button = QToolButton()
        self.down_button.setIcon(st.standardIcon(QStyle.StandardPixmap.SP_ArrowDown))
        self.down_button.setToolTip("Move the run down")
        self.report_button = QToolButton()
        self.report_button.setIcon(st.standardIcon(QStyle.StandardPixmap.SP_FileDialogInfoView))
        self.report_button.setToolTip("Show the import report of the selected run")
        self.add_button.clicked.connect(self.add_requested)
        self.remove_button.clicked.connect(self._remove)
        self.up_button.clicked.connect(lambda: self._move(-1))
        self.down_button.clicked.connect(lambda: self._move(1))
        self.report_button.clicked.connect(self._report)
        buttons = QHBoxLayout()
        buttons.addWidget(self.add_button)
        buttons.addStretch(1)
        for b in (self.report_button, self.up_button, self.down_button, self.remove_button):
            buttons.addWidget(b)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.addWidget(self.problem_box)
        lay.addWidget(self.table, 1)
        lay.addWidget(self.empty_hint)
        lay.addLayout(buttons)
        self._rows: list[RunRow] = []
        self._update_buttons()

    def eventFilter(self, obj: Any, event: Any) -> bool:
        """Ctrl+Tab and Ctrl+Shift+Tab in the table move the focus on, as everywhere: the table's
        own handling took the Ctrl for "toggle the selection" and deselected the run, which blanked
        every plot (issue 26, item 5)."""
        if obj is self.table and event.type() == QEvent.Type.KeyPress:
            ctrl = bool(event.modifiers() & Qt.KeyboardModifier.ControlModifier)
            if ctrl and event.key() in (Qt.Key.Key_Tab, Qt.Key.Key_Backtab):
                forward = event.key() == Qt.Key.Key_Tab and not (
                    event.modifiers() & Qt.KeyboardModifier.ShiftModifier
                )
                # the panel's (QWidget's) focus chain, not the table's own (which moves its cell)
                self.focusNextPrevChild(forward)
                return True
        return super().eventFilter(obj, event)

    # content
    def set_rows(self, rows: Sequence[RunRow]) -> None:
        before = selected = self.selected_name()
        self._rows = list(rows)
        with QSignalBlocker(self.table):
            self.table.setRowCount(len(rows))
            for i, r in enumerate(rows):
                use = QTableWidgetItem()
                use.setFlags(
                    Qt.ItemFlag.ItemIsUserCheckable | Qt.ItemFlag.ItemIsEnabled | Qt.ItemFlag.ItemIsSelectable
                )
                use.setCheckState(Qt.CheckState.Checked if r.include else Qt.CheckState.Unchecked)
                use.setData(Qt.ItemDataRole.UserRole, r.name)
                use.setToolTip(
                    "Include this run in the analysis"
                    if r.include
                    else f"Left out by the user: {r.left_out_reason or 'no reason recorded'}. "
                    "Tick to include it again."
                )
                name = QTableWidgetItem(r.name)
                name.setData(Qt.ItemDataRole.UserRole, r.name)
                name.setToolTip("Double-click to rename")
                if r.unusable:
                    name.setIcon(self.style().standardIcon(QStyle.StandardPixmap.SP_MessageBoxWarning))
                    name.setForeground(QColor("#b71c1c"))
                    name.setToolTip(
                        f"⚠ Cannot be used: {r.problem}\nRight-click: Locate input file… or Leave out of "
                        "the trial…"
                    )
                elif not r.include:
                    name.setForeground(QColor("#777777"))
                self.table.setItem(i, 0, use)
                self.table.setItem(i, 1, name)
                self.table.setItem(i, 2, self._ro(fmt_duration(r.duration_s)))
                self.table.setItem(i, 3, self._ro("—" if r.samples is None else group(r.samples)))
                self.table.setItem(i, 4, self._ro("—" if r.rate_hz is None else num(r.rate_hz, 4)))
                self.table.setItem(i, 5, self._verdict_item(r))
            if selected is None and rows:
                selected = rows[0].name
            self._select(selected)
        self.empty_hint.setVisible(not rows)
        self._show_problems()
        self._update_buttons()
        new = self.selected_name()
        if new != before:
            self.selection_changed.emit(new or "")

    def set_verdicts(self, verdicts: dict[str, Verdict]) -> None:
        """Update only the badges (after each analysis: per run, no full rebuild)."""
        with QSignalBlocker(self.table):
            for i, r in enumerate(self._rows):
                r.verdict = verdicts.get(r.name) if r.include else None
                self.table.setItem(i, 5, self._verdict_item(r))

    def rows(self) -> list[RunRow]:
        return list(self._rows)

    @staticmethod
    def _ro(text: str) -> QTableWidgetItem:
        it = QTableWidgetItem(text)
        it.setFlags(Qt.ItemFlag.ItemIsEnabled | Qt.ItemFlag.ItemIsSelectable)
        it.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
        return it

    def unusable(self) -> list[RunRow]:
        return [r for r in self._rows if r.unusable]

    def _show_problems(self) -> None:
        bad = self.unusable()
        self.problem_box.setVisible(bool(bad))
        if not bad:
            return
        names = ", ".join(f"<b>{html.escape(r.name)}</b>" for r in bad)
        one = len(bad) == 1
        why = f": {html.escape(short_problem(bad[0].problem, bad[0].name))}" if one else ""
        self.problem_label.setText(
            f"⚠ {names} cannot be used{why}. No protocol until "
            f"{'it is' if one else 'each is'} re-linked or left out with a reason."
        )
        self.problem_label.setToolTip("\n".join(f"{r.name}: {r.problem}" for r in bad))
        target = self._problem_target()
        which = f" {target}" if target and not one else ""
        self.locate_button.setText(f"Locate input file…{which}")
        self.leave_out_button.setText(f"Leave out{which}…")

    def _problem_target(self) -> str | None:
        """The selected run if it cannot be used, else the first that cannot."""
        bad = self.unusable()
        sel = self.selected_name()
        if any(r.name == sel for r in bad):
            return sel
        return bad[0].name if bad else None

    def _problem_action(self, signal: Any) -> None:
        name = self._problem_target()
        if name is not None:
            signal.emit(name)

    @Slot(QPoint)
    def _context_menu(self, pos: QPoint) -> None:
        item = self.table.itemAt(pos)
        if item is None:
            return
        name = self.table.item(item.row(), 1).data(Qt.ItemDataRole.UserRole)
        row = next((r for r in self._rows if r.name == name), None)
        if row is None:
            return
        self.select(name)
        menu = QMenu(self)
        menu.addAction("Locate input file…", lambda: self.locate_requested.emit(name))
        if self.unusable():
            menu.addAction("Locate all in folder…", self.locate_all_requested.emit)
        if row.include:
            menu.addAction("Leave out of the trial…", lambda: self.leave_out_requested.emit(name))
        else:
            menu.addAction("Include in the trial", lambda: self.include_changed.emit(name, True))
        menu.addSeparator()
        menu.addAction("Import report", lambda: self.report_requested.emit(name))
        menu.addAction("Remove from the trial", lambda: self.remove_requested.emit([name]))
        menu.popup(self.table.viewport().mapToGlobal(pos))
        self.context_menu = menu  # kept for tests (and alive while shown)

    def _verdict_item(self, r: RunRow) -> QTableWidgetItem:
        if r.unusable:
            it = self._ro("⚠ unusable")
            it.setToolTip(
                f"Cannot be used: {r.problem}\nThe protocol is refused until the run is re-linked "
                "(Locate input file…) or left out of the trial with a reason."
            )
            it.setForeground(QColor("#c62828"))
            f = QFont(it.font())
            f.setBold(True)
            it.setFont(f)
        elif r.status == "loading…" and r.include:
            it = self._ro("loading…")
        elif not r.include:
            it = self._ro("left out")
            it.setForeground(QColor("#777777"))
            tip = f"Left out by the user: {r.left_out_reason or 'no reason recorded'}"
            if r.problem:
                tip += f"\n(its input cannot be used either: {r.problem})"
            it.setToolTip(tip)
        elif r.verdict is None:
            it = self._ro("…")
        else:
            it = self._ro(badge(r.verdict))
            it.setBackground(QColor(VERDICT_TINT[r.verdict]))
            it.setForeground(QColor("#000000"))
            f = QFont(it.font())
            f.setBold(True)
            it.setFont(f)
        it.setTextAlignment(Qt.AlignmentFlag.AlignCenter)
        return it

    # selection
    def selected_name(self) -> str | None:
        rows = self.table.selectionModel().selectedRows()
        if not rows:
            return None
        it = self.table.item(rows[0].row(), 1)
        return it.data(Qt.ItemDataRole.UserRole) if it is not None else None

    def select(self, name: str | None) -> None:
        self._select(name)

    def _select(self, name: str | None) -> None:
        for i in range(self.table.rowCount()):
            it = self.table.item(i, 1)
            if it is not None and it.data(Qt.ItemDataRole.UserRole) == name:
                self.table.selectRow(i)
                return
        self.table.clearSelection()

    @Slot()
    def _selection_changed(self) -> None:
        self._update_buttons()
        self._show_problems()  # the buttons act on the selected run when it is one that cannot be used
        self.selection_changed.emit(self.selected_name() or "")

    def _update_buttons(self) -> None:
        has = self.selected_name() is not None
        for b in (self.remove_button, self.up_button, self.down_button, self.report_button):
            b.setEnabled(has)

    @Slot(QTableWidgetItem)
    def _item_changed(self, item: QTableWidgetItem) -> None:
        old = item.data(Qt.ItemDataRole.UserRole)
        if item.column() == 0:
            self.include_changed.emit(old, item.checkState() == Qt.CheckState.Checked)
        elif item.column() == 1:
            new = item.text().strip()
            if new != old:
                with QSignalBlocker(self.table):
                    item.setText(old)  # the window renames (or refuses) and rebuilds the table
                self.rename_requested.emit(old, new)

    @Slot()
    def _remove(self) -> None:
        name = self.selected_name()
        if name is not None:
            self.remove_requested.emit([name])

    def _move(self, delta: int) -> None:
        name = self.selected_name()
        if name is not None:
            self.move_requested.emit(name, delta)

    @Slot()
    def _report(self) -> None:
        name = self.selected_name()
        if name is not None:
            self.report_requested.emit(name)

    @Slot(int, int)
    def _double_clicked(self, row: int, col: int) -> None:
        if col >= 2:
            it = self.table.item(row, 1)
            if it is not None:
                self.report_requested.emit(it.data(Qt.ItemDataRole.UserRole))


# --- settings -------------------------------------------------------------------------------------


class SettingsPanel(QWidget):
    """Norms and method settings. Every edit builds a Settings at once; an invalid value is marked
    in its field with the reason and the last valid Settings stays in force."""

    settings_changed = Signal(object)  # Settings
    settings_invalid = Signal(object)  # SettingsError
    latitude_changed = Signal(object)  # float | None
    excluded_changed = Signal(str, list)  # run name, [(start, end), ...] in seconds

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._last_valid: Settings | None = None
        self._extra: dict[str, Any] = {}  # Settings.extra of the settings shown: kept, no field for it
        self._unit = "deg"
        self._loading = False
        self.error: SettingsError | None = None
        #: (field, reason, short reason) when the settings, though valid, leave a run without samples
        self.analysis_problem: tuple[str | None, str, str] | None = None
        self.excluded_error: str | None = None
        self._excluded_run: str | None = None
        self.view_range_provider: Callable[[], tuple[float, float] | None] | None = None
        self._build()

    def _line(self, tip: str, placeholder: str = "") -> QLineEdit:
        e = QLineEdit()
        e.setToolTip(tip)
        e.setProperty("tip", tip)
        e.setPlaceholderText(placeholder)
        e.setMinimumWidth(80)
        e.textChanged.connect(self._changed)
        return e

    def _build(self) -> None:
        # Norms
        self.units = QComboBox()
        for u, label in UNIT_NAMES.items():
            self.units.addItem(label, u)
        self.units.setToolTip("Unit of the norms and of every result")
        self.units.currentIndexChanged.connect(self._units_changed)
        self.sigma_max = self._line("σ_max: the TS norm (standard deviation of its total error)")
        self.secant = QCheckBox("TS norm given as X·sec φ")
        self.secant.setToolTip(
            "Gyrocompass norms (IMO, ISO 8728) are written as X·sec φ: σ_max above is X and the norm used "
            "is X / cos φ at the trial's latitude φ"
        )
        self.secant.toggled.connect(self._changed)
        self.latitude = self._line(
            "The trial's latitude φ (degrees, north positive); saved in the trial metadata", "e.g. 59.9"
        )
        self.effective_label = QLabel("")
        self.effective_label.setWordWrap(True)
        self.effective_label.setStyleSheet("color: #444;")
        self.imo_a424 = QCheckBox("IMO A.424(XI) conformity (gyrocompass)")
        self.imo_a424.setToolTip(
            "Also judge the static settle point error, the RMS of its readings and the repeatability "
            "over the run-ups (resolution A.424(XI) 4.1.2–4.1.3, limits × sec φ at the latitude above): "
            "shown in the Conformity section; each run needs 3 h after the stabilization trim"
        )
        self.imo_a424.setProperty("tip", self.imo_a424.toolTip())
        self.imo_a424.toggled.connect(self._changed)
        self.sigma_ref_max = self._line("σ_ref,max: the RS norm")
        self.sigma_ref = self._line("Known σ_ref of the RS, used for σ̂_TS (empty: σ_ref,max)", "= σ_ref,max")
        self.unit_labels: list[QLabel] = [QLabel() for _ in range(3)]

        norms = QGridLayout()
        norms.setColumnStretch(1, 1)
        norms.addWidget(QLabel("Units:"), 0, 0)
        norms.addWidget(self.units, 0, 1, 1, 2)
        rows = [
            ("σ_max:", self.sigma_max),
            ("σ_ref,max:", self.sigma_ref_max),
            ("known σ_ref:", self.sigma_ref),
        ]
        for i, (label, edit) in enumerate(rows):
            norms.addWidget(QLabel(label), 1 + i, 0)
            norms.addWidget(edit, 1 + i, 1)
            norms.addWidget(self.unit_labels[i], 1 + i, 2)
        norms.addWidget(self.secant, 4, 0, 1, 3)
        norms.addWidget(QLabel("Latitude φ:"), 5, 0)
        norms.addWidget(self.latitude, 5, 1)
        norms.addWidget(QLabel("°"), 5, 2)
        norms.addWidget(self.effective_label, 6, 0, 1, 3)
        norms.addWidget(self.imo_a424, 7, 0, 1, 3)
        norms_box = QGroupBox("Norms")
        norms_box.setLayout(norms)

        # Decision
        self.m = self._line("M in (0, 1]: the dead-zone coefficient; smaller M widens the dead zone")
        self.dead_zone = QLabel("")
        self.dead_zone.setWordWrap(True)
        self.dead_zone.setStyleSheet("color: #444;")
        self.p = QComboBox()
        self.p.setEditable(True)
        self.p.addItems(list(P_PRESETS))
        self.p.setToolTip("Confidence probability P in (0, 1): pick a preset or type a value")
        self.p.setProperty("tip", self.p.toolTip())
        self.p.currentTextChanged.connect(self._changed)
        self.ts_model = QComboBox()
        self.rs_model = QComboBox()
        for c, who in ((self.ts_model, "TS"), (self.rs_model, "RS")):
            c.addItem("normal", "normal")
            c.addItem("uniform", "uniform")
            c.setToolTip(f"Error distribution model of the {who}")
            c.currentIndexChanged.connect(self._changed)
        decision = QFormLayout()
        decision.addRow("M:", self.m)
        decision.addRow(self.dead_zone)
        decision.addRow("P:", self.p)
        decision.addRow("TS model:", self.ts_model)
        decision.addRow("RS model:", self.rs_model)
        self.variant_group = QButtonGroup(self)
        self.variant_buttons: dict[str, QRadioButton] = {}
        vbox = QVBoxLayout()
        vbox.setSpacing(2)
        for key, text in VARIANTS.items():
            b = QRadioButton(f"Variant {key}")
            b.setToolTip(text)
            self.variant_group.addButton(b)
            self.variant_buttons[key] = b
            expl = QLabel(text[0].upper() + text[1:])
            expl.setWordWrap(True)
            expl.setStyleSheet("color: #444; margin-left: 22px;")
            vbox.addWidget(b)
            vbox.addWidget(expl)
        self.variant_group.buttonToggled.connect(self._variant_toggled)
        decision.addRow(vbox)
        # ISO/IEC 17025 7.8.6: the rule is a choice the protocol states; the paper's is the default.
        self.decision_rule = QComboBox()
        for key, text in DECISION_RULES.items():
            self.decision_rule.addItem(DECISION_RULE_NAMES.get(key, key), key)
            self.decision_rule.setItemData(self.decision_rule.count() - 1, text, Qt.ItemDataRole.ToolTipRole)
        self.decision_rule.setToolTip(
            "paper: the verdicts of criteria (5) and (6) as they are (the default). risk-guarded: a GOOD "
            "or BAD stands only if its risk is at most the acceptable risk, else UNDECIDED. The protocol "
            "states the rule."
        )
        self.decision_rule.currentIndexChanged.connect(self._changed)
        # its own number, not 1 − P (issue 24): P sets the bands and the allowed count, this the risk
        self.risk_limit = QComboBox()
        self.risk_limit.setEditable(True)
        self.risk_limit.addItems(list(RISK_LIMIT_PRESETS))
        # typed digits stay as typed: the inline completion turned "0.2" into "0.01" on the way
        self.risk_limit.setCompleter(None)
        self.risk_limit.setInsertPolicy(QComboBox.InsertPolicy.NoInsert)
        self.risk_limit.setToolTip(
            "Acceptable decision risk in (0, 0.5]: the risk-guarded rule keeps a GOOD or BAD only when its "
            "risk is at most this, and a verdict whose risk exceeds it is flagged as uncertain (default 0.05)"
        )
        self.risk_limit.setProperty("tip", self.risk_limit.toolTip())
        self.risk_limit.currentTextChanged.connect(self._changed)
        self.risk = QCheckBox("Compute the decision risk (ν_eff, OC curves)")
        self.risk.setToolTip(
            "The risk of each verdict from the autocorrelation of the differences: reported beside the "
            "verdict, never changing it (unless the risk-guarded rule is chosen)"
        )
        self.risk.toggled.connect(self._changed)
        decision.addRow("Decision rule:", self.decision_rule)
        decision.addRow("Acceptable risk:", self.risk_limit)
        decision.addRow(self.risk)
        decision_box = QGroupBox("Decision rule")
        decision_box.setLayout(decision)

        # Preprocessing
        self.trim = self._line(
            "Seconds dropped at the start of each run (thermal stabilization of the TS); "
            "also set by dragging the trim line on the difference plot",
            "0",
        )
        self.detrend = QComboBox()
        for d in DETRENDS:
            self.detrend.addItem(DETREND_NAMES.get(d, d), d)
        self.detrend.setToolTip("Slow drift of the differences removed before the criteria")
        self.detrend.currentIndexChanged.connect(self._changed)
        self.diagnostics = QCheckBox("Check the assumptions (normality, stationarity)")
        self.diagnostics.setToolTip(
            "Step 9: distribution and stationarity checks, shown as text under the results"
        )
        self.diagnostics.toggled.connect(self._changed)
        pre = QFormLayout()
        trim_row = QHBoxLayout()
        trim_row.addWidget(self.trim, 1)
        trim_row.addWidget(QLabel("s"))
        pre.addRow("Stabilization trim:", trim_row)
        pre.addRow("Drift removal:", self.detrend)
        pre.addRow(self.diagnostics)
        pre_box = QGroupBox("Preprocessing")
        pre_box.setLayout(pre)

        # Excluded intervals of the selected run
        self.excluded_table = QTableWidget(0, 2)
        self.excluded_table.setHorizontalHeaderLabels(["from [s]", "to [s]"])
        self.excluded_table.verticalHeader().setVisible(False)
        self.excluded_table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.excluded_table.setMaximumHeight(110)
        self.excluded_table.setToolTip(
            "Intervals of the selected run left out of the analysis, in seconds from the run's first sample"
        )
        self.excluded_table.itemChanged.connect(self._excluded_edited)
        self.excluded_add = QPushButton("Add")
        self.excluded_add.setToolTip(
            "Add an interval (the time span visible on the difference plot, if zoomed)"
        )
        self.excluded_remove = QPushButton("Remove")
        self.excluded_add.clicked.connect(self._add_interval)
        self.excluded_remove.clicked.connect(self._remove_interval)
        self.excluded_status = QLabel("")
        self.excluded_status.setWordWrap(True)
        ex = QVBoxLayout()
        ex.addWidget(self.excluded_table)
        exb = QHBoxLayout()
        exb.addWidget(self.excluded_add)
        exb.addWidget(self.excluded_remove)
        exb.addStretch(1)
        ex.addLayout(exb)
        ex.addWidget(self.excluded_status)
        self.excluded_box = QGroupBox("Excluded intervals")
        self.excluded_box.setLayout(ex)

        self.status = QLabel("")
        self.status.setWordWrap(True)
        self.status.setFrameShape(QFrame.Shape.StyledPanel)
        self.status.setContentsMargins(4, 2, 4, 2)

        inner = QWidget()
        il = QVBoxLayout(inner)
        il.setContentsMargins(4, 4, 4, 4)
        for w in (norms_box, decision_box, pre_box, self.excluded_box):
            il.addWidget(w)
        il.addStretch(1)
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QFrame.Shape.NoFrame)
        scroll.setWidget(inner)
        prefer_click_focus(inner)
        scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(scroll, 1)
        lay.addWidget(self.status)

        self.field_widgets: dict[str, QWidget] = {
            "sigma_max": self.sigma_max,
            "norms.sigma_max": self.sigma_max,
            "sigma_ref_max": self.sigma_ref_max,
            "norms.sigma_ref_max": self.sigma_ref_max,
            "sigma_ref": self.sigma_ref,
            "m": self.m,
            "p": self.p,
            "ts_model": self.ts_model,
            "rs_model": self.rs_model,
            "units": self.units,
            "trim_start": self.trim,
            "detrend": self.detrend,
            "latitude": self.latitude,
            "decision_rule": self.decision_rule,
            "risk": self.risk,
            "risk_limit": self.risk_limit,
            "imo_a424": self.imo_a424,
        }
        self.set_excluded_run(None, [])
        self._update_unit_labels()

    # programmatic
    def set_settings(self, settings: Settings, latitude: float | None, *, exact: bool = False) -> None:
        """Show a Settings (a project was opened); emits nothing. exact: these very values are in
        force (undo, redo, a preset), not what the fields' ten digits parse back to."""
        self._loading = True
        try:
            n = settings.norms
            self._unit = settings.units
            self.units.setCurrentIndex(max(self.units.findData(settings.units), 0))
            self.sigma_max.setText(f"{n.sigma_max:.10g}")
            self.sigma_ref_max.setText(f"{n.sigma_ref_max:.10g}")
            self.sigma_ref.setText("" if n.sigma_ref is None else f"{n.sigma_ref:.10g}")
            self.secant.setChecked(settings.secant_norms)
            lat = latitude if latitude is not None else settings.latitude
            self.latitude.setText("" if lat is None else f"{lat:.10g}")
            self.m.setText(f"{settings.m:.10g}")
            self.p.setCurrentText(f"{settings.p:.10g}")
            self.ts_model.setCurrentIndex(max(self.ts_model.findData(settings.ts_model), 0))
            self.rs_model.setCurrentIndex(max(self.rs_model.findData(settings.rs_model), 0))
            self.variant_buttons[settings.variant].setChecked(True)
            self.trim.setText(f"{settings.trim_start:.10g}")
            self.detrend.setCurrentIndex(max(self.detrend.findData(settings.detrend), 0))
            self.diagnostics.setChecked(settings.diagnostics)
            self.decision_rule.setCurrentIndex(max(self.decision_rule.findData(settings.decision_rule), 0))
            self.risk.setChecked(settings.risk)
            self.risk_limit.setCurrentText(f"{settings.risk_limit:.10g}")
            self.imo_a424.setChecked(settings.imo_a424)
            self._extra = dict(settings.extra)
        finally:
            self._loading = False
        self._update_unit_labels()
        try:
            self._last_valid = self.build()
            self._show_problem(None)
        except SettingsError as e:
            self._last_valid = settings
            self._show_problem(e)
        if exact:
            self._last_valid = settings

    def settings(self) -> Settings | None:
        """The last valid settings (what the results on screen are computed with)."""
        return self._last_valid

    def set_trim(self, seconds: float) -> None:
        """From dragging the trim line on the difference plot."""
        self.trim.setText(f"{max(float(seconds), 0.0):.6g}")

    def set_latitude(self, latitude: float | None) -> None:
        """From the metadata dialog: the latitude belongs to the trial."""
        self.latitude.setText("" if latitude is None else f"{latitude:.10g}")

    def set_derived(self, result: TrialResult | None) -> None:
        """The dead zone and the bands of the settings in force, as the analysis computed them."""
        if result is None or not result.runs:
            self.dead_zone.setText("Dead zone and bands: shown once a run is analysed.")
            self.effective_label.setText(self._secant_text(None))
            return
        s = result.settings
        r = result.runs[0]
        c5, c6 = r.criterion5, r.criterion6
        u = s.units
        self.dead_zone.setText(
            dead_zone_text(c5.limit_good, c5.limit_bad, s.m, u)
            + f" Bands of (6): L** = ±{with_unit(c6.limit_star_star, u)}, "
            f"L* = ±{with_unit(c6.limit_star, u)}."
        )
        self.effective_label.setText(self._secant_text(s))

    def _secant_text(self, s: Settings | None) -> str:
        s = s or self._last_valid
        if s is None or not s.secant_norms:
            return ""
        e = s.effective()
        return (
            f"Norm used: σ_max = {with_unit(s.norms.sigma_max, s.units)} · sec {num(s.latitude)}° = "
            f"{with_unit(e.sigma_max, s.units)} (factor {num(e.secant)})"
        )

    # building
    def _number(self, field: str, widget: QLineEdit | QComboBox, *, optional: bool = False) -> float | None:
        text = widget.currentText() if isinstance(widget, QComboBox) else widget.text()
        if not text.strip():
            if optional:
                return None
            raise SettingsError(field, "is empty: type a number")
        try:
            return parse_number(text)
        except ValueError:
            raise SettingsError(field, f"must be a number, got {text.strip()!r}") from None

    def build(self) -> Settings:
        """A Settings from the fields; raises SettingsError naming the field."""
        sigma_max = self._number("sigma_max", self.sigma_max)
        sigma_ref_max = self._number("sigma_ref_max", self.sigma_ref_max)
        sigma_ref = self._number("sigma_ref", self.sigma_ref, optional=True)
        try:
            latitude = parse_latitude(self.latitude.text())
        except ValueError as e:
            raise SettingsError("latitude", str(e)) from None
        norms = Norms(sigma_max, sigma_ref_max, sigma_ref)
        variant = next((k for k, b in self.variant_buttons.items() if b.isChecked()), "C")
        trim = self._number("trim_start", self.trim, optional=True) or 0.0
        return Settings(
            norms=norms,
            m=self._number("m", self.m),
            p=self._number("p", self.p),
            ts_model=self.ts_model.currentData(),
            rs_model=self.rs_model.currentData(),
            variant=variant,
            units=self.units.currentData(),
            trim_start=trim,
            detrend=self.detrend.currentData(),
            latitude=latitude,
            secant_norms=self.secant.isChecked(),
            diagnostics=self.diagnostics.isChecked(),
            risk=self.risk.isChecked(),
            decision_rule=self.decision_rule.currentData(),
            risk_limit=self._number("risk_limit", self.risk_limit),
            imo_a424=self.imo_a424.isChecked(),
            # what the panel has no field for travels with the settings, never reset behind the user
            extra=dict(self._extra),
        )

    @Slot()
    def _changed(self) -> None:
        if self._loading:
            return
        try:
            s = self.build()
        except SettingsError as e:
            self._show_problem(e)
            self.settings_invalid.emit(e)
            return
        lat_changed = self._last_valid is None or s.latitude != self._last_valid.latitude
        self._last_valid = s
        self._show_problem(None)
        self.effective_label.setText(self._secant_text(s))
        if lat_changed:
            self.latitude_changed.emit(s.latitude)
        self.settings_changed.emit(s)

    @Slot()
    def _variant_toggled(self, *_: Any) -> None:
        self._changed()

    def _show_problem(self, e: SettingsError | None) -> None:
        self.error = e
        target = self.field_widgets.get(e.field) if e is not None else None
        for w in set(self.field_widgets.values()):
            _mark(w, e.problem if w is target and e is not None else None, w.property("tip") or "")
        if e is None:
            self.status.setText("✓ Settings valid — results follow every change.")
            self.status.setStyleSheet("color: #1b5e20;")
        else:
            label = field_label(e.field)
            self.status.setText(f"✗ {label}: {e.problem}. The results shown are for the last valid settings.")
            self.status.setStyleSheet("color: #c62828; font-weight: bold;")
        if e is None and self.analysis_problem is not None:
            self._show_analysis_problem()

    def set_analysis_problem(self, field: str | None, problem: str | None, short: str = "") -> None:
        """Valid settings the data cannot be analysed with (a trim longer than a run): said at the
        field (trim_start, excluded; the whole reason in its tooltip) and in the status line (the
        short one) until the analysis succeeds again."""
        self.analysis_problem = (field, problem, short or problem) if problem else None
        self._show_problem(self.error)
        if self.analysis_problem is None and self.excluded_error is None:
            self._excluded_problem(None if self._excluded_run is not None else "")
            if self._excluded_run is None:
                self.excluded_status.setText("Select a run to edit its excluded intervals.")

    def _show_analysis_problem(self) -> None:
        assert self.analysis_problem is not None
        field, problem, short = self.analysis_problem
        target = self.field_widgets.get(field or "")
        if target is not None:
            _mark(target, problem, target.property("tip") or "")
        labels = {"trim_start": "Stabilization trim", "excluded": "Excluded intervals"}
        where = labels.get(field or "", "Data")
        if field == "excluded" and self.excluded_error is None:
            self.excluded_status.setText(f"✗ {short}; no result for these intervals.")
            self.excluded_status.setStyleSheet("color: #c62828;")
        self.status.setText(f"✗ {where}: {short}. No result for these settings.")
        self.status.setStyleSheet("color: #c62828; font-weight: bold;")

    @Slot()
    def _units_changed(self) -> None:
        """Convert the typed norms to the new unit, so 0.1° becomes 6′ and not 0.1′."""
        new = self.units.currentData()
        old = self._unit
        self._unit = new
        if not self._loading and new != old:
            self._loading = True
            try:
                for e in (self.sigma_max, self.sigma_ref_max, self.sigma_ref):
                    try:
                        v = parse_number(e.text())
                    except ValueError:
                        continue  # leave an empty or invalid field as typed
                    # the conversion of the CLI's --units and of a project's norms: the same number
                    e.setText(f"{convert_norm(v, old, new):.10g}")
            finally:
                self._loading = False
        self._update_unit_labels()
        self._changed()

    def _update_unit_labels(self) -> None:
        sym = unit_sym(self.units.currentData() or "deg")
        for lab in self.unit_labels:
            lab.setText(sym)

    # excluded intervals
    def set_excluded_run(self, name: str | None, intervals: Sequence[Sequence[float]]) -> None:
        self._excluded_run = name
        self.excluded_box.setTitle(f"Excluded intervals — {name}" if name else "Excluded intervals")
        with QSignalBlocker(self.excluded_table):
            self.excluded_table.setRowCount(len(intervals))
            for i, (a, b) in enumerate(intervals):
                self.excluded_table.setItem(i, 0, QTableWidgetItem(f"{a:.10g}"))
                self.excluded_table.setItem(i, 1, QTableWidgetItem(f"{b:.10g}"))
        enabled = name is not None
        for w in (self.excluded_table, self.excluded_add, self.excluded_remove):
            w.setEnabled(enabled)
        self._excluded_problem(None if enabled else "")
        if not enabled:
            self.excluded_status.setText("Select a run to edit its excluded intervals.")

    def excluded_intervals(self) -> list[tuple[float, float]]:
        """The table's intervals; raises ValueError with the reason when one is not valid."""
        out = []
        for i in range(self.excluded_table.rowCount()):
            cells = [self.excluded_table.item(i, j) for j in (0, 1)]
            texts = [c.text() if c is not None else "" for c in cells]
            try:
                a, b = (parse_number(t) for t in texts)
            except ValueError:
                raise ValueError(
                    f"row {i + 1}: type two numbers of seconds, got {texts[0]!r} and {texts[1]!r}"
                ) from None
            out.append((a, b))
        name = self._excluded_run or "run"
        try:  # the Run's own rule (start < end, finite) decides, so the UI never disagrees with it
            Run(name, np.empty(0), np.empty(0), np.empty(0), excluded=tuple(out))
        except ValueError as e:
            raise ValueError(str(e)) from None
        return out

    @Slot()
    def _excluded_edited(self, *_: Any) -> None:
        if self._excluded_run is None:
            return
        try:
            intervals = self.excluded_intervals()
        except ValueError as e:
            self._excluded_problem(str(e))
            return
        self._excluded_problem(None)
        self.excluded_changed.emit(self._excluded_run, intervals)

    def _excluded_problem(self, problem: str | None) -> None:
        self.excluded_error = problem or None
        _mark(self.excluded_table, problem or None, "")
        if problem:
            self.excluded_status.setText(f"✗ {problem}; the previous intervals stay in force.")
            self.excluded_status.setStyleSheet("color: #c62828;")
        else:
            n = self.excluded_table.rowCount()
            self.excluded_status.setText(f"{n} interval(s) excluded." if n else "No interval excluded.")
            self.excluded_status.setStyleSheet("color: #444;")

    @Slot()
    def _add_interval(self) -> None:
        span = self.view_range_provider() if self.view_range_provider else None
        if span is None:
            start = self._last_valid.trim_start if self._last_valid else 0.0
            span = (start, start + 60.0)
        row = self.excluded_table.rowCount()
        with QSignalBlocker(self.excluded_table):
            self.excluded_table.setRowCount(row + 1)
            self.excluded_table.setItem(row, 0, QTableWidgetItem(f"{span[0]:.6g}"))
            self.excluded_table.setItem(row, 1, QTableWidgetItem(f"{span[1]:.6g}"))
        self._excluded_edited()

    @Slot()
    def _remove_interval(self) -> None:
        rows = sorted({i.row() for i in self.excluded_table.selectedIndexes()}, reverse=True)
        if not rows and self.excluded_table.rowCount():
            rows = [self.excluded_table.rowCount() - 1]
        with QSignalBlocker(self.excluded_table):
            for r in rows:
                self.excluded_table.removeRow(r)
        self._excluded_edited()


# --- results --------------------------------------------------------------------------------------


_TABLE_DATA: dict[int, tuple[Any, Any]] = {}


def table_data(result: TrialResult) -> tuple[Any, list[list[str]], list[str], dict[int, list[Any]]]:
    """What the results table shows of a result: its frame, the cells' text, the column keys and
    the verdict columns' values (which choose the tints). Made once per result (the analysis
    worker makes it, off the GUI thread: pandas takes tens of milliseconds over it), freed with it."""
    import weakref

    from ..analysis.table import frame_keys, table_cells

    hit = _TABLE_DATA.get(id(result))
    if hit is not None and hit[0]() is result:
        return hit[1]
    frame = result.to_frame()
    keys = frame_keys(frame)
    # the values the frame holds in those columns (analysis.table.trial_frame), from the result: the
    # criteria's verdicts of each run (none in the worst row), the verdicts and the trial's; pandas
    # reads its own text columns back ten times slower
    runs = result.runs
    of = {
        "criterion5": [r.criterion5.verdict.value for r in runs] + [None],
        "criterion6": [r.criterion6.verdict.value for r in runs] + [None],
        "verdict": [r.verdict.value for r in runs] + [result.worst.verdict.value],
    }
    verdict_cols = {j: of[k] for j, k in enumerate(keys) if k in ResultsPanel.VERDICT_KEYS}
    data = (frame, table_cells(frame), keys, verdict_cols)
    key = id(result)
    _TABLE_DATA[key] = (weakref.ref(result), data)
    weakref.finalize(result, _TABLE_DATA.pop, key, None)
    return data


class ResultsPanel(QWidget):
    """Per-run table with the worst-case row, the overall verdict and its reason, the diagnostics."""

    save_png_requested = Signal()
    export_csv_requested = Signal()
    export_xlsx_requested = Signal()
    run_activated = Signal(str)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.result: TrialResult | None = None
        self.frame: Any = None  # result.to_frame(), what the table shows and the exports write
        self._diagnostics_first: str | None = None
        self.verdict_label = QLabel("—")
        self.verdict_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.verdict_label.setMinimumWidth(210)
        self.verdict_label.setSizePolicy(QSizePolicy.Policy.Fixed, QSizePolicy.Policy.Preferred)
        f = QFont(self.verdict_label.font())
        f.setPointSizeF(max(f.pointSizeF(), 9) * 2.0)
        f.setBold(True)
        self.verdict_label.setFont(f)
        self.reason_label = QLabel("Add runs to see the verdicts.")
        self.reason_label.setWordWrap(True)
        self.reason_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        rf = QFont(self.reason_label.font())
        rf.setPointSizeF(max(rf.pointSizeF(), 9) * 1.1)
        self.reason_label.setFont(rf)
        # The verdict's risk and the decision rule (issue 11), from analysis.risk.risk_sentence.
        self.risk_label = QLabel("")
        self.risk_label.setWordWrap(True)
        self.risk_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.risk_label.setVisible(False)
        self.stale_label = QLabel("")
        self.stale_label.setWordWrap(True)
        self.stale_label.setStyleSheet(
            "background: #fff3cd; color: #6b4e00; padding: 3px; border-radius: 3px;"
        )
        self.stale_label.setVisible(False)

        st = self.style()
        self.copy_button = QPushButton(
            st.standardIcon(QStyle.StandardPixmap.SP_DialogSaveButton), "Copy table"
        )
        self.copy_button.setIcon(st.standardIcon(QStyle.StandardPixmap.SP_FileDialogContentsView))
        self.copy_button.setToolTip(
            "Copy the results table to the clipboard (tab-separated, for spreadsheets)"
        )
        self.csv_button = QPushButton(
            resource_icon(EXPORT_CSV, self, QStyle.StandardPixmap.SP_FileDialogListView), "Export CSV…"
        )
        self.csv_button.setToolTip("Save the results table as a CSV file (with the norms and settings used)")
        self.xlsx_button = QPushButton(
            resource_icon(EXPORT_EXCEL, self, QStyle.StandardPixmap.SP_FileDialogDetailedView),
            "Export Excel…",
        )
        self.xlsx_button.setToolTip(
            "Save the results table as an Excel workbook (.xlsx; a second sheet holds the norms and settings)"
        )
        self.png_button = QPushButton(st.standardIcon(QStyle.StandardPixmap.SP_DesktopIcon), "Save plot PNG…")
        self.png_button.setToolTip("Save the plot on screen as a PNG picture")
        self.copy_button.clicked.connect(self.copy_table)
        self.csv_button.clicked.connect(self.export_csv_requested)
        self.xlsx_button.clicked.connect(self.export_xlsx_requested)
        self.png_button.clicked.connect(self.save_png_requested)

        self.table = QTableWidget(0, 0)
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setAlternatingRowColors(True)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.table.horizontalHeader().setStretchLastSection(False)
        light_selection(self.table)
        self.table.cellDoubleClicked.connect(self._activated)
        self.diagnostics = QTextBrowser()
        self.diagnostics.setOpenLinks(False)
        self.diagnostics.setPlaceholderText("Diagnostics (normality, stationarity) appear here.")

        head = QHBoxLayout()
        head.addWidget(self.verdict_label)
        # The verdict's sentences scroll in a narrow window rather than be drawn over each other
        # (issue 26, item 5: at 1024 px the head has room for a few wrapped lines only).
        text_box = QWidget()
        text = QVBoxLayout(text_box)
        text.setContentsMargins(0, 0, 0, 0)
        text.addWidget(self.reason_label, 1)
        text.addWidget(self.risk_label)
        text.addWidget(self.stale_label)
        self.head_scroll = QScrollArea()
        self.head_scroll.setWidget(text_box)
        self.head_scroll.setWidgetResizable(True)
        self.head_scroll.setFrameShape(QFrame.Shape.NoFrame)
        self.head_scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.head_scroll.setMinimumHeight(60)
        head.addWidget(self.head_scroll, 1)
        # Two by two: a fourth button in the column would make the head taller than the verdict box.
        btns = QGridLayout()
        for i, b in enumerate((self.copy_button, self.png_button, self.csv_button, self.xlsx_button)):
            btns.addWidget(b, i % 2, i // 2)
        btns.setRowStretch(2, 1)
        head.addLayout(btns)
        # Table above the diagnostics: the table needs the full width for its 15 columns.
        self.split = QSplitter(Qt.Orientation.Vertical)
        self.split.addWidget(self.table)
        self.split.addWidget(self.diagnostics)
        self.split.setStretchFactor(0, 3)
        self.split.setStretchFactor(1, 2)
        self.split.setChildrenCollapsible(False)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.addLayout(head)
        lay.addWidget(self.split, 1)
        self._set_headers("deg")
        self.set_result(None)

    # The columns are the result frame's (heading_gui.analysis.table), headers included.
    @staticmethod
    def headers(unit: str) -> list[str]:
        from ..analysis.table import headers

        return headers(unit)

    TOOLTIPS = (
        "Run name",
        "Samples used (after trim, excluded intervals and non-finite values)",
        "Mean of the differences x = TS − RS",
        "Sample variance of the differences, (4)",
        "Estimated standard deviation of the TS: √(D̃x − σ_ref²)",
        "Samples outside the band (*) ±L* about the center",
        "Samples outside the band (**) ±L** about the center",
        "Samples allowed outside a band: n·(1 − P)",
        "Band factor K* of band (*)",
        "Band factor K** of band (**) (with M·σ_ref,max)",
        "Verdict of the variance criterion (5)",
        "Verdict of the count criterion (6)",
        "Verdict of the run: GOOD if both are GOOD, BAD if either is BAD",
        "Lower limit (7) of the TS total error, as the paper gives it: c − K_TS·σ̂_TS with the "
        "estimates plugged in (not a confidence limit)",
        "Upper limit (7) of the TS total error, as the paper gives it: c + K_TS·σ̂_TS with the "
        "estimates plugged in (not a confidence limit)",
        # the decision risk's columns (analysis.table.RISK_COLUMNS), when the risk is on
        "Effective degrees of freedom of D̃x (Bartlett, from the autocorrelation of the differences)",
        "Probability that the true D_x exceeds the GOOD limit G = σ_max² + M²σ_ref,max² "
        "(the risk of a GOOD verdict)",
        "Probability that the true D_x is within the BAD limit T = σ_max² + σ_ref,max² "
        "(the risk of a BAD verdict)",
        "The verdict's risk: P(D_x > G) for GOOD (consumer's risk), P(D_x ≤ T) for BAD (producer's); "
        "none for UNDECIDED",
        "One-sided upper confidence bound of σ_TS at P",
    )

    VERDICT_KEYS = ("criterion5", "criterion6", "verdict")

    def _set_headers(self, unit: str, heads: list[str] | None = None) -> None:
        heads = heads if heads is not None else self.headers(unit)
        self.table.setColumnCount(len(heads))
        self.table.setHorizontalHeaderLabels(heads)
        for i, tip in enumerate(self.TOOLTIPS[: len(heads)]):
            self.table.horizontalHeaderItem(i).setToolTip(tip)

    def set_result(self, result: TrialResult | None) -> None:
        self.result = result
        if result is None:
            self.table.setRowCount(0)
            self.verdict_label.setText("—")
            self.verdict_label.setStyleSheet(
                "border: 2px solid #999; border-radius: 6px; color: #777; padding: 6px;"
            )
            self.reason_label.setText(
                "No result yet: add runs (drop files onto the window) to see the verdicts."
            )
            self.diagnostics.setHtml("")
            self.risk_label.setVisible(False)
            self.frame = None
            for b in (self.copy_button, self.csv_button, self.xlsx_button):
                b.setEnabled(False)
            return
        for b in (self.copy_button, self.csv_button, self.xlsx_button):
            b.setEnabled(True)
        frame, rows, keys, verdict_cols = table_data(result)
        self.frame = frame
        self._set_headers(result.settings.units, [str(c) for c in frame.columns])
        # Filled with the columns' sizing off, sized once after: ResizeToContents measures every
        # column again at each item set (a tenth of a second for a short table: issue 26, item 8).
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.Fixed)
        self.table.setRowCount(len(rows))
        bold = QFont(self.table.font())
        bold.setBold(True)
        for i, row in enumerate(rows):
            worst = i == len(rows) - 1
            for j, text in enumerate(row):
                it = QTableWidgetItem(text)
                align = Qt.AlignmentFlag.AlignLeft if j == 0 else Qt.AlignmentFlag.AlignRight
                if j in verdict_cols:
                    align = Qt.AlignmentFlag.AlignCenter
                it.setTextAlignment(align | Qt.AlignmentFlag.AlignVCenter)
                value = verdict_cols[j][i] if j in verdict_cols else None
                v = Verdict(value) if isinstance(value, str) else None
                if v is not None:
                    it.setBackground(QColor(VERDICT_TINT[v]))
                    it.setForeground(QColor("#000000"))
                if worst or j == 12:
                    it.setFont(bold)
                if worst:
                    it.setToolTip(self._worst_tip(result, j))
                elif keys[j] in ("sigma_ts", "limit_low", "limit_up") and result.runs[i].sigma_ts == 0.0:
                    # Not a rounding: the limits (7) collapse to the bias. Said where it shows.
                    it.setToolTip(SIGMA_TS_ZERO_TIP)
                    f = QFont(it.font())
                    f.setItalic(True)
                    it.setFont(f)
                self.table.setItem(i, j, it)
        header.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        w = result.worst
        self.verdict_label.setText(badge(w.verdict))
        self.verdict_label.setStyleSheet(
            f"background: {VERDICT_COLOR[w.verdict]}; color: {VERDICT_TEXT[w.verdict]}; border-radius: 6px; "
            "padding: 6px 14px;"
        )
        self.verdict_label.setToolTip(
            f"Overall verdict of the trial: the worst run ({', '.join(w.verdict_runs)})"
        )
        self.reason_label.setText(w.reason)
        self._set_risk_text(result)
        self.diagnostics.setHtml(self.diagnostics_html(result, self._diagnostics_first))
        self._fit_table()

    def showEvent(self, event: Any) -> None:
        super().showEvent(event)
        if self.result is not None:
            self._fit_table()

    def _fit_table(self) -> None:
        """Give the table the height of its rows and the diagnostics the rest (no empty grid)."""
        h = self.table.horizontalHeader().height() + 2 * self.table.frameWidth() + 4
        h += sum(self.table.rowHeight(i) for i in range(self.table.rowCount()))
        if self.table.horizontalScrollBar().isVisible():
            h += self.table.horizontalScrollBar().height()
        total = sum(self.split.sizes()) or self.split.height()
        if total > 0:
            table_h = min(h, max(total - 60, total // 2))
            self.split.setSizes([table_h, max(total - table_h, 60)])

    def _set_risk_text(self, result: TrialResult) -> None:
        from ..analysis.risk import risk_sentence, trial_risk_sentence

        # The same words as the protocol's first page; the long form is one hover away.
        w, s = result.worst, result.settings
        if result.trial_risk is not None:
            # the trial's risk, naming its riskiest run (issue 24: not the largest D̃x's)
            self.risk_label.setText(trial_risk_sentence(result))
        else:
            lead = f"{w.risk_run}: " if w.risk is not None and w.risk_run else ""
            self.risk_label.setText(lead + risk_sentence(w, s))
        self.risk_label.setToolTip(w.risk.sentence if w.risk is not None else "")
        self.risk_label.setVisible(True)

    @staticmethod
    def _worst_tip(result: TrialResult, col: int) -> str:
        w = result.worst
        if col >= 15:
            return (
                f"decision risk of {run_label(str(w.risk_run))}: the run the trial's risk comes from (a "
                "GOOD trial's riskiest run, a BAD trial's surest BAD run); the verdict risk is the "
                f"trial's, the σ_TS upper bound the largest over the runs "
                f"({run_label(str(w.sigma_ts_upper_run))})"
            )
        return {
            3: f"largest D̃x: {run_label(w.variance_run)}",
            4: f"largest σ̂_TS: {run_label(w.sigma_ts_run)}",
            12: f"worst verdict: {', '.join(w.verdict_runs)}",
            13: "lowest lower limit over the runs",
            14: "highest upper limit over the runs",
        }.get(col, "Worst case over the trial's runs")

    def set_stale(self, message: str | None) -> None:
        """A banner saying that what is shown is not for the settings typed (invalid value, failed run)."""
        self.stale_label.setText(message or "")
        self.stale_label.setVisible(bool(message))

    def rows(self) -> list[list[str]]:
        """The table's cells as shown: the result frame's, formatted as on the command line."""
        from ..analysis.table import table_cells

        return [] if self.frame is None else table_cells(self.frame)

    def table_text(self) -> str:
        """The result frame tab-separated, header included, every digit: pastes into a spreadsheet
        as cells (no thousands separators, ASCII minus signs)."""
        from ..analysis.table import tsv_text

        return "" if self.frame is None else tsv_text(self.frame)

    @Slot()
    def copy_table(self) -> None:
        QGuiApplication.clipboard().setText(self.table_text())

    def write_table(self, path: str | Path) -> Path:
        """The result frame as .csv or .xlsx (by the suffix), with the norms and settings used;
        written atomically (temp file + rename)."""
        from ..analysis.table import write_table

        if self.frame is None:
            raise ValueError("no result to export")
        return write_table(self.frame, path)

    @staticmethod
    def diagnostics_html(result: TrialResult, first: str | None = None) -> str:
        """The assumption checks as text; the run shown in the plots comes first."""
        from ..analysis.noise import noise_of

        e = html.escape
        parts: list[str] = []
        if result.warnings:
            parts.append(
                "<p style='color:#8a4b00; margin:0 0 6px 0'><b>Warnings</b><br>"
                + "<br>".join(f"• {e(w)}" for w in result.warnings)
                + "</p>"
            )
        runs = sorted(result.runs, key=lambda r: r.name != first)
        for r in runs:
            head = (
                f"<b>{e(r.name)}</b> <span style='background:{VERDICT_TINT[r.verdict]}'>"
                f"&nbsp;{e(badge(r.verdict))}&nbsp;</span>"
            )
            lines = [f"<i>{e(r.reason)}</i>"]
            d = r.diagnostics
            if d is None:
                lines.append("Assumption checks switched off.")
            else:
                lines.append(e(d.summary))
                for c in d.distributions:
                    if math.isfinite(c.p_value):
                        lines.append(
                            f"&nbsp;&nbsp;• {e(c.name)}: {e(c.reading)} (skewness {num(c.skewness, 2)}, "
                            f"excess kurtosis {num(c.excess_kurtosis, 2)}; "
                            f"{e(c.test)} p = {num(c.p_value, 2)})"
                        )
                    else:
                        lines.append(f"&nbsp;&nbsp;• {e(c.name)}: {e(c.reading)}")
                n_eff = format_dof(d.effective_n)
                lines.append(
                    f"Lag-1 autocorrelation {num(d.lag1_autocorrelation, 3)}, effective sample size ≈ "
                    f"{n_eff} of n = {group(r.n)}."
                )
            pre = r.preprocessing
            lines.append(
                "Preprocessing: "
                + e("; ".join(pre.steps))
                + f" (used {group(pre.n_used)} of {group(pre.n_raw)} samples)."
            )
            if r.pairing is not None:
                lines.append("Pairing: " + e(r.pairing.summary(result.settings.units)) + ".")
            if r.risk_reason:
                lines.append("Decision risk not available: " + e(r.risk_reason) + ".")
            nr = noise_of(r)
            if nr is not None:
                lines.append(
                    f"Noise by time scale (Noise tab): {e(nr.noise_type)}, α = {num(nr.alpha, 2)} at "
                    f"τ ≤ {num(nr.alpha_tau, 3)} s (Allan deviation by allantools)."
                )
            parts.append(f"<p style='margin:0 0 8px 0'>{head}<br>" + "<br>".join(lines) + "</p>")
        return "".join(parts)

    def refresh_notes(self) -> None:
        """The warnings and checks again, after the result gained a late figure (the noise)."""
        if self.result is not None:
            bar = self.diagnostics.verticalScrollBar()
            pos = bar.value()
            self.diagnostics.setHtml(self.diagnostics_html(self.result, self._diagnostics_first))
            bar.setValue(pos)

    def highlight_run(self, name: str | None) -> None:
        """Select the row of the run shown in the plots, so table and plot visibly belong together."""
        if self.result is None:
            return
        names = [r.name for r in self.result.runs]
        with QSignalBlocker(self.table):
            if name in names:
                self.table.selectRow(names.index(name))
            else:
                self.table.clearSelection()
        if name != self._diagnostics_first:
            self._diagnostics_first = name
            bar = self.diagnostics.verticalScrollBar()
            self.diagnostics.setHtml(self.diagnostics_html(self.result, name))
            bar.setValue(0)

    @Slot(int, int)
    def _activated(self, row: int, _col: int) -> None:
        if self.result is not None and row < len(self.result.runs):
            self.run_activated.emit(self.result.runs[row].name)
