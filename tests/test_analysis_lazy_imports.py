"""scipy.stats and scipy.optimize (about a second each to import) load when the analysis first
needs them, in the worker, not when the window, the CLI or the analysis package is imported."""

from __future__ import annotations

import os
import subprocess
import sys

HEAVY = ("scipy.stats", "scipy.optimize")

_SCRIPT = f"""
import importlib, pkgutil, sys
import heading_gui

def heavy():
    return sorted({{".".join(m.split(".")[:2]) for m in sys.modules}} & set({HEAVY!r}))

for info in pkgutil.walk_packages(heading_gui.__path__, "heading_gui."):
    if not any(part.startswith("_") for part in info.name.split(".")):
        importlib.import_module(info.name)
for name in ("heading_gui.cli", "heading_gui.ui.mainwindow", "heading_gui.ui.plots",
             "heading_gui.report.protocol", "heading_gui.io.loader", "heading_gui.analysis"):
    assert name in sys.modules, name
print(heavy())

from heading_gui.analysis import Settings, analyze_trial
from heading_gui.analysis.simulate import DEMO_SETTINGS, demo_runs
# N*U band factors (brentq), the exponential drift (minimize_scalar) and the normality tests
# (scipy.stats)
analyze_trial(demo_runs(0.5), Settings.from_dict(dict(DEMO_SETTINGS, rs_model="uniform", variant="B",
                                                      detrend="exp")))
print(heavy())
"""


def test_heavy_scipy_modules_load_with_the_first_analysis_not_at_import():
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    proc = subprocess.run(
        [sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=300, env=env
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    at_import, after_analysis = proc.stdout.strip().splitlines()[-2:]
    assert at_import == "[]", (
        "importing heading_gui's modules loaded " + at_import + ": import scipy.stats / scipy.optimize "
        "inside the functions that use them, so the window starts without them"
    )
    # the control: the same check sees them once the analysis has run
    assert after_analysis == repr(sorted(HEAVY))
