"""Help → User guide (F1): the README's sections for users, rendered in a window of its own.

The README is the one user guide (the command line, the window, the method): the help page shows
it up to its developers' part, with its pictures (resources/docs/). It is found beside the package
in a checkout, as package data in an installed wheel (heading_gui/README.md) and at the top of the
PyInstaller bundle (installer/heading-gui.spec puts it there).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from PySide6.QtCore import QUrl
from PySide6.QtGui import QDesktopServices
from PySide6.QtWidgets import QDialog, QDialogButtonBox, QTextBrowser, QVBoxLayout, QWidget

from ..resources import resources_dir

#: The README's first section that is not for users: the help page ends before it.
DEVELOPERS_HEADING = "## Development"


def readme_path() -> Path | None:
    """The README shipped with this copy of heading-gui, or None when there is none."""
    here = Path(__file__).resolve().parent.parent  # the heading_gui package
    candidates = [here / "README.md"]  # package data of an installed wheel
    bundle = getattr(sys, "_MEIPASS", None)
    if bundle:
        candidates.append(Path(bundle) / "README.md")
        candidates.append(Path(sys.executable).resolve().parent / "README.md")
    candidates.append(resources_dir().parent / "README.md")  # a checkout
    return next((p for p in candidates if p.is_file()), None)


def user_sections(markdown: str) -> str:
    """The README up to its developers' sections."""
    lines = markdown.splitlines()
    for i, line in enumerate(lines):
        if line.strip() == DEVELOPERS_HEADING:
            lines = lines[:i]
            break
    return "\n".join(lines).rstrip() + "\n"


def _anchor(title: str) -> str:
    """GitHub's anchor of a heading, which the README's own links use ("#importing-runs")."""
    return re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")


class HelpWindow(QDialog):
    """The user guide: a QTextBrowser with the README's user sections as Markdown."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("help_window")
        self.setWindowTitle("heading-gui — user guide")
        self.browser = QTextBrowser()
        self.browser.setOpenLinks(False)  # in-page links jump; the others open in the browser
        self.browser.anchorClicked.connect(self._follow)
        self.path = readme_path()
        if self.path is None:
            self.markdown = (
                "# heading-gui\n\nThe user guide (README.md) is not installed with this copy of "
                "heading-gui. It is in the source repository and in every release archive."
            )
        else:
            self.browser.setSearchPaths([str(self.path.parent)])  # its pictures: resources/docs/…
            self.markdown = user_sections(self.path.read_text(encoding="utf-8", errors="replace"))
        self.browser.setMarkdown(self.markdown)
        self._anchors = {
            _anchor(m.group(1)): m.group(1).strip() for m in re.finditer(r"^#+\s+(.*)$", self.markdown, re.M)
        }
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.close)
        lay = QVBoxLayout(self)
        lay.addWidget(self.browser, 1)
        lay.addWidget(buttons)
        self.resize(900, 720)

    def _follow(self, url: QUrl) -> None:
        if url.scheme() in ("http", "https", "mailto"):
            QDesktopServices.openUrl(url)
            return
        fragment = url.fragment()
        if fragment:
            # Qt names a Markdown heading's anchor by its text: the README links GitHub's form
            title = self._anchors.get(fragment, fragment)
            self.browser.moveCursor(self.browser.textCursor().MoveOperation.Start)
            self.browser.find(title)
            return
        self.browser.setSource(url)


def show_help(parent: QWidget | None) -> HelpWindow:
    """Open the user guide (not modal: the trial stays usable beside it); returns the window."""
    win = HelpWindow(parent)
    win.show()
    win.raise_()
    return win


__all__ = ["HelpWindow", "readme_path", "show_help", "user_sections"]
