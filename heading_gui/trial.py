"""The trial model, Qt-free: sources, sensors, runs as time windows per sensor under test.

A *source* is a set of files imported once (one log per sensor, or one long log), with the
heading channels found in it. A *sensor* is a heading instrument of the trial: a TS under test,
the RS, or an auxiliary one (AUX, only for the N-cornered hat), with its channel, type, serial
number and norm (``io.project.SensorEntry``, stored in the project file). A *run* is a time window
[t_start, t_end) on a source, in seconds from the source's first common sample (the latest of the
first samples of the sensors' channels), judged for one TS against the RS: it holds exactly the
samples with t_start <= t < t_end.

Every TS is judged against the RS in every run: verdicts and worst cases are per sensor (one
``TrialResult`` per TS, with that sensor's norm). The window, the CLI and the protocol use this
module; ``ui`` only displays and edits it. Layer: above io and analysis, below report and ui.
"""

from __future__ import annotations

import datetime as _dt
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import split as splitting
from .analysis.method import AnalysisError, analyze_trial
from .analysis.results import TrialResult, Verdict, _plain
from .analysis.run import Run
from .analysis.units import run_name_of
from .io.align import interpolate_heading
from .io.loader import ImportedFiles, import_files
from .io.model import HeadingImportError
from .io.pairing import LoadedRun, common_origin, cut_window, pair_run
from .io.project import SensorEntry

Sensor = SensorEntry
Window = tuple[float, float]

#: Import options that belong to the files (the rest pair a TS with the RS).
FILE_OPTIONS = ("time", "sheet", "encoding", "delimiter", "decimal", "modes")
PAIR_OPTIONS = ("epochs", "max_gap", "align_lag", "pairing")


# ---------------------------------------------------------------------------------------------
# windows given as text


_ISO_SPLIT = re.compile(r"-(?=\d{4}-\d\d-\d\d)")


def _time_value(text: str) -> float | _dt.datetime:
    text = text.strip()
    try:
        return float(text)
    except ValueError:
        pass
    try:
        stamp = _dt.datetime.fromisoformat(text)
    except ValueError:
        raise ValueError(f"{text!r} is neither seconds nor an ISO 8601 time") from None
    # logger stamps are UTC unless they say otherwise
    return stamp if stamp.tzinfo is not None else stamp.replace(tzinfo=_dt.UTC)


def parse_windows(spec: str) -> list[tuple[float | _dt.datetime, float | _dt.datetime]]:
    """'0-1800,1800-3600' or 'START/END' pairs of seconds or ISO 8601 times (an ISO time's own
    dashes are told apart from the separator: the end must start with a full date)."""
    out = []
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        if "/" in part:
            a, _, b = part.partition("/")
        elif "T" in part or ":" in part:
            pieces = _ISO_SPLIT.split(part, maxsplit=1)
            if len(pieces) != 2:
                raise ValueError(f"{part!r}: expected START-END (or START/END)")
            a, b = pieces
        else:
            m = re.fullmatch(r"\s*([+-]?[\d.eE+]+?)\s*-\s*([+-]?[\d.eE+]+)\s*", part)
            if not m:
                raise ValueError(f"{part!r}: expected START-END in seconds (e.g. 0-1800)")
            a, b = m.group(1), m.group(2)
        out.append((_time_value(a), _time_value(b)))
    if not out:
        raise ValueError("no window given")
    return out


def resolve_windows(
    raw: Sequence[tuple[float | _dt.datetime, float | _dt.datetime]], origin: float, epoch: bool, where: str
) -> list[Window]:
    """Windows in seconds from the first common sample (``origin``, the channels' clock)."""
    out: list[Window] = []
    for a, b in raw:
        ends = []
        for v in (a, b):
            if isinstance(v, _dt.datetime):
                if not epoch:
                    raise HeadingImportError(
                        where, "a window is given as a time of day but the data have relative time stamps"
                    )
                ends.append(v.timestamp() - origin)
            else:
                ends.append(float(v))
        if not (np.isfinite(ends[0]) and np.isfinite(ends[1]) and ends[0] < ends[1]):
            raise HeadingImportError(where, f"window [{ends[0]:g}, {ends[1]:g}) has no start < end")
        out.append((ends[0], ends[1]))
    return out


# ---------------------------------------------------------------------------------------------
# a source and its runs


@dataclass
class SourceData:
    """One source imported once: its channels, and the origin of its windows."""

    name: str
    imported: ImportedFiles
    origin: float  # the first common sample of the sensors' channels, in the channels' clock
    epoch: bool
    options: dict[str, Any] = field(default_factory=dict)

    def channel_t(self, name: str) -> np.ndarray:
        return self.imported.channel(name).t - self.origin


def load_source(
    paths: Sequence[str | Path],
    sensors: Sequence[Sensor],
    name: str | None = None,
    *,
    imported: ImportedFiles | None = None,
    **options: Any,
) -> SourceData:
    """Import a source's files once; the sensors' channels set the origin of its windows.

    ``imported``: these files as an import of a run already read them (``LoadedRun.imported``):
    used as they are, the same bytes, not read again. A sensor whose channel they lack raises
    HeadingImportError, as a file without it would."""
    if imported is None:
        file_opts = {k: v for k, v in options.items() if k in FILE_OPTIONS and v is not None}
        columns = [s.column for s in sensors] or None
        imported = import_files(paths, columns=columns, **file_opts)
    for s in sensors:
        imported.channel(s.column, s.role)  # a missing channel is said now, naming the sensor's role
    spans = imported.spans()
    origin = common_origin(spans, [s.column for s in sensors])
    if origin is None:
        origin = min(a for a, _ in spans.values()) if spans else 0.0
    kinds = {src.channel.time_kind for src in imported.sources}
    return SourceData(
        name=name or run_name_of(str(paths[0])),
        imported=imported,
        origin=float(origin),
        epoch=kinds == {"epoch"},
        options=dict(options),
    )


def pair(source: SourceData, ts: Sensor | None, rs: Sensor | None, name: str | None = None) -> LoadedRun:
    """The whole source's run of one TS against the RS."""
    opts = {k: v for k, v in source.options.items() if k in PAIR_OPTIONS and v is not None}
    loaded = pair_run(
        source.imported,
        name=name or source.name,
        ts=ts.column if ts else source.options.get("ts"),
        rs=rs.column if rs else source.options.get("rs"),
        **opts,
    )
    if ts is not None:
        loaded.run.source["sensor_name"] = ts.name
    return loaded


def split_windows(source: SourceData, loaded: LoadedRun, kind: str, value: float) -> list[Window]:
    """Windows proposed by a split, found on a TS-RS pairing of the source (its epochs: the gaps of
    either sensor; its RS heading: the course)."""
    t = loaded.run.t + (loaded.t0 - source.origin)
    return splitting.split(t, loaded.run.rs, kind, value)


def source_runs(
    source: SourceData,
    tested: Sequence[Sensor | None],
    reference: Sensor | None,
    windows: Sequence[Window] | None = None,
    split: tuple[str, float] | None = None,
) -> tuple[list[Run], list[Window] | None]:
    """Every TS against the RS in every window of the source (the whole source when there are
    none); run names are the source's, numbered per window (name.1, name.2, ...) when cut. With a
    split, the windows are found on the first TS's pairing and used for every TS."""
    whole = [pair(source, ts, reference) for ts in tested]
    if split is not None:
        windows = split_windows(source, whole[0], *split)
        if not windows:
            raise HeadingImportError(
                source.imported.where, f"the split {split[0]}={split[1]:g} found no run in the data"
            )
    runs: list[Run] = []
    for loaded in whole:
        if windows is None:
            runs.append(loaded.run)
            continue
        for k, w in enumerate(windows, start=1):
            name = f"{source.name}.{k}" if len(windows) > 1 else source.name
            runs.append(cut_window(loaded, w, origin=source.origin, name=name).run)
    return runs, list(windows) if windows is not None else None


# ---------------------------------------------------------------------------------------------
# common epochs of all sensors (for the hat)


def common_epochs(source: SourceData, sensors: Sequence[Sensor], max_gap: float | None = None) -> np.ndarray:
    """The headings of all the sensors on common epochs: the slowest sensor's (the RS's on a tie),
    the others interpolated wrap-safe (never across a gap of more than twice the slower of the two
    sample periods, never outside their span); epochs where one is missing are dropped. Returns an
    array (epochs, 1 + N): time in seconds from the source's origin, then one column per sensor."""
    chans = [source.imported.channel(s.column, s.role) for s in sensors]
    periods = [float(np.median(np.diff(c.t), overwrite_input=True)) if c.count > 1 else np.inf for c in chans]
    order = sorted(range(len(chans)), key=lambda i: (-periods[i], sensors[i].role != "RS"))
    base = chans[order[0]]
    t = base.t
    cols: list[np.ndarray] = []
    ok = np.ones(t.size, dtype=bool)
    for c, p in zip(chans, periods, strict=True):
        if c is base:
            cols.append(c.heading)
            continue
        gap = max_gap if max_gap is not None else 2.0 * max(p, periods[order[0]])
        h, valid, _ = interpolate_heading(t, c.t, c.heading, gap)
        cols.append(h)
        ok &= valid
    return np.column_stack([t[ok] - source.origin, *(col[ok] for col in cols)])


def hat_blocks(
    source: SourceData, sensors: Sequence[Sensor], windows: Sequence[Window] | None
) -> list[np.ndarray]:
    table = common_epochs(source, sensors)
    if windows is None:
        return [table[:, 1:]]
    return [table[splitting.select(table[:, 0], w), 1:] for w in windows]


# ---------------------------------------------------------------------------------------------
# analysis per sensor


@dataclass(frozen=True)
class SensorResult:
    sensor: Sensor
    result: TrialResult

    def to_dict(self) -> dict[str, Any]:
        d = self.result.to_dict()
        out = {
            "name": self.sensor.name,
            "role": self.sensor.role,
            "channel": self.sensor.column,
            "type": self.sensor.type,
            "serial": self.sensor.serial,
            "norm": self.result.settings.norms.sigma_max,
            "norm_unit": self.result.settings.units,
            "runs": [r.name for r in self.result.runs],
            "worst": d["worst"],
            "verdict": d["verdict"],
            "pooled_mean": d["pooled_mean"],
        }
        if "imo_a424" in d:
            out["imo_a424"] = d["imo_a424"]
        return out


@dataclass(frozen=True)
class TrialAnalysis:
    """The verdicts of every TS (one ``TrialResult`` each) and the hat, if computed."""

    settings: Any
    sensors: tuple[SensorResult, ...]
    hat: Any = None  # analysis.hat.HatResult
    warnings: tuple[str, ...] = ()

    @property
    def verdict(self) -> Verdict:
        return Verdict.worst([s.result.verdict for s in self.sensors])

    @property
    def runs(self) -> tuple[Any, ...]:
        """Every sensor's runs (RunResult), sensor after sensor."""
        return tuple(r for s in self.sensors for r in s.result.runs)

    @property
    def software(self) -> dict[str, str]:
        return dict(self.sensors[0].result.software)

    @property
    def trial_warnings(self) -> tuple[str, ...]:
        """Every sensor's trial warnings (prefixed with the sensor when there are several), then the
        trial's own (the hat's)."""
        several = len(self.sensors) > 1
        out = [f"{s.sensor.name}: {w}" if several else w for s in self.sensors for w in s.result.warnings]
        return (*out, *self.warnings)

    def to_dict(self) -> dict[str, Any]:
        """As ``TrialResult.to_dict`` for one TS (its "worst" kept), plus "sensors" (always) and
        "hat" (when computed); with several TS the runs of all, and no top-level "worst"."""
        if len(self.sensors) == 1:
            d = self.sensors[0].result.to_dict()
        else:
            first = self.sensors[0].result.to_dict()
            d = {
                "software": first["software"],
                "settings": first["settings"],
                "settings_sha256": first["settings_sha256"],
                "runs": [r for s in self.sensors for r in s.result.to_dict()["runs"]],
                "verdict": self.verdict.value,
                "warnings": [f"{s.sensor.name}: {w}" for s in self.sensors for w in s.result.warnings],
            }
        d["sensors"] = [s.to_dict() for s in self.sensors]
        d["warnings"] = list(d.get("warnings", [])) + list(self.warnings)
        if self.hat is not None:
            d["hat"] = _plain(self.hat.to_dict())
        return d


def group_by_sensor(runs: Sequence[Run], sensors: Sequence[Sensor] = ()) -> list[tuple[Sensor, list[Run]]]:
    """Runs grouped by the TS they judge (``source["sensor_name"]``, set where a trial names its
    sensors); runs without one form one group, the single TS of a classic trial."""
    groups: dict[str, list[Run]] = {}
    for r in runs:
        groups.setdefault((r.source or {}).get("sensor_name") or "", []).append(r)
    out = []
    for key, group in groups.items():
        sensor = next((s for s in sensors if s.name == key), None)
        if sensor is None:
            tested = [s for s in sensors if s.role == "TS"]
            if not key and len(tested) == 1:
                sensor = tested[0]
            else:
                channel = (group[0].source or {}).get("sensor") or "TS"
                sensor = Sensor(key or channel, "TS", channel)
        out.append((sensor, group))
    return out


def analyze_sensors(groups: Sequence[tuple[Sensor, list[Run]]], settings: Any) -> TrialAnalysis:
    """Each TS's runs against its own norm (the sensor's, else the settings' σ_max): its verdicts,
    worst case and (variant B) pooled mean are its own. Run names get the sensor's name
    (``run/SENSOR``) when two sensors' runs have the same name, so that every run stays
    identifiable."""
    results = []
    names = [r.name for _, runs in groups for r in runs]
    several = len(set(names)) < len(names)
    for sensor, runs in groups:
        own = sensor.norm_in(settings.units)  # kept in its own unit: 0.1° is 6′ in arcmin
        s = settings.with_changes(sigma_max=own) if own is not None else settings
        if several:
            runs = [replace(r, name=f"{r.name}/{sensor.name}") for r in runs]
        try:
            results.append(SensorResult(sensor, analyze_trial(runs, s)))
        except AnalysisError as e:
            raise AnalysisError(e.run, f"{e.problem} (sensor {sensor.name})") from None
    return TrialAnalysis(settings=settings, sensors=tuple(results))


def with_hat(analysis: TrialAnalysis, hat: Any) -> TrialAnalysis:
    return replace(analysis, hat=hat, warnings=tuple(analysis.warnings) + tuple(hat.warnings))


def compute_hat(
    sources: Sequence[SourceData],
    sensors: Sequence[Sensor],
    windows: Sequence[Sequence[Window] | None],
    settings: Any,
) -> Any:
    """The N-cornered hat of all the sensors over the runs' windows of every source (each window a
    block about its own mean), in the settings' unit; the RS checked against σ_ref,max."""
    from .analysis.hat import n_cornered_hat

    blocks: list[np.ndarray] = []
    for src, wins in zip(sources, windows, strict=True):
        blocks += hat_blocks(src, sensors, wins)
    rs = next((s for s in sensors if s.role == "RS"), None)
    own = rs.norm_in(settings.units) if rs is not None else None
    ref_max = own if own is not None else settings.effective().sigma_ref_max
    return n_cornered_hat(
        [s.name for s in sensors],
        blocks,
        p=settings.p,
        unit=settings.units,
        scale=settings.per_degree,
        reference=rs.name if rs is not None else None,
        reference_max=ref_max,
    )


def project_hat(project: Any, settings: Any) -> Any:
    """The N-cornered hat of a project's sensors (three or more) over its included runs' windows.

    Each source is imported again from its files, the SHA-256 of the bytes read checked against the
    project's; None when the project has fewer than three sensors."""
    sensors = list(getattr(project, "sensors", []) or [])
    if len(sensors) < 3:
        return None
    from .io.project import ProjectError

    groups: dict[tuple[str, ...], list[Any]] = {}
    for e in project.runs:
        if e.include:
            groups.setdefault(tuple(e.files), []).append(e)
    sources, windows = [], []
    for entries in groups.values():
        first = entries[0]
        src = load_source(
            [project.resolve(f) for f in first.files], sensors, name=first.name, **first.options
        )
        if list(src.imported.hashes) != list(first.sha256):
            raise ProjectError(
                str(project.path), f"run {first.name!r}: an input file changed since it was added"
            )
        wins = sorted({e.window for e in entries if e.window is not None})
        sources.append(src)
        windows.append(wins if wins and all(e.window is not None for e in entries) else None)
    return compute_hat(sources, sensors, windows, settings)


def analyze_project(project: Any, settings: Any = None, *, hat: bool = True) -> TrialAnalysis:
    """A loaded trial project analysed as `heading-gui analyze PROJECT` does: its included runs, each
    judged for its own sensor under test, with the project's settings (or ``settings``) and, for
    three or more sensors, the N-cornered hat. The public entry point for scripts (see examples/)."""
    settings = settings if settings is not None else project.settings
    if settings is None:
        from .io.project import ProjectError

        raise ProjectError(str(project.path), "the project has no norms and settings; set them in the window")
    runs = []
    for entry in project.runs:
        if entry.include:
            run = project.load_run(entry).run
            if entry.sensor:
                run.source["sensor_name"] = entry.sensor
            runs.append(run)
    analysis = analyze_sensors(group_by_sensor(runs, project.sensors), settings)
    found = project_hat(project, settings) if hat else None
    return with_hat(analysis, found) if found is not None else analysis


__all__ = [
    "Sensor",
    "SensorResult",
    "SourceData",
    "TrialAnalysis",
    "analyze_project",
    "analyze_sensors",
    "common_epochs",
    "compute_hat",
    "group_by_sensor",
    "hat_blocks",
    "load_source",
    "pair",
    "parse_windows",
    "project_hat",
    "resolve_windows",
    "source_runs",
    "split_windows",
    "with_hat",
]
