"""Workbooks are parsed in a reader process of their own, with hard memory and time limits.

What a workbook costs once parsed cannot be told from its bytes: a 16 MB .xlsx holding 62 million
shared strings unpacks to 1 GB at a ratio of 65, which is plausible, and then makes calamine
allocate 6.5 GB or more; calamine (Rust) aborts its process when an allocation fails, it raises
nothing Python could catch. In the window that would be every unsaved edit. So the parse (calamine
and the column logic of ``excel``) runs in a child process, and whatever happens there, the app gets
a HeadingImportError naming the file and the limit:

* memory: on Linux and macOS the child limits its own address space (RLIMIT_AS) to
  ``memory_bytes`` once its modules are imported. Windows has no such limit, and macOS does not
  enforce it: there the parent polls the child's memory (committed, or its footprint) and kills it
  above ``memory_bytes`` (``_run``). Python's MemoryError and calamine's "memory allocation of N
  bytes failed" abort both read as this limit.
* time: the parent kills the child after ``seconds``; the child also limits its CPU time
  (RLIMIT_CPU), and on Linux dies with its server, in case the parent is gone.
* a crash (a signal, an abort, an exit without a result) is reported as such, with the last line
  the child wrote to stderr.

Nothing is unpickled. The parent writes the bytes it read (and hashed) to a private temporary
folder and a JSON request to the reader's stdin; the child parses that copy, never the file again,
and writes ``result.json`` and the channels as ``.npy`` arrays, which the parent loads with
``allow_pickle=False`` and checks (float64, one dimension, the lengths the JSON says).

Starting a reader takes about a second (numpy, pyarrow, calamine and the readers), as long as a
100 000-row workbook takes to parse. On POSIX one reader, started with the first workbook, imports
all that once and forks a child per request (``_serve``: a few milliseconds). On Windows, where
nothing forks, each read has a process of its own, started ahead after the previous read (a
"spare", waiting on its stdin); there the first read pays for the start, and reads in quick
succession for theirs.

Limits (README, "Limits"): ``MEMORY_BYTES`` and ``SECONDS``; the environment variables
``HEADING_GUI_WORKBOOK_MEMORY_MB`` and ``HEADING_GUI_WORKBOOK_SECONDS`` set others.
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from heading_gui.io.model import Channel, FileImport, HeadingImportError, RejectCounter

#: The reader's address space (Linux, macOS) or committed memory (Windows), its imports included
#: (0.4 GB of address space): a full sheet of 1 048 576 rows x 8 columns of numbers fits (README).
MEMORY_BYTES = 1_500_000_000
#: Wall-clock time of one workbook's parse, the reader's start included.
SECONDS = 120.0
MEMORY_ENV = "HEADING_GUI_WORKBOOK_MEMORY_MB"
SECONDS_ENV = "HEADING_GUI_WORKBOOK_SECONDS"
#: A test sets it to make the reader misbehave (abort, crash, memory, hang, garbage, pickle); it is
#: honoured only in a process that imported pytest.
TEST_ENV = "HEADING_GUI_TEST_CHILD"
#: The argument that makes the bundled executable (PyInstaller, no ``-m``) a reader process.
FROZEN_FLAG = "--heading-gui-workbook-reader"

_INPUT = "workbook.bin"
_RESULT = "result.json"
_STDERR = "stderr.txt"
_EXIT_MEMORY = 86  # not 3: what abort() exits with on Windows
_MAX_RESULT_BYTES = 64 << 20
_MAX_REQUEST_BYTES = 1 << 20
_WATCH_S = 0.05
_STDERR_TAIL = 64 << 10
_ALLOC_FAILED = "memory allocation of"  # Rust's message before it aborts


@dataclass(frozen=True)
class ReaderLimits:
    """The limits of one workbook's reader process. ``watchdog``: poll the child's memory from the
    parent (None: where RLIMIT_AS does not hold, Windows and macOS); ``address_space``: the child
    limits its own address space where it can (tests turn it off to test the watchdog alone)."""

    memory_bytes: int = MEMORY_BYTES
    seconds: float = SECONDS
    watchdog: bool | None = None
    address_space: bool = True


def default_limits() -> ReaderLimits:
    """``ReaderLimits`` with the environment's overrides (bad values are ignored)."""
    memory, seconds = MEMORY_BYTES, SECONDS
    with contextlib.suppress(KeyError, ValueError):
        mb = float(os.environ[MEMORY_ENV])
        if math.isfinite(mb) and mb >= 100:
            memory = int(mb * 1e6)
    with contextlib.suppress(KeyError, ValueError):
        s = float(os.environ[SECONDS_ENV])
        if math.isfinite(s) and s > 0:
            seconds = s
    return ReaderLimits(memory, seconds)


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB" if n >= 1e9 else f"{n / 1e6:,.0f} MB"


# ---------------------------------------------------------------------------------------------
# the parent: reader processes


def _command(mode: str) -> tuple[list[str], dict[str, str]]:
    env = dict(os.environ)
    # Allocators and thread pools that reserve address space they never use would eat into
    # RLIMIT_AS: pyarrow's mimalloc reserves 1 GiB at its first allocation, glibc an arena per
    # thread, BLAS and Arrow a thread (and its stack) per core.
    env.update(
        ARROW_DEFAULT_MEMORY_POOL="system",
        MALLOC_ARENA_MAX="2",
        OMP_NUM_THREADS="1",
        OPENBLAS_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
    )
    env.pop("PYTHONFAULTHANDLER", None)  # its dump would bury the reader's own last words
    if getattr(sys, "frozen", False):
        return [sys.executable, FROZEN_FLAG, mode], env
    # -P: not the current folder first on sys.path. The heading_gui the parent runs: from where it
    # was imported, when that is not on the path anyway (a source tree run from its folder).
    root = str(Path(__file__).resolve().parents[2])
    if root not in {os.path.abspath(p) for p in sys.path if p}:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return [sys.executable, "-P", "-m", "heading_gui.io.excel_child", mode], env


class _Process:
    """A reader process: ``--serve`` (POSIX: it forks one child per request) or ``--once`` (one
    request, then it exits: Windows, where nothing forks). Started ahead, it imports its modules
    and waits on its stdin."""

    def __init__(self, mode: str) -> None:
        self.stderr: BinaryIO = tempfile.TemporaryFile()
        cmd, env = _command(mode)
        try:
            self.proc = subprocess.Popen(
                cmd,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=self.stderr,
                env=env,
                close_fds=True,
                creationflags=getattr(subprocess, "CREATE_NO_WINDOW", 0),
            )
        except BaseException:
            self.stderr.close()
            raise

    def alive(self) -> bool:
        return self.proc.poll() is None

    def send(self, msg: dict[str, Any], *, last: bool = False) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(msg).encode() + b"\n")
        self.proc.stdin.flush()
        if last:
            self.proc.stdin.close()

    def stderr_tail(self) -> str:
        return _tail(self.stderr)

    def close(self, *, wait_s: float = 0.0) -> None:
        """Let it end by closing its stdin (a server then kills its children), within ``wait_s``;
        then kill it."""
        with contextlib.suppress(OSError, ValueError):
            if self.proc.stdin is not None:
                self.proc.stdin.close()
        with contextlib.suppress(OSError, subprocess.TimeoutExpired):
            if wait_s > 0:
                self.proc.wait(wait_s)
        with contextlib.suppress(OSError):
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
        for f in (self.proc.stdout, self.stderr):
            with contextlib.suppress(OSError, ValueError):
                if f is not None:
                    f.close()


def _tail(f: BinaryIO) -> str:
    try:
        f.seek(0, os.SEEK_END)
        f.seek(max(0, f.tell() - _STDERR_TAIL))
        return f.read().decode("utf-8", "replace")
    except (OSError, ValueError):
        return ""


class _Job:
    """One request being read: ``done`` once its reader ended; ``status`` its exit status (or minus
    the signal), None if the reader was lost; ``pid`` once known."""

    def __init__(self) -> None:
        self.done = threading.Event()
        self.status: int | None = None
        self.pid: int | None = None
        self.lost = ""  # why the reader was lost (its stderr)

    def kill(self) -> None:
        raise NotImplementedError

    def memory(self) -> Callable[[], int | None] | None:
        return _memory_of(self.pid) if self.pid is not None else None


class _ServerJob(_Job):
    def __init__(self, server: _Server, ident: int) -> None:
        super().__init__()
        self.server = server
        self.ident = ident

    def kill(self) -> None:
        self.server.kill(self.ident)


class _Server:
    """The POSIX reader: one process that imported everything once and forks a child per request
    (a few milliseconds, where starting a reader takes a second). It tells the parent each child's
    pid and exit status, and kills a child when asked (never a pid it has already reaped)."""

    def __init__(self) -> None:
        self.process = _Process("--serve")
        self.lock = threading.Lock()
        self.jobs: dict[int, _ServerJob] = {}
        self.next_id = 0
        self.dead = False
        self.ready = threading.Event()
        threading.Thread(target=self._listen, daemon=True, name="workbook-reader").start()

    def _listen(self) -> None:
        out = self.process.proc.stdout
        assert out is not None
        with contextlib.suppress(OSError, ValueError):
            for line in out:
                try:
                    msg = json.loads(line)
                    if msg.get("ready"):
                        self.ready.set()
                        continue
                    with self.lock:
                        job = self.jobs.get(int(msg["id"]))
                        if job is None:
                            continue
                        if "pid" in msg:
                            job.pid = int(msg["pid"])
                        if "status" in msg:
                            job.status = int(msg["status"])
                            del self.jobs[job.ident]
                            job.done.set()
                except (ValueError, KeyError, TypeError, AttributeError):
                    continue
        with self.lock:
            self.dead = True
            jobs, self.jobs = list(self.jobs.values()), {}
        self.ready.set()
        self.process.proc.wait()
        why = f"{_how(self.process.proc.returncode)}{_last_line(self.process.stderr_tail())}"
        for job in jobs:
            job.lost = why
            job.done.set()

    def submit(self, request: dict[str, Any]) -> _ServerJob:
        with self.lock:
            if self.dead:
                raise OSError("the reader process has ended")
            job = _ServerJob(self, self.next_id)
            self.next_id += 1
            self.jobs[job.ident] = job
            try:
                self.process.send({"op": "read", "id": job.ident, "request": request})
            except (OSError, ValueError):
                del self.jobs[job.ident]
                raise OSError("the reader process has ended") from None
        return job

    def kill(self, ident: int) -> None:
        with self.lock, contextlib.suppress(OSError, ValueError):
            self.process.send({"op": "kill", "id": ident})


class _OnceJob(_Job):
    def __init__(self, process: _Process, request: dict[str, Any]) -> None:
        super().__init__()
        self.process = process
        self.pid = process.proc.pid
        with contextlib.suppress(OSError, ValueError):  # if it died already, its status says how
            process.send(request, last=True)
        threading.Thread(target=self._wait, daemon=True, name="workbook-reader-wait").start()

    def _wait(self) -> None:
        with contextlib.suppress(Exception):
            self.status = self.process.proc.wait()
        self.done.set()

    def kill(self) -> None:
        with contextlib.suppress(OSError):
            self.process.proc.kill()

    def memory(self) -> Callable[[], int | None] | None:
        if sys.platform == "win32":
            return _windows_commit(self.process.proc)
        return super().memory()


_lock = threading.Lock()
_server: _Server | None = None
_spare: _Process | None = None


def _forks() -> bool:
    return hasattr(os, "fork") and sys.platform != "win32"


def _get_server() -> _Server:
    global _server
    with _lock:
        if _server is None or _server.dead:
            old, _server = _server, _Server()
            if old is not None:
                old.process.close()
        return _server


def _take_once() -> _Process:
    global _spare
    with _lock:
        process, _spare = _spare, None
    if process is not None and process.alive():
        return process
    if process is not None:
        process.close()
    return _Process("--once")


def start_reader() -> None:
    """Start the reader ahead (POSIX: the server; Windows: a spare for the next read), if none is
    running. Never raises: a reader that cannot start shows as an error at the next read."""
    global _spare
    try:
        if _forks():
            _get_server()
            return
        with _lock:
            if _spare is not None and _spare.alive():
                return
        process = _Process("--once")
    except OSError:
        return
    with _lock:
        old, _spare = _spare, process
    if old is not None:
        old.close()


def wait_for_reader(timeout: float = 60.0) -> None:
    """Start the reader and wait until it has imported its modules (benchmarks: a warm start)."""
    start_reader()
    if _forks():
        _get_server().ready.wait(timeout)
        return
    with _lock:
        process = _spare
    if process is not None and process.proc.stdout is not None:
        process.proc.stdout.read(1)  # its b"R", once its imports are done


@atexit.register
def _close_readers() -> None:
    global _server, _spare
    with _lock:
        server, _server = _server, None
        spare, _spare = _spare, None
    if server is not None:
        server.process.close(wait_s=2.0)
    if spare is not None:
        spare.close()


def _memory_of(pid: int) -> Callable[[], int | None] | None:
    """A function giving a process's memory in bytes (None when it cannot be read), or None."""
    if sys.platform == "darwin":
        return _mac_footprint(pid)
    if sys.platform.startswith("linux"):

        def linux_rss() -> int | None:
            try:
                with open(f"/proc/{pid}/statm", "rb") as fh:
                    return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
            except (OSError, ValueError, IndexError):
                return None

        return linux_rss
    return None


def _windows_commit(proc: subprocess.Popen[bytes]) -> Callable[[], int | None] | None:
    """The child's committed private memory (PagefileUsage), through psapi: no psutil."""
    try:
        import ctypes
        from ctypes import wintypes

        class Counters(ctypes.Structure):
            _fields_ = [
                ("cb", wintypes.DWORD),
                ("PageFaultCount", wintypes.DWORD),
                ("PeakWorkingSetSize", ctypes.c_size_t),
                ("WorkingSetSize", ctypes.c_size_t),
                ("QuotaPeakPagedPoolUsage", ctypes.c_size_t),
                ("QuotaPagedPoolUsage", ctypes.c_size_t),
                ("QuotaPeakNonPagedPoolUsage", ctypes.c_size_t),
                ("QuotaNonPagedPoolUsage", ctypes.c_size_t),
                ("PagefileUsage", ctypes.c_size_t),
                ("PeakPagefileUsage", ctypes.c_size_t),
            ]

        get = ctypes.WinDLL("kernel32").K32GetProcessMemoryInfo  # type: ignore[attr-defined]
        get.argtypes = [wintypes.HANDLE, ctypes.POINTER(Counters), wintypes.DWORD]
        get.restype = wintypes.BOOL
        handle = wintypes.HANDLE(int(proc._handle))  # type: ignore[attr-defined]
    except (ImportError, AttributeError, OSError, TypeError, ValueError):
        return None

    def commit() -> int | None:
        c = Counters()
        c.cb = ctypes.sizeof(Counters)
        if not get(handle, ctypes.byref(c), c.cb):
            return None
        return int(max(c.PagefileUsage, c.WorkingSetSize))

    return commit


def _mac_footprint(pid: int) -> Callable[[], int | None] | None:
    """The child's physical footprint, through libproc's proc_pid_rusage: no psutil."""
    try:
        import ctypes

        libproc = ctypes.CDLL("/usr/lib/libproc.dylib")
        rusage = libproc.proc_pid_rusage
        rusage.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p]
        rusage.restype = ctypes.c_int
    except (ImportError, AttributeError, OSError):
        return None
    # rusage_info_v2: a 16-byte uuid, then uint64 fields; ri_phys_footprint is the 8th of them.
    buf = (ctypes.c_uint64 * 32)()

    def footprint() -> int | None:
        if rusage(pid, 2, ctypes.byref(buf)) != 0:
            return None
        return int(buf[2 + 7])

    return footprint


def _request_hook() -> str | None:
    hook = os.environ.get(TEST_ENV)
    return hook if hook and "pytest" in sys.modules else None


def read_in_child(
    label: str,
    file: str,
    data: bytes,
    kind: str,
    *,
    sheet: str | int | None,
    time: str | None,
    columns: list[str] | None,
    min_headings: int,
    limits: ReaderLimits | None = None,
) -> FileImport:
    """Parse a checked workbook's bytes (``data``, of ``kind``) in a reader process within
    ``limits`` (default: ``default_limits()``). Raises only HeadingImportError."""
    lim = limits or default_limits()
    try:
        tmp = tempfile.TemporaryDirectory(prefix="heading-gui-workbook-")
    except OSError as exc:
        raise HeadingImportError(
            label, f"no temporary folder for its reader: {exc.strerror or exc}"
        ) from None
    with tmp:
        folder = Path(tmp.name)
        try:
            (folder / _INPUT).write_bytes(data)
        except OSError as exc:
            raise HeadingImportError(
                label, f"cannot copy it to a temporary file for its reader: {exc.strerror or exc}"
            ) from None
        request = {
            "folder": str(folder),
            "label": label,
            "file": file,
            "kind": kind,
            "sheet": sheet,
            "time": time,
            "columns": columns,
            "min_headings": min_headings,
            "memory_bytes": int(lim.memory_bytes) if lim.address_space else None,
            "seconds": float(lim.seconds),
            "test": _request_hook(),
        }
        once: _Process | None = None
        try:
            if _forks():
                try:
                    job: _Job = _get_server().submit(request)
                except OSError:  # it ended since (killed from outside?): once more, a new one
                    job = _get_server().submit(request)
            else:
                once = _take_once()
                job = _OnceJob(once, request)
        except OSError as exc:
            raise HeadingImportError(
                label, f"cannot start its reader process: {exc.strerror or exc}"
            ) from None
        try:
            _run(label, job, lim, folder)
            return _load(label, folder)
        finally:
            if once is not None:
                once.close()
                start_reader()  # the next read's process, importing while the caller goes on


def _run(label: str, job: _Job, lim: ReaderLimits, folder: Path) -> None:
    """Wait for the reader within the limits; how it failed, raised."""
    start = time.monotonic()
    watch = lim.watchdog if lim.watchdog is not None else sys.platform in ("win32", "darwin")
    memory: Callable[[], int | None] | None = None
    over = ""
    while not job.done.is_set():
        left = lim.seconds - (time.monotonic() - start)
        if watch and memory is None:
            memory = job.memory()
        if left <= 0:
            over = "time"
        elif memory is not None:
            used = memory()
            if used is not None and used > lim.memory_bytes:
                over = "memory"
        if over:
            job.kill()
            job.done.wait()
            break
        job.done.wait(min(left, _WATCH_S) if watch else left)
    code = job.status
    if over == "time":
        raise HeadingImportError(
            label,
            f"its reader did not finish within {lim.seconds:g} s, the time a workbook may take: stopped "
            f"(a sheet this large is better saved as CSV; {SECONDS_ENV} sets another limit)",
        )
    if code is None:
        raise HeadingImportError(
            label, f"its reader process was lost while parsing it ({job.lost or 'no status'})"
        )
    stderr = _stderr_of(folder)
    if over == "memory" or code == _EXIT_MEMORY or (code != 0 and _ALLOC_FAILED in stderr):
        raise HeadingImportError(
            label,
            f"parsing it needs more than the {_gb(lim.memory_bytes)} of memory a workbook's reader may "
            "use: not read (a sheet this large is better saved as CSV; a small file that needs this "
            f"much is damaged or crafted, e.g. millions of shared strings; {MEMORY_ENV} sets another "
            "limit)",
        )
    if code != 0:
        raise HeadingImportError(
            label,
            f"its reader process stopped ({_how(code)}) while parsing it: a damaged workbook, or one "
            f"the reader cannot parse{_last_line(stderr)}",
        )


def _stderr_of(folder: Path) -> str:
    try:
        with open(folder / _STDERR, "rb") as fh:
            return _tail(fh)
    except OSError:
        return ""


def _how(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    if code is not None and code > 0xFFFF:  # a Windows exception code (0xC0000005: access violation)
        return f"exit status 0x{code:08X}"
    return f"exit status {code}"


def _last_line(stderr: str) -> str:
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    if not lines:
        return ""
    line = "".join(ch if ch.isprintable() else "?" for ch in lines[-1])
    return f"; it said: {line[:200]}"


def _load(label: str, folder: Path) -> FileImport:
    """The reader's result: its FileImport, or its HeadingImportError raised here."""

    def bad(why: str) -> HeadingImportError:
        return HeadingImportError(label, f"its reader process gave an unusable result ({why})")

    path = folder / _RESULT
    try:
        if path.stat().st_size > _MAX_RESULT_BYTES:
            raise bad(f"{_RESULT} is larger than {_gb(_MAX_RESULT_BYTES)}")
        out = json.loads(path.read_bytes().decode("utf-8"))
    except OSError:
        raise bad(f"no {_RESULT}") from None
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise bad(f"{_RESULT}: {exc}") from None
    try:
        if "error" in out:
            e = out["error"]
            line = e["line"]
            raise HeadingImportError(
                str(e["file"]), str(e["problem"]), int(line) if line is not None else None
            )
        ok = out["ok"]
        times: dict[int, np.ndarray] = {}
        channels = []
        for i, ch in enumerate(ok["channels"]):
            k, n = int(ch["t"]), int(ch["count"])
            if k not in times:
                times[k] = _array(folder / f"t{k}.npy", n, bad)
            t = times[k]
            h = _array(folder / f"h{i}.npy", n, bad)
            if t.size != n:
                raise bad(f"channel {i}: {t.size} times for {n} headings")
            channels.append(Channel(str(ch["name"]), t, h, ch["time_kind"], ch["reference"]))
        rejected = RejectCounter(
            {str(k): int(v) for k, v in ok["rejected"]["counts"].items()},
            {str(k): [int(x) for x in v] for k, v in ok["rejected"]["lines"].items()},
        )
        return FileImport(
            file=str(ok["file"]),
            format=ok["format"],
            channels=channels,
            lines_read=int(ok["lines_read"]),
            lines_used=int(ok["lines_used"]),
            rejected=rejected,
            details=dict(ok["details"]),
            warnings=[str(w) for w in ok["warnings"]],
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise bad(f"{type(exc).__name__}: {exc}") from None


def _array(path: Path, n: int, bad: Callable[[str], HeadingImportError]) -> np.ndarray:
    try:
        a = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise bad(f"{path.name}: {exc}") from None
    if not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.ndim != 1 or a.size != n:
        raise bad(f"{path.name}: not {n} float64 values")
    a.flags.writeable = False
    return a


# ---------------------------------------------------------------------------------------------
# the child


def _limit_self(memory_bytes: int | None, seconds: float) -> None:
    try:
        import resource
    except ImportError:  # Windows: the parent's watchdog
        return
    used = resource.getrusage(resource.RUSAGE_SELF)
    cpu = int(used.ru_utime + used.ru_stime + seconds) + 5
    for what, value in ((resource.RLIMIT_CPU, cpu), (resource.RLIMIT_AS, memory_bytes)):
        if value is None:
            continue
        soft, hard = resource.getrlimit(what)
        if hard != resource.RLIM_INFINITY:
            value = min(value, hard)
        if soft != resource.RLIM_INFINITY:
            value = min(value, soft)  # a lower limit set from outside (ulimit, prlimit) stands
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(what, (value, hard))


def _misbehave(hook: str, folder: Path) -> bool:
    """What tests make the reader do instead of parsing (TEST_ENV); True: a result is written."""
    if hook == "abort":
        os.abort()
    if hook == "crash":
        import ctypes

        ctypes.string_at(0)  # a read at address 0: SIGSEGV (an access violation on Windows)
    if hook == "memory":
        # 64 MB at a time, each page written, until MemoryError (RLIMIT_AS) or the watchdog's kill;
        # at 4 GB, a hang: a limit that failed shows as the time limit, not as a machine out of memory.
        hog = []
        for _ in range(64):
            hog.append(np.ones(8 << 20))
            time.sleep(0.002)
        time.sleep(3600)
    if hook == "hang":
        time.sleep(3600)
    if hook == "garbage":
        (folder / _RESULT).write_text('{"ok": {"channels": [{"name": 1}]}')
        return True
    if hook == "pickle":
        np.save(folder / "t0.npy", np.array([{"x": 1}, None], dtype=object), allow_pickle=True)
        np.save(folder / "h0.npy", np.zeros(2))
        ok = {"file": "x", "format": "excel", "lines_read": 2, "lines_used": 2, "details": {}}
        ok |= {"warnings": [], "rejected": {"counts": {}, "lines": {}}}
        ok["channels"] = [{"name": "ts", "t": 0, "count": 2, "time_kind": "relative", "reference": "true"}]
        (folder / _RESULT).write_text(json.dumps({"ok": ok}))
        return True
    return False


def _write_result(folder: Path, fi: FileImport) -> None:
    times: dict[int, int] = {}  # id of a time array -> its number: channels share one
    channels = []
    for i, ch in enumerate(fi.channels):
        if id(ch.t) not in times:
            times[id(ch.t)] = len(times)
            np.save(folder / f"t{times[id(ch.t)]}.npy", np.ascontiguousarray(ch.t, dtype=np.float64))
        k = times[id(ch.t)]
        np.save(folder / f"h{i}.npy", np.ascontiguousarray(ch.heading, dtype=np.float64))
        channels.append(
            {"name": ch.name, "t": k, "count": ch.count, "time_kind": ch.time_kind, "reference": ch.reference}
        )
    ok = {
        "file": fi.file,
        "format": fi.format,
        "channels": channels,
        "lines_read": fi.lines_read,
        "lines_used": fi.lines_used,
        "rejected": {"counts": fi.rejected.counts, "lines": fi.rejected.lines},
        "details": fi.details,
        "warnings": fi.warnings,
    }
    (folder / _RESULT).write_text(json.dumps({"ok": ok}), encoding="utf-8")


def _handle(req: dict[str, Any]) -> int:
    """Read one request's workbook: limits first, then the parse; the exit status to end with."""
    folder = Path(req["folder"])
    # What it writes to stderr (calamine's last words before an abort) goes where the parent looks.
    fd = os.open(folder / _STDERR, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.dup2(fd, 2)
    os.close(fd)
    _limit_self(req["memory_bytes"], float(req["seconds"]))
    from heading_gui.io.excel import parse_workbook

    try:
        if req.get("test") and _misbehave(str(req["test"]), folder):
            return 0
        data = (folder / _INPUT).read_bytes()
        try:
            fi = parse_workbook(
                req["label"],
                req["file"],
                data,
                req["kind"],
                sheet=req["sheet"],
                time=req["time"],
                columns=req["columns"],
                min_headings=int(req["min_headings"]),
            )
        except HeadingImportError as exc:
            error = {"file": exc.file, "problem": exc.problem, "line": exc.line}
        except MemoryError:
            raise
        except Exception as exc:  # as only_import_errors says it in the app's own process
            problem = f"unexpected error while reading ({type(exc).__name__}: {exc})"
            error = {"file": req["label"], "problem": problem, "line": None}
        else:
            del data
            _write_result(folder, fi)
            return 0
        (folder / _RESULT).write_text(json.dumps({"error": error}), encoding="utf-8")
    except MemoryError:
        return _EXIT_MEMORY
    return 0


def _send(msg: dict[str, Any]) -> None:
    line = json.dumps(msg).encode() + b"\n"
    while line:
        line = line[os.write(1, line) :]


def _die_with(server: int) -> None:
    """Linux: be killed when the server ends, even by SIGKILL (which gives it no time to kill its
    children); elsewhere a child outlives it by its CPU-time limit at most."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != server:  # it ended before the request was taken: so do we
        os._exit(70)


def _serve() -> int:
    """The server: fork a child per request, report its pid and exit status, kill it when asked;
    at the end of stdin (the parent has gone) kill the children still running, and end."""
    import select

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C is for the parent, which then ends us
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    children: dict[int, int] = {}  # pid -> request id, until reaped

    def reap() -> None:
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            ident = children.pop(pid, None)
            if ident is not None:
                _send({"id": ident, "status": os.waitstatus_to_exitcode(status)})

    def fork(ident: int, req: dict[str, Any]) -> None:
        pid = os.fork()
        if pid == 0:
            code = 70
            try:
                signal.set_wakeup_fd(-1)
                signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                os.close(wake_r)
                os.close(wake_w)
                _die_with(os.getppid())
                null = os.open(os.devnull, os.O_RDWR)
                os.dup2(null, 0)
                os.dup2(null, 1)
                code = _handle(req)
            except BaseException:
                with contextlib.suppress(BaseException):
                    import traceback

                    traceback.print_exc()
            finally:
                os._exit(code)
        children[pid] = ident
        _send({"id": ident, "pid": pid})

    # What was imported stays as it is: the children's collections then do not walk (and copy,
    # page by page) the server's objects.
    gc.collect()
    gc.freeze()
    _send({"ready": True})
    pending = b""
    while True:
        ready = select.select([0, wake_r], [], [])[0]
        if wake_r in ready:
            with contextlib.suppress(BlockingIOError):
                while os.read(wake_r, 4096):
                    pass
            reap()
        if 0 not in ready:
            continue
        chunk = os.read(0, 1 << 16)
        if not chunk:
            for pid in children:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
            return 0
        pending += chunk
        while b"\n" in pending:
            line, pending = pending.split(b"\n", 1)
            try:
                msg = json.loads(line)
                ident = int(msg["id"])
                if msg["op"] == "read":
                    fork(ident, msg["request"])
                elif msg["op"] == "kill":
                    for pid, who in children.items():
                        if who == ident:
                            os.kill(pid, signal.SIGKILL)
            except (ValueError, KeyError, TypeError, OSError):
                continue


def main(argv: list[str] | None = None) -> int:
    """A reader process (``--serve`` or ``--once``): import, say ready, take requests on stdin."""
    args = sys.argv[1:] if argv is None else argv
    # Imported once, before any request: the warm start. pandas too, which the readers (and pyarrow's
    # conversions of text) import where first needed: 1.5 s in every child otherwise.
    import pandas  # noqa: F401

    import heading_gui.io.excel  # noqa: F401

    if args[:1] == ["--serve"]:
        return _serve()
    out = sys.stdout.buffer
    out.write(b"R")
    with contextlib.suppress(OSError):
        out.flush()
    line = sys.stdin.buffer.readline(_MAX_REQUEST_BYTES)
    if not line.strip():
        return 0  # no request: the parent is gone, or did not need this spare
    return _handle(json.loads(line))


if __name__ == "__main__":
    raise SystemExit(main())
