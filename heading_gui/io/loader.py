"""The one entry point the CLI and the window use to turn trial files into a ``Run``.

``load_run`` sniffs each file's format (NMEA 0183, Excel, or delimited text), imports it, joins
channels of the same name across files (a log the logger split), picks the TS and the RS (as
asked, or guessed and said so), estimates their time offset, aligns them on common epochs and
returns the run with a JSON-able import report. Every problem is a ``HeadingImportError``.
"""

from __future__ import annotations

import itertools
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from heading_gui.analysis.run import Run

from .align import Aligned, LagEstimate, align, estimate_lag
from .hashing import sha256_file
from .model import (
    MAX_LINES_LISTED,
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
    "LoadedRun",
    "RoleError",
    "common_origin",
    "cut_window",
    "describe_files",
    "import_files",
    "load_run",
    "pair_run",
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


@dataclass(frozen=True)
class LoadedRun:
    """A run ready for the analysis, with the import report and the alignment summary."""

    run: Run
    report: dict[str, Any]
    alignment: dict[str, Any]
    imports: list[FileImport] = field(default_factory=list)
    #: First and last time stamp (the channels' clock) of every heading channel after joining files.
    spans: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: The clock value of the run's t == 0.
    t0: float = 0.0
    #: The files as this import read them (every channel, joined across files): a time line of the
    #: same source is drawn from them without reading the files again.
    imported: ImportedFiles | None = field(default=None, repr=False, compare=False)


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
            warnings.append(f"{name}: {n_dup} samples repeated at the joins between files were dropped")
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


def _one_source(src: _Source, extra: str = "") -> str:
    unit = "sentences" if "nmea" in src.formats else "samples"
    what = f"{src.channel.name}, {src.channel.count} {unit}"
    return f"only one heading source ({what}){extra}; need the TS and the RS"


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


def _same(a: Channel, b: Channel) -> bool:
    if a.count != b.count:
        return False
    # the heads first: two sensors' channels differ there, and a full compare of 12 h is 30 ms
    k = min(a.count, 4096)
    if not (np.array_equal(a.heading[:k], b.heading[:k]) and np.array_equal(a.t[:k], b.t[:k])):
        return False
    return (a.t is b.t or np.array_equal(a.t, b.t)) and np.array_equal(a.heading, b.heading)


def _choose_roles(
    sources: list[_Source], ts: str | None, rs: str | None, where: str, warnings: list[str]
) -> tuple[_Source, _Source, dict[str, Any], dict[str, Any]]:
    if not sources:
        raise _role_error(where, "no heading data found", "no_data", sources)
    if ts and rs:
        a, b = _find(sources, ts, "TS", where), _find(sources, rs, "RS", where)
        if a is b:
            raise _role_error(
                where,
                f"the TS and the RS are the same channel ({a.channel.name})",
                "same_channel",
                sources,
                wanted=a.channel.name,
            )
        if _same(a.channel, b.channel):
            warnings.append(f"{a.channel.name} and {b.channel.name} carry exactly the same headings")
        return a, b, {"guessed": False, "how": "given"}, {"guessed": False, "how": "given"}
    # channels that are copies of another (same unit, two sentences) are one source for guessing
    distinct: list[_Source] = []
    copies: list[str] = []
    for s in sorted(sources, key=_rs_score, reverse=True):
        twin = next((d for d in distinct if _same(d.channel, s.channel)), None)
        if twin is None:
            distinct.append(s)
        else:
            copies.append(f"{s.channel.name} repeats {twin.channel.name}")
    if ts or rs:
        given = _find(sources, ts or rs or "", "TS" if ts else "RS", where)
        rest = [s for s in distinct if s is not given and not _same(s.channel, given.channel)]
        if not rest:
            raise _role_error(where, _one_source(given), "one_source", [given])
        if len(rest) > 1:
            ranked = sorted(rest, key=_rs_score, reverse=True)
            if ts and _rs_score(ranked[0]) == _rs_score(ranked[1]):
                raise _role_error(
                    where,
                    f"cannot tell which channel is the RS: {_listing(rest)}; name it with --rs",
                    "cannot_tell",
                    rest,
                    "RS",
                )
            other = ranked[0] if ts else ranked[-1]
        else:
            other = rest[0]
        info_given = {"guessed": False, "how": "given"}
        info_other = {"guessed": True, "how": "the other heading source" if len(rest) == 1 else "most likely"}
        return (given, other, info_given, info_other) if ts else (other, given, info_other, info_given)
    if len(distinct) < 2:
        extra = f" ({'; '.join(copies)})" if copies else ""
        raise _role_error(where, _one_source(distinct[0], extra), "one_source", distinct)
    nmea = any("nmea" in s.formats for s in distinct)
    if not nmea:
        from .delimited import guess_roles

        names = [s.channel.name for s in distinct]
        t_name, r_name = guess_roles(names)
        if t_name is None or r_name is None or t_name == r_name:
            raise _role_error(
                where,
                f"cannot tell the TS from the RS among {_listing(distinct)}; "
                f"name them with --ts and --rs (e.g. {_flags_example(distinct)})",
                "cannot_tell",
                distinct,
            )
        a, b = _find(distinct, t_name, "TS", where), _find(distinct, r_name, "RS", where)
        how = {"guessed": True, "how": "column names"}
        if len(distinct) > 2:
            warnings.append(
                f"{len(distinct)} heading columns; {a.channel.name} taken as TS, {b.channel.name} as RS"
            )
        return a, b, dict(how), dict(how)
    if len(distinct) > 2:
        raise _role_error(
            where,
            f"{len(distinct)} heading channels ({_listing(distinct)}): "
            "cannot tell which are the TS and the RS; "
            f"choose them with --ts and --rs (e.g. {_flags_example(distinct)})",
            "cannot_tell",
            distinct,
        )
    x, y = distinct
    sx, sy = _rs_score(x), _rs_score(y)
    if sx == sy:
        raise _role_error(
            where,
            f"cannot tell the TS from the RS between {_listing(distinct)}; "
            f"choose them with --ts and --rs (e.g. {_flags_example(distinct)})",
            "cannot_tell",
            distinct,
        )
    rs_src, ts_src = (x, y) if sx > sy else (y, x)
    how = {"guessed": True, "how": "the RS is the more likely reference (talker and sentence type)"}
    warnings.append(
        f"TS and RS were guessed: TS = {ts_src.channel.name}, RS = {rs_src.channel.name}; "
        "name them if this is wrong"
    )
    if copies:
        warnings.append("; ".join(copies) + " (ignored for the guess)")
    return ts_src, rs_src, dict(how), dict(how)


# ---------------------------------------------------------------------------------------------
# report


def _merge_rejects(imports: list[FileImport]) -> dict[str, dict[str, Any]]:
    merged: dict[str, dict[str, Any]] = {}
    for imp in imports:
        for kind, c in imp.rejected.counts.items():
            m = merged.setdefault(kind, {"count": 0, "first_lines": []})
            m["count"] += c
            for ln in imp.rejected.lines.get(kind, []):
                if len(m["first_lines"]) < MAX_LINES_LISTED:
                    m["first_lines"].append({"file": imp.file, "line": ln})
    return merged


def _gap_report(aligned: Aligned, t0: float) -> list[dict[str, Any]]:
    return [
        {
            "start_s": g["start"] - t0,
            "end_s": g["end"] - t0,
            "duration_s": g["duration"],
            "sensor": g["sensor"],
        }
        for g in aligned.gaps
    ]


def _finite(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def load_run(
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
    epochs: Literal["slower", "ts", "rs"] = "slower",
    max_gap: float | None = None,
    align_lag: bool = False,
) -> LoadedRun:
    """Import trial files into one aligned ``Run`` with its import report.

    ``paths``: one or more files (one log per sensor, or a log split by the logger). ``ts``/``rs``
    name channels (NMEA: HEHDT, GPHDT, PSXN23...) or columns; guessed when not given. ``time``,
    ``sheet``, ``encoding``, ``delimiter``, ``decimal``: for delimited/Excel files. ``modes``: THS
    modes accepted. ``epochs``: whose time stamps the run keeps ("slower", "ts", "rs").
    ``max_gap``: seconds; default twice the slower sensor's sample period. ``align_lag``: apply the
    estimated TS lag before aligning (off by default).
    """
    if epochs not in ("slower", "ts", "rs"):
        raise HeadingImportError("", f"epochs must be 'slower', 'ts' or 'rs' (got {epochs!r})")
    ps, imports, hashes, sizes = _import_all(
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
    imported = _imported(ps, imports, hashes, sizes)
    return pair_run(imported, name=name, ts=ts, rs=rs, epochs=epochs, max_gap=max_gap, align_lag=align_lag)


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


def pair_run(
    imported: ImportedFiles,
    *,
    name: str | None = None,
    ts: str | None = None,
    rs: str | None = None,
    epochs: Literal["slower", "ts", "rs"] = "slower",
    max_gap: float | None = None,
    align_lag: bool = False,
) -> LoadedRun:
    """The run of one TS against the RS from files imported once (see ``load_run``)."""
    if epochs not in ("slower", "ts", "rs"):
        raise HeadingImportError("", f"epochs must be 'slower', 'ts' or 'rs' (got {epochs!r})")
    ps, imports, hashes, sizes = imported.paths, imported.imports, imported.hashes, imported.sizes
    where = imported.where
    warnings: list[str] = list(imported.warnings)
    sources = imported.sources
    ts_src, rs_src, ts_info, rs_info = _choose_roles(sources, ts, rs, where, warnings)
    tch, rch = ts_src.channel, rs_src.channel
    if tch.time_kind != rch.time_kind:
        raise HeadingImportError(
            where,
            f"{tch.name} has {tch.time_kind} time and {rch.name} {rch.time_kind} time: "
            "they cannot be aligned "
            "(log both with date and time, or both with the same kind of time stamps)",
        )
    if tch.reference != rch.reference and "unknown" not in (tch.reference, rch.reference):
        warnings.append(
            f"the TS ({tch.name}) is {tch.reference} heading and the RS ({rch.name}) "
            f"{rch.reference} heading: "
            "their difference includes the magnetic variation"
        )
    lag: LagEstimate = estimate_lag(tch, rch, max_gap=max_gap)
    applied = bool(align_lag and lag.observable and lag.lag_s is not None)
    if align_lag and not applied:
        warnings.append(f"the lag was not applied: {lag.note or 'not observable'}")
    try:
        aligned = align(tch, rch, epochs=epochs, max_gap=max_gap, lag=lag.lag_s if applied else 0.0)  # type: ignore[arg-type]
    except ValueError as exc:
        raise HeadingImportError(where, str(exc)) from exc
    n = int(aligned.t.size)
    if n < 3:
        raise HeadingImportError(
            where,
            f"only {n} aligned samples of {tch.name} and {rch.name}: their records hardly overlap in time "
            f"({tch.name} {_span_text(tch)}, {rch.name} {_span_text(rch)})",
        )
    t0 = float(aligned.t[0])
    epoch = tch.time_kind == "epoch"
    dropped = dict(aligned.dropped)
    if sum(dropped.values()):
        whose = "TS" if aligned.epochs == "ts" else "RS"
        warnings.append(
            f"{sum(dropped.values())} epochs of the {whose} dropped in alignment "
            f"({dropped['outside_span']} outside the other sensor's record, {dropped['in_gap']} in its gaps)"
        )
    if aligned.gaps:
        longest = max(g["duration"] for g in aligned.gaps)
        warnings.append(f"{len(aligned.gaps)} gaps in the data (longest {longest:.1f} s)")
    gaps = _gap_report(aligned, t0)
    lag_dict = lag.as_dict()
    alignment = {
        "lag_s": _finite(lag.lag_s),
        "lag_applied": applied,
        "std_at_lag": _finite(lag.std_at_lag),
        "std_at_zero": _finite(lag.std_at_zero),
        "epochs": aligned.epochs,
        "max_gap_s": _finite(aligned.details.get("max_gap_s")),
        "dropped": dropped,
        "correlation": _finite(lag.correlation),
        "lag_observable": lag.observable,
        "lag_note": lag.note,
        "interpolated": aligned.details.get("interpolated"),
        "samples": n,
    }
    files = []
    for p, imp, digest, size in zip(ps, imports, hashes, sizes, strict=True):
        rep = imp.report()
        rep.update({"path": str(p), "sha256": digest, "size_bytes": size})
        files.append(rep)
    for imp in imports:
        warnings[:0] = [f"{imp.file}: {w}" for w in imp.warnings]
    channels = []
    for s in sources:
        info = s.channel.info()
        info["files"] = list(s.files)
        info["span_s"] = (info["t_end"] - info["t_start"]) if s.channel.count else 0.0
        channels.append(info)
    report: dict[str, Any] = {
        "files": files,
        "lines_read": int(sum(imp.lines_read for imp in imports)),
        "lines_used": int(sum(imp.lines_used for imp in imports)),
        "rejected": _merge_rejects(imports),
        "channels": channels,
        "ts": {"channel": tch.name, **ts_info},
        "rs": {"channel": rch.name, **rs_info},
        "time_kind": tch.time_kind,
        "t_epoch0": t0 if epoch else None,
        "gaps": gaps,
        "lag": {k: (_finite(v) if isinstance(v, float) else v) for k, v in lag_dict.items()},
        "aligned": {
            "samples": n,
            "epochs": aligned.epochs,
            "dropped": dropped,
            "span_s": float(aligned.t[-1] - t0),
            "interpolated": aligned.details.get("interpolated"),
        },
        "warnings": warnings,
    }
    # The run's window on the files: seconds from the TS and RS's first common sample (the later
    # of their first samples); the end is one sample period past the last sample, so that
    # t_start <= t < t_end holds exactly the run's samples.
    origin = max(float(tch.t[0]), float(rch.t[0]))
    # the diff is ours: partitioned in place rather than copied (35 MB on a 12 h run)
    period = float(np.median(np.diff(aligned.t), overwrite_input=True)) if n > 1 else 0.0
    source = {
        "files": [{"path": str(p), "sha256": d} for p, d in zip(ps, hashes, strict=True)],
        "import": report,
        "alignment": alignment,
        "sensor": tch.name,
        "reference": rch.name,
        "window": {"t_start": t0 - origin, "t_end": float(aligned.t[-1]) - origin + period},
    }
    # the time origin moved in place when align's t is its own, into a new array when it is the
    # channel's (read-only), and not at all when the channel's time starts at 0
    t_run = aligned.t
    if t0 != 0.0:
        if t_run.flags.writeable:
            t_run -= t0
        else:
            t_run = t_run - t0
    run = Run(
        name=name or ps[0].stem,
        t=t_run,
        ts=aligned.ts,
        rs=aligned.rs,
        t_epoch0=t0 if epoch else None,
        source=source,
    )
    return LoadedRun(
        run=run,
        report=report,
        alignment=alignment,
        imports=imports,
        spans=imported.spans(),
        t0=t0,
        imported=imported,
    )


def _matches(name: str, wanted: str) -> bool:
    low = wanted.lower()
    return name == wanted or name.lower() == low or name.split(":")[-1].lower() == low


def common_origin(spans: dict[str, tuple[float, float]], channels: Sequence[str]) -> float | None:
    """The first common sample of the channels (the latest of their first samples; channels not in
    ``spans`` are ignored): the origin of run windows. None when no channel is found."""
    firsts = [a for name, (a, _) in spans.items() if any(_matches(name, c) for c in channels)]
    return max(firsts) if firsts else None


def cut_window(
    loaded: LoadedRun,
    window: tuple[float, float],
    channels: Sequence[str] = (),
    origin: float | None = None,
    name: str | None = None,
) -> LoadedRun:
    """The part of a loaded run with t_start <= t < t_end, t in seconds from the first common
    sample of ``channels`` (default: of its TS and RS), or from ``origin`` (the channels' clock).

    The cut run's times are seconds from that origin (so its samples have t in [t_start, t_end)).
    """
    from dataclasses import replace

    run = loaded.run
    src = run.source or {}
    if origin is None:
        names = list(channels) or [src.get("sensor", ""), src.get("reference", "")]
        origin = common_origin(loaded.spans, names)
        if origin is None:
            origin = common_origin(loaded.spans, [src.get("sensor", ""), src.get("reference", "")])
    if origin is None:
        origin = loaded.t0
    a, b = float(window[0]), float(window[1])
    rel = run.t + (loaded.t0 - origin)
    lo, hi = np.searchsorted(rel, a, side="left"), np.searchsorted(rel, b, side="left")
    where = ", ".join(f["path"] for f in src.get("files", [])) or run.name
    if hi - lo == 0:
        span = f"{rel[0]:.3f} to {rel[-1]:.3f} s" if rel.size else "no samples"
        raise HeadingImportError(
            where, f"run {run.name!r}: the window [{a:g}, {b:g}) s holds no samples (the data span {span})"
        )
    # each channel's samples in the window: what the pairing's share of a sensor is measured against
    counts: dict[str, int] = {}
    for imp in loaded.imports:
        for ch in imp.channels:
            k = int(np.searchsorted(ch.t, origin + b, "left") - np.searchsorted(ch.t, origin + a, "left"))
            counts[ch.name] = counts.get(ch.name, 0) + k
    source = {**src, "window": {"t_start": a, "t_end": b}, "window_counts": counts}
    cut = Run(
        name=name or run.name,
        t=rel[lo:hi],
        ts=run.ts[lo:hi],
        rs=run.rs[lo:hi],
        t_epoch0=origin if run.t_epoch0 is not None else None,
        excluded=run.excluded,
        source=source,
    )
    return replace(loaded, run=cut, t0=origin)


def release_memory() -> None:
    """Hand the memory of dropped imports back to the system: pyarrow's allocator keeps what the
    parser freed (about twice the columns' size) for reuse, which the analysis after an import
    never asks of it. Call once the LoadedRun objects of the import are dropped."""
    pa = sys.modules.get("pyarrow")
    if pa is not None:
        pa.default_memory_pool().release_unused()


def _span_text(ch: Channel) -> str:
    if not ch.count:
        return "empty"
    return f"{float(ch.t[0]):.3f} to {float(ch.t[-1]):.3f} s"
