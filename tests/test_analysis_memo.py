"""Issue 26, item 8: the analysis memo (analysis.memo) keeps what does not depend on the norms, and
a re-evaluation from it gives the very numbers a fresh analysis gives."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from heading_gui.analysis import memo
from heading_gui.analysis import method as m
from heading_gui.analysis import risk as risk_mod
from heading_gui.analysis.method import analyze_trial, beyond_band
from heading_gui.analysis.settings import Settings
from heading_gui.analysis.simulate import DEMO_SETTINGS, demo_runs

#: edits of a norm, M, P, the latitude's secant and the decision rule: the preparation stays
EDITS = (
    {"sigma_max": 0.12},
    {"sigma_ref_max": 0.09},
    {"m": 0.5},
    {"p": 0.99},
    {"sigma_ref": 0.05},
    {"sigma_max": 0.05},  # bands far inside the kept tail: counted over the samples again
    {"decision_rule": "risk-guarded"},
    {"ts_model": "uniform"},
)


@pytest.fixture(scope="module")
def runs():
    return demo_runs(scale=0.5)[1:3]  # an UNDECIDED and a BAD run: both sides of the bands


@pytest.fixture(autouse=True)
def _fresh_memo():
    memo.clear()
    yield
    memo.set_enabled(True)
    memo.clear()


def _json(result) -> str:
    return json.dumps(result.to_dict(), sort_keys=True, default=str)


def _plain(runs, settings) -> str:
    was = memo.set_enabled(False)
    try:
        return _json(analyze_trial(runs, settings))
    finally:
        memo.set_enabled(was)


def _settings(**changes) -> Settings:
    s = Settings.from_dict(DEMO_SETTINGS)
    return s.with_changes(**changes) if changes else s


@pytest.mark.parametrize("variant", ["A", "B", "C"])
def test_every_edit_gives_what_a_fresh_analysis_gives(runs, variant):
    s = _settings(variant=variant)
    assert _json(analyze_trial(runs, s)) == _plain(runs, s)
    for change in EDITS:
        s = s.with_changes(**change)
        assert _json(analyze_trial(runs, s)) == _plain(runs, s), change


def test_an_edit_prepares_nothing_again_and_a_trim_does(runs, monkeypatch):
    s = _settings()
    analyze_trial(runs, s)
    calls = {"prepare": 0, "dof": 0, "diagnose": 0, "replicas": 0}
    for name, mod, attr in (
        ("prepare", m, "prepare"),
        ("dof", risk_mod, "effective_dof"),
        ("diagnose", m.diag, "start_diagnosis"),
        ("replicas", risk_mod, "_oc_replicas"),
    ):
        orig = getattr(mod, attr)

        def counted(*a, _orig=orig, _name=name, **k):
            calls[_name] += 1
            return _orig(*a, **k)

        monkeypatch.setattr(mod, attr, counted)
    for change in EDITS[:5]:
        s = s.with_changes(**change)
        analyze_trial(runs, s)
    assert calls == {"prepare": 0, "dof": 0, "diagnose": 0, "replicas": 0}
    # a trim prepares every run again (and everything derived from them)
    analyze_trial(runs, s.with_changes(trim_start=s.trim_start + 10))
    n = len(runs)
    assert calls == {"prepare": n, "dof": n, "diagnose": n, "replicas": n}


def test_renamed_runs_share_the_preparation_and_keep_their_names(runs):
    s = _settings()
    analyze_trial(runs, s)
    renamed = [replace(r, name=f"renamed {r.name}") for r in runs]
    res = analyze_trial(renamed, s)
    assert [r.name for r in res.runs] == [r.name for r in renamed]
    assert memo.stats()["entries"] == len(runs)
    assert _json(res) == _plain(renamed, s)


def test_the_memo_is_bounded(runs, monkeypatch):
    monkeypatch.setattr(memo, "MAX_SAMPLES", 1)
    s = _settings()
    analyze_trial(runs, s)
    assert memo.stats()["entries"] == 1  # the newest only, never more than the bound allows


def test_beyond_band_lists_the_samples_the_plot_marks(runs):
    s = _settings()
    res = analyze_trial(runs[:1], s)
    r = res.runs[0]
    x, c6 = r.series.x, r.criterion6
    level = min(c6.limit_star, c6.limit_star_star)
    got = beyond_band(x, c6.center, level)
    assert got is not None
    np.testing.assert_array_equal(got, np.flatnonzero(np.abs(x - c6.center) > level))
    assert got.size == c6.n_plus_plus
    # a level below what was kept: no answer (the caller scans the samples)
    assert beyond_band(x, c6.center, 0.0) is None
    # an array the memo does not hold: no answer
    assert beyond_band(x.copy(), c6.center, level) is None
