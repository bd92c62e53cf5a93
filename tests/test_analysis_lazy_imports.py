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
# N*U band factors (brentq), the exponential drift (minimize_scalar); scipy.stats comes with the
# simulation's scipy.signal (the normality tests no longer need it: test_no_scipy_stats_for_an_analysis)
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


_ANALYSIS_ONLY = """
import sys
import numpy as np
from heading_gui.analysis import Norms, Settings, analyze_trial
from heading_gui.analysis.run import Run

rng = np.random.default_rng(0)
n = 5000
rs = np.mod(355.0 + np.cumsum(rng.normal(0, 0.1, n)), 360.0)
ts = np.mod(rs + rng.normal(0, 0.05, n), 360.0)
r = analyze_trial([Run("a", np.arange(n) * 0.1, ts, rs)], Settings(Norms(0.1, 0.08)))
assert r.runs[0].diagnostics is not None and r.runs[0].diagnostics.distributions[0].statistic > 0
print("scipy.stats" in sys.modules)
"""


def test_no_scipy_stats_for_an_analysis_with_its_diagnostics():
    # the normality tests' K² comes from the moments (diagnostics.k2_test): a run's analysis, with
    # the diagnostics and the risk on, spares the second-long scipy.stats import
    proc = subprocess.run([sys.executable, "-c", _ANALYSIS_ONLY], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "False"


_IMPORT_ONLY = """
import sys
from pathlib import Path
import numpy as np
from heading_gui.io.pairing import load_run

folder = Path(sys.argv[1])
t = np.arange(20000) * 0.1
rows = "\\n".join(f"{a:.1f},{10 + a / 100:.4f},{10.02 + a / 100:.4f}" for a in t)
(folder / "run.csv").write_text("t,ts,rs\\n" + rows + "\\n1e9,,\\n")  # an empty cell: a null
assert "pandas" not in sys.modules
loaded = load_run([folder / "run.csv"], ts="ts", rs="rs")
assert loaded.run.ts.size == 20000, loaded.run.ts.size
print("pandas" in sys.modules)
"""


def test_a_delimited_import_does_not_import_pandas(tmp_path):
    """The window's first import of a file would wait half a second for pandas, which pyarrow's
    to_numpy and pa.array of a list import; the readers take the column buffers themselves."""
    proc = subprocess.run(
        [sys.executable, "-c", _IMPORT_ONLY, str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip() == "False"


_NMEA_ONLY = """
import sys
from pathlib import Path
import heading_gui.io.loader as loader
from heading_gui.io.pairing import load_run

loader.STREAM_MIN_BYTES = 0  # read as a big file is: the stream's head first
loaded = load_run([Path(sys.argv[1])], ts="HEHDT", rs="GPHDT")
assert loaded.run.ts.size > 1000, loaded.run.ts.size
print(sorted(m for m in ("heading_gui.io.delimited", "pyarrow") if m in sys.modules))
"""


def test_a_big_nmea_log_does_not_import_the_delimited_reader(tmp_path):
    """The head says NMEA before anything else is imported: the delimited reader and pyarrow
    (an eighth of a second) are not paid for by a log."""
    from test_io_loader import T_RS, T_TS, nmea_lines, write

    log = write(tmp_path / "trial.log", nmea_lines("HEHDT", T_TS, seed=1) + nmea_lines("GPHDT", T_RS, seed=2))
    proc = subprocess.run(
        [sys.executable, "-c", _NMEA_ONLY, str(log)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip() == "[]"


_WARM_UP = """
import sys, time
import heading_gui.ui.app as app

seen = {}
time.sleep = lambda s: seen.update(pandas="pandas" in sys.modules, optimize="scipy.optimize" in sys.modules)
app._warm_up()
print(seen["pandas"], seen["optimize"], "scipy.optimize" in sys.modules)
"""


def test_the_window_warm_up_imports_pandas_first_and_scipy_optimize_later():
    """pandas serves the first verdict (the results table); scipy.optimize no default analysis
    needs, and its import would compete with the first import and analysis on two cores."""
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    proc = subprocess.run(
        [sys.executable, "-c", _WARM_UP], capture_output=True, text=True, timeout=300, env=env
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.split() == ["True", "False", "True"]
