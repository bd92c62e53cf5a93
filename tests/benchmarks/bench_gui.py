"""GUI benchmark of the difference plot on a 12 h, 100 Hz run (4.32 M samples).

Run: ``uv run python tests/benchmarks/bench_gui.py [--steps 30] [--plain-steps 30]``
(a script, not collected by pytest; Qt runs offscreen, the raster paint engine).

Measures
  (a) ``DifferencePlot.set_result`` -> first painted frame (widget shown at 1600x1000)   target <= 0.5 s
      (also for ``PlotPanel.set_result`` with the Differences tab current)
  (b) median time of one zoom/pan step (``setXRange`` + a synchronous ``viewport().repaint()``)
      with peak decimation and clip-to-view                                               target <= 30 ms
  (c) the same steps on a plain PlotDataItem of the full series (no decimation, no clipping),
      in the same process; the ratio (c)/(b)                                              target >= 10x
and, for information, the set_result cost of the hidden tabs (histogram, headings, Q-Q).
Exit status 0 when every target passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6 import QtCore, QtWidgets

SIZE = (1600, 1000)
TARGET_FIRST_PAINT_S = 0.5
TARGET_STEP_MS = 30.0
TARGET_RATIO = 10.0


class PaintCounter(QtCore.QObject):
    """Counts paint events of a viewport, to be sure a repaint really painted."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def eventFilter(self, obj: QtCore.QObject, ev: QtCore.QEvent) -> bool:
        if ev.type() == QtCore.QEvent.Type.Paint:
            self.count += 1
        return False


def settle(app: QtWidgets.QApplication, rounds: int = 5) -> None:
    for _ in range(rounds):
        app.processEvents()


def step_ranges(t0: float, t1: float, steps: int) -> list[tuple[float, float]]:
    """Zoom in around the middle, pan right, zoom back out: a user's typical look at a run."""
    out = []
    a, b = t0, t1
    third = max(1, steps // 3)
    for k in range(steps):
        width = b - a
        mid = 0.5 * (a + b)
        if k < third:  # zoom in by 0.6x per step
            width *= 0.6
        elif k < 2 * third:  # pan by 30 % of the width
            mid += 0.3 * width
        else:  # zoom out by 1/0.6x per step
            width /= 0.6
        width = min(width, t1 - t0)
        a = max(t0, min(mid - 0.5 * width, t1 - width))
        b = a + width
        out.append((a, b))
    return out


def time_steps(plot_widget, ranges: list[tuple[float, float]], counter: PaintCounter) -> list[float]:
    vb = plot_widget.getPlotItem().vb
    vp = plot_widget.viewport()
    times = []
    for a, b in ranges:
        before = counter.count
        t = time.perf_counter()
        vb.setXRange(a, b, padding=0.0)
        vp.repaint()  # synchronous: returns once the frame is painted
        times.append(time.perf_counter() - t)
        if counter.count == before:
            raise RuntimeError("repaint() did not paint")
    return times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30, help="zoom/pan steps for (b)")
    ap.add_argument("--plain-steps", type=int, default=30, help="zoom/pan steps for (c)")
    args = ap.parse_args(argv)

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])

    import numpy as np
    import pyqtgraph as pg

    from heading_gui.analysis.method import analyze_trial
    from heading_gui.analysis.settings import Settings
    from heading_gui.analysis.simulate import DEMO_SETTINGS, RunSpec, simulate_run
    from heading_gui.ui.plots import DifferencePlot, PlotPanel
    from heading_gui.ui.plots_common import pen

    print(f"pyqtgraph {pg.__version__}, Qt platform {app.platformName()}, numpy {np.__version__}")
    t = time.perf_counter()
    run = simulate_run(RunSpec("big", duration_s=43200, rate_hz=100))
    settings = Settings.from_dict({**DEMO_SETTINGS, "diagnostics": False})
    result = analyze_trial([run], settings).runs[0]
    print(
        f"simulated + analysed {run.n_raw:,} samples ({result.n:,} used) in {time.perf_counter() - t:.1f} s"
    )
    s = result.series
    assert s is not None

    results: list[tuple[str, bool]] = []

    # (a) set_result -> first painted frame --------------------------------------------------
    w = DifferencePlot()
    w.resize(*SIZE)
    w.show()
    settle(app)
    counter = PaintCounter()
    w.plot_widget.viewport().installEventFilter(counter)
    t = time.perf_counter()
    w.set_result(result, settings)
    t_set = time.perf_counter() - t
    before = counter.count
    w.plot_widget.viewport().repaint()
    t_first = time.perf_counter() - t
    assert counter.count > before
    ok = t_first <= TARGET_FIRST_PAINT_S
    results.append(("(a) first paint", ok))
    print(
        f"(a) DifferencePlot.set_result -> first paint: {t_first * 1e3:7.1f} ms "
        f"(set_result {t_set * 1e3:.1f} ms, paint {(t_first - t_set) * 1e3:.1f} ms; "
        f"{w.highlight_drawn:,} marked samples)  target <= {TARGET_FIRST_PAINT_S * 1e3:.0f} ms  "
        f"{'PASS' if ok else 'FAIL'}"
    )
    # The same again (caches warm, as when the user picks another run and comes back).
    t = time.perf_counter()
    w.set_result(result, settings)
    w.plot_widget.viewport().repaint()
    print(f"    again (warm):                             {(time.perf_counter() - t) * 1e3:7.1f} ms")

    panel = PlotPanel()
    panel.resize(*SIZE)
    panel.show()
    settle(app)
    t = time.perf_counter()
    panel.set_result(result, settings)
    panel.differences.plot_widget.viewport().repaint()
    t_panel = time.perf_counter() - t
    ok_panel = t_panel <= TARGET_FIRST_PAINT_S
    results.append(("(a) panel first paint", ok_panel))
    print(
        f"    PlotPanel.set_result -> first paint:      {t_panel * 1e3:7.1f} ms  "
        f"target <= {TARGET_FIRST_PAINT_S * 1e3:.0f} ms  {'PASS' if ok_panel else 'FAIL'}"
    )
    for name, widget in (("Histogram", panel.histogram), ("Headings", panel.headings), ("Q-Q", panel.qq)):
        t = time.perf_counter()
        widget.set_result(result, settings)
        t_set = time.perf_counter() - t
        panel.setCurrentWidget(widget)
        settle(app, 2)
        t = time.perf_counter()
        widget.plot_widget.viewport().repaint()
        t_paint = time.perf_counter() - t
        print(
            f"    {name + ' tab':<12} set_result {t_set * 1e3:6.1f} ms, first paint {t_paint * 1e3:6.1f} ms"
            " (info: hidden tabs are refreshed when first shown)"
        )
    panel.hide()

    # (b) zoom/pan with decimation + clipping -----------------------------------------------
    t0, t1 = 0.0, float(s.t[-1])
    ranges = step_ranges(t0, t1, args.steps)
    w.plot_item.vb.setXRange(t0, t1, padding=0.0)
    w.plot_widget.viewport().repaint()
    times_b = time_steps(w.plot_widget, ranges, counter)
    med_b = statistics.median(times_b) * 1e3
    ok = med_b <= TARGET_STEP_MS
    results.append(("(b) zoom/pan step", ok))
    print(
        f"(b) zoom/pan step, decimated + clipped:      median {med_b:7.2f} ms  "
        f"(min {min(times_b) * 1e3:.2f}, max {max(times_b) * 1e3:.2f}, n = {len(times_b)})  "
        f"target <= {TARGET_STEP_MS:.0f} ms  {'PASS' if ok else 'FAIL'}"
    )
    w.hide()

    # (c) the same on a plain PlotDataItem ----------------------------------------------------
    plain = pg.PlotWidget()
    plain.resize(*SIZE)
    plain.show()
    settle(app)
    counter_c = PaintCounter()
    plain.viewport().installEventFilter(counter_c)
    item = pg.PlotDataItem(s.t, s.x, pen=pen("trace", 1), skipFiniteCheck=True, antialias=False)
    t = time.perf_counter()
    plain.addItem(item)
    plain.getPlotItem().vb.setXRange(t0, t1, padding=0.0)
    plain.viewport().repaint()
    print(f"(c) plain PlotDataItem, first paint:         {(time.perf_counter() - t) * 1e3:7.1f} ms")
    times_c = time_steps(plain, step_ranges(t0, t1, args.plain_steps), counter_c)
    med_c = statistics.median(times_c) * 1e3
    print(
        f"    zoom/pan step, plain (no decimation):   median {med_c:7.2f} ms  "
        f"(min {min(times_c) * 1e3:.2f}, max {max(times_c) * 1e3:.2f}, n = {len(times_c)})"
    )
    ratio = med_c / med_b if med_b > 0 else float("inf")
    ok = ratio >= TARGET_RATIO
    results.append(("ratio", ok))
    print(
        f"    ratio plain / decimated: {ratio:.1f}x  target >= {TARGET_RATIO:.0f}x  "
        f"{'PASS' if ok else 'FAIL'}"
    )

    all_ok = all(ok for _, ok in results)
    print("ALL PASS" if all_ok else "FAILED: " + ", ".join(n for n, ok in results if not ok))
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
