"""Norm presets in the window: Edit → Norm presets ▸ Save current… / <names> / Manage…, and
File → New trial from preset ▸ <names>. The file format and its checks are ``io.presets``; the
file lives in the user's data folder (``state.data_dir()``).
"""

from __future__ import annotations

import shutil
from typing import Any

from PySide6.QtCore import Slot
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QHBoxLayout,
    QInputDialog,
    QLabel,
    QLineEdit,
    QListWidget,
    QMenu,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from ..analysis import Settings, SettingsError
from ..analysis.units import SYMBOL
from ..io import presets as io_presets
from ..io.presets import NormPreset, PresetError
from . import dialogs, state


def presets_file() -> Any:
    return io_presets.presets_path(state.data_dir())


def ask_preset_name(parent: QWidget | None, title: str, default: str = "") -> str | None:
    """A preset name typed by the user; None when cancelled. Tests monkeypatch this."""
    text, ok = QInputDialog.getText(
        parent,
        title,
        "Name of the norm preset (e.g. IMO A.424 gyrocompass):",
        QLineEdit.EchoMode.Normal,
        default,
    )
    return text if ok else None


class ManagePresetsDialog(QDialog):
    """The saved presets: rename or delete them (each change is written at once)."""

    def __init__(self, parent: QWidget | None, owner: Any) -> None:
        super().__init__(parent)
        self.owner = owner
        self.setWindowTitle("Norm presets")
        self.setMinimumWidth(460)
        self.list = QListWidget()
        self.details = QLabel("")
        self.details.setWordWrap(True)
        self.rename_button = QPushButton("Rename…")
        self.delete_button = QPushButton("Delete")
        self.rename_button.clicked.connect(self._rename)
        self.delete_button.clicked.connect(self._delete)
        self.list.currentRowChanged.connect(self._show)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.reject)
        row = QHBoxLayout()
        row.addWidget(self.rename_button)
        row.addWidget(self.delete_button)
        row.addStretch(1)
        lay = QVBoxLayout(self)
        lay.addWidget(QLabel(f"Saved in {presets_file()}"))
        lay.addWidget(self.list)
        lay.addWidget(self.details)
        lay.addLayout(row)
        lay.addWidget(buttons)
        self._fill()

    def _fill(self, select: str | None = None) -> None:
        self.list.clear()
        names = [p.name for p in self.owner.norm_presets()]
        self.list.addItems(names)
        if names:
            self.list.setCurrentRow(names.index(select) if select in names else 0)
        for b in (self.rename_button, self.delete_button):
            b.setEnabled(bool(names))
        if not names:
            self.details.setText("No preset saved yet: Edit → Norm presets → Save current norms as preset…")

    def selected(self) -> str | None:
        item = self.list.currentItem()
        return item.text() if item is not None else None

    @Slot(int)
    def _show(self, _row: int) -> None:
        name = self.selected()
        preset = io_presets.find(self.owner.norm_presets(), name) if name else None
        self.details.setText(describe_preset(preset) if preset else "")

    @Slot()
    def _rename(self) -> None:
        name = self.selected()
        if name is None:
            return
        new = ask_preset_name(self, "Rename the norm preset", name)
        if new is not None and self.owner.rename_norm_preset(name, new):
            self._fill(" ".join(new.split()))

    @Slot()
    def _delete(self) -> None:
        name = self.selected()
        if name is not None and dialogs.ask_yes_no(self, "Delete the norm preset", f"Delete “{name}”?"):
            self.owner.delete_norm_preset(name)
            self._fill()


def describe_preset(p: NormPreset) -> str:
    v = p.values
    ref = "= σ_ref,max" if v["sigma_ref"] is None else f"{v['sigma_ref']:.10g}"
    sec = " (X·sec φ)" if v["secant_norms"] else ""
    return (
        f"σ_max {v['sigma_max']:.10g}{sec}, σ_ref,max {v['sigma_ref_max']:.10g}, known σ_ref {ref} "
        f"[{SYMBOL.get(v['units'], v['units'])}]; M {v['m']:.10g}, P {v['p']:.10g}; "
        f"TS {v['ts_model']}, RS {v['rs_model']}; "
        f"variant {v['variant']}; decision rule {v['decision_rule']}"
    )


class PresetMixin:
    """Norm presets for MainWindow (needs project, settings_panel, undo_stack, _push_settings,
    _apply_settings, _error, statusBar, new_trial)."""

    _preset_problems: list[str]

    def _build_preset_menus(self, edit_menu: QMenu, file_menu: QMenu, before: Any) -> None:
        w: Any = self
        self.presets_menu = QMenu("Norm &presets", w)
        self.presets_menu.setToolTipsVisible(True)
        self.presets_menu.aboutToShow.connect(self._fill_presets_menu)
        edit_menu.addSeparator()
        edit_menu.addMenu(self.presets_menu)
        self.new_from_preset_menu = QMenu("New trial from &preset", w)
        self.new_from_preset_menu.aboutToShow.connect(self._fill_new_from_preset_menu)
        file_menu.insertMenu(before, self.new_from_preset_menu)
        self._preset_problems = []
        self._fill_presets_menu()
        self._fill_new_from_preset_menu()

    def norm_presets(self) -> list[NormPreset]:
        """The presets saved (a damaged file: said in the status bar, none used from it)."""
        w: Any = self
        try:
            found, problems = io_presets.read_presets(presets_file())
        except PresetError as e:
            self._preset_problems = [str(e)]
            w.statusBar().showMessage(f"Norm presets: {e}", 15000)
            return []
        self._preset_problems = problems
        if problems:
            w.statusBar().showMessage(f"Norm presets left out: {'; '.join(problems)}", 15000)
        return found

    @Slot()
    def _fill_presets_menu(self) -> None:
        m = self.presets_menu
        m.clear()
        save = m.addAction("&Save current norms as preset…")
        save.setToolTip("Keep these norms (σ, M, P, models, units, variant, X·sec φ) under a name for reuse")
        save.triggered.connect(lambda _=False: self.save_norm_preset())
        m.addSeparator()
        found = self.norm_presets()
        for p in found:
            a = m.addAction(p.name)
            a.setToolTip(f"Load into this trial: {describe_preset(p)}")
            a.triggered.connect(lambda _=False, name=p.name: self.load_norm_preset(name))
        if not found:
            a = m.addAction(
                "(no preset saved)" if not self._preset_problems else "(the preset file cannot be read)"
            )
            a.setEnabled(False)
        m.addSeparator()
        m.addAction("&Manage presets…", self.manage_norm_presets)

    @Slot()
    def _fill_new_from_preset_menu(self) -> None:
        w: Any = self
        m = self.new_from_preset_menu
        m.clear()
        found = self.norm_presets()
        for p in found:
            a = m.addAction(p.name)
            a.setToolTip(describe_preset(p))
            a.triggered.connect(lambda _=False, name=p.name: w.new_trial(name))
        if not found:
            a = m.addAction("(no preset saved: Edit → Norm presets)")
            a.setEnabled(False)

    def _write_presets(self, presets: list[NormPreset]) -> bool:
        w: Any = self
        path = presets_file()
        try:
            if self._preset_problems and path.is_file():
                # Presets this version could not read are not lost by the rewrite.
                shutil.copy2(path, path.with_suffix(".broken.json"))
            io_presets.write_presets(path, presets)
        except (OSError, ValueError) as e:
            w._error("Cannot save the norm presets", f"{path}: {e}")
            return False
        self._preset_problems = []
        return True

    def save_norm_preset(self, name: str | None = None) -> bool:
        """Edit → Norm presets → Save current…: the norms in force under a name (asked)."""
        w: Any = self
        settings = w.settings_panel.settings()
        if settings is None:
            return False
        if name is None:
            name = ask_preset_name(w, "Save the norms as a preset")
            if name is None:
                return False
        try:
            preset = io_presets.preset_from_settings(name, settings)
        except ValueError as e:
            w._error("Cannot save the norm preset", str(e))
            return False
        found = self.norm_presets()
        old = io_presets.find(found, preset.name)
        if old is not None:
            if not dialogs.ask_yes_no(w, "Replace the norm preset", f"Replace the preset “{old.name}”?"):
                return False
            found = [preset if p is old else p for p in found]
        else:
            found.append(preset)
        if not self._write_presets(found):
            return False
        w.statusBar().showMessage(f"Norm preset “{preset.name}” saved", 8000)
        return True

    def _preset_settings(self, name: str, base: Settings) -> tuple[Settings, bool] | None:
        """base with the preset applied, and whether its X·sec φ form still waits for a latitude."""
        w: Any = self
        preset = io_presets.find(self.norm_presets(), name)
        if preset is None:
            w._error("Cannot load the norm preset", f"There is no preset “{name}” in {presets_file()}")
            return None
        try:
            return preset.apply(base), False
        except SettingsError as e:
            if e.field == "latitude" and preset.values.get("secant_norms"):
                rest = {k: v for k, v in preset.values.items() if k != "secant_norms"}
                return base.with_changes(**rest, secant_norms=False), True
            w._error("Cannot load the norm preset", f"{preset.name}: {e.field}: {e.problem}")
            return None

    def load_norm_preset(self, name: str) -> bool:
        """Load a preset's norms into this trial (one command: Undo takes the trial's back)."""
        w: Any = self
        base = w.project.settings or w.settings_panel.settings()
        if base is None:
            return False
        got = self._preset_settings(name, base)
        if got is None:
            return False
        settings, secant_pending = got
        w._apply_settings(settings)
        w._push_settings(base, settings, text=f"load norm preset '{name}'")
        if secant_pending:
            w.settings_panel.secant.setChecked(True)  # the latitude field then asks for the latitude
        w.statusBar().showMessage(f"Norm preset “{name}” loaded", 8000)
        return True

    def rename_norm_preset(self, old: str, new: str) -> bool:
        w: Any = self
        found = self.norm_presets()
        preset = io_presets.find(found, old)
        try:
            name = io_presets.check_name(new)
        except ValueError as e:
            w._error("Cannot rename the norm preset", str(e))
            return False
        clash = io_presets.find(found, name)
        if preset is None or (clash is not None and clash is not preset):
            w._error("Cannot rename the norm preset", f"There is a preset named “{name}” already")
            return False
        found = [NormPreset(name, p.values) if p is preset else p for p in found]
        return self._write_presets(found)

    def delete_norm_preset(self, name: str) -> bool:
        found = self.norm_presets()
        preset = io_presets.find(found, name)
        if preset is None:
            return False
        return self._write_presets([p for p in found if p is not preset])

    @Slot()
    def manage_norm_presets(self) -> None:
        dlg = ManagePresetsDialog(self, self)  # type: ignore[arg-type]
        dialogs.exec_dialog(dlg)
        dlg.deleteLater()


__all__ = ["ManagePresetsDialog", "PresetMixin", "ask_preset_name", "describe_preset", "presets_file"]
