"""The "Noise" tab (issue 25, item 4): the overlapping Allan deviation of the shown run's x on a
log–log plot, with its intervals, slope guides for white (τ^-1/2), flicker (τ^0) and random-walk
(τ^+1/2) noise, and the Schuler period (84.4 min) marked.

Everything drawn is ``RunResult.noise`` (analysis.noise.NoiseResult), computed by allantools on a
pool thread after the verdict is shown; until it arrives the tab says so. Attributes for tests and
readers of the picture: ``shown`` (the NoiseResult drawn, or None), ``adev_curve`` (τ, ADEV),
``error_bars`` (vertical segments τ: [lo, hi], as pairs), ``guides`` {"white", "flicker",
"random walk": PlotDataItem; white from the first τ, the others from the smallest ADEV of the
first two thirds of the τ},
``schuler_line`` (a vertical InfiniteLine at log10 of the period; the
axes are logarithmic, so items that pyqtgraph does not transform sit at log10 positions),
``schuler_visible`` (the period lies within the plotted τ).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtWidgets

from ..analysis.noise import SCHULER_PERIOD_S, noise_of
from ..analysis.settings import Settings
from ..analysis.units import format_number
from ..report.noise_figure import guide_anchor, guide_line, log_ticks
from .plots import _PlotBase
from .plots_common import OKABE_ITO, brush, pen, unit_symbol

#: slope guides: name -> (exponent of τ, colour, line style)
GUIDES: dict[str, tuple[float, str, str]] = {
    "white": (-0.5, OKABE_ITO["bluish_green"], "dash"),
    "flicker": (0.0, OKABE_ITO["orange"], "dash"),
    "random walk": (0.5, OKABE_ITO["vermillion"], "dash"),
}
GUIDE_LABELS = {"white": "white  τ^-1/2", "flicker": "flicker  τ^0", "random walk": "random walk  τ^+1/2"}


class NoisePlot(_PlotBase):
    """ADEV of x against τ, both axes logarithmic."""

    def __init__(self, parent: Any = None) -> None:
        super().__init__(parent, with_readout=True)
        self.readout.setWordWrap(True)  # the sentence is longer than a narrow window
        pi = self.plot_item
        pi.setLogMode(x=True, y=True)
        pi.setLabel("bottom", "averaging time τ [s]")
        self.error_bars = pg.PlotDataItem(pen=pen(OKABE_ITO["blue"], 1.0), connect="pairs")
        self.adev_curve = pg.PlotDataItem(
            pen=pen(OKABE_ITO["blue"], 2.0),
            symbol="o",
            symbolSize=6,
            symbolBrush=brush(OKABE_ITO["blue"]),
            symbolPen=pen(OKABE_ITO["blue"]),
        )
        legend = pg.LegendItem(offset=None, brush=pg.mkBrush(255, 255, 255, 0), pen=pg.mkPen(None))
        pi.layout.addItem(legend, 2, 3)
        pi.layout.setColumnStretchFactor(3, 0)
        pi.layout.setAlignment(legend, QtCore.Qt.AlignmentFlag.AlignTop)
        legend.setSizePolicy(QtWidgets.QSizePolicy.Policy.Fixed, QtWidgets.QSizePolicy.Policy.Fixed)
        self.legend = legend
        pi.addItem(self.error_bars)
        pi.addItem(self.adev_curve)
        self.guides: dict[str, pg.PlotDataItem] = {}
        for name, (_s, color, style) in GUIDES.items():
            item = pg.PlotDataItem(pen=pen(color, 1.5, style))
            pi.addItem(item)
            self.guides[name] = item
        self.schuler_line = pg.InfiniteLine(
            pos=math.log10(SCHULER_PERIOD_S),
            angle=90,
            pen=pen(OKABE_ITO["reddish_purple"], 1.5, "dot"),
            label="Schuler 84.4 min",
            labelOpts={"position": 0.92, "color": "#9A4A7C", "movable": False, "anchors": [(1, 0), (1, 0)]},
        )
        pi.addItem(self.schuler_line, ignoreBounds=True)
        self.shown: Any = None
        self.schuler_visible = False
        self.set_result(None, None)

    def set_result(self, run_result: Any, settings: Settings | None) -> None:
        self._result, self._settings = run_result, settings
        nr = noise_of(run_result)
        self.shown = nr
        if nr is None:
            self._show_empty(run_result)
            return
        taus = np.asarray(nr.taus, dtype=float)
        adev = np.asarray(nr.adev, dtype=float)
        lo, hi = np.asarray(nr.adev_lo, dtype=float), np.asarray(nr.adev_hi, dtype=float)
        self.adev_curve.setData(taus, adev)
        self.error_bars.setData(np.repeat(taus, 2), np.column_stack([lo, hi]).ravel())
        y_lo, y_hi = float(np.min(lo)) / 2, float(np.max(hi)) * 2
        for name, (s, _c, _st) in GUIDES.items():
            k = guide_anchor(adev, s)
            gx, gy = guide_line(taus[k], taus[-1], adev[k], s, y_lo, y_hi)
            self.guides[name].setData(gx, gy)
        self.plot_item.getAxis("bottom").setTicks(log_ticks(taus[0], taus[-1]))
        self.plot_item.getAxis("left").setTicks(log_ticks(float(np.min(lo)), float(np.max(hi))))
        self.schuler_visible = bool(taus[0] <= SCHULER_PERIOD_S <= taus[-1])
        self.schuler_line.setVisible(self.schuler_visible)
        sym = unit_symbol(nr.unit)
        self.plot_item.setLabel("left", f"Allan deviation of x [{sym}]" if sym else "Allan deviation of x")
        self.legend.clear()
        self.legend.addItem(self.adev_curve, f"ADEV, {100 * nr.ci:.1f} % intervals")
        for name, item in self.guides.items():
            self.legend.addItem(item, GUIDE_LABELS[name])
        self.legend.setVisible(True)
        self._clear_title(
            f"Run {run_result.name}: overlapping Allan deviation of x — dominant noise {nr.noise_type} "
            f"(α = {format_number(nr.alpha, 2)}, identified up to τ = {format_number(nr.alpha_tau, 3)} s)"
        )
        self.readout.setText(readout_text(nr))
        self.readout.setToolTip(nr.method)
        self.plot_item.enableAutoRange()

    def _show_empty(self, run_result: Any) -> None:
        for item in (self.adev_curve, self.error_bars, *self.guides.values()):
            item.setData([], [])
        self.schuler_line.setVisible(False)
        self.schuler_visible = False
        self.legend.clear()
        self.legend.setVisible(False)
        self.readout.setText(" ")
        self.readout.setToolTip("")
        if run_result is None:
            self._clear_title("No run selected")
        elif getattr(run_result, "series", None) is None:
            self._clear_title(f"Run {run_result.name}: samples not loaded")
        elif getattr(run_result, "noise", None) is None:
            self._clear_title(f"Run {run_result.name}: computing the Allan deviation…")
        else:
            why = getattr(run_result.noise, "reason", "no Allan deviation")
            self._clear_title(f"Run {run_result.name}: {why}")


def readout_text(nr: Any) -> str:
    """The sentence above the plot: what the noise means for σ̂_TS."""
    longest = format_number(nr.taus[-1], 3)
    where = (
        "the Schuler period (84.4 min) is marked"
        if nr.taus[0] <= SCHULER_PERIOD_S <= nr.taus[-1]
        else f"the Schuler period (84.4 min) lies beyond this run's longest τ ({longest} s)"
    )
    if nr.length_dependent:
        said = (
            f"{nr.noise_type} noise dominates at the run's own time scale: σ̂_TS depends on the run's "
            "length, and runs of different lengths cannot be compared by σ alone"
        )
    else:
        said = "white noise at the run's own time scale: σ̂_TS does not depend on the run's length"
    return f"{said}; {where}."
