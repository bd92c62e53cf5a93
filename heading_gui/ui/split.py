"""Trial → Split into runs…: runs proposed by gaps, by steady course or every N minutes
(analysis.split), drawn on the time line as a preview for the user to accept (replacing the
source's runs or adding to them) or cancel."""

from __future__ import annotations

from typing import Any

from PySide6 import QtWidgets

from ..analysis import split as splitting
from .timeline import TimelineView, Window, added, replaced, source_key, source_sensors


def proposal(source: Any, loaded: Any, method: str, params: dict[str, float]) -> list[Window]:
    """The windows a split proposes, on the TS-RS pairing of the source (its epochs: the gaps of
    either sensor; its RS heading: the course), in seconds from the source's first common sample."""
    t = loaded.run.t + (loaded.t0 - source.origin)
    if method == "gaps":
        return splitting.split_gaps(t, params["gap_s"])
    if method == "every":
        return splitting.split_every(t, params["minutes"] * 60.0)
    if method == "course":
        return splitting.split_course(
            t, loaded.run.rs, params["change_deg"], rate_deg_s=params["rate_deg_s"], min_s=params["min_s"]
        )
    raise ValueError(f"unknown split {method!r}")


def _spin(value: float, lo: float, hi: float, decimals: int, suffix: str) -> QtWidgets.QDoubleSpinBox:
    s = QtWidgets.QDoubleSpinBox()
    s.setRange(lo, hi)
    s.setDecimals(decimals)
    s.setValue(value)
    s.setSuffix(suffix)
    return s


class SplitDialog(QtWidgets.QDialog):
    """Modeless-friendly: ``result_runs`` holds the runs to apply when accepted."""

    def __init__(self, timeline: TimelineView, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Split into runs")
        self.timeline = timeline
        self.windows: list[Window] = []
        self.result_runs: list[Any] | None = None
        self.description = ""
        self.loaded = self._pairing()
        lay = QtWidgets.QVBoxLayout(self)
        form = QtWidgets.QGridLayout()
        self.by_gaps = QtWidgets.QRadioButton("At gaps longer than")
        self.by_course = QtWidgets.QRadioButton("On steady courses: course change of at least")
        self.by_every = QtWidgets.QRadioButton("Every")
        self.by_gaps.setChecked(True)
        self.gap_s = _spin(10.0, 0.01, 1e6, 2, " s")
        self.change_deg = _spin(10.0, 0.1, 180.0, 1, " °")
        self.rate = _spin(splitting.COURSE_RATE_DEG_S, 0.001, 10.0, 3, " °/s")
        self.min_s = _spin(splitting.COURSE_MIN_S / 60.0, 0.1, 1e4, 1, " min")
        self.minutes = _spin(30.0, 0.1, 1e5, 1, " min")
        form.addWidget(self.by_gaps, 0, 0)
        form.addWidget(self.gap_s, 0, 1)
        form.addWidget(self.by_course, 1, 0)
        form.addWidget(self.change_deg, 1, 1)
        form.addWidget(QtWidgets.QLabel("      steady: heading rate below"), 2, 0)
        form.addWidget(self.rate, 2, 1)
        form.addWidget(QtWidgets.QLabel("      for at least"), 3, 0)
        form.addWidget(self.min_s, 3, 1)
        form.addWidget(self.by_every, 4, 0)
        form.addWidget(self.minutes, 4, 1)
        lay.addLayout(form)
        self.summary = QtWidgets.QLabel("")
        self.summary.setWordWrap(True)
        lay.addWidget(self.summary)
        buttons = QtWidgets.QDialogButtonBox()
        self.replace_button = buttons.addButton(
            "Replace the runs", QtWidgets.QDialogButtonBox.ButtonRole.AcceptRole
        )
        self.add_button = buttons.addButton(
            "Add to the runs", QtWidgets.QDialogButtonBox.ButtonRole.AcceptRole
        )
        buttons.addButton(QtWidgets.QDialogButtonBox.StandardButton.Cancel)
        self.replace_button.clicked.connect(lambda: self.finish(replace=True))
        self.add_button.clicked.connect(lambda: self.finish(replace=False))
        buttons.rejected.connect(self.reject)
        lay.addWidget(buttons)
        for w in (self.by_gaps, self.by_course, self.by_every):
            w.toggled.connect(self.update_preview)
        for s in (self.gap_s, self.change_deg, self.rate, self.min_s, self.minutes):
            s.valueChanged.connect(self.update_preview)
        self.finished.connect(lambda *_a: self.timeline.clear_preview())
        self.update_preview()

    def _pairing(self) -> Any:
        from ..trial import pair

        tl = self.timeline
        src = tl.source
        if src is None or tl.project is None:
            return None
        entries = [e for e in tl.project.runs if source_key(e) == tl.key]
        sensors = source_sensors(tl.project, entries)
        ts = next((s for s in sensors if s.role == "TS"), None)
        rs = next((s for s in sensors if s.role == "RS"), None)
        try:
            return pair(src, ts, rs)
        except (ValueError, OSError) as e:  # HeadingImportError is a ValueError
            self._problem = str(e)
            return None

    @property
    def method(self) -> str:
        return "gaps" if self.by_gaps.isChecked() else "course" if self.by_course.isChecked() else "every"

    def params(self) -> dict[str, float]:
        return {
            "gap_s": self.gap_s.value(),
            "change_deg": self.change_deg.value(),
            "rate_deg_s": self.rate.value(),
            "min_s": self.min_s.value() * 60.0,
            "minutes": self.minutes.value(),
        }

    def update_preview(self, *_a: Any) -> None:
        if self.loaded is None:
            self.windows = []
            if self.timeline.loading:
                problem = "The time line is still reading the source: close and try again in a moment."
            else:
                problem = getattr(self, "_problem", "No source to split: add the trial's files first.")
            self.summary.setText(problem)
        else:
            self.windows = proposal(self.timeline.source, self.loaded, self.method, self.params())
            n = len(self.windows)
            total = sum(b - a for a, b in self.windows)
            self.summary.setText(
                f"{n} run{'s' if n != 1 else ''} proposed, {total / 60:.1f} min in all"
                " (orange on the time line)."
                if n
                else "No run found with these values."
            )
        self.timeline.set_preview(self.windows)
        for b in (self.replace_button, self.add_button):
            b.setEnabled(bool(self.windows))

    def finish(self, replace: bool) -> None:
        tl = self.timeline
        if not self.windows or tl.project is None or tl.key is None:
            return
        how = {"gaps": "gaps", "course": "steady course", "every": "time"}[self.method]
        build = replaced if replace else added
        self.result_runs = build(tl.project.runs, tl.key, self.windows, "run")
        self.description = f"Split into {len(self.windows)} runs by {how}"
        self.accept()


__all__ = ["SplitDialog", "proposal"]
