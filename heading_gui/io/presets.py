"""Norm presets: named norm sets ("IMO A.424 gyrocompass") the user saves once and loads into any trial.

A preset holds the norms and the decision settings that come with a norm (units, σ_max, σ_ref,max,
the known σ_ref and their unit, M, P, the error models, the variant, the X·sec φ form and the decision rule),
never what belongs to one trial: its latitude, its stabilization trim, drift removal or excluded
intervals. The presets live in one JSON file in the user's data folder, written atomically and
checked on reading by the same rules as a project's settings (``analysis.settings``), so a preset
file edited by hand or damaged can never put a value into a trial that a project could not hold.
"""

from __future__ import annotations

import json
import os
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..analysis.settings import Norms, Settings, SettingsError, describe, describe_keys
from ..analysis.units import PER_DEGREE, group_digits
from ..atomic import write_text_atomic
from .model import HeadingImportError

FILE_NAME = "norm-presets.json"
FORMAT = "heading-gui norm presets"
FORMAT_VERSION = 1
#: The settings a preset carries (flat names, as ``Settings.with_changes`` takes them).
PRESET_FIELDS = (
    "units",
    "sigma_max",
    "sigma_ref_max",
    "sigma_ref",
    "secant_norms",
    "m",
    "p",
    "ts_model",
    "rs_model",
    "variant",
    "decision_rule",
    "risk_limit",  # the guarded rule's acceptable risk; a preset without it keeps the trial's
)
NORM_FIELDS = ("sigma_max", "sigma_ref_max", "sigma_ref")
#: The unit of the preset's norms, written with them (as a project's ``settings.norms.unit``). A
#: preset without it (written before) has its norms in its ``units``, as then; one whose norms are
#: in another unit than its ``units`` has them converted on reading, as the window converts them.
NORM_UNIT = "norm_unit"
MAX_PRESETS = 500
MAX_NAME_CHARS = 80
MAX_FILE_BYTES = 1_000_000


class PresetError(HeadingImportError):
    """A preset file or preset that cannot be used; names the file, the preset and the field."""


def check_name(name: Any) -> str:
    """A preset's name, stripped; ValueError saying why when it cannot be one."""
    if not isinstance(name, str):
        raise ValueError(f"a preset name must be text, got {describe(name)}")
    name = " ".join(name.split())
    if not name:
        raise ValueError("a preset needs a name")
    if len(name) > MAX_NAME_CHARS:
        raise ValueError(f"a preset name has at most {MAX_NAME_CHARS} characters, got {len(name)}")
    if any(unicodedata.category(c).startswith("C") for c in name):
        raise ValueError("a preset name cannot hold control characters")
    return name


@dataclass(frozen=True)
class NormPreset:
    name: str
    values: dict[str, Any]  # PRESET_FIELDS -> value, as checked by Settings

    def apply(self, base: Settings) -> Settings:
        """base with the preset's norms and decision settings; the trial's own settings (latitude,
        trim, drift removal, checks) stay. SettingsError when they do not fit (a X·sec φ preset on a
        trial without latitude)."""
        return base.with_changes(**self.values)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "settings": {**self.values, NORM_UNIT: self.values["units"]}}


def preset_values(settings: Settings) -> dict[str, Any]:
    """The preset part of a Settings."""
    n = settings.norms
    values: dict[str, Any] = {
        "sigma_max": n.sigma_max,
        "sigma_ref_max": n.sigma_ref_max,
        "sigma_ref": n.sigma_ref,
    }
    for key in PRESET_FIELDS:
        if key not in NORM_FIELDS:
            values[key] = getattr(settings, key)
    return values


def preset_from_settings(name: str, settings: Settings) -> NormPreset:
    return NormPreset(check_name(name), preset_values(settings))


def preset_from_dict(d: Any) -> NormPreset:
    """A preset from its JSON object; SettingsError (field named) or ValueError (the name) when bad."""
    if not isinstance(d, dict):
        raise ValueError(f"a preset must be an object with a name and settings, got {describe(d)}")
    unknown = set(d) - {"name", "settings"}
    if unknown:
        raise ValueError(f"unknown keys: {describe_keys(unknown)}")
    name = check_name(d.get("name"))
    values = d.get("settings")
    if not isinstance(values, dict):
        raise SettingsError("settings", f"must be an object, got {describe(values)}")
    unknown = set(values) - {*PRESET_FIELDS, NORM_UNIT}
    if unknown:
        raise SettingsError("settings", f"unknown keys: {describe_keys(unknown)}")
    for key in ("sigma_max", "sigma_ref_max"):
        if key not in values:
            raise SettingsError(key, "missing")
    rest = {k: v for k, v in values.items() if k not in (*NORM_FIELDS, NORM_UNIT)}
    units = rest.get("units", "deg")
    norm_unit = values.get(NORM_UNIT)
    if norm_unit is None:
        norm_unit = units
    elif not isinstance(norm_unit, str) or norm_unit not in PER_DEGREE:
        raise SettingsError(NORM_UNIT, f"must be one of {', '.join(PER_DEGREE)}, got {describe(norm_unit)}")
    # Settings checks every value (a bool is no number, a string no bool, P below its limit…);
    # a X·sec φ preset is checked at a latitude of 0, as its trial brings its own.
    checked = Settings(
        norms=Norms(values["sigma_max"], values["sigma_ref_max"], values.get("sigma_ref")),
        latitude=0.0 if rest.get("secant_norms") is True else None,
        **{**rest, "units": norm_unit},
    )
    if norm_unit != units:
        checked = checked.in_units(units)
    found = preset_values(checked)
    if "risk_limit" not in values:  # written before it existed: applying it keeps the trial's
        del found["risk_limit"]
    return NormPreset(name, found)


def presets_path(folder: str | os.PathLike[str]) -> Path:
    return Path(folder) / FILE_NAME


def read_presets(path: str | os.PathLike[str]) -> tuple[list[NormPreset], list[str]]:
    """The presets in a file (none when it does not exist) and the problems of those left out.

    A file that is not a preset file at all raises PresetError; one bad preset is reported and
    left out, the others are kept.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        return [], []
    except OSError as e:
        raise PresetError(str(path), f"cannot be read: {e.strerror or e}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise PresetError(
            str(path), f"is larger than {group_digits(MAX_FILE_BYTES)} bytes: not a preset file"
        )
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise PresetError(str(path), f"is not valid JSON ({type(e).__name__})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise PresetError(str(path), f'is not a heading-gui preset file (no "format": "{FORMAT}")')
    version = data.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or not 1 <= version <= FORMAT_VERSION:
        raise PresetError(
            str(path), f"has format_version {describe(version)}; this version reads 1 to {FORMAT_VERSION}"
        )
    items = data.get("presets")
    if not isinstance(items, list):
        raise PresetError(str(path), f'"presets" must be a list, got {describe(items)}')
    presets: list[NormPreset] = []
    problems: list[str] = []
    seen: set[str] = set()
    for i, item in enumerate(items[:MAX_PRESETS]):
        label = f"preset {i + 1}"
        if isinstance(item, dict) and isinstance(item.get("name"), str):
            label += f" {describe(item['name'])}"
        try:
            preset = preset_from_dict(item)
        except SettingsError as e:
            problems.append(f"{label}: {e.field}: {e.problem}")
            continue
        except (ValueError, TypeError) as e:
            problems.append(f"{label}: {e}")
            continue
        if preset.name.casefold() in seen:
            problems.append(f"{label}: a second preset of that name (the first is kept)")
            continue
        seen.add(preset.name.casefold())
        presets.append(preset)
    if len(items) > MAX_PRESETS:
        problems.append(f"{len(items) - MAX_PRESETS} presets beyond the first {MAX_PRESETS} left out")
    return presets, problems


def write_presets(path: str | os.PathLike[str], presets: list[NormPreset]) -> Path:
    """Write the presets atomically (the file is replaced as a whole, never half written)."""
    if len(presets) > MAX_PRESETS:
        raise ValueError(f"at most {MAX_PRESETS} presets")
    blob = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "presets": [p.to_dict() for p in presets],
    }
    path = Path(path)
    write_text_atomic(path, json.dumps(blob, indent=1, ensure_ascii=False, allow_nan=False) + "\n")
    return path


def find(presets: list[NormPreset], name: str) -> NormPreset | None:
    key = " ".join(name.split()).casefold()
    return next((p for p in presets if p.name.casefold() == key), None)


__all__ = [
    "FILE_NAME",
    "NORM_UNIT",
    "PRESET_FIELDS",
    "NormPreset",
    "PresetError",
    "check_name",
    "find",
    "preset_from_dict",
    "preset_from_settings",
    "preset_values",
    "presets_path",
    "read_presets",
    "write_presets",
]
