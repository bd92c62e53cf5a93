"""Benchmark of a settings change on a loaded 12 h, 100 Hz trial (issue 26, item 8).

Run: ``uv run python tests/benchmarks/bench_interaction.py [--edits 5]``
(a script, not collected by pytest; Qt runs offscreen).

In one process, on one simulated run of 12 h at 100 Hz (4.32 M samples, the demo's settings):
  (a) the criteria alone: criteria (5) and (6) evaluated on the prepared run for the new norms
      (a pass over the samples, nothing else): the least any re-evaluation does without a memo;
  (b) ``analyze_trial`` after a change of σ_max, σ_ref,max, M or P, with the analysis memo warm
      (analysis.memo: preparation, ν̂/ACF, diagnostics and the OC's replicas kept), and the
      same without the memo (everything computed again), for the ratio;
  (c) in the window: the edit typed into the settings panel -> the verdict painted (the results
      panel's verdict label receives its paint event with the new settings' result), median over
      the edits of each field                                                   target <= 100 ms.
Prints the figures and the ratios (c)/(a) and (b, no memo)/(b, memo). Exit status 0 when (c) meets
its target, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6 import QtCore, QtWidgets

TARGET_MS = 100.0
#: (field, label, the values typed in turn): each edit keeps the runs' preparation (a norm, M, P)
EDITS = (
    ("sigma_max", "σ_max", ("0.11", "0.12", "0.1", "0.095", "0.105")),
    ("sigma_ref_max", "σ_ref,max", ("0.085", "0.09", "0.08", "0.075", "0.082")),
    ("m", "M", ("0.75", "0.8", "0.7", "0.65", "0.72")),
    ("p", "P", ("0.99", "0.995", "0.997", "0.999", "0.998")),
)


class PaintClock(QtCore.QObject):
    """The time of the last paint event of a widget."""

    def __init__(self) -> None:
        super().__init__()
        self.last = 0.0

    def eventFilter(self, obj: QtCore.QObject, ev: QtCore.QEvent) -> bool:
        if ev.type() == QtCore.QEvent.Type.Paint:
            self.last = time.perf_counter()
        return False


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:7.1f} ms"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edits", type=int, default=5, help="edits of each field (at most 5)")
    ap.add_argument("--hours", type=float, default=12.0, help="the run's duration")
    args = ap.parse_args(argv)
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    home = Path(tempfile.mkdtemp(prefix="bench-interaction-"))
    QtCore.QStandardPaths.setTestModeEnabled(True)
    QtCore.QSettings.setPath(QtCore.QSettings.Format.IniFormat, QtCore.QSettings.Scope.UserScope, str(home))

    from types import SimpleNamespace

    from heading_gui.analysis import memo
    from heading_gui.analysis.method import (
        _criterion5,
        _criterion6,
        analyze_trial,
        band_limits,
        center_for,
        prepare,
    )
    from heading_gui.analysis.settings import Settings
    from heading_gui.analysis.simulate import DEMO_SETTINGS, RunSpec, simulate_run
    from heading_gui.io.project import Project, RunEntry
    from heading_gui.ui import state
    from heading_gui.ui.mainwindow import MainWindow
    from heading_gui.ui.panels import RunRow

    state.set_data_dir(home / "data")
    t = time.perf_counter()
    run = simulate_run(
        RunSpec("long", duration_s=args.hours * 3600, rate_hz=100, sigma_ts=0.07, tau_ts_s=5.0, seed=7)
    )
    print(f"simulated {run.n_raw:,} samples ({args.hours:g} h at 100 Hz) in {time.perf_counter() - t:.1f} s")
    base = Settings.from_dict(DEMO_SETTINGS)
    edits = [(f, label, values[: max(1, min(args.edits, 5))]) for f, label, values in EDITS]

    def changed(s: Settings, field: str, text: str) -> Settings:
        v = float(text)
        return s.with_changes(**{field: v})

    # (a) the criteria alone ----------------------------------------------------------------------
    prep = prepare(run, base)
    crit = []
    s = base
    for field, _label, values in edits:
        for text in values:
            s = changed(s, field, text)
            t = time.perf_counter()
            _criterion5(prep.variance, s)
            _criterion6(prep.series.x, center_for(s, prep, prep.mean), s, band_limits(s))
            crit.append(time.perf_counter() - t)
    t_crit = statistics.median(crit)
    print(f"(a) criteria (5)+(6) alone, per edit:          median {ms(t_crit)}")

    # (b) the analysis, memo warm and without the memo ---------------------------------------------
    memo.clear()
    t = time.perf_counter()
    analyze_trial([run], base)
    t_first = time.perf_counter() - t
    warm, cold = [], []
    s = base
    for field, _label, values in edits:
        for text in values:
            s = changed(s, field, text)
            t = time.perf_counter()
            analyze_trial([run], s)
            warm.append(time.perf_counter() - t)
    memo.set_enabled(False)
    t = time.perf_counter()
    analyze_trial([run], base)
    t_first_plain = time.perf_counter() - t
    s = base
    for field, _label, values in edits[:2]:
        for text in values[:2]:
            s = changed(s, field, text)
            t = time.perf_counter()
            analyze_trial([run], s)
            cold.append(time.perf_counter() - t)
    memo.set_enabled(True)
    t_warm, t_cold = statistics.median(warm), statistics.median(cold)
    print(
        f"(b) analyze_trial, first (memo filled):        {ms(t_first)}  "
        f"(without the memo {ms(t_first_plain)})"
    )
    print(f"    analyze_trial after an edit, memo warm:    median {ms(t_warm)}")
    print(
        f"    analyze_trial after an edit, no memo:      median {ms(t_cold)}   ratio {t_cold / t_warm:.1f}x"
    )

    # (c) the window: edit -> verdict painted ---------------------------------------------------------
    w = MainWindow(restore_layout=False)
    w.resize(1600, 1000)
    w.show()
    entry = RunEntry(name="long", files=["long.csv"])
    project = Project(settings=base)
    project.runs = [entry]
    w._set_project(project, dirty=False)
    w.loaded[id(entry)] = SimpleNamespace(run=run, report={}, alignment={})
    n = run.n_raw
    w.run_info[id(entry)] = RunRow(
        "long", True, duration_s=float(run.t[-1] - run.t[0]), samples=n, rate_hz=100.0
    )
    memo.clear()
    w._refresh_runs()
    w._request_analysis(immediate=True)

    def settle(until, timeout: float = 120.0) -> None:
        end = time.perf_counter() + timeout
        while not until():
            if time.perf_counter() > end:
                raise SystemExit("timed out waiting for the window")
            app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 5)

    settle(lambda: not w.busy and w.result is not None and w.plots_current)
    clock = PaintClock()
    label = w.results_panel.verdict_label
    label.installEventFilter(clock)
    panel = w.settings_panel
    figures: dict[str, list[float]] = {}
    for field, name, values in edits:
        widget = panel.field_widgets[field]
        for text in values:
            settle(lambda: not w.busy and w.plots_current)
            clock.last = 0.0
            t = time.perf_counter()
            if isinstance(widget, QtWidgets.QComboBox):
                widget.setCurrentText(text)
            else:
                widget.setText(text)
            want = panel.settings()
            settle(
                lambda want=want, t=t: w.result is not None and w.result.settings == want and clock.last > t
            )
            figures.setdefault(name, []).append(clock.last - t)
            settle(lambda: not w.busy and w.plots_current)  # the plots follow; not part of the figure
    all_edits = [v for vs in figures.values() for v in vs]
    t_gui = statistics.median(all_edits)
    for name, vs in figures.items():
        print(
            f"(c) edit {name:<10} -> verdict painted:        median {ms(statistics.median(vs))}  "
            f"(max {ms(max(vs))})"
        )
    ok = t_gui <= TARGET_MS / 1e3
    print(
        f"(c) every edit -> verdict painted:             median {ms(t_gui)}  target <= {TARGET_MS:.0f} ms  "
        f"{'PASS' if ok else 'FAIL'};  (c)/(a) = {t_gui / t_crit:.1f}"
    )
    w.dirty = False  # nothing to save: the window closes without asking
    w.close()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
