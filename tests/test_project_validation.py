"""Project files are validated completely before use: a clear error naming the file and the field
(exit status 2), or a valid result; never a traceback, never a value read as something else.

The cases of issue 15 (integers too large for a float, 1e300, P next to 1, strings for numbers,
booleans for numbers and strings for booleans, wrong option types, deep nesting, odd paths, huge
lists and texts) are listed one by one; a hypothesis test then mutates the demo project at random
(types, values, structure) and runs `heading-gui analyze` on it in-process.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from heading_gui.analysis import Norms, Run, Settings, SettingsError, analyze_trial
from heading_gui.analysis.exclusions import exclusion_mask
from heading_gui.analysis.kfactor import band_factor, single_factor
from heading_gui.analysis.settings import M_MIN, P_MAX, SIGMA_LIMIT, SIGMA_MIN
from heading_gui.analysis.units import convert_norm
from heading_gui.cli import main
from heading_gui.io.demo import write_demo_trial, write_three_sensor_trial
from heading_gui.io.project import (
    MAX_EXCLUDED,
    MAX_LINE_CHARS,
    MAX_REMARKS_CHARS,
    ProjectError,
    load_project,
)
from heading_gui.messages import one_line

DEEP = "__DEEP__"  # placeholders replaced in the JSON text by what json.dumps cannot write
HUGE_INT = "__HUGE_INT__"
NAN_LIT = "__NAN__"


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    write_demo_trial(out)
    return out


@pytest.fixture(scope="module")
def demo_dict(demo) -> dict[str, Any]:
    return json.loads((demo / "demo.hgtrial").read_text())


def dump(d: Any) -> str:
    text = json.dumps(d)
    text = text.replace(json.dumps(DEEP), "[" * 100_000 + "]" * 100_000)
    text = text.replace(json.dumps(HUGE_INT), "9" * 5000)
    return text.replace(json.dumps(NAN_LIT), "NaN")


def run_cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def settings_of(d):
    return d["settings"]


def norms_of(d):
    return d["settings"]["norms"]


def opts(d, i=0):
    return d["sources"][i]["options"]


def src(d, i=0):
    return d["sources"][i]


def setter(get, key, value):
    def mutate(d):
        get(d)[key] = value

    return mutate


# (id, mutation of the demo dict, a word the message must contain)
ISSUE_CASES = [
    # integers too large for a float
    ("sigma_max_int_too_large", setter(norms_of, "sigma_max", 10**400), "settings.norms.sigma_max"),
    ("p_int_too_large", setter(settings_of, "p", 10**400), "settings.p"),
    ("trim_int_too_large", setter(settings_of, "trim_start", 10**400), "settings.trim_start"),
    ("latitude_int_too_large", setter(settings_of, "latitude", 10**400), "settings.latitude"),
    ("meta_latitude_int_too_large", setter(lambda d: d["meta"], "latitude", 10**400), "meta.latitude"),
    (
        "exclusion_int_too_large",
        setter(lambda d: d["runs"][0], "excluded", [[0, 10**400]]),
        "runs[1].excluded[1][1]",
    ),
    # huge and non-finite numbers
    ("sigma_max_1e300", setter(norms_of, "sigma_max", 1e300), "settings.norms.sigma_max"),
    ("p_next_to_1", setter(settings_of, "p", 0.9999999999999999), "settings.p"),
    ("sigma_max_nan", setter(norms_of, "sigma_max", NAN_LIT), "settings.norms.sigma_max"),
    ("p_infinity_literal", setter(settings_of, "p", math.inf), "settings.p"),
    ("m_1e400_is_inf", setter(settings_of, "m", math.inf), "settings.m"),
    ("format_version_5000_digits", lambda d: d.update(format_version=HUGE_INT), "JSON number"),
    # strings where numbers belong
    ("trim_abc", setter(settings_of, "trim_start", "abc"), "settings.trim_start"),
    ("latitude_abc", setter(settings_of, "latitude", "abc"), "settings.latitude"),
    ("meta_latitude_abc", setter(lambda d: d["meta"], "latitude", "abc"), "meta.latitude"),
    # booleans for numbers, strings for booleans: both turned a BAD trial GOOD
    ("sigma_max_true", setter(norms_of, "sigma_max", True), "settings.norms.sigma_max"),
    ("secant_norms_string_false", setter(settings_of, "secant_norms", "false"), "settings.secant_norms"),
    # import options of the wrong type
    ("max_gap_string", setter(opts, "max_gap", "2"), "sources[1].options.max_gap"),
    ("max_gap_list", setter(opts, "max_gap", [1, 2]), "sources[1].options.max_gap"),
    ("max_gap_negative", setter(opts, "max_gap", -1.0), "sources[1].options.max_gap"),
    ("modes_int", setter(opts, "modes", 3), "sources[1].options.modes"),
    ("sheet_list", setter(opts, "sheet", ["a"]), "sources[1].options.sheet"),
    # structure, paths, sizes
    ("deep_nesting_100000", setter(lambda d: d["meta"], "title", DEEP), "nested too deeply"),
    ("path_with_nul", setter(src, "files", ["run\x001.csv"]), "sources[1].files[1]"),
    ("path_5000_chars", setter(src, "files", ["a" * 5000]), "sources[1].files[1]"),
    ("path_empty", setter(src, "files", [""]), "sources[1].files[1]"),
    (
        "one_million_exclusions",
        setter(lambda d: d["runs"][0], "excluded", [[i, i + 0.5] for i in range(1_000_000)]),
        "runs[1].excluded",
    ),
    ("title_20_mb", setter(lambda d: d["meta"], "title", "X" * 20_000_000), "meta.title"),
]

MORE_CASES = [
    # settings: every field, every type
    ("sigma_ref_max_string", setter(norms_of, "sigma_ref_max", "0.08"), "settings.norms.sigma_ref_max"),
    ("sigma_ref_zero", setter(norms_of, "sigma_ref", 0), "settings.norms.sigma_ref"),
    ("sigma_max_at_limit", setter(norms_of, "sigma_max", SIGMA_LIMIT), "settings.norms.sigma_max"),
    ("sigma_max_below_min", setter(norms_of, "sigma_max", SIGMA_MIN / 2), "settings.norms.sigma_max"),
    ("norms_ratio_1e7", setter(norms_of, "sigma_ref_max", 0.1 / 1.1e7), "settings.norms.sigma_ref_max"),
    ("m_true", setter(settings_of, "m", True), "settings.m"),
    ("m_below_min", setter(settings_of, "m", M_MIN / 2), "settings.m"),
    ("p_string", setter(settings_of, "p", "0.997"), "settings.p"),
    ("p_zero", setter(settings_of, "p", 0), "settings.p"),
    ("variant_int", setter(settings_of, "variant", 3), "settings.variant"),
    ("variant_d", setter(settings_of, "variant", "D"), "settings.variant"),
    ("units_rad", setter(settings_of, "units", "rad"), "settings.units"),
    ("detrend_null", setter(settings_of, "detrend", None), "settings.detrend"),
    ("ts_model_int", setter(settings_of, "ts_model", 1), "settings.ts_model"),
    ("rs_model_list", setter(settings_of, "rs_model", ["normal"]), "settings.rs_model"),
    ("diagnostics_string", setter(settings_of, "diagnostics", "yes"), "settings.diagnostics"),
    ("secant_norms_one", setter(settings_of, "secant_norms", 1), "settings.secant_norms"),
    ("trim_negative", setter(settings_of, "trim_start", -1), "settings.trim_start"),
    (
        "secant_beyond_85",
        lambda d: d["settings"].update(secant_norms=True, latitude=86.0),
        "settings.latitude",
    ),
    ("settings_unknown_key", setter(settings_of, "sigma_maxx", 1), "settings: unknown keys: sigma_maxx"),
    ("norms_unknown_key", setter(norms_of, "x" * 1000, 1), "settings.norms: unknown keys: xxx"),
    ("norms_not_object", setter(settings_of, "norms", [0.1, 0.08]), "settings.norms"),
    # the norms' unit (issue 22): a known unit, named as the field; converted norms stay in range
    ("norms_unit_rad", setter(norms_of, "unit", "rad"), "settings.norms.unit"),
    ("norms_unit_number", setter(norms_of, "unit", 60), "settings.norms.unit"),
    (
        "no_norms_unit_units_rad",
        lambda d: (norms_of(d).pop("unit", None), d["settings"].update(units="rad")),
        "settings.units",
    ),
    (
        "norms_unit_deg_units_rad",
        lambda d: (norms_of(d).update(unit="deg"), d["settings"].update(units="rad")),
        "settings.units",
    ),
    (
        "norms_converted_below_min",
        lambda d: norms_of(d).update(unit="arcsec", sigma_max=2 * SIGMA_MIN, sigma_ref_max=2 * SIGMA_MIN),
        "settings.norms.sigma_max",
    ),
    (
        "sensor_norm_unit_rad",
        lambda d: d["sensors"][0].update(norm=0.1, norm_unit="rad"),
        "sensors[1].norm_unit",
    ),
    (
        "sensor_norm_unit_list",
        lambda d: d["sensors"][0].update(norm=0.1, norm_unit=["deg"]),
        "sensors[1].norm_unit",
    ),
    ("settings_not_object", lambda d: d.update(settings="C"), "settings"),
    # meta
    ("title_201", setter(lambda d: d["meta"], "title", "T" * (MAX_LINE_CHARS + 1)), "meta.title"),
    ("remarks_too_long", setter(lambda d: d["meta"], "remarks", "r" * 10_001), "meta.remarks"),
    ("ship_int", setter(lambda d: d["meta"], "ship", 7), "meta.ship"),
    ("meta_latitude_true", setter(lambda d: d["meta"], "latitude", True), "meta.latitude"),
    ("meta_latitude_91", setter(lambda d: d["meta"], "latitude", 91), "meta.latitude"),
    ("software_version_int", setter(lambda d: d["software"], "version", 1), "software.version"),
    ("software_unknown_key", setter(lambda d: d["software"], "os", "x"), "software: unknown keys: os"),
    ("top_unknown_key", lambda d: d.update(extra=1), "unknown keys: extra"),
    ("key_with_line_break", lambda d: d.update({"\n": True}), "unknown keys: \\n"),
    ("format_version_true", lambda d: d.update(format_version=True), "format_version"),
    ("format_version_float", lambda d: d.update(format_version=1.0), "format_version"),
    # runs
    ("name_too_long", setter(lambda d: d["runs"][0], "name", "n" * 201), "runs[1].name"),
    ("name_int", setter(lambda d: d["runs"][0], "name", 1), "runs[1].name"),
    ("include_string", setter(lambda d: d["runs"][0], "include", "yes"), "runs[1].include"),
    ("files_string", setter(src, "files", "run1.csv"), "sources[1].files"),
    ("files_int_item", setter(src, "files", [1]), "sources[1].files[1]"),
    ("sha256_upper", lambda d: src(d).update(sha256=[src(d)["sha256"][0].upper()]), "sha256[1]"),
    ("excluded_bool", setter(lambda d: d["runs"][0], "excluded", [[True, 5]]), "runs[1].excluded[1][0]"),
    ("excluded_triple", setter(lambda d: d["runs"][0], "excluded", [[1, 2, 3]]), "runs[1].excluded[1]"),
    ("excluded_reversed", setter(lambda d: d["runs"][0], "excluded", [[5, 1]]), "start < end"),
    ("excluded_string", setter(lambda d: d["runs"][0], "excluded", [["1", "2"]]), "runs[1].excluded[1][0]"),
    (
        "excluded_too_many",
        setter(lambda d: d["runs"][0], "excluded", [[i, i + 0.5] for i in range(MAX_EXCLUDED + 1)]),
        "runs[1].excluded",
    ),
    # options
    ("ts_empty", setter(opts, "ts", ""), "sources[1].options.ts"),
    ("rs_int", setter(opts, "rs", 2), "sources[1].options.rs"),
    ("time_list", setter(opts, "time", ["t"]), "sources[1].options.time"),
    ("time_too_long", setter(opts, "time", "t" * 201), "sources[1].options.time"),
    ("sheet_negative", setter(opts, "sheet", -1), "sources[1].options.sheet"),
    ("sheet_true", setter(opts, "sheet", True), "sources[1].options.sheet"),
    ("sheet_huge", setter(opts, "sheet", 10**30), "sources[1].options.sheet"),
    ("encoding_unknown", setter(opts, "encoding", "klingon"), "sources[1].options.encoding"),
    ("encoding_not_text", setter(opts, "encoding", "rot13"), "sources[1].options.encoding"),
    ("encoding_int", setter(opts, "encoding", 8), "sources[1].options.encoding"),
    ("encoding_nul", setter(opts, "encoding", "utf-8\x00"), "sources[1].options.encoding"),
    ("encoding_undefined", setter(opts, "encoding", "undefined"), "sources[1].options.encoding"),
    ("delimiter_two_chars", setter(opts, "delimiter", ";;"), "sources[1].options.delimiter"),
    ("delimiter_quote", setter(opts, "delimiter", '"'), "sources[1].options.delimiter"),
    ("decimal_semicolon", setter(opts, "decimal", ";"), "sources[1].options.decimal"),
    ("modes_letters", setter(opts, "modes", "AXE"), "sources[1].options.modes"),
    ("modes_empty", setter(opts, "modes", ""), "sources[1].options.modes"),
    ("epochs_fast", setter(opts, "epochs", "fast"), "sources[1].options.epochs"),
    ("max_gap_zero", setter(opts, "max_gap", 0), "sources[1].options.max_gap"),
    ("max_gap_true", setter(opts, "max_gap", True), "sources[1].options.max_gap"),
    ("align_lag_string", setter(opts, "align_lag", "true"), "sources[1].options.align_lag"),
    ("option_unknown", setter(opts, "bogus", 1), "sources[1].options: unknown keys: bogus"),
    # effective_norms: derived from the norms, but checked like every field
    (
        "effective_string",
        setter(lambda d: d["settings"]["effective_norms"], "sigma_max", "0.1"),
        "settings.effective_norms.sigma_max",
    ),
    ("effective_list", setter(settings_of, "effective_norms", [0.1, 0.08]), "settings.effective_norms"),
    (
        "effective_unit_list",
        setter(lambda d: d["settings"]["effective_norms"], "unit", ["deg"]),
        "settings.effective_norms.unit",
    ),
    (
        "effective_unit_unknown",
        setter(lambda d: d["settings"]["effective_norms"], "unit", "furlong"),
        "settings.effective_norms.unit",
    ),
    (
        "effective_nan",
        setter(lambda d: d["settings"]["effective_norms"], "sigma_ref", NAN_LIT),
        "settings.effective_norms.sigma_ref",
    ),
    (
        "effective_1e308",
        setter(lambda d: d["settings"]["effective_norms"], "sigma_max", 1e308),
        "settings.effective_norms.sigma_max",
    ),
    (
        "effective_other_value",
        setter(lambda d: d["settings"]["effective_norms"], "sigma_ref_max", 5.0),
        "but the analysis uses 0.08",
    ),
    (
        "effective_secant_true",
        setter(lambda d: d["settings"]["effective_norms"], "secant", True),
        "settings.effective_norms.secant",
    ),
    (
        "effective_unknown_key",
        setter(lambda d: d["settings"]["effective_norms"], "k", 1),
        "settings.effective_norms: unknown keys: k",
    ),
    # a lone UTF-16 surrogate is no character: nothing could print or write it
    ("run_name_surrogate", setter(lambda d: d["runs"][0], "name", "run\ud800"), "runs[1].name: \\ud800"),
    ("title_surrogate", setter(lambda d: d["meta"], "title", "\udcff"), "meta.title: \\udcff"),
]


@pytest.mark.parametrize(
    ("case", "mutate", "field"), [pytest.param(*c, id=c[0]) for c in ISSUE_CASES + MORE_CASES]
)
def test_each_bad_field_is_named(demo, demo_dict, case, mutate, field):
    d = copy.deepcopy(demo_dict)
    mutate(d)
    path = demo / f"bad_{case}.hgtrial"
    path.write_text(dump(d))
    with pytest.raises(ProjectError) as e:
        load_project(path)  # how fast, whatever the size: tests/benchmarks/bench_refusals.py
    msg = str(e.value)
    assert str(path) in msg and field in msg, msg
    assert len(msg) < 600  # the value is described, never dumped
    code, out, err = run_cli(["analyze", str(path)])
    assert code == 2 and out == ""
    assert err.startswith("heading-gui: error: ") and err.count("\n") == 1, err
    assert str(path) in err and field in err and "Traceback" not in err
    path.unlink()


@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b'{"format_version": 1, "runs": [',  # truncated
        b'{"format_version": 1, "meta": {"title": "\xff"}}',  # a flipped byte: not UTF-8
        b'{"format_version": 1, "settings": {"p": 0.9x}}',
        b"[" * 100_000 + b"]" * 100_000,
        b'{"a":' * 100_000 + b"1" + b"}" * 100_000,
        b'{"format_version": ' + b"1" * 5000 + b"}",
    ],
    ids=["empty", "truncated", "flipped_byte", "bad_number", "deep_lists", "deep_objects", "int_5000"],
)
def test_unparsable_files_name_the_project(tmp_path, raw):
    path = tmp_path / "g.hgtrial"
    path.write_bytes(raw)
    code, _, err = run_cli(["analyze", str(path)])
    assert code == 2 and str(path) in err and err.count("\n") == 1 and "Traceback" not in err


def test_the_two_silent_verdict_changes_are_refused(demo, demo_dict):
    """`sigma_max: true` (read as 1.0) and `secant_norms: "false"` (read as true) made the BAD run3
    GOOD; the same project with real values gives BAD, and the bad ones give exit 2."""
    d = copy.deepcopy(demo_dict)
    d["runs"] = [r for r in d["runs"] if r["name"] == "run3"]
    good = demo / "run3_only.hgtrial"
    good.write_text(json.dumps(d))
    code, out, _ = run_cli(["analyze", str(good), "--json", "-"])
    assert code == 0 and json.loads(out)["worst"]["verdict"] == "bad"
    # sigma_max = 1.0 as a number is a legitimate (loose) norm: GOOD. As `true` it is refused.
    d1 = copy.deepcopy(d)
    d1["settings"]["norms"]["sigma_max"] = 1.0
    d1["settings"]["norms"]["sigma_ref_max"] = 0.8
    del d1["settings"]["effective_norms"]  # derived from the norms: a hand edit drops or fixes it
    (demo / "loose.hgtrial").write_text(json.dumps(d1))
    code, out, _ = run_cli(["analyze", str(demo / "loose.hgtrial"), "--json", "-"])
    assert code == 0 and json.loads(out)["worst"]["verdict"] == "good"
    d1["settings"]["norms"]["sigma_max"] = True
    (demo / "loose.hgtrial").write_text(json.dumps(d1))
    code, out, err = run_cli(["analyze", str(demo / "loose.hgtrial"), "--json", "-"])
    assert code == 2 and out == "" and "settings.norms.sigma_max" in err
    # secant_norms "false" is not false: refused, never read as true (sec 59.9° ~ 2 widens the norm).
    d2 = copy.deepcopy(d)
    d2["settings"].update(secant_norms="false", latitude=59.9)
    (demo / "secant.hgtrial").write_text(json.dumps(d2))
    code, out, err = run_cli(["analyze", str(demo / "secant.hgtrial"), "--json", "-"])
    assert code == 2 and "settings.secant_norms" in err


def test_values_at_the_documented_limits_are_accepted(demo, demo_dict):
    d = copy.deepcopy(demo_dict)
    d["meta"]["title"] = "T" * MAX_LINE_CHARS
    d["meta"]["remarks"] = "r" * MAX_REMARKS_CHARS
    d["meta"]["latitude"] = 90
    d["settings"].update(p=P_MAX, m=M_MIN, trim_start=900, secant_norms=True, latitude=-85)
    del d["settings"]["effective_norms"]  # derived: σ_max·sec 85° is no longer what the file says
    d["sources"][0]["options"].update(
        max_gap=5, modes="ae", epochs="ts", sheet=0, delimiter="comma", decimal="."
    )
    d["sources"][0]["options"].update(encoding="utf-8", align_lag=False)
    d["runs"][1]["excluded"] = [[1000 + 0.3 * i, 1000 + 0.3 * i + 0.1] for i in range(MAX_EXCLUDED)]
    path = demo / "limits.hgtrial"
    path.write_text(json.dumps(d))
    p = load_project(path)
    assert p.settings.p == P_MAX and p.settings.m == M_MIN and p.meta.latitude == 90.0
    assert isinstance(p.meta.latitude, float)
    code, out, err = run_cli(["analyze", str(path), "--json", "-"])
    assert code == 0, err
    res = json.loads(out)
    # 10 000 intervals of 0.1 s at 10 Hz: counted as every sample tested against every interval.
    t = p.load_run(p.runs[1]).run.t
    t0 = float(t.min())
    _, counts = _exclude_one_by_one(t, t0, p.runs[1].excluded, t0 + 900)
    assert res["runs"][1]["preprocessing"]["n_excluded"] == sum(counts) > MAX_EXCLUDED
    path.unlink()


def test_band_factor_at_the_p_limit_is_finite_and_accurate():
    """P_MAX = 1 - 1e-9: K is finite for every composition and ratio the settings allow, and the
    normal K matches the quantile computed from the tail (no cancellation) to 1e-8. At
    0.9999999999999999 it is infinite: the limit is needed."""
    from scipy import special

    z_tail = -special.ndtri((1 - P_MAX) / 2)
    assert single_factor(P_MAX, "normal") == pytest.approx(z_tail, rel=1e-8)
    for ts in ("normal", "uniform"):
        for rs in ("normal", "uniform"):
            for ratio in (1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6, 1.2e7):
                for p in (P_MAX, 0.997, 1e-5, 1e-300):
                    k = band_factor(p, ts, 1.0, rs, ratio)
                    assert math.isfinite(k) and k >= 0, (p, ts, rs, ratio)
    assert math.isinf(single_factor(0.9999999999999999, "normal"))


def test_settings_share_the_checks_window_and_cli():
    """Settings itself refuses a bool for a number and a string for a bool (the window and the
    CLI build Settings directly); numpy scalars are numbers."""
    with pytest.raises(SettingsError) as e:
        Norms(True, 0.08)
    assert e.value.field == "sigma_max"
    with pytest.raises(SettingsError) as e:
        Settings(Norms(0.1, 0.08), secant_norms="false", latitude=10.0)
    assert e.value.field == "secant_norms"
    with pytest.raises(SettingsError) as e:
        Settings(Norms(0.1, 0.08), p=0.9999999999999999)
    assert e.value.field == "p" and "0.999999999" in e.value.problem
    with pytest.raises(SettingsError) as e:
        Settings(Norms(0.1, 0.08), trim_start="900")
    assert e.value.field == "trim_start"
    with pytest.raises(SettingsError) as e:
        Settings(Norms(0.1, 0.08), latitude=10**400)
    assert e.value.field == "latitude" and "digits" in e.value.problem
    s = Settings(Norms(np.float64(0.1), np.float32(0.08)), m=np.float64(0.7), diagnostics=np.bool_(False))
    assert s.diagnostics is False and type(s.m) is float


@pytest.mark.parametrize(
    ("flags", "option"),
    [
        (["--sigma-max", "1e300"], "--sigma-max"),
        (["--sigma-max", "nan"], "--sigma-max"),
        (["--sigma-max", "inf"], "--sigma-max"),
        (["--sigma-ref-max", "1e400"], "--sigma-ref-max"),
        (["--sigma-ref=-inf"], "--sigma-ref"),
        (["--p", "0.9999999999999999"], "--p"),
        (["--p", "nan"], "--p"),
        (["--m", "inf"], "--m"),
        (["--m", "1e-9"], "--m"),
        (["--trim-start=-inf"], "--trim-start"),
        (["--trim-start", "nan"], "--trim-start"),
        (["--latitude", "1e400", "--secant-norms"], "--latitude"),
        (["--latitude", "nan"], "--latitude"),
        (["--latitude", "86", "--secant-norms"], "--latitude"),
    ],
)
def test_cli_flags_out_of_range_are_one_line_naming_the_option(demo, flags, option):
    args = ["analyze", str(demo / "run1.csv"), "--sigma-max", "0.1", "--sigma-ref-max", "0.08"]
    code, out, err = run_cli([*args, *flags])
    assert code == 2 and out == ""
    assert err.startswith(f"heading-gui: error: {option}: ") and err.count("\n") == 1, err
    # The same flags over a project's settings.
    code, _, err = run_cli(["analyze", str(demo / "demo.hgtrial"), *flags])
    assert code == 2 and err.startswith(f"heading-gui: error: {option}: "), err


def test_report_text_options_have_the_project_limit(demo, tmp_path):
    code, _, err = run_cli(
        ["report", str(demo / "demo.hgtrial"), "-o", str(tmp_path / "p.pdf"), "--operator", "A" * 201]
    )
    assert code == 2 and "--operator" in err and not (tmp_path / "p.pdf").exists()


def test_project_without_settings_or_runs_names_the_project(demo, demo_dict):
    d = copy.deepcopy(demo_dict)
    d["settings"] = None
    path = demo / "nosettings.hgtrial"
    path.write_text(json.dumps(d))
    code, _, err = run_cli(["analyze", str(path)])
    assert code == 2 and str(path) in err and "settings" in err
    code, out, _ = run_cli(
        ["analyze", str(path), "--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--json", "-"]
    )
    assert code == 0 and json.loads(out)["settings"]["norms"]["sigma_max"] == 0.1
    d = copy.deepcopy(demo_dict)
    for r in d["runs"]:
        r["include"] = False
    path.write_text(json.dumps(d))
    code, _, err = run_cli(["analyze", str(path)])
    assert code == 2 and str(path) in err and "runs" in err


def test_a_data_error_names_the_project_and_the_run(demo, demo_dict):
    d = copy.deepcopy(demo_dict)
    d["sources"][1]["options"]["ts"] = "nosuch"
    path = demo / "nosuch.hgtrial"
    path.write_text(json.dumps(d))
    code, _, err = run_cli(["analyze", str(path)])
    assert code == 2 and str(path) in err and "runs[2] (run2)" in err and "nosuch" in err
    d = copy.deepcopy(demo_dict)
    d["settings"]["trim_start"] = 1e9  # valid, but no sample is left
    path.write_text(json.dumps(d))
    code, _, err = run_cli(["analyze", str(path)])
    assert code == 2 and str(path) in err and "samples left" in err


def test_names_with_line_breaks_stay_on_one_line(demo, demo_dict):
    d = copy.deepcopy(demo_dict)
    d["sources"][0]["files"] = ["no\nsuch\r.csv"]
    d["runs"][1]["name"] = "two\nlines"
    path = demo / "breaks.hgtrial"
    path.write_text(json.dumps(d))
    code, _, err = run_cli(["analyze", str(path)])
    assert code == 2 and err.count("\n") == 1 and "no\\nsuch\\r.csv not found" in err, err


def test_save_never_writes_what_load_refuses(demo, tmp_path):
    p = load_project(demo / "demo.hgtrial")
    target = tmp_path / "copy.hgtrial"
    p.save(target)
    before = target.read_bytes()
    p.meta.title = "T" * (MAX_LINE_CHARS + 1)
    elsewhere = tmp_path / "sub" / "other.hgtrial"
    elsewhere.parent.mkdir()
    files_before = [list(e.files) for e in p.runs]
    with pytest.raises(ValueError, match=r"meta\.title"):
        p.save(elsewhere)
    assert not elsewhere.exists() and target.read_bytes() == before
    assert [list(e.files) for e in p.runs] == files_before and p.path == target  # nothing half-changed
    with pytest.raises(ValueError, match=r"meta\.title"):
        p.save()
    assert target.read_bytes() == before


# --- strict and clear (issue 23): duplicate keys, the sensors' norms and channels ------------------


@pytest.fixture(scope="module")
def three(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("three")
    write_three_sensor_trial(out)
    return out


@pytest.fixture(scope="module")
def three_dict(three) -> dict[str, Any]:
    return json.loads((three / "three_sensors.hgtrial").read_text())


def refused(path: Path, field: str) -> str:
    """The project is refused by load_project and by analyze (exit 2, one line), naming it and field."""
    with pytest.raises(ProjectError) as e:
        load_project(path)
    msg = str(e.value)
    assert str(path) in msg and field in msg, msg
    code, out, err = run_cli(["analyze", str(path)])
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert str(path) in err and field in err, err
    return msg


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        (
            '"sigma_max": 0.1',
            '"sigma_max": 0.1, "sigma_max": 5.0',
            "settings.norms.sigma_max is given twice (0.1, then 5.0)",
        ),
        (
            '"sigma_max": 0.1',
            '"sigma_max": 0.1, "sigma\\u005fmax": 5.0',
            "settings.norms.sigma_max is given twice",
        ),
        ('"name": "run2"', '"name": "run2", "name": "run9"', "sources[2].name is given twice"),
        (
            '"format_version": 2',
            '"format_version": 2, "format_version": 2',
            "format_version is given twice (2, then 2)",
        ),
    ],
    ids=["norm", "norm_escaped", "run_name", "same_value"],
)
def test_a_key_given_twice_is_refused(demo, old, new, field):
    """The last value would win: a BAD trial read as GOOD with sigma_max 5.0 after 0.1."""
    text = (demo / "demo.hgtrial").read_text()
    assert old in text
    path = demo / "twice.hgtrial"
    path.write_text(text.replace(old, new, 1))  # the first: settings.norms before effective_norms
    refused(path, field)
    path.unlink()


# (id, mutation of the three-sensor demo, a word the message must contain)
SENSOR_CASES = [
    ("rs_norm", setter(lambda d: d["sensors"][2], "norm", 0.5), "sensors[3].norm"),
    ("ts_norm_at_limit", setter(lambda d: d["sensors"][0], "norm", SIGMA_LIMIT), "sensors[1].norm"),
    ("ts_norm_1e308", setter(lambda d: d["sensors"][1], "norm", 1e308), "sensors[2].norm"),
    (
        "ts_norm_ratio",
        setter(lambda d: d["sensors"][0], "norm", 1e5),
        "sensors[1].norm (HEHDT's σ_max): σ_max / σ_ref,max",
    ),
    (
        "serial_surrogate",
        setter(lambda d: d["sensors"][0], "serial", "GX1-\ud800"),
        "sensors[1].serial: \\ud800",
    ),
    (
        "channel_not_in_source",
        setter(lambda d: d["sensors"][0], "channel", "XXHDT"),
        "sensors[1].channel: 'XXHDT' is not a channel",
    ),
    (
        "channel_of_the_rs",
        setter(lambda d: d["sensors"][1], "channel", "INHDT"),
        "sensors[2].channel: 'INHDT' is the channel of the reference sensor",
    ),
]


@pytest.mark.parametrize(("case", "mutate", "field"), [pytest.param(*c, id=c[0]) for c in SENSOR_CASES])
def test_each_bad_sensor_field_is_named(three, three_dict, case, mutate, field):
    d = copy.deepcopy(three_dict)
    mutate(d)
    path = three / f"bad_{case}.hgtrial"
    path.write_text(json.dumps(d))
    msg = refused(path, field)
    if case == "rs_norm":  # said where σ_ref,max is set instead
        assert "settings.norms.sigma_ref_max" in msg
    path.unlink()


def test_a_sensor_norm_in_range_is_its_sigma_max(three, three_dict):
    """The control of the cases above: a TS's own norm is used for that sensor only."""
    d = copy.deepcopy(three_dict)
    d["sensors"][0]["norm"] = 0.25
    path = three / "own_norm.hgtrial"
    path.write_text(json.dumps(d))
    code, out, err = run_cli(["analyze", str(path), "--json", "-"])
    assert code == 0, err
    sensors = {s["name"]: s for s in json.loads(out)["sensors"]}
    assert sensors["HEHDT"]["norm"] == 0.25 and sensors["GPHDT"]["norm"] == 0.1  # the settings'
    path.unlink()


# --- excluded intervals: the one-after-another rule, in O(n log n) --------------------------------


def _exclude_one_by_one(t, t0, intervals, kept_from):
    """The rule as the analysis applied it before: every sample against every interval."""
    keep = None if kept_from is None else t >= kept_from
    counts = []
    for a, b in intervals:
        inside = (t >= t0 + a) & (t <= t0 + b)
        if keep is not None:
            inside &= keep
            keep &= ~inside
        else:
            keep = ~inside
        counts.append(int(np.count_nonzero(inside)))
    return keep, counts


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.integers(-5, 60).map(lambda x: x / 2) | st.sampled_from([math.nan, math.inf, -math.inf]),
        min_size=1,
        max_size=40,
    ),
    st.lists(st.tuples(st.integers(-10, 70), st.integers(1, 30)), min_size=1, max_size=8),
    st.booleans(),
    st.none() | st.integers(0, 20),
)
def test_exclusions_match_the_one_by_one_rule(times, ivs, sort, trim):
    t = np.array(sorted(times) if sort else times, dtype=np.float64)
    finite = t[np.isfinite(t)]
    t0 = float(finite.min()) if finite.size else 0.0
    intervals = [(a / 2, a / 2 + w / 2) for a, w in ivs]
    kept_from = None if trim is None else t0 + trim / 2
    keep_old, counts_old = _exclude_one_by_one(t, t0, intervals, kept_from)
    inside, counts = exclusion_mask(t, t0, intervals, kept_from)
    keep = ~inside if kept_from is None else (t >= kept_from) & ~inside
    assert counts == counts_old
    assert np.array_equal(keep, keep_old)


def test_many_exclusions_are_counted_exactly():
    n = 1_000_000
    t = np.arange(n) * 0.1  # 10 Hz
    intervals = [(10.0 * i, 10.0 * i + 4.95) for i in range(MAX_EXCLUDED)]  # 50 samples each
    run = Run("r", t, np.full(n, 10.0) + 0.01 * np.sin(t), np.full(n, 10.0), excluded=tuple(intervals))
    res = analyze_trial([run], Settings(Norms(0.1, 0.08), diagnostics=False))
    pre = res.runs[0].preprocessing
    assert pre.n_excluded == 50 * MAX_EXCLUDED and pre.n_used == n - 50 * MAX_EXCLUDED
    # One by one this took ~30 s (n·k = 1e10 comparisons): tests/benchmarks/bench_exclusions.py
    # times exclusion_mask against that loop.


# --- random mutations of the demo project ----------------------------------------------------------

TRIED = {"examples": 0, "exit0": 0, "exit2": 0}

SPECIAL = st.sampled_from(
    [
        True,
        False,
        None,
        0,
        -1,
        1,
        2,
        10**20,
        10**400,
        -(10**400),
        1e300,
        -1e300,
        5e-324,
        1e-7,
        1e6,
        0.999999999,
        0.9999999999999999,
        85.0,
        90.0,
        91.0,
        "NaN",
        "nan",
        "inf",
        "-inf",
        "Infinity",
        "1e400",
        "abc",
        "",
        "true",
        "false",
        "0.997",
        "AE",
        "slower",
        "normal",
        "uniform",
        "C",
        "deg",
        "poly1",
        "run1.csv",
        "X" * 20_000,
        DEEP,
        HUGE_INT,
        NAN_LIT,
        [],
        {},
        [1, 2],
        [[0, 1]],
        [[[[[[[[[[[]]]]]]]]]]],
    ]
)
JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda children: (
        st.lists(children, max_size=3) | st.dictionaries(st.text(max_size=6), children, max_size=3)
    ),
    max_leaves=6,
)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node[:3]):
            out += _paths(v, (*prefix, i))
    return out


def _get(d: Any, path: tuple) -> Any:
    for k in path:
        d = d[k]
    return d


@st.composite
def mutations(draw, base):
    d = copy.deepcopy(base)
    names = set()  # words a message may name for this mutation
    for _ in range(draw(st.integers(1, 2))):
        paths = [p for p in _paths(d) if p]
        path = draw(st.sampled_from(paths))
        parent = _get(d, path[:-1])
        action = draw(st.sampled_from(["replace", "replace", "special", "delete", "add"]))
        names.update(str(k) for k in path if isinstance(k, str))
        if isinstance(path[-1], int) or (len(path) > 1 and path[0] in ("runs", "sources", "sensors")):
            names.update({"runs", "run1", "run2", "run3", "input file", "SHA-256"})
        if action == "replace":
            parent[path[-1]] = draw(JSON)
        elif action == "special":
            parent[path[-1]] = draw(SPECIAL)
        elif action == "delete":
            del parent[path[-1]]
        else:
            target = _get(d, path) if isinstance(_get(d, path), dict) else parent
            if isinstance(target, dict):
                key = draw(st.text(min_size=1, max_size=8))
                target[key] = draw(JSON | SPECIAL)
                names.add(key[:37])
            else:
                target.append(draw(JSON | SPECIAL))
    return d, names


@pytest.fixture(scope="module")
def mutation_folder(demo):
    return demo


MUTATION_CHECKS = [HealthCheck.too_slow, HealthCheck.data_too_large]


@settings(max_examples=25, deadline=None, suppress_health_check=MUTATION_CHECKS)
@given(data=st.data())
def test_random_mutations_give_a_clear_error_or_a_valid_result(mutation_folder, demo_dict, data):
    check_mutation(mutation_folder, demo_dict, data)


@pytest.mark.slow  # 150 analyses of the demo project: `uv run pytest -m slow`
@settings(max_examples=150, deadline=None, suppress_health_check=MUTATION_CHECKS)
@given(data=st.data())
def test_many_random_mutations_give_a_clear_error_or_a_valid_result(mutation_folder, demo_dict, data):
    check_mutation(mutation_folder, demo_dict, data)


def check_mutation(mutation_folder: Path, demo_dict: dict[str, Any], data: Any) -> None:
    """A randomly mutated demo project: exit 2 naming the field, or exit 0 with exactly its settings."""
    d, names = data.draw(mutations(demo_dict))
    path = mutation_folder / "mutated.hgtrial"
    path.write_text(dump(d))
    TRIED["examples"] += 1
    code, out, err = run_cli(["analyze", str(path), "--json", "-"])  # a traceback fails the test
    assert "Traceback" not in err
    if code == 2:
        TRIED["exit2"] += 1
        assert out == "" and err.startswith("heading-gui: error: ") and err.count("\n") == 1, err
        assert str(path) in err, err
        words = names | {"format_version", "nested too deeply", "JSON"}
        # A name is shown as is, or escaped (unknown keys are shown as repr() shows them).
        assert any(one_line(n) in err or repr(n)[1:-1] in err for n in words), (names, err)
        return
    assert code == 0, (code, err)
    TRIED["exit0"] += 1
    res = json.loads(out)
    assert res["worst"]["verdict"] in ("good", "undecided", "bad")
    # Nothing was read as something else: every setting in force is the project's, type included.
    s = d["settings"]
    got = res["settings"]
    for key, value in s.items():
        if key == "effective_norms":
            continue
        if key == "norms":
            # in their own unit in the file (norms.unit, else the settings' units), in units in force
            stored = value.get("unit") or s.get("units", "deg")  # a null unit is no unit
            for nk, nv in value.items():
                if nk == "unit":
                    assert got["norms"]["unit"] == got["units"]
                    continue
                if nv is not None and stored != got["units"]:
                    nv = convert_norm(nv, stored, got["units"])
                assert got["norms"][nk] == nv and isinstance(nv, bool) is False
            continue
        assert got[key] == (value.upper() if key == "variant" else value), key
        assert isinstance(got[key], bool) == isinstance(value, bool), key


def test_zz_report_the_number_of_mutations_tried(capsys):
    """Prints how many random projects were tried (read with pytest -s); runs after the test above."""
    if TRIED["examples"]:
        with capsys.disabled():
            n, bad, ok = TRIED["examples"], TRIED["exit2"], TRIED["exit0"]
            print(f"\nproject mutations tried: {n} (exit 2: {bad}, exit 0: {ok})")


def test_window_fields_have_the_project_limits(qtbot, demo):
    """The metadata and protocol dialogs cannot produce a text the project file would refuse."""
    from heading_gui.report.protocol import ProtocolInfo
    from heading_gui.ui import dialogs

    dlg = dialogs.MetadataDialog(dialogs.TrialMeta())
    qtbot.addWidget(dlg)
    dlg.edits["title"].setText("T" * (MAX_LINE_CHARS + 50))
    dlg.edits["remarks"].setPlainText("r" * (MAX_REMARKS_CHARS + 50))
    meta = dlg.meta()
    assert meta.title == "T" * MAX_LINE_CHARS and meta.remarks == "r" * MAX_REMARKS_CHARS
    for name, edit in dlg.edits.items():
        if name not in ("remarks",):
            assert edit.maxLength() == MAX_LINE_CHARS, name
    pdlg = dialogs.ProtocolDialog(None, ProtocolInfo())
    qtbot.addWidget(pdlg)
    pdlg.edits["operator"].setText("o" * 500)
    pdlg.edits["remarks"].setPlainText("x" * 20_000)
    info = pdlg.info()
    assert len(info.operator) == MAX_LINE_CHARS and len(info.remarks) == MAX_REMARKS_CHARS
    imp = dialogs.ImportDialog([demo / "run1.csv"])
    qtbot.addWidget(imp)
    qtbot.waitUntil(lambda: imp.preview_ready, timeout=60_000)  # its preview worker must end first
    assert imp.name_edit.maxLength() == MAX_LINE_CHARS
    assert imp.ts_combo.lineEdit().maxLength() == MAX_LINE_CHARS
