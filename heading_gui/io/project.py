"""The trial project file (.hgtrial): JSON with a format_version, written atomically.

It holds the trial metadata, the sources (input files relative to the project file, their import
settings, the SHA-256 of each input, the heading channels found), the sensors (name, role TS / RS /
AUX, channel, type, serial number, norm), the runs (a source, the TS judged, a time window on the
source, excluded intervals), the norms and the analysis settings. Loading validates everything
and says what is wrong; an input whose hash no longer matches is reported and never silently used.

Every norm carries its unit (``settings.norms.unit``, ``sensors[].norm_unit``), so a change of the
results' unit (``settings.units``) never re-reads one: 0.1° stays 0.1°, shown as 6′. A file
written before the norms stated their unit has them in its ``settings.units``, as then.

Format versions: 1 stored each run's files inline (one run = its whole files); 2 (written now)
stores the sources once and the runs as windows on them. A version-1 file still opens: each of its
runs becomes one run over the whole of its files (window null), with no sensors listed.

In memory a ``RunEntry`` still carries its source's files, hashes and options (the window edits
them per run); ``save`` groups runs with the same files, hashes and options into one source.

Run windows are [t_start, t_end) in seconds from the source's first common sample (the latest of
the first samples of the channels the trial uses): a run holds exactly the samples with
t_start <= t < t_end.
"""

from __future__ import annotations

import codecs
import json
import math
import os
import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from .._version import __version__
from ..analysis.settings import Settings, SettingsError, describe, describe_keys, finite_number
from ..analysis.units import PER_DEGREE, convert_norm
from ..atomic import Written, remove_stale_temps, save_bytes
from .hashing import sha256_file, sha256_input
from .model import HeadingImportError

FORMAT_VERSION = 2
SUFFIX = ".hgtrial"
IMPORT_OPTIONS = (
    "ts",
    "rs",
    "time",
    "sheet",
    "encoding",
    "delimiter",
    "decimal",
    "modes",
    "epochs",
    "max_gap",
    "align_lag",
    "pairing",
)
MAX_PROJECT_BYTES = 50 * 1024 * 1024
#: Text limits (characters): one-line fields (title, ship, sensors, serial numbers, operator,
#: organisation, dates, place, run names, column names), the remarks, and a stored file path.
#: The window's fields have the same maximum lengths; the protocol lays these texts out.
MAX_LINE_CHARS = 200
MAX_REMARKS_CHARS = 10_000
MAX_PATH_CHARS = 4096
#: Count limits: runs in a trial, files in a run, excluded intervals in a run, Excel sheet number.
MAX_RUNS = 1000
MAX_FILES_PER_RUN = 1000
MAX_EXCLUDED = 10_000
MAX_SHEET = 65_535
#: Sensors in a trial, heading channels listed per source.
MAX_SENSORS = 100
MAX_CHANNELS = 1000
ROLES = ("TS", "RS", "AUX")
EPOCHS = ("slower", "ts", "rs")
PAIRINGS = ("interpolate", "nearest")
#: Delimiter names the delimited reader takes besides a single character.
DELIMITER_NAMES = ("tab", "\\t", "comma", "semicolon", "semi")


class ProjectError(HeadingImportError):
    """A project file that cannot be used; names the file and the field."""


def file_name(stored: str) -> str:
    """The file name of a stored path, whichever system wrote it (a Windows path on Linux too)."""
    return stored.replace("\\", "/").rstrip("/").rsplit("/", 1)[-1]


def find_moved_file(name: str, sha256: str, folders: list[Path]) -> Path | None:
    """The first ``folder/name`` whose SHA-256 is ``sha256`` (hashed as the import reads it), else None.

    Only the same name with the same contents counts: a file found this way is the very file the
    trial recorded, so it can be re-linked without asking.
    """
    for folder in folders:
        candidate = folder / name
        if candidate.is_file() and sha256_input(candidate) == sha256:
            return candidate
    return None


@dataclass(frozen=True)
class FolderMatch:
    """What "Locate all in folder…" found for one input file of a run.

    ``status``: "same" (the file of that name in the folder has the recorded SHA-256), "differs"
    (it has other contents: ``sha256`` is what it holds), "unreadable" (the import would refuse it),
    "absent" (no such file in the folder and the stored path is missing too) or "present" (not in
    the folder, but still where it was).
    """

    run: str
    index: int
    stored: str
    candidate: Path
    status: str
    expected: str
    sha256: str | None = None

    def describe(self) -> str:
        """The outcome in plain words, for the window's message."""
        name = file_name(self.stored)
        if self.status == "same":
            return f"{self.run}: {name} found in {self.candidate.parent}, same contents: re-linked"
        if self.status == "differs":
            got = (self.sha256 or "?")[:16]
            return (
                f"{self.run}: {name} in {self.candidate.parent} is NOT the file added to the trial: "
                f"its contents differ (SHA-256 {got}… instead of {self.expected[:16]}…); not re-linked. "
                "If the change is intended, use Locate input file… on this run (you are asked to confirm)"
            )
        if self.status == "absent":
            return f"{self.run}: no file named {name} in {self.candidate.parent}"
        if self.status == "unreadable":
            return (
                f"{self.run}: {name} in {self.candidate.parent} cannot be read as an input "
                "(not a regular file, too large, or no permission); not re-linked"
            )
        return f"{self.run}: {name} is not in {self.candidate.parent}; the file where it was is kept"


@dataclass
class TrialMeta:
    title: str = ""
    ship: str = ""
    ts_type: str = ""
    ts_serial: str = ""
    rs_type: str = ""
    rs_serial: str = ""
    operator: str = ""
    organisation: str = ""
    date_start: str = ""
    date_end: str = ""
    place: str = ""
    latitude: float | None = None
    remarks: str = ""
    #: The test protocol's number: this trial's, never taken over by the next one.
    protocol_number: str = ""
    sigma_ref_origin: str = ""  # where the known σ_ref came from (e.g. the N-cornered hat), for the protocol
    #: The trial's conditions ("sea state 3, 12 kn") and the basis of σ_ref ("calibration certificate
    #: …"): this trial's, entered in the protocol dialog or `heading-gui report`, printed on the protocol.
    conditions: str = ""
    sigma_ref_basis: str = ""


@dataclass
class SensorEntry:
    """One heading sensor of the trial: a TS under test, the RS, or an auxiliary one (for the hat)."""

    name: str
    role: str = "TS"  # "TS", "RS" or "AUX"
    channel: str | None = None  # column or NMEA channel in the sources (None: the name)
    type: str = ""
    serial: str = ""
    norm: float | None = None  # σ_max (TS) or σ_ref,max (RS); None: the settings'
    #: The unit of ``norm``, kept with it: a change of the settings' unit never re-reads it (0.1°
    #: stays 0.1°, as 6′). None: the settings' unit (a project saved without settings).
    norm_unit: str | None = None

    @property
    def column(self) -> str:
        return self.channel or self.name

    def norm_in(self, unit: str) -> float | None:
        """The sensor's own norm expressed in ``unit`` (None: it has none)."""
        if self.norm is None:
            return None
        return convert_norm(self.norm, self.norm_unit or unit, unit)


@dataclass
class RunEntry:
    name: str
    files: list[str]  # as stored: relative to the project file where possible
    sha256: list[str] = field(default_factory=list)
    options: dict[str, Any] = field(default_factory=dict)
    excluded: list[tuple[float, float]] = field(default_factory=list)
    include: bool = True
    left_out_reason: str = ""  # why the user left the run out (printed in the protocol)
    sensor: str | None = None  # the TS judged in this run (a sensor's name); None: options' ts or guessed
    window: tuple[float, float] | None = None  # [t_start, t_end) s from the first common sample; None: all
    source: str | None = None  # the name of its source in the file (kept across a save when unique)
    channels: list[str] = field(default_factory=list)  # heading channels of the source, when known


@dataclass
class Project:
    meta: TrialMeta = field(default_factory=TrialMeta)
    runs: list[RunEntry] = field(default_factory=list)
    settings: Settings | None = None
    path: Path | None = None
    sensors: list[SensorEntry] = field(default_factory=list)
    #: What the last ``save`` wrote (the SHA-256 and size of its bytes): the file as this process
    #: left it, never a read-back, which may already be another window's save.
    written: Written | None = field(default=None, repr=False, compare=False)

    def sensor(self, name: str | None) -> SensorEntry | None:
        return next((s for s in self.sensors if s.name == name), None) if name else None

    @property
    def reference(self) -> SensorEntry | None:
        return next((s for s in self.sensors if s.role == "RS"), None)

    @property
    def folder(self) -> Path:
        return self.path.parent if self.path is not None else Path.cwd()

    def resolve(self, stored: str) -> Path:
        p = Path(stored)
        return p if p.is_absolute() else (self.folder / p)

    def relative(self, path: str | Path, folder: Path | None = None) -> str:
        """Store paths relative to the project's folder so a trial folder can be moved as a whole."""
        folder = folder or self.folder
        p = Path(path).resolve()
        try:
            return Path(os.path.relpath(p, folder.resolve())).as_posix()
        except ValueError:  # another drive on Windows
            return str(p)

    def add_run(
        self,
        name: str,
        files: list[str | Path],
        options: dict[str, Any] | None = None,
        sha256: list[str] | None = None,
    ) -> RunEntry:
        entry = RunEntry(
            name=name,
            files=[self.relative(f) for f in files],
            sha256=sha256 if sha256 is not None else [sha256_file(f) for f in files],
            options=dict(options or {}),
        )
        self.runs.append(entry)
        return entry

    def search_folders(self, entries: list[RunEntry] | None = None) -> list[Path]:
        """Where a missing input may have gone: beside the project, then the folders of the inputs
        (of ``entries``, default all runs) that are still found, each folder once."""
        folders: list[Path] = []
        seen: set[str] = set()

        def add(folder: Path) -> None:
            key = os.path.normcase(str(folder.resolve()))
            if key not in seen:
                seen.add(key)
                folders.append(folder)

        add(self.folder)
        for e in self.runs if entries is None else entries:
            for stored in e.files:
                p = self.resolve(stored)
                if p.is_file():
                    add(p.parent)
        return folders

    def relink_candidates(self, entry: RunEntry, entries: list[RunEntry] | None = None) -> dict[int, Path]:
        """The missing inputs of ``entry`` found, by name and SHA-256, in ``search_folders``:
        {index in entry.files: path}. Inputs that are where the project says are not looked for."""
        missing = [i for i, stored in enumerate(entry.files) if not self.resolve(stored).is_file()]
        if not missing:
            return {}
        folders = self.search_folders(entries)
        found: dict[int, Path] = {}
        for i in missing:
            hit = find_moved_file(file_name(entry.files[i]), entry.sha256[i], folders)
            if hit is not None:
                found[i] = hit
        return found

    def locate_in_folder(self, folder: str | Path, entries: list[RunEntry]) -> list[FolderMatch]:
        """Look for every input of ``entries`` by name in one folder and compare its SHA-256 with
        the recorded one (see FolderMatch); nothing is changed here."""
        where = Path(folder)
        out: list[FolderMatch] = []
        for e in entries:
            for i, (stored, expected) in enumerate(zip(e.files, e.sha256, strict=True)):
                candidate = where / file_name(stored)
                if candidate.is_file():
                    got = sha256_input(candidate)
                    status = "unreadable" if got is None else ("same" if got == expected else "differs")
                    out.append(FolderMatch(e.name, i, stored, candidate, status, expected, got))
                else:
                    status = "present" if self.resolve(stored).is_file() else "absent"
                    out.append(FolderMatch(e.name, i, stored, candidate, status, expected))
        return out

    def _where(self) -> str:
        return str(self.path) if self.path else "project"

    def _check_present(self, entry: RunEntry) -> None:
        for stored in entry.files:
            path = self.resolve(stored)
            if not path.is_file():
                raise ProjectError(
                    self._where(), f"run {entry.name!r}: input file {stored} not found (looked in {path})"
                )

    def _check_hashes(self, entry: RunEntry, actual: list[str]) -> None:
        for stored, expected, got in zip(entry.files, entry.sha256, actual, strict=True):
            if got != expected:
                raise ProjectError(
                    self._where(),
                    f"run {entry.name!r}: input file {stored} has changed since it was added to the trial "
                    f"(SHA-256 {got[:16]}… instead of {expected[:16]}…); "
                    "re-add it if the change is intended",
                )

    def verify(self, entry: RunEntry) -> None:
        """Raise ProjectError when an input is missing or its SHA-256 changed since it was added.

        For a check only: ``load_run`` does not call it, as the file could change between this
        read and the import's; it compares the hash of the very bytes it imported instead.
        """
        self._check_present(entry)
        self._check_hashes(entry, [sha256_file(self.resolve(f)) for f in entry.files])

    def load_run(self, entry: RunEntry, **overrides: Any) -> Any:
        """Import one run, with the project's excluded intervals applied.

        The SHA-256 checked against the project's is that of the bytes the loader parsed (each
        input is read once), so an input swapped during the import is refused, never analysed
        under the old file's hash.
        """
        from dataclasses import replace

        from .pairing import cut_window, load_run

        self._check_present(entry)
        opts = {**entry.options, **self._sensor_options(entry)}
        opts.update({k: v for k, v in overrides.items() if v is not None})
        loaded = load_run([self.resolve(f) for f in entry.files], name=entry.name, **opts)
        self._check_hashes(entry, [f["sha256"] for f in loaded.run.source["files"]])
        if entry.window is not None:
            loaded = cut_window(loaded, entry.window, self.channel_names())
        run = replace(loaded.run, excluded=tuple(tuple(x) for x in entry.excluded))
        return replace(loaded, run=run)

    def _sensor_options(self, entry: RunEntry) -> dict[str, Any]:
        """The run's TS and the trial's RS as the loader's ts/rs (they override the source's)."""
        out: dict[str, Any] = {}
        ts = self.sensor(entry.sensor)
        if ts is not None:
            out["ts"] = ts.column
        if ts is not None and self.reference is not None:
            out["rs"] = self.reference.column
        return out

    def channel_names(self) -> list[str]:
        """The channels the trial's sensors use: their first common sample is a window's origin."""
        return [s.column for s in self.sensors]

    def load_runs(self, **overrides: Any) -> list[Any]:
        return [self.load_run(e, **overrides) for e in self.runs if e.include]

    def sources(self, files: list[list[str]] | None = None) -> tuple[list[dict[str, Any]], list[str]]:
        """The runs' sources as stored (runs with the same files, hashes and options share one) and
        the source name of each run. ``files``: the runs' file lists to store (default their own)."""
        files = files if files is not None else [list(e.files) for e in self.runs]
        out: list[dict[str, Any]] = []
        keys: dict[str, dict[str, Any]] = {}
        names: list[str] = []
        taken: set[str] = set()
        for e, fl in zip(self.runs, files, strict=True):
            key = json.dumps([fl, e.sha256, e.options], sort_keys=True)
            src = keys.get(key)
            if src is None:
                wanted = e.source or e.name
                name, k = wanted, 2
                while name in taken:
                    name, k = f"{wanted} ({k})", k + 1
                taken.add(name)
                src = {
                    "name": name,
                    "files": list(fl),
                    "sha256": list(e.sha256),
                    "options": dict(e.options),
                    "channels": [],
                }
                keys[key] = src
                out.append(src)
            for ch in e.channels:
                if ch not in src["channels"]:
                    src["channels"].append(ch)
            names.append(src["name"])
        return out, names

    def to_dict(self, folder: Path | None = None, files: list[list[str]] | None = None) -> dict[str, Any]:
        sources, names = self.sources(files)
        return {
            "format_version": FORMAT_VERSION,
            "software": {"name": "heading-gui", "version": __version__},
            "meta": asdict(self.meta),
            "settings": self.settings.to_dict() if self.settings is not None else None,
            "sources": sources,
            "sensors": [asdict(s) for s in self.sensors],
            "runs": [
                {
                    "name": e.name,
                    "source": name,
                    "sensor": e.sensor,
                    "window": list(e.window) if e.window is not None else None,
                    "excluded": [list(x) for x in e.excluded],
                    "include": e.include,
                    "left_out_reason": e.left_out_reason,
                }
                for e, name in zip(self.runs, names, strict=True)
            ],
        }

    def save(self, path: str | Path | None = None, *, expect_sha256: str | None = None) -> Path:
        """Write atomically; a new location rewrites the stored relative paths.

        ``expect_sha256``: replace the file only if it still holds those bytes (what this window
        read or last wrote), checked and replaced as one step (``atomic.save_bytes``); else
        ``atomic.ChangedOnDisk`` and nothing is written.
        """
        target = Path(path) if path is not None else self.path
        if target is None:
            raise ValueError("no path to save the project to")
        if target.suffix.lower() != SUFFIX:
            target = target.with_suffix(SUFFIX)
        new_folder = target.resolve().parent
        files = [list(e.files) for e in self.runs]
        if self.path is None or new_folder != self.folder.resolve():
            files = [[self.relative(self.resolve(f), new_folder) for f in e.files] for e in self.runs]
        data = self.to_dict(files=files)
        try:
            # What load_project would refuse is never written: a saved trial always opens again.
            project_from_dict(json.loads(json.dumps(data)), target)
        except ProjectError as e:
            raise ValueError(f"the trial cannot be saved as it is: {e.problem}") from None
        text = json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False)
        written = save_bytes(target, (text + "\n").encode("utf-8"), expect_sha256=expect_sha256)
        # Only once written: a failed save leaves the trial as it was, paths included.
        _, source_names = self.sources(files)
        for e, run_files, source in zip(self.runs, files, source_names, strict=True):
            e.files = run_files
            e.source = source
        self.path = target
        self.written = written
        return target


def _fail(path: Path, problem: str) -> ProjectError:
    return ProjectError(str(path), problem)


_KIND_NAMES = {dict: "an object", list: "a list", str: "a string", bool: "true or false", int: "an integer"}


def _expect(path: Path, value: Any, kind: type | tuple[type, ...], where: str) -> Any:
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        kinds = kind if isinstance(kind, tuple) else (kind,)
        name = " or ".join(_KIND_NAMES.get(k, k.__name__) for k in kinds)
        raise _fail(path, f"{where} must be {name}, got {describe(value)}")
    return value


_SURROGATE = re.compile("[\ud800-\udfff]")


def _text(path: Path, value: Any, where: str, limit: int = MAX_LINE_CHARS) -> str:
    _expect(path, value, str, where)
    if len(value) > limit:
        raise _fail(path, f"{where} is {len(value)} characters long; at most {limit} are allowed")
    bad = _SURROGATE.search(value)
    if bad is not None:
        # "\ud800" alone is valid JSON but no character: no output (terminal, JSON, PDF) can write it.
        raise _fail(
            path,
            f"{where}: \\u{ord(bad.group()):04x} at character {bad.start() + 1} is a lone UTF-16 "
            "surrogate, not a character; write the text as valid Unicode",
        )
    return value


def _number(path: Path, value: Any, where: str) -> float:
    """A finite float; bools, strings, integers too large for a float and NaN are refused."""
    try:
        return finite_number(where, value)
    except SettingsError as e:
        raise _fail(path, f"{where} {e.problem}") from None


def _unknown(path: Path, d: dict[str, Any], known: Any, where: str) -> None:
    bad = set(d) - set(known)
    if bad:
        raise _fail(path, f"{where}: unknown keys: {describe_keys(bad)}")


def _check_options(path: Path, options: dict[str, Any], where: str) -> dict[str, Any]:
    """The import options of a run, checked as the loader will use them (null: automatic)."""
    _unknown(path, options, IMPORT_OPTIONS, f"{where}")
    out: dict[str, Any] = {}
    for key, v in options.items():
        w = f"{where}.{key}"
        if key in ("ts", "rs", "time"):
            if v is not None and not _text(path, v, w).strip():
                raise _fail(path, f"{w} must name a column or channel, or be null (automatic)")
        elif key == "sheet":
            if isinstance(v, int) and not isinstance(v, bool):
                if not 0 <= v <= MAX_SHEET:
                    raise _fail(path, f"{w} must be a sheet number from 0 to {MAX_SHEET}, got {describe(v)}")
            elif v is not None:
                if not isinstance(v, str):
                    raise _fail(path, f"{w} must be a sheet name, a sheet number or null, got {describe(v)}")
                _text(path, v, w)
        elif key == "encoding":
            if v is not None:
                _text(path, v, w, 64)
                try:
                    known = codecs.lookup(v).name != "undefined"
                except (LookupError, ValueError):  # ValueError: a NUL in the name
                    known = False
                try:
                    b"\n\n\n\n".decode(v)  # LookupError for codecs that are not text encodings (rot13)
                except LookupError:
                    known = False
                except ValueError:
                    pass  # a text encoding, if not of these bytes
                if not known:
                    raise _fail(path, f"{w}: unknown text encoding {describe(v)}")
        elif key == "delimiter":
            # As delimited.read_delimited takes it: one character (not a quote or a line end) or a name.
            if v is not None and not (
                isinstance(v, str)
                and (v.strip().lower() in DELIMITER_NAMES or (len(v) == 1 and v not in '\r\n"'))
            ):
                raise _fail(
                    path, f"{w} must be one character (comma, semicolon, tab, ...) or null, got {describe(v)}"
                )
        elif key == "decimal":
            if v is not None and v not in (".", ","):
                raise _fail(path, f'{w} must be "." or "," or null, got {describe(v)}')
        elif key == "modes":
            if not (isinstance(v, str) and 0 < len(v) <= 8 and all(c in "AEMS" for c in v.upper())):
                raise _fail(path, f'{w} must be THS mode letters from "AEMS" (e.g. "AE"), got {describe(v)}')
        elif key == "epochs":
            if v not in EPOCHS:
                raise _fail(path, f"{w} must be one of {', '.join(EPOCHS)}, got {describe(v)}")
        elif key == "max_gap":
            if v is not None and _number(path, v, w) <= 0:
                raise _fail(path, f"{w} must be a number of seconds > 0 or null (automatic), got {v!r}")
        elif key == "align_lag":
            _expect(path, v, bool, w)
        elif key == "pairing":
            if v not in PAIRINGS:
                raise _fail(path, f"{w} must be one of {', '.join(PAIRINGS)}, got {describe(v)}")
        out[key] = v
    return out


def _check_interval(path: Path, iv: Any, where: str) -> tuple[float, float]:
    if not isinstance(iv, list) or len(iv) != 2:
        raise _fail(path, f"{where} must be an interval [start, end] in seconds, got {describe(iv)}")
    a, b = _number(path, iv[0], f"{where}[0]"), _number(path, iv[1], f"{where}[1]")
    if not a < b:
        raise _fail(path, f"{where}: [{a:g}, {b:g}] is not an interval [start, end] with start < end")
    return a, b


def _check_file(path: Path, f: Any, where: str) -> str:
    _text(path, f, where, MAX_PATH_CHARS)
    if not f or "\0" in f:
        raise _fail(path, f"{where} is not a usable file path ({describe(f)})")
    return f


def project_from_dict(data: Any, path: Path) -> Project:
    """Validate a parsed project completely before anything uses it.

    Every type is checked (a bool is never a number, a string never a bool), every number is
    finite and in its documented range, texts and lists have length limits, unknown keys are
    errors: a ProjectError names the file and the field, never a traceback.
    """
    _expect(path, data, dict, "the project")
    version = data.get("format_version")
    if version is None:
        raise _fail(path, 'no "format_version": not a heading-gui trial project')
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise _fail(path, f"format_version must be a positive integer, got {describe(version)}")
    if version > FORMAT_VERSION:
        raise _fail(
            path,
            f"format_version {describe(version)} is newer than this heading-gui ({__version__}) reads "
            f"({FORMAT_VERSION}); update heading-gui",
        )
    # the format's own keys: a format-1 file with sources or sensors says which format lacks them
    _unknown(
        path,
        data,
        _V2_KEYS if version >= 2 else (*_V2_KEYS[:4], "runs"),
        f"the project (format_version {version})",
    )
    software = data.get("software")
    if software is not None:
        _expect(path, software, dict, "software")
        _unknown(path, software, ("name", "version"), "software")
        for k, v in software.items():
            _text(path, v, f"software.{k}")
    meta_d = _expect(path, data.get("meta", {}), dict, "meta")
    _unknown(path, meta_d, [f.name for f in fields(TrialMeta)], "meta")
    for k, v in meta_d.items():
        if k == "latitude":
            if v is not None and abs(_number(path, v, "meta.latitude")) > 90:
                raise _fail(path, f"meta.latitude must be a number in [-90, 90], got {v!r}")
        else:
            _text(path, v, f"meta.{k}", MAX_REMARKS_CHARS if k == "remarks" else MAX_LINE_CHARS)
    meta = TrialMeta(**meta_d)
    if meta.latitude is not None:
        meta.latitude = float(meta.latitude)
    settings = None
    if data.get("settings") is not None:
        try:
            settings = Settings.from_dict(data["settings"])
        except SettingsError as e:
            name = "settings" if e.field == "settings" else f"settings.{e.field}"
            raise _fail(path, f"{name}: {e.problem}") from None
    if settings is not None:
        _check_effective_norms(path, data["settings"], settings)
    if version == 1:
        runs = _runs_v1(path, data)
        return Project(meta=meta, runs=runs, settings=settings, path=path)
    sources = _sources_v2(path, data)
    # A sensor's norm stored without its unit is in the unit of the project's norms (files written
    # before the norms stated their unit: the settings' units, as it always was).
    norms_unit = None if settings is None else data["settings"]["norms"].get("unit", settings.units)
    sensors = _sensors_v2(path, data, norms_unit)
    runs = _runs_v2(path, data, sources, sensors)
    _check_sensor_norms(path, sensors, settings)
    _check_sensor_channels(path, sensors, runs, sources)
    return Project(meta=meta, runs=runs, settings=settings, path=path, sensors=sensors)


def _files_and_hashes(path: Path, r: dict[str, Any], where: str, name: str) -> tuple[list[str], list[str]]:
    files = _expect(path, r.get("files"), list, f"{where}.files")
    if not files:
        raise _fail(path, f"{where} ({name}) has no input files")
    if len(files) > MAX_FILES_PER_RUN:
        raise _fail(path, f"{where}.files: {len(files)} files; at most {MAX_FILES_PER_RUN} per run")
    for k, f in enumerate(files, start=1):
        _check_file(path, f, f"{where}.files[{k}]")
    hashes = _expect(path, r.get("sha256", []), list, f"{where}.sha256")
    if len(hashes) != len(files):
        raise _fail(path, f"{where} ({name}): {len(files)} files but {len(hashes)} SHA-256 values")
    for k, h in enumerate(hashes, start=1):
        if not (isinstance(h, str) and len(h) == 64 and all(c in "0123456789abcdef" for c in h)):
            raise _fail(path, f"{where}.sha256[{k}]: {describe(h)} is not a SHA-256 hex digest")
    return list(files), list(hashes)


def _name(path: Path, r: dict[str, Any], where: str, names: set[str], what: str) -> str:
    name = _text(path, r.get("name"), f"{where}.name")
    if not name.strip():
        raise _fail(path, f"{where}.name is empty")
    if name in names:
        raise _fail(path, f"{where}: two {what} are named {describe(name)}")
    names.add(name)
    return name


def _run_common(path: Path, r: dict[str, Any], where: str) -> tuple[list[tuple[float, float]], bool, str]:
    """A run's excluded intervals, include flag and reason (the same in every format version)."""
    excluded_d = _expect(path, r.get("excluded", []), list, f"{where}.excluded")
    if len(excluded_d) > MAX_EXCLUDED:
        raise _fail(
            path,
            f"{where}.excluded: {len(excluded_d)} intervals; at most {MAX_EXCLUDED} per run are allowed",
        )
    excluded = [_check_interval(path, iv, f"{where}.excluded[{k}]") for k, iv in enumerate(excluded_d, 1)]
    include = _expect(path, r.get("include", True), bool, f"{where}.include")
    reason = _text(path, r.get("left_out_reason", ""), f"{where}.left_out_reason", limit=500)
    return excluded, include, reason


def _runs_list(path: Path, data: dict[str, Any]) -> list[Any]:
    runs_d = _expect(path, data.get("runs", []), list, "runs")
    if len(runs_d) > MAX_RUNS:
        raise _fail(path, f"runs: {len(runs_d)} runs; at most {MAX_RUNS} are allowed")
    return runs_d


def _runs_v1(path: Path, data: dict[str, Any]) -> list[RunEntry]:
    """Format version 1: each run names its files; it becomes one run over the whole of them."""
    runs: list[RunEntry] = []
    names: set[str] = set()
    for i, r in enumerate(_runs_list(path, data), start=1):
        where = f"runs[{i}]"
        _expect(path, r, dict, where)
        _unknown(
            path, r, ("name", "files", "sha256", "options", "excluded", "include", "left_out_reason"), where
        )
        name = _name(path, r, where, names, "runs")
        files, hashes = _files_and_hashes(path, r, where, name)
        options = _check_options(
            path, _expect(path, r.get("options", {}), dict, f"{where}.options"), f"{where}.options"
        )
        excluded, include, reason = _run_common(path, r, where)
        runs.append(RunEntry(name, files, hashes, options, excluded, include, reason))
    return runs


_V2_KEYS = ("format_version", "software", "meta", "settings", "sources", "sensors", "runs")


def _sources_v2(path: Path, data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    sources_d = _expect(path, data.get("sources", []), list, "sources")
    if len(sources_d) > MAX_RUNS:
        raise _fail(path, f"sources: {len(sources_d)} sources; at most {MAX_RUNS} are allowed")
    out: dict[str, dict[str, Any]] = {}
    names: set[str] = set()
    for i, s in enumerate(sources_d, start=1):
        where = f"sources[{i}]"
        _expect(path, s, dict, where)
        _unknown(path, s, ("name", "files", "sha256", "options", "channels"), where)
        name = _name(path, s, where, names, "sources")
        files, hashes = _files_and_hashes(path, s, where, name)
        options = _check_options(
            path, _expect(path, s.get("options", {}), dict, f"{where}.options"), f"{where}.options"
        )
        channels = _expect(path, s.get("channels", []), list, f"{where}.channels")
        if len(channels) > MAX_CHANNELS:
            raise _fail(path, f"{where}.channels: {len(channels)} channels; at most {MAX_CHANNELS}")
        for k, c in enumerate(channels, start=1):
            _text(path, c, f"{where}.channels[{k}]")
        out[name] = {"files": files, "sha256": hashes, "options": options, "channels": list(channels)}
    return out


def _sensors_v2(path: Path, data: dict[str, Any], norms_unit: str | None) -> list[SensorEntry]:
    sensors_d = _expect(path, data.get("sensors", []), list, "sensors")
    if len(sensors_d) > MAX_SENSORS:
        raise _fail(path, f"sensors: {len(sensors_d)} sensors; at most {MAX_SENSORS} are allowed")
    out: list[SensorEntry] = []
    names: set[str] = set()
    for i, s in enumerate(sensors_d, start=1):
        where = f"sensors[{i}]"
        _expect(path, s, dict, where)
        _unknown(path, s, [f.name for f in fields(SensorEntry)], where)
        name = _name(path, s, where, names, "sensors")
        role = s.get("role", "TS")
        if role not in ROLES:
            raise _fail(path, f"{where}.role must be one of {', '.join(ROLES)}, got {describe(role)}")
        channel = s.get("channel")
        if channel is not None and not _text(path, channel, f"{where}.channel").strip():
            raise _fail(path, f"{where}.channel must name a column or channel, or be null (the name)")
        kind = _text(path, s.get("type", ""), f"{where}.type")
        serial = _text(path, s.get("serial", ""), f"{where}.serial")
        norm = s.get("norm")
        if norm is not None:
            norm = _number(path, norm, f"{where}.norm")
            if not norm > 0:
                raise _fail(path, f"{where}.norm must be a number > 0 or null (the settings' norm)")
        unit = s.get("norm_unit")
        if unit is not None and (not isinstance(unit, str) or unit not in PER_DEGREE):
            units = ", ".join(PER_DEGREE)
            raise _fail(path, f"{where}.norm_unit must be one of {units} or null, got {describe(unit)}")
        if norm is None:
            unit = None
        elif unit is None:
            unit = norms_unit
        out.append(SensorEntry(name, role, channel, kind, serial, norm, unit))
    if sum(s.role == "RS" for s in out) > 1:
        raise _fail(path, "sensors: more than one sensor has the role RS")
    return out


def _runs_v2(
    path: Path, data: dict[str, Any], sources: dict[str, dict[str, Any]], sensors: list[SensorEntry]
) -> list[RunEntry]:
    tested = {s.name for s in sensors if s.role == "TS"}
    runs: list[RunEntry] = []
    names: set[str] = set()
    for i, r in enumerate(_runs_list(path, data), start=1):
        where = f"runs[{i}]"
        _expect(path, r, dict, where)
        _unknown(
            path,
            r,
            ("name", "source", "sensor", "window", "excluded", "include", "left_out_reason"),
            where,
        )
        name = _name(path, r, where, names, "runs")
        source = _text(path, r.get("source"), f"{where}.source")
        if source not in sources:
            raise _fail(path, f"{where}.source: no source named {describe(source)} in sources")
        sensor = r.get("sensor")
        if sensor is not None:
            _text(path, sensor, f"{where}.sensor")
            if sensor not in tested:
                problem = f"no sensor under test (role TS) named {describe(sensor)} in sensors"
                raise _fail(path, f"{where}.sensor: {problem}")
        window_d = r.get("window")
        window = _check_interval(path, window_d, f"{where}.window") if window_d is not None else None
        excluded, include, reason = _run_common(path, r, where)
        src = sources[source]
        runs.append(
            RunEntry(
                name,
                list(src["files"]),
                list(src["sha256"]),
                dict(src["options"]),
                excluded,
                include,
                reason,
                sensor=sensor,
                window=window,
                source=source,
                channels=list(src["channels"]),
            )
        )
    return runs


def _check_effective_norms(path: Path, settings_d: dict[str, Any], settings: Settings) -> None:
    """settings.effective_norms, written for the reader (σ_max·sec φ...), is derived from the norms:
    checked like every field, and a value other than the one the analysis uses is refused (a hand
    edit of it would otherwise change nothing without a word)."""
    if "effective_norms" not in settings_d:
        return
    where = "settings.effective_norms"
    given = _expect(path, settings_d["effective_norms"], dict, where)
    # written with the unit they are in (Settings.to_dict): the settings' units
    used = {**asdict(settings.effective()), "unit": settings.units}
    _unknown(path, given, used, where)
    unit = given.get("unit") or settings.units  # null: no unit, as for settings.norms
    if not isinstance(unit, str) or unit not in PER_DEGREE:
        raise _fail(path, f"{where}.unit must be one of {', '.join(PER_DEGREE)} (got {describe(unit)})")
    for key, value in given.items():
        w = f"{where}.{key}"
        ref = used[key]
        if key == "unit":
            continue
        if isinstance(ref, float):
            v = _number(path, value, w)
            if key != "secant" and unit != settings.units:
                v = convert_norm(v, unit, settings.units)  # stated in their own unit, like the norms
            same = math.isclose(v, ref, rel_tol=1e-9, abs_tol=0.0)
        else:
            same = value == ref
        if not same:
            raise _fail(
                path,
                f"{w} is {describe(value)}, but the analysis uses {describe(ref)} (from settings.norms "
                "and the sec φ factor): it is derived, not set; correct it or remove effective_norms",
            )


def _check_sensor_norms(path: Path, sensors: list[SensorEntry], settings: Settings | None) -> None:
    """A TS's own norm replaces σ_max for that sensor, so it must pass the settings' checks.

    The RS's norm is refused rather than applied: σ_ref,max has one place, settings.norms, which
    the window's settings show and edit, the criteria use and the protocol prints; a second value
    in sensors[] would contradict what the engineer sees. An AUX sensor is not judged at all.
    """
    for i, s in enumerate(sensors, start=1):
        if s.norm is None:
            continue
        where = f"sensors[{i}].norm"
        if s.role == "RS":
            raise _fail(
                path,
                f"{where}: the reference sensor's norm σ_ref,max is set in settings.norms.sigma_ref_max "
                "(the one the criteria use and the protocol prints), not here; set it there and make "
                "this null",
            )
        if s.role == "AUX":
            raise _fail(path, f"{where}: an auxiliary sensor (role AUX) is not judged; make this null")
        from ..analysis.settings import Norms

        try:  # as analysis will use it: σ_max of that sensor, with the trial's σ_ref,max
            settings.with_changes(sigma_max=s.norm) if settings is not None else Norms(s.norm, s.norm)
        except SettingsError as e:
            raise _fail(path, f"{where} ({s.name}'s σ_max): {e.problem}") from None


def _check_sensor_channels(
    path: Path, sensors: list[SensorEntry], runs: list[RunEntry], sources: dict[str, dict[str, Any]]
) -> None:
    """Every sensor reads a channel its sources have (where they list theirs), and no TS reads the
    RS's channel: it would be judged against itself."""
    index = {s.name: i for i, s in enumerate(sensors, start=1)}
    rs = next((s for s in sensors if s.role == "RS"), None)
    for i, s in enumerate(sensors, start=1):
        if rs is not None and s.role == "TS" and s.column == rs.column:
            raise _fail(
                path,
                f"sensors[{i}].channel: {describe(s.column)} is the channel of the reference sensor "
                f"(sensors[{index[rs.name]}]); a sensor under test would be judged against itself",
            )
    listed = [src["channels"] for src in sources.values()]
    if listed and all(listed):
        known = {c for chans in listed for c in chans}
        for i, s in enumerate(sensors, start=1):
            if s.column not in known:
                raise _fail(
                    path,
                    f"sensors[{i}].channel: {describe(s.column)} is not a channel of any source "
                    f"(they have {describe_keys(known)})",
                )
    tested = [s for s in sensors if s.role == "TS"]
    for k, e in enumerate(runs, start=1):
        if not e.channels:
            continue
        ts = next((s for s in tested if s.name == e.sensor), None)
        if ts is None and e.sensor is None and len(tested) == 1:
            ts = tested[0]
        for s in (ts, rs):
            if s is not None and s.column not in e.channels:
                raise _fail(
                    path,
                    f"sensors[{index[s.name]}].channel: {describe(s.column)} is not a channel of the "
                    f"source {describe(e.source)} of runs[{k}] ({e.name}), which has "
                    f"{describe_keys(e.channels)}",
                )


class _DuplicateKeys(dict):
    """A JSON object that named a key twice: (key, first value, later value) of each."""

    duplicates: list[tuple[str, Any, Any]]


def _object_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    twice: list[tuple[str, Any, Any]] = []
    for k, v in pairs:
        if k in out:
            twice.append((k, out[k], v))
        out[k] = v
    if not twice:
        return out
    marked = _DuplicateKeys(out)
    marked.duplicates = twice
    return marked


def _first_duplicate(data: Any) -> str | None:
    """Where the first duplicated key is, as the field names of the messages (runs[2].name)."""
    stack: list[tuple[str, Any]] = [("", data)]
    while stack:
        where, node = stack.pop()
        if isinstance(node, _DuplicateKeys):
            key, first, later = node.duplicates[0]
            field_name = f"{where}.{key}" if where else key
            return (
                f"{field_name} is given twice ({describe(first)}, then {describe(later)}): which one is "
                "meant cannot be known; keep one"
            )
        if isinstance(node, dict):
            stack += [(f"{where}.{k}" if where else str(k), v) for k, v in reversed(node.items())]
        elif isinstance(node, list):
            stack += [(f"{where}[{i}]", v) for i, v in reversed(list(enumerate(node, start=1)))]
    return None


def load_project(path: str | Path) -> Project:
    p = Path(path)
    remove_stale_temps(p.parent, p.name)  # of a save of this project killed before its rename
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MAX_PROJECT_BYTES + 1)
    except OSError as e:
        raise _fail(p, f"cannot read: {e.strerror or e}") from None
    if len(raw) > MAX_PROJECT_BYTES:
        raise _fail(p, "larger than 50 MB: not a trial project")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise _fail(p, f"not UTF-8 text (byte {e.start})") from None
    try:
        seen: list[bool] = []

        def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
            d = _object_pairs(items)
            if isinstance(d, _DuplicateKeys):
                seen.append(True)
            return d

        data = json.loads(text, object_pairs_hook=pairs)
    except json.JSONDecodeError as e:
        raise ProjectError(str(p), f"not valid JSON: {e.msg} (column {e.colno})", line=e.lineno) from None
    except RecursionError:
        raise _fail(p, "JSON nested too deeply") from None
    except ValueError as e:  # an integer of more than 4300 digits (Python's int-from-text limit)
        raise _fail(p, f"not a usable JSON number: {str(e).split(';')[0]}") from None
    if seen:  # the last value of a duplicated key would win: "sigma_max": 0.1, "sigma_max": 5.0
        raise _fail(p, _first_duplicate(data) or "a key is given twice")
    return project_from_dict(data, p.resolve())
