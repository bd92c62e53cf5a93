"""Trial files into heading channels: the readers' one entry point.

``import_files`` sniffs each file's format (NMEA 0183, Excel, or delimited text), imports it
(hashing the bytes it parses) and joins channels of the same name across files (a log the logger
split). Which two channels make a run, and how their samples are paired, is ``io.pairing``'s
(``load_run`` there reads and pairs in one call). Every problem is a ``HeadingImportError``.
"""

from __future__ import annotations

import itertools
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..analysis.units import plural
from .hashing import sha256_file
from .model import (
    PRELUDE_BYTES,
    Channel,
    FileImport,
    HeadingImportError,
    InputBytes,
    InputStream,
    read_input,
)
from .nmea import parse_nmea_bytes

__all__ = [
    "ImportedFiles",
    "RoleError",
    "describe_files",
    "import_files",
    "release_memory",
    "sha256_file",
    "sniff_format",
]

Format = Literal["nmea", "excel", "delimited"]
_SNIFF_BYTES = 1 << 16
_SENTENCE_RE = re.compile(rb"^[^$!]{0,40}[$!][A-Za-z0-9]{2,8}[,*]")
_EXCEL_SUFFIXES = (".xlsx", ".xlsm", ".xlsb", ".ods")
_EXCEL_MAGIC = (b"PK\x03\x04", b"\xd0\xcf\x11\xe0")  # ZIP (.xlsx, .xlsm, .xlsb, .ods), OLE2 (.xls)
_GNSS_TALKERS = ("GP", "GN", "GA", "GL", "GB", "GQ", "GI")
_LOW_TALKERS = ("HE", "HN", "HC", "SD", "II", "TI", "HS", "AG", "AP")


class RoleError(HeadingImportError):
    """No TS/RS pair can be made of the heading sources found.

    The message speaks of the command line's options (--ts, --rs), as the CLI prints it; the
    fields let the window say the same in terms of its own controls:
    ``kind``: "no_data", "one_source", "not_found", "ambiguous", "same_channel" or "cannot_tell";
    ``channels``: the sources found, [{"name", "count", "unit", "files"}], most likely RS first;
    ``role`` ("TS"/"RS") and ``wanted`` (the name asked for) when a given name is the problem.
    """

    def __init__(
        self,
        file: str,
        problem: str,
        *,
        kind: str,
        channels: list[dict[str, Any]],
        role: str | None = None,
        wanted: str | None = None,
    ) -> None:
        super().__init__(file, problem)
        self.kind = kind
        self.channels = channels
        self.role = role
        self.wanted = wanted


def sniff_format(path: str | Path, head: bytes | None = None) -> Format:
    """'excel' for workbooks (.xlsx, .xlsm, .xlsb, .xls, .ods, or any ZIP or OLE2 file), 'nmea' when
    most lines of the first 64 KiB are sentences, else 'delimited'. A '.xls' that is text (loggers
    write tab-separated text under that name) is read as text."""
    p = Path(path)
    if head is None:
        with open(p, "rb") as fh:
            head = fh.read(_SNIFF_BYTES)
    if p.suffix.lower() in _EXCEL_SUFFIXES or head[:4] in _EXCEL_MAGIC:
        return "excel"
    if p.suffix.lower() == ".xls" and not head:
        return "excel"
    sample = head[:_SNIFF_BYTES]
    if sample[:2] in (b"\xff\xfe", b"\xfe\xff"):
        sample = sample.decode("utf-16", errors="replace").encode("ascii", errors="replace")
    if sample[:3] == b"\xef\xbb\xbf":
        sample = sample[3:]
    lines = [ln.strip() for ln in sample.splitlines()]
    if len(sample) == _SNIFF_BYTES and lines:
        lines = lines[:-1]  # probably cut in the middle
    lines = [ln for ln in lines if ln and not ln.startswith(b"#")]
    if not lines:
        return "delimited"
    hits = sum(1 for ln in lines if _SENTENCE_RE.match(ln))
    return "nmea" if hits > 0.5 * len(lines) else "delimited"


def _import_one(
    path: Path,
    *,
    time: str | None,
    sheet: str | int | None,
    encoding: str | None,
    delimiter: str | None,
    decimal: str | None,
    modes: str,
    columns: list[str] | None,
    min_headings: int,
) -> tuple[FileImport, str, int]:
    """Import one file -> (FileImport, sha256, size in bytes)."""
    label = path.name or str(path)
    # One read: the bytes hashed are the bytes parsed, so the SHA-256 reported (and printed in a
    # protocol) is that of the data analysed even if the file is swapped while it is read.
    first = _first_read(path, label, time, encoding, delimiter, decimal, columns, min_headings)
    if isinstance(first, tuple):
        return first  # streamed through in one pass
    src = first
    data = src.data
    fmt = sniff_format(path, data[:_SNIFF_BYTES])
    if fmt == "nmea":
        imp = parse_nmea_bytes(data, label, modes=modes)
    elif fmt == "excel":
        from .excel import read_excel

        imp = read_excel(path, sheet=sheet, time=time, columns=columns, min_headings=min_headings, data=data)
    else:
        from .delimited import read_delimited

        imp = read_delimited(
            path,
            time=time,
            columns=columns,
            encoding=encoding,
            delimiter=delimiter,
            decimal=decimal,
            min_headings=min_headings,
            data=data,
        )
    return imp, src.sha256, src.size


#: Delimited files at least this large are first read as a stream (hashed block by block as
#: they are parsed) rather than whole: a 12 h CSV need not sit in memory beside its columns.
STREAM_MIN_BYTES = 8 << 20


def _first_read(
    path: Path,
    label: str,
    time: str | None,
    encoding: str | None,
    delimiter: str | None,
    decimal: str | None,
    columns: list[str] | None,
    min_headings: int,
) -> tuple[FileImport, str, int] | InputBytes | InputStream:
    """A big delimited file in the common case is parsed as it is read, in one streamed pass
    (hashed block by block): the whole import. Otherwise the file's bytes, read once: a small file,
    another format, or non-ASCII text, text times... found in the head read the rest of the same
    read. Only a problem the streamed parse meets past the head (a bad row) reads the file again,
    and then only if it is still the file the stream read (the same SHA-256)."""
    try:
        size = path.stat().st_size
    except OSError:
        size = 0  # read_input says what is wrong, in its words
    if size < STREAM_MIN_BYTES or path.suffix.lower() in _EXCEL_SUFFIXES:
        return read_input(label, path)
    with InputStream(label, path) as stream:
        head = stream.head(PRELUDE_BYTES)
        if sniff_format(path, head[:_SNIFF_BYTES]) == "delimited":
            from .delimited import read_delimited_stream

            imp = read_delimited_stream(
                stream,
                time=time,
                columns=columns,
                encoding=encoding,
                delimiter=delimiter,
                decimal=decimal,
                min_headings=min_headings,
            )
            if imp is not None:
                return imp, stream.sha256, stream.size
        if not stream.streamed:
            stream.read_rest()
            return stream
        stream.drain()
        seen = stream.sha256
    src = read_input(label, path)
    if src.sha256 != seen:
        raise HeadingImportError(
            label,
            "changed while it was read (a logger still writing it?): "
            "import it again once the file is complete",
        )
    return src


def _import_all(
    paths: Sequence[str | Path],
    ts: str | None,
    rs: str | None,
    columns_wanted: list[str] | None = None,
    **opts: Any,
) -> tuple[list[Path], list[FileImport], list[str], list[int]]:
    ps = [Path(p) for p in paths]
    if not ps:
        raise HeadingImportError("", "no input file given")
    single = len(ps) == 1
    columns = [ts, rs] if single and ts and rs else None
    if single and columns_wanted:
        columns = columns_wanted
    imports, hashes, sizes = [], [], []
    for p in ps:
        try:
            imp, digest, size = _import_one(p, columns=columns, min_headings=2 if single else 1, **opts)
        except HeadingImportError as exc:
            if columns is None or "no heading column named" not in exc.problem:
                raise
            # ts/rs may name NMEA channels of a text file read as delimited: let roles fail later
            imp, digest, size = _import_one(p, columns=None, min_headings=1, **opts)
        imports.append(imp)
        hashes.append(digest)
        sizes.append(size)
    return ps, imports, hashes, sizes


def describe_files(
    paths: Sequence[str | Path],
    *,
    name: str | None = None,
    ts: str | None = None,
    rs: str | None = None,
    time: str | None = None,
    sheet: str | int | None = None,
    encoding: str | None = None,
    delimiter: str | None = None,
    decimal: str | None = None,
    modes: str = "AE",
    epochs: str = "slower",
    max_gap: float | None = None,
    align_lag: bool = False,
) -> list[FileImport]:
    """Import each file on its own (no joining, no alignment), for the import dialog's preview.

    Takes the same options as ``load_run``; those about roles and alignment are ignored.
    """
    del name, epochs, max_gap, align_lag
    _, imports, _, _ = _import_all(
        paths,
        ts,
        rs,
        time=time,
        sheet=sheet,
        encoding=encoding,
        delimiter=delimiter,
        decimal=decimal,
        modes=modes,
    )
    return imports


# ---------------------------------------------------------------------------------------------
# joining channels across files


@dataclass
class _Source:
    channel: Channel
    files: list[str]
    formats: set[str]
    duplicates: int = 0


def _median_period(t: np.ndarray) -> float:
    return float(np.median(np.diff(t), overwrite_input=True)) if t.size > 1 else float("inf")


def _join(imports: list[FileImport], warnings: list[str]) -> list[_Source]:
    groups: dict[str, list[tuple[Channel, FileImport]]] = {}
    for imp in imports:
        for ch in imp.channels:
            groups.setdefault(ch.name, []).append((ch, imp))
    out: list[_Source] = []
    for name, parts in groups.items():
        if len(parts) == 1:
            ch, imp = parts[0]
            out.append(_Source(ch, [imp.file], {imp.format}))
            continue
        kinds = {ch.time_kind for ch, _ in parts}
        files = [imp.file for _, imp in parts]
        if len(kinds) > 1:
            raise HeadingImportError(
                ", ".join(files),
                f"channel {name} has absolute time in some files and relative time in others",
            )
        parts.sort(key=lambda pi: float(pi[0].t[0]) if pi[0].count else 0.0)
        overlap = False
        for (a, _), (b, _) in itertools.pairwise(parts):
            if a.count and b.count:
                tol = 2.0 * max(_median_period(a.t), _median_period(b.t), 0.0)
                if float(b.t[0]) < float(a.t[-1]) - tol:
                    overlap = True
        if overlap:
            # the same name at the same time in two files: two sensors with the same talker
            for ch, imp in parts:
                stem = Path(imp.file).stem
                out.append(_Source(_renamed(ch, f"{stem}:{name}"), [imp.file], {imp.format}))
            warnings.append(
                f"{name} appears in {len(parts)} files at the same time; they are kept apart as "
                + ", ".join(f"{Path(imp.file).stem}:{name}" for _, imp in parts)
            )
            continue
        t = np.concatenate([ch.t for ch, _ in parts])
        h = np.concatenate([ch.heading for ch, _ in parts])
        order = np.argsort(t, kind="stable")
        t, h = t[order], h[order]
        dup = np.concatenate(([False], np.diff(t) == 0))
        refs = {ch.reference for ch, _ in parts}
        ref = refs.pop() if len(refs) == 1 else "unknown"
        ch = Channel(name, t[~dup], h[~dup], time_kind=parts[0][0].time_kind, reference=ref)  # type: ignore[arg-type]
        n_dup = int(np.count_nonzero(dup))
        if n_dup:
            warnings.append(
                f"{name}: {plural(n_dup, 'sample')} repeated at the joins between files "
                f"{'was' if n_dup == 1 else 'were'} dropped"
            )
        out.append(_Source(ch, files, {imp.format for _, imp in parts}, n_dup))
    return out


def _renamed(ch: Channel, name: str) -> Channel:
    return Channel(name, ch.t, ch.heading, time_kind=ch.time_kind, reference=ch.reference)


# ---------------------------------------------------------------------------------------------
# roles


def _rs_score(src: _Source) -> int:
    """How likely a channel is the reference: GNSS compasses and INS over gyros and magnetic sensors."""
    name = src.channel.name.split(":")[-1].upper()
    score = 0
    if name in ("PSATHPR", "PASHR", "PSXN23") or name.endswith("THS"):
        score += 3
    talker = name[:2]
    if talker == "IN":
        score += 3
    elif talker in _GNSS_TALKERS:
        score += 2
    elif talker not in _LOW_TALKERS and name not in ("PSATHPR", "PASHR", "PSXN23"):
        score += 1
    score += {"true": 1, "magnetic": -1}.get(src.channel.reference, 0)
    return score


def _listing(sources: list[_Source]) -> str:
    parts = []
    for s in sources:
        unit = "sentences" if "nmea" in s.formats else "samples"
        parts.append(f"{s.channel.name} ({s.channel.count} {unit})")
    return ", ".join(parts)


def _channel_list(sources: list[_Source]) -> list[dict[str, Any]]:
    return [
        {
            "name": s.channel.name,
            "count": s.channel.count,
            "unit": "sentences" if "nmea" in s.formats else "samples",
            "files": list(s.files),
        }
        for s in sorted(sources, key=_rs_score, reverse=True)
    ]


def _role_error(
    where: str,
    problem: str,
    kind: str,
    sources: list[_Source],
    role: str | None = None,
    wanted: str | None = None,
) -> RoleError:
    return RoleError(where, problem, kind=kind, channels=_channel_list(sources), role=role, wanted=wanted)


def _flags_example(sources: list[_Source]) -> str:
    """ "--ts A --rs B" with channels of these files (the likeliest reference as the RS)."""
    ranked = sorted(sources, key=_rs_score, reverse=True)
    if len(ranked) < 2:
        return "--ts NAME --rs NAME"
    return f"--ts {ranked[-1].channel.name} --rs {ranked[0].channel.name}"


def _find(sources: list[_Source], wanted: str, role: str, where: str) -> _Source:
    for s in sources:
        if s.channel.name == wanted:
            return s
    low = wanted.lower()
    hits = [s for s in sources if s.channel.name.lower() == low]
    if not hits:
        hits = [s for s in sources if s.channel.name.split(":")[-1].lower() == low]
    if len(hits) == 1:
        return hits[0]
    if len(hits) > 1:
        raise _role_error(
            where,
            f"{role} {wanted!r} is ambiguous: {', '.join(h.channel.name for h in hits)}",
            "ambiguous",
            hits,
            role,
            wanted,
        )
    raise _role_error(
        where,
        f"no channel or column named {wanted!r} for the {role} (found: {_listing(sources)})",
        "not_found",
        sources,
        role,
        wanted,
    )


# ---------------------------------------------------------------------------------------------
@dataclass
class ImportedFiles:
    """Files imported once, their channels joined across files: any number of pairings can be made
    of them (one per sensor under test) without reading a file again."""

    paths: list[Path]
    imports: list[FileImport]
    hashes: list[str]
    sizes: list[int]
    sources: list[_Source]
    warnings: list[str]

    @property
    def where(self) -> str:
        return ", ".join(imp.file for imp in self.imports)

    def channel(self, wanted: str, role: str = "sensor") -> Channel:
        return _find(self.sources, wanted, role, self.where).channel

    def spans(self) -> dict[str, tuple[float, float]]:
        return {
            s.channel.name: (float(s.channel.t[0]), float(s.channel.t[-1]))
            for s in self.sources
            if s.channel.count
        }


def _imported(
    ps: list[Path], imports: list[FileImport], hashes: list[str], sizes: list[int]
) -> ImportedFiles:
    warnings: list[str] = []
    sources = _join(imports, warnings)
    return ImportedFiles(ps, imports, hashes, sizes, sources, warnings)


def import_files(
    paths: Sequence[str | Path],
    *,
    columns: Sequence[str] | None = None,
    time: str | None = None,
    sheet: str | int | None = None,
    encoding: str | None = None,
    delimiter: str | None = None,
    decimal: str | None = None,
    modes: str = "AE",
) -> ImportedFiles:
    """Import trial files once (``columns``: the heading columns or channels wanted, for a single
    delimited or Excel file; None: every heading column found)."""
    cols = list(columns) if columns else None
    ps, imports, hashes, sizes = _import_all(
        paths,
        None,
        None,
        time=time,
        sheet=sheet,
        encoding=encoding,
        delimiter=delimiter,
        decimal=decimal,
        modes=modes,
        columns_wanted=cols,
    )
    return _imported(ps, imports, hashes, sizes)


def release_memory() -> None:
    """Hand the memory of dropped imports back to the system: pyarrow's allocator keeps what the
    parser freed (about twice the columns' size) for reuse, which the analysis after an import
    never asks of it. Call once the LoadedRun objects of the import are dropped."""
    pa = sys.modules.get("pyarrow")
    if pa is not None:
        pa.default_memory_pool().release_unused()
