"""Plan a trial: how long must a run be for the verdict to come out right?

    uv run python examples/plan_trial.py

The planner (`heading-gui plan`, Tools → Plan a trial… in the window) gives the shortest run for
which criterion (5) judges a TS at 0.8·σ_max GOOD and one at 1.2·σ_max BAD, each with probability
≥ 95 %, and the full verdict's probabilities (criteria (5) and (6)) at that length by Monte Carlo.
This script plans the demo's norms twice: for AR(1) errors of a chosen correlation time, and for the
errors measured on a run of the demo trial (written by `heading-gui demo-data` into a temporary
folder), whose long correlation time makes the needed run far longer.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from heading_gui.analysis.risk import measure_correlation, plan_trial
from heading_gui.analysis.settings import Norms, Settings
from heading_gui.cli import main as heading_gui
from heading_gui.io.project import load_project

RATE_HZ = 10.0
SETTINGS = Settings(Norms(sigma_max=0.1, sigma_ref_max=0.08), m=0.7, p=0.997, diagnostics=False, risk=False)


def describe(plan) -> str:
    head = "not reachable" if not plan.reachable else ("practical" if plan.practical else "impractical")
    length = f"{plan.duration_s / 3600:.2f} h, n = {plan.n}" if plan.reachable else "no length"
    return f"{head}: {length}\n  {plan.reason}"


def main() -> int:
    for tau in (1.0, 60.0):
        plan = plan_trial(SETTINGS, RATE_HZ, correlation_time_s=tau)
        print(f"AR(1) errors, correlation time {tau:g} s: {describe(plan)}\n")
    with tempfile.TemporaryDirectory(prefix="heading-gui-plan-") as tmp:
        if heading_gui(["demo-data", tmp]) != 0:
            return 1
        project = load_project(Path(tmp) / "demo.hgtrial")
        base = project.settings.with_changes(diagnostics=False, risk=False)
        for entry in project.runs:
            run = project.load_run(entry).run
            measured = measure_correlation(run, base)  # with the trial's 900 s trim
            plan = plan_trial(SETTINGS, RATE_HZ, measured=measured)
            print(f"errors as measured on the demo's {entry.name}: {describe(plan)}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
