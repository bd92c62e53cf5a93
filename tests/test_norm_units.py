"""Norms in their own unit (issue 22, item 2).

`analyze demo.hgtrial --units arcmin` read the stored 0.1° and 0.08° as 0.1′ and 0.08′ (every run
BAD, the bands printed unconverted). Now a project's, a preset's and a sensor's norms carry their
unit; `--units` converts them as the window converts its fields (to 10 significant digits), and
the norms given on the command line are in the --units given. The factors below are written out
by hand, not taken from analysis.units.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
from pathlib import Path
from typing import Any

import pypdf
import pytest

from heading_gui.analysis import Norms, Settings, SettingsError
from heading_gui.cli import main
from heading_gui.io import presets as P
from heading_gui.io.project import load_project

FACTOR = {"arcmin": 60.0, "arcsec": 3600.0, "mrad": 1000.0 * math.pi / 180.0}
#: settings_sha256 of the demo trial's settings, as the code before the norms stated their unit
#: printed it (`analyze demo.hgtrial --json -`): the same settings keep their digest.
DEMO_DIGEST = "ca1cb4b85c06f047183bd915b5e2a140b97bdb9c43147ad0fb8cf73580811dbe"

#: JSON keys holding an angle (×k in another unit) or a squared angle (×k²); every other number
#: is unit-free and must stay as it is.
ANGLES = {
    "mean",
    "std",
    "sigma_ts",
    "sigma_ts_upper",
    "limit_star",
    "limit_star_star",
    "center",
    "low",
    "up",
    "pooled_mean",
    "sigma_max",
    "sigma_ref_max",
    "sigma_ref",
    "norm",
    "segment_means",
    "segment_stds",
    "adev",  # the Allan deviation of x and its interval (issue 25)
    "adev_lo",
    "adev_hi",
}
SQUARES = {"variance", "variance_ci", "limit_good", "limit_bad"}
UNIT_KEYS = {"unit", "units", "norm_unit"}
SENTENCES = {"reason"}  # for people, with the numbers in their unit
#: Monte Carlo figures (criteria (5)+(6), criterion (6) at σ_max): their seed is taken from
#: unit-free figures rounded to 9 digits (analysis.risk._unit_free_seed); a rounding boundary could
#: still split them, so they are checked for their shape only.
MONTE_CARLO = {"combined", "count6"}


def run_cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def analyze(*args: Any) -> dict[str, Any]:
    code, out, err = run_cli(["analyze", *map(str, args), "--json", "-"])
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    code, _, err = run_cli(["demo-data", str(out)])
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def in_degrees(demo) -> dict[str, Any]:
    return analyze(demo / "demo.hgtrial")


def compare(deg: Any, other: Any, unit: str, scale: float, path: str = "", key: str = "") -> None:
    """Every number of `other` is `deg`'s in `unit`: angles ×k and squares ×k² (relative 1e-9, or
    1e-9 of the norm `scale` in `unit` for a value close to 0, as a limit (7) may be), the rest
    unchanged (the norms carry 10 digits, so a far tail probability moves in its 7th digit), the
    Monte Carlo figures to their own precision."""
    k = FACTOR[unit]
    if key in MONTE_CARLO:
        monte_carlo(deg, other, path)
    elif isinstance(deg, dict):
        assert set(deg) == set(other), path
        for name in deg:
            compare(deg[name], other[name], unit, scale, f"{path}.{name}", name)
    elif isinstance(deg, list):
        assert len(deg) == len(other), path
        for i, (a, b) in enumerate(zip(deg, other, strict=True)):
            compare(a, b, unit, scale, f"{path}[{i}]", key)
    elif key in UNIT_KEYS:
        assert (deg, other) == ("deg", unit), path
    elif key == "settings_sha256" or key in SENTENCES:
        return
    elif deg is None or isinstance(deg, (str, bool)):
        assert other == deg and type(other) is type(deg), path
    else:
        power = 1 if key in ANGLES else 2 if key in SQUARES else 0
        if power:
            assert other == pytest.approx(deg * k**power, rel=1e-9, abs=1e-9 * scale**power), path
        else:
            assert other == pytest.approx(deg, rel=1e-6, abs=1e-12), path


def monte_carlo(deg: Any, other: Any, path: str) -> None:
    """The same keys, lengths and number of replicas. Their values are not compared: two sets of
    400 replicas of a strongly correlated run differ by 15 % in the expected counts (run 4)."""
    if isinstance(deg, dict):
        assert set(deg) == set(other), path
        for name in deg:
            if name == "replicas":
                assert other[name] == deg[name], path
            monte_carlo(deg[name], other[name], f"{path}.{name}")
    elif isinstance(deg, list):
        assert len(deg) == len(other), path
        for i, (a, b) in enumerate(zip(deg, other, strict=True)):
            monte_carlo(a, b, f"{path}[{i}]")
    else:
        assert type(other) is type(deg) or {type(deg), type(other)} <= {int, float}, path


@pytest.mark.parametrize("unit", ["arcmin", "arcsec", "mrad"])
def test_a_project_in_another_unit_gives_the_same_verdicts_and_numbers(demo, in_degrees, unit):
    k = FACTOR[unit]
    d = analyze(demo / "demo.hgtrial", "--units", unit)
    # The acceptance: the same verdicts, σ̂_TS and the bands ×k, D̃x ×k².
    assert [r["verdict"] for r in d["runs"]] == [r["verdict"] for r in in_degrees["runs"]]
    assert d["verdict"] == in_degrees["verdict"]
    for a, b in zip(in_degrees["runs"], d["runs"], strict=True):
        assert b["sigma_ts"] == pytest.approx(a["sigma_ts"] * k, rel=1e-9)
        assert b["criterion6"]["limit_star"] == pytest.approx(a["criterion6"]["limit_star"] * k, rel=1e-9)
        assert b["criterion6"]["limit_star_star"] == pytest.approx(
            a["criterion6"]["limit_star_star"] * k, rel=1e-9
        )
        assert b["variance"] == pytest.approx(a["variance"] * k * k, rel=1e-9)
        assert (b["criterion6"]["n_plus"], b["criterion6"]["n_plus_plus"]) == (
            a["criterion6"]["n_plus"],
            a["criterion6"]["n_plus_plus"],
        )
    # The norms as stored (0.1°, 0.08°), converted, each with its unit.
    norms = d["settings"]["norms"]
    assert norms["unit"] == d["settings"]["units"] == d["settings"]["effective_norms"]["unit"] == unit
    # (to 10 significant digits: within half a unit of the 10th, 5e-10 relative at most)
    assert norms["sigma_max"] == pytest.approx(0.1 * k, rel=5e-10)
    assert norms["sigma_ref_max"] == pytest.approx(0.08 * k, rel=5e-10)
    assert d["sensors"][0]["norm_unit"] == unit
    # Then every number of the JSON (the Monte Carlo figures to their own precision).
    compare(in_degrees, d, unit, 0.1 * k)


def test_the_printed_table_shows_the_converted_norms_and_bands(demo, in_degrees):
    code, out, err = run_cli(["analyze", str(demo / "demo.hgtrial"), "--units", "arcmin"])
    assert code == 0, err
    c6 = in_degrees["runs"][0]["criterion6"]
    assert "σ_max = 6′, σ_ref,max = 4.8′, σ_ref = 4.8′" in out
    assert f"L* = ±{c6['limit_star'] * 60:.6g}′, L** = ±{c6['limit_star_star'] * 60:.6g}′" in out
    assert "L* = ±22.8034′" in out  # 0.380056° × 60, by hand


def test_norms_given_on_the_command_line_are_in_the_units_given(demo, in_degrees):
    # A project in degrees, --units arcmin --sigma-max 6: 6′ (= 0.1°), and the project's
    # σ_ref,max 0.08° converted, 4.8′: the same trial as in degrees.
    six = analyze(demo / "demo.hgtrial", "--units", "arcmin", "--sigma-max", "6")
    assert six["settings"]["norms"] == {
        "sigma_max": 6.0,
        "sigma_ref_max": 4.8,
        "sigma_ref": None,
        "unit": "arcmin",
    }
    compare(in_degrees, six, "arcmin", 6.0)
    compare(analyze(demo / "demo.hgtrial", "--units", "deg", "--sigma-max", "0.1"), six, "arcmin", 6.0)
    # Norms other than the project's: 7.2′ and a known σ_ref of 3′ are 0.12° and 0.05°.
    a = analyze(demo / "demo.hgtrial", "--sigma-max", "0.12", "--sigma-ref", "0.05")
    b = analyze(demo / "demo.hgtrial", "--units", "arcmin", "--sigma-max", "7.2", "--sigma-ref", "3")
    assert b["settings"]["norms"] == {
        "sigma_max": 7.2,
        "sigma_ref_max": 4.8,
        "sigma_ref": 3.0,
        "unit": "arcmin",
    }
    compare(a, b, "arcmin", 7.2)
    # Without --units, the norms given are in the project's unit (degrees here).
    assert a["settings"]["norms"]["sigma_max"] == 0.12 and a["settings"]["units"] == "deg"


def test_run_files_with_norms_in_arcmin(demo):
    common = ["--m", "0.7", "--trim-start", "900"]
    a = analyze(demo / "run2.csv", "--sigma-max", "0.1", "--sigma-ref-max", "0.08", *common)
    b = analyze(demo / "run2.csv", "--sigma-max", "6", "--sigma-ref-max", "4.8", *common, "--units", "arcmin")
    assert b["settings"]["norms"]["unit"] == "arcmin"
    compare(a, b, "arcmin", 6.0)


def test_secant_norms_convert_x_and_keep_the_latitude_in_degrees(demo):
    opts = ["--latitude", "60", "--secant-norms"]
    a = analyze(demo / "demo.hgtrial", *opts)
    b = analyze(demo / "demo.hgtrial", *opts, "--units", "arcmin")
    assert b["settings"]["latitude"] == 60.0 and b["settings"]["norms"]["sigma_max"] == 6.0
    # X·sec φ = 6′ · 2 = 12′ (sec 60° = 2)
    assert b["settings"]["effective_norms"]["sigma_max"] == pytest.approx(12.0, rel=1e-12)
    compare(a, b, "arcmin", 12.0)
    # X given with --units: --sigma-max 4.5 in arcmin is X = 0.075°, 9′ at 60°
    c = analyze(demo / "demo.hgtrial", *opts, "--units", "arcmin", "--sigma-max", "4.5")
    assert c["settings"]["effective_norms"]["sigma_max"] == pytest.approx(9.0, rel=1e-12)
    compare(analyze(demo / "demo.hgtrial", *opts, "--sigma-max", "0.075"), c, "arcmin", 9.0)


def _write(demo: Path, name: str, d: dict[str, Any]) -> Path:
    path = demo / name  # beside the runs: the project's relative paths hold
    path.write_text(json.dumps(d), encoding="utf-8")
    return path


def test_a_sensors_own_norm_keeps_its_unit(demo):
    d = json.loads((demo / "demo.hgtrial").read_text())
    d["sensors"][0]["norm"] = 0.12  # as written before the norms stated their unit: in deg
    d["sensors"][0].pop("norm_unit", None)
    path = _write(demo, "sensor-norm.hgtrial", d)
    a = analyze(path)
    b = analyze(path, "--units", "arcmin")
    assert (a["sensors"][0]["norm"], a["sensors"][0]["norm_unit"]) == (0.12, "deg")
    assert (b["sensors"][0]["norm"], b["sensors"][0]["norm_unit"]) == (7.2, "arcmin")
    compare(a, b, "arcmin", 7.2)
    # The same trial stored with everything in its own unit: settings in arcmin with norms in
    # degrees, the sensor's norm in degrees. Loading converts; the results are b's.
    d["settings"]["units"] = "arcmin"
    d["settings"]["norms"]["unit"] = "deg"
    d["sensors"][0]["norm_unit"] = "deg"
    c = analyze(_write(demo, "mixed-units.hgtrial", d))
    assert c["settings"]["norms"] == b["settings"]["norms"] and c["sensors"][0]["norm"] == 7.2
    assert c["settings_sha256"] == b["settings_sha256"]
    compare(a, c, "arcmin", 7.2)


def test_the_protocol_of_a_project_with_norms_in_another_unit(demo, in_degrees, tmp_path):
    """`report` uses the project's settings: norms stored in degrees in a trial reported in arc
    minutes are printed as 6′ and 4.8′, with the verdict and the settings digest of `--units arcmin`."""
    d = json.loads((demo / "demo.hgtrial").read_text())
    d["settings"]["units"] = "arcmin"
    assert d["settings"]["norms"]["unit"] == "deg"  # written so by demo-data
    path = _write(demo, "report-arcmin.hgtrial", d)
    code, out, err = run_cli(["report", str(path), "-o", str(tmp_path / "p.pdf")])
    assert code == 0, err
    assert f"overall verdict {in_degrees['verdict'].upper()}" in out
    text = re.sub(r"\s+", " ", " ".join(p.extract_text() for p in pypdf.PdfReader(tmp_path / "p.pdf").pages))
    assert "6′ (not scaled with latitude)" in text and "4.8′" in text
    digest = analyze(demo / "demo.hgtrial", "--units", "arcmin")["settings_sha256"]
    assert f"Settings SHA-256 {digest}" in text


def plan(*args: str) -> dict[str, Any]:
    code, out, err = run_cli(["plan", *args, "--json", "-"])
    assert code == 0, err
    return json.loads(out)


def test_plan_takes_its_norms_in_the_units_given(demo):
    deg = ["--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--m", "0.7", "--rate", "10"]
    arcmin = ["--sigma-max", "6", "--sigma-ref-max", "4.8", "--m", "0.7", "--rate", "10", "--units", "arcmin"]
    for source in (["--correlation-time", "5"], ["--from", str(demo / "demo.hgtrial")]):
        a, b = plan(*deg, *source), plan(*arcmin, *source)
        assert a["reachable"] and (b["n"], b["duration_s"]) == (a["n"], a["duration_s"])
        assert b["p_good_at_ratio_good"] == pytest.approx(a["p_good_at_ratio_good"], rel=1e-9)
        assert b["p_bad_at_ratio_bad"] == pytest.approx(a["p_bad_at_ratio_bad"], rel=1e-9)
    # a trial saved without settings: the norms given and the defaults (it raised AttributeError)
    d = json.loads((demo / "demo.hgtrial").read_text())
    del d["settings"]
    bare = plan(*arcmin, "--from", str(_write(demo, "no-settings.hgtrial", d)))
    assert bare["reachable"] and bare["n"] > 0


# --- the settings, a project and a preset ------------------------------------------------------------


def test_settings_state_the_unit_and_round_trip():
    s = Settings(Norms(6.0, 4.8, 3.0), units="arcmin", m=0.7, latitude=59.9, secant_norms=True)
    d = json.loads(json.dumps(s.to_dict()))
    assert d["norms"] == {"sigma_max": 6.0, "sigma_ref_max": 4.8, "sigma_ref": 3.0, "unit": "arcmin"}
    assert d["effective_norms"]["unit"] == "arcmin"
    assert Settings.from_dict(d) == s
    # written before the norms stated their unit: in the settings' units, as then
    del d["norms"]["unit"]
    assert Settings.from_dict(d) == s
    # stored in another unit: converted, the latitude untouched
    d["norms"] = {"sigma_max": 0.1, "sigma_ref_max": 0.08, "sigma_ref": 0.05, "unit": "deg"}
    assert Settings.from_dict(d) == s and Settings.from_dict(d).digest() == s.digest()
    d["norms"]["unit"] = "rad"
    with pytest.raises(SettingsError) as e:
        Settings.from_dict(d)
    assert e.value.field == "norms.unit"


def test_conversion_is_the_windows_ten_digits():
    s = Settings(Norms(0.1, 0.08))
    # 0.1 · 1000π/180 = 1.7453292519943295… mrad, to 10 significant digits
    m = s.in_units("mrad")
    assert (m.norms.sigma_max, m.norms.sigma_ref_max, m.units) == (1.745329252, 1.396263402, "mrad")
    # and back, as the window's field would: 10 digits of mrad hold 0.08° to 2e-11 relative only
    back = m.in_units("deg").norms
    assert back.sigma_max == 0.1 and back.sigma_ref_max == pytest.approx(0.08, rel=5e-10)
    assert back.sigma_ref_max != 0.08  # 1.396263402 · 180/(1000π) = 0.08000000002
    a = s.in_units("arcmin")
    assert (a.norms.sigma_max, a.norms.sigma_ref_max) == (6.0, 4.8)  # not 6.000000000000001
    assert a.in_units("arcmin") is a
    assert a.in_units("deg") == s  # and back from arc minutes: 0.1 and 0.08 exactly
    # a norm that leaves the accepted range in the new unit is refused, naming it
    with pytest.raises(SettingsError) as e:
        Settings(Norms(2e-6, 2e-6), units="arcsec").in_units("deg")
    assert e.value.field == "sigma_max" and "converted from arcsec to deg" in e.value.problem


def test_the_digest_is_the_one_before_the_norms_stated_their_unit(demo, in_degrees):
    assert load_project(demo / "demo.hgtrial").settings.digest() == DEMO_DIGEST
    assert in_degrees["settings_sha256"] == DEMO_DIGEST


def test_project_round_trip_in_arcmin_and_an_old_project(demo, tmp_path):
    p = load_project(demo / "demo.hgtrial")
    p.settings = p.settings.in_units("arcmin")
    p.sensors[0].norm, p.sensors[0].norm_unit = 7.2, "arcmin"
    target = p.save(demo / "saved-arcmin.hgtrial")
    stored = json.loads(target.read_text())
    assert stored["settings"]["units"] == "arcmin"
    assert stored["settings"]["norms"] == {
        "sigma_max": 6.0,
        "sigma_ref_max": 4.8,
        "sigma_ref": None,
        "unit": "arcmin",
    }
    assert (stored["sensors"][0]["norm"], stored["sensors"][0]["norm_unit"]) == (7.2, "arcmin")
    q = load_project(target)
    assert q.settings == p.settings and q.sensors == p.sensors
    # A project written before: no unit with the norms, units arcmin: they are arc minutes,
    # and so is a sensor's norm without its own unit.
    del stored["settings"]["norms"]["unit"]
    del stored["sensors"][0]["norm_unit"]
    old = load_project(_write(demo, "old-arcmin.hgtrial", stored))
    assert (old.settings.norms.sigma_max, old.settings.units) == (6.0, "arcmin")
    assert (old.sensors[0].norm, old.sensors[0].norm_unit) == (7.2, "arcmin")
    assert old.sensors[0].norm_in("deg") == pytest.approx(0.12, rel=1e-12)


def _preset_file(tmp_path: Path, settings: dict[str, Any]) -> Path:
    path = tmp_path / P.FILE_NAME
    blob = {"format": P.FORMAT, "format_version": 1, "presets": [{"name": "n", "settings": settings}]}
    path.write_text(json.dumps(blob), encoding="utf-8")
    return path


def test_preset_round_trip_in_arcmin_and_old_presets(tmp_path):
    s = Settings(Norms(6.0, 4.8, 3.0), units="arcmin", m=0.7)
    path = P.presets_path(tmp_path)
    P.write_presets(path, [P.preset_from_settings("gyro in arcmin", s)])
    stored = json.loads(path.read_text(encoding="utf-8"))["presets"][0]["settings"]
    assert (stored["norm_unit"], stored["units"], stored["sigma_max"], stored["sigma_ref"]) == (
        "arcmin",
        "arcmin",
        6.0,
        3.0,
    )
    found, problems = P.read_presets(path)
    assert problems == [] and found[0].values["units"] == "arcmin"
    applied = found[0].apply(Settings(Norms(0.1, 0.08)))
    assert (applied.units, applied.norms) == ("arcmin", Norms(6.0, 4.8, 3.0))
    # written before the unit was stored: the norms are in the preset's units (or degrees)
    (old,), _ = P.read_presets(
        _preset_file(tmp_path, {"sigma_max": 6, "sigma_ref_max": 4.8, "units": "arcmin"})
    )
    assert (old.values["sigma_max"], old.values["units"]) == (6.0, "arcmin")
    (old,), _ = P.read_presets(_preset_file(tmp_path, {"sigma_max": 0.1, "sigma_ref_max": 0.08}))
    assert (old.values["sigma_max"], old.values["units"]) == (0.1, "deg")
    # stored in degrees for a preset in arc minutes: converted
    (mixed,), _ = P.read_presets(
        _preset_file(
            tmp_path, {"sigma_max": 0.1, "sigma_ref_max": 0.08, "units": "arcmin", "norm_unit": "deg"}
        )
    )
    assert (mixed.values["sigma_max"], mixed.values["sigma_ref_max"], mixed.values["units"]) == (
        6.0,
        4.8,
        "arcmin",
    )
    found, problems = P.read_presets(
        _preset_file(tmp_path, {"sigma_max": 0.1, "sigma_ref_max": 0.08, "norm_unit": "rad"})
    )
    assert found == [] and problems == [
        "preset 1 'n': norm_unit: must be one of deg, arcmin, arcsec, mrad, got 'rad'"
    ]
