"""The trial's time line: every sensor's heading of one source against time from the first common
sample, the runs as shaded regions, the gaps as breaks in the lines.

Runs are edited here (drag on empty space with Shift, or in "New run" mode, to create one; drag a
region or its edges to adjust it; double-click to rename, right-click to rename or delete) but
never changed here: every edit is a new list of ``RunEntry`` handed to the window's one entry
point (``runs_requested``), so that the window re-imports, re-analyses (and can wrap each change
in an undo command).

A run of a trial with several sensors under test is one entry per TS on the same window; the time
line draws such a group as one region and edits the group as a whole.
"""

from __future__ import annotations

import contextlib
import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtWidgets

from ..analysis.method import run_label
from ..analysis.units import unwrap_deg
from ..io.model import HeadingImportError
from ..io.project import Project, RunEntry, SensorEntry
from .plots_common import OKABE_ITO, TimeAxisItem, add_legend, brush, pen

Window = tuple[float, float]

#: A step longer than this many median sample periods (and than GAP_MIN_S) is drawn as a gap.
GAP_PERIODS = 5.0
GAP_MIN_S = 2.0
_COLOURS = ("blue", "vermillion", "bluish_green", "orange", "reddish_purple", "sky_blue")


# ---------------------------------------------------------------------------------------------
# what is drawn (no widgets)


def source_key(e: RunEntry) -> tuple[str, ...]:
    """Entries with the same files (and hashes) are runs of one source."""
    return (*e.files, "|", *e.sha256)


def source_sensors(project: Project, entries: Sequence[RunEntry], loaded: Any = None) -> list[SensorEntry]:
    """The sensors whose first common sample is the origin of the source's windows: the trial's,
    else (a classic trial) the TS and RS its first run was paired on."""
    if project.sensors:
        return list(project.sensors)
    src = (loaded.run.source or {}) if loaded is not None else {}
    opts = entries[0].options if entries else {}
    ts, rs = opts.get("ts") or src.get("sensor"), opts.get("rs") or src.get("reference")
    return [SensorEntry(str(ts), "TS"), SensorEntry(str(rs), "RS")] if ts and rs else []


def heading_curve(
    t: np.ndarray, heading: np.ndarray, ref: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The unwrapped heading with a NaN at every gap (a step beyond GAP_PERIODS sample periods),
    shifted by whole turns to start within 180° of ``ref`` (so that several sensors overlay)."""
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        return t, np.asarray(heading, dtype=np.float64)
    u = unwrap_deg(np.asarray(heading, dtype=np.float64))
    if ref is not None:
        u = u - 360.0 * np.round((u[0] - ref) / 360.0)
    if t.size < 2:
        return t, u
    dt = np.diff(t)
    gap = max(GAP_PERIODS * float(np.median(dt)), GAP_MIN_S)
    idx = np.flatnonzero(dt > gap) + 1
    if idx.size == 0:
        return t, u
    # the NaN sits at the time of the sample after the gap: t stays sorted (clipToView bisects it)
    return np.insert(t, idx, t[idx]), np.insert(u, idx, np.nan)


@dataclass
class RunGroup:
    """The entries of one source on one window (one per TS in a trial with several)."""

    window: Window
    entries: list[RunEntry]

    @property
    def label(self) -> str:
        return " · ".join(e.name for e in self.entries)


def run_groups(entries: Sequence[RunEntry], key: tuple[str, ...], span: Window) -> list[RunGroup]:
    """The source's runs grouped by window, in time order (a run without a window: the whole span)."""
    out: dict[Window, RunGroup] = {}
    for e in entries:
        if source_key(e) != key:
            continue
        w = tuple(e.window) if e.window is not None else span
        out.setdefault(w, RunGroup(w, [])).entries.append(e)  # type: ignore[arg-type]
    return sorted(out.values(), key=lambda g: g.window)


def with_window(runs: Sequence[RunEntry], group: Sequence[RunEntry], window: Window) -> list[RunEntry]:
    """The trial's runs with the group's entries moved to ``window`` (copies; the others kept)."""
    ids = {id(e) for e in group}
    out = []
    for e in runs:
        if id(e) in ids:
            e = copy.deepcopy(e)
            e.window = (float(min(window)), float(max(window)))
        out.append(e)
    return out


def without(runs: Sequence[RunEntry], group: Sequence[RunEntry]) -> list[RunEntry]:
    ids = {id(e) for e in group}
    return [e for e in runs if id(e) not in ids]


def unique_name(base: str, taken: set[str]) -> str:
    name, i = base, 2
    while name in taken:
        name = f"{base} ({i})"
        i += 1
    return name


def group_names(base: str, group: Sequence[RunEntry], taken: set[str]) -> list[str]:
    """One name per entry: the base for one, ``SENSOR base`` per TS for several."""
    if len(group) == 1:
        return [unique_name(base, taken)]
    out = []
    for e in group:
        out.append(unique_name(f"{e.sensor or e.name} {base}", taken))
        taken = taken | {out[-1]}
    return out


def renamed(runs: Sequence[RunEntry], group: Sequence[RunEntry], base: str) -> list[RunEntry]:
    ids = {id(e) for e in group}
    taken = {e.name for e in runs if id(e) not in ids}
    names = iter(group_names(base, group, taken))
    out = []
    for e in runs:
        if id(e) in ids:
            e = copy.deepcopy(e)
            e.name = next(names)
        out.append(e)
    return out


def templates(runs: Sequence[RunEntry], key: tuple[str, ...]) -> list[RunEntry]:
    """One entry of the source per sensor judged in it: what a new run copies (files, options)."""
    seen: dict[str | None, RunEntry] = {}
    for e in runs:
        if source_key(e) == key and e.sensor not in seen:
            seen[e.sensor] = e
    return list(seen.values())


def new_runs(
    tmpl: Sequence[RunEntry], windows: Sequence[Window], base: str, taken: set[str]
) -> list[RunEntry]:
    """One run (one entry per template, i.e. per TS) on each window, named base 1, base 2…
    (just ``base`` for one window)."""
    out: list[RunEntry] = []
    taken = set(taken)
    for k, w in enumerate(windows, start=1):
        label = f"{base} {k}" if len(windows) > 1 else base
        for t, name in zip(tmpl, group_names(label, tmpl, taken), strict=True):
            e = copy.deepcopy(t)
            e.name, e.window = name, (float(min(w)), float(max(w)))
            e.include, e.left_out_reason, e.excluded = True, "", []
            out.append(e)
            taken.add(name)
    return out


def added(
    runs: Sequence[RunEntry], key: tuple[str, ...], windows: Sequence[Window], base: str
) -> list[RunEntry]:
    """The trial's runs plus one run (one entry per TS) on each window."""
    return [*runs, *new_runs(templates(runs, key), windows, base, {e.name for e in runs})]


def replaced(
    runs: Sequence[RunEntry], key: tuple[str, ...], windows: Sequence[Window], base: str
) -> list[RunEntry]:
    """The source's runs replaced by one run (per TS) on each window; other sources' runs kept."""
    others = [e for e in runs if source_key(e) != key]
    return [*others, *new_runs(templates(runs, key), windows, base, {e.name for e in others})]


# ---------------------------------------------------------------------------------------------
# widgets


class _RunDrag:
    """Drag with Shift (or in "New run" mode) draws a new run; otherwise the view pans as ever
    (installed over the view box's own drag handler)."""

    def __init__(self, owner: TimelineView, view_box: pg.ViewBox) -> None:
        self.owner, self.view_box = owner, view_box
        self.pan = view_box.mouseDragEvent
        self._start: float | None = None
        view_box.mouseDragEvent = self  # type: ignore[method-assign]

    def __call__(self, ev: Any, axis: Any = None) -> None:
        if not (self.owner.creating(ev) or self._start is not None):
            self.pan(ev, axis)
            return
        ev.accept()
        x = float(self.view_box.mapSceneToView(ev.scenePos()).x())
        if ev.isStart():
            self._start = float(self.view_box.mapSceneToView(ev.buttonDownScenePos()).x())
        if self._start is None:
            return
        self.owner.draft.setRegion((self._start, x))
        self.owner.draft.setVisible(True)
        if ev.isFinish():
            a, self._start = self._start, None
            self.owner.draft.setVisible(False)
            self.owner.create_run((a, x))


class RunRegion(pg.LinearRegionItem):
    """A run's window; right-click or double-click asks the time line for its menu."""

    def __init__(self, group: RunGroup, view: TimelineView) -> None:
        super().__init__(
            group.window,
            movable=True,
            brush=brush(OKABE_ITO["sky_blue"], 50),
            pen=pen(OKABE_ITO["blue"], 1),
            hoverBrush=brush(OKABE_ITO["sky_blue"], 90),
        )
        self.group, self.view = group, view
        self.setZValue(-10)
        self.label = pg.InfLineLabel(
            self.lines[0],
            group.label,
            position=0.96,
            anchors=[(0, 0), (0, 0)],
            color="#1a3d66",
            fill=pg.mkBrush(255, 255, 255, 200),  # readable where a curve runs under the name
        )
        self.sigRegionChangeFinished.connect(lambda *_a: view.region_moved(self))

    def mouseDragEvent(self, ev: Any) -> None:
        if self.view.creating(ev):
            ev.ignore()  # Shift+drag (or "New run") draws a new run, over a run too (a part of it)
            return
        super().mouseDragEvent(ev)

    def mouseClickEvent(self, ev: Any) -> None:
        if ev.button() == QtCore.Qt.MouseButton.RightButton and not self.moving:
            ev.accept()
            self.view.region_menu(self, ev.screenPos().toPoint())
        elif ev.button() == QtCore.Qt.MouseButton.LeftButton and ev.double():
            ev.accept()
            self.view.rename_region(self)
        else:
            super().mouseClickEvent(ev)


class TimelineView(QtWidgets.QWidget):
    """The time line of one source of the trial (a combo chooses the source when there are several).

    ``runs_requested(list[RunEntry], str)``: the trial's runs as the user edited them, with what
    was done ("Move run HEHDT 1"): the window applies it through one method.
    """

    runs_requested = QtCore.Signal(object, str)
    split_requested = QtCore.Signal()

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.project: Project | None = None
        self.sources: dict[tuple[str, ...], Any] = {}  # source key -> trial.SourceData (or an error text)
        self.key: tuple[str, ...] | None = None
        self.span: Window = (0.0, 0.0)
        self.regions: list[RunRegion] = []
        self.preview_regions: list[pg.LinearRegionItem] = []
        self.curves: list[pg.PlotDataItem] = []
        self.ask_text: Callable[[str, str], str | None] = self._ask_text
        # The sources are imported in a worker (a day's log takes a while): the GUI never waits.
        from .workers import TaskRunner

        self.tasks = TaskRunner(self)
        self.tasks.done.connect(self._on_loaded)
        self.tasks.failed.connect(
            lambda job, exc, _tb: self._on_loaded(job, f"the source cannot be shown: {exc}")
        )
        self._jobs: dict[int, tuple[int, tuple[str, ...]]] = {}  # job -> (generation, source key)
        # source key -> the sensors drawn: those its load found (a run's automatic TS/RS choice is
        # in its import, not in the trial's options)
        self._sensors: dict[tuple[str, ...], list[SensorEntry]] = {}
        self._generation = 0
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        bar = QtWidgets.QHBoxLayout()
        self.source_combo = QtWidgets.QComboBox()
        self.source_combo.currentIndexChanged.connect(self._on_source_chosen)
        self.new_button = QtWidgets.QPushButton("New run")
        self.new_button.setCheckable(True)
        self.new_button.setToolTip("Drag on the time line to create a run (or drag with Shift held)")
        self.split_button = QtWidgets.QPushButton("Split into runs…")
        self.split_button.clicked.connect(self.split_requested)
        self.hint = QtWidgets.QLabel(
            "Shift+drag: new run · drag a run or its edges: adjust · double-click: rename · right-click: menu"
        )
        self.hint.setStyleSheet("color: #555")
        self.source_label = QtWidgets.QLabel("Source:")
        bar.addWidget(self.source_label)
        bar.addWidget(self.source_combo, 1)
        bar.addWidget(self.new_button)
        bar.addWidget(self.split_button)
        bar.addWidget(self.hint, 2)
        lay.addLayout(bar)
        # the Headings plot's time format (h:mm:ss), from the records' first common sample
        self.time_axis = TimeAxisItem("bottom", origin="the first common sample")
        self.plot = pg.PlotWidget(background="w", axisItems={"bottom": self.time_axis})
        self.plot_item = self.plot.getPlotItem()
        self.view_box = self.plot_item.getViewBox()
        self._drag = _RunDrag(self, self.view_box)
        self.plot_item.showGrid(x=True, y=True, alpha=0.25)
        self.plot_item.setLabel("left", "heading, unwrapped [°]")
        self.plot_item.setLabel("bottom", self.time_axis.label_text())
        # under the time axis: a long run fills the view, and a legend inside it hid the curves
        self.legend = add_legend(self.plot_item, below=True, colCount=6)
        self.draft = pg.LinearRegionItem((0, 0), movable=False, brush=brush(OKABE_ITO["orange"], 70))
        self.draft.setVisible(False)
        self.plot_item.addItem(self.draft, ignoreBounds=True)
        self.message = pg.TextItem("", color="#555", anchor=(0.5, 0.5))
        lay.addWidget(self.plot, 1)

    @property
    def new_run_mode(self) -> bool:
        return self.new_button.isChecked()

    def creating(self, ev: Any) -> bool:
        """A left-button drag with Shift held, or in "New run" mode, draws a new run."""
        shift = bool(ev.modifiers() & QtCore.Qt.KeyboardModifier.ShiftModifier)
        return ev.button() == QtCore.Qt.MouseButton.LeftButton and (self.new_run_mode or shift)

    # --- data ------------------------------------------------------------------------------

    def set_project(
        self, project: Project | None, loaded: dict[int, Any] | None = None, *, importing: bool = False
    ) -> None:
        """Show the project's runs (the sources are imported once per set of files). ``importing``:
        the window is importing runs; a source none of whose runs is imported yet waits for them
        (it is drawn from their import) rather than reading its files beside them."""
        self.project = project
        loaded = loaded or {}
        keys: list[tuple[str, ...]] = []
        for e in project.runs if project is not None else []:
            k = source_key(e)
            if k not in keys:
                keys.append(k)
        for k in list(self.sources):
            if k not in keys:
                del self.sources[k]
        pending = {k for _g, k in self._jobs.values()}
        for k in keys:
            if k not in self.sources and k not in pending and project is not None:
                entries = [e for e in project.runs if source_key(e) == k]
                have = next((loaded[id(e)] for e in entries if id(e) in loaded), None)
                if have is None and importing:
                    continue
                self._start_load(project, entries, have, k)
        self.source_combo.blockSignals(True)
        self.source_combo.clear()
        for k in keys:
            e = next(e for e in project.runs if source_key(e) == k)  # type: ignore[union-attr]
            self.source_combo.addItem(e.source or ", ".join(f.split("/")[-1] for f in e.files), k)
        if self.key in keys:
            self.source_combo.setCurrentIndex(keys.index(self.key))
        self.key = self.source_combo.currentData()
        self.source_combo.blockSignals(False)
        self.source_combo.setVisible(len(keys) > 1)
        self.source_label.setVisible(len(keys) > 1)
        self.redraw()

    def forget_sources(self) -> None:
        """Another trial: its files are read again; a load still running for the last is dropped."""
        self._generation += 1
        self.sources.clear()
        self._jobs.clear()
        self._sensors.clear()

    @property
    def loading(self) -> bool:
        return bool(self._jobs)

    def _start_load(
        self, project: Project, entries: list[RunEntry], loaded: Any, key: tuple[str, ...]
    ) -> None:
        from ..trial import load_source

        sensors = source_sensors(project, entries, loaded)
        self._sensors[key] = sensors
        first = copy.deepcopy(entries[0])
        paths = [project.resolve(f) for f in first.files]
        # the run was just imported from these files (their hashes are the source's key): its
        # channels are drawn, rather than a second read of a 12 h file beside the analysis
        imported = getattr(loaded, "imported", None)
        if imported is not None and list(imported.hashes) != list(first.sha256):
            imported = None  # not the bytes the trial names: read the files

        def work(_progress: Any) -> Any:
            try:
                if imported is not None:
                    with contextlib.suppress(HeadingImportError):  # a sensor it lacks: read them all
                        return load_source(
                            paths, sensors, name=first.source, imported=imported, **first.options
                        )
                return load_source(paths, sensors, name=first.source, **first.options)
            except (HeadingImportError, OSError, ValueError) as e:
                return f"the source cannot be shown: {e}"

        job, _ = self.tasks.submit(work)
        self._jobs[job] = (self._generation, key)

    def _on_loaded(self, job: int, source: Any) -> None:
        generation, key = self._jobs.pop(job, (None, None))
        if generation != self._generation or key is None:
            return
        self.sources[key] = source
        if key == self.key:
            self.redraw()

    @property
    def source(self) -> Any:
        src = self.sources.get(self.key) if self.key is not None else None
        return None if isinstance(src, str) else src

    def _on_source_chosen(self, _index: int) -> None:
        self.key = self.source_combo.currentData()
        self.redraw()

    def redraw(self) -> None:
        pi = self.plot_item
        for item in (*self.curves, *self.regions):
            pi.removeItem(item)
        self.legend.clear()
        self.curves, self.regions = [], []
        self.clear_preview()
        src = self.sources.get(self.key) if self.key is not None else None
        if self.project is None or src is None or isinstance(src, str):
            if isinstance(src, str):
                title = src
            elif self.key is not None:
                title = "Reading the source…"
            else:
                title = "No runs in the trial"
            pi.setTitle(title, size="10pt")
            return
        entries = [e for e in self.project.runs if source_key(e) == self.key]
        sensors = source_sensors(self.project, entries) or self._sensors.get(self.key, [])
        ref: float | None = None
        lo, hi = np.inf, -np.inf
        t_end = 0.0
        for i, s in enumerate(sensors):
            try:
                ch = src.imported.channel(s.column)
            except HeadingImportError:  # a channel the source does not hold is just not drawn
                continue
            t, y = heading_curve(ch.t - src.origin, ch.heading, ref)
            finite = y[np.isfinite(y)]
            if finite.size == 0:
                continue
            ref = float(finite[0]) if ref is None else ref
            lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
            t_end = max(t_end, float(t[-1]))
            colour = OKABE_ITO[_COLOURS[i % len(_COLOURS)]]
            curve = pg.PlotDataItem(t, y, pen=pen(colour, 1), connect="finite", name=f"{s.name} ({s.role})")
            pi.addItem(curve)  # (clipping asks the view box: set once in it)
            curve.setDownsampling(auto=True, method="peak")
            curve.setClipToView(True)
            self.curves.append(curve)
        self.span = (0.0, t_end)
        for g in run_groups(self.project.runs, self.key, self.span):
            reg = RunRegion(g, self)
            pi.addItem(reg, ignoreBounds=True)
            self.regions.append(reg)
        n = len(self.regions)
        pi.setTitle(f"{n} run{'s' if n != 1 else ''} on the time line", size="10pt")
        if np.isfinite(lo):
            margin = max(0.05 * (hi - lo), 0.5)
            # the time axis ends at the data (no padding), the headings keep a margin
            pi.setXRange(min(0.0, self.span[0]), t_end, padding=0.0)
            pi.setYRange(lo - margin, hi + margin, padding=0.01)

    def y_range(self) -> tuple[float, float]:
        return tuple(self.plot_item.viewRange()[1])  # type: ignore[return-value]

    # --- preview of a split -----------------------------------------------------------------

    def set_preview(self, windows: Sequence[Window]) -> None:
        self.clear_preview()
        for a, b in windows:
            reg = pg.LinearRegionItem(
                (a, b),
                movable=False,
                brush=brush(OKABE_ITO["orange"], 60),
                pen=pg.mkPen(OKABE_ITO["vermillion"], width=1, style=QtCore.Qt.PenStyle.DashLine),
            )
            reg.setZValue(-5)
            pg.InfLineLabel(
                reg.lines[0],
                str(len(self.preview_regions) + 1),
                position=0.04,
                anchors=[(0, 1), (0, 1)],
                color="#8a3b00",
            )
            self.plot_item.addItem(reg, ignoreBounds=True)
            self.preview_regions.append(reg)

    def clear_preview(self) -> None:
        for reg in self.preview_regions:
            self.plot_item.removeItem(reg)
        self.preview_regions = []

    # --- edits (each one new list of runs for the window) -----------------------------------

    def _request(self, runs: list[RunEntry], what: str) -> None:
        self.runs_requested.emit(runs, what)

    def create_run(self, window: Window) -> None:
        a, b = sorted(float(v) for v in window)
        if self.project is None or self.key is None or b - a <= 0:
            return
        base = unique_name(f"run {len(self.regions) + 1}", {e.name for e in self.project.runs})
        runs = added(self.project.runs, self.key, [(a, b)], base)
        self.new_button.setChecked(False)
        self._request(runs, f"New {run_label(base)} [{a:.1f}, {b:.1f}) s")  # never "run run 3"

    def region_moved(self, reg: RunRegion) -> None:
        if self.project is None:
            return
        a, b = (float(v) for v in reg.getRegion())
        if (a, b) == tuple(reg.group.window) or b <= a:
            return
        runs = with_window(self.project.runs, reg.group.entries, (a, b))
        self._request(runs, f"Move {run_label(reg.group.label)} to [{a:.1f}, {b:.1f}) s")

    def rename_region(self, reg: RunRegion) -> None:
        if self.project is None:
            return
        current = reg.group.entries[0].name if len(reg.group.entries) == 1 else ""
        text = self.ask_text("Rename the run", current)
        if text and text.strip():
            self._request(
                renamed(self.project.runs, reg.group.entries, text.strip()),
                f"Rename {run_label(reg.group.label)}",
            )

    def delete_region(self, reg: RunRegion) -> None:
        if self.project is None:
            return
        self._request(without(self.project.runs, reg.group.entries), f"Delete {run_label(reg.group.label)}")

    def region_menu(self, reg: RunRegion, where: QtCore.QPoint) -> None:
        menu = QtWidgets.QMenu(self)
        menu.addAction("Rename…", lambda: self.rename_region(reg))
        menu.addAction("Delete", lambda: self.delete_region(reg))
        menu.popup(where)

    def _ask_text(self, title: str, current: str) -> str | None:
        text, ok = QtWidgets.QInputDialog.getText(self, title, "Name:", text=current)
        return text if ok else None


__all__ = [
    "RunGroup",
    "RunRegion",
    "TimelineView",
    "added",
    "heading_curve",
    "new_runs",
    "renamed",
    "replaced",
    "run_groups",
    "source_key",
    "with_window",
    "without",
]
