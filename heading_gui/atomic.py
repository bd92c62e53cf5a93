"""Atomic file writes: a temp file in the target's folder, flushed, then renamed over the target,
so a crash never leaves half a project, half a protocol or half a JSON.

Every writer of the app goes through ``atomic_writer``, so all refuse the same targets the same
way (a read-only file, a folder, a block device, one of the trial's inputs: ``refuse_inputs``) and
none reports success for a write that failed: the old file stays as it was, and the error names
the target (never the hidden temp file) with the cause in words. A character device or a pipe
(``/dev/null``, ``/dev/stdout``) is written directly: it cannot be renamed over. A symbolic link is
followed: the file it points to is replaced, the link kept.

The temp file is named after the target and the writing process, so a write killed before its
rename leaves a hidden ``.NAME.PID.XXXX.tmp`` that the next write of the same target (or the next
open of a project, or the window's next start for its data folder) removes once that process is
gone.

``save_bytes`` is the compare-and-swap of a project save from several windows: under a lock file
beside the target (created with O_EXCL, held only around the check and the rename), the file is
replaced only if it still holds the bytes the caller last read or wrote, and the identity returned
is that of the bytes written, never of what a read-back would find.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import re
import socket
import stat
import tempfile
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[^.]+\.tmp$")

#: How long a save waits for another process's save of the same file to finish.
SAVE_LOCK_WAIT_S = 10.0
#: A lock of another computer (its process cannot be checked from here) is stale after this long;
#: a save holds its lock only while it hashes and renames one file of at most 50 MB.
STALE_LOCK_S = 120.0
#: A lock file without its owner's line: its writer died between creating and filling it.
STALE_EMPTY_LOCK_S = 2.0


class TargetError(PermissionError):
    """A target that no writer of the app may replace (read-only, a folder, an input...)."""

    def __str__(self) -> str:
        return f"{self.filename}: {self.strerror}"


class WriteError(OSError):
    """A write that failed; ``filename`` is the target, ``strerror`` the cause in words."""

    def __str__(self) -> str:
        return f"{self.filename}: cannot write: {self.strerror}"


class ChangedOnDisk(OSError):
    """``save_bytes``: the file no longer holds what the caller expected; nothing was written."""

    def __init__(self, target: str, what: str, sha256: str | None = None) -> None:
        super().__init__(errno.EEXIST, what, target)
        self.what = what  # "was changed on disk" or "was deleted or moved"
        self.sha256 = sha256  # what the file holds now (None: no file)

    def __str__(self) -> str:
        return f"{self.filename} {self.what}"


@dataclass(frozen=True)
class Written:
    """What a write left in the file: the SHA-256 and size of the bytes written, and the time."""

    sha256: str
    size: int
    mtime_ns: int


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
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


# --- which targets are refused -----------------------------------------------------------------


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name one file: the same device and inode when both exist (so hard links,
    symbolic links and ``../dir/./x`` all count), else the same fully resolved path."""
    try:
        sa, sb = os.stat(a), os.stat(b)
    except OSError:
        pass
    else:
        return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)
    try:
        ra, rb = os.path.realpath(a), os.path.realpath(b)
    except (OSError, ValueError):
        ra, rb = os.path.abspath(a), os.path.abspath(b)
    return os.path.normcase(ra) == os.path.normcase(rb)


def refuse_inputs(
    target: str | os.PathLike[str],
    inputs: Iterable[str | os.PathLike[str]],
    what: str = "an input of the trial",
) -> None:
    """TargetError when ``target`` is one of ``inputs`` (or the same file by another name).

    The one check of every writer (analyze --json/--table, report -o, demo-data, the window's Save
    As and exports): a trial's run files and its project are never replaced by an output.
    """
    for p in inputs:
        if same_file(target, p):
            where = "" if os.fspath(p) == os.fspath(target) else f" ({p})"
            raise TargetError(
                errno.EEXIST,
                f"refusing to overwrite {what}{where}; choose another file name",
                os.fspath(target),
            )


def refuse_same_outputs(targets: Sequence[tuple[str, str | os.PathLike[str]]]) -> None:
    """TargetError when two outputs of one command are the same file: (what, path) pairs, e.g.
    ("--json", "out.csv"), ("--table", "out.csv"); the second would replace the first."""
    for i, (what_a, a) in enumerate(targets):
        for what_b, b in targets[:i]:
            if same_file(a, b):
                raise TargetError(
                    errno.EEXIST,
                    f"{what_a} and {what_b} name the same file: the second output would replace the "
                    "first; give each its own file name",
                    os.fspath(a),
                )


def is_stream(path: str | os.PathLike[str]) -> bool:
    """A character device or a pipe (``/dev/null``, ``/dev/stdout`` in a pipe): written directly."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)


def check_writable(target: Path) -> None:
    """Raise TargetError if ``target`` must not or cannot be written.

    Read-only means no write permission bit at all, checked on the mode and not with access(),
    which always says yes to root: a 0444 file is refused for every user, as a protocol is. A
    character device or a pipe is allowed (written directly); its folder is then not checked.
    """
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise TargetError(exc.errno or errno.EACCES, _cause(exc, target), str(target)) from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise TargetError(errno.EISDIR, "is a folder", str(target))
        if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
            return
        if not stat.S_ISREG(st.st_mode):
            raise TargetError(errno.EACCES, "is not a regular file (a block device or a socket)", str(target))
        if not st.st_mode & 0o222 or not os.access(target, os.W_OK):
            raise TargetError(errno.EACCES, "the file exists and is read-only", str(target))
    folder = _folder(target)
    if not folder.exists():
        raise TargetError(errno.ENOENT, f"the folder {folder} does not exist", str(target))
    if not folder.is_dir():
        raise TargetError(errno.ENOTDIR, f"{folder} is not a folder", str(target))
    if not os.access(folder, os.W_OK | os.X_OK):
        raise TargetError(errno.EACCES, f"no permission to write in the folder {folder}", str(target))


def _folder(target: Path) -> Path:
    return target.parent if str(target.parent) else Path(".")


def _cause(exc: OSError, target: Path) -> str:
    """An OSError of a write as words that name no temp file."""
    code = exc.errno
    folder = _folder(target)
    if code == errno.ENOENT and not folder.is_dir():
        return f"the folder {folder} does not exist"
    if code == errno.ENOTDIR:
        return f"the folder {folder} does not exist (part of its path is a file)"
    if code == errno.EROFS:
        return "the file system is read-only"
    if code in (errno.EACCES, errno.EPERM):
        return f"no permission to write (in the folder {folder})"
    if code == errno.ENOSPC:
        return "No space left on device"
    if code == getattr(errno, "EDQUOT", -1):
        return "disk quota exceeded"
    if code == errno.ENXIO:
        return "no program is reading from this pipe"
    if code == errno.EISDIR:
        return "is a folder"
    return exc.strerror or str(exc)


def _write_error(exc: OSError, target: Path) -> OSError:
    if isinstance(exc, (TargetError, WriteError, ChangedOnDisk)):
        return exc
    return WriteError(exc.errno or errno.EIO, _cause(exc, target), str(target))


# --- writing -------------------------------------------------------------------------------------


def _resolved(path: str | os.PathLike[str]) -> Path:
    """The file a path names: a symbolic link is followed, so the link stays and its file is replaced."""
    target = Path(path)
    if target.is_symlink():
        with contextlib.suppress(OSError, ValueError):
            return Path(os.path.realpath(target))
    return target


@contextlib.contextmanager
def _stream_writer(target: Path, mode: str, encoding: str | None) -> Iterator[IO]:
    """A character device or a pipe, opened as it is: no temp file, no rename, no fsync."""
    flags = os.O_WRONLY | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_BINARY", 0)
    nonblock = getattr(os, "O_NONBLOCK", 0)
    try:
        # Non-blocking open: a pipe nobody reads is an error at once, never a hang.
        fd = os.open(target, flags | nonblock)
        if nonblock:
            os.set_blocking(fd, True)
    except OSError as e:
        raise _write_error(e, target) from None
    try:
        with os.fdopen(fd, mode, encoding=None if "b" in mode else encoding) as fh:
            yield fh
            fh.flush()
    except OSError as e:
        raise _write_error(e, target) from None


@contextlib.contextmanager
def atomic_writer(
    path: str | os.PathLike[str], mode: str = "w", encoding: str | None = "utf-8"
) -> Iterator[IO]:
    with _atomic_writer(_resolved(path), mode, encoding) as fh:
        yield fh


@contextlib.contextmanager
def _atomic_writer(
    target: Path,
    mode: str,
    encoding: str | None,
    commit: Callable[[], contextlib.AbstractContextManager[object]] | None = None,
) -> Iterator[IO]:
    """``commit``: entered around the rename only, once the temp file is written and synced (the
    save lock and its check: held for a rename, never for a write to a slow disk)."""
    check_writable(target)
    if is_stream(target):
        with _stream_writer(target, mode, encoding) as fh:
            yield fh
        return
    folder = _folder(target)
    remove_stale_temps(folder, target.name)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=folder)
    except OSError as e:
        raise _write_error(e, target) from None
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
        with commit() if commit is not None else contextlib.nullcontext():
            os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _write_error(exc, target) from None
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    with atomic_writer(path, "w") as fh:
        fh.write(text)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    with atomic_writer(path, "wb") as fh:
        fh.write(data)


# --- saves from several windows: check and replace as one step -----------------------------------


def save_lock_path(target: str | os.PathLike[str]) -> Path:
    t = Path(target)
    return t.with_name(f".{t.name}.saving")


def _sha256_of(path: Path) -> str | None:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except FileNotFoundError:
        return None
    return h.hexdigest()


def _break_if_stale(lock: Path) -> None:
    """Remove the lock file if its owner is gone; nothing when it is held or already gone.

    A stale lock is moved aside under a unique name, never just deleted: of two processes that
    both find it stale only one moves it, and one that moved a fresh lock by mistake (its owner
    replaced the stale one in between) links it back.
    """
    try:
        st = os.stat(lock)
        with open(lock, encoding="utf-8", errors="replace") as fh:
            owner = fh.read(200).split()
    except OSError:
        return
    age = time.time() - st.st_mtime
    if len(owner) >= 2 and owner[0].isdigit():
        pid, host = int(owner[0]), owner[1]
        stale = not _pid_alive(pid) if host == socket.gethostname() else age > STALE_LOCK_S
    else:
        stale = age > STALE_EMPTY_LOCK_S
    if not stale:
        return
    aside = lock.with_name(f"{lock.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.stale")
    try:
        os.rename(lock, aside)
    except OSError:
        return  # another process moved it first
    try:
        moved = os.stat(aside)
        if (moved.st_dev, moved.st_ino) != (st.st_dev, st.st_ino):
            with contextlib.suppress(OSError):
                os.link(aside, lock)  # a live owner's lock: put it back (never over a new one)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(aside)


@contextlib.contextmanager
def save_lock(target: Path, wait_s: float = SAVE_LOCK_WAIT_S) -> Iterator[None]:
    """Hold ``.NAME.saving`` beside the target (O_EXCL) while checking and replacing it."""
    lock = save_lock_path(target)
    token = f"{os.getpid()} {socket.gethostname()} {uuid.uuid4().hex}\n"
    deadline = time.monotonic() + wait_s
    delay = 0.0005
    while True:
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o644)
        except FileExistsError:
            _break_if_stale(lock)
            if time.monotonic() > deadline:
                raise WriteError(
                    errno.EBUSY,
                    f"another heading-gui is saving it (lock {lock.name}); try again",
                    str(target),
                ) from None
            time.sleep(delay)
            delay = min(delay * 2, 0.02)
            continue
        except OSError as e:
            raise _write_error(e, target) from None
        try:
            os.write(fd, token.encode())
        finally:
            os.close(fd)
        break
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            with open(lock, encoding="utf-8", errors="replace") as fh:
                mine = fh.read(200) == token
            if mine:
                os.unlink(lock)


def save_bytes(path: str | os.PathLike[str], data: bytes, *, expect_sha256: str | None = None) -> Written:
    """Replace ``path`` with ``data`` atomically; with ``expect_sha256``, only if the file still
    holds those bytes (ChangedOnDisk otherwise, and nothing is written).

    The check and the rename are one step for every process that saves through here (the lock
    file); the Written returned is that of ``data``, which the caller keeps as the file's identity.
    """
    target = _resolved(path)

    @contextlib.contextmanager
    def check_and_replace() -> Iterator[None]:
        with save_lock(target):
            if expect_sha256 is not None:
                now = _sha256_of(target)
                if now is None:
                    raise ChangedOnDisk(str(target), "was deleted or moved")
                if now != expect_sha256:
                    raise ChangedOnDisk(str(target), "was changed on disk", now)
            yield

    with _atomic_writer(target, "wb", None, check_and_replace) as fh:
        fh.write(data)
        fh.flush()
        mtime_ns = os.fstat(fh.fileno()).st_mtime_ns  # a rename keeps it
    return Written(hashlib.sha256(data).hexdigest(), len(data), mtime_ns)
