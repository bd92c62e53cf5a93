"""The main window: runs, settings and results docked around the plots.

The window holds the trial (an ``io.project.Project``), the imported runs and the last
``TrialResult``. Imports and analyses run in workers; every change of a setting, an excluded
interval or the run list re-analyses at once (debounced), and the last valid result stays on
screen while a value is invalid. File → Export protocol PDF… and Print… print that result, the one on
screen (report.protocol does the layout; the window only asks for the protocol's fields).

Nothing leaves the verdict unannounced: a run whose input cannot be used (changed, missing,
unreadable) stays in the trial, marked, and the protocol is refused until the user re-links it
(Locate input file…) or leaves it out with a reason, which the protocol then prints on page 1.

Two windows on one trial: the window holds a lock beside the project file (a second window is told
and may open it read-only or anyway), remembers the file's identity (mtime, size, SHA-256) when it
opens or saves it and asks before overwriting a file changed on disk since; each window autosaves
into a recovery file of its own, at most AUTOSAVE_MAX_DELAY_MS after the first unsaved change.
"""

from __future__ import annotations

import copy
import os
import re
import shutil
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from PySide6.QtCore import QByteArray, QEventLoop, QSize, Qt, QTimer, QUrl, Slot
from PySide6.QtGui import (
    QAction,
    QCloseEvent,
    QDesktopServices,
    QDragEnterEvent,
    QDropEvent,
    QIcon,
    QKeySequence,
)
from PySide6.QtWidgets import (
    QApplication,
    QDialog,
    QDockWidget,
    QLabel,
    QMainWindow,
    QMenu,
    QProgressBar,
    QPushButton,
    QStyle,
    QToolBar,
    QWidget,
)

from .._version import __version__
from ..analysis import AnalysisError, Norms, Settings, SettingsError, TrialResult
from ..atomic import ChangedOnDisk, TargetError, WriteError, refuse_inputs
from ..io.hashing import sha256_file
from ..io.model import HeadingImportError
from ..io.project import SUFFIX, Project, ProjectError, RunEntry, TrialMeta, load_project
from ..report import protocol as report
from ..report.protocol import ProtocolInfo, ReportError, left_out_text, run_coverage
from ..resources import demo_dir, resources_dir
from . import dialogs, state
from .conformity import install_conformity, mark_readings
from .guards import install_wheel_guard
from .history import HistoryMixin
from .icons import EXPORT_CSV, EXPORT_EXCEL, resource_icon
from .panels import ResultsPanel, RunRow, RunsPanel, SettingsPanel, field_label, short_problem
from .presets_ui import PresetMixin
from .workers import AnalysisRunner, Progress, TaskRunner

RUN_SUFFIXES = {".csv", ".txt", ".tsv", ".dat", ".log", ".nmea", ".nme", *dialogs.EXCEL_SUFFIXES}
AUTOSAVE_DELAY_MS = 300
#: However fast the edits come, the recovery file is written at most this long after the first
#: unsaved one (the 300 ms delay restarts with each edit, but never beyond this).
AUTOSAVE_MAX_DELAY_MS = 2000
#: Prefilled in "Leave out of the trial…" for a run whose data are fine (the user confirms or types).
DEFAULT_LEAVE_OUT_REASON = "not part of this evaluation"
DEFAULT_SETTINGS = Settings(norms=Norms(sigma_max=0.1, sigma_ref_max=0.08), m=1.0, p=0.997)
#: How long File → Export protocol / Print… wait for an import or analysis in progress.
PROTOCOL_WAIT_MS = 120_000
#: Small screens (issue 26, item 5): the least height of every plot, of the time line, the settings
#: panel's and the runs table's least size (the Verdict column and three rows).
PLOT_MIN_HEIGHT = 260
TIMELINE_MIN_HEIGHT = 150
SETTINGS_MIN_HEIGHT = 160
RUNS_MIN_WIDTH = 400
DIAGNOSTICS_MIN_HEIGHT = 40
RESULTS_TABLE_MIN_HEIGHT = 60
RUN_ROW_HEIGHT = 30
#: The runs table's status of a run being imported.
LOADING = "loading…"
PDF_TIP = "Write the test protocol of the results shown as a PDF, ready to sign"
PRINT_TIP = "Print the test protocol of the results shown (with a print preview)"
NO_RESULT_TIP = (
    "No results to report yet: open a trial or add runs; the protocol can be written later, "
    "once the analysis has run"
)


def same_preprocessing(a: Settings | None, b: Settings | None) -> bool:
    """a and b prepare the runs alike (trim, drift removal, unit, variant): b's analysis reuses
    a's prepared runs, ν̂ and diagnostics (analysis.memo)."""
    if a is None or b is None:
        return False
    return (a.trim_start, a.detrend, a.units, a.variant) == (b.trim_start, b.detrend, b.units, b.variant)


def app_icon() -> QIcon:
    """The rendered PNGs (16 and 32 px drawn from the simplified SVG, crisp in title bars and task
    bars), then the SVG for any other size - so the icon shows even without the SVG icon engine."""
    icons = resources_dir() / "icons"
    icon = QIcon()
    for size in (16, 32, 48, 64, 128, 256):
        png = icons / f"heading-gui-{size}.png"
        if png.is_file():
            icon.addFile(str(png), QSize(size, size))
    svg = icons / "heading-gui.svg"
    if svg.is_file():
        icon.addFile(str(svg))
    return icon


@dataclass
class Outcome:
    """What an import job returns for one run."""

    entry: RunEntry | None  # the project entry it belongs to (None for a new run)
    name: str
    loaded: Any | None = None
    error: str | None = None
    details: str = ""
    sha256: list[str] | None = None
    files: list[Path] | None = None
    options: dict[str, Any] | None = None
    duration_s: float | None = None
    samples: int | None = None
    rate_hz: float | None = None
    relink: bool = False  # Locate input file…: new files for an existing entry
    #: Inputs found moved (same name and SHA-256): {index in entry.files: the path found}.
    moved: dict[int, Path] | None = None
    #: Said to the user once the job is done: what was re-linked, and what could not be.
    notes: list[str] | None = None
    problems: list[str] | None = None
    skip: bool = False  # nothing to import (Locate all found no usable file for this run)


def _short_problem(status: str) -> str:
    """A run's import error as the prefilled reason for leaving it out."""
    s = status.lower()
    if "changed since it was added" in s:
        return "its input file changed after it was added to the trial"
    if "not found" in s or "no such file" in s:
        return "its input file is missing"
    if "cancelled" in s:
        return "its import was cancelled"
    return "its input file cannot be read"


def _hashes(loaded: Any, files: list[Path]) -> list[str]:
    """The SHA-256 of each input: the loader already hashed the bytes it read; a file it did not
    report is hashed here."""
    reported = {}
    for f in (getattr(loaded, "report", {}) or {}).get("files", []) or []:
        if isinstance(f, dict) and f.get("path") and f.get("sha256"):
            reported[str(Path(f["path"]).resolve())] = f["sha256"]
    return [reported.get(str(Path(f).resolve())) or sha256_file(f) for f in files]


def _find_moved(project: Project, snapshot: RunEntry, all_runs: list[RunEntry], o: Outcome) -> None:
    """In the worker: point the snapshot's missing inputs at the files of the same name and SHA-256
    found beside the project or beside the other inputs. The import then checks the hash of the
    very bytes it reads, so only the recorded contents are ever analysed under this run."""
    found = project.relink_candidates(snapshot, all_runs)
    if not found:
        return
    o.moved = dict(found)
    o.notes = []
    for i, path in found.items():
        snapshot.files[i] = str(path)
        o.notes.append(f"{snapshot.name}: found moved file at {path} (same name and SHA-256)")


def _summary(loaded: Any) -> tuple[float | None, int, float | None]:
    """Duration, samples and rate of an imported (paired) run for the runs table; in the worker."""
    run = loaded.run
    n = int(run.n_raw)
    if n < 2:
        return None, n, None
    duration = float(run.t[-1] - run.t[0])  # the loader returns t sorted
    return duration, n, ((n - 1) / duration if duration > 0 else None)


class MainWindow(HistoryMixin, PresetMixin, QMainWindow):
    def __init__(self, *, restore_layout: bool = True) -> None:
        super().__init__()
        install_wheel_guard()  # the wheel never edits an unfocused field, in any window or dialog
        self.setWindowIcon(app_icon())
        self.setAcceptDrops(True)
        self.setDockNestingEnabled(True)
        self.project = Project()
        self.loaded: dict[int, Any] = {}  # id(RunEntry) -> LoadedRun
        self.run_info: dict[int, RunRow] = {}
        self.result: TrialResult | None = None
        self.dirty = False
        self.is_demo = False
        self.import_dialog: dialogs.ImportDialog | None = None
        self.plan_dialog: Any = None  # Tools → Plan a trial…, for the trial open when it was opened
        self._report_dialogs: list[QWidget] = []
        self._protocol_busy = False
        self._project_generation = 0
        self._import_job: int | None = None
        self._import_pending: list[Any] = []
        self._shown_run: str | None = None
        self._shown_units: str | None = None  # the unit of the run plot on screen
        self._plots_pending = False
        self.last_error: str | None = None
        self._protocol_remarks = ""  # the protocol's remarks: this trial's, forgotten with it
        self._analysis_message = ""  # the status bar's "Cannot analyse: …", shown until fixed
        self.relink_log: list[str] = []  # what re-linking did in this window, oldest first
        # Concurrent edits: this window's recovery file, the project's lock and its identity on disk.
        self.window_id = state.new_window_id()
        wid = self.window_id
        self.destroyed.connect(lambda *_a, wid=wid: state.release_window(wid))
        self._lock: Any = None  # QLockFile held for self.project.path
        self._lock_path: Path | None = None
        self.read_only = False  # opened while another window has it: Save asks for another name
        self._identity: state.FileIdentity | None = None
        self._first_unsaved: float | None = None  # time.monotonic() of the first edit not autosaved

        self.tasks = TaskRunner(self)
        self.tasks.done.connect(self._on_import_done)
        self.tasks.failed.connect(self._on_import_failed)
        self.tasks.progress.connect(self._on_import_progress)
        self.analysis = AnalysisRunner(self)
        self.analysis.result_ready.connect(self._on_result)
        self.analysis.noise_ready.connect(self._on_noise)
        self.analysis.noise_failed.connect(self._on_noise_failed)
        self.analysis.failed.connect(self._on_analysis_failed)
        self.analysis.busy_changed.connect(self._on_analysis_busy)
        self._autosave_timer = QTimer(self)
        self._autosave_timer.setSingleShot(True)
        self._autosave_timer.setInterval(AUTOSAVE_DELAY_MS)
        self._autosave_timer.timeout.connect(self.autosave)
        self._init_history()

        self._build_central()
        self._build_docks()
        self._build_actions()
        self._build_menus()
        self._build_statusbar()
        self._set_usable_minimums()
        self.resize(1600, 1000)
        self._default_state = self.saveState()
        if restore_layout:
            self._restore_layout()
        self._set_project(Project(settings=self._initial_settings()), dirty=False)

    # --- construction ------------------------------------------------------------------------

    def _build_central(self) -> None:
        try:
            from .plots import PlotPanel

            self.plot_panel: Any = PlotPanel()
            self.plot_panel.trim_region_changed.connect(self._on_trim_dragged)
        except ImportError as e:  # the window must still open without the plots (e.g. a broken pyqtgraph)
            self.plot_panel = QLabel(f"Plots are not available: {e}")
            self.plot_panel.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.setCentralWidget(self.plot_panel)

    def _dock(self, title: str, name: str, widget: QWidget, area: Qt.DockWidgetArea) -> QDockWidget:
        d = QDockWidget(title, self)
        d.setObjectName(name)  # saveState() needs object names
        d.setWidget(widget)
        d.setFeatures(
            QDockWidget.DockWidgetFeature.DockWidgetMovable
            | QDockWidget.DockWidgetFeature.DockWidgetFloatable
            | QDockWidget.DockWidgetFeature.DockWidgetClosable
        )
        self.addDockWidget(area, d)
        return d

    def _build_docks(self) -> None:
        self.runs_panel = RunsPanel()
        self.settings_panel = SettingsPanel()
        self.results_panel = ResultsPanel()
        self.runs_dock = self._dock(
            "Runs", "runs_dock", self.runs_panel, Qt.DockWidgetArea.LeftDockWidgetArea
        )
        self.settings_dock = self._dock(
            "Norms and settings", "settings_dock", self.settings_panel, Qt.DockWidgetArea.LeftDockWidgetArea
        )
        self.results_dock = self._dock(
            "Results", "results_dock", self.results_panel, Qt.DockWidgetArea.BottomDockWidgetArea
        )
        self.splitDockWidget(self.runs_dock, self.settings_dock, Qt.Orientation.Vertical)
        # The left column spans the full height; the results sit under the plots only.
        self.setCorner(Qt.Corner.BottomLeftCorner, Qt.DockWidgetArea.LeftDockWidgetArea)
        self.resizeDocks([self.runs_dock, self.settings_dock], [200, 730], Qt.Orientation.Vertical)
        self.resizeDocks([self.runs_dock], [440], Qt.Orientation.Horizontal)
        self.resizeDocks([self.results_dock], [400], Qt.Orientation.Vertical)

        rp, sp, res = self.runs_panel, self.settings_panel, self.results_panel
        rp.selection_changed.connect(self._on_run_selected)
        rp.include_changed.connect(self._on_include_changed)
        rp.rename_requested.connect(self.rename_run)
        rp.remove_requested.connect(self.remove_runs)
        rp.move_requested.connect(self.move_run)
        rp.add_requested.connect(self.add_runs_dialog)
        rp.report_requested.connect(self.show_import_report)
        rp.locate_requested.connect(self.locate_input)
        rp.locate_all_requested.connect(self.locate_all_in_folder)
        rp.leave_out_requested.connect(self.leave_out_run)
        sp.settings_changed.connect(self._on_settings_changed)
        sp.settings_invalid.connect(self._on_settings_invalid)
        sp.latitude_changed.connect(self._on_latitude_changed)
        sp.excluded_changed.connect(self._on_excluded_changed)
        sp.view_range_provider = self._zoomed_range
        res.save_png_requested.connect(self.save_png)
        res.export_csv_requested.connect(self.export_csv)
        res.export_xlsx_requested.connect(self.export_xlsx)
        res.run_activated.connect(rp.select)
        self._build_timeline()
        install_conformity(self)  # the IMO A.424(XI) section, tabbed with the results (issue 27)
        self._build_sensor_bar()

    def _build_sensor_bar(self) -> None:
        """Several sensors under test (issue 12): the selector and the hat above the results."""
        from . import sensors

        self.trial_analysis: Any = None  # trial.TrialAnalysis of a trial judged per sensor
        self._analyzer: tuple[str, Any] | None = None
        self.sensor_bar = sensors.install(self)
        self.sensor_bar.sensor_changed.connect(self._on_sensor_chosen)
        self.sensor_bar.use_sigma_ref.connect(self.use_hat_sigma_ref)

    def _analysis_function(self) -> Any:
        """The worker's analysis for this trial (per sensor, with the hat, when it has several);
        made again only when the runs or the sensors change (it keeps the hat meanwhile)."""
        from . import sensors

        key = repr((self.project.runs, self.project.sensors))
        if self._analyzer is None or self._analyzer[0] != key:
            self._analyzer = (key, sensors.analyzer(self.project))
        return self._analyzer[1]

    def _on_sensor_chosen(self, name: str) -> None:
        self._on_result(self.trial_analysis, None)
        selected = self.selected_run_name()
        if (
            self.result is not None
            and self.result.runs
            and selected not in {r.name for r in self.result.runs}
        ):
            self.runs_panel.select(self.result.runs[0].name)  # a run of the sensor shown

    def _follow_sensor(self, run: str) -> None:
        """A run of another sensor chosen in the Runs panel: that sensor's results are shown."""
        e = self.entry(run) if run else None
        bar = self.sensor_bar
        if self.trial_analysis is not None and e is not None and e.sensor and e.sensor != bar.current:
            i = bar.combo.findData(e.sensor)
            if i >= 0:
                bar.combo.setCurrentIndex(i)

    def _sensor_view(self, result: Any) -> Any:
        """A per-sensor analysis: kept, and the chosen sensor's TrialResult shown."""
        from . import sensors

        if not sensors.is_analysis(result):
            if result is None or not hasattr(result, "sensors"):
                self.trial_analysis = None
                self.sensor_bar.set_analysis(None)
            return result
        self.trial_analysis = result
        self.sensor_bar.set_analysis(result, {s.name: s.role for s in self.project.sensors})
        return self.sensor_bar.sensor_result()

    def use_hat_sigma_ref(self, sigma: float, origin: str) -> None:
        """The hat's σ̂ of the RS as the known σ_ref, its origin recorded for the protocol."""
        settings = self.project.settings
        if settings is None:
            return
        new = settings.with_changes(sigma_ref=float(f"{sigma:.6g}"))
        # one undo step for the value and its origin: undone, the protocol must not keep saying
        # "from the N-cornered hat" about a σ_ref that is no longer the hat's
        before_meta = copy.deepcopy(self.project.meta)
        self.undo_stack.beginMacro(f"known σ_ref {sigma:.6g} from the N-cornered hat")
        try:
            self.settings_panel.set_settings(new, self.project.meta.latitude)
            self._on_settings_changed(new)
            self.project.meta.sigma_ref_origin = origin[:200]
            self._push_meta(before_meta, "σ_ref origin")
        finally:
            self.undo_stack.endMacro()
        self.statusBar().showMessage(f"Known σ_ref = {sigma:.6g} set, from {origin}", 10000)

    def _build_timeline(self) -> None:
        """The trial's time line (issue 12), docked under the plots; edits come back through
        ``_set_runs``."""
        try:
            from .timeline import TimelineView
        except ImportError:  # no pyqtgraph: the window still opens
            self.timeline = None
            return
        self.timeline = TimelineView()
        self.timeline.runs_requested.connect(self._set_runs)
        self.timeline.split_requested.connect(self.split_dialog)
        self.timeline_dock = self._dock(
            "Time line", "timeline_dock", self.timeline, Qt.DockWidgetArea.BottomDockWidgetArea
        )
        self.tabifyDockWidget(self.results_dock, self.timeline_dock)
        self.results_dock.raise_()

    def _set_runs(self, runs: list[RunEntry], description: str = "") -> None:
        """THE entry point of every edit of the trial's runs from the time line or a split: the
        runs replaced, the new or changed ones imported again, the trial re-analysed. (An undo
        command wraps this one call: it holds the runs before and after.)"""
        before = self._runs_before()
        old = {id(e) for e in self.project.runs}
        for e in self.project.runs:
            if not any(e is n for n in runs):
                self.loaded.pop(id(e), None)
                self.run_info.pop(id(e), None)
        self.project.runs = list(runs)
        fresh = [e for e in runs if id(e) not in old]
        for e in fresh:
            self.run_info[id(e)] = RunRow(e.name, e.include, status="loading…")
        self._push_runs(before, description or "edit the runs")
        self._refresh_runs()
        if description:
            self.statusBar().showMessage(description, 8000)
        self._load_entries(fresh)  # analyses when done (at once when nothing is new)

    def split_dialog(self) -> Any:
        """Trial → Split into runs…: the proposal drawn on the time line; applied when accepted."""
        from .split import SplitDialog

        if self.timeline is None:
            return None
        self.timeline_dock.show()
        self.timeline_dock.raise_()
        dlg = SplitDialog(self.timeline, self)
        dlg.accepted.connect(
            lambda: dlg.result_runs is not None and self._set_runs(dlg.result_runs, dlg.description)
        )
        dlg.setModal(True)
        dlg.show()
        self.split_dialog_shown = dlg
        return dlg

    def _action(
        self,
        text: str,
        slot: Any = None,
        shortcut: Any = None,
        icon: QStyle.StandardPixmap | None = None,
        tip: str = "",
    ) -> QAction:
        a = QAction(text, self)
        if slot is not None:
            a.triggered.connect(slot)
        if shortcut is not None:
            a.setShortcut(QKeySequence(shortcut))
        if icon is not None:
            a.setIcon(self.style().standardIcon(icon))
        if tip:
            a.setToolTip(tip)
            a.setStatusTip(tip)
        return a

    def _build_actions(self) -> None:
        sp = QStyle.StandardPixmap
        self.act_new = self._action(
            "&New trial", self.new_trial, QKeySequence.StandardKey.New, sp.SP_FileIcon, "Start an empty trial"
        )
        self.act_open = self._action(
            "&Open…",
            self.open_dialog,
            QKeySequence.StandardKey.Open,
            sp.SP_DialogOpenButton,
            "Open a trial project or run files",
        )
        self.act_save = self._action(
            "&Save",
            self.save,
            QKeySequence.StandardKey.Save,
            sp.SP_DialogSaveButton,
            "Save the trial project",
        )
        self.act_save_as = self._action(
            "Save &As…",
            self.save_as,
            QKeySequence.StandardKey.SaveAs,
            None,
            "Save the trial project under a new name",
        )
        self.act_add = self._action(
            "&Add runs…",
            self.add_runs_dialog,
            "Ctrl+I",
            sp.SP_FileDialogNewFolder,
            "Add run files (CSV / text, Excel, NMEA); or drop them onto the window",
        )
        self.act_meta = self._action(
            "Trial &metadata…",
            self.edit_metadata,
            "Ctrl+M",
            sp.SP_FileDialogDetailedView,
            "Ship, sensors and serial numbers, operator, place and latitude",
        )
        self.act_csv = self._action(
            "&Export results CSV…",
            self.export_csv,
            "Ctrl+E",
            None,
            "Save the results table as CSV, with the norms and settings used",
        )
        self.act_xlsx = self._action(
            "Export results E&xcel…",
            self.export_xlsx,
            None,
            None,
            "Save the results table as an Excel workbook; a second sheet holds the norms and settings",
        )
        self.act_png = self._action(
            "Save plot &PNG…", self.save_png, "Ctrl+Shift+P", None, "Save the plot on screen as a PNG picture"
        )
        self.act_pdf = self._action(
            "Export protocol &PDF…",
            self.export_protocol,
            "Ctrl+Shift+E",
            sp.SP_FileDialogContentsView,
            NO_RESULT_TIP,
        )
        self.act_print = self._action(
            "&Print…", self.print_protocol, QKeySequence.StandardKey.Print, None, NO_RESULT_TIP
        )
        for a in (self.act_pdf, self.act_print):
            a.setEnabled(False)  # until there is a result: see _update_protocol_actions
        self.act_quit = self._action(
            "&Quit", self.close, QKeySequence.StandardKey.Quit, None, "Quit heading-gui"
        )
        self.act_undo, self.act_redo = self._history_actions()
        self.act_copy = self._action(
            "&Copy results table",
            self.copy_table,
            "Ctrl+Shift+C",
            None,
            "Copy the results table to the clipboard (tab-separated)",
        )
        self.act_clock = self._action(
            "Time of &day (UTC) on the time axes",
            self._toggle_clock,
            None,
            None,
            "Show time of day instead of the elapsed time (for runs with absolute time)",
        )
        self.act_clock.setCheckable(True)
        self.act_reset_layout = self._action(
            "&Reset layout",
            self.reset_layout,
            None,
            None,
            "Put the panels back where they were at first start",
        )
        self.act_about = self._action(
            "&About heading-gui", lambda: dialogs.show_about(self), None, sp.SP_MessageBoxInformation
        )
        self.act_help = self._action(
            "&User guide",
            self.show_help,
            QKeySequence.StandardKey.HelpContents,  # F1
            sp.SP_DialogHelpButton,
            "The README's user guide: loading runs, the settings, the plots, the protocol, the method",
        )
        self.help_window: Any = None
        self.act_log = self._action(
            "Open the &data folder", self._open_data_folder, None, None, "Crash log and recovery file"
        )
        self.act_plan = self._action(
            "&Plan a trial…",
            self.plan_trial_dialog,
            None,
            None,
            "How long a run must be to decide GOOD or BAD with a given risk (from the trial's settings)",
        )
        self.act_demo = self._action(
            "Open the &demo trial",
            self.open_demo,
            None,
            None,
            "A simulated trial with a GOOD, an UNDECIDED and a BAD run",
        )

    def _build_menus(self) -> None:
        mb = self.menuBar()
        m = mb.addMenu("&File")
        m.setToolTipsVisible(True)  # so the disabled protocol actions say why
        for a in (self.act_new, self.act_open):
            m.addAction(a)
        self.recent_menu = QMenu("Open &Recent", self)
        self.recent_menu.aboutToShow.connect(self._fill_recent)
        m.addMenu(self.recent_menu)
        m.addAction(self.act_demo)
        m.addSeparator()
        for a in (self.act_save, self.act_save_as):
            m.addAction(a)
        m.addSeparator()
        for a in (self.act_add, self.act_meta):
            m.addAction(a)
        self.act_locate_all = self._action(
            "&Locate all in folder…",
            self.locate_all_in_folder,
            None,
            None,
            "Look in one folder for every input file the trial misses (by name, checked by SHA-256)",
        )
        m.addAction(self.act_locate_all)
        m.addSeparator()
        for a in (self.act_csv, self.act_xlsx, self.act_png, self.act_pdf, self.act_print):
            m.addAction(a)
        m.addSeparator()
        m.addAction(self.act_quit)
        e = mb.addMenu("&Edit")
        e.addAction(self.act_undo)
        e.addAction(self.act_redo)
        e.addSeparator()
        e.addAction(self.act_copy)
        self.edit_menu = e
        self._build_preset_menus(e, m, self.act_open)
        v = mb.addMenu("&View")
        for d in (self.runs_dock, self.settings_dock, self.results_dock, self.conformity_dock):
            v.addAction(d.toggleViewAction())
        v.addSeparator()
        v.addAction(self.act_clock)
        v.addAction(self.act_reset_layout)
        tr = mb.addMenu("T&rial")
        self.act_split = tr.addAction("&Split into runs…", self.split_dialog)
        self.act_split.setToolTip("Propose runs by gaps, steady course or every N minutes, on the time line")
        if self.timeline is not None:
            v.insertAction(v.actions()[3], self.timeline_dock.toggleViewAction())
        t = mb.addMenu("&Tools")
        t.addAction(self.act_plan)
        h = mb.addMenu("&Help")
        h.addAction(self.act_help)
        h.addAction(self.act_about)
        h.addAction(self.act_log)

        tb = QToolBar("Main toolbar", self)
        tb.setObjectName("main_toolbar")
        tb.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextBesideIcon)
        for a in (self.act_new, self.act_open, self.act_save, self.act_add, self.act_meta):
            tb.addAction(a)
        tb.addSeparator()
        # not Save's floppy disk: the two sit side by side in the toolbar
        self.act_csv.setIcon(resource_icon(EXPORT_CSV, self, QStyle.StandardPixmap.SP_FileDialogListView))
        self.act_xlsx.setIcon(
            resource_icon(EXPORT_EXCEL, self, QStyle.StandardPixmap.SP_FileDialogDetailedView)
        )
        self.act_png.setIcon(self.style().standardIcon(QStyle.StandardPixmap.SP_DesktopIcon))
        for a in (self.act_csv, self.act_png, self.act_pdf):
            tb.addAction(a)
        self.addToolBar(tb)
        self.toolbar = tb

    def _build_statusbar(self) -> None:
        sb = self.statusBar()
        self.analysis_label = QLabel("")
        self.progress = QProgressBar()
        self.progress.setMaximumWidth(220)
        self.progress.setVisible(False)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setVisible(False)
        self.cancel_button.clicked.connect(self.cancel_import)
        sb.addPermanentWidget(self.analysis_label)
        sb.addPermanentWidget(self.progress)
        sb.addPermanentWidget(self.cancel_button)

    # --- layout and preferences --------------------------------------------------------------

    def _set_usable_minimums(self) -> None:
        """Every dock and plot keeps a usable size on a small screen (issue 26, item 5: at
        1024 × 700 the Differences plot was a 20 px strip, at 1366 × 768 the left dock clipped the
        Verdict column): plots at least PLOT_MIN_HEIGHT px, the runs table its columns and a few
        rows, the settings panel its fields' width (it scrolls, upward and downward, for the rest)."""
        from PySide6.QtWidgets import QScrollArea

        for i in range(self.plot_panel.count() if hasattr(self.plot_panel, "count") else 0):
            plot = getattr(self.plot_panel.widget(i), "plot_widget", None)
            if plot is not None:
                plot.setMinimumHeight(PLOT_MIN_HEIGHT)
        if getattr(self, "timeline", None) is not None:
            self.timeline.plot.setMinimumHeight(TIMELINE_MIN_HEIGHT)
            self.timeline.hint.setWordWrap(True)  # its one long line set the dock's minimum width
        table = self.runs_panel.table
        table.setMinimumHeight(table.horizontalHeader().sizeHint().height() + 3 * RUN_ROW_HEIGHT)
        table.setMinimumWidth(RUNS_MIN_WIDTH)
        # the diagnostics scroll: a few lines of them leave the plot its height on a small screen
        self.results_panel.diagnostics.setMinimumHeight(DIAGNOSTICS_MIN_HEIGHT)
        self.results_panel.table.setMinimumHeight(RESULTS_TABLE_MIN_HEIGHT)
        scroll = self.settings_panel.findChild(QScrollArea)
        if scroll is not None and scroll.widget() is not None:
            bar = scroll.style().pixelMetric(QStyle.PixelMetric.PM_ScrollBarExtent)
            scroll.setMinimumWidth(scroll.widget().minimumSizeHint().width() + bar + 4)
            scroll.setMinimumHeight(SETTINGS_MIN_HEIGHT)

    def _uncramp_docks(self) -> None:
        """A dock width or height saved by an earlier start (on another screen, or dragged small)
        that leaves a dock below its usable size is not brought back: that dock gets its
        default size again."""
        for dock, width in ((self.runs_dock, 440), (self.settings_dock, 440)):
            need = dock.widget().minimumSizeHint().width() if dock.widget() is not None else 0
            if dock.isVisible() and not dock.isFloating() and dock.width() < need:
                self.resizeDocks([dock], [max(width, need)], Qt.Orientation.Horizontal)

    def _restore_layout(self) -> None:
        qs = state.qsettings()
        geom = qs.value("window/geometry")
        if isinstance(geom, QByteArray) and not geom.isEmpty():
            self.restoreGeometry(geom)
        st = qs.value("window/state")
        if isinstance(st, QByteArray) and not st.isEmpty():
            self.restoreState(st)
            QTimer.singleShot(0, self._uncramp_docks)  # once laid out: the widths are known then
        self.act_clock.setChecked(str(qs.value("view/time_mode", "elapsed")) == "clock")
        self._toggle_clock()

    def _save_layout(self) -> None:
        qs = state.qsettings()
        qs.setValue("window/geometry", self.saveGeometry())
        qs.setValue("window/state", self.saveState())
        qs.setValue("view/time_mode", "clock" if self.act_clock.isChecked() else "elapsed")
        qs.sync()

    @Slot()
    def reset_layout(self) -> None:
        self.restoreState(self._default_state)
        for d in (self.runs_dock, self.settings_dock, self.results_dock):
            d.setVisible(True)
            d.setFloating(False)

    def _initial_settings(self) -> Settings:
        """A new trial's settings: the documented defaults (README, "The settings"), never those of
        the trial before (its trim would drop a short run's every sample); norms the user keeps
        for reuse are norm presets (Edit → Norm presets)."""
        return DEFAULT_SETTINGS

    @Slot()
    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        files = state.recent_files()
        for f in files:
            a = self.recent_menu.addAction(f)
            a.triggered.connect(lambda _=False, path=f: self.open_project(path))
        if not files:
            a = self.recent_menu.addAction("(none)")
            a.setEnabled(False)
        else:
            self.recent_menu.addSeparator()
            self.recent_menu.addAction("Clear the list", state.clear_recent_files)

    @Slot()
    def _toggle_clock(self) -> None:
        if hasattr(self.plot_panel, "set_time_mode"):
            self.plot_panel.set_time_mode("clock" if self.act_clock.isChecked() else "elapsed")

    # --- the trial -----------------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        """An import or an analysis is running or waiting (tests wait on this)."""
        return self._import_job is not None or self.analysis.busy or self._plots_pending

    def trial_name(self) -> str:
        if self.project.path is not None and not self.is_demo:
            return self.project.path.name + (" (read-only)" if self.read_only else "")
        if self.is_demo:
            return "demo trial"
        return self.project.meta.title or "untitled trial"

    def _file_folder(self) -> Path:
        """Where a file dialog starts: the trial's folder once it is saved (not the demo's copy),
        else the folder of the last file chosen in any file dialog, else the home folder."""
        if self.project.path is not None and not self.is_demo and self.project.folder.is_dir():
            return self.project.folder
        return state.last_folder() or Path.home()

    def _update_title(self) -> None:
        self.setWindowTitle(f"{self.trial_name()}[*] — heading-gui {__version__}")
        self.setWindowModified(self.dirty)

    def _set_project(self, project: Project, *, dirty: bool) -> None:
        self._project_generation += 1
        self._close_plan_dialog()
        self.analysis.cancel()
        if self._import_job is not None:
            self.tasks.cancel(self._import_job)
            self._import_job = None
            self._show_progress(False)
        self.project = project
        self._protocol_remarks = ""
        self.loaded = {}
        from ..analysis import memo

        memo.clear()  # the last trial's prepared runs: not kept alive beside the next one
        if getattr(self, "timeline", None) is not None:
            self.timeline.forget_sources()  # another trial: its files are read again
        self.run_info = {
            id(e): RunRow(e.name, e.include, status="loading…", left_out_reason=e.left_out_reason)
            for e in project.runs
        }
        self.result = None
        self.trial_analysis = None
        self._analyzer = None
        self.sensor_bar.set_analysis(None)  # another trial: not the last one's sensors and hat
        self._shown_run = None
        settings = project.settings or self._initial_settings()
        self.settings_panel.set_settings(settings, project.meta.latitude)
        built = self.settings_panel.settings()
        if project.settings is None or built is None:
            project.settings = built or settings
        elif built != project.settings:
            # The trial's latitude (metadata) is the one the settings use; not a user change.
            project.settings = built
        self.results_panel.set_result(None)
        self.conformity_panel.set_result(None)
        self.results_panel.set_stale(None)
        self.settings_panel.set_derived(None)
        self._clear_analysis_problem()
        if hasattr(self.plot_panel, "set_trial"):
            self.plot_panel.set_trial(None)
            self.plot_panel.set_result(None, None)
        self._refresh_runs()
        self._reset_history(dirty)
        self.dirty = dirty
        self._first_unsaved = None
        self._autosave_timer.stop()
        self._update_title()
        if dirty:
            self._schedule_autosave()

    def _mark_dirty(self) -> None:
        """A change the undo stack does not hold: the trial stays modified until it is saved."""
        self._mark_untracked()

    def _schedule_autosave(self) -> None:
        """Debounced, with a ceiling: each edit restarts the short delay, but the recovery file is
        written at most AUTOSAVE_MAX_DELAY_MS after the first edit it does not hold yet."""
        now = time.monotonic()
        if self._first_unsaved is None:
            self._first_unsaved = now
        left_ms = AUTOSAVE_MAX_DELAY_MS - (now - self._first_unsaved) * 1000.0
        self._autosave_timer.start(int(max(0.0, min(AUTOSAVE_DELAY_MS, left_ms))))

    @Slot()
    def autosave(self) -> None:
        """Write this window's recovery file (the trial as it is, saved or not) after changes."""
        self._first_unsaved = None
        if not self.dirty:
            return
        try:
            state.write_recovery(self.project, self.window_id, self._identity)
        except (OSError, ValueError) as e:
            self.statusBar().showMessage(f"Autosave failed: {e}", 5000)

    def _maybe_save(self) -> bool:
        """True when the current trial may be replaced (saved, discarded or unchanged)."""
        if not self.dirty:
            return True
        answer = dialogs.ask_unsaved(self, self.trial_name())
        if answer == "save":
            return self.save()
        return answer == "discard"

    @Slot()
    def new_trial(self, preset: str | None = None) -> bool:
        """An empty trial with the default settings, or with a norm preset's norms on them."""
        if not self._maybe_save():
            return False
        settings = self._initial_settings()
        secant_pending = False
        if isinstance(preset, str):
            got = self._preset_settings(preset, settings)
            if got is None:
                return False
            settings, secant_pending = got
        self.is_demo = False
        self._adopt_file(None, None, None, read_only=False)
        self._set_project(Project(meta=TrialMeta(), settings=settings), dirty=False)
        state.clear_recovery(self.window_id)
        if secant_pending:
            # A X·sec φ norm needs the trial's latitude: the panel asks for it at the field.
            self.settings_panel.secant.setChecked(True)
        return True

    @Slot()
    def open_dialog(self) -> None:
        paths = dialogs.get_open_paths(self, "Open a trial or run files", str(self._file_folder()))
        if paths:
            self.open_paths(paths)

    def open_paths(self, paths: list[str | os.PathLike[str]]) -> None:
        """Projects are opened (the first one); other files are added as runs via the import dialog."""
        expanded = self._expand(paths)
        projects = [p for p in expanded if p.suffix.lower() == SUFFIX]
        others = [p for p in expanded if p.suffix.lower() != SUFFIX]
        if projects:
            if self.open_project(projects[0]) and len(projects) > 1:
                self.statusBar().showMessage(
                    f"Opened {projects[0].name}; only one trial can be open at a time", 8000
                )
        if others:
            self.add_run_files(others)

    @staticmethod
    def _expand(paths: list[str | os.PathLike[str]]) -> list[Path]:
        """Folders become the run files and projects inside them (sorted, not recursive)."""
        out: list[Path] = []
        for p in map(Path, paths):
            if p.is_dir():
                out += sorted(
                    f for f in p.iterdir() if f.is_file() and f.suffix.lower() in RUN_SUFFIXES | {SUFFIX}
                )
            else:
                out.append(p)
        return out

    def open_project(
        self, path: str | os.PathLike[str], *, demo: bool = False, ask_unsaved: bool = True
    ) -> bool:
        if ask_unsaved and not self._maybe_save():
            return False
        lock, read_only = None, False
        if not demo:  # the demo is a copy, never saved in place
            got = self._lock_for(Path(path))
            if got is None:
                return False
            lock, read_only = got
        # The identity before the read: a change after it is then seen at Save (never missed).
        identity = state.file_identity(path) if not demo else None
        try:
            project = load_project(path)
        except (ProjectError, HeadingImportError, OSError) as e:
            if lock is not None and lock is not self._lock:
                lock.unlock()
            self._error("Cannot open the trial", str(e), traceback.format_exc())
            return False
        self.is_demo = demo
        self._adopt_file(project.path, lock, identity, read_only=read_only)
        self._set_project(project, dirty=False)
        if not demo:
            state.add_recent_file(project.path or path)
        state.clear_recovery(self.window_id)
        self._load_entries(list(project.runs))
        return True

    # --- the project file: lock and identity --------------------------------------------------------

    def _same_path(self, a: Path | None, b: Path | None) -> bool:
        if a is None or b is None:
            return False
        try:
            return os.path.normcase(str(Path(a).resolve())) == os.path.normcase(str(Path(b).resolve()))
        except OSError:
            return False

    def _lock_for(self, path: Path) -> tuple[Any, bool] | None:
        """(lock or None, read-only) for opening path; None when the user cancels. A project open in
        another window is said so, with who holds it; the user opens it read-only or anyway."""
        if self._lock is not None and self._same_path(path, self._lock_path):
            return self._lock, False  # this window has it already (reopen, reload)
        lock, holder = state.lock_project(path)
        if lock is not None or holder is None:
            return lock, False
        answer = dialogs.ask_open_locked(self, Path(path).name, holder.describe())
        if answer == "cancel":
            return None
        return None, answer == "read_only"

    def _adopt_file(
        self, path: Path | None, lock: Any, identity: state.FileIdentity | None, *, read_only: bool
    ) -> None:
        """This window's project file is now path: hold its lock (release the previous one)."""
        if self._lock is not None and self._lock is not lock:
            self._lock.unlock()
        self._lock = lock
        self._lock_path = Path(path).resolve() if (lock is not None and path is not None) else None
        self._identity = identity
        self.read_only = read_only

    def _release_lock(self) -> None:
        if self._lock is not None:
            self._lock.unlock()
        self._lock, self._lock_path = None, None

    def _changed_on_disk(self, path: Path) -> str:
        """How the project file differs from what this window read or wrote ("" if it does not)."""
        if self._identity is None or not self._same_path(path, self.project.path):
            return ""
        now = state.file_identity(path)
        if now is None:
            return "was deleted or moved"
        if self._identity.same_content(now):
            return ""
        return "was changed on disk"

    @Slot()
    def open_demo(self) -> bool:
        """The built-in demo, copied to the data folder so that nothing is written into resources/."""
        src = demo_dir()
        dst = state.data_dir() / "demo"
        try:
            dst.mkdir(parents=True, exist_ok=True)
            for f in src.iterdir():
                if f.is_file():
                    shutil.copy2(f, dst / f.name)
        except OSError as e:
            self._error("Cannot open the demo trial", f"copying {src} to {dst}: {e}", traceback.format_exc())
            return False
        return self.open_project(dst / "demo.hgtrial", demo=True)

    @Slot()
    def save(self) -> bool:
        if self.project.path is None or self.is_demo or self.read_only:
            return self.save_as()
        return self._save_to(self.project.path)

    @Slot()
    def save_as(self, path: str | os.PathLike[str] | None = None) -> bool:
        if path is None or isinstance(path, bool):  # triggered(bool) from the action
            suggested = (
                str(self.project.path.with_suffix(SUFFIX))
                if self.project.path and not self.is_demo
                else (str(self._file_folder() / f"{self.project.meta.title or 'trial'}{SUFFIX}"))
            )
            path = dialogs.get_save_path(self, "Save the trial as", suggested, dialogs.PROJECT_FILTER)
            if not path:
                return False
        return self._save_to(Path(path))

    def _conflict(self, target: Path, what: str) -> bool | None:
        """The project file changed on disk: the user's choice. None: overwrite it; else the
        result of saving under another name, reloading, or cancelling."""
        answer = dialogs.ask_save_conflict(self, target.name, what)
        if answer == "save_as":
            return self.save_as()
        if answer == "reload":
            return self.reload_from_disk()
        if answer != "overwrite":
            return False
        return None

    def _run_inputs(self) -> list[Path]:
        """The input files of every run of the trial (those left out too)."""
        return [self.project.resolve(f) for e in self.project.runs for f in e.files]

    def _refuse_input(self, target: str | os.PathLike[str], title: str) -> bool:
        """True (and the error shown) when target is the project file or one of the trial's inputs:
        an export or a Save As never replaces them (the check every writer shares)."""
        try:
            refuse_inputs(target, report.input_paths(None, self.project))
        except TargetError as e:
            self._error(title, str(e))
            return True
        return False

    def _save_to(self, path: Path) -> bool:
        target = path if path.suffix.lower() == SUFFIX else path.with_suffix(SUFFIX)
        same = not self.is_demo and self._same_path(target, self.project.path)
        if same and self.read_only:
            self._error(
                "Cannot save the trial",
                f"{target.name} is open read-only here (another window has it open): save under another name",
            )
            return False
        expect: str | None = None  # the bytes the file must still hold for this save to replace it
        if same:
            what = self._changed_on_disk(target)
            if what:
                decided = self._conflict(target, what)
                if decided is not None:
                    return decided
            elif self._identity is not None:
                expect = self._identity.sha256
        else:
            try:
                refuse_inputs(target, self._run_inputs())
            except TargetError as e:
                self._error("Cannot save the trial", str(e))
                return False
        held = self._lock is not None and self._same_path(target, self._lock_path)
        lock = self._lock if held else None
        if lock is None:
            # Take the file's lock first. Another file that another window has open is not
            # overwritten; this window's own file, opened "anyway", is (the user chose so).
            lock, holder = state.lock_project(target)
            if lock is None and holder is not None and not same:
                self._error(
                    "Cannot save the trial",
                    f"{target.name} is open in another heading-gui window {holder.describe()}: "
                    "save under another name, or close it there first",
                )
                return False
        self.project.settings = self.settings_panel.settings() or self.project.settings
        while True:
            try:
                # Checked and replaced as one step: another window's save after the check above
                # is caught here, never silently replaced.
                saved = self.project.save(target, expect_sha256=expect)
                break
            except ChangedOnDisk as e:
                decided = self._conflict(target, e.what)
                if decided is not None:
                    if lock is not None and lock is not self._lock:
                        lock.unlock()
                    return decided
                expect = None  # overwrite: the user chose so
            except (OSError, ValueError) as e:
                if lock is not None and lock is not self._lock:
                    lock.unlock()
                self._error("Cannot save the trial", _write_message(target, e), traceback.format_exc())
                return False
        # The identity of the bytes this window wrote, never a read-back (which may already be
        # another window's save): a change on disk from now on is a conflict at the next Save.
        w = self.project.written
        identity = state.FileIdentity(w.mtime_ns, w.size, w.sha256) if w is not None else None
        self._adopt_file(saved, lock, identity, read_only=False)
        self.is_demo = False
        self._history_saved()
        self.dirty = False
        self._first_unsaved = None
        self._autosave_timer.stop()
        state.clear_recovery(self.window_id)
        state.add_recent_file(saved)
        self._update_title()
        self.statusBar().showMessage(f"Saved {saved}", 5000)
        return True

    @Slot()
    def reload_from_disk(self) -> bool:
        """Open the project file again as it is on disk; this window's unsaved changes are dropped."""
        path = self.project.path
        if path is None or self.is_demo:
            return False
        return self.open_project(path, ask_unsaved=False)

    def offer_recovery(self) -> bool:
        """After a crash: offer the autosaved trials of windows that did not end cleanly (only those
        whose process is gone: another running window's recovery file is no crash). Declined ones
        are deleted; one accepted becomes this window's, and any others wait for the next start."""
        for rec in state.orphaned_recoveries():
            project, blob = rec.project, rec.blob
            where = str(project.path) if project.path else "a trial that was never saved"
            text = (
                "heading-gui did not close properly last time. "
                f"Recover the trial with {len(project.runs)} run(s) "
                f"from {where}, as autosaved at {blob.get('written', '?')}?"
            )
            if not dialogs.ask_yes_no(self, "Recover the trial?", text):
                state.discard_recovery(rec.path)
                continue
            lock, read_only = None, False
            if project.path is not None:
                got = self._lock_for(project.path)
                if got is None:
                    return False  # the recovery file stays, for later
                lock, read_only = got
            self.is_demo = False
            self._adopt_file(project.path, lock, rec.identity, read_only=read_only)
            self._set_project(project, dirty=True)
            self.autosave()  # now in this window's own recovery file, before the old one goes
            state.discard_recovery(rec.path)
            self._load_entries(list(project.runs))
            return True
        return False

    @Slot()
    def edit_metadata(self) -> None:
        meta = dialogs.edit_metadata(self, copy.deepcopy(self.project.meta))
        if meta is None:
            return
        before = copy.deepcopy(self.project.meta)
        if meta == before:
            return
        # One command for the user: the metadata and the latitude the settings take from them.
        self.undo_stack.beginMacro("edit trial metadata")
        try:
            self.project.meta = meta
            self._push_meta(before, "trial metadata")
            self.settings_panel.set_latitude(meta.latitude)  # re-analyses when the latitude matters
        finally:
            self.undo_stack.endMacro()
        self._update_title()

    # --- runs ----------------------------------------------------------------------------------

    def entry(self, name: str) -> RunEntry | None:
        return next((e for e in self.project.runs if e.name == name), None)

    @Slot()
    def add_runs_dialog(self) -> None:
        paths = dialogs.get_open_paths(
            self, "Add run files", str(self._file_folder()), dialogs.RUN_FILE_FILTER
        )
        if paths:
            self.add_run_files(paths)

    def add_run_files(self, paths: list[str | os.PathLike[str]]) -> None:
        """Open the import dialog (non-blocking) for new runs."""
        files = [Path(p) for p in paths]
        missing = [p for p in files if not p.is_file()]
        if missing:
            self._error("Cannot add runs", "Not a file: " + ", ".join(str(p) for p in missing))
            files = [p for p in files if p.is_file()]
        if not files:
            return
        if self.import_dialog is not None:
            self.import_dialog.reject()
        dlg = dialogs.ImportDialog(files, self, existing_names=[e.name for e in self.project.runs])
        dlg.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        dlg.accepted.connect(self._on_import_accepted)
        dlg.finished.connect(self._on_import_dialog_closed)
        self.import_dialog = dlg
        dlg.open()

    @Slot()
    def _on_import_accepted(self) -> None:
        dlg = self.import_dialog
        if dlg is None:
            return
        self.import_choices(dlg.choices())

    @Slot()
    def _on_import_dialog_closed(self) -> None:
        self.import_dialog = None

    def import_choices(self, choices: list[dialogs.ImportChoice]) -> None:
        """Hash and import new runs in a worker; they join the trial when the worker is done."""
        if not choices:
            return

        def work(progress: Progress) -> list[Outcome]:
            out = []
            for i, c in enumerate(choices):
                if progress.cancelled:
                    break
                progress.report(i, len(choices), f"importing {c.name}…")
                o = Outcome(None, c.name, files=list(c.files), options=dict(c.options))
                try:
                    from ..io.pairing import load_run

                    loaded = (
                        c.loaded
                        if c.loaded is not None
                        else load_run(list(c.files), name=c.name, **c.options)
                    )
                    o.loaded = loaded
                    o.sha256 = _hashes(loaded, c.files)
                    o.duration_s, o.samples, o.rate_hz = _summary(loaded)
                except (HeadingImportError, OSError, ValueError) as e:
                    o.error, o.details = str(e), traceback.format_exc()
                out.append(o)
            return out

        self._start_import(work, "Importing runs")

    def _load_entries(self, entries: list[RunEntry]) -> None:
        """Import a project's runs (hash-checked, excluded intervals applied) in a worker."""
        if not entries:
            self._request_analysis()
            return
        project = self.project
        jobs = [(e, copy.deepcopy(e)) for e in entries]  # the worker never sees the GUI's live objects change
        all_runs = copy.deepcopy(project.runs)  # where the other inputs are: where a moved one may be

        def work(progress: Progress) -> list[Outcome]:
            out = []
            for i, (entry, snapshot) in enumerate(jobs):
                if progress.cancelled:
                    break
                progress.report(i, len(jobs), f"importing {snapshot.name}…")
                o = Outcome(entry, snapshot.name)
                try:
                    _find_moved(project, snapshot, all_runs, o)
                    o.loaded = project.load_run(snapshot)
                    o.duration_s, o.samples, o.rate_hz = _summary(o.loaded)
                except (HeadingImportError, OSError, ValueError) as e:
                    o.error, o.details = str(e), traceback.format_exc()
                out.append(o)
            return out

        self._start_import(work, "Importing the trial's runs")

    def _start_import(self, work: Any, what: str) -> None:
        if self._import_job is not None:
            # One import at a time: the next starts when this one is done.
            self._import_pending.append((work, what))
            return
        generation = self._project_generation
        self._import_job, _ = self.tasks.submit(work)
        self._import_generation = generation
        self.progress.setRange(0, 0)
        self.progress.setFormat(what)
        self._show_progress(True)
        self.statusBar().showMessage(what + "…")

    def _show_progress(self, on: bool) -> None:
        self.progress.setVisible(on)
        self.cancel_button.setVisible(on)

    @Slot()
    def cancel_import(self) -> None:
        if self._import_job is not None:
            self.tasks.cancel(self._import_job)
            self._import_pending.clear()
            self.statusBar().showMessage("Cancelling the import after the current file…")

    @Slot(int, int, int, str)
    def _on_import_progress(self, job_id: int, done: int, total: int, message: str) -> None:
        if job_id != self._import_job:
            return
        if total > 0:
            self.progress.setRange(0, total)
            self.progress.setValue(done)
        self.progress.setFormat(message or "%p%")
        self.statusBar().showMessage(message)

    def _import_finished(self) -> None:
        self._import_job = None
        self._show_progress(False)
        self.statusBar().clearMessage()
        if self._import_pending:
            work, what = self._import_pending.pop(0)
            self._start_import(work, what)

    @Slot(int, object)
    def _on_import_done(self, job_id: int, outcomes: list[Outcome]) -> None:
        if job_id != self._import_job:
            return
        stale = self._import_generation != self._project_generation
        self._import_finished()
        if stale:
            return  # another trial was opened meanwhile
        errors = []
        added: list[str] = []
        relinked = False
        before = self._runs_before()
        for o in outcomes:
            if o.skip:
                continue
            if o.relink:
                if o.entry is not None and any(o.entry is e for e in self.project.runs):
                    self._finish_relink(o)
                continue
            if o.entry is None and o.error is None:  # a new run
                name = self._unique_name(o.name)
                entry = self.project.add_run(
                    name, [str(f) for f in o.files or []], o.options, sha256=o.sha256
                )
                loaded = o.loaded
                if name != loaded.run.name:
                    loaded = replace(loaded, run=replace(loaded.run, name=name))
                self.loaded[id(entry)] = loaded
                self.run_info[id(entry)] = RunRow(name, True, o.duration_s, o.samples, o.rate_hz)
                added.append(name)
            elif o.entry is not None and any(o.entry is e for e in self.project.runs):
                row = self.run_info.get(id(o.entry)) or RunRow(o.entry.name, o.entry.include)
                if o.error is None:
                    if o.moved and self._adopt_moved(o.entry, o.moved):
                        relinked = True
                    self.loaded[id(o.entry)] = o.loaded
                    row.duration_s, row.samples, row.rate_hz, row.status = (
                        o.duration_s,
                        o.samples,
                        o.rate_hz,
                        "",
                    )
                else:
                    row.status = o.error
                self.run_info[id(o.entry)] = row
            if o.error is not None and (o.entry is None or o.entry.include):
                # (a run the user left out is marked in the table; its data are not needed)
                errors.append((o.name, o.error, o.details))
        # Entries the cancelled job never reached stay "not loaded".
        for e in self.project.runs:
            row = self.run_info.get(id(e))
            if row is not None and row.status == "loading…" and id(e) not in self.loaded:
                row.status = "not imported (cancelled)"
        self._refresh_runs()
        if relinked:
            self._mark_dirty()
        if added:
            self._push_runs(before, f"add run '{added[0]}'" if len(added) == 1 else f"add {len(added)} runs")
            names = self.runs_panel.rows()
            if names:
                self.runs_panel.select(names[-1].name)
        self._tell_relinks(outcomes)
        if errors:
            msg = "\n".join(f"{name}: {err}" for name, err, _ in errors)
            if any(o.entry is not None and o.error is not None for o in outcomes):
                msg += (
                    "\n\nThese runs stay in the trial, marked ⚠ in the Runs panel; they are not in the "
                    "verdict, so the protocol cannot be written until each is re-linked (right-click → "
                    "Locate input file…, or Locate all in folder… for files moved together) or left out "
                    "of the trial with a reason."
                )
            self._error("Some runs could not be imported", msg, "\n\n".join(d for *_, d in errors))
        # at once: the debounce is for bursts of edits, and an import is one event the user waits on
        self._request_analysis(immediate=True)

    def _adopt_moved(self, e: RunEntry, moved: dict[int, Path]) -> bool:
        """Store the paths of inputs found moved (relative to the project, like any other)."""
        files = list(e.files)
        for i, path in moved.items():
            if 0 <= i < len(files):
                files[i] = self.project.relative(path)
        if files == e.files:
            return False
        e.files = files
        return True

    def _tell_relinks(self, outcomes: list[Outcome]) -> None:
        """Say what was re-linked (status bar; kept in relink_log) and, plainly, what could not be
        (a file of the same name with other contents, or none)."""
        notes = [n for o in outcomes if o.error is None for n in (o.notes or [])]
        problems = [p for o in outcomes for p in (o.problems or [])]
        self.relink_log += notes + problems
        if notes:
            self.statusBar().showMessage("; ".join(notes), 30000)
        if problems:
            done = f"Re-linked: {'; '.join(notes)}.\n\n" if notes else ""
            self._error(
                "Some input files were not re-linked",
                done
                + "\n".join(problems)
                + "\n\nThese runs stay marked ⚠ until each is re-linked (Locate input file…) or left "
                "out of the trial with a reason.",
            )

    @Slot(int, object, str)
    def _on_import_failed(self, job_id: int, exc: BaseException, tb: str) -> None:
        if job_id != self._import_job:
            return
        self._import_finished()
        self._error("The import failed", f"{type(exc).__name__}: {exc}", tb)

    def _unique_name(self, base: str) -> str:
        names = {e.name for e in self.project.runs}
        name, i = base, 2
        while name in names:
            name = f"{base} ({i})"
            i += 1
        return name

    def _refresh_runs(self) -> None:
        rows = []
        for e in self.project.runs:
            info = self.run_info.get(id(e)) or RunRow(e.name, e.include, status="not imported")
            info.name, info.include, info.left_out_reason = e.name, e.include, e.left_out_reason
            if self.result is not None and e.include:
                try:
                    info.verdict = self.result.run(e.name).verdict
                except KeyError:
                    info.verdict = None
            rows.append(info)
        self.runs_panel.set_rows(rows)
        if getattr(self, "timeline", None) is not None:
            importing = self._import_job is not None or any(
                r.status == "loading…" for r in self.run_info.values()
            )
            self.timeline.set_project(self.project, self.loaded, importing=importing)
        for a in (self.act_csv, self.act_xlsx):
            a.setEnabled(self.result is not None)
        self._update_protocol_actions()

    @Slot(str, bool)
    def _on_include_changed(self, name: str, include: bool) -> None:
        """The Use box: unticking leaves the run out, which needs a reason (the protocol prints it);
        ticking brings it back (and imports it again if its data could not be used)."""
        e = self.entry(name)
        if e is None or e.include == include:
            return
        if not include:
            if not self.leave_out_run(name):
                self._refresh_runs()  # cancelled: the box is ticked again
            return
        before = self._runs_before()
        e.include, e.left_out_reason = True, ""
        self._push_runs(before, f"use run '{name}' again")
        if id(e) not in self.loaded:
            row = self.run_info.get(id(e))
            if row is not None:
                row.status = "loading…"
            self._load_entries([e])
        self._refresh_runs()
        self._request_analysis()

    def unusable_runs(self) -> list[tuple[RunEntry, str]]:
        """The runs in the trial without data to analyse (input changed, missing, unreadable, import
        cancelled), with why: they would be missing from the verdict."""
        out = []
        for e in self.project.runs:
            if e.include and id(e) not in self.loaded:
                row = self.run_info.get(id(e))
                out.append((e, (row.status if row is not None else "") or "not imported"))
        return out

    @Slot(str)
    def leave_out_run(self, name: str, reason: str | None = None) -> bool:
        """Leave a run out of the trial's verdict, with a reason (asked when not given; required)."""
        e = self.entry(name)
        if e is None:
            return False
        row = self.run_info.get(id(e))
        problem = row.problem if (row is not None and id(e) not in self.loaded) else ""
        if reason is None:
            default = _short_problem(problem) if problem else DEFAULT_LEAVE_OUT_REASON
            reason = dialogs.ask_leave_out_reason(
                self, name, default, f"Cannot be used: {problem}" if problem else ""
            )
        reason = " ".join((reason or "").split())[: dialogs.MAX_REASON]
        if not reason:
            return False
        if not e.include and e.left_out_reason == reason:
            return True
        before = self._runs_before()
        e.include, e.left_out_reason = False, reason
        self._push_runs(before, f"leave out run '{name}'")
        self._refresh_runs()
        self._request_analysis()
        self.statusBar().showMessage(f"{name} left out of the trial: {reason}", 8000)
        return True

    @Slot(str)
    def locate_input(self, name: str, paths: list[str | os.PathLike[str]] | None = None) -> bool:
        """Locate input file…: new paths for the run's inputs, imported in a worker; the same
        contents (SHA-256) are re-linked silently, changed ones only after the user confirms."""
        e = self.entry(name)
        if e is None:
            return False
        if paths is None:
            chosen: list[Path] = []
            for i, stored in enumerate(e.files):
                old = self.project.resolve(stored)
                which = f" (file {i + 1} of {len(e.files)})" if len(e.files) > 1 else ""
                folder = old if old.parent.is_dir() else self.project.folder / old.name
                got = dialogs.get_open_path(
                    self,
                    f"Locate the input of {name}{which}: {old.name}",
                    str(folder),
                    dialogs.RUN_FILE_FILTER,
                )
                if not got:
                    return False
                chosen.append(Path(got))
        else:
            chosen = [Path(p) for p in paths]
        if len(chosen) != len(e.files):
            self._error(
                "Cannot re-link the run", f"{name} has {len(e.files)} input file(s), not {len(chosen)}"
            )
            return False
        options = dict(e.options)

        def work(progress: Progress) -> list[Outcome]:
            progress.report(0, 1, f"importing {name}…")
            o = Outcome(e, name, files=chosen, options=options, relink=True)
            try:
                from ..io.pairing import load_run

                o.loaded = load_run(list(chosen), name=name, **options)
                o.sha256 = [f["sha256"] for f in o.loaded.run.source["files"]]
                o.duration_s, o.samples, o.rate_hz = _summary(o.loaded)
            except (HeadingImportError, OSError, ValueError) as exc:
                o.error, o.details = str(exc), traceback.format_exc()
            return [o]

        row = self.run_info.get(id(e))
        if row is not None and id(e) not in self.loaded:
            row.status = "loading…"
            self._refresh_runs()
        self._start_import(work, f"Re-linking {name}")
        return True

    def locate_all_in_folder(self, folder: str | os.PathLike[str] | None = None) -> bool:
        """Locate all in folder…: look in one folder for every input of the runs that cannot be
        used, by name; a file with the recorded SHA-256 is re-linked, one with other contents is
        named in a message and left alone (Locate input file… takes it after a confirmation)."""
        entries = [e for e in self.project.runs if id(e) not in self.loaded]
        if not entries:
            self.statusBar().showMessage("Every run's input files are in place: nothing to locate", 8000)
            return False
        if folder is None or isinstance(folder, bool):  # triggered(bool) from the action
            folder = dialogs.get_folder(
                self, "Locate all in folder: the folder holding the run files", self._file_folder()
            )
            if not folder:
                return False
        where = Path(folder)
        project = self.project
        jobs = [(e, copy.deepcopy(e)) for e in entries]

        def work(progress: Progress) -> list[Outcome]:
            out = []
            matches = project.locate_in_folder(where, [snap for _, snap in jobs])
            for i, (entry, snapshot) in enumerate(jobs):
                if progress.cancelled:
                    break
                progress.report(i, len(jobs), f"looking for the files of {snapshot.name}…")
                mine = [m for m in matches if m.run == snapshot.name]
                o = Outcome(entry, snapshot.name, moved={}, notes=[], problems=[])
                for m in mine:
                    if m.status == "same":
                        o.moved[m.index] = m.candidate  # type: ignore[index]
                        snapshot.files[m.index] = str(m.candidate)
                        o.notes.append(m.describe())  # type: ignore[union-attr]
                    elif m.status != "present":
                        o.problems.append(m.describe())  # type: ignore[union-attr]
                if not o.moved or o.problems:
                    # Nothing found for this run, or not all of it: it stays as it is.
                    o.moved, o.notes, o.skip = None, [], True
                    out.append(o)
                    continue
                try:
                    o.loaded = project.load_run(snapshot)
                    o.duration_s, o.samples, o.rate_hz = _summary(o.loaded)
                except (HeadingImportError, OSError, ValueError) as exc:
                    o.error, o.details = str(exc), traceback.format_exc()
                out.append(o)
            return out

        self._start_import(work, f"Looking for the input files in {where}")
        return True

    def _finish_relink(self, o: Outcome) -> None:
        e = o.entry
        assert e is not None
        row = self.run_info.get(id(e)) or RunRow(e.name, e.include)
        self.run_info[id(e)] = row
        if o.error is not None or o.loaded is None or o.sha256 is None:
            if id(e) not in self.loaded:
                row.status = row.status if row.status != "loading…" else "not imported"
            self._refresh_runs()
            self._error(f"Cannot use that file for {e.name}", o.error or "no data", o.details)
            return
        files = [str(f) for f in o.files or []]
        changed = [
            (f, old, new) for f, old, new in zip(files, e.sha256, o.sha256, strict=False) if old != new
        ]
        if changed:
            text = "\n".join(
                f"{Path(f).name}: SHA-256 {new[:16]}…, the trial recorded {old[:16]}…"
                for f, old, new in changed
            )
            if not dialogs.confirm_changed_input(
                self, e.name, f"The file you chose is not the one added to {e.name}:\n{text}"
            ):
                if id(e) not in self.loaded and row.status == "loading…":
                    row.status = "not re-linked: the file chosen has other contents"
                self._refresh_runs()
                self.statusBar().showMessage(f"{e.name}: not re-linked", 8000)
                return
        new_files = [self.project.relative(f) for f in files]
        modified = new_files != e.files or list(o.sha256) != e.sha256
        before = self._runs_before()
        e.files, e.sha256 = new_files, list(o.sha256)
        loaded = o.loaded
        if loaded.run.name != e.name:
            loaded = replace(loaded, run=replace(loaded.run, name=e.name))
        self.loaded[id(e)] = loaded
        row.duration_s, row.samples, row.rate_hz, row.status = o.duration_s, o.samples, o.rate_hz, ""
        if modified:
            self._push_runs(before, f"re-link run '{e.name}'")
        self._refresh_runs()
        what = "with its changed contents (new SHA-256 recorded)" if changed else "(same contents)"
        self.statusBar().showMessage(f"{e.name} re-linked to {', '.join(files)} {what}", 10000)

    @Slot(str, str)
    def rename_run(self, old: str, new: str) -> bool:
        e = self.entry(old)
        new = new.strip()
        if e is None or new == old:
            return False
        if not new or self.entry(new) is not None:
            why = "a run needs a name" if not new else f"the trial already has a run named “{new}”"
            self.statusBar().showMessage(f"Cannot rename {old}: {why}", 8000)
            return False
        before = self._runs_before()
        e.name = new
        lr = self.loaded.get(id(e))
        if lr is not None:
            self.loaded[id(e)] = replace(lr, run=replace(lr.run, name=new))
        if self._shown_run == old:
            self._shown_run = new
        self._push_runs(before, f"rename run '{old}' → '{new}'")
        self._refresh_runs()
        self.runs_panel.select(new)
        self._request_analysis()
        return True

    @Slot(list)
    def remove_runs(self, names: list[str]) -> None:
        before = self._runs_before()
        keep = []
        for e in self.project.runs:
            if e.name in names:
                self.loaded.pop(id(e), None)
                self.run_info.pop(id(e), None)
            else:
                keep.append(e)
        if len(keep) != len(self.project.runs):
            gone = [e.name for e in self.project.runs if all(e is not k for k in keep)]
            self.project.runs = keep
            what = f"run '{gone[0]}'" if len(gone) == 1 else f"{len(gone)} runs"
            self._push_runs(before, f"remove {what}")
            self._refresh_runs()
            self._request_analysis()

    @Slot(str, int)
    def move_run(self, name: str, delta: int) -> None:
        runs = self.project.runs
        i = next((k for k, e in enumerate(runs) if e.name == name), None)
        if i is None:
            return
        j = min(max(i + delta, 0), len(runs) - 1)
        if i == j:
            return
        before = self._runs_before()
        runs.insert(j, runs.pop(i))
        self._push_runs(before, f"move run '{name}' {'up' if j < i else 'down'}")
        self._refresh_runs()
        self.runs_panel.select(name)
        self._request_analysis()

    @Slot(str)
    def show_import_report(self, name: str) -> None:
        e = self.entry(name)
        lr = self.loaded.get(id(e)) if e is not None else None
        if lr is None:
            row = self.run_info.get(id(e)) if e is not None else None
            self.statusBar().showMessage(
                f"{name}: {row.status if row and row.status else 'not imported'}", 8000
            )
            return
        dlg = dialogs.ReportDialog(
            self,
            f"Import report — {name}",
            getattr(lr, "report", {}) or {},
            getattr(lr, "alignment", {}) or {},
        )
        dlg.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        dlg.show()

    @Slot(str)
    def _on_run_selected(self, name: str) -> None:
        e = self.entry(name) if name else None
        self.settings_panel.set_excluded_run(e.name if e else None, e.excluded if e else [])
        self._follow_sensor(name)
        self._show_selected_plot()

    def selected_run_name(self) -> str | None:
        return self.runs_panel.selected_name()

    # --- settings and analysis -----------------------------------------------------------------

    @Slot(object)
    def _on_settings_changed(self, settings: Settings) -> None:
        self.results_panel.set_stale(None)
        if settings == self.project.settings and self.result is not None:
            return  # e.g. "0.10" typed over "0.1": nothing to re-analyse, nothing unsaved
        before = self.project.settings
        if self.project.settings is None or settings.norms.sigma_ref != self.project.settings.norms.sigma_ref:
            self.project.meta.sigma_ref_origin = ""  # a known σ_ref typed in is no longer the hat's
        self.project.settings = settings
        self.results_panel.set_stale(None)
        self._push_settings(before, settings)
        # a norm, M, P or the decision rule: the analysis re-evaluates the criteria from its memo
        # (analysis.memo) in milliseconds, so it starts at once, without the debounce that
        # coalesces the keystrokes of a slow re-preparation (issue 26, item 8)
        self._request_analysis(immediate=same_preprocessing(before, settings))

    @Slot(object)
    def _on_settings_invalid(self, error: SettingsError) -> None:
        if self.result is not None:
            self.results_panel.set_stale(
                f"⚠ {field_label(error.field)}: {error.problem}. "
                "The results shown are for the last valid settings."
            )

    @Slot(object)
    def _on_latitude_changed(self, latitude: float | None) -> None:
        # The settings change that follows records it (undo puts both back).
        self.project.meta.latitude = latitude

    @Slot(str, list)
    def _on_excluded_changed(self, name: str, intervals: list[tuple[float, float]]) -> None:
        e = self.entry(name)
        if e is None:
            return
        before = self._runs_before()
        e.excluded = [(float(a), float(b)) for a, b in intervals]
        self._push_runs(before, f"excluded intervals of '{name}'")
        self._request_analysis()

    @Slot(float)
    def _on_trim_dragged(self, seconds: float) -> None:
        self.settings_panel.set_trim(seconds)

    def _analysis_runs(self) -> list[Any]:
        """The included, imported runs with their current names and excluded intervals (cheap:
        dataclasses.replace shares the sample arrays)."""
        runs = []
        for e in self.project.runs:
            lr = self.loaded.get(id(e))
            if e.include and lr is not None:
                runs.append(replace(lr.run, name=e.name, excluded=tuple(tuple(x) for x in e.excluded)))
        return runs

    def _request_analysis(self, *, immediate: bool = False, delay_ms: int | None = None) -> None:
        settings = self.settings_panel.settings()
        runs = self._analysis_runs()
        if settings is None or not runs:
            self.analysis.cancel()
            if not runs:
                self._on_result(None, None)
            return
        self.analysis.analyze = self._analysis_function()
        self.analysis.request(runs, settings, immediate=immediate, delay_ms=delay_ms)

    @Slot(object, object)
    def _on_result(self, result: TrialResult | None, _request: Any) -> None:
        result = self._sensor_view(result)
        self.result = result
        self._clear_analysis_problem()
        self.results_panel.set_result(result)
        self.conformity_panel.set_result(result)
        if self.settings_panel.error is None:
            self.results_panel.set_stale(None)
        self.settings_panel.set_derived(result)
        shown = self.trial_analysis if self.trial_analysis is not None else result
        self.runs_panel.set_verdicts({r.name: r.verdict for r in shown.runs} if shown else {})
        for a in (self.act_csv, self.act_xlsx):
            a.setEnabled(result is not None)
        self._update_protocol_actions()
        self._offer_plan_runs()
        # The plots in their own event: redrawing a multi-million-sample run costs the GUI thread
        # about 0.1 s, and must not add to the table update in one long freeze. The verdict is
        # painted first, at once: the plots' event may come before the window's next paint.
        if result is not None and self.results_panel.isVisible():
            self.results_panel.repaint()
        if not self._plots_pending:
            self._plots_pending = True
            QTimer.singleShot(0, self._update_plots)

    @Slot(object)
    def _on_noise(self, _result: Any) -> None:
        """The runs' noise by time scale arrived after the verdict (issue 25): its warnings join the
        results panel's, and the Noise tab draws it."""
        self.results_panel.refresh_notes()
        if hasattr(self.plot_panel, "noise_updated"):
            self.plot_panel.noise_updated()

    @Slot(str)
    def _on_noise_failed(self, message: str) -> None:
        self.statusBar().showMessage(f"The Allan deviation could not be computed: {message}", 10_000)

    @Slot()
    def _update_plots(self) -> None:
        if hasattr(self.plot_panel, "set_trial"):
            self.plot_panel.set_trial(self.result)
        # The run's plot in one more event of its own: each stays short.
        QTimer.singleShot(0, self._update_run_plot)

    @Slot()
    def _update_run_plot(self) -> None:
        self._plots_pending = False
        self._show_selected_plot()

    @property
    def plots_current(self) -> bool:
        """The plots show the current result (tests wait on this)."""
        return not self._plots_pending

    @Slot(object, object, str)
    def _on_analysis_failed(self, exc: BaseException, _request: Any, tb: str) -> None:
        if isinstance(exc, (AnalysisError, SettingsError, ValueError)):
            # Data that cannot be analysed with these settings (e.g. a trim longer than the run):
            # said where the results are, the last valid result stays.
            self.last_error = str(exc)
            self.results_panel.set_stale(
                f"⚠ Cannot analyse: {exc}. The results shown are the last valid ones."
            )
            self._analysis_message = f"Cannot analyse: {exc}"
            self.statusBar().showMessage(self._analysis_message)  # until the analysis succeeds again
            field = getattr(exc, "field", None) if isinstance(exc, AnalysisError) else None
            cause = getattr(exc, "cause", "") if isinstance(exc, AnalysisError) else ""
            short = f"run '{exc.run}': {cause}" if cause else ""  # type: ignore[attr-defined]
            self.settings_panel.set_analysis_problem(field, str(exc), short)
        else:
            self._error("The analysis failed", f"{type(exc).__name__}: {exc}", tb)

    def _clear_analysis_problem(self) -> None:
        """The settings can be analysed again (or there is nothing to analyse): the field's mark
        and the status bar's message go."""
        if self.settings_panel.analysis_problem is not None:
            self.settings_panel.set_analysis_problem(None, None)
        if self._analysis_message and self.statusBar().currentMessage() == self._analysis_message:
            self.statusBar().clearMessage()
        self._analysis_message = ""

    @Slot(bool)
    def _on_analysis_busy(self, busy: bool) -> None:
        self.analysis_label.setText("analysing…" if busy else "")

    def _show_selected_plot(self) -> None:
        if not hasattr(self.plot_panel, "set_result"):
            return
        name = self.runs_panel.selected_name()
        rr = None
        if self.result is not None and name:
            try:
                rr = self.result.run(name)
            except KeyError:
                rr = None
        diff = getattr(self.plot_panel, "differences", None)
        units = self.result.settings.units if self.result else None
        keep = diff is not None and rr is not None and name == self._shown_run
        view = diff.plot_item.viewRange() if keep else None
        self.plot_panel.set_result(rr, self.result.settings if self.result else None)
        mark_readings(diff, rr, self.result)
        if view is not None and rr is not None and units == self._shown_units:
            # Re-analysis of the run on screen: keep the user's zoom rather than jumping back.
            diff.plot_item.setRange(xRange=view[0], yRange=view[1], padding=0.0)
        elif view is not None and rr is not None:
            # another unit scales every difference: the time span stays, the values are fitted
            # again (the old y-range would show a solid block with the bands off it)
            diff.plot_item.setXRange(*view[0], padding=0.0)
        self._shown_run = name if rr is not None else None
        self._shown_units = units if rr is not None else None
        self.results_panel.highlight_run(self._shown_run)

    def _zoomed_range(self) -> tuple[float, float] | None:
        """The time span on the difference plot when the user zoomed in; None when the whole run shows."""
        diff = getattr(self.plot_panel, "differences", None)
        if diff is None or self.result is None or self._shown_run is None:
            return None
        try:
            pre = self.result.run(self._shown_run).preprocessing
        except KeyError:
            return None
        lo, hi = diff.plot_item.viewRange()[0]
        lo, hi = max(lo, 0.0), min(hi, pre.t_end)
        if hi <= lo or (hi - lo) > 0.9 * max(pre.t_end, 1e-9):
            return None
        return lo, hi

    def plan_trial_dialog(self) -> Any:
        """Tools → Plan a trial…: the planner, pre-filled from the trial's settings and runs (it
        never changes them)."""
        from .plan import open_plan_dialog

        # one planner, of the trial as it is now: runs loaded since the last one are offered
        self._close_plan_dialog()
        settings = self.settings_panel.settings() or self.project.settings
        runs = {r.name: r for r in self._analysis_runs()}
        self.plan_dialog = open_plan_dialog(
            self, settings, runs, self.selected_run_name(), trial_name=self.trial_name()
        )
        return self.plan_dialog

    def _offer_plan_runs(self) -> None:
        """An open planner offers the runs of its trial as they are now (it may have been opened
        while they were still loading)."""
        import shiboken6

        dlg = self.plan_dialog
        if dlg is not None and shiboken6.isValid(dlg):
            dlg.offer_runs({r.name: r for r in self._analysis_runs()})

    def _close_plan_dialog(self) -> None:
        """The planner holds the runs and settings of the trial it was opened for: when another
        trial opens (New, Open, the demo) it closes rather than offer a trial no longer shown."""
        import shiboken6

        dlg, self.plan_dialog = self.plan_dialog, None
        if dlg is not None and shiboken6.isValid(dlg):  # WA_DeleteOnClose: closed by the user already
            dlg.close()

    # --- output --------------------------------------------------------------------------------

    @Slot()
    def copy_table(self) -> None:
        self.results_panel.copy_table()
        self.statusBar().showMessage("Results table copied to the clipboard", 4000)

    @Slot()
    def export_csv(self, path: str | os.PathLike[str] | None = None) -> Path | None:
        return self._export_table(path, "CSV", "CSV files (*.csv)", ".csv")

    @Slot()
    def export_xlsx(self, path: str | os.PathLike[str] | None = None) -> Path | None:
        return self._export_table(path, "Excel workbook", "Excel workbooks (*.xlsx)", ".xlsx")

    def _export_table(
        self, path: str | os.PathLike[str] | None, what: str, file_filter: str, suffix: str
    ) -> Path | None:
        """The results table (the result's frame, with the norms and settings) to a file."""
        if self.result is None:
            return None
        if path is None or isinstance(path, bool):
            base = (
                self.project.path.with_suffix("")
                if self.project.path and not self.is_demo
                else self._file_folder() / "trial"
            )
            path = dialogs.get_save_path(
                self, f"Export the results as {what}", f"{base}-results{suffix}", file_filter
            )
            if not path:
                return None
            if Path(path).suffix.lower() != suffix:
                path = f"{path}{suffix}"  # the format is the menu's, whatever name was typed
        if self._refuse_input(path, f"Cannot write the {what} file"):
            return None
        try:
            out = self.results_panel.write_table(path)
        except (OSError, ValueError) as e:
            msg = _write_message(path, e)
            self._error(f"Cannot write the {what} file", msg, traceback.format_exc())
            return None
        self.statusBar().showMessage(f"Wrote {out}", 5000)
        return out

    @Slot()
    def save_png(self, path: str | os.PathLike[str] | None = None) -> Path | None:
        if not hasattr(self.plot_panel, "save_png"):
            return None
        if path is None or isinstance(path, bool):
            tab = self.plot_panel.tabText(self.plot_panel.currentIndex()).lower().replace(" ", "-")
            run = self.runs_panel.selected_name() or "trial"
            base = self._file_folder()
            path = dialogs.get_save_path(
                self, "Save the plot as PNG", str(base / f"{run}-{tab}.png"), "PNG pictures (*.png)"
            )
            if not path:
                return None
        if self._refuse_input(path, "Cannot write the picture"):
            return None
        try:
            out = self.plot_panel.save_png(path)
        except OSError as e:
            self._error("Cannot write the picture", _write_message(path, e), traceback.format_exc())
            return None
        self.statusBar().showMessage(f"Wrote {out}", 5000)
        return Path(out)

    # --- the test protocol ---------------------------------------------------------------------------

    def _update_protocol_actions(self) -> None:
        """The protocol prints the result on screen: without one, the actions say why they are off;
        with a run that cannot be used they stay on, and say that they will refuse (and why)."""
        have = self.results_panel.result is not None
        bad = [e.name for e, why in self.unusable_runs() if why != LOADING]
        for action, tip in ((self.act_pdf, PDF_TIP), (self.act_print, PRINT_TIP)):
            if have and bad:
                tip = (
                    f"⚠ {', '.join(bad)} cannot be used: re-link the input file or leave the run out "
                    "of the trial before writing the protocol"
                )
            action.setEnabled(have)
            action.setToolTip(tip if have else NO_RESULT_TIP)
            action.setStatusTip(tip if have else NO_RESULT_TIP)
        self._update_coverage_notice()

    def _update_coverage_notice(self) -> None:
        """The results dock's title says when the verdict on screen is over fewer runs than the
        trial has, and why (the big verdict label alone would not)."""
        runs = self.project.runs
        unusable = self.unusable_runs()
        # a run still being imported is not one that cannot be used: no verdict is claimed yet
        loading = [e.name for e, why in unusable if why == LOADING]
        bad = [e.name for e, why in unusable if why != LOADING]
        left = [e.name for e in runs if not e.include]
        title = "Results"
        if loading:
            done = sum(1 for e in runs if e.include and id(e) in self.loaded)
            title = f"Results — loading… ({done} of {done + len(loading)} runs imported)"
            if self.results_panel.result is None:
                self.results_panel.reason_label.setText(
                    f"Loading the runs… ({done} of {done + len(loading)} imported)"
                )
        elif runs and (bad or left):
            n = len(runs) - len(bad) - len(left)
            parts = []
            if bad:
                parts.append(f"{', '.join(bad)} cannot be used")
            if left:
                parts.append(f"{', '.join(left)} left out by the user")
            title = f"Results — ⚠ the verdict covers {n} of {len(runs)} runs ({'; '.join(parts)})"
        self.results_dock.setWindowTitle(title)
        box = self.runs_panel.problem_box
        shown = box.isVisibleTo(self.runs_panel)
        if shown and not getattr(self, "_problem_box_shown", False):
            # Make room for the notice, so that it does not hide the runs it is about.
            self.resizeDocks(
                [self.runs_dock], [self.runs_dock.height() + box.sizeHint().height()], Qt.Orientation.Vertical
            )
        self._problem_box_shown = shown

    def _work_pending(self) -> bool:
        return self._import_job is not None or self.analysis.busy

    def _wait_for_analysis(self, timeout_ms: int = PROTOCOL_WAIT_MS) -> bool:
        """Let an import or analysis in progress finish (events run, user input does not), at most
        timeout_ms; True when nothing is pending any more."""
        if not self._work_pending():
            return True
        self.statusBar().showMessage("Waiting for the analysis to finish before writing the protocol…")
        loop = QEventLoop()  # owned here: gone, with its timers, when this returns
        poll = QTimer(loop)
        poll.setInterval(25)
        deadline = QTimer(loop)
        deadline.setSingleShot(True)
        deadline.setInterval(timeout_ms)

        def check() -> None:
            if not self._work_pending():
                loop.quit()

        poll.timeout.connect(check)
        deadline.timeout.connect(loop.quit)
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:
            poll.start()
            deadline.start()
            loop.exec(QEventLoop.ProcessEventsFlag.ExcludeUserInputEvents)
        finally:
            poll.stop()
            deadline.stop()
            QApplication.restoreOverrideCursor()
            self.statusBar().clearMessage()
        return not self._work_pending()

    def _protocol_note(self, finished: bool) -> tuple[str, bool]:
        """Why the results on screen (which the protocol prints) may not be those of the trial as it
        is now (empty when they are), and whether they are stale."""
        notes = []
        if not finished:
            notes.append(
                "The analysis is still running: the protocol shows the last completed results, "
                "those on screen."
            )
        stale = self.results_panel.stale_label.text().strip().lstrip("⚠").strip()
        if stale:
            notes.append(f"Not for the values typed — {stale}")
        is_stale = bool(notes)
        if self.dirty and self.project.path is not None and not self.is_demo:
            notes.append(
                f"The trial has unsaved changes: save it so that {self.project.path.name}, named in "
                "the protocol, holds them."
            )
        return "\n".join(f"⚠ {n}" for n in notes), is_stale

    def _protocol_summary(self, trial: TrialResult) -> str:
        runs = ", ".join(f"{r.name} {r.verdict.label}" for r in trial.runs)
        n = len(trial.runs)
        text = (
            f"The protocol reports the results on screen — {n} run{'s' if n != 1 else ''}: {runs}; "
            f"overall verdict {trial.verdict.label}."
        )
        try:
            cov = run_coverage(trial, self.project)
        except ReportError:
            return text
        if cov.partial:
            text += f" The verdict covers {cov.analysed} of {cov.total} runs"
            text += f"; left out by the user: {left_out_text(cov.left_out)}." if cov.left_out else "."
        return text

    def _refuse_unusable(self, title: str) -> bool:
        """True (and the user told, with the two ways out) while a run in the trial cannot be used:
        its verdict would be missing from the worst case."""
        bad = self.unusable_runs()
        if not bad:
            return False
        names = ", ".join(e.name for e, _ in bad)
        one = len(bad) == 1
        lines = "\n".join(f"• {e.name}: {short_problem(why, e.name)}" for e, why in bad)
        text = (
            f"{names} {'is' if one else 'are'} in the trial but cannot be used, so the protocol would "
            f"report a verdict without {'it' if one else 'them'}. No protocol was written.\n\n{lines}"
        )
        informative = (
            "Either re-link the run to its input file (Locate input file…; a file with other contents "
            "only after you confirm), or leave it out of the trial with a reason (Leave out of the "
            "trial…): the protocol then lists it on page 1 as left out by the user, with the reason. "
            "Both are in the run's right-click menu in the Runs panel."
        )
        first = bad[0][0].name
        answer = dialogs.ask_unusable(self, title, text, informative, first)
        self.last_error = text
        if answer == "locate":
            self.locate_input(first)
        elif answer == "leave_out":
            self.leave_out_run(first)
        return True

    def _protocol_defaults(self) -> ProtocolInfo:
        """The names remembered from the last protocol, the trial's metadata where they are empty;
        the number and the remarks are this trial's own (never another trial's)."""
        info = ProtocolInfo.from_dict(state.protocol_info())
        meta = self.project.meta
        return replace(
            info,
            protocol_number=meta.protocol_number or "",
            conditions=meta.conditions or "",
            sigma_ref_basis=meta.sigma_ref_basis or "",
            remarks=self._protocol_remarks,
            operator=info.operator or meta.operator or "",
            organisation=info.organisation or meta.organisation or "",
        )

    def _remember_protocol(self, info: ProtocolInfo, page_size: str) -> None:
        d = info.to_dict()
        meta = self.project.meta
        for name in ("operator", "organisation"):
            # Taken over from this trial's metadata: the next trial brings its own.
            if d[name] and d[name] == (getattr(meta, name) or ""):
                d[name] = ""
        state.save_protocol_info(d)
        state.save_protocol_page_size(page_size)
        self._protocol_remarks = info.remarks
        number = info.protocol_number.strip()
        if number != meta.protocol_number:
            before = copy.deepcopy(meta)
            meta.protocol_number = number
            self._push_meta(before, f"protocol number '{number}'" if number else "protocol number removed")
        trial_own = {"conditions": info.conditions.strip(), "sigma_ref_basis": info.sigma_ref_basis.strip()}
        if any(getattr(meta, k) != v for k, v in trial_own.items()):
            before = copy.deepcopy(meta)
            for k, v in trial_own.items():
                setattr(meta, k, v)
            self._push_meta(before, "trial conditions and basis of σ_ref")

    def _ask_protocol(self, title: str, ok_text: str) -> tuple[TrialResult, ProtocolInfo, str, bool] | None:
        """The result to print (the one on screen, after any analysis in progress), the protocol's
        fields and page size from the dialog, and whether that result is stale; None when cancelled."""
        finished = self._wait_for_analysis()
        if self._refuse_unusable(title):
            return None
        trial = self.results_panel.result
        if trial is not None and self.trial_analysis is not None:
            trial = self.trial_analysis  # the protocol in parts: every sensor (report.parts)
        if trial is None:
            self._update_protocol_actions()
            self.statusBar().showMessage("No protocol: there are no results to report", 8000)
            return None
        try:
            run_coverage(trial, self.project)  # said now, not after the user filled in the dialog
        except ReportError as e:
            self._error(title, f"No protocol: {e}.")
            return None
        note, stale = self._protocol_note(finished)
        answer = dialogs.ask_protocol_info(
            self,
            self._protocol_defaults(),
            state.protocol_page_size(),
            title=title,
            ok_text=ok_text,
            summary=self._protocol_summary(trial),
            note=note,
        )
        if answer is None:
            return None
        info, page_size = answer
        self._remember_protocol(info, page_size)
        return trial, info, page_size, stale

    def _protocol_target(self, info: ProtocolInfo) -> str:
        folder = self._file_folder()
        if info.protocol_number.strip():
            name = f"protocol {info.protocol_number.strip()}"
        else:
            stem = self.project.meta.title or (self.project.path.stem if self.project.path else "trial")
            name = f"{stem} protocol"
        name = re.sub(r'[\\/:*?"<>|\x00-\x1f]+', "-", name).strip(" .-") or "protocol"
        return str(folder / f"{name}.pdf")

    def _results_changed(self, trial: TrialResult) -> bool:
        if self.results_panel.result is trial or (trial is not None and trial is self.trial_analysis):
            return False
        self.statusBar().showMessage(
            "The results changed while the dialog was open: nothing written; try again", 10000
        )
        return True

    @Slot()
    def export_protocol(self, path: str | os.PathLike[str] | None = None) -> Path | None:
        """File → Export protocol PDF…: the protocol of the result on screen, written on the GUI
        thread (its plots are pyqtgraph items); a ReportError is shown, never raised."""
        if self._protocol_busy:
            return None
        self._protocol_busy = True
        try:
            asked = self._ask_protocol("Export the test protocol", "Export PDF…")
            if asked is None:
                return None
            trial, info, page_size, stale = asked
            if path is None or isinstance(path, bool):  # triggered(bool) from the action
                path = dialogs.get_save_path(
                    self, "Export the test protocol as PDF", self._protocol_target(info), "PDF files (*.pdf)"
                )
                if not path:
                    return None
            target = Path(path)
            if not target.suffix:
                target = target.with_name(target.name + ".pdf")
            if self._results_changed(trial):
                return None
            self.statusBar().showMessage(f"Writing the protocol {target.name}…")
            QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
            try:
                out = report.write_protocol_pdf(target, trial, self.project, info, page_size)
            except ReportError as e:
                self.statusBar().clearMessage()
                self._error("Cannot write the protocol", str(e))
                return None
            finally:
                QApplication.restoreOverrideCursor()
            pages = pdf_page_count(out)
            count = f" ({pages} page{'s' if pages != 1 else ''})" if pages else ""
            which = " — of the last valid results on screen, not of the values typed" if stale else ""
            self.statusBar().showMessage(f"Protocol written: {out}{count}{which}", 15000)
            return out
        finally:
            self._protocol_busy = False

    @Slot()
    def print_protocol(self) -> bool:
        """File → Print…: the print preview of the same protocol (the same painting routine)."""
        if self._protocol_busy:
            return False
        self._protocol_busy = True
        try:
            asked = self._ask_protocol("Print the test protocol", "Preview…")
            if asked is None:
                return False
            trial, info, page_size, _stale = asked
            if self._results_changed(trial):
                return False
            try:
                dlg = report.make_print_preview(self, trial, self.project, info, page_size)
            except ReportError as e:
                self._error("Cannot print the protocol", str(e))
                return False
            try:
                accepted = dialogs.exec_dialog(dlg) == QDialog.DialogCode.Accepted
                error = getattr(dlg, "protocol_error", None)
                where = dlg.printer().printerName()
            finally:
                dlg.deleteLater()
            if error is not None:
                if isinstance(error, ReportError):
                    self._error("Cannot print the protocol", str(error))
                else:
                    details = "".join(traceback.format_exception(error))
                    self._error("Cannot print the protocol", f"{type(error).__name__}: {error}", details)
                return False
            if accepted:
                self.statusBar().showMessage(
                    f"Protocol sent to the printer{f' {where}' if where else ''}", 10000
                )
            return True
        finally:
            self._protocol_busy = False

    @Slot()
    def show_help(self) -> Any:
        """Help → User guide (F1): the README's user sections in a window (one, raised again)."""
        import shiboken6

        from .help import show_help

        win = self.help_window
        if win is not None and shiboken6.isValid(win):
            win.show()
            win.raise_()
            win.activateWindow()
            return win
        self.help_window = show_help(self)
        return self.help_window

    @Slot()
    def _open_data_folder(self) -> None:
        QDesktopServices.openUrl(QUrl.fromLocalFile(str(state.data_dir())))

    def _error(self, title: str, message: str, details: str = "") -> None:
        self.last_error = message
        dialogs.show_error(self, title, message, details)

    # --- drag and drop -------------------------------------------------------------------------

    def dragEnterEvent(self, event: QDragEnterEvent) -> None:
        md = event.mimeData()
        if md.hasUrls() and any(u.isLocalFile() for u in md.urls()):
            event.acceptProposedAction()
        else:
            event.ignore()

    def dragMoveEvent(self, event: Any) -> None:
        if event.mimeData().hasUrls():
            event.acceptProposedAction()

    def dropEvent(self, event: QDropEvent) -> None:
        paths = [u.toLocalFile() for u in event.mimeData().urls() if u.isLocalFile()]
        if not paths:
            event.ignore()
            return
        event.acceptProposedAction()
        # After the drop returns: the source application is not kept waiting on our dialogs.
        QTimer.singleShot(0, lambda: self.open_paths(paths))

    # --- closing -------------------------------------------------------------------------------

    def closeEvent(self, event: QCloseEvent) -> None:
        if not self._maybe_save():
            event.ignore()
            return
        self._autosave_timer.stop()
        self.analysis.cancel()
        if self._import_job is not None:
            self.tasks.cancel(self._import_job)
        self._save_layout()
        state.clear_recovery(self.window_id)  # a clean end: nothing to recover (only this window's)
        self._release_lock()
        state.release_window(self.window_id)
        event.accept()


def _write_message(path: str | os.PathLike[str], e: BaseException) -> str:
    """A failed write as one line naming the target (the atomic writer's errors name it already,
    and never its hidden temp file)."""
    if isinstance(e, (TargetError, WriteError)):
        return str(e)
    if isinstance(e, OSError):
        return f"{path}: cannot write: {e.strerror or e}"
    return f"{path}: {e}"


def pdf_page_count(path: str | os.PathLike[str]) -> int | None:
    """The page count of a PDF Qt wrote (its page tree's /Count); None when it cannot be read."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    counts = [int(m) for m in re.findall(rb"/Type\s*/Pages\b[^>]*?/Count\s+(\d+)", data)]
    return max(counts) if counts else None


def open_main_window(files: list[str] | None = None, demo: bool = False) -> MainWindow:
    """Create and show the window, offer a recovery, then open the demo or the files."""
    w = MainWindow()
    w.show()
    QApplication.processEvents()
    recovered = w.offer_recovery()
    if not recovered:
        if demo:
            w.open_demo()
        elif files:
            w.open_paths(list(files))
    return w


__all__ = ["MainWindow", "app_icon", "open_main_window"]
