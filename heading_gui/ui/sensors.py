"""Several sensors under test in the window (issue 12): each TS judged on its own
(trial.analyze_sensors), a selector in the results area to show one sensor's verdict, worst case
and table, and with three or more sensors the N-cornered hat (trial.project_hat) with a one-click
"use this estimate as known σ_ref".

The analysis runs in the window's analysis worker (``analyzer`` replaces its function); the
widgets only display the ``trial.TrialAnalysis`` it returns.
"""

from __future__ import annotations

import copy
import datetime as _dt
import threading
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from PySide6 import QtCore, QtWidgets

from ..analysis.method import fmt
from ..analysis.units import SYMBOL, minus_signs, plural, with_unit
from ..io.model import HeadingImportError
from ..io.project import Project

#: The origin of a known σ_ref taken from the hat, as the protocol prints it.
HAT_ORIGIN = "the N-cornered hat of {date} ({sensor}: σ = {sigma}, {n})"


def needs_sensors(project: Project) -> bool:
    """The trial is analysed per sensor: two or more TS, or three or more sensors (the hat)."""
    sensors = list(project.sensors or [])
    return sum(s.role == "TS" for s in sensors) > 1 or len(sensors) >= 3


def analyzer(project: Project) -> Callable[[Sequence[Any], Any], Any]:
    """The worker's analysis for this project: ``analysis.analyze_trial`` for a classic trial,
    else each TS's runs against its own norm (and the hat), as a ``trial.TrialAnalysis``.

    The project is copied now (the worker never sees the window's live objects change); the hat,
    which reads the sources again, is kept while its inputs (runs' windows, p, units) stay."""
    from ..analysis import analyze_trial

    if not needs_sensors(project):
        return analyze_trial
    snapshot = copy.deepcopy(project)
    sensor_of = {e.name: e.sensor for e in snapshot.runs}
    cache: dict[Any, Any] = {}
    lock = threading.Lock()

    def analyze(runs: Sequence[Any], settings: Any) -> Any:
        from ..trial import analyze_sensors, group_by_sensor, project_hat, with_hat

        named = [
            replace(r, source={**(r.source or {}), "sensor_name": sensor_of.get(r.name)})
            if sensor_of.get(r.name)
            else r
            for r in runs
        ]
        analysis = analyze_sensors(group_by_sensor(named, snapshot.sensors), settings)
        if len(snapshot.sensors) >= 3:
            eff = settings.effective()
            key = (settings.p, settings.units, eff.sigma_ref_max, tuple(sorted(sensor_of.items())))
            with lock:
                hat = cache.get(key)
            if hat is None:
                snapshot.settings = settings
                try:
                    hat = project_hat(snapshot, settings)
                except (HeadingImportError, ValueError, OSError) as e:  # ProjectError, HatError too
                    # the verdicts do not depend on the hat: they stand, the hat's problem is said
                    hat = f"N-cornered hat not computed: {e}"
                with lock:
                    cache[key] = hat
            if isinstance(hat, str):
                analysis = replace(analysis, warnings=(*analysis.warnings, hat))
            elif hat is not None:
                analysis = with_hat(analysis, hat)
        return analysis

    return analyze


def is_analysis(result: Any) -> bool:
    return result is not None and hasattr(result, "sensors") and hasattr(result, "hat")


class SensorBar(QtWidgets.QWidget):
    """Above the results: which sensor under test is shown, and the N-cornered hat."""

    sensor_changed = QtCore.Signal(str)
    use_sigma_ref = QtCore.Signal(float, str)  # σ in the settings' unit, where it came from

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.analysis: Any = None
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        row = QtWidgets.QHBoxLayout()
        self.label = QtWidgets.QLabel("Sensor under test:")
        self.combo = QtWidgets.QComboBox()
        self.combo.setSizeAdjustPolicy(QtWidgets.QComboBox.SizeAdjustPolicy.AdjustToContents)
        self.combo.currentIndexChanged.connect(self._on_chosen)
        self.verdicts = QtWidgets.QLabel("")
        self.hat_button = QtWidgets.QToolButton()
        self.hat_button.setText("N-cornered hat ▸")
        self.hat_button.setCheckable(True)
        self.hat_button.toggled.connect(self._show_hat)
        row.addWidget(self.label)
        row.addWidget(self.combo)
        row.addWidget(self.verdicts, 1)
        row.addWidget(self.hat_button)
        lay.addLayout(row)
        self.hat_box = QtWidgets.QWidget()
        hl = QtWidgets.QHBoxLayout(self.hat_box)  # side by side: the results table keeps its height
        hl.setContentsMargins(0, 0, 0, 0)
        self.hat_table = QtWidgets.QTableWidget(0, 5)
        self.hat_table.setHorizontalHeaderLabels(["Sensor", "role", "σ̂", "CI of σ", "raw variance"])
        self.hat_table.verticalHeader().setVisible(False)
        self.hat_table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.hat_table.horizontalHeader().setSectionResizeMode(
            QtWidgets.QHeaderView.ResizeMode.ResizeToContents
        )
        self.hat_warnings = QtWidgets.QPlainTextEdit()  # scrolls: the hat's warnings can be long
        self.hat_warnings.setReadOnly(True)
        self.use_button = QtWidgets.QPushButton("Use this estimate as known σ_ref")
        self.use_button.setToolTip("Sets the RS's known σ_ref (Norms and settings) to the hat's estimate")
        self.use_button.clicked.connect(self._on_use)
        self.hat_table.setSizeAdjustPolicy(QtWidgets.QAbstractScrollArea.SizeAdjustPolicy.AdjustToContents)
        self.hat_table.setVerticalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.hat_table.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        hl.addWidget(self.hat_table)
        side = QtWidgets.QVBoxLayout()
        side.addWidget(self.hat_warnings, 1)
        side.addWidget(self.use_button, 0, QtCore.Qt.AlignmentFlag.AlignRight)
        hl.addLayout(side, 1)
        lay.addWidget(self.hat_box)
        # what the hat cannot know, always in sight (the box beside the table scrolls)
        self.hat_limits = QtWidgets.QLabel("")
        self.hat_limits.setWordWrap(True)
        self.hat_limits.setTextFormat(QtCore.Qt.TextFormat.PlainText)
        lay.addWidget(self.hat_limits)
        self.hat_box.setVisible(False)
        self.hat_limits.setVisible(False)
        self.setVisible(False)

    def _show_hat(self, on: bool) -> None:
        self.hat_box.setVisible(on)
        self.hat_limits.setVisible(on and bool(self.hat_limits.text()))
        self.hat_button.setText("N-cornered hat ▾" if on else "N-cornered hat ▸")

    @property
    def current(self) -> str | None:
        return self.combo.currentData()

    def set_analysis(self, analysis: Any, roles: dict[str, str] | None = None) -> None:
        self.analysis = analysis
        self.roles = roles or {}
        if analysis is None:
            # nothing of the last trial stays behind, hidden: its sensors and its hat are gone
            with QtCore.QSignalBlocker(self.combo):
                self.combo.clear()
            self.verdicts.setText("")
            self.hat_table.setRowCount(0)
            self.hat_warnings.clear()
            self.hat_button.setChecked(False)
            self.setVisible(False)
            return
        keep = self.current
        names = [s.sensor.name for s in analysis.sensors]
        with QtCore.QSignalBlocker(self.combo):
            self.combo.clear()
            for s in analysis.sensors:
                self.combo.addItem(f"{s.sensor.name} — {s.result.verdict.label}", s.sensor.name)
            self.combo.setCurrentIndex(names.index(keep) if keep in names else 0)
        several = len(names) > 1
        self.label.setVisible(several)
        self.combo.setVisible(several)
        self.verdicts.setText(
            f"Each sensor is judged on its own; overall {analysis.verdict.label}" if several else ""
        )
        self._fill_hat(analysis.hat)
        self.setVisible(several or analysis.hat is not None)

    def sensor_result(self, name: str | None = None) -> Any:
        """The chosen sensor's TrialResult."""
        if self.analysis is None:
            return None
        name = name or self.current
        for s in self.analysis.sensors:
            if s.sensor.name == name:
                return s.result
        return self.analysis.sensors[0].result

    def _on_chosen(self, _i: int) -> None:
        if self.current is not None:
            self.sensor_changed.emit(self.current)

    def _fill_hat(self, hat: Any) -> None:
        self.hat_button.setVisible(hat is not None)
        if hat is None:
            self.hat_box.setVisible(False)
            self.hat_limits.setVisible(False)
            return
        u = hat.unit  # a unit key ("deg"): printed as its symbol, °, never "deg"
        rejected = bool(getattr(hat, "independence_rejected", False))
        self.hat_table.setRowCount(len(hat.sensors))
        for i, s in enumerate(hat.sensors):
            state = s.state if s.negative else ""
            cells = [
                s.name,
                self.roles.get(s.name, ""),
                _q(s.sigma, u),
                "withheld (independence rejected)"
                if s.ci is None
                else f"[{minus_signs(fmt(s.ci[0]))}, {_q(s.ci[1], u)}]",
                f"{_q(s.raw_variance, u, 2)} ({minus_signs(f'{s.z:.1f}')} SE)"
                + (f"  {'⚠ ' if s.negative_significant else ''}{state}" if state else ""),
            ]
            for j, text in enumerate(cells):
                self.hat_table.setItem(i, j, QtWidgets.QTableWidgetItem(text))
        self.hat_table.resizeColumnsToContents()
        self.hat_table.resizeRowsToContents()
        t = self.hat_table
        height = t.horizontalHeader().sizeHint().height() + t.verticalHeader().length() + 2 * t.frameWidth()
        t.setFixedHeight(height)
        self.hat_warnings.setFixedHeight(max(height - self.use_button.sizeHint().height() - 4, 40))
        text = f"{hat.method}, P = {hat.p:g}, {plural(hat.n, 'common epoch')}."
        if getattr(hat, "interval_method", ""):
            text += f" Intervals: {hat.interval_method}."
        if hat.warnings:
            text += "\n" + "\n".join(f"⚠ {w}" for w in hat.warnings)
        limits = getattr(hat, "limitations", ())
        if limits:
            text += "\nWhat the hat cannot know:\n" + "\n".join(f"• {t}" for t in limits)
        self.hat_warnings.setPlainText(text)
        short = []
        if rejected:
            short.append(
                "⚠ Independence of the errors is rejected: every σ̂ is biased, so no intervals and no "
                "known σ_ref."
            )
        if limits:
            short.append(
                "Correlation that leaves every estimate positive cannot be detected from the hat alone: "
                "the intervals assume independent errors."
            )
        self.hat_limits.setText("\n".join(short))
        self.hat_limits.setVisible(self.hat_box.isVisible() and bool(short))
        rs = self.reference()
        why = ""
        if rejected:
            why = "Independence of the errors is rejected: every σ̂ of the hat is biased, no known σ_ref"
        elif rs is not None and not rs.sigma > 0:
            why = "The RS's estimate is zero (consistent with zero): no σ̂ to take as known σ_ref"
        self.use_button.setEnabled(rs is not None and not why)
        self.use_button.setToolTip(
            why
            or "Sets the RS's known σ_ref (Norms and settings) to the hat's estimate; the protocol says so"
        )
        if rejected:
            # withheld, not merely greyed out: a biased σ̂ on a button invites its use
            self.use_button.setText("No known σ_ref from the hat: independence rejected")
        elif why:
            self.use_button.setText(f"No known σ_ref from the hat: σ̂ of {rs.name} is 0")
        elif rs is not None:
            self.use_button.setText(f"Use σ̂ of {rs.name} = {_q(rs.sigma, u)} as known σ_ref")

    def reference(self) -> Any:
        hat = self.analysis.hat if self.analysis is not None else None
        if hat is None:
            return None
        name = next((n for n, r in self.roles.items() if r == "RS"), None)
        return next((s for s in hat.sensors if s.name == name), None)

    def origin_text(self) -> str:
        hat, rs = self.analysis.hat, self.reference()
        return HAT_ORIGIN.format(
            date=_dt.date.today().isoformat(),
            sensor=rs.name,
            sigma=_q(rs.sigma, hat.unit),
            n=plural(hat.n, "common epoch"),
        )

    def _on_use(self) -> None:
        rs = self.reference()
        if rs is not None and self.use_button.isEnabled():
            self.use_sigma_ref.emit(float(rs.sigma), self.origin_text())


def install(window: Any) -> SensorBar:
    """Put the bar above the results panel in the results dock."""
    bar = SensorBar()
    box = QtWidgets.QWidget()
    lay = QtWidgets.QVBoxLayout(box)
    lay.setContentsMargins(0, 0, 0, 0)
    lay.addWidget(bar)
    lay.addWidget(window.results_panel, 1)
    window.results_dock.setWidget(box)
    return bar


__all__ = ["SensorBar", "analyzer", "install", "is_analysis", "needs_sensors"]


def _q(v: float, unit: str, power: int = 1) -> str:
    """A value of the hat for people: fmt's digits, the minus sign, the unit's symbol (°, °²)."""
    text = minus_signs(fmt(v))
    return with_unit(text, unit, power) if unit in SYMBOL else f"{text} {unit}"
