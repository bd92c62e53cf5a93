"""Tools → Plan a trial…: how long a run must be to decide (issue 11, item 4).

The dialog only gathers the inputs and shows what :func:`heading_gui.analysis.risk.plan_trial`
answers, with the operating characteristic of the planned run (criterion (5) in closed form,
``analysis.risk.oc_criterion5`` at the planned ν); the probabilities at ratio_good and ratio_bad
are also given for the full verdict, (5) and (6), by the planner's Monte Carlo. It starts from the
trial's settings and never changes them: what is typed here is for the plan only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from PySide6.QtCore import Qt, QTimer, Slot
from PySide6.QtWidgets import (
    QButtonGroup,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QRadioButton,
    QVBoxLayout,
    QWidget,
)

from ..analysis import Norms, Run, Settings, SettingsError
from ..analysis.units import SYMBOL, convert_norm, format_dof, group_digits
from .dialogs import INVALID_STYLE, parse_number
from .guards import prefer_click_focus
from .panels import P_PRESETS, UNIT_NAMES

DEFAULT_RATE_HZ = 1.0
DEFAULT_TAU_S = 60.0
#: Inputs are re-planned this long after the last keystroke (plan_trial itself takes milliseconds).
REPLAN_MS = 150


def run_rate(run: Run) -> float | None:
    """A run's sample rate: 1 / the median time step (None without two distinct times)."""
    t = np.asarray(run.t, dtype=float)
    dt = np.diff(t[np.isfinite(t)])
    dt = dt[dt > 0]
    return 1.0 / float(np.median(dt)) if dt.size else None


def nu_text(nu: float) -> str:
    return format_dof(nu)


def duration_text(seconds: float) -> str:
    """'45 s', '12.5 min', '3.2 h (1 d 3.2 h)' — as a test engineer books a run."""
    if seconds < 120:
        return f"{seconds:.3g} s"
    if seconds < 7200:
        return f"{seconds / 60:.3g} min"
    h = seconds / 3600
    if h < 48:
        return f"{h:.3g} h"
    return f"{h:.4g} h ({h / 24:.3g} days)"


class PlanDialog(QDialog):
    """Inputs left, result and the planned run's operating characteristic right.

    ``plan`` is the last TrialPlan (None while an input is invalid, ``problem`` then says which),
    ``plan_settings`` the Settings it was made with, ``measured`` the MeasuredCorrelation used
    (None with a correlation time), ``values`` the shown result fields by name (reachable,
    practical, duration, n, nu, p_good, p_bad, reason), ``oc_plot`` the OCPlot."""

    def __init__(
        self,
        settings: Settings | None = None,
        runs: Mapping[str, Run] | None = None,
        selected: str | None = None,
        parent: QWidget | None = None,
        trial_name: str | None = None,
    ) -> None:
        super().__init__(parent)
        # the trial it was opened for, by name: the window closes it when another trial opens
        self.setWindowTitle(f"Plan a trial — {trial_name}" if trial_name else "Plan a trial")
        self.setObjectName("plan_dialog")
        self._trial_settings = settings
        self._runs: dict[str, Run] = dict(runs or {})
        self._measured_cache: dict[str, Any] = {}
        self.plan: Any = None
        self.plan_settings: Settings | None = None
        self.measured: Any = None
        self._unit = "deg"
        self._loading = True

        s = settings or Settings(norms=Norms(sigma_max=0.1, sigma_ref_max=0.08))
        e = s.effective()
        self.units = QComboBox()
        for u, label in UNIT_NAMES.items():
            self.units.addItem(label, u)
        self.units.setToolTip("Unit of the norms typed here (changing it converts them)")
        self.sigma_max = self._line(f"{e.sigma_max:.10g}", "σ_max: the TS norm (as the criteria use it)")
        self.sigma_ref_max = self._line(f"{e.sigma_ref_max:.10g}", "σ_ref,max: the RS norm")
        sr = s.norms.sigma_ref
        self.sigma_ref = self._line(
            "" if sr is None else f"{sr:.10g}", "Known σ_ref of the RS (empty: σ_ref,max)", "= σ_ref,max"
        )
        self.m = self._line(f"{s.m:.10g}", "Dead-zone coefficient M of criterion (5)")
        self.p = QComboBox()
        self.p.setEditable(True)
        self.p.addItems(list(P_PRESETS))
        self.p.setCurrentText(f"{s.p:.10g}")
        self.p.setToolTip("Confidence probability P in (0, 1)")
        self.p.currentTextChanged.connect(self._schedule)
        rate = run_rate(self._runs[selected]) if selected in self._runs else None
        self.rate = self._line(
            f"{rate:.10g}" if rate else f"{DEFAULT_RATE_HZ:g}", "Sample rate of the planned run, in Hz"
        )
        self.unit_labels = [QLabel() for _ in range(3)]

        # correlation: a time constant, or a loaded run's measured autocorrelation
        self.use_tau = QRadioButton("correlation time τ:")
        self.use_run = QRadioButton("from the run:")
        group = QButtonGroup(self)
        group.addButton(self.use_tau)
        group.addButton(self.use_run)
        self.tau = self._line(
            f"{DEFAULT_TAU_S:g}", "AR(1) errors: ρ = exp(−Δt/τ) between samples Δt apart; 0 for white noise"
        )
        self.run_combo = QComboBox()
        for name in self._runs:
            self.run_combo.addItem(name)
        self.run_combo.setToolTip(
            "Measure the autocorrelation of this run's differences (prepared with the trial's settings)"
        )
        if selected in self._runs:
            self.run_combo.setCurrentText(selected)
        has_runs = bool(self._runs)
        self.use_run.setEnabled(has_runs)
        self.run_combo.setEnabled(has_runs)
        (self.use_run if selected in self._runs else self.use_tau).setChecked(True)
        self.use_tau.toggled.connect(self._schedule)
        self.run_combo.currentTextChanged.connect(self._schedule)

        self.ratio_good = self._line("0.8", "A TS at ratio_good·σ_max must be judged GOOD ...")
        self.ratio_bad = self._line("1.2", "... and one at ratio_bad·σ_max BAD ...")
        self.risk = self._line("0.05", "... each with probability at least 1 − risk (0 < risk < 0.5)")

        norms = QGridLayout()
        norms.addWidget(QLabel("Units:"), 0, 0)
        norms.addWidget(self.units, 0, 1, 1, 2)
        for i, (label, w) in enumerate(
            (
                ("σ_max:", self.sigma_max),
                ("σ_ref,max:", self.sigma_ref_max),
                ("known σ_ref:", self.sigma_ref),
            ),
            start=1,
        ):
            norms.addWidget(QLabel(label), i, 0)
            norms.addWidget(w, i, 1)
            norms.addWidget(self.unit_labels[i - 1], i, 2)
        norms.addWidget(QLabel("M:"), 4, 0)
        norms.addWidget(self.m, 4, 1)
        norms.addWidget(QLabel("P:"), 5, 0)
        norms.addWidget(self.p, 5, 1)
        norms.addWidget(QLabel("sample rate:"), 6, 0)
        norms.addWidget(self.rate, 6, 1)
        norms.addWidget(QLabel("Hz"), 6, 2)
        box_norms = QGroupBox("Norms and method")
        box_norms.setLayout(norms)

        corr = QGridLayout()
        corr.addWidget(self.use_tau, 0, 0)
        corr.addWidget(self.tau, 0, 1)
        corr.addWidget(QLabel("s"), 0, 2)
        corr.addWidget(self.use_run, 1, 0)
        corr.addWidget(self.run_combo, 1, 1, 1, 2)
        box_corr = QGroupBox("Correlation of the errors")
        box_corr.setLayout(corr)

        aims = QFormLayout()
        aims.addRow("ratio_good (σ_TS/σ_max judged GOOD):", self.ratio_good)
        aims.addRow("ratio_bad (σ_TS/σ_max judged BAD):", self.ratio_bad)
        aims.addRow("risk (of missing either):", self.risk)
        box_aims = QGroupBox("What the run must decide")
        box_aims.setLayout(aims)

        self.problem = QLabel("")
        self.problem.setWordWrap(True)
        self.problem.setStyleSheet("color: #c62828")
        self.note = QLabel(
            "For this plan only: the trial's settings are not changed."
            + (f" σ_max includes sec φ = {e.secant:.4g} of the trial's latitude." if e.secant != 1 else "")
        )
        self.note.setWordWrap(True)
        self.note.setStyleSheet("color: #555")

        left = QVBoxLayout()
        for w in (box_norms, box_corr, box_aims, self.problem, self.note):
            left.addWidget(w)
        left.addStretch(1)

        # the result
        self.headline = QLabel("")
        self.headline.setWordWrap(True)
        hf = self.headline.font()
        hf.setPointSizeF(max(hf.pointSizeF(), 9) * 1.3)
        hf.setBold(True)
        self.headline.setFont(hf)
        self.value_labels: dict[str, QLabel] = {}
        values = QFormLayout()
        for key, label in (
            ("reachable", "reachable:"),
            ("practical", "practical (≤ 24 h):"),
            ("duration", "shortest run:"),
            ("n", "samples n:"),
            ("nu", "ν_eff of D̃x:"),
            ("p_good", "P(GOOD) at ratio_good, (5)+(6):"),
            ("p_bad", "P(BAD) at ratio_bad, (5)+(6):"),
        ):
            lab = QLabel("")
            lab.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
            self.value_labels[key] = lab
            values.addRow(label, lab)
        self.reason = QLabel("")
        self.reason.setWordWrap(True)
        self.reason.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        from .plots import OCPlot  # pyqtgraph: only when the dialog opens

        self.oc_plot = OCPlot()
        self.oc_plot.setMinimumSize(560, 330)
        right = QVBoxLayout()
        right.addWidget(self.headline)
        right.addLayout(values)
        right.addWidget(self.reason)
        right.addWidget(self.oc_plot, 1)
        right.addStretch(0)

        body = QHBoxLayout()
        body.addLayout(left, 0)
        body.addLayout(right, 1)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.reject)
        lay = QVBoxLayout(self)
        lay.addLayout(body, 1)
        lay.addWidget(buttons)

        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(REPLAN_MS)
        self._timer.timeout.connect(self.replan)
        self.units.setCurrentIndex(max(self.units.findData(s.units), 0))
        self._unit = s.units
        self.units.currentIndexChanged.connect(self._units_changed)
        self._update_unit_labels()
        prefer_click_focus(self)  # the wheel never changes a field the user is not in
        self.resize(1180, 640)
        self._loading = False
        self.replan()

    def offer_runs(self, runs: Mapping[str, Run]) -> None:
        """The trial's runs as they are now (imported after the planner opened, renamed, removed):
        the run list follows them; a run's measured correlation is measured again when chosen."""
        runs = dict(runs)
        if list(runs) == list(self._runs) and all(runs[k] is self._runs[k] for k in runs):
            return
        current = self.run_combo.currentText()
        self._runs = runs
        self._measured_cache.clear()
        self._loading = True
        try:
            self.run_combo.clear()
            for name in runs:
                self.run_combo.addItem(name)
            if current in runs:
                self.run_combo.setCurrentText(current)
            has = bool(runs)
            self.use_run.setEnabled(has)
            self.run_combo.setEnabled(has)
            if not has:
                self.use_tau.setChecked(True)
        finally:
            self._loading = False
        self._schedule()

    def _line(self, text: str, tip: str, placeholder: str = "") -> QLineEdit:
        e = QLineEdit(text)
        e.setToolTip(tip)
        e.setPlaceholderText(placeholder)
        e.setMinimumWidth(110)
        e.textChanged.connect(self._schedule)
        return e

    @Slot()
    def _schedule(self, *_: Any) -> None:
        if not self._loading:
            self._timer.start()

    @Slot()
    def _units_changed(self) -> None:
        """Convert the typed norms to the new unit (0.1° becomes 6′, not 0.1′)."""
        new = self.units.currentData()
        old, self._unit = self._unit, new
        self._loading = True
        try:
            for e in (self.sigma_max, self.sigma_ref_max, self.sigma_ref):
                try:
                    e.setText(f"{convert_norm(parse_number(e.text()), old, new):.10g}")
                except ValueError:
                    continue  # an empty or invalid field stays as typed
        finally:
            self._loading = False
        self._update_unit_labels()
        self._schedule()

    def _update_unit_labels(self) -> None:
        for lab in self.unit_labels:
            lab.setText(SYMBOL[self._unit])

    # --- planning ------------------------------------------------------------------------------

    def _number(self, name: str, w: QLineEdit | QComboBox, optional: bool = False) -> float | None:
        text = w.currentText() if isinstance(w, QComboBox) else w.text()
        if optional and not text.strip():
            return None
        try:
            v = parse_number(text)
        except ValueError:
            raise ValueError(f"{name}: not a number ({text.strip()!r})") from None
        if not math.isfinite(v):
            raise ValueError(f"{name}: must be a finite number")
        return v

    def inputs(self) -> tuple[Settings, dict[str, Any]]:
        """The plan's Settings and plan_trial's keyword arguments, from the fields (ValueError or
        SettingsError naming the field)."""
        base = self._trial_settings
        settings = Settings(
            Norms(
                self._number("σ_max", self.sigma_max),  # type: ignore[arg-type]
                self._number("σ_ref,max", self.sigma_ref_max),  # type: ignore[arg-type]
                self._number("known σ_ref", self.sigma_ref, optional=True),
            ),
            m=self._number("M", self.m),  # type: ignore[arg-type]
            p=self._number("P", self.p),  # type: ignore[arg-type]
            units=self._unit,
            ts_model=base.ts_model if base else "normal",
            rs_model=base.rs_model if base else "normal",
            diagnostics=False,
            risk=False,
        )
        kw: dict[str, Any] = {
            "rate_hz": self._number("sample rate", self.rate),
            "ratio_good": self._number("ratio_good", self.ratio_good),
            "ratio_bad": self._number("ratio_bad", self.ratio_bad),
            "risk": self._number("risk", self.risk),
        }
        if self.use_run.isChecked() and self.run_combo.currentText() in self._runs:
            kw["measured"] = self._measure(self.run_combo.currentText())
        else:
            kw["correlation_time_s"] = self._number("correlation time τ", self.tau)
        return settings, kw

    def _measure(self, name: str) -> Any:
        """The run's autocorrelation, measured once per run (prepared with the trial's settings:
        its trim, drift removal and excluded intervals)."""
        from ..analysis.risk import measure_correlation

        if name not in self._measured_cache:
            settings = self._trial_settings or Settings(norms=Norms(sigma_max=0.1, sigma_ref_max=0.08))
            self._measured_cache[name] = measure_correlation(self._runs[name], settings)
        return self._measured_cache[name]

    @Slot()
    def replan(self) -> None:
        """Plan with the fields as they are now (the timer calls it after each edit)."""
        from ..analysis.risk import plan_trial

        self._timer.stop()
        try:
            settings, kw = self.inputs()
            rate = kw.pop("rate_hz")
            plan = plan_trial(settings, rate, **kw)
        except (ValueError, SettingsError) as e:
            self._show_problem(str(e))
            return
        self.plan, self.plan_settings, self.measured = plan, settings, kw.get("measured")
        self._show_problem(None)
        self._show(plan, settings)

    def _show_problem(self, text: str | None) -> None:
        self.problem.setText(f"✗ {text}" if text else "")
        for w in (self.sigma_max, self.sigma_ref_max, self.sigma_ref, self.m, self.rate, self.tau):
            w.setStyleSheet("")
        if text:
            self.plan = None
            self.headline.setText("Cannot plan with these inputs")
            self.headline.setStyleSheet("color: #c62828")
            for lab in self.value_labels.values():
                lab.setText("—")
            self.reason.setText(text)
            field = text.split(":", 1)[0].strip()
            target = {
                "σ_max": self.sigma_max,
                "sigma_max": self.sigma_max,
                "σ_ref,max": self.sigma_ref_max,
                "sigma_ref_max": self.sigma_ref_max,
                "known σ_ref": self.sigma_ref,
                "sigma_ref": self.sigma_ref,
                "M": self.m,
                "m": self.m,
                "sample rate": self.rate,
                "correlation time τ": self.tau,
            }.get(field)
            if target is not None:
                target.setStyleSheet(INVALID_STYLE)

    def _show(self, plan: Any, settings: Settings) -> None:
        v = self.value_labels
        v["reachable"].setText("yes" if plan.reachable else "no")
        from ..analysis.risk import percent

        if plan.reachable:
            what = (
                f"A run of at least {duration_text(plan.duration_s)} ({group_digits(plan.n)} samples at "
                f"{plan.rate_hz:g} Hz) decides"
            )
            target = 1 - plan.risk
            short = [
                f"P({w}) {percent(p)}"
                for w, p, se in (
                    ("GOOD", plan.p_good_at_ratio_good, plan.mc_se_good),
                    ("BAD", plan.p_bad_at_ratio_bad, plan.mc_se_bad),
                )
                if p + 2 * se < target
            ]
            if short and plan.practical:
                # the length is criterion (5)'s: (6) may take the full verdict below what was asked
                self.headline.setText(f"{what} by criterion (5); with (6): {', '.join(short)}")
                self.headline.setStyleSheet("color: #B04A00")
            elif plan.practical:
                self.headline.setText(what)
                self.headline.setStyleSheet("color: #006b4f")
            else:
                # reachable, but no bench holds its conditions that long: the reason says what shortens it
                self.headline.setText(what + ", but that is impractical")
                self.headline.setStyleSheet("color: #B04A00")
            v["practical"].setText("yes" if plan.practical else "no: longer than 24 h")
            seconds = f" = {group_digits(round(plan.duration_s))} s" if plan.duration_s >= 120 else ""
            v["duration"].setText(duration_text(plan.duration_s) + seconds)
            v["n"].setText(group_digits(plan.n))
            v["nu"].setText(nu_text(plan.nu))
            asked = f"asked: ≥ {percent(1 - plan.risk)}"
            # the full verdict by Monte Carlo (± its SE); criterion (5) alone set the length
            v["p_good"].setText(
                f"{percent(plan.p_good_at_ratio_good)} ± {percent(plan.mc_se_good)} (criterion (5) alone: "
                f"{percent(plan.p_good_criterion5)}; {asked})"
            )
            v["p_bad"].setText(
                f"{percent(plan.p_bad_at_ratio_bad)} ± {percent(plan.mc_se_bad)} (criterion (5) alone: "
                f"{percent(plan.p_bad_criterion5)}; {asked})"
            )
        else:
            self.headline.setText("No run length can decide this")
            self.headline.setStyleSheet("color: #c62828")
            for key in ("practical", "duration", "n", "nu", "p_good", "p_bad"):
                v[key].setText("—")
        self.reason.setText(plan.reason)
        self._draw(plan, settings)

    @property
    def values(self) -> dict[str, str]:
        out = {k: lab.text() for k, lab in self.value_labels.items()}
        out["reason"] = self.reason.text()
        return out

    def _draw(self, plan: Any, settings: Settings) -> None:
        from ..analysis.risk import oc_criterion5, percent
        from .plots import FINE_RATIOS, OCMark

        # No planned run, no curve: the reason says why (an empty plot would only puzzle).
        self.oc_plot.setVisible(plan.reachable)
        if not plan.reachable:
            self.oc_plot.show_empty("No planned run")
            return
        marks = [
            OCMark(
                plan.ratio_good,
                f"ratio_good {plan.ratio_good:g}",
                f"ratio_good {plan.ratio_good:g}: P(GOOD) = {percent(plan.p_good_criterion5)} (5), "
                f"{percent(plan.p_good_at_ratio_good)} (5)+(6)",
                "#006b4f",
                "dash",
                0.5,
            ),
            OCMark(
                plan.ratio_bad,
                f"ratio_bad {plan.ratio_bad:g}",
                f"ratio_bad {plan.ratio_bad:g}: P(BAD) = {percent(plan.p_bad_criterion5)} (5), "
                f"{percent(plan.p_bad_at_ratio_bad)} (5)+(6)",
                "#B04A00",
                "dash",
                0.5,
            ),
        ]
        self.oc_plot.set_curves(
            plan.sigma_ratio,
            oc_criterion5(plan.nu, settings, FINE_RATIOS, plan.bias_factor or 1.0),
            None,
            criterion5_ratios=FINE_RATIOS,
            nu=plan.nu,
            marks=marks,
            # short: the title's width adds to the legend's, and a too wide plot is cut off
            title=f"The planned run (ν_eff = {nu_text(plan.nu)})",
            text="Operating characteristic of the planned run: the verdict of criterion (5) for a TS whose "
            "true σ_TS is the ratio on the axis times σ_max.",
        )


def open_plan_dialog(
    parent: QWidget | None,
    settings: Settings | None,
    runs: Mapping[str, Run] | None = None,
    selected: str | None = None,
    trial_name: str | None = None,
) -> PlanDialog:
    """Show the planner (not modal: the trial stays usable beside it); returns the dialog."""
    dlg = PlanDialog(settings, runs, selected, parent, trial_name)
    dlg.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
    dlg.show()
    return dlg
