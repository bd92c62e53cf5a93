"""Types shared by all readers: channels, the import report, the typed import error."""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import stat
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Literal

import numpy as np

from ..analysis.units import group_digits

MAX_LINES_LISTED = 5  # "the first few line numbers" of each kind of rejected line
#: The largest input file read (a 12-hour 100 Hz CSV is ~0.15 GB); larger ones are refused before
#: any byte is read, as are FIFOs, devices and sockets, which could block or never end.
MAX_INPUT_BYTES = 4 * 1024**3


class HeadingImportError(Exception):
    """A run file that cannot be turned into data. The only exception readers may raise.

    The message always names the file, the line where there is one, and the problem.
    """

    def __init__(self, file: str, problem: str, line: int | None = None) -> None:
        self.file = str(file)
        self.problem = problem
        self.line = line
        where = f"{self.file}, line {line}" if line is not None else self.file
        super().__init__(f"{where}: {problem}")


@contextlib.contextmanager
def only_import_errors(label: str) -> Iterator[None]:
    """A reader may only raise HeadingImportError: anything else becomes one, naming the file."""
    try:
        yield
    except HeadingImportError:
        raise
    except MemoryError:
        raise HeadingImportError(label, "not enough memory to read this file") from None
    except Exception as exc:
        raise HeadingImportError(
            label, f"unexpected error while reading ({type(exc).__name__}: {exc})"
        ) from exc


def _os_error(label: str, exc: OSError) -> HeadingImportError:
    if isinstance(exc, FileNotFoundError):
        return HeadingImportError(label, "file not found")
    if isinstance(exc, IsADirectoryError):
        return HeadingImportError(label, "is a folder, not a file")
    if isinstance(exc, PermissionError):
        return HeadingImportError(label, "permission denied")
    return HeadingImportError(label, f"cannot open: {exc.strerror or exc}")


def _special_kind(mode: int) -> str | None:
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def open_input(label: str, path: str | Path, *, max_bytes: int = MAX_INPUT_BYTES) -> BinaryIO:
    """Open an input file read-only; only regular files of at most ``max_bytes`` are accepted.

    O_NONBLOCK keeps the open of a FIFO from waiting for a writer; the type is then checked on
    the open descriptor (not the name), so a symlink to /dev/zero or a file swapped for a FIFO
    after a check is refused before any read.
    """
    nonblock = getattr(os, "O_NONBLOCK", 0)  # POSIX only; Windows has no FIFOs to open
    try:
        fd = os.open(path, os.O_RDONLY | nonblock | getattr(os, "O_BINARY", 0))
    except OSError as exc:
        raise _os_error(label, exc) from None
    try:
        st = os.fstat(fd)
        kind = _special_kind(st.st_mode)
        if kind is not None:
            raise HeadingImportError(label, f"is {kind}, not a regular file: refused")
        if st.st_size > max_bytes:
            raise HeadingImportError(
                label,
                f"is {st.st_size / 1024**3:.1f} GB, larger than the {max_bytes / 1024**3:g} GB "
                "an input may have: refused",
            )
        if nonblock:
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


#: The head of a delimited file that its sniffing looks at.
HEAD_BYTES = 64 * 1024
#: What the delimited reader's prelude looks at: the first HEAD_BYTES, and for UTF-16/32 twice
#: that after the BOM. Here, not in the reader, so that a big NMEA log need not import it (and
#: pyarrow) to find out that it is not delimited text.
PRELUDE_BYTES = 2 * HEAD_BYTES + 4


class NotAscii(Exception):
    """An InputStream met a byte >= 128: the streamed reading gives way to the whole-file one."""


class InputStream(io.RawIOBase):
    """One input file read once, front to back, each block hashed as it is handed on: the
    SHA-256 is of exactly the bytes parsed, as with InputBytes, without the whole file in memory
    (a 12 h CSV is 130 MB of it).

    ``head(n)`` reads (and keeps) the first n bytes; ``start(offset)`` then serves the file from
    ``offset`` of the head on, to a parser that reads it through. Only ASCII is passed on (the
    streamed path decodes nothing): a byte >= 128 after the head raises NotAscii. ``tail`` keeps
    the last bytes read (64 KiB or more). The hash and size are of the whole file only once a
    read has returned nothing (``at_end``)."""

    TAIL = 1 << 16

    def __init__(self, label: str, path: str | Path, *, max_bytes: int = MAX_INPUT_BYTES) -> None:
        super().__init__()
        self.label = label
        self.path = Path(path)
        self.max_bytes = max_bytes
        self._fh = open_input(label, path, max_bytes=max_bytes)
        self.file_size = os.fstat(self._fh.fileno()).st_size
        self._hasher = hashlib.sha256()
        self.size = 0
        self.at_end = False
        self._head = b""
        self._head_read = False
        self._rest_thread: threading.Thread | None = None
        self._pending = memoryview(b"")
        self.tail = b""
        self.data = b""  # the whole file, only after read_rest

    def _took(self, chunk: memoryview, *, hash_now: bool = True) -> None:
        self.size += len(chunk)
        if self.size > self.max_bytes:
            raise _grew(self.label, self.max_bytes)
        if hash_now:
            self._hasher.update(chunk)
        if len(chunk) >= self.TAIL:
            self.tail = bytes(chunk[-self.TAIL :])
        else:
            self.tail = self.tail[-self.TAIL :] + bytes(chunk)

    def _block(self, size: int, *, ascii_only: bool) -> bytes:
        """The next bytes of the file (b"" at its end), counted and hashed."""
        if self.at_end or size == 0:
            return b""
        chunk = _read_bytes(self._fh, self.label, size)
        if not chunk:
            self.at_end = True
            return b""
        self._took(memoryview(chunk))
        if ascii_only and int(np.frombuffer(chunk, dtype=np.uint8).max()) >= 128:
            raise NotAscii(self.label)
        return chunk

    def head(self, n: int) -> bytes:
        """The first n bytes (fewer at the end of the file); the same bytes when asked again."""
        if not self._head_read:
            self._head_read = True
            self._head = self._block(n, ascii_only=False)
            self.at_end = self.at_end or len(self._head) < n
        return self._head[:n]

    def start(self, offset: int) -> None:
        self._pending = memoryview(self._head)[offset:]

    def readable(self) -> bool:
        return True

    def read(self, size: int | None = -1) -> bytes:
        """One block for the parser (pyarrow reads through ``read``): the file's own bytes object,
        not RawIOBase's buffer and its copy. Past the head, only ASCII (else NotAscii)."""
        if size is None or size < 0:  # to the end, a block at a time: never a buffer of the limit's size
            parts = []
            while block := self.read(_GROW_BLOCK):
                parts.append(block)
            return b"".join(parts)
        if len(self._pending):
            k = min(size, len(self._pending))
            out = bytes(self._pending[:k])
            self._pending = self._pending[k:]
            return out
        return self._block(size, ascii_only=True)

    def readinto(self, b: Any) -> int:
        out = memoryview(b).cast("B")
        data = self.read(len(out))
        out[: len(data)] = data
        return len(data)

    @property
    def streamed(self) -> bool:
        """Whether bytes beyond the head were handed on (and so are no longer at hand)."""
        return self.size > len(self._head)

    def read_rest(self) -> bytes:
        """The whole file, when only the head was read so far: the head and the rest, one read,
        kept as ``data`` (the stream then stands for InputBytes: data, sha256, size). The rest is
        hashed on another thread (as InputBytes does) while the caller parses."""
        if self.streamed:
            raise RuntimeError("read_rest after the stream was read")
        rest = _read_to_end(self._fh, self.label, self.max_bytes + 1 - self.size) if not self.at_end else b""
        self._took(memoryview(rest), hash_now=False)
        self.at_end = True
        self._rest_thread = threading.Thread(target=self._hasher.update, args=(rest,), daemon=True)
        self._rest_thread.start()
        self.data = self._head + rest if rest else self._head
        return self.data

    def drain(self) -> None:
        """Read (and hash) what the parser left unread, so that ``sha256`` is the whole file's."""
        while self._block(1 << 20, ascii_only=False):
            pass

    @property
    def sha256(self) -> str:
        if self._rest_thread is not None:
            self._rest_thread.join()
            self._rest_thread = None
        return self._hasher.hexdigest()

    def close(self) -> None:
        self._fh.close()
        super().close()


class InputBytes:
    """The bytes of one input file, read once; its SHA-256 is of exactly these bytes.

    The hash runs on another core while the caller parses the same buffer (hashlib releases the
    GIL on large buffers), so the hash a protocol prints is always that of the data analysed.
    """

    def __init__(self, label: str, path: Path, data: bytes) -> None:
        self.label = label
        self.path = path
        self.data = data
        self._hasher = hashlib.sha256()
        self._thread: threading.Thread | None = threading.Thread(
            target=self._hasher.update, args=(data,), daemon=True
        )
        self._thread.start()

    @property
    def size(self) -> int:
        return len(self.data)

    @property
    def sha256(self) -> str:
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        return self._hasher.hexdigest()


def _read_bytes(fh: BinaryIO, label: str, n: int) -> bytes:
    """Up to n bytes of an open input, its read errors as HeadingImportError."""
    try:
        return fh.read(n)
    except MemoryError:
        raise HeadingImportError(label, "not enough memory to read this file") from None
    except OSError as exc:
        raise HeadingImportError(label, f"cannot read: {exc.strerror or exc}") from None


#: What is read at a time past the size the file had when it was opened (a log still being written).
_GROW_BLOCK = 1 << 20


def _read_to_end(fh: BinaryIO, label: str, limit: int) -> bytes:
    """The rest of an open input, at most ``limit`` bytes: one read of the size fstat gives (a read
    of n bytes reserves n bytes first, so reading "up to the limit" would reserve 4 GiB for a
    100-line file), then on in blocks while the file still has more (it grew since, or its size
    says 0, as in /proc)."""
    try:
        expected = os.fstat(fh.fileno()).st_size - fh.tell()
    except OSError as exc:
        raise HeadingImportError(label, f"cannot read: {exc.strerror or exc}") from None
    first = _read_bytes(fh, label, max(0, min(expected, limit)))
    parts, total = [first], len(first)
    while total < limit:
        more = _read_bytes(fh, label, min(_GROW_BLOCK, limit - total))
        if not more:
            break
        parts.append(more)
        total += len(more)
    return first if len(parts) == 1 else b"".join(parts)


def _grew(label: str, max_bytes: int) -> HeadingImportError:
    """An input that grew past the limit while it was read (open_input checked its size)."""
    return HeadingImportError(label, f"larger than the {max_bytes / 1024**3:g} GB an input may have")


def read_input(label: str, path: str | Path, *, max_bytes: int = MAX_INPUT_BYTES) -> InputBytes:
    """Read one input file whole, once, read-only (see ``open_input``), and start hashing it."""
    with open_input(label, path, max_bytes=max_bytes) as fh:
        data = _read_to_end(fh, label, max_bytes + 1)
    if len(data) > max_bytes:
        raise _grew(label, max_bytes)
    return InputBytes(label, Path(path), data)


#: One reason that drops more than this share of a file's lines is a large loss: its warning
#: states the count against the file's lines, never just "N lines dropped".
LARGE_LOSS_SHARE = 0.01


def dropped_count(count: int, total: int, noun: str = "line") -> str:
    """How many lines one reason dropped: '1 line', '12 lines', and for more than 1 % of the
    file's ``total`` lines '3 012 of 6 000 lines (50.2 %)' (digits grouped as in the reports)."""
    if total > 0 and count > LARGE_LOSS_SHARE * total:
        return f"{group_digits(count)} of {group_digits(total)} {noun}s ({100.0 * count / total:.1f} %)"
    return f"{group_digits(count)} {noun if count == 1 else noun + 's'}"


@dataclass
class RejectCounter:
    """Counts of rejected lines by kind, keeping the first few line numbers of each kind."""

    counts: dict[str, int] = field(default_factory=dict)
    lines: dict[str, list[int]] = field(default_factory=dict)

    def add(self, kind: str, line: int | None, count: int = 1) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + count
        if line is not None:
            listed = self.lines.setdefault(kind, [])
            if len(listed) < MAX_LINES_LISTED:
                listed.append(int(line))

    def add_many(self, kind: str, line_numbers: np.ndarray | list[int]) -> None:
        arr = np.asarray(line_numbers)
        if arr.size == 0:
            return
        self.counts[kind] = self.counts.get(kind, 0) + int(arr.size)
        listed = self.lines.setdefault(kind, [])
        for ln in arr[: MAX_LINES_LISTED - len(listed)]:
            listed.append(int(ln))

    def total(self) -> int:
        return sum(self.counts.values())

    def as_dict(self) -> dict[str, dict[str, Any]]:
        return {k: {"count": c, "first_lines": self.lines.get(k, [])} for k, c in self.counts.items()}


@dataclass(frozen=True, eq=False)
class Channel:
    """One heading source found in a file: a CSV column or an NMEA (talker, sentence) pair."""

    name: str  # "HEHDT", "PSXN23", or a column name
    t: np.ndarray  # seconds, float64, sorted ascending, unique
    heading: np.ndarray  # degrees in [0, 360)
    time_kind: Literal["epoch", "relative"] = "relative"  # epoch: POSIX seconds (UTC)
    reference: Literal["true", "magnetic", "unknown"] = "true"

    @property
    def count(self) -> int:
        return int(self.t.size)

    def info(self) -> dict[str, Any]:
        n = self.count
        span = float(self.t[-1] - self.t[0]) if n > 1 else 0.0
        rate = (n - 1) / span if span > 0 else None
        return {
            "name": self.name,
            "count": n,
            "rate_hz": rate,
            "t_start": float(self.t[0]) if n else None,
            "t_end": float(self.t[-1]) if n else None,
            "time_kind": self.time_kind,
            "reference": self.reference,
        }


@dataclass
class FileImport:
    """What one reader got out of one file: channels plus everything the import report needs."""

    file: str
    format: Literal["delimited", "excel", "nmea"]
    channels: list[Channel]
    lines_read: int  # data rows (delimited/excel) or lines (NMEA) read
    lines_used: int  # of those, how many gave at least one heading sample
    rejected: RejectCounter = field(default_factory=RejectCounter)
    details: dict[str, Any] = field(default_factory=dict)  # encoding, delimiter, columns, time format...
    warnings: list[str] = field(default_factory=list)

    def channel(self, name: str) -> Channel:
        for ch in self.channels:
            if ch.name == name:
                return ch
        names = ", ".join(c.name for c in self.channels) or "none"
        raise HeadingImportError(self.file, f"no channel or column named {name!r} (found: {names})")

    def report(self) -> dict[str, Any]:
        return {
            "file": self.file,
            "format": self.format,
            "lines_read": self.lines_read,
            "lines_used": self.lines_used,
            "rejected": self.rejected.as_dict(),
            "channels": [c.info() for c in self.channels],
            "details": self.details,
            "warnings": list(self.warnings),
        }
