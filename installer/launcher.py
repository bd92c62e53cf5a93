"""Entry point of the bundled application (PyInstaller runs this file).

Two environment variables let the bundle's test (tests/test_installer.py) and the release CI check
a build from outside; users never set them:

HEADING_GUI_BUNDLE_IMPORTS="mod mod ..."
    Import each module, print ``mod: file`` and exit (status 1 if one is missing). The app imports
    scipy.stats, pandas, python_calamine... lazily where first needed, so a module the spec failed
    to bundle would otherwise show only on the code path that needs it.
HEADING_GUI_EXIT_AFTER_SHOWN=1
    With ``--demo``: print ``window-shown MONOTONIC`` once the window is on screen and
    ``demo-shown MONOTONIC`` once it is painted with the demo's results, then quit. The times are
    ``time.monotonic()``, the system-wide clock the caller reads too, so that caller's launch-to-
    window time includes the whole start of the bundle (bootloader, imports).
"""

import os
import sys
import time

# A workbook's reader process (heading_gui/io/excel_child.py) is this executable again: no -m here.
if sys.argv[1:2] == ["--heading-gui-workbook-reader"]:
    from heading_gui.io.excel_child import main as reader_main

    raise SystemExit(reader_main(sys.argv[2:]))

from heading_gui.cli import main

SHOWN_TIMEOUT_S = 120.0


def check_imports(names: list[str]) -> int:
    import importlib

    status = 0
    for name in names:
        try:
            module = importlib.import_module(name)
        except Exception as exc:
            print(f"{name}: MISSING ({type(exc).__name__}: {exc})", flush=True)
            status = 1
        else:
            print(f"{name}: {getattr(module, '__file__', None) or 'built-in'}", flush=True)
    return status


def exit_after_shown() -> None:
    """Create the application that run_gui then uses, and poll its main window."""
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    app = QApplication(sys.argv[:1])
    start = time.monotonic()
    seen: dict[str, float] = {}

    def poll() -> None:
        window = next((w for w in app.topLevelWidgets() if w.inherits("QMainWindow")), None)
        if window is not None and window.isVisible() and "window" not in seen:
            seen["window"] = time.monotonic()
            print(f"window-shown {seen['window']:.4f}", flush=True)
        # plots_current: the window's own flag that the plots show the current result.
        if "window" in seen and window.result is not None and window.plots_current:
            window.repaint()  # the paint with the results, synchronously, before the time is taken
            print(f"demo-shown {time.monotonic():.4f}", flush=True)
            app.exit(0)
            return
        if time.monotonic() - start > SHOWN_TIMEOUT_S:
            print(f"not shown within {SHOWN_TIMEOUT_S:.0f} s", flush=True)
            app.exit(3)
            return
        QTimer.singleShot(10, poll)

    QTimer.singleShot(0, poll)


if os.environ.get("HEADING_GUI_BUNDLE_IMPORTS"):
    raise SystemExit(check_imports(os.environ["HEADING_GUI_BUNDLE_IMPORTS"].split()))
if os.environ.get("HEADING_GUI_EXIT_AFTER_SHOWN") == "1":
    exit_after_shown()
raise SystemExit(main())
