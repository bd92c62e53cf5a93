"""Icons of the application's own (resources/icons), where Qt's standard ones would repeat another
action's: Export CSV and Export Excel are not Save (a floppy disk), and must not look like it."""

from __future__ import annotations

from PySide6.QtGui import QIcon
from PySide6.QtWidgets import QStyle, QWidget

from ..resources import resources_dir

EXPORT_CSV = "export-csv.svg"
EXPORT_EXCEL = "export-excel.svg"


def resource_icon(name: str, widget: QWidget, fallback: QStyle.StandardPixmap) -> QIcon:
    """resources/icons/NAME, or the style's `fallback` when the file or the SVG engine is missing."""
    path = resources_dir() / "icons" / name
    if path.is_file():
        icon = QIcon(str(path))
        if not icon.isNull() and not icon.pixmap(16, 16).isNull():
            return icon
    return widget.style().standardIcon(fallback)
