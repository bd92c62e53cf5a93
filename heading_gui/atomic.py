"""Atomic file writes: a temp file in the target's folder, flushed, then renamed over the target,
so a crash never leaves half a project, half a protocol or half a JSON.

Every writer of the app goes through ``atomic_writer``, so all refuse the same targets the same
way (a read-only file, a folder, a device) and none reports success for a write that failed: the
old file stays as it was. The temp file is named after the target and the writing process, so a
save killed before its rename leaves a hidden ``.NAME.PID.XXXX.tmp`` that the next write of the
same target (or the next open of a project) removes once that process is gone.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[^.]+\.tmp$")


class TargetError(PermissionError):
    """A target that no writer of the app may replace (read-only, a folder, a device...)."""


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists (another user's) or cannot tell: keep its file
    return True


def stale_temps(folder: str | os.PathLike[str], name: str | None = None) -> list[Path]:
    """Temp files of killed writes in ``folder`` (of the target ``name`` only, if given)."""
    out = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return out
    for entry in entries:
        m = _TEMP_RE.match(entry.name)
        if m is None or (name is not None and m["name"] != name):
            continue
        if not _pid_alive(int(m["pid"])):
            out.append(Path(entry.path))
    return out


def remove_stale_temps(folder: str | os.PathLike[str], name: str | None = None) -> int:
    """Remove the temp files that writes killed before their rename left behind; their count."""
    removed = 0
    for p in stale_temps(folder, name):
        with contextlib.suppress(OSError):
            p.unlink()
            removed += 1
    return removed


def check_writable(target: Path) -> None:
    """Raise TargetError if ``target`` exists and must not be replaced.

    Read-only means no write permission bit at all, checked on the mode and not with access(),
    which always says yes to root: a 0444 file is refused for every user, as a protocol is.
    """
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return
    except OSError as exc:
        problem = f"cannot check the file: {exc.strerror}"
        raise TargetError(exc.errno or errno.EACCES, problem, str(target)) from None
    if stat.S_ISDIR(st.st_mode):
        raise TargetError(errno.EISDIR, "is a folder", str(target))
    if not stat.S_ISREG(st.st_mode):
        raise TargetError(errno.EACCES, "is not a regular file", str(target))
    if not st.st_mode & 0o222 or not os.access(target, os.W_OK):
        raise TargetError(errno.EACCES, "the file exists and is read-only", str(target))


@contextlib.contextmanager
def atomic_writer(
    path: str | os.PathLike[str], mode: str = "w", encoding: str | None = "utf-8"
) -> Iterator[IO]:
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    check_writable(target)
    remove_stale_temps(folder, target.name)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=folder)
    try:
        # mkstemp creates 0600; give the file the mode a plain open() would (or the replaced file's).
        try:
            mode_bits = os.stat(target).st_mode & 0o7777
        except OSError:
            umask = os.umask(0)
            os.umask(umask)
            mode_bits = 0o666 & ~umask
        os.chmod(tmp, mode_bits)
        with os.fdopen(fd, mode, encoding=None if "b" in mode else encoding) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    with atomic_writer(path, "w") as fh:
        fh.write(text)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    with atomic_writer(path, "wb") as fh:
        fh.write(data)
