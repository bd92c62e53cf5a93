"""Shared test setup. Qt runs offscreen, and every location the window writes to (QSettings,
the recovery file, the crash log, the demo copy) points to a per-test temporary folder."""

from __future__ import annotations

import os

# Before any Qt import: the tests never need a display.
os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import pytest


@pytest.fixture
def gui_home(tmp_path_factory, monkeypatch):
    """Isolate the GUI's preferences and data folder in a fresh temporary folder (never the real
    home; not the test's own tmp_path, which stays the test's to list)."""
    from PySide6.QtCore import QSettings, QStandardPaths

    from heading_gui.ui import state

    QStandardPaths.setTestModeEnabled(True)
    home = tmp_path_factory.mktemp("gui_home")
    settings_dir = home / "qsettings"
    data_dir = home / "appdata"
    settings_dir.mkdir()
    QSettings.setPath(QSettings.Format.IniFormat, QSettings.Scope.UserScope, str(settings_dir))
    monkeypatch.setenv("HEADING_GUI_DATA_DIR", str(data_dir))
    state.set_data_dir(data_dir)
    yield data_dir
    state.set_data_dir(None)


@pytest.fixture(autouse=True)
def _isolate_gui_tests(request):
    """Every GUI test module gets the isolated preferences and data folder, asked for or not."""
    if request.module.__name__.rsplit(".", 1)[-1].startswith("test_ui"):
        request.getfixturevalue("gui_home")
    yield
