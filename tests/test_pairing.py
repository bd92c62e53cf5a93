"""Pairing (issue 22, items 1 and 3): what interpolating one sensor onto the other's epochs may do
to D̃x, the conservative figures that include it, nearest pairing, and no verdict from too few
samples. Every expected value is computed here from the samples written, not by the app's code."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pypdf
import pytest

from heading_gui.analysis import Norms, Run, Settings, analyze_run, analyze_trial
from heading_gui.analysis.method import MIN_VERDICT_SAMPLES
from heading_gui.analysis.run import Pairing
from heading_gui.cli import main
from heading_gui.io.pairing import load_run

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
NORMS = Norms(0.10, 0.08)


def wrap(d: np.ndarray) -> np.ndarray:
    return (d + 180.0) % 360.0 - 180.0


def write_channel(path: Path, column: str, t: np.ndarray, h: np.ndarray) -> Path:
    lines = [f"time,{column}"] + [f"{a:.4f},{b % 360:.6f}" for a, b in zip(t, h, strict=True)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def two_files(tmp_path: Path, t_ts, ts, t_rs, rs) -> list[Path]:
    """The TS ("gyro") and the RS ("ref") in a file each, as two loggers write them."""
    return [
        write_channel(tmp_path / "ts.csv", "gyro", t_ts, ts),
        write_channel(tmp_path / "rs.csv", "ref", t_rs, rs),
    ]


def load_two(tmp_path: Path, t_ts, ts, t_rs, rs):
    return load_run(two_files(tmp_path, t_ts, ts, t_rs, rs), ts="gyro", rs="ref")


def truth_slow(t: np.ndarray) -> np.ndarray:
    return 100.0 + 5.0 * np.sin(2 * np.pi * t / 600.0)  # a slow swing, ≤ 0.05°/s


def truth_turning(t: np.ndarray) -> np.ndarray:
    return 100.0 + 1.0 * t  # a steady 1°/s turn


def tried_case(tmp_path: Path, truth, seed: int = 7, n: int = 6000):
    """The issue's case: TS and RS at 10 Hz in two files, the RS stamped 0.05 s later, white errors
    of 0.10° and 0.08°. Returns the files and the samples as written (rounded as in the files)."""
    rng = np.random.default_rng(seed)
    t_ts = np.round(np.arange(n) * 0.1, 4)
    t_rs = np.round(t_ts + 0.05, 4)
    ts = np.round(truth(t_ts) + rng.normal(0, 0.10, n), 6) % 360
    rs = np.round(truth(t_rs) + rng.normal(0, 0.08, n), 6) % 360
    return (*two_files(tmp_path, t_ts, ts, t_rs, rs), (t_ts, ts, t_rs, rs))


def own_interpolation(t_new, t, h):
    """RS onto the TS epochs by hand: unwrap, np.interp, and each epoch's fraction f and g."""
    u = np.unwrap(np.radians(h))
    val = np.degrees(np.interp(t_new, t, u))
    hi = np.clip(np.searchsorted(t, t_new, side="right"), 1, t.size - 1)
    f = (t_new - t[hi - 1]) / (t[hi] - t[hi - 1])
    inside = (t_new >= t[0]) & (t_new <= t[-1])
    g = (1 - f) ** 2 + f**2
    near = np.minimum(t_new - t[hi - 1], t[hi] - t_new) <= 1e-3
    g[near] = 1.0
    return val, g, inside


@pytest.mark.parametrize("truth", [truth_slow, truth_turning], ids=["slow", "turning"])
def test_the_tried_case_states_what_interpolation_may_remove(tmp_path: Path, truth) -> None:
    f_ts, f_rs, (t_ts, ts, t_rs, rs) = tried_case(tmp_path, truth)
    loaded = load_run([f_ts, f_rs], ts="gyro", rs="ref")
    result = analyze_trial([loaded.run], Settings(NORMS)).runs[0]

    # The paper's D̃x stays as defined, on the pairs: our own interpolation gives the same pairs.
    val, g, inside = own_interpolation(t_ts, t_rs, rs)
    x = wrap(ts[inside] - val[inside])
    assert result.n == x.size
    assert result.variance == pytest.approx(np.var(x, ddof=1), rel=1e-9)
    # Every fraction is ½: ḡ = 0.5, and interpolation may remove (1 − ḡ)·σ_ref,max² = 0.0032°².
    effect = result.pairing
    assert effect.method == "interpolate" and (effect.epochs, effect.other) == ("ts", "rs")
    assert effect.white_variance_factor == pytest.approx(np.mean(g[inside]), rel=1e-9)
    assert effect.max_removed_deg2 == pytest.approx(0.0032, rel=0.05)
    assert effect.mean_offset_s == pytest.approx(0.05, rel=1e-6)
    # D̃x ≈ 0.0132 (the true D_x is 0.0164): 0.0032 is far above 2 % of it, so the run warns.
    assert any("interpolated the RS onto the TS's epochs" in w for w in result.warnings)
    # The conservative figures include it: σ_TS's upper bound covers the true 0.1°, and the GOOD
    # verdict is no longer a "< 0.01 %" risk.
    assert result.variance_conservative == pytest.approx(result.variance + effect.max_removed, rel=1e-12)
    assert result.risk.sigma_ts_upper >= 0.098
    if result.verdict.value == "good":
        assert result.risk.verdict_risk > 0.01

    d = result.to_dict()
    pairing = d["alignment"]["pairing"]
    assert {"method", "epochs", "mean_offset_s", "white_variance_factor", "max_removed_deg2"} <= set(pairing)
    assert pairing["max_removed_deg2"] == pytest.approx(effect.max_removed_deg2, rel=1e-12)
    json.dumps(d, allow_nan=False)


def test_the_bound_is_what_the_paper_alone_would_hide(tmp_path: Path) -> None:
    """The same case without the bound (a Run given as pairs, no pairing recorded) gives the lower,
    optimistic σ_TS upper bound that the issue found: the bound is what moves it."""
    f_ts, f_rs, _ = tried_case(tmp_path, truth_slow)
    run = load_run([f_ts, f_rs], ts="gyro", rs="ref").run
    bare = Run(run.name, run.t, run.ts, run.rs)
    s = Settings(NORMS)
    with_bound, without = (analyze_trial([r], s).runs[0] for r in (run, bare))
    assert with_bound.variance == without.variance
    assert with_bound.paper_verdict == without.paper_verdict  # the paper's verdict is unchanged
    assert without.pairing is None and without.risk.sigma_ts_upper < 0.098
    assert with_bound.risk.sigma_ts_upper > without.risk.sigma_ts_upper


def test_equal_epochs_pair_as_they_are_with_exactly_todays_numbers(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    t = np.arange(3000) * 0.5
    ts = np.round(truth_slow(t) + rng.normal(0, 0.1, t.size), 6)
    rs = np.round(truth_slow(t) + rng.normal(0, 0.08, t.size), 6)
    p = tmp_path / "both.csv"
    p.write_text(
        "time,gyro,ref\n" + "".join(f"{a:.1f},{b:.6f},{c:.6f}\n" for a, b, c in zip(t, ts, rs, strict=True))
    )
    run = load_run([p]).run
    assert run.pairing is not None and run.pairing.method == "identical"
    s = Settings(NORMS)
    got = analyze_trial([run], s).runs[0]
    plain = analyze_trial([Run(run.name, run.t, run.ts, run.rs)], s).runs[0]
    assert got.pairing.max_removed_deg2 == 0.0 and got.pairing.white_variance_factor == 1.0
    for key in ("variance", "mean", "sigma_ts", "verdict", "paper_verdict", "criterion5", "criterion6"):
        assert getattr(got, key) == getattr(plain, key), key
    assert got.risk.to_dict() == plain.risk.to_dict()
    assert got.variance == pytest.approx(np.var(wrap(ts - rs), ddof=1), rel=1e-12)


def test_epochs_within_a_millisecond_take_the_rs_samples_as_they_are(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    t = np.round(np.arange(2000) * 0.2, 4)
    ts = np.round(truth_slow(t) + rng.normal(0, 0.1, t.size), 6)
    t_rs = t + 0.0005  # the same epochs, stamped half a millisecond apart
    rs = np.round(truth_slow(t_rs) + rng.normal(0, 0.08, t.size), 6)
    loaded = load_two(tmp_path, t, ts, t_rs, rs)
    run = loaded.run
    # The first TS epoch lies before the RS's first sample by 0.5 ms: it too is a coincidence.
    assert run.t.size == t.size
    assert np.array_equal(np.round(run.rs % 360, 6), rs % 360)
    result = analyze_trial([run], Settings(NORMS)).runs[0]
    assert result.pairing.white_variance_factor == 1.0 and result.pairing.max_removed_deg2 == 0.0
    assert not any("interpolated" in w for w in result.warnings)


def test_a_slower_rs_keeps_its_epochs_and_the_ts_bound_uses_the_pairs(tmp_path: Path) -> None:
    """RS at 5 Hz, TS at 10 Hz: the slower RS's epochs are kept and the TS interpolated; its
    white-noise bound is (1 − ḡ)/ḡ·(D̃x − σ_ref,min²), σ_ref,min = M·σ_ref,max here."""
    rng = np.random.default_rng(11)
    t_ts = np.round(np.arange(6000) * 0.1, 4)
    t_rs = np.round(np.arange(2990) * 0.2 + 0.05, 4)
    ts = np.round(truth_slow(t_ts) + rng.normal(0, 0.1, t_ts.size), 6)
    rs = np.round(truth_slow(t_rs) + rng.normal(0, 0.08, t_rs.size), 6)
    loaded = load_two(tmp_path, t_ts, ts, t_rs, rs)
    s = Settings(NORMS, m=0.75)
    result = analyze_trial([loaded.run], s).runs[0]
    val, g, inside = own_interpolation(t_rs, t_ts, ts)
    x = wrap(val[inside] - rs[inside])
    assert result.variance == pytest.approx(np.var(x, ddof=1), rel=1e-9)
    g_bar = float(np.mean(g[inside]))
    assert g_bar == pytest.approx(0.5, rel=1e-6)
    expected = (1 - g_bar) / g_bar * max(np.var(x, ddof=1) - (0.75 * 0.08) ** 2, 0.0)
    effect = result.pairing
    assert (effect.epochs, effect.other) == ("rs", "ts")
    assert effect.max_removed_deg2 == pytest.approx(expected, rel=1e-8)


def test_trimmed_runs_average_g_over_the_samples_used(tmp_path: Path) -> None:
    rng = np.random.default_rng(13)
    t_ts = np.round(np.arange(4000) * 0.1, 4)
    t_rs = np.round(np.sort(np.arange(4000) * 0.1 + rng.uniform(0.0, 0.09, 4000)), 4)
    ts = np.round(truth_slow(t_ts) + rng.normal(0, 0.1, t_ts.size), 6)
    rs = np.round(truth_slow(t_rs) + rng.normal(0, 0.08, t_rs.size), 6)
    loaded = load_two(tmp_path, t_ts, ts, t_rs, rs)
    s = Settings(NORMS, trim_start=100.0)
    result = analyze_trial([loaded.run], s).runs[0]
    _, g, inside = own_interpolation(t_ts, t_rs, rs)
    used = inside & (t_ts >= t_ts[inside][0] + 100.0)
    assert result.n == int(used.sum())
    assert result.pairing.white_variance_factor == pytest.approx(np.mean(g[used]), rel=1e-9)
    whole = analyze_trial([loaded.run], Settings(NORMS)).runs[0]
    assert whole.pairing.white_variance_factor == pytest.approx(np.mean(g[inside]), rel=1e-9)
    assert whole.pairing.white_variance_factor != result.pairing.white_variance_factor


def jittered(tmp_path: Path, truth, seed: int = 17):
    """Both sensors log common 1 Hz epochs, each stamp jittered by up to ±0.1 s."""
    rng = np.random.default_rng(seed)
    epochs = np.arange(1200, dtype=float)
    t_ts = np.round(epochs + rng.uniform(-0.1, 0.1, epochs.size), 4)
    t_rs = np.round(epochs + rng.uniform(-0.1, 0.1, epochs.size), 4)
    ts = np.round(truth(epochs) + rng.normal(0, 0.1, epochs.size), 6)  # the value of the common epoch
    rs = np.round(truth(epochs) + rng.normal(0, 0.08, epochs.size), 6)
    return two_files(tmp_path, t_ts, ts, t_rs, rs), (t_ts, ts, t_rs, rs)


def test_nearest_pairing_takes_the_samples_as_they_are(tmp_path: Path) -> None:
    files, (t_ts, ts, t_rs, rs) = jittered(tmp_path, truth_slow)
    run = load_run(files, ts="gyro", rs="ref", pairing="nearest").run
    # Each TS epoch takes the RS sample of the same common epoch (the nearest, within half a period).
    assert run.t.size == t_ts.size
    assert np.array_equal(np.round(run.rs % 360, 6), rs % 360)
    assert np.array_equal(np.round(run.ts % 360, 6), ts % 360)
    result = analyze_trial([run], Settings(NORMS)).runs[0]
    assert result.variance == pytest.approx(np.var(wrap(ts - rs), ddof=1), rel=1e-9)
    e = result.pairing
    assert e.method == "nearest" and e.white_variance_factor == 1.0 and e.max_removed_deg2 == 0.0
    assert e.mean_offset_s == pytest.approx(np.mean(np.abs(t_ts - t_rs)), rel=1e-6)
    assert not any("moved" in w for w in result.warnings)  # the slow swing moves < σ_max/3
    # Interpolating the same jittered logs halves the RS's white noise where a stamp falls midway.
    interp = analyze_trial([load_run(files, ts="gyro", rs="ref").run], Settings(NORMS)).runs[0]
    assert interp.pairing.white_variance_factor < 0.9


def test_nearest_pairing_warns_when_the_heading_moves_within_the_offsets(tmp_path: Path) -> None:
    files, (t_ts, _, t_rs, _) = jittered(tmp_path, truth_turning)
    result = analyze_trial([load_run(files, ts="gyro", rs="ref", pairing="nearest").run], Settings(NORMS))
    run = result.runs[0]
    # By hand: at 1°/s the heading moves |Δt|·1° between the two stamps; RMS over the pairs.
    motion = np.abs(t_ts - t_rs) * 1.0
    assert run.pairing.motion_rms == pytest.approx(math.sqrt(np.mean(motion**2)), rel=0.02)
    assert run.pairing.motion_above == pytest.approx(int(np.count_nonzero(motion > 0.1 / 3)), abs=3)
    assert any("moved" in w and "σ_max/3" in w for w in run.warnings)


def test_nearest_on_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    files, _ = jittered(tmp_path, truth_slow)
    out = tmp_path / "r.json"
    args = ["analyze", "--run", *map(str, files), "--ts", "gyro", "--rs", "ref", "--sigma-max", "0.1"]
    assert main([*args, "--sigma-ref-max", "0.08", "--pairing", "nearest", "--json", str(out)]) == 0
    run = json.loads(out.read_text())["runs"][0]
    assert run["alignment"]["pairing"]["method"] == "nearest"
    assert main([*args, "--sigma-ref-max", "0.08", "--pairing", "closest"]) == 2
    assert "closest" in capsys.readouterr().err


# --- too few samples --------------------------------------------------------------------------------


def small_csv(tmp_path: Path, n: int) -> Path:
    rng = np.random.default_rng(n)
    t = np.arange(n, dtype=float)
    rs = 100.0 + 0.1 * t
    ts = rs + rng.normal(0, 0.05, n)
    p = tmp_path / f"n{n}.csv"
    p.write_text(
        "time,gyro,ref\n" + "".join(f"{a:.1f},{b:.6f},{c:.6f}\n" for a, b, c in zip(t, ts, rs, strict=True))
    )
    return p


def test_a_ten_sample_run_is_undecided_and_its_risk_is_not_available(tmp_path: Path) -> None:
    csv = small_csv(tmp_path, 10)
    out, table = tmp_path / "r.json", tmp_path / "t.csv"
    code = main(
        [
            "analyze",
            str(csv),
            "--sigma-max",
            "0.1",
            "--sigma-ref-max",
            "0.08",
            "--json",
            str(out),
            "--table",
            str(table),
        ]
    )
    assert code == 0
    run = json.loads(out.read_text())["runs"][0]
    assert run["n"] == 10 and run["verdict"] == "undecided"
    assert run["paper_verdict"] == "good"  # the formal result of (5)/(6): D̃x ≈ 0.0025 < 0.0164
    assert "too few samples for a verdict (n = 10" in run["reason"]
    risk = run["risk"]
    assert risk["reason"].startswith("too few samples for a verdict (n = 10")
    assert all(risk[k] is None for k in ("sigma_ts_upper", "verdict_risk", "p_above_good_limit", "nu_eff"))
    text = table.read_text(encoding="utf-8")
    row = next(line for line in text.splitlines() if line.startswith(f'"{csv.stem}"'))
    assert row.split(",")[12] == '"undecided"' and row.endswith(',"","","","",""')  # no risk figure
    assert '# risk_unavailable,"too few samples for a verdict (n = 10' in text and "< 0.01" not in text


def test_the_boundary_is_thirty_samples(tmp_path: Path) -> None:
    s = Settings(NORMS)
    for n, expected in ((MIN_VERDICT_SAMPLES - 1, "undecided"), (MIN_VERDICT_SAMPLES, "good")):
        t = np.arange(n, dtype=float)
        # white, D̃x ≈ 0.0004: GOOD by the paper, and with 30 samples (an alternating ±0.02 has
        # ρ_k = (−1)^k, a ν̂ of 2.5 too small for a calibrated risk: not available for that reason)
        x = np.random.default_rng(n).normal(0.0, 0.02, n)
        r = analyze_trial([Run(f"n{n}", t, 100 + x, np.full(n, 100.0))], s).runs[0]
        assert r.paper_verdict.value == "good" and r.verdict.value == expected, n
        assert (r.risk is None) == (expected == "undecided")


@pytest.mark.skipif(not (REAL / "rst39.log").exists(), reason="the real logs are not here")
def test_rst39_pairs_too_few_samples_for_a_verdict(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.json"
    code = main(
        [
            "analyze",
            str(REAL / "rst39.log"),
            "--sigma-max",
            "0.1",
            "--sigma-ref-max",
            "0.08",
            "--json",
            str(out),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "σ_TS ≤ 0°" not in printed and "< 0.01 %" not in printed
    for run in json.loads(out.read_text())["runs"]:
        assert run["n"] < MIN_VERDICT_SAMPLES and run["verdict"] == "undecided"
        assert run["risk"]["sigma_ts_upper"] is None and "too few samples" in run["risk"]["reason"]


def test_the_protocol_says_too_few_and_shows_the_pairing(qapp, tmp_path: Path) -> None:
    from heading_gui.report.protocol import ProtocolInfo, write_protocol_pdf

    trial = analyze_trial([load_run([small_csv(tmp_path, 12)]).run], Settings(NORMS))
    pdf = write_protocol_pdf(
        tmp_path / "p.pdf", trial, None, ProtocolInfo(protocol_number="HG-22", operator="T")
    )
    text = re.sub(r"\s+", " ", " ".join(p.extract_text() for p in pypdf.PdfReader(pdf).pages))
    assert "too few samples for a verdict (n = 12" in text
    assert "is not available" in text and "< 0.01 %" not in text
    assert "Pairing" in text and "share their time stamps" in text


# --- a run's warnings carry what happened to its data (item 4) -------------------------------------


def lossy_csv(tmp_path: Path) -> tuple[Path, np.ndarray]:
    """600 rows at 2 Hz; row 100 (t = 50 s, file line 102) has a heading of 400°, and t in
    (150, 160) s is missing: a gap of 10 s in each sensor, in the window [100, 200) s only."""
    rng = np.random.default_rng(1)
    t = np.arange(600) * 0.5
    keep = ~((t > 150) & (t < 160))
    lines = ["time,gyro,ref"]
    for i, a in enumerate(t):
        if not keep[i]:
            continue
        ts = 400.0 if i == 100 else 100 + rng.normal(0, 0.05)
        lines.append(f"{a:.1f},{ts:.5f},{100 + rng.normal(0, 0.04):.5f}")
    p = tmp_path / "lossy.csv"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p, t[keep]


def test_a_dropped_row_is_in_the_runs_warnings_and_the_trials(tmp_path: Path) -> None:
    p, t = lossy_csv(tmp_path)
    out = tmp_path / "r.json"
    assert main(["analyze", str(p), "--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    run = d["runs"][0]
    assert run["n"] == t.size - 1  # the 400° row is the one dropped
    dropped = [w for w in run["warnings"] if "1 row dropped" in w and "line 102" in w]
    assert len(dropped) == 1
    assert any(w == f"run lossy: {dropped[0]}" for w in d["warnings"])
    gap = [w for w in run["warnings"] if "in the data" in w]
    assert gap == ["2 gaps in the data (longest 10.0 s)"]  # one in each sensor


def test_a_windows_warnings_hold_its_own_gaps_and_the_records_losses(tmp_path: Path) -> None:
    p, _ = lossy_csv(tmp_path)
    out = tmp_path / "r.json"
    args = ["analyze", str(p), "--ts", "gyro", "--rs", "ref", "--windows", "0-100,100-200,200-300"]
    assert main([*args, "--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--json", str(out)]) == 0
    runs = json.loads(out.read_text())["runs"]
    assert len(runs) == 3
    for i, run in enumerate(runs):
        gaps = [w for w in run["warnings"] if "within this run's window" in w]
        assert gaps == (["2 gaps within this run's window (longest 10.0 s)"] if i == 1 else [])
        # a dropped line is counted per file, not placed in time: every window says so, as such
        assert any(
            w.startswith("in the whole record of this run's files:") and "line 102" in w
            for w in run["warnings"]
        )


@pytest.mark.slow  # a long simulation of the bound's coverage
def test_the_sigma_ts_bound_with_the_pairing_cost_covers_at_its_level() -> None:
    """Calibration by simulation: a TS exactly at σ_max = 0.1° against an RS at σ_ref,max = 0.08°
    interpolated midway (g = ½). With max_removed added, the one-sided σ_TS bound at P = 0.9 covers
    the true 0.1° in about 90 % of runs (within 3 SE, both sides: neither optimistic nor a bound that
    always covers); on the same pairs without the pairing's record it almost never does."""
    s = Settings(NORMS, p=0.9, diagnostics=False)
    n, replicas = 1000, 100
    covered = bare = 0
    for i in range(replicas):
        rng = np.random.default_rng(1000 + i)
        t = np.arange(n) * 0.1
        ts = 100 + rng.normal(0, 0.1, n)
        raw = 100 + rng.normal(0, 0.08, n + 1)
        rs = 0.5 * (raw[:-1] + raw[1:])  # the RS read midway between two of its samples
        pairing = Pairing("interpolate", "ts", "rs", g=np.full(n, 0.5), offset=np.full(n, 0.05))
        covered += analyze_run(Run("r", t, ts, rs, pairing=pairing), s).risk.sigma_ts_upper >= 0.1
        bare += analyze_run(Run("r", t, ts, rs), s).risk.sigma_ts_upper >= 0.1
    se = math.sqrt(0.9 * 0.1 / replicas)
    assert abs(covered / replicas - 0.9) <= 3 * se, covered
    assert bare / replicas < 0.2, bare
