"""Where the window keeps its state between sessions: QSettings (layout, recent files, last norms,
the protocol's fields), the autosave/recovery file and the crash log in the user's data directory.

Tests point every location to a temporary folder (``set_data_dir`` and ``QSettings.setPath``) so a
test run never touches the real home.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from PySide6.QtCore import QSettings, QStandardPaths

from ..atomic import write_text_atomic
from ..io.project import Project, RunEntry, project_from_dict
from ..report.protocol import PAGE_SIZES

APP_NAME = "heading-gui"
ORG_NAME = "heading-gui"
RECOVERY_NAME = "recovery.json"
CRASH_LOG_NAME = "crash.log"
RECOVERY_VERSION = 1
MAX_RECENT = 8
MAX_LOG_BYTES = 1_000_000  # keep the crash log small: it is attached to bug reports by hand

_data_dir_override: Path | None = None


def set_data_dir(path: str | os.PathLike[str] | None) -> None:
    """Redirect the data directory (tests, portable installs); None restores the default."""
    global _data_dir_override
    _data_dir_override = Path(path) if path is not None else None


def data_dir() -> Path:
    """The per-user data directory (QStandardPaths.AppDataLocation), created on first use."""
    if _data_dir_override is not None:
        folder = _data_dir_override
    elif os.environ.get("HEADING_GUI_DATA_DIR"):
        folder = Path(os.environ["HEADING_GUI_DATA_DIR"])
    else:
        loc = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)
        folder = Path(loc) if loc else Path.home() / ".heading-gui"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def qsettings() -> QSettings:
    return QSettings(QSettings.Format.IniFormat, QSettings.Scope.UserScope, ORG_NAME, APP_NAME)


# --- recent files ---------------------------------------------------------------------------------


def recent_files() -> list[str]:
    value = qsettings().value("recent_files", [])
    if isinstance(value, str):  # QSettings returns a bare string for a one-element list in INI files
        value = [value]
    return [str(v) for v in (value or []) if str(v)]


def add_recent_file(path: str | os.PathLike[str]) -> list[str]:
    p = str(Path(path).resolve())
    files = [p] + [f for f in recent_files() if f != p]
    files = files[:MAX_RECENT]
    qsettings().setValue("recent_files", files)
    return files


def clear_recent_files() -> None:
    qsettings().setValue("recent_files", [])


# --- last norms -----------------------------------------------------------------------------------


def save_last_settings(settings_dict: dict[str, Any]) -> None:
    qsettings().setValue("last_settings", json.dumps(settings_dict, allow_nan=False))


def last_settings() -> dict[str, Any] | None:
    raw = qsettings().value("last_settings", "")
    if not raw:
        return None
    try:
        d = json.loads(str(raw))
    except ValueError:
        return None
    return d if isinstance(d, dict) else None


# --- the protocol's fields ------------------------------------------------------------------------

#: Fields of ``report.protocol.ProtocolInfo`` that are not remembered: a date of issue is the day's.
PROTOCOL_NOT_REMEMBERED = ("date_of_issue",)


def save_protocol_info(info_dict: dict[str, Any]) -> None:
    """Remember the export dialog's fields (``ProtocolInfo.to_dict()``) for the next protocol."""
    keep = {
        str(k): str(v)
        for k, v in (info_dict or {}).items()
        if k not in PROTOCOL_NOT_REMEMBERED and v is not None
    }
    qsettings().setValue("protocol/info", json.dumps(keep, ensure_ascii=False))


def protocol_info() -> dict[str, str]:
    """The fields remembered by ``save_protocol_info`` (for ``ProtocolInfo.from_dict``); {} if none."""
    raw = qsettings().value("protocol/info", "")
    if not raw:
        return {}
    try:
        d = json.loads(str(raw))
    except ValueError:
        return {}
    if not isinstance(d, dict):
        return {}
    return {str(k): str(v) for k, v in d.items() if k not in PROTOCOL_NOT_REMEMBERED and v is not None}


def save_protocol_page_size(page_size: str) -> None:
    qsettings().setValue("protocol/page_size", str(page_size))


def protocol_page_size() -> str:
    """The page size chosen last time, A4 when none (or an unknown one) was."""
    value = str(qsettings().value("protocol/page_size", "A4") or "A4")
    return next((p for p in PAGE_SIZES if p.lower() == value.strip().lower()), "A4")


# --- autosave / recovery --------------------------------------------------------------------------


def recovery_path() -> Path:
    return data_dir() / RECOVERY_NAME


def write_recovery(project: Project) -> Path:
    """Write the trial as it is now, input paths made absolute so the recovery file can live anywhere."""
    runs = [replace(e, files=[str(project.resolve(f).resolve()) for f in e.files]) for e in project.runs]
    snapshot = Project(meta=project.meta, runs=runs, settings=project.settings, path=None)
    blob = {
        "recovery_version": RECOVERY_VERSION,
        "written": _dt.datetime.now().isoformat(timespec="seconds"),
        "pid": os.getpid(),
        "project_path": str(project.path) if project.path is not None else None,
        "project": snapshot.to_dict(),
    }
    path = recovery_path()
    write_text_atomic(path, json.dumps(blob, indent=1, ensure_ascii=False, allow_nan=False) + "\n")
    return path


def read_recovery() -> tuple[Project, dict[str, Any]] | None:
    """The trial of a session that did not end cleanly, or None. A broken file is moved aside."""
    path = recovery_path()
    if not path.is_file():
        return None
    try:
        blob = json.loads(path.read_text(encoding="utf-8"))
        project = project_from_dict(blob["project"], path)
    except Exception:  # whatever is wrong with it, a broken recovery file must never stop the start
        _move_aside(path)
        return None
    original = blob.get("project_path")
    project.path = Path(original) if original else None
    if project.path is not None:
        # Store the inputs relative to the original project again, as a normal save would.
        project.runs = [
            RunEntry(
                e.name, [project.relative(f) for f in e.files], e.sha256, e.options, e.excluded, e.include
            )
            for e in project.runs
        ]
    return project, blob


def clear_recovery() -> None:
    try:
        recovery_path().unlink()
    except FileNotFoundError:
        pass


def _move_aside(path: Path) -> None:
    try:
        os.replace(path, path.with_suffix(".broken.json"))
    except OSError:
        pass


# --- crash log ------------------------------------------------------------------------------------


def crash_log_path() -> Path:
    return data_dir() / CRASH_LOG_NAME


def log_crash(details: str) -> Path:
    """Append a traceback to the crash log; the log is rotated once it gets large."""
    path = crash_log_path()
    try:
        if path.is_file() and path.stat().st_size > MAX_LOG_BYTES:
            os.replace(path, path.with_suffix(".log.1"))
        stamp = _dt.datetime.now().isoformat(timespec="seconds")
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(f"--- {stamp} pid {os.getpid()}\n{details.rstrip()}\n\n")
    except OSError:
        pass  # logging must never raise from inside the exception hook
    return path
