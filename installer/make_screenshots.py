"""Screenshots of the real window for the README's user guide, taken from the running app offscreen.

    uv run python installer/make_screenshots.py [--out resources/docs] [--import-file LOG]

Opens the main window (1600×1000) on the built-in demo trial with fresh preferences in a temporary
folder (as the GUI tests do: nothing in the user's home is read or written), waits for the analysis,
and saves:

    window.png      the whole window, run3 (BAD) selected, Differences tab
    settings.png    the "Norms and settings" panel
    histogram.png   the Histogram tab (run2, UNDECIDED)
    qq.png          the Q-Q tab (run2)
    overview.png    the Overview tab (the whole trial)
    import.png      the import dialog on --import-file (default: the demo's run1.csv; the README's
                    picture shows gpsd's NMEA log rst39.log, two heading channels of one INS)
    protocol-dialog.png  the dialog of File → Export protocol PDF…
    protocol-1.png, protocol-2.png  the first two pages of the test protocol (pdftoppm)

Pictures are stored as 8-bit palette PNGs so that each stays well under 300 KB.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from PySide6.QtCore import QSettings, QStandardPaths, Qt  # noqa: E402
from PySide6.QtGui import QImage, QPixmap  # noqa: E402
from PySide6.QtWidgets import QApplication, QWidget  # noqa: E402

MAX_BYTES = 300_000


def wait(app: QApplication, cond, timeout: float = 60.0, settle: float = 0.3) -> None:
    """Process events until cond() is true, then a little longer so that repaints land."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError("the window did not get ready in time")
        app.processEvents()
        time.sleep(0.02)
    end = time.monotonic() + settle
    while time.monotonic() < end:
        app.processEvents()
        time.sleep(0.02)


def save(pixmap: QPixmap | QImage, path: Path, max_width: int | None = None) -> Path:
    img = pixmap.toImage() if isinstance(pixmap, QPixmap) else pixmap
    if max_width and img.width() > max_width:
        img = img.scaledToWidth(max_width, Qt.TransformationMode.SmoothTransformation)
    # A palette PNG: screenshots of a UI have few colours, and 8 bits keep them small.
    small = img.convertToFormat(QImage.Format.Format_Indexed8, Qt.ImageConversionFlag.ThresholdDither)
    if not small.save(str(path), "PNG", 9):
        raise OSError(f"cannot write {path}")
    if path.stat().st_size > MAX_BYTES:
        img.convertToFormat(QImage.Format.Format_RGB888).save(str(path), "PNG", 9)
    size = path.stat().st_size
    print(
        f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}: {img.width()}×{img.height()}, "
        f"{size / 1000:.0f} kB"
    )
    if size > MAX_BYTES:
        print(f"  warning: larger than {MAX_BYTES // 1000} kB", file=sys.stderr)
    return path


def grab(widget: QWidget) -> QPixmap:
    return widget.grab()


def protocol_pages(out: Path, tmp: Path) -> None:
    if not shutil.which("pdftoppm"):
        print("pdftoppm not found (poppler-utils): protocol pages skipped", file=sys.stderr)
        return
    from heading_gui.cli import main as cli_main

    pdf = tmp / "protocol.pdf"
    if cli_main(["report", str(ROOT / "resources" / "demo" / "demo.hgtrial"), "-o", str(pdf)]) != 0:
        raise RuntimeError("heading-gui report failed")
    subprocess.run(
        ["pdftoppm", "-png", "-r", "80", "-f", "1", "-l", "2", str(pdf), str(tmp / "page")], check=True
    )
    for i, page in enumerate(sorted(tmp.glob("page-*.png")), start=1):
        save(QImage(str(page)), out / f"protocol-{i}.png")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "resources" / "docs")
    ap.add_argument("--import-file", type=Path, default=ROOT / "resources" / "demo" / "run1.csv")
    args = ap.parse_args(argv)
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)

    with tempfile.TemporaryDirectory(prefix="hg-shots-") as tmpdir:
        tmp = Path(tmpdir)
        # Fresh preferences and data folder, never the user's (see tests/conftest.py).
        QStandardPaths.setTestModeEnabled(True)
        (tmp / "qsettings").mkdir()
        QSettings.setPath(QSettings.Format.IniFormat, QSettings.Scope.UserScope, str(tmp / "qsettings"))
        os.environ["HEADING_GUI_DATA_DIR"] = str(tmp / "appdata")

        from heading_gui.ui import app as ui_app
        from heading_gui.ui import dialogs, state
        from heading_gui.ui.mainwindow import MainWindow

        state.set_data_dir(tmp / "appdata")
        qapp = QApplication.instance() or QApplication(["heading-gui"])
        ui_app.configure_application(qapp)

        w = MainWindow(restore_layout=False)
        w.resize(1600, 1000)
        w.show()
        if not w.open_demo():
            raise RuntimeError(f"cannot open the demo: {w.last_error}")
        wait(qapp, lambda: not w.busy and w.result is not None)

        panel = w.plot_panel
        w.runs_panel.select("run3")
        wait(qapp, lambda: not w.busy)
        panel.setCurrentIndex(0)
        wait(qapp, lambda: True)
        save(grab(w), out / "window.png")
        save(grab(w.settings_dock), out / "settings.png")

        w.runs_panel.select("run2")
        wait(qapp, lambda: not w.busy)
        for index, name in ((1, "histogram"), (3, "qq"), (4, "overview")):
            panel.setCurrentIndex(index)
            wait(qapp, lambda: not w.busy)
            save(grab(panel), out / f"{name}.png")

        dlg = dialogs.ImportDialog([args.import_file], w, existing_names=[e.name for e in w.project.runs])
        dlg.show()
        wait(qapp, lambda: dlg.preview_ready, settle=0.5)
        save(grab(dlg), out / "import.png")
        dlg.reject()

        # File → Export protocol PDF… first asks for the protocol's own fields.
        pdlg = dialogs.ProtocolDialog(
            w, w._protocol_defaults(), "A4", summary=w._protocol_summary(w.results_panel.result)
        )
        pdlg.show()
        wait(qapp, lambda: True)
        save(grab(pdlg), out / "protocol-dialog.png")
        pdlg.reject()
        w.dirty = False  # nothing to save: close without asking
        w.close()

        protocol_pages(out, tmp)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
