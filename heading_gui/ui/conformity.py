"""The Conformity section (issue 27): IMO A.424(XI) 4.1.2–4.1.3 of the sensor on screen, docked
beside the results, and the ten reading instants of the selected run marked on the Differences
plot. The numbers are analysis.imo's, as the JSON and the protocol give them."""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QAbstractItemView,
    QHeaderView,
    QLabel,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from ..analysis.imo import MAX_LATITUDE, ImoConformity, summary
from ..analysis.units import format_number, unit_label, with_unit

HEADERS = ("Run", "Settle point error", "RMS", "Limits", "Pass")
GREEN, RED, GREY = "#1b5e20", "#c62828", "#555"
OFF_TEXT = (
    "IMO A.424(XI) conformity is off. Switch it on under Norms and settings (it needs the trial's "
    "latitude φ and runs of 3 h after the stabilization trim)."
)


def _v(x: float | None, unit: str) -> str:
    return with_unit(format_number(x, 4), unit)


def limits_text(c: ImoConformity) -> str:
    u = c.unit
    if abs(c.latitude_deg) > MAX_LATITUDE:
        return f"No limits at φ = {c.latitude_deg:g}°: 4.1.2 holds up to ±{MAX_LATITUDE:g}°."
    return (
        f"Limits at φ = {c.latitude_deg:g}° (sec φ = {format_number(c.sec_latitude, 5)}), in "
        f"{unit_label(u)}: |settle point error| ≤ {_v(c.limit_settle_point_error, u)} "
        f"(0.75°·sec φ), RMS < {_v(c.limit_rms, u)} (0.25°·sec φ), repeatability ≤ "
        f"{_v(c.limit_repeatability, u)} (0.25°·sec φ)."
    )


def repeatability_text(c: ImoConformity) -> str:
    rep = c.repeatability
    if rep is None:
        n = len(c.applicable)
        return f"Repeatability (4.1.3): not assessed, it needs two applicable run-ups ({n} here)."
    mark = "✓ pass" if rep.passed else "✗ FAIL"
    return (
        f"Repeatability (4.1.3) over {len(rep.runs)} run-ups ({', '.join(rep.runs)}): range of the settle "
        f"point errors {_v(rep.range, c.unit)}, limit {_v(c.limit_repeatability, c.unit)}: {mark}"
    )


def caveat_text(c: ImoConformity, sigma_ref: float) -> str:
    return (
        f"The readings are TS − RS: they include the reference sensor's own error (σ_ref = "
        f"{_v(sigma_ref, c.unit)}), so the RMS is conservative (it overstates the gyrocompass's)."
    )


class ConformityPanel(QWidget):
    """The table (run, settle point error, RMS, limits, pass), the repeatability line, the result."""

    run_activated = Signal(str)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.conformity: ImoConformity | None = None
        self.result_label = QLabel(OFF_TEXT)
        self.result_label.setWordWrap(True)
        self.result_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        f = self.result_label.font()
        f.setBold(True)
        self.result_label.setFont(f)
        self.limits_label = QLabel("")
        self.limits_label.setWordWrap(True)
        self.table = QTableWidget(0, len(HEADERS))
        self.table.setHorizontalHeaderLabels(list(HEADERS))
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.cellDoubleClicked.connect(self._activated)
        self.table.setToolTip(
            "Each run is one run-up: ten readings of x = TS − RS, 20 min apart from the first sample after "
            "the trim (marked on the Differences plot). Double-click a row to show the run."
        )
        self.repeatability_label = QLabel("")
        self.repeatability_label.setWordWrap(True)
        self.caveat_label = QLabel("")
        self.caveat_label.setWordWrap(True)
        self.caveat_label.setStyleSheet(f"color: {GREY};")
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.addWidget(self.result_label)
        lay.addWidget(self.limits_label)
        lay.addWidget(self.table, 1)
        lay.addWidget(self.repeatability_label)
        lay.addWidget(self.caveat_label)
        self.set_result(None)

    def set_result(self, result: Any) -> None:
        """A TrialResult (the sensor on screen), or None."""
        c = getattr(result, "imo_a424", None) if result is not None else None
        self.conformity = c
        self.table.clearSpans()
        self.table.setRowCount(0)
        if c is None:
            self.result_label.setText(OFF_TEXT)
            self.result_label.setStyleSheet(f"color: {GREY};")
            for w in (self.limits_label, self.repeatability_label, self.caveat_label):
                w.setText("")
            self.table.setVisible(False)
            return
        self.table.setVisible(True)
        u = c.unit
        sym = unit_label(u)
        heads = [HEADERS[0], *(f"{h} [{sym}]" for h in HEADERS[1:4]), HEADERS[4]]
        self.table.setHorizontalHeaderLabels(heads)
        limits = f"±{format_number(c.limit_settle_point_error, 4)} / < {format_number(c.limit_rms, 4)}"
        for r in c.runs:
            i = self.table.rowCount()
            self.table.insertRow(i)
            self.table.setItem(i, 0, QTableWidgetItem(r.name))
            if not r.applicable:
                item = QTableWidgetItem(f"not applicable: {r.reason}")
                item.setForeground(QColor(GREY))
                item.setToolTip(item.text())
                self.table.setItem(i, 1, item)
                self.table.setSpan(i, 1, 1, len(HEADERS) - 1)
                continue
            cells = [
                (format_number(r.settle_point_error, 4), r.settle_point_error_pass),
                (format_number(r.rms, 4), r.rms_pass),
                (limits, None),
                ("✓ pass" if r.passed else "✗ FAIL", r.passed),
            ]
            for j, (text, ok) in enumerate(cells, start=1):
                item = QTableWidgetItem(text)
                align = Qt.AlignmentFlag.AlignRight if j < 4 else Qt.AlignmentFlag.AlignLeft
                item.setTextAlignment(align | Qt.AlignmentFlag.AlignVCenter)
                if ok is False:
                    item.setForeground(QColor(RED))
                elif j == 4:
                    item.setForeground(QColor(GREEN))
                self.table.setItem(i, j, item)
            times = ", ".join(f"{t:.0f}" for t in r.reading_times_s)
            self.table.item(i, 0).setToolTip(f"Readings at {times} s from the run's first sample")
        passed = c.passed
        self.result_label.setText(summary(c))
        self.result_label.setStyleSheet(f"color: {GREY if passed is None else GREEN if passed else RED};")
        self.limits_label.setText(limits_text(c))
        self.repeatability_label.setText(repeatability_text(c))
        self.repeatability_label.setStyleSheet(
            f"color: {RED};" if c.repeatability is not None and not c.repeatability.passed else ""
        )
        sigma_ref = result.settings.effective().sigma_ref
        self.caveat_label.setText(caveat_text(c, sigma_ref))

    def rows(self) -> list[list[str]]:
        """The table's cells as shown (tests, copying)."""
        out = []
        for i in range(self.table.rowCount()):
            row = []
            for j in range(self.table.columnCount()):
                item = self.table.item(i, j)
                row.append(item.text() if item is not None else "")
            out.append(row)
        return out

    def _activated(self, row: int, _col: int) -> None:
        item = self.table.item(row, 0)
        if item is not None:
            self.run_activated.emit(item.text())


def mark_readings(plot: Any, run_result: Any, trial: Any) -> int:
    """Mark the ten reading instants of the run on the Differences plot (at its plotted x); no
    marks when the conformity is off or the run not applicable. Returns the marks drawn."""
    if plot is None or not hasattr(plot, "plot_item"):
        return 0
    import pyqtgraph as pg

    from .plots_common import brush, pen

    marks = getattr(plot, "imo_marks", None)
    if marks is None:
        marks = pg.ScatterPlotItem(
            size=12, symbol="d", pen=pen("#000000", 1.2), brush=brush("#cc79a7", 230)
        )  # no name: the plot's legend would list it by itself, shown or not
        marks.setZValue(21)
        marks.setToolTip("IMO A.424(XI) reading instants: t₀ + k·20 min, k = 0…9")
        plot.plot_item.addItem(marks)
        plot.imo_marks = marks
        plot.imo_in_legend = False
    c = getattr(trial, "imo_a424", None) if trial is not None else None
    imo_run = c.run(run_result.name) if c is not None and run_result is not None else None
    series = getattr(run_result, "series", None)
    if imo_run is None or not imo_run.applicable or series is None or not imo_run.indices:
        marks.setData(x=[], y=[])
        if plot.imo_in_legend:
            plot.legend.removeItem(marks)
            plot.imo_in_legend = False
        return 0
    idx = list(imo_run.indices)
    marks.setData(x=series.t[idx], y=series.x[idx])
    if not plot.imo_in_legend and hasattr(plot, "legend"):
        plot.legend.addItem(marks, "IMO A.424 readings (10 × 20 min)")
        plot.imo_in_legend = True
    return len(idx)


def install_conformity(window: Any) -> None:
    """The Conformity dock, tabbed with the results; its row double-click selects the run."""
    window.conformity_panel = ConformityPanel()
    window.conformity_dock = window._dock(
        "Conformity", "conformity_dock", window.conformity_panel, Qt.DockWidgetArea.BottomDockWidgetArea
    )
    window.tabifyDockWidget(window.results_dock, window.conformity_dock)
    window.results_dock.raise_()
    window.conformity_panel.run_activated.connect(window.runs_panel.select)


__all__ = ["ConformityPanel", "install_conformity", "mark_readings"]
