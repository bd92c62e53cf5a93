"""The mouse wheel never edits a field the user is not typing in.

Scrolling the settings panel passed the wheel to whatever combo box or spin box was under the
pointer, which changed the drift removal (and the results) with no intent and no notice. The guard
is one application-wide event filter: a wheel event for an unfocused combo or spin box goes to the
scroll area around it instead, so the panel scrolls; once the user has clicked or tabbed into the field, the
wheel works there as usual.
"""

from __future__ import annotations

from PySide6.QtCore import QCoreApplication, QEvent, QObject, Qt
from PySide6.QtWidgets import QAbstractScrollArea, QAbstractSpinBox, QComboBox, QWidget

_GUARDED = (QComboBox, QAbstractSpinBox)


class WheelGuard(QObject):
    def eventFilter(self, obj: QObject, event: QEvent) -> bool:
        if event.type() != QEvent.Type.Wheel or not isinstance(obj, _GUARDED):
            return False
        widget: QWidget = obj  # type: ignore[assignment]
        if widget.hasFocus():
            return False
        # Qt 6 does not propagate a wheel event that was sent rather than spontaneous, so it goes
        # straight to the viewport of the scroll area that holds the field.
        parent = widget.parentWidget()
        while parent is not None and not isinstance(parent, QAbstractScrollArea):
            parent = parent.parentWidget()
        if parent is not None:
            QCoreApplication.sendEvent(parent.viewport(), event)
        return True


_guard: WheelGuard | None = None


def install_wheel_guard(app: QCoreApplication | None = None) -> WheelGuard:
    """Install the guard once on the application (idempotent); returns it."""
    global _guard
    app = app or QCoreApplication.instance()
    if _guard is None:
        _guard = WheelGuard()
    if app is not None and _guard.parent() is not app:
        _guard.setParent(app)
        app.installEventFilter(_guard)
    return _guard


def prefer_click_focus(root: QWidget) -> None:
    """Combo and spin boxes under ``root`` take focus by click or Tab (StrongFocus), never by the
    wheel (WheelFocus, QComboBox's default on some styles), so the guard above always applies."""
    for cls in _GUARDED:
        for w in root.findChildren(cls):
            w.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
