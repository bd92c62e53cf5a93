"""Start the window: the QApplication, its names (for QSettings and the data folder), the
exception hook and the main window."""

from __future__ import annotations

import contextlib
import importlib
import sys
import threading
import time
import traceback
from types import TracebackType
from typing import Any

from PySide6.QtCore import QCoreApplication, QThreadPool, QTimer
from PySide6.QtWidgets import QApplication, QWidget

from .._version import __version__
from . import dialogs, state

_in_hook = False


def configure_application(app: QCoreApplication) -> None:
    """Names QSettings and QStandardPaths use, so the preferences and the data folder are per app."""
    app.setApplicationName(state.APP_NAME)
    app.setOrganizationName(state.ORG_NAME)
    app.setApplicationVersion(__version__)
    if isinstance(app, QApplication):
        app.setDesktopFileName("heading-gui")  # Wayland matches the window to the menu entry
        from .mainwindow import app_icon

        app.setWindowIcon(app_icon())


def handle_exception(
    exc_type: type[BaseException], exc: BaseException, tb: TracebackType | None, parent: QWidget | None = None
) -> None:
    """Log an unhandled exception and show it; the application goes on running.

    The trial itself is safe in the recovery file, which is written after every change.
    """
    global _in_hook
    if issubclass(exc_type, KeyboardInterrupt):
        QCoreApplication.quit()
        return
    details = "".join(traceback.format_exception(exc_type, exc, tb))
    log = state.log_crash(details)
    sys.stderr.write(details)
    if _in_hook:  # an error while showing the error: logged, never a dialog loop
        return
    _in_hook = True
    try:
        if parent is None:
            parent = _main_window()
        dialogs.show_error(
            parent,
            "Unexpected error",
            f"An unexpected error occurred: {exc_type.__name__}: {exc}\n\n"
            f"heading-gui goes on running and your trial is autosaved. The details were written to {log}; "
            "please send them with a description of what you were doing.",
            details,
        )
    except Exception:  # the hook must never raise
        sys.stderr.write(traceback.format_exc())
    finally:
        _in_hook = False


def _main_window() -> QWidget | None:
    app = QApplication.instance()
    if not isinstance(app, QApplication):
        return None
    from .mainwindow import MainWindow

    return next((w for w in app.topLevelWidgets() if isinstance(w, MainWindow) and w.isVisible()), None)


def install_excepthook() -> Any:
    """Route unhandled exceptions (also those raised in Qt slots) to handle_exception; returns
    the previous hook."""
    previous = sys.excepthook
    sys.excepthook = handle_exception
    return previous


#: Imported on another core once the window is built: the delimited reader (pyarrow, an eighth of
#: a second, which a text file's import needs first) and pandas (about a second; the results panel
#: shows the result's frame, so the first verdict needs it) at once, scipy.optimize
#: (drift fits, the band factors of uniform models, the hat) only after WARM_UP_LATER_S, since
#: no analysis with the default settings needs it and on two cores its import would slow the first
#: import and analysis by a third (file chosen to verdict on a 12 h CSV: 1.73-1.94 s without it,
#: 1.97-2.64 s with it, measured alternately). An analysis that needs it sooner imports it itself.
#: Not scipy.stats: the normality checks compute their test from the moments
#: (diagnostics.k2_test) and nothing else of the analysis imports it.
WARM_UP_MODULES = ("heading_gui.io.delimited", "pandas")
WARM_UP_LATER = ("scipy.optimize",)
WARM_UP_LATER_S = 15.0
#: the longest the app waits at exit for its background jobs
EXIT_WAIT_MS = 30_000


def _warm_up(later_s: float = WARM_UP_LATER_S) -> None:
    for name in WARM_UP_MODULES:
        with contextlib.suppress(Exception):  # a broken install is reported where the module is used
            importlib.import_module(name)
    time.sleep(later_s)
    for name in WARM_UP_LATER:
        with contextlib.suppress(Exception):
            importlib.import_module(name)


def start_warm_up() -> threading.Thread:
    thread = threading.Thread(target=_warm_up, name="heading-gui warm-up", daemon=True)
    thread.start()
    return thread


def run_gui(files: list[str] | None = None, demo: bool = False) -> int:
    """Entry point of `heading-gui [FILE...] [--demo]`; returns the exit status."""
    app = QApplication.instance()
    if app is None:
        app = QApplication(sys.argv[:1])
    configure_application(app)
    install_excepthook()
    from .mainwindow import open_main_window

    holder: dict[str, Any] = {}

    def build() -> None:
        holder["window"] = open_main_window(list(files or []), demo)
        # After the window, not before: on two cores the imports would hold the GIL against it.
        holder["warm_up"] = start_warm_up()

    # Build the window once the event loop runs, so that the first paint is not delayed by imports.
    QTimer.singleShot(0, build)
    status = int(app.exec())
    # Background jobs still running (the last result's noise: seconds with allantools' first
    # import) end before Python tears Qt down: a pool thread alive then aborts the process.
    QThreadPool.globalInstance().waitForDone(EXIT_WAIT_MS)
    return status
