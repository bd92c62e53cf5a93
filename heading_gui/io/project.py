"""The trial project file (.hgtrial): JSON with a format_version, written atomically.

It holds the trial metadata, the runs (input files relative to the project file, their import
settings, SHA-256 of each input, excluded intervals), the norms and the analysis settings. Loading
validates everything and says what is wrong; an input whose hash no longer matches is reported and
never silently used.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from .._version import __version__
from ..analysis.settings import Settings, SettingsError
from ..atomic import remove_stale_temps, write_text_atomic
from .hashing import sha256_file
from .model import HeadingImportError

FORMAT_VERSION = 1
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
)
MAX_PROJECT_BYTES = 50 * 1024 * 1024


class ProjectError(HeadingImportError):
    """A project file that cannot be used; names the file and the field."""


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


@dataclass
class RunEntry:
    name: str
    files: list[str]  # as stored: relative to the project file where possible
    sha256: list[str] = field(default_factory=list)
    options: dict[str, Any] = field(default_factory=dict)
    excluded: list[tuple[float, float]] = field(default_factory=list)
    include: bool = True
    left_out_reason: str = ""  # why the user left the run out (printed in the protocol)


@dataclass
class Project:
    meta: TrialMeta = field(default_factory=TrialMeta)
    runs: list[RunEntry] = field(default_factory=list)
    settings: Settings | None = None
    path: Path | None = None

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

        from .loader import load_run

        self._check_present(entry)
        opts = {**entry.options, **{k: v for k, v in overrides.items() if v is not None}}
        loaded = load_run([self.resolve(f) for f in entry.files], name=entry.name, **opts)
        self._check_hashes(entry, [f["sha256"] for f in loaded.run.source["files"]])
        run = replace(loaded.run, excluded=tuple(tuple(x) for x in entry.excluded))
        return replace(loaded, run=run)

    def load_runs(self, **overrides: Any) -> list[Any]:
        return [self.load_run(e, **overrides) for e in self.runs if e.include]

    def to_dict(self, folder: Path | None = None) -> dict[str, Any]:
        return {
            "format_version": FORMAT_VERSION,
            "software": {"name": "heading-gui", "version": __version__},
            "meta": asdict(self.meta),
            "settings": self.settings.to_dict() if self.settings is not None else None,
            "runs": [
                {
                    "name": e.name,
                    "files": list(e.files),
                    "sha256": list(e.sha256),
                    "options": dict(e.options),
                    "excluded": [list(x) for x in e.excluded],
                    "include": e.include,
                    "left_out_reason": e.left_out_reason,
                }
                for e in self.runs
            ],
        }

    def save(self, path: str | Path | None = None) -> Path:
        """Write atomically; a new location rewrites the stored relative paths."""
        target = Path(path) if path is not None else self.path
        if target is None:
            raise ValueError("no path to save the project to")
        if target.suffix.lower() != SUFFIX:
            target = target.with_suffix(SUFFIX)
        new_folder = target.resolve().parent
        if self.path is None or new_folder != self.folder.resolve():
            for e in self.runs:
                e.files = [self.relative(self.resolve(f), new_folder) for f in e.files]
        text = json.dumps(self.to_dict(), indent=2, ensure_ascii=False, allow_nan=False)
        write_text_atomic(target, text + "\n")
        self.path = target
        return target


def _fail(path: Path, problem: str) -> ProjectError:
    return ProjectError(str(path), problem)


def _expect(path: Path, value: Any, kind: type | tuple[type, ...], where: str) -> Any:
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        name = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise _fail(path, f"{where} must be {name}, got {type(value).__name__}")
    return value


def project_from_dict(data: Any, path: Path) -> Project:
    _expect(path, data, dict, "the project")
    version = data.get("format_version")
    if version is None:
        raise _fail(path, 'no "format_version": not a heading-gui trial project')
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise _fail(path, f"format_version must be a positive integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise _fail(
            path,
            f"format_version {version} is newer than this heading-gui ({__version__}) reads "
            f"({FORMAT_VERSION}); update heading-gui",
        )
    unknown = set(data) - {"format_version", "software", "meta", "settings", "runs"}
    if unknown:
        raise _fail(path, f"unknown keys: {', '.join(sorted(unknown))}")
    meta_d = _expect(path, data.get("meta", {}), dict, "meta")
    meta_fields = {f.name for f in fields(TrialMeta)}
    bad = set(meta_d) - meta_fields
    if bad:
        raise _fail(path, f"meta: unknown keys: {', '.join(sorted(bad))}")
    for k, v in meta_d.items():
        if k == "latitude":
            if v is not None and (
                not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or abs(v) > 90
            ):
                raise _fail(path, f"meta.latitude must be a number in [-90, 90], got {v!r}")
        else:
            _expect(path, v, str, f"meta.{k}")
    meta = TrialMeta(**meta_d)
    settings = None
    if data.get("settings") is not None:
        try:
            settings = Settings.from_dict(data["settings"])
        except SettingsError as e:
            raise _fail(path, f"settings.{e.field}: {e.problem}") from None
        except TypeError as e:
            raise _fail(path, f"settings: {e}") from None
    runs_d = _expect(path, data.get("runs", []), list, "runs")
    runs: list[RunEntry] = []
    names: set[str] = set()
    for i, r in enumerate(runs_d, start=1):
        where = f"runs[{i}]"
        _expect(path, r, dict, where)
        bad = set(r) - {"name", "files", "sha256", "options", "excluded", "include", "left_out_reason"}
        if bad:
            raise _fail(path, f"{where}: unknown keys: {', '.join(sorted(bad))}")
        name = _expect(path, r.get("name"), str, f"{where}.name")
        if not name.strip():
            raise _fail(path, f"{where}.name is empty")
        if name in names:
            raise _fail(path, f"{where}: two runs are named {name!r}")
        names.add(name)
        files = _expect(path, r.get("files"), list, f"{where}.files")
        if not files:
            raise _fail(path, f"{where} ({name}) has no input files")
        for f in files:
            _expect(path, f, str, f"{where}.files[]")
        hashes = _expect(path, r.get("sha256", []), list, f"{where}.sha256")
        if len(hashes) != len(files):
            raise _fail(path, f"{where} ({name}): {len(files)} files but {len(hashes)} SHA-256 values")
        for h in hashes:
            if not (isinstance(h, str) and len(h) == 64 and all(c in "0123456789abcdef" for c in h)):
                raise _fail(path, f"{where} ({name}): {h!r} is not a SHA-256 hex digest")
        options = _expect(path, r.get("options", {}), dict, f"{where}.options")
        bad = set(options) - set(IMPORT_OPTIONS)
        if bad:
            raise _fail(path, f"{where}.options: unknown keys: {', '.join(sorted(bad))}")
        excluded = []
        for iv in _expect(path, r.get("excluded", []), list, f"{where}.excluded"):
            if (
                not isinstance(iv, list)
                or len(iv) != 2
                or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in iv
                )
                or not iv[0] < iv[1]
            ):
                raise _fail(
                    path, f"{where}.excluded: {iv!r} is not an interval [start, end] with start < end"
                )
            excluded.append((float(iv[0]), float(iv[1])))
        include = _expect(path, r.get("include", True), bool, f"{where}.include")
        reason = _expect(path, r.get("left_out_reason", ""), str, f"{where}.left_out_reason")
        if len(reason) > 500:
            raise _fail(path, f"{where}.left_out_reason is longer than 500 characters")
        runs.append(RunEntry(name, list(files), list(hashes), dict(options), excluded, include, reason))
    return Project(meta=meta, runs=runs, settings=settings, path=path)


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
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ProjectError(str(p), f"not valid JSON: {e.msg} (column {e.colno})", line=e.lineno) from None
    except RecursionError:
        raise _fail(p, "JSON nested too deeply") from None
    return project_from_dict(data, p.resolve())
