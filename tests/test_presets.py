"""The norm preset file (io.presets): round trip, atomic write, and the same checks as a project's
settings on reading — a bad preset is reported and left out, never loaded."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from heading_gui.analysis import Norms, Settings
from heading_gui.io import presets as P


def gyro() -> Settings:
    return Settings(
        Norms(0.25, 0.05, 0.03),
        m=0.8,
        p=0.99,
        rs_model="uniform",
        variant="B",
        units="deg",
        secant_norms=True,
        latitude=59.9,
        trim_start=900.0,
        detrend="poly1",
        decision_rule="risk-guarded",
        risk_limit=0.02,
    )


def test_round_trip_keeps_the_norms_and_never_the_trials_own_settings(tmp_path: Path) -> None:
    path = P.presets_path(tmp_path)
    preset = P.preset_from_settings("  IMO A.424   gyrocompass ", gyro())
    assert preset.name == "IMO A.424 gyrocompass"
    P.write_presets(path, [preset])
    assert [f.name for f in tmp_path.iterdir()] == [P.FILE_NAME]  # no temp file left
    found, problems = P.read_presets(path)
    assert problems == [] and found == [preset]
    base = Settings(Norms(0.1, 0.08), trim_start=0.0, latitude=45.0)
    s = found[0].apply(base)
    expected = Settings(
        Norms(0.25, 0.05, 0.03),
        m=0.8,
        p=0.99,
        rs_model="uniform",
        variant="B",
        secant_norms=True,
        latitude=45.0,  # the trial's latitude, not the one the preset was saved in
        trim_start=0.0,  # the trial's trim and drift removal, never the preset's trial's
        detrend="none",
        decision_rule="risk-guarded",
        risk_limit=0.02,  # the guarded rule's acceptable risk comes with it
    )
    assert s == expected
    stored = json.loads(path.read_text(encoding="utf-8"))["presets"][0]["settings"]
    assert set(stored) == {*P.PRESET_FIELDS, P.NORM_UNIT} and stored[P.NORM_UNIT] == "deg"
    assert stored["risk_limit"] == 0.02


def test_a_preset_written_before_risk_limit_keeps_the_trials(tmp_path: Path) -> None:
    old = {"sigma_max": 0.1, "sigma_ref_max": 0.08, "decision_rule": "risk-guarded"}
    path = _file(tmp_path, [{"name": "old", "settings": old}])
    found, problems = P.read_presets(path)
    assert problems == []
    s = found[0].apply(Settings(Norms(0.2, 0.05), risk_limit=0.01))
    assert s.risk_limit == 0.01 and s.decision_rule == "risk-guarded" and s.norms.sigma_max == 0.1


def _file(tmp_path: Path, presets: list) -> Path:
    path = tmp_path / P.FILE_NAME
    path.write_text(
        json.dumps({"format": P.FORMAT, "format_version": 1, "presets": presets}), encoding="utf-8"
    )
    return path


GOOD = {"sigma_max": 0.1, "sigma_ref_max": 0.08}


@pytest.mark.parametrize(
    ("settings", "problem"),
    [
        ({**GOOD, "sigma_max": "0.1"}, "sigma_max: must be a number"),
        ({**GOOD, "sigma_max": True}, "sigma_max: must be a number"),
        ({**GOOD, "sigma_ref_max": -1}, "sigma_ref_max: must be a standard deviation"),
        ({**GOOD, "p": 1.5}, "p: the confidence probability P must lie in (0, 1)"),
        ({**GOOD, "m": 0}, "m: the dead-zone coefficient"),
        ({**GOOD, "ts_model": "cauchy"}, "ts_model: must be one of"),
        ({**GOOD, "secant_norms": "yes"}, "secant_norms: must be true or false"),
        ({**GOOD, "trim_start": 900}, "unknown keys: trim_start"),
        ({"sigma_max": 0.1}, "sigma_ref_max: missing"),
    ],
)
def test_a_bad_preset_is_reported_and_left_out(tmp_path: Path, settings: dict, problem: str) -> None:
    path = _file(tmp_path, [{"name": "bad", "settings": settings}, {"name": "good", "settings": GOOD}])
    found, problems = P.read_presets(path)
    assert [p.name for p in found] == ["good"]
    assert len(problems) == 1 and problems[0].startswith("preset 1 'bad': ") and problem in problems[0]


def test_names_are_checked_and_unique(tmp_path: Path) -> None:
    path = _file(
        tmp_path,
        [
            {"name": "A", "settings": GOOD},
            {"name": " a ", "settings": GOOD},
            {"name": "", "settings": GOOD},
            {"name": "x\x00y", "settings": GOOD},
            {"name": 5, "settings": GOOD},
            {"name": "n" * 81, "settings": GOOD},
        ],
    )
    found, problems = P.read_presets(path)
    assert [p.name for p in found] == ["A"]
    assert problems == [
        "preset 2 ' a ': a second preset of that name (the first is kept)",
        "preset 3 '': a preset needs a name",
        "preset 4 'x\\x00y': a preset name cannot hold control characters",
        "preset 5: a preset name must be text, got 5",
        f"preset 6 '{'n' * 37}'… (81 characters): a preset name has at most 80 characters, got 81",
    ]


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b"{ not json", "is not valid JSON"),
        (b"\xff\xfe", "is not valid JSON"),
        (b"[]", "is not a heading-gui preset file"),
        (json.dumps({"format": P.FORMAT, "format_version": 2, "presets": []}).encode(), "format_version 2"),
        (
            json.dumps({"format": P.FORMAT, "format_version": 1, "presets": {}}).encode(),
            '"presets" must be a list',
        ),
        (b"[" * 100_000, "is not valid JSON"),
        (b" " * (P.MAX_FILE_BYTES + 1), "larger than"),
    ],
)
def test_a_file_that_is_no_preset_file_is_refused(tmp_path: Path, content: bytes, problem: str) -> None:
    path = tmp_path / P.FILE_NAME
    path.write_bytes(content)
    with pytest.raises(P.PresetError) as e:
        P.read_presets(path)
    assert str(path) in str(e.value) and problem in str(e.value)


def test_no_file_means_no_presets(tmp_path: Path) -> None:
    assert P.read_presets(tmp_path / P.FILE_NAME) == ([], [])
