"""Background work: imports and analyses run in the global QThreadPool, never on the GUI thread.

Worker functions get a ``Progress`` object to report progress and to see whether the user
cancelled. Results come back through queued signals of a QObject that lives on the GUI thread, so
every slot runs there and may touch widgets.

The loader and the analysis cannot be interrupted inside one call, so cancelling takes effect at
the next ``Progress.check()`` (between files, between runs); a cancelled or superseded job's
result is dropped.
"""

from __future__ import annotations

import contextlib
import gc
import threading
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from PySide6.QtCore import QObject, QRunnable, QThreadPool, QTimer, Signal, Slot

from ..analysis import Run, Settings, TrialResult, analyze_trial

ANALYSIS_DEBOUNCE_MS = 150
GC_INTERVAL_MS = 500


class MainThreadGC(QObject):
    """Python's cyclic garbage collector, run on the GUI thread only.

    The automatic collector runs in whichever thread happens to allocate past its threshold, so
    with imports running in pool threads it would sooner or later free a closed window's widgets
    (caught in reference cycles) on a worker thread; shiboken then hands the widget deletion to the
    GUI thread while the worker still holds Qt's object locks, and both threads wait for each other
    forever (seen in the test suite). So automatic collection is switched off and this timer
    collects on the GUI thread, generation by generation, as the automatic collector would.
    """

    _instance: MainThreadGC | None = None

    def __init__(self, interval_ms: int = GC_INTERVAL_MS) -> None:
        super().__init__()
        self.threshold = gc.get_threshold()
        gc.disable()
        self.timer = QTimer(self)
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self.check)
        self.timer.start()

    @classmethod
    def install(cls) -> MainThreadGC:
        """Idempotent; call on the GUI thread before any worker starts."""
        if cls._instance is None:
            cls._instance = cls()
        return cls._instance

    @Slot()
    def check(self) -> None:
        l0, l1, l2 = gc.get_count()
        if l0 > self.threshold[0]:
            gc.collect(0)
            if l1 > self.threshold[1]:
                gc.collect(1)
                if l2 > self.threshold[2]:
                    gc.collect(2)


class Cancelled(Exception):
    """Raised inside a worker function by Progress.check() once the user cancelled."""


class Progress:
    """Handed to a worker function: report(done, total, message) and check() for cancellation."""

    def __init__(self, runner: TaskRunner, job_id: int) -> None:
        self._runner = runner
        self._job_id = job_id
        self._cancel = threading.Event()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def cancel(self) -> None:
        self._cancel.set()

    def check(self) -> None:
        if self._cancel.is_set():
            raise Cancelled()

    def report(self, done: int, total: int, message: str = "") -> None:
        """total <= 0 means 'busy, amount unknown' (an indeterminate progress bar)."""
        self.check()
        self._runner.progress.emit(self._job_id, int(done), int(total), message)


class _Job(QRunnable):
    def __init__(
        self, runner: TaskRunner, job_id: int, fn: Callable[[Progress], Any], progress: Progress
    ) -> None:
        super().__init__()
        self._runner = runner
        self._job_id = job_id
        self._fn = fn
        self._progress = progress
        self.setAutoDelete(True)

    def run(self) -> None:  # runs on a pool thread
        try:
            self._run()
        except RuntimeError as e:
            # the runner (its window) was deleted while the job ran: nobody is left to tell
            if "deleted" not in str(e):
                raise

    def _run(self) -> None:
        try:
            result = self._fn(self._progress)
        except Cancelled:
            self._runner.cancelled.emit(self._job_id)
        except BaseException as e:  # any failure must reach the GUI thread, never kill the pool thread
            self._runner.failed.emit(self._job_id, e, traceback.format_exc())
        else:
            # A function that returns despite a cancel delivers what it has (e.g. the runs imported so far).
            self._runner.done.emit(self._job_id, result)


class TaskRunner(QObject):
    """Submits functions to the global thread pool; one permanent set of signals carries the results.

    The signals belong to this object (GUI thread), not to the short-lived runnables, so queued
    results are never delivered from an object that has already been deleted.
    """

    progress = Signal(int, int, int, str)  # job id, done, total, message
    done = Signal(int, object)  # job id, result
    failed = Signal(int, object, str)  # job id, exception, formatted traceback
    cancelled = Signal(int)

    def __init__(self, parent: QObject | None = None, pool: QThreadPool | None = None) -> None:
        super().__init__(parent)
        MainThreadGC.install()  # before the first worker: see MainThreadGC
        self._pool = pool or QThreadPool.globalInstance()
        self._next_id = 0
        self._active: dict[int, Progress] = {}
        # Registered first, so the job is no longer active when other slots see its result.
        self.done.connect(self._forget_done)
        self.failed.connect(self._forget_failed)
        self.cancelled.connect(self._forget)

    def submit(self, fn: Callable[[Progress], Any]) -> tuple[int, Progress]:
        self._next_id += 1
        job_id = self._next_id
        progress = Progress(self, job_id)
        self._active[job_id] = progress
        self._pool.start(_Job(self, job_id, fn, progress))
        return job_id, progress

    def cancel(self, job_id: int) -> None:
        p = self._active.get(job_id)
        if p is not None:
            p.cancel()

    def is_active(self, job_id: int) -> bool:
        return job_id in self._active

    @property
    def busy(self) -> bool:
        return bool(self._active)

    @Slot(int)
    def _forget(self, job_id: int) -> None:
        self._active.pop(job_id, None)

    @Slot(int, object)
    def _forget_done(self, job_id: int, _result: object) -> None:
        self._active.pop(job_id, None)

    @Slot(int, object, str)
    def _forget_failed(self, job_id: int, _exc: object, _tb: str) -> None:
        self._active.pop(job_id, None)


def _prepare_hidden_plots(result: Any) -> None:
    """The Headings tab's data (both headings with their wrap breaks: four full-size arrays on a
    12 h run) on a pool thread once the verdict is shown, not before it: the tab is drawn only
    when chosen, and by then its data are ready (or made then, on first use)."""
    runs = list(getattr(result, "runs", ()))
    if not runs:
        return

    def work() -> None:
        from .plots import prepare_heading_data

        for r in runs:
            with contextlib.suppress(Exception):  # made (and any error shown) on first use instead
                prepare_heading_data(r)

    QThreadPool.globalInstance().start(work)


@dataclass(frozen=True)
class AnalysisRequest:
    runs: tuple[Run, ...]
    settings: Settings
    generation: int


class AnalysisRunner(QObject):
    """Re-analyses the trial after every change, off the GUI thread.

    Requests are debounced (~150 ms) and coalesced: at most one analysis runs, and while it runs
    only the newest request waits. A result whose request has been superseded is dropped, so the
    screen always ends on the result of the latest settings, and the previous valid result stays
    on screen meanwhile.
    """

    result_ready = Signal(object, object)  # TrialResult, AnalysisRequest
    failed = Signal(object, object, str)  # exception, AnalysisRequest, formatted traceback
    busy_changed = Signal(bool)
    #: the runs' noise by time scale (analysis.noise) was attached to the current result, after it
    #: was shown; noise_failed says why it could not be (the verdict stands either way)
    noise_ready = Signal(object)
    noise_failed = Signal(str)

    def __init__(self, parent: QObject | None = None, delay_ms: int = ANALYSIS_DEBOUNCE_MS) -> None:
        super().__init__(parent)
        self._tasks = TaskRunner(self)
        self._tasks.done.connect(self._on_done)
        self._tasks.failed.connect(self._on_failed)
        self._tasks.cancelled.connect(self._on_cancelled)
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(delay_ms)
        self._delay_ms = delay_ms
        self._timer.timeout.connect(self._start_pending)
        self._noise_tasks = TaskRunner(self)
        self._noise_tasks.done.connect(self._on_noise_done)
        self._noise_tasks.failed.connect(self._on_noise_failed)
        self._noise_jobs: dict[int, tuple[Any, int]] = {}  # job id -> (result, generation)
        self.noise_generation = 0  # the generation whose noise was last delivered (tests wait on it)
        self._generation = 0
        self._pending: AnalysisRequest | None = None
        self._running: tuple[int, AnalysisRequest] | None = None
        self.completed_generation = 0  # the generation of the last result delivered (tests wait on it)
        #: (runs, settings) -> result, in the worker: a trial with several sensors under test sets
        #: its own (ui.sensors.analyzer), which gives a trial.TrialAnalysis
        self.analyze: Callable[[Sequence[Run], Settings], Any] = analyze_trial

    @property
    def busy(self) -> bool:
        return self._running is not None or self._pending is not None

    @property
    def generation(self) -> int:
        return self._generation

    def request(
        self, runs: Sequence[Run], settings: Settings, *, immediate: bool = False, delay_ms: int | None = None
    ) -> int:
        """Analyse runs with settings after the debounce delay (or ``delay_ms``: short for a change
        the analysis answers from its memo in milliseconds, e.g. of a norm)."""
        self._generation += 1
        was_busy = self.busy
        self._pending = AnalysisRequest(tuple(runs), settings, self._generation)
        if not was_busy:
            self.busy_changed.emit(True)
        if immediate:
            self._timer.stop()
            self._start_pending()
        elif delay_ms is not None:
            self._timer.start(max(0, int(delay_ms)))
        else:
            self._timer.start(self._delay_ms)
        return self._generation

    def cancel(self) -> None:
        """Forget pending work (a new trial); a running analysis finishes but its result is dropped."""
        self._generation += 1
        self._pending = None
        self._timer.stop()
        if self._running is None:
            self.busy_changed.emit(False)

    @Slot()
    def _start_pending(self) -> None:
        if self._running is not None or self._pending is None:
            return  # the running job starts the pending one when it finishes
        req = self._pending
        self._pending = None
        analyze = self.analyze

        def work(progress: Progress) -> TrialResult:
            trial = analyze(req.runs, req.settings)
            # The results table shows the result's pandas frame: pandas' first import (about 1 s)
            # happens here, off the GUI thread, not in the table's first update.
            import pandas  # noqa: F401

            from .panels import table_data
            from .plots import prepare_difference_data

            shown = getattr(trial, "sensors", None)  # a trial.TrialAnalysis: each sensor's table
            for t in [s.result for s in shown] if shown else [trial]:
                table_data(t)  # the results table's cells, off the GUI thread
            for r in trial.runs:
                # what the shown plot derives from a result is made here, off the GUI thread; the
                # other tabs' data after the result is on screen (_prepare_hidden_plots)
                prepare_difference_data(r)
            return trial

        job_id, _ = self._tasks.submit(work)
        self._running = (job_id, req)

    def _finish(self, job_id: int) -> AnalysisRequest | None:
        if self._running is None or self._running[0] != job_id:
            return None
        req = self._running[1]
        self._running = None
        if self._pending is not None and not self._timer.isActive():
            self._start_pending()
        if not self.busy:
            self.busy_changed.emit(False)
        return req

    @Slot(int, object)
    def _on_done(self, job_id: int, result: TrialResult) -> None:
        req = self._finish(job_id)
        if req is not None and req.generation == self._generation:
            self.completed_generation = req.generation
            self.result_ready.emit(result, req)
            _prepare_hidden_plots(result)
            self._start_noise(result, req.generation)

    def _start_noise(self, result: Any, generation: int) -> None:
        """The Allan deviation of every run (up to ~0.5 s on a 12 h run) once the verdict is on
        screen: computed on a pool thread, attached on this one (analysis.noise.attach_noise)."""
        from ..analysis.noise import pending_runs, safe_run_noise

        def work(_progress: Progress) -> dict[int, Any]:
            out: dict[int, Any] = {}
            for r in pending_runs(result):
                if generation != self._generation:
                    break  # superseded (the trim being dragged): the next result has its own job
                out[id(r)] = safe_run_noise(r)
            return out

        job_id, _ = self._noise_tasks.submit(work)
        self._noise_jobs[job_id] = (result, generation)

    @Slot(int, object)
    def _on_noise_done(self, job_id: int, noises: Any) -> None:
        from ..analysis.noise import attach_noise

        result, generation = self._noise_jobs.pop(job_id, (None, 0))
        if result is None:
            return
        attach_noise(result, noises)  # also when superseded: the result may still be on screen
        if generation == self._generation:
            self.noise_generation = generation
            self.noise_ready.emit(result)

    @Slot(int, object, str)
    def _on_noise_failed(self, job_id: int, exc: BaseException, _tb: str) -> None:
        _result, generation = self._noise_jobs.pop(job_id, (None, 0))
        if generation == self._generation:
            self.noise_generation = generation
            self.noise_failed.emit(f"{type(exc).__name__}: {exc}")

    @Slot(int, object, str)
    def _on_failed(self, job_id: int, exc: BaseException, tb: str) -> None:
        req = self._finish(job_id)
        if req is not None and req.generation == self._generation:
            self.completed_generation = req.generation
            self.failed.emit(exc, req, tb)

    @Slot(int)
    def _on_cancelled(self, job_id: int) -> None:
        self._finish(job_id)
