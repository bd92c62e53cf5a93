"""Types shared by all readers: channels, the import report, the typed import error."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Literal

import numpy as np

MAX_LINES_LISTED = 5  # "the first few line numbers" of each kind of rejected line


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


def open_input(label: str, path: str | Path) -> BinaryIO:
    """Open an input file read-only, turning the OS's reasons into a typed import error."""
    try:
        return open(path, "rb")
    except FileNotFoundError:
        raise HeadingImportError(label, "file not found") from None
    except IsADirectoryError:
        raise HeadingImportError(label, "is a folder, not a file") from None
    except PermissionError:
        raise HeadingImportError(label, "permission denied") from None
    except OSError as exc:
        raise HeadingImportError(label, f"cannot open: {exc.strerror or exc}") from None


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
