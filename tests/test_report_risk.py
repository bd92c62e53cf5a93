"""The protocol's decision rule and risk (issue 11, items 3 and 6).

The demo trial's protocol is written with the paper's rule, with the risk-guarded rule and with the
risk switched off; the text is extracted with pypdf. Every number of a run's "decision rule and
risk" section must parse back to the result object, and the χ² ones must also equal the formulas
of the issue evaluated here with scipy.stats.chi2 on the reported ν_eff. The operating
characteristic's plot is checked on the curves it draws and on the pixels it paints.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np
import pypdf
import pytest
from scipy.stats import chi2

from heading_gui.analysis import analyze_trial
from heading_gui.analysis.method import fmt
from heading_gui.analysis.results import Verdict
from heading_gui.analysis.risk import risk_sentence, trial_risk_sentence
from heading_gui.analysis.settings import Settings
from heading_gui.analysis.simulate import DEMO_SETTINGS, RunSpec, simulate_run
from heading_gui.io.project import load_project
from heading_gui.report.content import DIGITS
from heading_gui.report.plots import COLORS, PlotRenderer, oc_plot_data
from heading_gui.report.protocol import ProtocolInfo, write_protocol_pdf
from heading_gui.resources import demo_dir

INFO = ProtocolInfo(protocol_number="HG-RISK-1", operator="A. Tester")
NUMBER = r"([-\u2212]?[0-9.]+(?:e[-+\u2212]?[0-9]+)?)"


def squash(text: str) -> str:
    """Single spaces; the control character pypdf reads for D̃x's combining tilde dropped ("Dx")."""
    return re.sub(r"\s+", " ", re.sub(r"[\x00-\x08\x0b\x0c\x0e-\x1f]", "", text))


def page_texts(pdf: Path) -> list[str]:
    return [squash(p.extract_text()) for p in pypdf.PdfReader(pdf).pages]


def count(n: int) -> str:
    """A count as printed (digits grouped by thousands), read back through squash()."""
    return f"{n:,}".replace(",", " ")


def printed(text: str, value: float, digits: int = DIGITS) -> bool:
    """The printed number is the value at the protocol's precision (half a unit of its last digit)."""
    parsed = float(text.replace("\u2212", "-"))
    if value == 0 or parsed == 0:
        return abs(parsed - value) <= 1e-300
    half = 0.5 * 10 ** (math.floor(math.log10(abs(value))) - digits + 1)
    return abs(parsed - value) <= half * (1 + 1e-9)


def grab(pattern: str, text: str) -> tuple[str, ...]:
    m = re.search(pattern, text)
    assert m, f"not found: {pattern!r}"
    return m.groups()


def risk_text(texts: list[str], name: str) -> str:
    """A run's decision rule and risk section, up to the next section."""
    text = " ".join(texts)
    start = text.index(f"{run_head(name)}: decision rule and risk")
    ends = [m.start() for m in re.finditer(r"3\.\d+ (Run )?\S+ — |4 Assumption checks", text[start:])]
    return text[start : start + ends[0]] if ends else text[start:]


def run_head(name: str) -> str:
    """A run at the head of a line: "Run 2", but "run3" (never "Run run3")."""
    return name if name.lower().startswith("run") else f"Run {name}"


def run_ref(name: str) -> str:
    """A run in a sentence: "run 2", but "run3" (never "run run3")."""
    return name if name.lower().startswith("run") else f"run {name}"


def trial_text(texts: list[str]) -> str:
    text = " ".join(texts)
    return text[text.index("7 Results over the trial (worst case)") :]


def independent(run: Any, settings: Settings) -> dict[str, float]:
    """The issue's χ² formulas on the reported ν_eff, with scipy.stats (the code uses scipy.special)."""
    e = settings.effective()
    # every χ² figure takes D̃x/b, b = E[D̃x]/D_x as reported (issue 24, item 1)
    nu, d, p = run.risk.nu_eff, run.variance / run.risk.bias_factor, settings.p
    n = settings.norms
    srb = n.sigma_ref if n.sigma_ref is not None else settings.m * n.sigma_ref_max
    good = e.sigma_max**2 + settings.m**2 * e.sigma_ref_max**2
    bad = e.sigma_max**2 + e.sigma_ref_max**2
    return {
        "lo": nu * d / chi2.ppf((1 + p) / 2, nu),
        "hi": nu * d / chi2.ppf((1 - p) / 2, nu),
        # the bound's σ_ref: the known one, else M·σ_ref,max (the smallest the norm allows)
        "upper": math.sqrt(max(nu * d / chi2.ppf(1 - p, nu) - srb**2, 0.0)),
        "above": float(chi2.cdf(nu * d / good, nu)),
        "below": float(chi2.sf(nu * d / bad, nu)),
        "good": good,
        "bad": bad,
    }


def close(a: float, b: float, rel: float = 1e-9) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b)) or abs(a - b) < 1e-300


def check_risk_numbers(text: str, run: Any, settings: Settings, table: bool = True) -> None:
    """The section's numbers against the result and against the independent formulas; table: the
    criterion (6) numbers are a table row (a run's section), else one line (section 7)."""
    r, ref = run.risk, independent(run, settings)
    u, u2 = "°", "°²"
    (nu,) = grab(r"Degrees of freedom νeff of Dx ([0-9][0-9 .]*?) \(ν", text)
    # ν_eff has one format everywhere (issue 24): 3 significant digits, whole and grouped from 1000
    whole = float(nu.replace(" ", ""))
    assert printed(nu.replace(" ", ""), r.nu_eff, 3) if r.nu_eff < 1000 else whole == round(r.nu_eff)
    lo, hi = grab(
        rf"Confidence interval of Dx \[{NUMBER}{u2}, {NUMBER}{u2}\] at P = 0\.997 \(two-sided", text
    )
    (upper,) = grab(rf"Upper bound of σTS {NUMBER}{u} at P = 0\.997 \(one-sided", text)
    good, above = grab(rf"P\(Dx > GOOD limit {NUMBER}{u2}\) {NUMBER} \(", text)
    bad, below = grab(rf"P\(Dx ≤ BAD limit {NUMBER}{u2}\) {NUMBER} \(", text)
    for shown, ours, theirs in (
        (lo, r.variance_ci[0], ref["lo"]),
        (hi, r.variance_ci[1], ref["hi"]),
        (upper, r.sigma_ts_upper, ref["upper"]),
        (above, r.p_above_good_limit, ref["above"]),
        (below, r.p_below_bad_limit, ref["below"]),
        (good, r.limit_good, ref["good"]),
        (bad, r.limit_bad, ref["bad"]),
    ):
        assert close(ours, theirs), (shown, ours, theirs)
        assert printed(shown, ours), (shown, ours)
    (label, risk) = grab(r"Verdict risk \((GOOD|UNDECIDED|BAD)\) (\S+?):? ", text)
    assert label == run.verdict.label
    if run.verdict is Verdict.GOOD:
        assert printed(risk, ref["above"]) and "consumer's specific risk" in text
    elif run.verdict is Verdict.BAD:
        assert printed(risk, ref["below"]) and "producer's specific risk" in text
    else:
        assert "Verdict risk (UNDECIDED) none (UNDECIDED claims neither conformity nor nonconformity)" in text
    c = r.count6
    values = (c.n_plus_expected, c.n_plus_sd, c.n_plus_plus_expected, c.n_plus_plus_sd)
    replicas = count(r.oc.combined.replicas)
    if table:
        *row, allowed, p_exceed = grab(r"P\(n⁺⁺ > allowed\) " + " ".join([NUMBER] * 6) + r" \(", text)
        assert f"(Monte Carlo, {replicas} replicas)" in text
    else:
        allowed, p_exceed, *row = grab(
            rf"Criterion \(6\) at σmax P\(n⁺⁺ > allowed {NUMBER}\) = {NUMBER} \((?:[<>] )?\S+ %\); expected "
            rf"n⁺ = {NUMBER} \(SD {NUMBER}\), n⁺⁺ = {NUMBER} \(SD {NUMBER}\); Monte Carlo, ",
            text,
        )
        assert f"Monte Carlo, {replicas} replicas, with the run's autocorrelation" in text
    for shown, value in zip(row, values, strict=True):
        assert printed(shown, value), (shown, value)
    assert printed(allowed, float(run.criterion6.allowed))
    assert printed(p_exceed, c.p_exceed_allowed)


# -- fixtures ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def demo_runs() -> tuple[Any, list[Any]]:
    project = load_project(demo_dir() / "demo.hgtrial")
    return project, [lr.run for lr in project.load_runs()]


def protocol(tmp: Path, project: Any, runs: list[Any], settings: Settings, name: str) -> dict[str, Any]:
    trial = analyze_trial(runs, settings)
    out = write_protocol_pdf(tmp / f"{name}.pdf", trial, project, INFO)
    return {"trial": trial, "texts": page_texts(out), "pdf": out}


@pytest.fixture(scope="module")
def paper(qapp: Any, demo_runs: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    project, runs = demo_runs
    assert project.settings.decision_rule == "paper" and project.settings.risk
    return protocol(tmp_path_factory.mktemp("risk"), project, runs, project.settings, "paper")


@pytest.fixture(scope="module")
def guarded(qapp: Any, demo_runs: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    project, runs = demo_runs
    s = replace(project.settings, decision_rule="risk-guarded")
    return protocol(tmp_path_factory.mktemp("risk"), project, runs, s, "guarded")


@pytest.fixture(scope="module")
def risk_off(qapp: Any, demo_runs: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    project, runs = demo_runs
    s = replace(project.settings, risk=False)
    return protocol(tmp_path_factory.mktemp("risk"), project, runs, s, "off")


# -- numbers -----------------------------------------------------------------------------------------


def test_each_runs_risk_numbers_equal_the_result_and_the_chi2_formulas(paper: dict[str, Any]) -> None:
    trial = paper["trial"]
    for run in trial.runs:
        if run.risk is None:  # run4: ν̂ too small for a calibrated figure; the section says why
            assert run.risk_reason and "not available" in risk_text(paper["texts"], run.name)
            continue
        check_risk_numbers(risk_text(paper["texts"], run.name), run, trial.settings)


def test_worst_case_risk_in_section_7(paper: dict[str, Any]) -> None:
    trial = paper["trial"]
    w = trial.worst
    run = trial.run(w.risk_run)
    assert run.verdict is w.verdict is Verdict.BAD  # the demo: run3
    text = trial_text(paper["texts"])
    assert f"Decision rule and risk of the worst case ({run_ref(run.name)})" in text
    check_risk_numbers(text, run, trial.settings, table=False)
    # run4 has no calibrated figure (ν̂ too small, issue 24 item 2): none is claimed for it
    run4 = trial.run("run4")
    assert run4.risk is None and run4.risk_reason
    assert "run4 (GOOD, " not in text


def test_page_1_states_the_worst_case_risk_and_the_rule(paper: dict[str, Any]) -> None:
    trial, page1 = paper["trial"], paper["texts"][0]
    w = trial.worst
    sentence = trial_risk_sentence(trial)
    assert sentence == (
        "BAD verdict risk < 0.01 %, the smallest producer's risk among its BAD runs (D_x in fact within "
        "the BAD limit): run3; decision rule: the paper's."
    )
    assert w.risk_run == trial.trial_risk.riskiest_run == "run3"
    assert f"Decision risk of the trial. {sentence}" in page1
    assert "Decision rule the paper's: (5) and (6) combined per run" in page1


def test_risk_sentence_for_each_verdict(paper: dict[str, Any]) -> None:
    trial = paper["trial"]
    s = trial.settings
    run1, run2, run4 = trial.run("run1"), trial.run("run2"), trial.run("run4")
    assert risk_sentence(run4, s) == (
        f"Decision risk not available: {run4.risk_reason}; decision rule: the paper's."
    )
    # a RiskResult on its own: the verdict is told from which probability the risk is
    assert risk_sentence(run1.risk, s) == risk_sentence(run1, s)
    assert risk_sentence(run1, s).startswith("GOOD verdict risk < 0.01 % (consumer's risk")
    assert (
        risk_sentence(run2, s)
        == "No verdict risk: UNDECIDED claims neither GOOD nor BAD; decision rule: the paper's."
    )
    off = replace(s, risk=False)
    assert risk_sentence(replace(run1, risk=None), off) == (
        "Decision risk not computed (off in the settings); decision rule: the paper's."
    )
    # asked for (the risk-guarded rule needs it) but not there: never "not computed"
    guarded = replace(s, decision_rule="risk-guarded")
    assert risk_sentence(replace(run1, risk=None), guarded) == (
        "Decision risk not available; decision rule: risk-guarded."
    )
    too_few = replace(run1, risk=None, risk_reason="too few samples for a verdict (n = 12, fewer than 30)")
    assert risk_sentence(too_few, s) == (
        "Decision risk not available: too few samples for a verdict (n = 12, fewer than 30); "
        "decision rule: the paper's."
    )


def test_risk_warnings_are_in_the_risk_section_once(qapp: Any, tmp_path: Path) -> None:
    """A correlated GOOD near its limit (AR(1), ρ = 0.985 over 1500 samples, ν ≈ 23, D̃x at 0.9 × the
    GOOD limit): its risk warnings are in its risk section, once. (The demo's run4, which showed
    them before, has no calibrated figure now.)"""
    from scipy.signal import lfilter

    from heading_gui.analysis.run import Run
    from heading_gui.analysis.settings import Norms

    rng = np.random.default_rng(5)
    w = rng.standard_normal(1500)
    w[1:] *= math.sqrt(1 - 0.985**2)
    x = lfilter([1.0], [1.0, -0.985], w)
    good = 0.1**2 + 0.7**2 * 0.08**2
    x = (x - x.mean()) / x.std(ddof=1) * math.sqrt(0.9 * good)
    t = np.arange(x.size) / 10.0
    trial = analyze_trial(
        [Run("corr", t, 100.0 + x, np.full(x.size, 100.0))], Settings(Norms(0.1, 0.08), m=0.7)
    )
    run = trial.runs[0]
    assert run.verdict is Verdict.GOOD and len(run.risk.warnings) >= 2  # risk above 5 % and ν < 30
    texts = page_texts(write_protocol_pdf(tmp_path / "corr.pdf", trial, None, INFO))
    section = risk_text(texts, "corr")
    text = " ".join(texts)
    first = text[text.index("3.1 Run corr — ") : text.index("Run corr: decision rule and risk")]
    for wn in run.risk.warnings:
        plain = squash(wn.replace("D\u0303x", "Dx"))
        assert f"Warning: {plain}" in section
        assert plain not in first  # not repeated with the run's other warnings
    assert f"ν_eff = {run.risk.nu_eff:.3g} effective degrees of freedom" in section


def test_warning_when_criterion_6_tolerates_no_sample(qapp: Any, tmp_path: Path) -> None:
    """n·(1 − P) < 1: 280 samples at P = 0.997 allow 0.84 samples beyond (**)."""
    settings = Settings.from_dict({**DEMO_SETTINGS, "trim_start": 60.0})
    run = simulate_run(RunSpec("short", duration_s=200.0, rate_hz=2.0, seed=3))
    trial = analyze_trial([run], settings)
    r = trial.runs[0]
    assert r.n * (1 - settings.p) < 1
    out = write_protocol_pdf(tmp_path / "short.pdf", trial, None, INFO)
    section = risk_text(page_texts(out), "short")
    assert (
        f"Warning: n·(1 − P) = {fmt(r.n * (1 - settings.p), 3)} < 1: criterion (6) tolerates no sample"
        in section
    )
    check_risk_numbers(section, r, settings)


# -- the rule --------------------------------------------------------------------------------------


def test_paper_rule_is_stated(paper: dict[str, Any]) -> None:
    texts = paper["texts"]
    for run in paper["trial"].runs:
        if run.risk is None:  # run4: no figure, so no "risk below"
            continue
        assert (
            "Decision rule: the paper's — criteria (5) and (6) decide, a Dx in the dead zone between the "
            "limits gives UNDECIDED; the risk below is reported and does not change the verdict."
        ) in risk_text(texts, run.name)
    assert (
        "Decision rule (ISO/IEC 17025 7.8.6) the paper's, criteria (5) and (6) alone: BAD if (5) or (6) "
        "says BAD, GOOD if both say GOOD, else UNDECIDED (so is a Dx in the dead zone between the GOOD "
        "limit σmax² + M²σref,max² and the BAD limit σmax² + σref,max²); the trial takes the worst run"
    ) in trial_text(texts)


def test_risk_guarded_rule_is_stated_and_shows_what_it_did(guarded: dict[str, Any]) -> None:
    trial, texts = guarded["trial"], guarded["texts"]
    run4 = trial.run("run4")
    # no calibrated figure for run4 (ν̂ too small): nothing to keep its GOOD with under this rule
    assert run4.paper_verdict is Verdict.GOOD and run4.verdict is Verdict.UNDECIDED and run4.risk is None
    assert (
        "Decision rule risk-guarded: (5) and (6) combined per run, then a GOOD or BAD stands only if its "
        "risk is at most the acceptable risk 5 %, else UNDECIDED" in texts[0]
    )
    assert "decision rule: risk-guarded." in texts[0]
    section = risk_text(texts, "run4")
    assert "not available" in section and "too few independent stretches" in section
    run1 = trial.run("run1")
    section = risk_text(texts, "run1")
    assert (
        "Decision rule: risk-guarded — a GOOD or BAD of criteria (5) and (6) stands only if its risk"
        in section
    )
    assert "The paper's criteria say GOOD; under this rule the verdict is GOOD." in section
    check_risk_numbers(section, run1, trial.settings)
    assert "The paper's criteria say BAD; under this rule the verdict is BAD." in risk_text(texts, "run3")
    t7 = trial_text(texts)
    assert "Decision rule (ISO/IEC 17025 7.8.6) risk-guarded (GOOD or BAD only when the verdict's risk" in t7
    assert "then a GOOD stands only if P(Dx > σmax² + M²σref,max²) ≤ 5 %, the acceptable decision risk" in t7


def test_risk_off_says_so_and_still_states_the_rule(risk_off: dict[str, Any]) -> None:
    trial, texts = risk_off["trial"], risk_off["texts"]
    assert all(r.risk is None for r in trial.runs)
    assert "Decision risk not computed (off in the settings); decision rule: the paper's." in texts[0]
    assert (
        "Decision rule the paper's: (5) and (6) combined per run; worst run for the trial; decision risk "
        "not computed" in texts[0]
    )
    for run in trial.runs:
        section = risk_text(texts, run.name)
        assert "Decision rule: the paper's — criteria (5) and (6) decide" in section
        assert (
            "The decision risk of this verdict was not computed: it is switched off in the settings."
            in section
        )
    t7 = trial_text(texts)
    assert "Decision rule (ISO/IEC 17025 7.8.6) the paper's, criteria (5) and (6) alone" in t7
    assert "Decision risk not computed (switched off in the settings)" in t7
    all_text = " ".join(texts)
    assert "Operating characteristic of run" not in all_text and "νeff of Dx" not in all_text


def test_page_counts_stay_reasonable(paper: dict[str, Any], risk_off: dict[str, Any]) -> None:
    """One page more per run for its risk (the OC a half-page figure) and its Allan deviation (issue
    25: without the risk, that figure alone may start the run's second page)."""
    assert len(paper["texts"]) <= 7 + len(paper["trial"].runs)
    assert 7 <= len(risk_off["texts"]) <= 7 + len(risk_off["trial"].runs)


# -- the operating characteristic -------------------------------------------------------------------


def test_oc_figure_per_run_in_the_pdf(paper: dict[str, Any]) -> None:
    texts = paper["texts"]
    for run in paper["trial"].runs:
        if run.risk is None:  # run4: no figure, no operating characteristic
            continue
        section = risk_text(texts, run.name)
        m = re.search(rf"Figure (\d+)\. Operating characteristic of {run_ref(run.name)}: ", section)
        assert m, run.name
        assert f"({count(run.risk.oc.combined.replicas)} replicas" in section
        assert "true σTS / σmax" in section and "probability of the verdict" in section  # the axes
        assert re.search(rf"estimate σ̂TS/σmax = {NUMBER}", section)
        (est,) = grab(rf"estimate σ̂TS/σmax = {NUMBER}", section)
        assert printed(est, run.risk.oc.estimate_ratio)
        if run.name == paper["trial"].worst.risk_run:
            assert (
                f"Operating characteristic Figure {m.group(1)} (section 3, {run_ref(run.name)})"
                in trial_text(texts)
            )


def _curves_by_pen(plot: Any) -> dict[tuple[str, bool], tuple[np.ndarray, np.ndarray]]:
    from PySide6.QtCore import Qt

    out = {}
    for item in plot.listDataItems():
        pen = item.opts["pen"]
        x, y = item.getData()
        out[(pen.color().name().lower(), pen.style() == Qt.PenStyle.DashLine)] = (
            np.asarray(x),
            np.asarray(y),
        )
    return out


def test_oc_plot_draws_the_closed_form_and_the_monte_carlo(qapp: Any, paper: dict[str, Any]) -> None:
    from PySide6.QtCore import QRectF
    from PySide6.QtGui import QColor, QImage, QPainter

    trial = paper["trial"]
    s, e = trial.settings, trial.settings.effective()
    run = trial.run("run1")  # run4 has no figure (ν̂ too small to calibrate)
    data = oc_plot_data(run.risk, s)
    assert oc_plot_data(None, s) is None
    assert data.ratio.size >= 31 and data.ratio[0] == 0.5 and data.ratio[-1] == 2.0
    assert data.replicas == run.risk.oc.combined.replicas >= 400

    # criterion (5) in closed form, independently: D_x(r) = r²σ_max² + σ_ref²
    nu = run.risk.nu_eff
    good = e.sigma_max**2 + s.m**2 * e.sigma_ref_max**2
    bad = e.sigma_max**2 + e.sigma_ref_max**2
    # E[D̃x] of a TS at each ratio: b·D_x(r), b = E[D̃x]/D_x as reported (issue 24, item 1)
    d = (data.ratio**2 * e.sigma_max**2 + e.sigma_ref**2) * run.risk.bias_factor
    p_good, p_bad = chi2.cdf(nu * good / d, nu), chi2.sf(nu * bad / d, nu)

    image = QImage(800, 300, QImage.Format.Format_ARGB32)
    image.fill(QColor("white"))
    painter = QPainter(image)
    renderer = PlotRenderer(96.0, "DejaVu Sans")
    try:
        renderer.render_oc(painter, QRectF(0, 0, 800, 300), data)
        curves = _curves_by_pen(renderer._widgets["oc"].getPlotItem())
    finally:
        painter.end()
        renderer.close()
    x, y = curves[(COLORS["oc_good"].lower(), False)]
    np.testing.assert_allclose(x, data.ratio)
    np.testing.assert_allclose(y, p_good, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(curves[(COLORS["oc_bad"].lower(), False)][1], p_bad, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(
        curves[(COLORS["oc_undecided"].lower(), False)][1], np.clip(1 - p_good - p_bad, 0, 1), atol=1e-12
    )
    c = run.risk.oc.combined
    for key, want in (("good", c.p_good), ("undecided", c.p_undecided), ("bad", c.p_bad)):
        np.testing.assert_array_equal(curves[(COLORS[f"oc_{key}_mc"].lower(), True)][1], np.asarray(want))
    # the estimate: a vertical black line at σ̂_TS/σ_max
    est_x, est_y = curves[(COLORS["oc_estimate"].lower(), False)]
    assert np.allclose(est_x, math.sqrt(run.variance - e.sigma_ref**2) / e.sigma_max) and list(est_y) == [
        0,
        1,
    ]

    # and the pixels: each curve colour is painted (the plot is not blank)
    arr = np.frombuffer(image.constBits(), dtype=np.uint8).reshape(300, image.bytesPerLine() // 4, 4)[:, :800]
    rgb = arr[..., 2::-1].astype(int)  # BGRA in memory

    def painted(color: str) -> int:
        q = QColor(color)
        return int(np.sum(np.abs(rgb - np.array([q.red(), q.green(), q.blue()])).sum(axis=-1) < 40))

    for key in ("good", "undecided", "bad"):
        assert painted(COLORS[f"oc_{key}"]) > 200, key
    assert painted(COLORS["oc_good_mc"]) > 50
