"""Where the window keeps its state between sessions: QSettings (layout, recent files, the
protocol's names), the norm presets, the autosave/recovery files (one per window), the crash log in
the user's data directory, and the project file's lock and identity (who has it open, whether it
changed).

Tests point every location to a temporary folder (``set_data_dir`` and ``QSettings.setPath``) so a
test run never touches the real home.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import socket
import uuid
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from PySide6.QtCore import QLockFile, QSettings, QStandardPaths, QSysInfo

from ..atomic import remove_stale_temps, write_text_atomic
from ..io.hashing import sha256_file
from ..io.project import Project, project_from_dict
from ..report.protocol import PAGE_SIZES

APP_NAME = "heading-gui"
ORG_NAME = "heading-gui"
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
    """The per-user data directory, created on first use: QStandardPaths.AppDataLocation without
    the second "heading-gui" Qt appends (Linux ~/.local/share/heading-gui, Windows
    %APPDATA%\\heading-gui), as the README says."""
    if _data_dir_override is not None:
        folder = _data_dir_override
    elif os.environ.get("HEADING_GUI_DATA_DIR"):
        folder = Path(os.environ["HEADING_GUI_DATA_DIR"])
    else:
        loc = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)
        folder = Path(loc) if loc else Path.home() / ".heading-gui"
        if folder.name == APP_NAME and folder.parent.name == ORG_NAME:
            # Qt appends the organisation and the application name, both "heading-gui": the
            # folder the README names is the parent. Data of versions that used the doubled
            # folder are moved up once, so nothing (recovery files, crash log) is lost.
            folder = folder.parent
            _migrate_doubled(folder / APP_NAME, folder)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _migrate_doubled(old: Path, new: Path) -> None:
    """Move the entries of the old doubled data folder up into ``new``; a name already taken in
    ``new`` stays in ``old`` (never overwritten). Failures leave the old folder as it is."""
    if not old.is_dir():
        return
    try:
        for entry in list(old.iterdir()):
            target = new / entry.name
            if not target.exists():
                os.replace(entry, target)
        old.rmdir()  # only when empty
    except OSError:
        pass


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


# --- the folder of the last file dialog -------------------------------------------------------------


def remember_folder(path: str | os.PathLike[str]) -> None:
    """Remember the folder of a file (or a folder) chosen in a file dialog, for the next one."""
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    if str(folder) not in ("", "."):
        qsettings().setValue("files/last_folder", str(folder.resolve()))


def last_folder() -> Path | None:
    """The folder remembered by ``remember_folder``, if it still exists."""
    raw = str(qsettings().value("files/last_folder", "") or "")
    if not raw:
        return None
    p = Path(raw)
    return p if p.is_dir() else None


# --- the import dialog's grouping of several files --------------------------------------------------


def import_grouping() -> str:
    """The grouping the import dialog used last: "per_file" (default) or "one_run"."""
    value = str(qsettings().value("import/grouping", "per_file") or "per_file")
    return value if value in ("per_file", "one_run") else "per_file"


def save_import_grouping(value: str) -> None:
    if value in ("per_file", "one_run"):
        qsettings().setValue("import/grouping", value)


# --- the protocol's fields ------------------------------------------------------------------------

#: Fields of ``report.protocol.ProtocolInfo`` that are not remembered: a date of issue is the day's,
#: the number and the remarks are one trial's (the number is kept in its metadata).
PROTOCOL_NOT_REMEMBERED = ("date_of_issue", "protocol_number", "remarks", "conditions", "sigma_ref_basis")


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
#
# One recovery file per window (recovery-<window id>.json, the owner's PID and host inside), so that
# a second window's save or clean exit never deletes the recovery of a first one that was killed. On
# start only the files whose owner is gone are offered.

RECOVERY_PREFIX = "recovery-"
LEGACY_RECOVERY = "recovery.json"  # the single file of earlier versions: offered once, like the others

_live_windows: set[str] = set()  # the windows of this process (their recoveries are not crashes)
_default_window: str | None = None


def new_window_id() -> str:
    """A fresh window id, registered as alive in this process until ``release_window``."""
    wid = uuid.uuid4().hex
    _live_windows.add(wid)
    return wid


def release_window(window_id: str) -> None:
    _live_windows.discard(window_id)


def _default_id() -> str:
    """The id used when none is given (tools and tests that write one recovery file)."""
    global _default_window
    if _default_window is None:
        _default_window = new_window_id()
    return _default_window


def recovery_path(window_id: str | None = None) -> Path:
    wid = window_id or _default_id()
    return data_dir() / f"{RECOVERY_PREFIX}{wid}.json"


def write_recovery(
    project: Project, window_id: str | None = None, identity: FileIdentity | None = None
) -> Path:
    """Write the trial as it is now, input paths made absolute so the recovery file can live anywhere.

    identity: the project file as it was when the window opened or last saved it, so that a
    recovered trial still notices at Save a change made to the file on disk since.
    """
    runs = [replace(e, files=[str(project.resolve(f).resolve()) for f in e.files]) for e in project.runs]
    snapshot = Project(
        meta=project.meta, runs=runs, settings=project.settings, path=None, sensors=list(project.sensors)
    )
    wid = window_id or _default_id()
    blob = {
        "recovery_version": RECOVERY_VERSION,
        "written": _dt.datetime.now().isoformat(timespec="seconds"),
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "window": wid,
        "project_path": str(project.path) if project.path is not None else None,
        "project_file": identity.to_dict() if identity is not None else None,
        "project": snapshot.to_dict(),
    }
    path = recovery_path(wid)
    write_text_atomic(path, json.dumps(blob, indent=1, ensure_ascii=False, allow_nan=False) + "\n")
    return path


def read_recovery(path: str | os.PathLike[str] | None = None) -> tuple[Project, dict[str, Any]] | None:
    """The trial in a recovery file (by default this process's default one), or None. A broken file
    is moved aside."""
    path = Path(path) if path is not None else recovery_path()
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
        project.runs = [replace(e, files=[project.relative(f) for f in e.files]) for e in project.runs]
    return project, blob


def recovery_owner_alive(blob: dict[str, Any]) -> bool:
    """Whether the window that wrote a recovery file still runs (its trial is then no crash)."""
    pid = blob.get("pid")
    if not isinstance(pid, int) or isinstance(pid, bool):
        return False
    if pid == os.getpid():
        return blob.get("window") in _live_windows
    host = blob.get("host")
    if isinstance(host, str) and host and host != socket.gethostname():
        return False  # a data folder shared with another computer: its PIDs mean nothing here
    return process_alive(pid)


@dataclass
class Recovery:
    path: Path
    project: Project
    blob: dict[str, Any]

    @property
    def identity(self) -> FileIdentity | None:
        return FileIdentity.from_dict(self.blob.get("project_file"))


def orphaned_recoveries() -> list[Recovery]:
    """The recovery files of windows that are gone (crashed or killed), newest first.

    First the temp files that writes killed before their rename left in the data folder
    (``.recovery-ID.json.PID.XXXX.tmp``) are removed, once their process is gone: each window has
    its own recovery file, so no later write of the same name would ever remove them.
    """
    folder = data_dir()
    remove_stale_temps(folder)
    paths = [*sorted(folder.glob(f"{RECOVERY_PREFIX}*.json")), folder / LEGACY_RECOVERY]
    found = []
    for path in paths:
        if path.name.endswith(".broken.json") or not path.is_file():
            continue
        got = read_recovery(path)
        if got is None or recovery_owner_alive(got[1]):
            continue
        found.append(Recovery(path, *got))
    found.sort(key=lambda r: str(r.blob.get("written", "")), reverse=True)
    return found


def clear_recovery(window_id: str | None = None) -> None:
    """Delete this window's recovery file (never another window's)."""
    discard_recovery(recovery_path(window_id))


def discard_recovery(path: str | os.PathLike[str]) -> None:
    try:
        Path(path).unlink()
    except FileNotFoundError:
        pass


def _move_aside(path: Path) -> None:
    try:
        os.replace(path, path.with_suffix(".broken.json"))
    except OSError:
        pass


def process_alive(pid: int) -> bool:
    """Whether a process with this PID runs on this computer (errs towards alive when unsure)."""
    if pid <= 0:
        return False
    if os.name == "nt":
        return _windows_process_alive(pid)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def _windows_process_alive(pid: int) -> bool:
    import ctypes

    kernel32 = ctypes.WinDLL("kernel32", use_last_error=True)  # type: ignore[attr-defined]
    process_query_limited_information, still_active = 0x1000, 259
    handle = kernel32.OpenProcess(process_query_limited_information, False, pid)
    if not handle:
        return ctypes.get_last_error() == 5  # access denied: it exists
    try:
        code = ctypes.c_ulong()
        if not kernel32.GetExitCodeProcess(handle, ctypes.byref(code)):
            return True
        return code.value == still_active
    finally:
        kernel32.CloseHandle(handle)


# --- the project file on disk: its identity, and who has it open -----------------------------------


@dataclass(frozen=True)
class FileIdentity:
    """The project file as the window last read or wrote it; a change on disk since is a conflict."""

    mtime_ns: int
    size: int
    sha256: str

    def to_dict(self) -> dict[str, Any]:
        return {"mtime_ns": self.mtime_ns, "size": self.size, "sha256": self.sha256}

    @classmethod
    def from_dict(cls, d: Any) -> FileIdentity | None:
        try:
            return cls(int(d["mtime_ns"]), int(d["size"]), str(d["sha256"]))
        except (TypeError, KeyError, ValueError):
            return None

    def same_content(self, other: FileIdentity | None) -> bool:
        """The time stamps may change without the contents (a copy, a touch): the hash decides."""
        return other is not None and other.size == self.size and other.sha256 == self.sha256


def file_identity(path: str | os.PathLike[str]) -> FileIdentity | None:
    """mtime, size and SHA-256 of a file; None when it is missing or unreadable."""
    try:
        st = os.stat(path)
        return FileIdentity(st.st_mtime_ns, st.st_size, sha256_file(path))
    except OSError:
        return None


@dataclass(frozen=True)
class LockHolder:
    pid: int
    host: str

    def describe(self) -> str:
        here = self.host == QSysInfo.machineHostName() or not self.host
        where = "on this computer" if here else f"on the computer {self.host}"
        return f"{where} (process {self.pid})" if self.pid > 0 else where


def lock_path(project_path: str | os.PathLike[str]) -> Path:
    """The lock beside the project (seen by other computers on a shared folder too)."""
    p = Path(project_path).resolve()
    return p.with_name(f".{p.name}.lock")


def _fallback_lock_path(project_path: str | os.PathLike[str]) -> Path:
    """In the data folder, for a project in a folder this user cannot write to."""
    key = hashlib.sha256(os.path.normcase(str(Path(project_path).resolve())).encode("utf-8")).hexdigest()
    folder = data_dir() / "locks"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{key[:32]}.lock"


def _holder(lock: QLockFile) -> LockHolder:
    info = lock.getLockInfo()  # PySide6: (pid, host, application); older bindings prefix a bool
    if isinstance(info, tuple) and len(info) == 4:
        info = info[1:] if info[0] else (0, "", "")
    try:
        pid, host = int(info[0]), str(info[1])
    except (TypeError, ValueError, IndexError):
        pid, host = 0, ""
    return LockHolder(pid, host)


def lock_project(project_path: str | os.PathLike[str]) -> tuple[QLockFile | None, LockHolder | None]:
    """Take the project's lock: (lock, None), or (None, who holds it) when another window has it open.

    A lock left by a process that died (same computer) is stale and taken over (QLockFile checks
    the PID); a lock from another computer is never broken: the user is told and decides.
    """
    for path in (lock_path(project_path), None):
        if path is None:
            try:
                path = _fallback_lock_path(project_path)
            except OSError:
                return None, None  # no place for a lock at all: open without one
        lock = QLockFile(str(path))
        lock.setStaleLockTime(0)  # only a dead owner makes a lock stale, never its age
        if lock.tryLock(0):
            return lock, None
        held = lock.error() == QLockFile.LockError.LockFailedError
        if held or Path(str(path)).exists():  # held, or a lock this user cannot even remove
            return None, _holder(lock)
    return None, None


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
