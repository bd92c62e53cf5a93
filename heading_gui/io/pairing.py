"""TS–RS pairing, in one place: two sensors' channels into the paired samples of a run.

The readers (``io.loader``) turn files into channels; this module chooses the TS and the RS among
them (as asked, or guessed and said so), estimates their time offset, puts them on common epochs
(``io.align``: the same stamps as they are, one sensor interpolated onto the other's epochs, or the
nearest sample) and cuts runs as time windows. Every run says how its pairs were made
(``Run.pairing``, ``alignment.pairing`` in the JSON), so that the analysis can state what the
pairing may have done to D̃x. The trial model and the project call it once per run; every
problem is a ``HeadingImportError``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from heading_gui.analysis.run import PairingMethod, Run
from heading_gui.analysis.units import group_digits, plural, run_name_of

from .align import METHODS, Aligned, LagEstimate, align, estimate_lag
from .loader import (
    ImportedFiles,
    _find,
    _flags_example,
    _import_all,
    _imported,
    _listing,
    _role_error,
    _rs_score,
    _Source,
)
from .model import MAX_LINES_LISTED, Channel, FileImport, HeadingImportError

__all__ = [
    "LoadedRun",
    "common_origin",
    "cut_window",
    "load_run",
    "pair_run",
]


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


def _one_source(src: _Source, extra: str = "") -> str:
    unit = "sentences" if "nmea" in src.formats else "samples"
    what = f"{src.channel.name}, {src.channel.count} {unit}"
    return f"only one heading source ({what}){extra}; need the TS and the RS"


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


def _gaps_text(gaps: list[dict[str, Any]], where: str = "in the data") -> str | None:
    if not gaps:
        return None
    longest = max(g["duration_s"] for g in gaps)
    n = len(gaps)
    return f"{group_digits(n)} {'gap' if n == 1 else 'gaps'} {where} (longest {longest:.1f} s)"


def _window_warnings(loaded: LoadedRun, a: float, b: float) -> list[str]:
    """The import warnings of a run cut from a longer record, for that run: its own gaps (those
    overlapping [a, b), seconds from the record's first pair), and what the import said of the
    whole record, marked as such (a dropped line is counted per file, not placed in time)."""
    report = loaded.report
    gaps = report.get("gaps") or []
    whole = _gaps_text(gaps)
    inside = [g for g in gaps if g["end_s"] > a and g["start_s"] < b]
    out = [f"in the whole record of this run's files: {w}" for w in report.get("warnings", []) if w != whole]
    mine = _gaps_text(inside, "within this run's window")
    if mine:
        out.append(mine)
    return out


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
    pairing: PairingMethod = "interpolate",
) -> LoadedRun:
    """Import trial files into one aligned ``Run`` with its import report.

    ``paths``: one or more files (one log per sensor, or a log split by the logger). ``ts``/``rs``
    name channels (NMEA: HEHDT, GPHDT, PSXN23...) or columns; guessed when not given. ``time``,
    ``sheet``, ``encoding``, ``delimiter``, ``decimal``: for delimited/Excel files. ``modes``: THS
    modes accepted. ``epochs``: whose time stamps the run keeps ("slower", "ts", "rs").
    ``max_gap``: seconds; default twice the slower sensor's sample period. ``align_lag``: apply the
    estimated TS lag before aligning (off by default). ``pairing``: "interpolate" (default) or
    "nearest" (io.align.align).
    """
    _check_options(epochs, pairing)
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
    return pair_run(
        imported,
        name=name,
        ts=ts,
        rs=rs,
        epochs=epochs,
        max_gap=max_gap,
        align_lag=align_lag,
        pairing=pairing,
    )


def _check_options(epochs: str, pairing: str) -> None:
    if epochs not in ("slower", "ts", "rs"):
        raise HeadingImportError("", f"epochs must be 'slower', 'ts' or 'rs' (got {epochs!r})")
    if pairing not in METHODS:
        raise HeadingImportError("", f"pairing must be {' or '.join(METHODS)} (got {pairing!r})")


def pair_run(
    imported: ImportedFiles,
    *,
    name: str | None = None,
    ts: str | None = None,
    rs: str | None = None,
    epochs: Literal["slower", "ts", "rs"] = "slower",
    max_gap: float | None = None,
    align_lag: bool = False,
    pairing: PairingMethod = "interpolate",
) -> LoadedRun:
    """The run of one TS against the RS from files imported once (see ``load_run``)."""
    _check_options(epochs, pairing)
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
        aligned = align(
            tch,
            rch,
            epochs=epochs,  # type: ignore[arg-type]
            max_gap=max_gap,
            lag=lag.lag_s if applied else 0.0,
            method=pairing,
        )
    except ValueError as exc:
        raise HeadingImportError(where, str(exc)) from exc
    n = int(aligned.t.size)
    if n < 3:
        raise HeadingImportError(
            where,
            f"only {plural(n, 'aligned sample')} of {tch.name} and {rch.name}: their records hardly overlap "
            "in time "
            f"({tch.name} {_span_text(tch)}, {rch.name} {_span_text(rch)})",
        )
    t0 = float(aligned.t[0])
    epoch = tch.time_kind == "epoch"
    dropped = dict(aligned.dropped)
    if sum(dropped.values()):
        whose = "TS" if aligned.epochs == "ts" else "RS"
        why = [f"{group_digits(dropped['outside_span'])} outside the other sensor's record"]
        if pairing == "nearest":
            why.append(f"{group_digits(dropped['no_sample_near'])} with no sample within half a period")
            why.append(
                f"{group_digits(dropped['sample_taken'])} whose nearest sample was nearer another epoch"
            )
        else:
            why.append(f"{group_digits(dropped['in_gap'])} in its gaps")
        total = plural(sum(dropped.values()), "epoch")
        warnings.append(f"{total} of the {whose} dropped in alignment ({', '.join(why)})")
    gaps = _gap_report(aligned, t0)
    gap_warning = _gaps_text(gaps)
    if gap_warning:
        warnings.append(gap_warning)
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
        # how the pairs were made; the analysis adds what that may do to D̃x (RunResult.pairing)
        "pairing": {
            "method": aligned.pairing.method if aligned.pairing else "identical",
            "epochs": aligned.epochs,
        },
    }
    files = []
    for p, imp, digest, size in zip(ps, imports, hashes, sizes, strict=True):
        rep = imp.report()
        rep.update({"path": str(p), "sha256": digest, "size_bytes": size})
        files.append(rep)
    for imp in imports:
        warnings[:0] = [f"{imp.file}: {w}" for w in imp.warnings]
    # what the import says of the run's samples also goes into the run's own warnings (the
    # analysis copies "data_warnings" into RunResult.warnings): a loss in its files is never only
    # in the import report
    data_warnings = list(warnings)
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
        "data_warnings": data_warnings,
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
        name=name or run_name_of(str(ps[0])),
        t=t_run,
        ts=aligned.ts,
        rs=aligned.rs,
        t_epoch0=t0 if epoch else None,
        source=source,
        pairing=aligned.pairing,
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
        span = (
            f"{float(rel[0]):g} s to {float(rel[-1]):g} s from the first common sample"
            if rel.size
            else "no samples"
        )
        if rel.size and run.t_epoch0 is not None:
            span += f", {iso_utc(origin + float(rel[0]))} to {iso_utc(origin + float(rel[-1]))}"
        raise HeadingImportError(
            where, f"run {run.name!r}: the window [{a:g}, {b:g}) s holds no samples (the data span {span})"
        )
    # each channel's samples in the window: what the pairing's share of a sensor is measured against
    counts: dict[str, int] = {}
    for imp in loaded.imports:
        for ch in imp.channels:
            k = int(np.searchsorted(ch.t, origin + b, "left") - np.searchsorted(ch.t, origin + a, "left"))
            counts[ch.name] = counts.get(ch.name, 0) + k
    source = {
        **src,
        "window": {"t_start": a, "t_end": b},
        "window_counts": counts,
        "data_warnings": _window_warnings(loaded, a + origin - loaded.t0, b + origin - loaded.t0),
    }
    cut = Run(
        name=name or run.name,
        t=rel[lo:hi],
        ts=run.ts[lo:hi],
        rs=run.rs[lo:hi],
        t_epoch0=origin if run.t_epoch0 is not None else None,
        excluded=run.excluded,
        source=source,
        pairing=run.pairing.take(slice(lo, hi)) if run.pairing is not None else None,
    )
    return replace(loaded, run=cut, t0=origin)


def _span_text(ch: Channel) -> str:
    """A channel's time span for people: UTC dates for clock times (never "1306933631.000 s")."""
    if not ch.count:
        return "empty"
    a, b = float(ch.t[0]), float(ch.t[-1])
    if ch.time_kind == "epoch":
        return f"{iso_utc(a)} to {iso_utc(b)}"
    return f"{a:g} s to {b:g} s"


def iso_utc(t: float) -> str:
    """POSIX seconds as an ISO date and time, UTC (to the millisecond when there is a fraction)."""
    from datetime import UTC, datetime

    try:
        d = datetime.fromtimestamp(t, tz=UTC)
    except (OverflowError, OSError, ValueError):
        return f"{t:g} s"
    text = d.strftime("%Y-%m-%d %H:%M:%S")
    ms = round((t - math.floor(t)) * 1000)
    return (f"{text}.{ms:03d}" if 0 < ms < 1000 else text) + " UTC"
