"""Undo and redo of every change to the trial: settings, runs, excluded intervals, metadata.

A command holds the trial's Qt-free state before and after the change (a ``Settings``, the list of
``RunEntry`` with their fields, the ``TrialMeta``), so undo restores exact values, not what a field
would parse back. The window applies a state (``MainWindow._apply_settings`` / ``_apply_runs`` /
``_apply_meta``); while it does, the fields it fills emit nothing, so an undo never pushes a new
command. A command is pushed after the change was made: its first ``redo`` (which QUndoStack.push
calls) does nothing.

Consecutive edits of one settings field merge into one command (an id per field), as long as the
user stays in that field: one undo takes the field back to its value before the typing began.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, fields
from typing import Any

from PySide6.QtGui import QUndoCommand

from ..analysis import Settings
from ..analysis.units import SYMBOL
from ..io.project import RunEntry, TrialMeta

#: The settings as the user sees them, by the name of the field in the settings panel.
SETTING_LABELS = {
    "units": "units",
    "sigma_max": "σ_max",
    "sigma_ref_max": "σ_ref,max",
    "sigma_ref": "known σ_ref",
    "secant_norms": "X·sec φ norm",
    "latitude": "latitude φ",
    "m": "M",
    "p": "P",
    "ts_model": "TS model",
    "rs_model": "RS model",
    "variant": "variant",
    "trim_start": "stabilization trim",
    "detrend": "drift removal",
    "diagnostics": "assumption checks",
    "risk": "decision risk",
    "decision_rule": "decision rule",
    "risk_limit": "acceptable risk",
    "imo_a424": "IMO A.424(XI) conformity",
}
#: QUndoCommand ids for merging (one per field; -1, the default, never merges).
FIELD_IDS = {name: 1000 + i for i, name in enumerate(SETTING_LABELS)}


def flat_settings(s: Settings) -> dict[str, Any]:
    """A Settings as one level of fields (the norms beside the rest)."""
    d = {k: getattr(s, k) for k in SETTING_LABELS if k not in ("sigma_max", "sigma_ref_max", "sigma_ref")}
    d.update(sigma_max=s.norms.sigma_max, sigma_ref_max=s.norms.sigma_ref_max, sigma_ref=s.norms.sigma_ref)
    return d


def changed_fields(before: Settings, after: Settings) -> list[str]:
    a, b = flat_settings(before), flat_settings(after)
    return [k for k in SETTING_LABELS if a[k] != b[k]]


def show_value(name: str, value: Any, units: str) -> str:
    if value is None:
        return "none" if name != "latitude" else "empty"
    if isinstance(value, bool):
        return "on" if value else "off"
    if name == "units":
        return SYMBOL.get(value, value)
    if isinstance(value, float):
        text = f"{value:.10g}"
        return f"{text} s" if name == "trim_start" else text
    return str(value)


def describe_settings_change(before: Settings, after: Settings) -> str:
    """ "σ_max 0.1 → 0.13", "units ° → ′" (the norms converted with them), "M, P"."""
    names = changed_fields(before, after)
    if not names:
        return "settings"
    if "units" in names:
        names = ["units"]  # the norms were converted with the unit: one change for the user
    if len(names) == 1:
        n = names[0]
        old = show_value(n, flat_settings(before)[n], before.units)
        new = show_value(n, flat_settings(after)[n], after.units)
        return f"{SETTING_LABELS[n]} {old} → {new}"
    return ", ".join(SETTING_LABELS[n] for n in names[:3]) + (" …" if len(names) > 3 else "")


class SettingsCommand(QUndoCommand):
    """A change of the settings (a field typed, a choice made, a norm preset loaded)."""

    def __init__(
        self, window: Any, before: Settings, after: Settings, *, session: int = 0, text: str | None = None
    ) -> None:
        super().__init__()
        self.window = window
        self.before = before
        self.after = after
        self.session = session
        self._fixed_text = text
        names = changed_fields(before, after)
        self._id = FIELD_IDS[names[0]] if (text is None and len(names) == 1) else -1
        self._pushed = False
        self._update_text()

    def _update_text(self) -> None:
        self.setText(self._fixed_text or describe_settings_change(self.before, self.after))

    def id(self) -> int:
        return self._id

    def mergeWith(self, other: QUndoCommand) -> bool:
        if not isinstance(other, SettingsCommand) or other.id() != self._id or other.session != self.session:
            return False
        self.after = other.after
        if self.after == self.before:
            self.setObsolete(True)  # typed back to where it was: nothing left to undo
        self._update_text()
        return True

    def redo(self) -> None:
        if not self._pushed:
            self._pushed = True  # the change is made already: push() only records it
            return
        self.window._apply_settings(self.after)

    def undo(self) -> None:
        self.window._apply_settings(self.before)


@dataclass
class RunState:
    """One run as it was: the live entry (kept alive by the command, so its id stays its own), a
    copy of its fields, its imported data and its row in the runs table."""

    entry: RunEntry
    values: dict[str, Any]
    loaded: Any
    row: Any


def capture_runs(window: Any) -> list[RunState]:
    out = []
    for e in window.project.runs:
        values = {f.name: copy.deepcopy(getattr(e, f.name)) for f in fields(RunEntry)}
        row = window.run_info.get(id(e))
        out.append(RunState(e, values, window.loaded.get(id(e)), copy.copy(row) if row is not None else None))
    return out


def runs_differ(before: list[RunState], after: list[RunState]) -> bool:
    if [id(s.entry) for s in before] != [id(s.entry) for s in after]:
        return True
    return any(a.values != b.values or a.loaded is not b.loaded for a, b in zip(before, after, strict=True))


class RunsCommand(QUndoCommand):
    """A change of the run list or of a run: add, remove, rename, move, leave out, use again,
    re-link, excluded intervals."""

    def __init__(self, window: Any, text: str, before: list[RunState], after: list[RunState]) -> None:
        super().__init__(text)
        self.window = window
        self.before = before
        self.after = after
        self._pushed = False

    def redo(self) -> None:
        if not self._pushed:
            self._pushed = True
            return
        self.window._apply_runs(self.after)

    def undo(self) -> None:
        self.window._apply_runs(self.before)


class MetaCommand(QUndoCommand):
    """A change of the trial's metadata (Trial metadata…, the protocol number)."""

    def __init__(self, window: Any, text: str, before: TrialMeta, after: TrialMeta) -> None:
        super().__init__(text)
        self.window = window
        self.before = copy.deepcopy(before)
        self.after = copy.deepcopy(after)
        self._pushed = False

    def redo(self) -> None:
        if not self._pushed:
            self._pushed = True
            return
        self.window._apply_meta(self.after)

    def undo(self) -> None:
        self.window._apply_meta(self.before)


__all__ = [
    "FIELD_IDS",
    "SETTING_LABELS",
    "MetaCommand",
    "RunState",
    "RunsCommand",
    "SettingsCommand",
    "capture_runs",
    "changed_fields",
    "describe_settings_change",
    "runs_differ",
]
