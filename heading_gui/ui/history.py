"""The main window's undo stack and unsaved-changes mark, as a mixin of ``MainWindow``.

Every change of the trial is a command on one QUndoStack (``undo.py``); Edit → Undo / Redo name it.
The title's ``*`` follows the stack: undoing back to the state last saved (or opened) clears it.
A change made some other way (none should be) marks the trial modified until it is saved.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Any

from PySide6.QtCore import QEvent, QObject, Slot
from PySide6.QtGui import QKeyEvent, QKeySequence, QUndoStack
from PySide6.QtWidgets import QApplication, QComboBox, QLineEdit, QWidget

from ..analysis import Settings
from ..io.project import TrialMeta
from . import state
from .panels import RunRow
from .undo import MetaCommand, RunsCommand, RunState, SettingsCommand, capture_runs, runs_differ

UNDO_LIMIT = 500


class UndoKeys(QObject):
    """Ctrl+Z in a settings field that has nothing of its own to undo (the value came from the
    trial, an undo or a preset) goes to Edit → Undo instead of being swallowed by the field; a
    field with typing of its own undoes that first (and the window's command follows it)."""

    def eventFilter(self, obj: QObject, event: QEvent) -> bool:
        if event.type() != QEvent.Type.ShortcutOverride or not isinstance(obj, QLineEdit):
            return False
        assert isinstance(event, QKeyEvent)
        if event.matches(QKeySequence.StandardKey.Undo) and not obj.isUndoAvailable():
            return True  # not accepted: the window's shortcut fires
        if event.matches(QKeySequence.StandardKey.Redo) and not obj.isRedoAvailable():
            return True
        return False


def route_undo_keys(root: QWidget, owner: QObject) -> UndoKeys:
    keys = UndoKeys(owner)
    edits = list(root.findChildren(QLineEdit))
    edits += [c.lineEdit() for c in root.findChildren(QComboBox) if c.isEditable() and c.lineEdit()]
    for e in set(edits):
        e.installEventFilter(keys)
    return keys


class HistoryMixin:
    """Needs the window's project, loaded, run_info, panels, _request_analysis, _load_entries,
    _refresh_runs, _on_run_selected, _update_title, _schedule_autosave and _autosave_timer."""

    undo_stack: QUndoStack
    _untracked_dirty: bool
    _edit_session: int
    _applying: bool
    project: Any
    loaded: dict[int, Any]
    run_info: dict[int, RunRow]

    def _init_history(self) -> None:
        self.undo_stack = QUndoStack(self)  # type: ignore[arg-type]
        # A removed run's data stay with its command: a limit keeps a long session's memory bounded.
        self.undo_stack.setUndoLimit(UNDO_LIMIT)
        self._untracked_dirty = False
        self._edit_session = 0
        self._applying = False  # an undo or redo is filling the fields: they push nothing
        self.undo_stack.cleanChanged.connect(self._update_dirty)
        self.undo_stack.indexChanged.connect(self._update_dirty)
        app = QApplication.instance()
        if app is not None:
            app.focusChanged.connect(self._on_focus_changed)  # type: ignore[attr-defined]

    def _history_actions(self) -> tuple[Any, Any]:
        """Edit → Undo / Redo: their text names the change ("Undo σ_max 0.1 → 0.13")."""
        self._undo_keys = route_undo_keys(self.settings_panel, self)  # type: ignore[attr-defined,arg-type]
        undo = self.undo_stack.createUndoAction(self, "Undo")  # type: ignore[arg-type]
        undo.setShortcut(QKeySequence(QKeySequence.StandardKey.Undo))
        redo = self.undo_stack.createRedoAction(self, "Redo")  # type: ignore[arg-type]
        redo.setShortcut(QKeySequence(QKeySequence.StandardKey.Redo))
        return undo, redo

    @Slot()
    def _on_focus_changed(self, *_: Any) -> None:
        # Keystrokes merge into one command only while the user stays in the same field.
        self._edit_session += 1

    def _reset_history(self, dirty: bool) -> None:
        """A trial was opened or started: nothing to undo, modified only if it was never saved."""
        self._untracked_dirty = dirty
        self.undo_stack.clear()
        self._update_dirty()

    def _history_saved(self) -> None:
        self._untracked_dirty = False
        self.undo_stack.setClean()
        self._update_dirty()

    def _mark_untracked(self) -> None:
        self._untracked_dirty = True
        self._update_dirty()

    @Slot()
    def _update_dirty(self, *_: Any) -> None:
        dirty = self._untracked_dirty or not self.undo_stack.isClean()
        self.dirty = dirty
        self._update_title()  # type: ignore[attr-defined]
        if dirty:
            self._schedule_autosave()  # type: ignore[attr-defined]
        else:
            # Back at the state on disk (undone to it, or saved): the recovery file is not needed.
            self._autosave_timer.stop()  # type: ignore[attr-defined]
            self._first_unsaved = None
            state.clear_recovery(self.window_id)  # type: ignore[attr-defined]

    # --- recording -------------------------------------------------------------------------------

    def _push_settings(self, before: Settings | None, after: Settings, text: str | None = None) -> None:
        if before is None or before == after or self._applying:
            return
        self.undo_stack.push(SettingsCommand(self, before, after, session=self._edit_session, text=text))

    def _runs_before(self) -> list[RunState]:
        return capture_runs(self)

    def _push_runs(self, before: list[RunState], text: str) -> None:
        if self._applying:
            return
        after = capture_runs(self)
        if runs_differ(before, after):
            self.undo_stack.push(RunsCommand(self, text, before, after))

    def _push_meta(self, before: TrialMeta, text: str) -> None:
        if not self._applying and before != self.project.meta:
            self.undo_stack.push(MetaCommand(self, text, before, self.project.meta))

    # --- restoring -------------------------------------------------------------------------------

    def _apply_settings(self, settings: Settings) -> None:
        """Show and use these exact settings (undo, redo, a preset); the analysis re-runs."""
        self._applying = True
        try:
            self.settings_panel.set_settings(settings, settings.latitude, exact=True)  # type: ignore[attr-defined]
        finally:
            self._applying = False
        self.project.settings = settings
        self.project.meta.latitude = settings.latitude
        self.results_panel.set_stale(None)  # type: ignore[attr-defined]
        self._request_analysis()  # type: ignore[attr-defined]

    def _apply_meta(self, meta: TrialMeta) -> None:
        self.project.meta = copy.deepcopy(meta)
        self._update_title()  # type: ignore[attr-defined]

    def _apply_runs(self, states: list[RunState]) -> None:
        """Put the runs back as they were: the same entries, their fields, their imported data.

        An entry whose inputs do not change keeps the data imported since (an import that finished
        after the command was recorded); one still waiting for its import is imported again.
        """
        w: Any = self
        self._applying = True
        try:
            selected = w.entry(w.runs_panel.selected_name() or "")
            keep = {id(s.entry) for s in states}
            for e in self.project.runs:
                if id(e) not in keep:
                    self.loaded.pop(id(e), None)
                    self.run_info.pop(id(e), None)
            reload = []
            for s in states:
                e = s.entry
                # a run cut from a source is its files and its window and sensor: data imported for
                # another window are not this run's
                same_inputs = (e.files, e.sha256, e.options, e.window, e.sensor) == (
                    s.values["files"],
                    s.values["sha256"],
                    s.values["options"],
                    s.values["window"],
                    s.values["sensor"],
                )
                current = self.loaded.get(id(e)) if same_inputs else None
                for key, value in copy.deepcopy(s.values).items():
                    setattr(e, key, value)
                if s.loaded is not None or current is None:
                    loaded = s.loaded
                    row = (
                        copy.copy(s.row)
                        if s.row is not None
                        else RunRow(e.name, e.include, status="not imported")
                    )
                    self.run_info[id(e)] = row
                    if loaded is None:
                        self.loaded.pop(id(e), None)
                        if e.include and row.status == "loading…":
                            reload.append(e)
                else:
                    loaded = current
                if loaded is not None:
                    if loaded.run.name != e.name:
                        loaded = replace(loaded, run=replace(loaded.run, name=e.name))
                    self.loaded[id(e)] = loaded
            self.project.runs = [s.entry for s in states]
            w._refresh_runs()
            if selected is not None and any(selected is s.entry for s in states):
                w.runs_panel.select(selected.name)
            w._on_run_selected(w.runs_panel.selected_name() or "")
        finally:
            self._applying = False
        if reload:
            w._load_entries(reload)
        w._request_analysis()


__all__ = ["HistoryMixin"]
