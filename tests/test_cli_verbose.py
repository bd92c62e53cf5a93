"""`heading-gui analyze --verbose` prints plain lines (issue 12, item 5), not Python dicts or reprs:
the import report (dropped lines, gaps, lag) and each run's diagnostics and decision risk."""

from __future__ import annotations

import json
import math
import re

import numpy as np

from heading_gui.analysis.risk import percent
from heading_gui.analysis.units import group_digits
from heading_gui.cli import main


def _csv(path, n=3000, rate=10.0, seed=1):
    rng = np.random.default_rng(seed)
    t = np.delete(np.arange(n) / rate, range(1000, 1100))  # a 10.1 s gap
    # AR(1) differences, so ν_eff is well below n and the risk lines carry real numbers
    e = np.zeros(t.size)
    w = rng.normal(0, 0.1 * math.sqrt(1 - 0.9**2), t.size)
    for i in range(1, t.size):
        e[i] = 0.9 * e[i - 1] + w[i]
    ts, rs = (100 + e) % 360, np.full(t.size, 100.0)
    lines = ["time,ts,rs", *(f"{a:.2f},{b:.5f},{c:.5f}" for a, b, c in zip(t, ts, rs, strict=True))]
    lines.append("bad,line,here")  # line n − 100 + 2
    path.write_text("\n".join(lines) + "\n")
    return t.size + 2


def test_verbose_prints_readable_lines_with_the_numbers(tmp_path, capsys):
    f = tmp_path / "v.csv"
    bad_line = _csv(f)
    args = ["analyze", str(f), "--sigma-max", "0.1", "--sigma-ref-max", "0.08", "--m", "0.7"]
    assert main([*args, "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    run = d["runs"][0]
    risk = run["risk"]
    assert main([*args, "--verbose"]) == 0
    cap = capsys.readouterr()
    text = cap.out + cap.err
    # no dict, list or repr syntax anywhere
    assert "{" not in text and "}" not in text, text
    assert not re.search(r"'\w+': ", text) and "None" not in text and "[{" not in text
    # import report: the dropped line by file and number, the gap in seconds, the lag in words
    assert f"dropped 1: non-numeric value (v.csv line {bad_line})" in text
    assert "10.1 s without data, from 99.9 s to 110 s" in text
    assert "estimated lag: not observable" in text
    # the run's details, with the JSON's numbers
    nu = risk["nu_eff"]
    assert nu < 0.5 * run["n"]
    shown = group_digits(round(nu)) if nu >= 100 else f"{nu:.3g}"
    assert f"decision risk: ν_eff = {shown} (autocorrelation summed to lag {risk['acf_lags']})" in text
    assert f"σ_TS ≤ {risk['sigma_ts_upper']:.4g}° (one-sided)" in text
    lo, hi = risk["variance_ci"]
    assert f"D_x within [{lo:.4g}°², {hi:.4g}°²] at P = 0.997" in text
    assert f"= {percent(risk['p_above_good_limit'])};" in text
    assert f"n++ ≈ {risk['count6']['n_plus_plus_expected']:.4g}" in text
    assert f"lag-1 autocorrelation {run['diagnostics']['lag1_autocorrelation']:.3g}" in text
    for w in run["warnings"]:
        assert f"  warning: {w}" in text
