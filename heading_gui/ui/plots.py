"""Plot widgets of the main window (pyqtgraph). They only DRAW analysis results.

Every number drawn comes from the result objects of :mod:`heading_gui.analysis`: the center c and
the limits L*, L** from ``RunResult.criterion6``, σ̂_TS and the confidence limits from the
``RunResult``, the densities from :func:`~heading_gui.analysis.kfactor.composition_pdf`, the Q-Q
reference quantiles from :func:`~heading_gui.analysis.kfactor.composition_ppf` (which gives the
normal's when both models are normal). What is computed here is display only: histogram bins,
decimation, which out-of-band samples to mark (|x − c| > L**, the same test the count criterion
makes, so the marks agree with n++ exactly).

pyqtgraph configuration
    Importing this module sets ``pg.setConfigOptions(antialias=False, background='w',
    foreground='k')`` unless the application already changed pyqtgraph's background/foreground
    defaults (see :func:`heading_gui.ui.plots_common._configure_pyqtgraph`). Colours are the
    Okabe-Ito colour-blind-safe palette (``plots_common.OKABE_ITO``/``COLORS``/``VERDICT_COLORS``).

API (all widgets are QWidget subclasses; ``plot_widget`` is their ``pg.PlotWidget``,
``plot_item`` its ``PlotItem``; ``save_png(path, width=None) -> Path`` writes the plot atomically):

``DifferencePlot``
    ``set_result(run_result | None, settings)``, ``set_time_mode("elapsed" | "clock")``,
    ``time_mode`` (mode in effect: "clock" falls back to "elapsed" without ``series.epoch0``).
    Signal ``trim_region_changed(float)``: new stabilization trim in seconds, emitted when the
    user finishes dragging the trim line (``trim_line``, a movable vertical InfiniteLine).
    ``set_trim_line(seconds)`` moves it without emitting.
    Items: ``curve`` (PlotDataItem of x(t), peak-decimated, clipped to view), ``center_line``,
    ``band_star_upper``/``band_star_lower`` (c ± L*), ``band_star_star_upper``/``band_star_star_lower``
    (c ± L**) (horizontal InfiniteLines; ``.value()`` is the y), ``beyond_star`` (ScatterPlotItem of
    samples with |x − c| > L*), ``beyond_star_star_only`` (L** < |x − c| <= L*), ``highlight_total``
    (samples with |x − c| > L**), ``highlight_drawn``, ``highlight_capped`` (True when more than
    ``max_highlight`` exist; then an even subset is drawn and the plot's tooltip says so),
    ``trim_region`` (LinearRegionItem [0, trim_start]), ``excluded_regions`` (list of
    LinearRegionItem), ``dead_zone_upper``/``dead_zone_lower`` (QGraphicsRectItems shading the
    zone between the bands), ``vline``/``hline`` (crosshair), ``readout`` (QLabel above the plot:
    "t = 01:23:45.6 (elapsed)   x = 0.0123°   nearest sample: …"; ``readout_text(t, y)`` builds it),
    ``time_axis`` (TimeAxisItem), ``legend``.
    Large series: one PlotDataItem with ``setDownsampling(auto=True, method="peak")`` and
    ``setClipToView(True)`` after it is added, a width-1 cosmetic pen, no symbols,
    ``skipFiniteCheck=True`` (the analysis drops non-finite samples), and one min/max pair per
    pixel column (see ``_one_chunk_per_pixel``): 4.32 M samples repaint in ~20-30 ms offscreen.
``HistogramPlot``
    ``set_result(run_result | None, settings)``. ``bars`` (step curve), ``hist_edges``,
    ``hist_density`` (normalised by all n samples, so the integral is the fraction inside the
    shown range), ``n_outside``, ``model_curve`` (composition_pdf of the fitted model, centred at
    x̄), ``normal_curve`` (normal with x̄ and s), vertical InfiniteLines ``center_line``,
    ``band_star_upper``/``_lower``, ``band_star_star_upper``/``_lower``.
``HeadingsPlot``
    ``set_result(run_result | None, settings)``, ``set_time_mode(mode)``. ``ts_curve``,
    ``rs_curve`` (NaN breaks at 0/360° wraps and excluded intervals), ``time_axis``.
``QQPlot``
    ``set_result(run_result | None, settings)``. ``points`` (PlotDataItem: x = model quantile,
    y = sample quantile of x − x̄, at most ``MAX_QQ_POINTS``), ``identity_line``,
    ``model_quantiles``, ``sample_quantiles`` (arrays).
``OverviewPlot``
    ``set_trial(trial | None)``. ``run_names``, ``verdict_labels`` (TextItems), ``verdict_texts()``
    (their strings, e.g. ["GOOD", "UNDECIDED", "BAD"]), ``bars`` (σ̂_TS per run), ``error_bars``,
    ``center_points``, ``sigma_max_line``, ``k_sigma_upper``/``k_sigma_lower`` (± K_TS·σ_max),
    ``legend`` (in its own layout column right of the view). With more than 8 runs the verdict
    labels turn vertical.
``OCPlot``
    The operating characteristic (issue 11): ``set_curves(ratios, criterion5, combined=None, *, nu,
    marks, title, text)`` draws ``c5_curves`` (solid, closed form) and ``mc_curves`` (dashed with
    markers, Monte Carlo) per Verdict; ``curve_data`` holds what is drawn ({"criterion5"|"combined":
    {Verdict: (x, y)}}), ``marks`` the labelled vertical lines, ``norm_line`` σ_TS = σ_max,
    ``legend`` (own column right of the view; the replica count in its text), ``readout`` the
    sentence above.
``DecisionRiskPlot(OCPlot)``
    The "Decision risk" tab: ``set_result(run_result, settings)``, ``set_trial(trial)``; radio
    buttons ``show_run`` / ``show_worst`` (the worst case is ``trial.worst.risk_run``); ``shown``
    (the RunResult drawn), ``estimate_line`` (σ̂_TS/σ_max), ``upper_line`` (sigma_ts_upper/σ_max),
    ``message`` (the plain text shown instead of the plot when the risk is off).
``PlotPanel(QTabWidget)``
    Tabs "Differences", "Histogram", "Headings", "Q-Q", "Overview", "Decision risk", "Noise"
    (ui.noise_plot); attributes ``differences``, ``histogram``, ``headings``, ``qq``, ``overview``,
    ``risk``, ``noise``; ``noise_updated()`` redraws the Noise tab once the noise has arrived.
    ``set_result(run_result | None, settings)`` (the Differences, Decision risk and current tabs
    update at once; other hidden tabs when first shown — ``refresh_all()`` forces them),
    ``set_trial(trial | None)``, ``set_time_mode(mode)``, ``current_plot()``,
    ``save_png(path, width=None)`` (the current tab's plot).
    Signal ``trim_region_changed(float)`` (forwarded from the Differences tab). Switching between
    the Differences and Headings tabs carries the visible time interval over.

Empty states: ``set_result(None, …)`` shows "No run selected"; a result without ``series`` (not
loaded) still draws its band lines and says "samples not loaded".
"""

from __future__ import annotations

import dataclasses
import math
import os
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Signal

from ..analysis.kfactor import composition_pdf, composition_ppf
from ..analysis.method import run_title
from ..analysis.results import RunResult, TrialResult, Verdict
from ..analysis.settings import Settings
from .plots_common import (
    COLORS,
    MAX_HIGHLIGHT_POINTS,
    OKABE_ITO,
    TIME_MODES,
    VERDICT_COLORS,
    VERDICT_SYMBOLS,
    TimeAxisItem,
    TimeMode,
    add_legend,
    break_wraps,
    brush,
    even_subset,
    fmt_count,
    fmt_value,
    format_elapsed,
    gap_connect,
    is_non_decreasing,
    pen,
    qcolor,
    save_pixmap_atomic,
    unit_symbol,
)

__all__ = [
    "MAX_HIGHLIGHT_POINTS",
    "MAX_QQ_POINTS",
    "DecisionRiskPlot",
    "DifferencePlot",
    "HeadingsPlot",
    "HistogramPlot",
    "OCPlot",
    "OverviewPlot",
    "PlotPanel",
    "QQPlot",
]

MAX_QQ_POINTS = 2000
_LABEL_FILL = (255, 255, 255, 235)  # behind line labels, so they read over the dense trace
_MODEL_NAMES = {"normal": "N", "uniform": "U"}


def _line_label_opts(color: str, position: float, above: bool) -> dict[str, Any]:
    # Both anchors equal: the label stays on its chosen side of the line whatever the view
    # (pyqtgraph would otherwise flip it when the line crosses the view's middle, and the labels
    # of two close lines would collide).
    anchor = (1.0, 1.0) if above else (1.0, 0.0)
    return {"position": position, "color": color, "fill": _LABEL_FILL, "anchors": [anchor, anchor]}


def _vline_label_opts(color: str, position: float, right: bool = True) -> dict[str, Any]:
    # Labels of the upper limits to the right, of the lower ones to the left: away from the bulk.
    anchor = (0.0, 0.5) if right else (1.0, 0.5)
    return {"position": position, "color": color, "fill": _LABEL_FILL, "anchors": [anchor, anchor]}


# Per-result arrays the difference plot needs beyond the result itself (sorted times, the samples
# to mark, the data range): computed once, on the analysis worker thread when the window asks
# (prepare_difference_data), so that selecting a run of millions of samples only draws.
_PREPARED: dict[int, tuple[weakref.ref[RunResult], dict[str, Any]]] = {}  # dropped with the result


def _prepared(r: RunResult) -> dict[str, Any]:
    """The plot-data cache of one result (created on first use, freed with the result)."""
    key = id(r)
    hit = _PREPARED.get(key)
    if hit is not None and hit[0]() is r:
        return hit[1]
    cache: dict[str, Any] = {}
    _PREPARED[key] = (weakref.ref(r), cache)
    weakref.finalize(r, _PREPARED.pop, key, None)
    return cache


def _sorted_series(r: RunResult) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    s = r.series
    assert s is not None
    t, x, ts, rs = s.t, s.x, s.ts, s.rs
    from ..analysis import memo

    if not memo.derived(x, "t_sorted", lambda: is_non_decreasing(t)):
        # clipToView bisects t; a stable sort keeps the drawing right for unsorted input.
        order = np.argsort(t, kind="stable")
        t, x, ts, rs = t[order], x[order], ts[order], rs[order]
    return t, x, ts, rs


_BLOCK = 1 << 16


def prepare_difference_data(r: RunResult) -> dict[str, Any] | None:
    """Sorted (t, x), the indices of the samples beyond L** (split at L*) and the data range."""
    if r.series is None or r.series.t.size == 0:
        return None
    cache = _prepared(r)
    if "difference" not in cache:
        t, x, _, _ = _sorted_series(r)
        c6 = r.criterion6
        l_outer, l_inner = max(c6.limit_star, c6.limit_star_star), min(c6.limit_star, c6.limit_star_star)
        from ..analysis.method import beyond_band

        # the samples criterion (6) counted, when the analysis kept them (a change of the norms)
        idx = beyond_band(x, c6.center, l_inner) if x is r.series.x else None
        if idx is not None:
            outer = np.abs(np.subtract(x[idx], c6.center)) > l_outer
        else:
            # |x - c| by blocks: the few samples beyond the inner band, without a full-size copy of
            # x (35 MB of fresh memory on a 12 h run, while the window waits for its plots)
            idx_parts, outer_parts = [], []
            for i in range(0, x.size, _BLOCK):
                dev = np.subtract(x[i : i + _BLOCK], c6.center)
                np.abs(dev, out=dev)
                j = np.flatnonzero(dev > l_inner)
                idx_parts.append(j + i)
                outer_parts.append(dev[j] > l_outer)
            idx = np.concatenate(idx_parts) if idx_parts else np.zeros(0, dtype=np.intp)
            outer = np.concatenate(outer_parts) if outer_parts else np.zeros(0, dtype=bool)
        from ..analysis import memo

        # the data range depends on the samples only: kept with them for the next norms
        x_lo, x_hi = memo.derived(x, "range", lambda: (float(x.min()), float(x.max())))
        cache["difference"] = {
            "t": t,
            "x": x,
            "idx": idx,
            "outer": outer,
            "x_lo": x_lo,
            "x_hi": x_hi,
        }
    return cache["difference"]


def prepare_heading_data(r: RunResult) -> dict[str, Any] | None:
    """Both headings with the wrap jumps (and excluded intervals) broken, ready to draw."""
    if r.series is None or r.series.t.size == 0:
        return None
    cache = _prepared(r)
    if "headings" not in cache:
        t, _, ts, rs = _sorted_series(r)
        excl = r.preprocessing.excluded
        cache["headings"] = {"ts": break_wraps(t, ts, excl), "rs": break_wraps(t, rs, excl)}
    return cache["headings"]


def _trim_region() -> pg.LinearRegionItem:
    reg = pg.LinearRegionItem(
        (0.0, 0.0), movable=False, brush=brush(OKABE_ITO["grey"], 55), pen=pen(OKABE_ITO["grey"], 1)
    )
    reg.setZValue(-20)
    # Horizontal text just right of t = 0, under the legend: the trimmed interval holds no samples, so
    # the label never hides data (legends sit at the top left, the trim handle's label at the bottom).
    pg.InfLineLabel(
        reg.lines[0],
        "trimmed (stabilization)",
        position=0.78,
        anchors=[(0, 0.5), (0, 0.5)],
        color="#333333",
        fill=_LABEL_FILL,
    )
    return reg


def _excluded_region(a: float, b: float) -> pg.LinearRegionItem:
    reg = pg.LinearRegionItem(
        (a, b),
        movable=False,
        brush=brush(OKABE_ITO["reddish_purple"], 45),
        pen=pen(OKABE_ITO["reddish_purple"], 1),
    )
    # Above the curve: the interval holds no samples, so the shading hides nothing and its label,
    # written down the inside of its left edge, stays readable over a dense trace.
    reg.setZValue(5)
    pg.InfLineLabel(
        reg.lines[0],
        "excluded",
        position=0.97,
        rotateAxis=(1, 0),
        anchors=[(1, 0), (1, 0)],
        color="#6b2f55",
        fill=_LABEL_FILL,
    )
    return reg


def _one_chunk_per_pixel(item: pg.PlotDataItem) -> None:
    """Peak decimation to one min/max pair per pixel column instead of pyqtgraph's five.

    With method="peak" every chunk already draws its minimum and maximum, so one chunk per pixel
    keeps the full envelope on screen; the default of five makes ten vertical strokes per
    pixel, which costs about three times the paint time on a 4 M-sample series for the same
    picture. "autoDownsampleFactor" is a PlotDataItem option without a setter in pyqtgraph 0.14.
    """
    if "autoDownsampleFactor" in item.opts:
        item.opts["autoDownsampleFactor"] = 1.0


def _legend_proxy_line(p: QtGui.QPen) -> pg.PlotDataItem:
    """An empty curve that only lends its pen to a legend entry (InfiniteLines have no sample)."""
    return pg.PlotDataItem(pen=p)


def _legend_proxy_area(b: QtGui.QBrush) -> pg.BarGraphItem:
    return pg.BarGraphItem(x=[0.0], height=[0.0], width=0.0, brush=b, pen=pg.mkPen(None))


class _PlotBase(QtWidgets.QWidget):
    """A PlotWidget with an optional one-line read-out above it; PNG export."""

    def __init__(
        self,
        parent: QtWidgets.QWidget | None = None,
        *,
        axis_items: dict[str, pg.AxisItem] | None = None,
        with_readout: bool = False,
    ) -> None:
        super().__init__(parent)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.setSpacing(2)
        self.readout = QtWidgets.QLabel(" ")
        self.readout.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
        self.readout.setVisible(with_readout)
        layout.addWidget(self.readout)
        self.plot_widget = pg.PlotWidget(axisItems=axis_items or {})
        self.plot_item: pg.PlotItem = self.plot_widget.getPlotItem()
        self.plot_item.showGrid(x=True, y=True, alpha=0.18)
        self.plot_item.hideButtons()
        for name in ("left", "bottom"):
            # No "(x0.001)" scale factors: the unit is in the label and values stay as they are.
            self.plot_item.getAxis(name).enableAutoSIPrefix(
                False
            )  # the "A" autorange button overlaps the axis labels in PNGs
        layout.addWidget(self.plot_widget, 1)
        self._result: RunResult | None = None
        self._settings: Settings | None = None

    def _add_legend(self, below: bool = False, **kwargs: Any) -> pg.LegendItem:
        return add_legend(self.plot_item, below, **kwargs)

    # Items that must not appear in an exported picture (crosshair etc.).
    def _transient_items(self) -> list[QtWidgets.QGraphicsItem]:
        return []

    def grab_plot(self) -> QtGui.QPixmap:
        """The plot as shown (without the read-out line and the crosshair)."""
        hidden = [it for it in self._transient_items() if it.isVisible()]
        for it in hidden:
            it.setVisible(False)
        try:
            return self.plot_widget.grab()
        finally:
            for it in hidden:
                it.setVisible(True)

    def save_png(self, path: str | os.PathLike[str], width: int | None = None) -> Path:
        """Save the plot as PNG (atomically). Without `width` the picture has the widget's size
        (times the screen's device pixel ratio); with it, the scene is re-rendered at that width."""
        if width is None:
            return save_pixmap_atomic(self.grab_plot(), path)
        from pyqtgraph.exporters import ImageExporter

        hidden = [it for it in self._transient_items() if it.isVisible()]
        for it in hidden:
            it.setVisible(False)
        try:
            exporter = ImageExporter(self.plot_item)
            exporter.parameters()["width"] = int(width)
            image = exporter.export(toBytes=True)
        finally:
            for it in hidden:
                it.setVisible(True)
        return save_pixmap_atomic(image, path)

    def _clear_title(self, text: str) -> None:
        self.plot_item.setTitle(f"<span style='color:#555'>{text}</span>", size="10pt")


# --------------------------------------------------------------------------------------------
# Differences
# --------------------------------------------------------------------------------------------


class DifferencePlot(_PlotBase):
    """x(t) with the center c, the bands (*) c ± L* and (**) c ± L**, out-of-band samples, the
    trimmed and excluded intervals, a crosshair read-out and a draggable stabilization trim."""

    trim_region_changed = Signal(float)

    def __init__(
        self, parent: QtWidgets.QWidget | None = None, *, max_highlight: int = MAX_HIGHLIGHT_POINTS
    ) -> None:
        self.time_axis = TimeAxisItem("bottom")
        super().__init__(parent, axis_items={"bottom": self.time_axis}, with_readout=True)
        self.max_highlight = int(max_highlight)
        pi = self.plot_item
        self._unit = "deg"
        self._t = np.empty(0)
        self._x = np.empty(0)
        self._epoch0: float | None = None
        self._time_mode: TimeMode = "elapsed"

        # Shaded intervals first, so the data draws over them.
        self.trim_region = _trim_region()
        pi.addItem(self.trim_region, ignoreBounds=True)
        self.excluded_regions: list[pg.LinearRegionItem] = []

        # The zone between the bands (**) and (*): samples there count in n++ but not in n+.
        # Plain QGraphicsRectItems in data coordinates, not LinearRegionItems: they are painted
        # in C++ and cost nothing per zoom/pan step (each LinearRegionItem brings two InfiniteLines
        # whose Python geometry updates run on every view change).
        self._dead_zone_y = (0.0, 0.0)
        self.dead_zone_upper = QtWidgets.QGraphicsRectItem()
        self.dead_zone_lower = QtWidgets.QGraphicsRectItem()
        for r in (self.dead_zone_upper, self.dead_zone_lower):
            r.setBrush(brush(OKABE_ITO["yellow"], 70))
            r.setPen(pg.mkPen(None))
            r.setZValue(-15)
            pi.addItem(r, ignoreBounds=True)

        # The series: thin cosmetic pen, no symbols, no finite check (the analysis drops
        # non-finite samples). Decimation and clipping are switched on after the item is in the
        # plot, as pyqtgraph 0.14 expects (clipToView in the constructor raises with PySide6 6.12).
        self.curve = pg.PlotDataItem(
            pen=pen("trace", 1), skipFiniteCheck=True, antialias=False, name="x = φ − φ_ref"
        )
        pi.addItem(self.curve)
        self.curve.setDownsampling(auto=True, method="peak")
        self.curve.setClipToView(True)
        _one_chunk_per_pixel(self.curve)

        self.center_line = pg.InfiniteLine(
            angle=0,
            pen=pen("center", 1.5),
            label="c",
            labelOpts=_line_label_opts(COLORS["center"], 0.99, True),
        )
        p_star = pen("band_star", 2)
        p_star2 = pen("band_star_star", 2, "dash")
        self.band_star_upper = pg.InfiniteLine(
            angle=0, pen=p_star, label="(*)", labelOpts=_line_label_opts(COLORS["band_star"], 0.99, True)
        )
        self.band_star_lower = pg.InfiniteLine(
            angle=0, pen=p_star, label="(*)", labelOpts=_line_label_opts(COLORS["band_star"], 0.99, False)
        )
        self.band_star_star_upper = pg.InfiniteLine(
            angle=0,
            pen=p_star2,
            label="(**)",
            labelOpts=_line_label_opts(COLORS["band_star_star_text"], 0.99, False),
        )
        self.band_star_star_lower = pg.InfiniteLine(
            angle=0,
            pen=p_star2,
            label="(**)",
            labelOpts=_line_label_opts(COLORS["band_star_star_text"], 0.99, True),
        )
        for ln in self._band_lines():
            # Above the marks (z 20): a line's label is its child and can only draw as high as it.
            ln.setZValue(22)
            pi.addItem(ln, ignoreBounds=True)

        self.beyond_star_star_only = pg.ScatterPlotItem(
            size=6,
            symbol="t1",
            pen=pen("beyond_star_star", 1),
            brush=brush("beyond_star_star", 200),
            name="L** < |x − c| ≤ L*",
        )
        self.beyond_star = pg.ScatterPlotItem(
            size=6, symbol="o", pen=pen("black", 0.8), brush=brush("beyond_star", 230), name="|x − c| > L*"
        )
        for sc in (self.beyond_star_star_only, self.beyond_star):
            sc.setZValue(20)
            pi.addItem(sc)
        self.highlight_total = 0
        self.highlight_drawn = 0
        self.highlight_capped = False

        self.trim_line = pg.InfiniteLine(
            angle=90,
            movable=True,
            pen=pen(OKABE_ITO["black"], 2, "dashdot"),
            hoverPen=pen(OKABE_ITO["blue"], 3),
            label="trim",
            labelOpts={"position": 0.06, "color": "#000", "fill": _LABEL_FILL, "movable": False},
        )
        self.trim_line.setZValue(25)
        self.trim_line.setToolTip("Drag to change the stabilization trim (the run is re-analysed on release)")
        self.trim_line.sigPositionChanged.connect(self._on_trim_moving)
        self.trim_line.sigPositionChangeFinished.connect(self._on_trim_finished)
        pi.addItem(self.trim_line, ignoreBounds=True)

        self.vline = pg.InfiniteLine(angle=90, movable=False, pen=pen("crosshair", 1, "dot"))
        self.hline = pg.InfiniteLine(angle=0, movable=False, pen=pen("crosshair", 1, "dot"))
        for ln in (self.vline, self.hline):
            ln.setZValue(30)
            ln.setVisible(False)
            pi.addItem(ln, ignoreBounds=True)
        self.plot_widget.scene().sigMouseMoved.connect(self._on_mouse_moved)
        self.plot_widget.viewport().installEventFilter(self)  # to hide the crosshair on leave

        legend = self._add_legend(below=True, colCount=4)
        legend.addItem(self.curve, "x = φ − φ_ref")
        legend.addItem(self.beyond_star, "beyond (*): |x − c| > L*")
        legend.addItem(self.beyond_star_star_only, "beyond (**) only")
        legend.addItem(_legend_proxy_line(pen("center", 1.5)), "center c")
        legend.addItem(_legend_proxy_line(p_star), "(*) c ± L*")
        legend.addItem(_legend_proxy_line(p_star2), "(**) c ± L**")
        legend.addItem(_legend_proxy_area(brush(OKABE_ITO["yellow"], 110)), "between (**) and (*)")
        self.legend = legend
        self.plot_item.setLabel("left", "x = φ − φ_ref [°]")
        self.plot_item.setLabel("bottom", self.time_axis.label_text())
        # The initial view keeps room for the band labels: they sit right of the last sample and
        # inside the view, never on the data nor cut off by its edge. Refitted when the view is
        # resized, until the user zooms or pans.
        self._fit: tuple[float, float, float, float] | None = None
        pi.vb.sigResized.connect(self._refit)
        pi.vb.sigRangeChangedManually.connect(self._stop_fitting)
        self.set_result(None, None)

    def _stop_fitting(self, *_: Any) -> None:
        self._fit = None

    def _refit(self, *_: Any) -> None:
        if self._fit is not None:
            self._apply_fit(*self._fit)

    def _apply_fit(self, t0: float, t1: float, y_lo: float, y_hi: float) -> None:
        """Show [t0, t1] x [y_lo, y_hi] plus margins, in pixels, for the labels of the lines."""
        vb = self.plot_item.vb
        w_px, h_px = max(vb.width(), 1.0), max(vb.height(), 1.0)
        labels = [ln.label for ln in self._band_lines() if ln.isVisible() and ln.label is not None]
        label_w = max((lab.boundingRect().width() for lab in labels), default=0.0) + 8.0
        label_h = max((lab.boundingRect().height() for lab in labels), default=0.0) + 2.0
        span_t = max(t1 - t0, 1e-9)
        # The labels' column right of the data: at most 40 % of the view (a narrow plot keeps its data).
        frac = min((label_w + 0.01 * w_px) / w_px, 0.4)  # (the labels end at 0.99 of the width)
        x_hi = t1 + span_t * frac / (1.0 - frac)
        x_lo = t0 - 0.01 * span_t
        lines = [ln.value() for ln in self._band_lines() if ln.isVisible()]
        top, bottom = max([*lines, y_hi]), min([*lines, y_lo])
        # Room above the highest line and below the lowest for a label's height (at most a third each).
        frac_y = min(label_h / h_px, 0.33)
        span_y = max(top - bottom, 1e-12) / (1.0 - 2.0 * frac_y)
        lo = min(y_lo, bottom - frac_y * span_y)
        hi = max(y_hi, top + frac_y * span_y)
        self.plot_item.setRange(xRange=(x_lo, x_hi), yRange=(lo, hi), padding=0.0)

    def _band_lines(self) -> tuple[pg.InfiniteLine, ...]:
        return (
            self.center_line,
            self.band_star_upper,
            self.band_star_lower,
            self.band_star_star_upper,
            self.band_star_star_lower,
        )

    def _transient_items(self) -> list[QtWidgets.QGraphicsItem]:
        return [self.vline, self.hline]

    @property
    def time_mode(self) -> TimeMode:
        return self.time_axis.mode

    def set_time_mode(self, mode: TimeMode) -> None:
        """ "elapsed" (h:mm:ss from the run's first sample) or "clock" (UTC time of day; needs
        ``series.epoch0``, else the axis stays elapsed)."""
        if mode not in TIME_MODES:
            raise ValueError(f"time mode must be 'elapsed' or 'clock', got {mode!r}")
        self._time_mode = mode
        self.time_axis.set_time_mode(mode, self._epoch0)
        self.plot_item.setLabel("bottom", self.time_axis.label_text())

    def set_trim_line(self, seconds: float) -> None:
        """Move the trim line (e.g. from a spin box) without emitting trim_region_changed."""
        with QtCore.QSignalBlocker(self.trim_line):
            self.trim_line.setValue(float(seconds))
        self._on_trim_moving()

    def set_result(self, run_result: RunResult | None, settings: Settings | None) -> None:
        self._result, self._settings = run_result, settings
        self._fit = None
        self._clear_excluded()
        if run_result is None:
            self._show_empty("No run selected")
            return
        r = run_result
        c6 = r.criterion6
        unit = self._unit = r.unit
        c, l1, l2 = c6.center, c6.limit_star, c6.limit_star_star
        sym = unit_symbol(unit)
        self.plot_item.setLabel("left", f"x = φ − φ_ref [{sym}]")
        # Values straight from criterion (6): the window's test compares them with the analysis.
        for ln in self._band_lines():
            ln.setVisible(True)  # first: a hidden line's label ignores setFormat
        self.center_line.setValue(c)
        self.band_star_upper.setValue(c + l1)
        self.band_star_lower.setValue(c - l1)
        self.band_star_star_upper.setValue(c + l2)
        self.band_star_star_lower.setValue(c - l2)
        self.center_line.label.setFormat(f"c = {fmt_value(c, unit)}")
        # The lines sit at c ± L; the labels say so and give L itself.
        self.band_star_upper.label.setFormat(f"(*) c + L*, L* = {fmt_value(l1, unit)}")
        self.band_star_lower.label.setFormat(f"(*) c − L*, L* = {fmt_value(l1, unit)}")
        self.band_star_star_upper.label.setFormat(f"(**) c + L**, L** = {fmt_value(l2, unit)}")
        self.band_star_star_lower.label.setFormat(f"(**) c − L**, L** = {fmt_value(l2, unit)}")
        lo2, hi2 = sorted((l1, l2))
        self._dead_zone_y = (lo2, hi2)
        self._place_dead_zones(0.0, 1.0)

        pre = r.preprocessing
        self.trim_region.setRegion((0.0, pre.trim_start))
        self.trim_region.setVisible(pre.trim_start > 0)
        for a, b in pre.excluded:
            reg = _excluded_region(a, b)
            self.plot_item.addItem(reg, ignoreBounds=True)
            self.excluded_regions.append(reg)

        s = r.series
        title = (
            f"{run_title(r.name)}: <b>{r.verdict.label}</b> — n+ = {fmt_count(c6.n_plus)} beyond (*), "
            f"n++ = {fmt_count(c6.n_plus_plus)} beyond (**), allowed n(1 − P) = {fmt_count(c6.allowed)}"
        )
        if s is None or s.t.size == 0:
            self._t = self._x = np.empty(0)
            self.curve.clear()
            self._set_highlight(np.empty(0), np.empty(0), np.empty(0), np.empty(0), 0)
            self._epoch0 = None
            self.set_time_mode(self._time_mode)
            self.plot_item.setTitle(title + " (samples not loaded)", size="10pt")
            self.trim_line.setVisible(False)
            self.plot_item.setYRange(c - 1.3 * max(l1, l2), c + 1.3 * max(l1, l2))
            return

        data = prepare_difference_data(r)
        assert data is not None
        t, x = data["t"], data["x"]
        self._t, self._x = t, x
        self._place_dead_zones(min(0.0, float(t[0])), float(t[-1]))
        self._epoch0 = s.epoch0
        self.set_time_mode(self._time_mode)
        self.curve.setData(t, x, connect=gap_connect(t, pre.excluded), skipFiniteCheck=True)

        # Marks: the samples criterion (6) counts in n++ (|x − c| > L**), split at L*.
        l_outer = max(l1, l2)
        idx, outer_all = data["idx"], data["outer"]
        total = int(idx.size)
        pick = even_subset(np.arange(total), self.max_highlight)
        shown, outer = idx[pick], outer_all[pick]
        i_star, i_only = shown[outer], shown[~outer]
        self._set_highlight(t[i_star], x[i_star], t[i_only], x[i_only], total)

        self.trim_line.setVisible(True)
        self.trim_line.setBounds((0.0, max(float(t[-1]), pre.trim_start)))
        self.set_trim_line(pre.trim_start)
        self.plot_item.setTitle(title, size="10pt")

        # Initial view: the whole run from 0 (so the trimmed interval shows) and every sample,
        # but not more than 10 L* away from c, so that one gross error does not squash the bands.
        x_lo, x_hi = data["x_lo"], data["x_hi"]
        span = 10.0 * l_outer
        y_lo = min(max(x_lo, c - span), c - 1.05 * l_outer)
        y_hi = max(min(x_hi, c + span), c + 1.05 * l_outer)
        self._fit = (min(0.0, float(t[0])), float(t[-1]), y_lo, y_hi)
        self._apply_fit(*self._fit)
        self.readout.setText(
            f"{fmt_count(r.n)} samples, x̄ = {fmt_value(r.mean, unit)}, s = {fmt_value(r.std, unit)} — "
            "move the mouse over the plot for a read-out"
        )

    def _place_dead_zones(self, t0: float, t1: float) -> None:
        """Span the (**)-(*) zones far beyond the run, so that panning never shows their ends."""
        c = self.center_line.value()
        lo2, hi2 = self._dead_zone_y
        span = 10.0 * (t1 - t0) + 1.0
        x0, width = t0 - span, (t1 - t0) + 2.0 * span
        self.dead_zone_upper.setRect(QtCore.QRectF(x0, c + lo2, width, hi2 - lo2))
        self.dead_zone_lower.setRect(QtCore.QRectF(x0, c - hi2, width, hi2 - lo2))
        self.dead_zone_upper.setVisible(hi2 > lo2)
        self.dead_zone_lower.setVisible(hi2 > lo2)

    def _set_highlight(
        self, t_star: np.ndarray, x_star: np.ndarray, t_only: np.ndarray, x_only: np.ndarray, total: int
    ) -> None:
        self.beyond_star.setData(x=t_star, y=x_star)
        self.beyond_star_star_only.setData(x=t_only, y=x_only)
        self.highlight_total = total
        self.highlight_drawn = int(t_star.size + t_only.size)
        self.highlight_capped = self.highlight_drawn < total
        if self.highlight_capped:
            self.plot_widget.setToolTip(
                f"{fmt_count(total)} samples lie beyond the band (**); only "
                f"{fmt_count(self.highlight_drawn)} of them, evenly spread over the run, are marked."
            )
        else:
            self.plot_widget.setToolTip("")

    def _show_empty(self, text: str) -> None:
        self._t = self._x = np.empty(0)
        self.curve.clear()
        self._set_highlight(np.empty(0), np.empty(0), np.empty(0), np.empty(0), 0)
        for ln in (*self._band_lines(), self.trim_line, self.vline, self.hline):
            ln.setVisible(False)
        for item in (self.trim_region, self.dead_zone_upper, self.dead_zone_lower):
            item.setVisible(False)
        self._epoch0 = None
        self.set_time_mode(self._time_mode)
        self._clear_title(text)
        self.readout.setText(" ")

    def _clear_excluded(self) -> None:
        for reg in self.excluded_regions:
            self.plot_item.removeItem(reg)
        self.excluded_regions = []

    def _on_trim_moving(self) -> None:
        v = float(self.trim_line.value())
        self.trim_line.label.setFormat(f"trim {format_elapsed(v)}")
        if self._result is not None:
            # Live feedback while dragging; the analysis is redone by the window on release.
            self.trim_region.setRegion((0.0, v))
            self.trim_region.setVisible(v > 0)

    def _on_trim_finished(self) -> None:
        self.trim_region_changed.emit(max(0.0, float(self.trim_line.value())))

    def _on_mouse_moved(self, scene_pos: QtCore.QPointF) -> None:
        vb = self.plot_item.vb
        if self._result is None or not vb.sceneBoundingRect().contains(scene_pos):
            return
        p = vb.mapSceneToView(scene_pos)
        t, y = float(p.x()), float(p.y())
        self.vline.setPos(t)
        self.hline.setPos(y)
        self.vline.setVisible(True)
        self.hline.setVisible(True)
        self.readout.setText(self.readout_text(t, y))

    def eventFilter(self, obj: QtCore.QObject, event: QtCore.QEvent) -> bool:
        if event.type() == QtCore.QEvent.Type.Leave and obj is self.plot_widget.viewport():
            self.vline.setVisible(False)
            self.hline.setVisible(False)
        return super().eventFilter(obj, event)

    def readout_text(self, t: float, y: float) -> str:
        """The crosshair read-out for the cursor at (t, y), plus the nearest sample."""
        unit = self._unit
        if self.time_mode == "clock":
            ts = (
                f"t = {self.time_axis.format_time(t, 1, with_date=True)} UTC (elapsed {format_elapsed(t, 1)})"
            )
        else:
            ts = f"t = {format_elapsed(t, 1)} (elapsed)"
        text = f"{ts}   x = {fmt_value(y, unit)}"
        if self._t.size:
            i = int(np.searchsorted(self._t, t))
            i = min(max(i, 0), self._t.size - 1)
            if i > 0 and abs(self._t[i - 1] - t) <= abs(self._t[i] - t):
                i -= 1
            text += (
                f"   <span style='color:#555'>nearest sample: t = {format_elapsed(float(self._t[i]), 2)}, "
                f"x = {fmt_value(float(self._x[i]), unit)}</span>"
            )
        return text


# --------------------------------------------------------------------------------------------
# Histogram
# --------------------------------------------------------------------------------------------


class HistogramPlot(_PlotBase):
    """Density histogram of x with the fitted composition model, a normal for comparison and the
    band limits c ± L*, c ± L**."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        pi = self.plot_item
        legend = self._add_legend(colCount=2)
        self.bars = pg.PlotDataItem(
            stepMode="center",
            fillLevel=0,
            fillBrush=brush("hist", 110),
            pen=pen(OKABE_ITO["blue"], 1),
            name="histogram of x (density)",
        )
        pi.addItem(self.bars)
        self.model_curve = pg.PlotDataItem(pen=pen("model", 2.5), name="fitted model")
        self.normal_curve = pg.PlotDataItem(pen=pen("normal", 1.5, "dash"), name="normal (x̄, s)")
        pi.addItem(self.model_curve)
        pi.addItem(self.normal_curve)
        self.center_line = pg.InfiniteLine(angle=90, pen=pen("center", 1.2, "dot"))
        p_star = pen("band_star", 2)
        p_star2 = pen("band_star_star", 2, "dash")
        self.band_star_upper = pg.InfiniteLine(
            angle=90, pen=p_star, label="(*) +L*", labelOpts=_vline_label_opts(COLORS["band_star"], 0.45)
        )
        self.band_star_lower = pg.InfiniteLine(
            angle=90,
            pen=p_star,
            label="(*) −L*",
            labelOpts=_vline_label_opts(COLORS["band_star"], 0.45, False),
        )
        self.band_star_star_upper = pg.InfiniteLine(
            angle=90,
            pen=p_star2,
            label="(**) +L**",
            labelOpts=_vline_label_opts(COLORS["band_star_star_text"], 0.37),
        )
        self.band_star_star_lower = pg.InfiniteLine(
            angle=90,
            pen=p_star2,
            label="(**) −L**",
            labelOpts=_vline_label_opts(COLORS["band_star_star_text"], 0.37, False),
        )
        for ln in self._band_lines():
            ln.setZValue(10)
            pi.addItem(ln, ignoreBounds=True)
        legend.addItem(_legend_proxy_line(pen("center", 1.2, "dot")), "center c")
        legend.addItem(_legend_proxy_line(p_star), "(*) c ± L*")
        legend.addItem(_legend_proxy_line(p_star2), "(**) c ± L**")
        self.legend = legend
        self.hist_edges = np.empty(0)
        self.hist_density = np.empty(0)
        self.n_outside = 0
        pi.setLabel("left", "probability density [1/°]")
        pi.setLabel("bottom", "x = φ − φ_ref [°]")
        self.set_result(None, None)

    def _band_lines(self) -> tuple[pg.InfiniteLine, ...]:
        return (
            self.center_line,
            self.band_star_upper,
            self.band_star_lower,
            self.band_star_star_upper,
            self.band_star_star_lower,
        )

    def set_result(self, run_result: RunResult | None, settings: Settings | None) -> None:
        self._result, self._settings = run_result, settings
        r = run_result
        if r is None or settings is None or r.series is None or r.series.x.size == 0:
            self.bars.clear()
            self.model_curve.clear()
            self.normal_curve.clear()
            self.hist_edges = np.empty(0)
            self.hist_density = np.empty(0)
            self.n_outside = 0
            for ln in self._band_lines():
                ln.setVisible(r is not None)
            self._clear_title("No run selected" if r is None else f"{run_title(r.name)}: samples not loaded")
            return
        x = r.series.x
        unit, sym = r.unit, unit_symbol(r.unit)
        c6 = r.criterion6
        c, l1, l2 = c6.center, c6.limit_star, c6.limit_star_star
        mean, std, n = r.mean, r.std, x.size

        # Display range: the bulk of the data (x̄ ± 5 s) and the bands; rarer samples are
        # counted in the title rather than stretching the axis.
        l_out = max(l1, l2)
        spread = std if std > 0 else max(l_out, 1e-12)
        lo = min(mean - 5.0 * spread, c - 1.2 * l_out)
        hi = max(mean + 5.0 * spread, c + 1.2 * l_out)
        width_scott = 3.49 * spread * n ** (-1.0 / 3.0)  # Scott's rule, from the analysed s
        nbins = int(np.clip(round((hi - lo) / width_scott), 30, 240))
        counts, edges = np.histogram(x, bins=nbins, range=(lo, hi))
        density = counts / (n * np.diff(edges))  # over all n: integral = fraction shown
        self.hist_edges, self.hist_density = edges, density
        self.n_outside = int(n - counts.sum())
        self.bars.setData(edges, density)

        e = settings.effective()
        grid = np.linspace(lo, hi, 801)
        model_name = f"{_MODEL_NAMES[settings.ts_model]}∗{_MODEL_NAMES[settings.rs_model]}"
        sig_ts, sig_ref = r.sigma_ts, e.sigma_ref
        y_max = float(density.max()) if density.size else 1.0
        if math.hypot(sig_ts, sig_ref) > 0:
            model = composition_pdf(grid - mean, settings.ts_model, sig_ts, settings.rs_model, sig_ref)
            self.model_curve.setData(grid, model)
            y_max = max(y_max, float(np.max(model)))
        else:
            self.model_curve.clear()
        self.legend.getLabel(self.model_curve).setText(
            f"fitted model {model_name} at x̄: est. σ_TS = {fmt_value(sig_ts, unit)}, "
            f"σ_ref = {fmt_value(sig_ref, unit)}"
        )
        if std > 0:
            normal = composition_pdf(grid - mean, "normal", std, "normal", 0.0)
            self.normal_curve.setData(grid, normal)
            y_max = max(y_max, float(np.max(normal)))
        else:
            self.normal_curve.clear()
        self.legend.getLabel(self.normal_curve).setText(
            f"normal: x̄ = {fmt_value(mean, unit)}, s = {fmt_value(std, unit)}"
        )

        self.center_line.setValue(c)
        self.band_star_upper.setValue(c + l1)
        self.band_star_lower.setValue(c - l1)
        self.band_star_star_upper.setValue(c + l2)
        self.band_star_star_lower.setValue(c - l2)
        for ln in self._band_lines():
            ln.setVisible(True)
        self.plot_item.setLabel("left", f"probability density [1/{sym}]")
        self.plot_item.setLabel("bottom", f"x = φ − φ_ref [{sym}]")
        title = f"{run_title(r.name)}: {fmt_count(n)} samples, {nbins} bins"
        if self.n_outside:
            title += f"; {fmt_count(self.n_outside)} outside the shown range"
        self.plot_item.setTitle(title, size="10pt")
        # Headroom above the peak for the legend.
        self.plot_item.setRange(xRange=(lo, hi), yRange=(0.0, 1.45 * y_max), padding=0.0)


# --------------------------------------------------------------------------------------------
# Headings
# --------------------------------------------------------------------------------------------


class HeadingsPlot(_PlotBase):
    """φ (TS) and φ_ref (RS) over time, 0-360°, decimated; no vertical strokes at the 0/360 wrap; the
    heading axis fits the data."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        self.time_axis = TimeAxisItem("bottom")
        super().__init__(parent, axis_items={"bottom": self.time_axis})
        pi = self.plot_item
        self._add_legend()
        # The two headings differ by a fraction of a degree, so one line would hide the other: the
        # RS is a wide light band underneath, the TS a thin dark line on top, inside it.
        self.ts_curve = pg.PlotDataItem(pen=pen("trace", 1), connect="finite", antialias=False, name="TS")
        self.rs_curve = pg.PlotDataItem(
            pen=pen("trace2", 4, alpha=150), connect="finite", antialias=False, name="RS"
        )
        self.rs_curve.setZValue(-1)
        self._rs_generation = 0
        self.rs_pending = False  # True between set_result and the RS curve's (deferred) update
        for cv in (self.ts_curve, self.rs_curve):
            pi.addItem(cv)
            cv.setDownsampling(auto=True, method="peak")
            cv.setClipToView(True)
            _one_chunk_per_pixel(cv)
        self.trim_region = _trim_region()
        pi.addItem(self.trim_region, ignoreBounds=True)
        self.excluded_regions: list[pg.LinearRegionItem] = []
        self._epoch0: float | None = None
        self._time_mode: TimeMode = "elapsed"
        pi.setLabel("left", "heading [°]")
        pi.setLabel("bottom", self.time_axis.label_text())
        self.set_result(None, None)

    @property
    def time_mode(self) -> TimeMode:
        return self.time_axis.mode

    def set_time_mode(self, mode: TimeMode) -> None:
        if mode not in TIME_MODES:
            raise ValueError(f"time mode must be 'elapsed' or 'clock', got {mode!r}")
        self._time_mode = mode
        self.time_axis.set_time_mode(mode, self._epoch0)
        self.plot_item.setLabel("bottom", self.time_axis.label_text())

    def set_result(self, run_result: RunResult | None, settings: Settings | None) -> None:
        self._result, self._settings = run_result, settings
        r = run_result
        for reg in self.excluded_regions:
            self.plot_item.removeItem(reg)
        self.excluded_regions = []
        self.trim_region.setVisible(r is not None and r.preprocessing.trim_start > 0)
        if r is not None:
            self.trim_region.setRegion((0.0, r.preprocessing.trim_start))
            for a, b in r.preprocessing.excluded:
                reg = _excluded_region(a, b)
                self.plot_item.addItem(reg, ignoreBounds=True)
                self.excluded_regions.append(reg)
        if r is None or r.series is None or r.series.t.size == 0:
            self._rs_generation += 1
            self.rs_pending = False
            self.ts_curve.clear()
            self.rs_curve.clear()
            self._epoch0 = None
            self.set_time_mode(self._time_mode)
            self._clear_title("No run selected" if r is None else f"{run_title(r.name)}: samples not loaded")
            return
        s = r.series
        data = prepare_heading_data(r)
        assert data is not None
        t = data["ts"][0]
        self.ts_curve.setData(*data["ts"], connect="finite")
        # The RS curve in the next turn of the event loop: each setData of a multi-million-sample
        # series with NaN breaks costs pyqtgraph ~60 ms (bounds over the finite values), and two in
        # one go would hold the GUI thread beyond 100 ms.
        self._rs_generation += 1
        gen = self._rs_generation
        self.rs_pending = True

        def set_rs() -> None:
            if gen == self._rs_generation:
                self.rs_curve.setData(*data["rs"], connect="finite")
                self.rs_pending = False

        QtCore.QTimer.singleShot(0, set_rs)
        self._epoch0 = s.epoch0
        self.set_time_mode(self._time_mode)
        self.plot_item.setTitle(f"{run_title(r.name)}: headings of the used samples", size="10pt")
        self.plot_item.setRange(
            xRange=(min(0.0, float(t[0])), float(t[-1])), yRange=heading_y_range(data), padding=0
        )


def heading_y_range(data: dict[str, Any]) -> tuple[float, float]:
    """The headings' extent with a 5 % margin (at least ±0.5°): a ship on 218° fills the plot
    instead of lying as a flat line in a fixed 0-360° frame."""
    lo, hi = np.inf, -np.inf
    for key in ("ts", "rs"):
        y = data[key][1]
        finite = y[np.isfinite(y)]
        if finite.size:
            lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
    if not np.isfinite(lo):
        return 0.0, 360.0
    margin = max(0.05 * (hi - lo), 0.5)
    return lo - margin, hi + margin


# --------------------------------------------------------------------------------------------
# Q-Q
# --------------------------------------------------------------------------------------------


class QQPlot(_PlotBase):
    """Quantiles of x − x̄ against those of the fitted composition model, with the identity."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        pi = self.plot_item
        self._add_legend()
        self.identity_line = pg.PlotDataItem(pen=pen("normal", 1.5, "dash"), name="identity (perfect fit)")
        self.points = pg.PlotDataItem(
            pen=None,
            symbol="o",
            symbolSize=5,
            symbolPen=pen(OKABE_ITO["blue"], 1),
            symbolBrush=brush(OKABE_ITO["sky_blue"], 160),
            name="quantiles",
        )
        pi.addItem(self.identity_line)
        pi.addItem(self.points)
        self.model_quantiles = np.empty(0)
        self.sample_quantiles = np.empty(0)
        pi.setLabel("bottom", "model quantile [°]")
        pi.setLabel("left", "sample quantile of x − x̄ [°]")
        self.set_result(None, None)

    def set_result(self, run_result: RunResult | None, settings: Settings | None) -> None:
        self._result, self._settings = run_result, settings
        r = run_result
        if r is None or settings is None or r.series is None or r.series.x.size < 2:
            self.points.clear()
            self.identity_line.clear()
            self.model_quantiles = self.sample_quantiles = np.empty(0)
            self._clear_title("No run selected" if r is None else f"{run_title(r.name)}: samples not loaded")
            return
        x = r.series.x
        n = x.size
        m = min(MAX_QQ_POINTS, n)
        u = (np.arange(m) + 0.5) / m  # plotting positions, symmetric about 1/2
        # Sample quantiles: exact order statistics from one sort (about 0.1 s for 4 M samples),
        # linearly interpolated at the plotting positions.
        srt = np.sort(x)
        pos = u * (n - 1)
        i0 = np.floor(pos).astype(np.intp)
        i1 = np.minimum(i0 + 1, n - 1)
        frac = pos - i0
        sample_q = srt[i0] + frac * (srt[i1] - srt[i0]) - r.mean

        e = settings.effective()
        sig_ts, sig_ref = r.sigma_ts, e.sigma_ref
        ts_m, rs_m = settings.ts_model, settings.rs_model
        if math.hypot(sig_ts, sig_ref) == 0:
            model_q = np.zeros(m)
        elif ts_m == rs_m == "normal":
            model_q = composition_ppf(u, ts_m, sig_ts, rs_m, sig_ref)
        else:
            # composition_ppf is a root search per point; the model is symmetric, so solve the
            # upper half only and mirror it.
            half = np.flatnonzero(u >= 0.5)
            upper = composition_ppf(u[half], ts_m, sig_ts, rs_m, sig_ref)
            model_q = np.empty(m)
            model_q[half] = upper
            model_q[m - 1 - half] = -upper
        self.model_quantiles, self.sample_quantiles = model_q, sample_q
        self.points.setData(model_q, sample_q)
        # Equal ranges on both axes, so the identity runs at 45° and a departure reads the same in
        # both directions; the view is set by the model's quantiles plus a margin (and by the sample's
        # only when both still fit, otherwise the title counts what lies beyond, e.g. gross errors).
        lim_x = float(max(np.max(np.abs(model_q)), 1e-12))
        lim_y = float(np.max(np.abs(sample_q)))
        lim = lim_y if lim_y <= 1.25 * lim_x else 1.1 * lim_x
        lim = max(lim, lim_x)
        n_beyond = int(np.count_nonzero(np.abs(sample_q) > lim))
        big = float(max(lim_y, lim_x))
        self.identity_line.setData([-big, big], [-big, big])
        unit, sym = r.unit, unit_symbol(r.unit)
        model_name = (
            f"{_MODEL_NAMES[ts_m]}(est. σ_TS = {fmt_value(sig_ts, unit)}) ∗ "
            f"{_MODEL_NAMES[rs_m]}(σ_ref = {fmt_value(sig_ref, unit)})"
        )
        self.plot_item.setLabel("bottom", f"quantile of the fitted model {model_name} [{sym}]")
        self.plot_item.setLabel("left", f"sample quantile of x − x̄ [{sym}]")
        title = f"{run_title(r.name)}: Q-Q plot, {m} quantiles of {fmt_count(n)} samples"
        if n_beyond:
            title += f"; {n_beyond} beyond the view (up to {fmt_value(lim_y, unit)}; zoom out to see them)"
        self.plot_item.setTitle(title, size="10pt")
        self.plot_item.setRange(xRange=(-lim, lim), yRange=(-lim, lim), padding=0.05)


# --------------------------------------------------------------------------------------------
# Overview
# --------------------------------------------------------------------------------------------


class OverviewPlot(_PlotBase):
    """Per run: σ̂_TS (bar) against σ_max, and the confidence limits low..up around c (error bar)
    against ±K_TS·σ_max; colour and a text label give the verdict."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.plot_item.setMouseEnabled(x=False, y=True)
        self.run_names: list[str] = []
        self.verdict_labels: list[pg.TextItem] = []
        self.bars: pg.BarGraphItem | None = None
        self.error_bars: list[pg.ErrorBarItem] = []
        self.center_points: pg.ScatterPlotItem | None = None
        self._items: list[QtWidgets.QGraphicsItem] = []
        self.sigma_max_line = pg.InfiniteLine(
            angle=0,
            pen=pen("norm_line", 3),
            label="σ_max",
            labelOpts=_line_label_opts("#000000", 0.01, True) | {"anchors": [(0, 1), (0, 1)]},
        )
        kp = pen(OKABE_ITO["blue"], 1.5, "dash")
        self.k_sigma_upper = pg.InfiniteLine(
            angle=0,
            pen=kp,
            label="+K·σ_max",
            labelOpts=_line_label_opts(OKABE_ITO["blue"], 0.01, True) | {"anchors": [(0, 1), (0, 1)]},
        )
        self.k_sigma_lower = pg.InfiniteLine(
            angle=0,
            pen=kp,
            label="−K·σ_max",
            # Above its line like the others: below it, the label would be cut by the view's edge.
            labelOpts=_line_label_opts(OKABE_ITO["blue"], 0.01, True) | {"anchors": [(0, 1), (0, 1)]},
        )
        self.zero_line = pg.InfiniteLine(angle=0, pen=pen("#999999", 1))
        for ln in (self.zero_line, self.sigma_max_line, self.k_sigma_upper, self.k_sigma_lower):
            ln.setZValue(5)
            self.plot_item.addItem(ln, ignoreBounds=True)
        # The legend gets its own column of the PlotItem's layout, right of the view: however many
        # runs there are, it never covers a bar or a verdict label.
        # The legend gets its own rows of the PlotItem's layout, under the view: however many runs
        # there are it never covers a bar or a verdict label, and a narrow window does not cut it
        # off (a column right of the view was clipped there).
        legend = self._add_legend(below=True, colCount=4)
        legend.addItem(_legend_proxy_area(brush(OKABE_ITO["grey"], 150)), "estimated σ_TS (bar)")
        legend.addItem(
            pg.ScatterPlotItem(symbol="|", size=16, pen=pen("#000000", 2), brush=brush("#000000")),
            "the paper's limits (7), plug-in:<br>c ± K_TS·σ̂_TS (error bar)",
        )
        legend.addItem(_legend_proxy_line(pen("norm_line", 3)), "norm σ_max")
        legend.addItem(_legend_proxy_line(kp), "allowed limits<br>±K_TS·σ_max")
        for v in (Verdict.GOOD, Verdict.UNDECIDED, Verdict.BAD):
            legend.addItem(
                pg.ScatterPlotItem(
                    symbol=VERDICT_SYMBOLS[v], size=10, brush=brush(VERDICT_COLORS[v]), pen=pen("#000")
                ),
                v.label,
            )
        self.legend = legend
        self.plot_item.setLabel("bottom", "run")
        self.plot_item.setLabel("left", "estimated σ_TS, the paper's limits (7) [°]")
        self.set_trial(None)

    def verdict_texts(self) -> list[str]:
        return [lab.textItem.toPlainText() for lab in self.verdict_labels]

    def _clear(self) -> None:
        for it in self._items:
            self.plot_item.removeItem(it)
        self._items = []
        self.run_names, self.verdict_labels, self.error_bars = [], [], []
        self.bars = self.center_points = None

    def set_trial(self, trial: TrialResult | None) -> None:
        self._clear()
        if trial is None or not trial.runs:
            for ln in (self.sigma_max_line, self.k_sigma_upper, self.k_sigma_lower, self.zero_line):
                ln.setVisible(False)
            self.plot_item.getAxis("bottom").setTicks([[]])
            self._clear_title("No trial analysed")
            return
        settings = trial.settings
        unit = trial.runs[0].unit
        sym = unit_symbol(unit)
        sigma_max = settings.effective().sigma_max
        k_ts = trial.runs[0].confidence_limits.k  # the same K_TS for every run (one P, one TS model)
        runs = trial.runs
        xs = np.arange(len(runs), dtype=float)
        self.run_names = [r.name for r in runs]
        colors = [VERDICT_COLORS[r.verdict] for r in runs]

        self.bars = pg.BarGraphItem(
            x=xs - 0.17,
            height=[r.sigma_ts for r in runs],
            width=0.28,
            brushes=[brush(c, 150) for c in colors],
            pens=[pen("#000000", 1) for _ in runs],
        )
        self._add(self.bars)
        for i, r in enumerate(runs):
            cl = r.confidence_limits
            eb = pg.ErrorBarItem(
                x=np.array([xs[i] + 0.17]),
                y=np.array([cl.center]),
                top=np.array([cl.up - cl.center]),
                bottom=np.array([cl.center - cl.low]),
                beam=0.14,
                pen=pen("#000000", 2),
            )
            self._add(eb)
            self.error_bars.append(eb)
        self.center_points = pg.ScatterPlotItem(
            x=xs + 0.17,
            y=[r.confidence_limits.center for r in runs],
            size=11,
            symbol=[VERDICT_SYMBOLS[r.verdict] for r in runs],
            brush=[brush(c) for c in colors],
            pen=pen("#000000", 1),
        )
        self.center_points.setZValue(8)
        self._add(self.center_points)

        k_lim = k_ts * sigma_max
        top = max(max(r.confidence_limits.up for r in runs), max(r.sigma_ts for r in runs), sigma_max, k_lim)
        bottom = min(min(r.confidence_limits.low for r in runs), -k_lim, 0.0)
        span = top - bottom
        for i, r in enumerate(runs):
            # Upright text while it fits; with many runs it turns vertical rather than overlap.
            upright = len(runs) <= 8
            lab = pg.TextItem(
                r.verdict.label,
                color=qcolor("#000000"),
                # Vertical text hangs down from its position (anchor at the text's end).
                anchor=(0.5, 1.0) if upright else (1.0, 0.5),
                angle=0 if upright else 90,
                fill=pg.mkBrush(qcolor(VERDICT_COLORS[r.verdict], 90)),
                border=pen("#000000", 1),
            )
            font = QtGui.QFont()
            font.setBold(True)
            lab.setFont(font)
            lab.setPos(xs[i], top + (0.12 if upright else 0.28) * span)
            self._add(lab)
            self.verdict_labels.append(lab)

        for ln in (self.sigma_max_line, self.k_sigma_upper, self.k_sigma_lower, self.zero_line):
            ln.setVisible(True)  # first: a hidden line's label ignores setFormat
        self.sigma_max_line.setValue(sigma_max)
        self.sigma_max_line.label.setFormat(f"σ_max = {fmt_value(sigma_max, unit)}")
        self.k_sigma_upper.setValue(k_lim)
        self.k_sigma_lower.setValue(-k_lim)
        self.k_sigma_upper.label.setFormat(f"+K_TS·σ_max = {fmt_value(k_lim, unit)} (K_TS = {k_ts:.4g})")
        self.k_sigma_lower.label.setFormat(f"−K_TS·σ_max = −{fmt_value(k_lim, unit)}")
        self.zero_line.setValue(0.0)
        self.plot_item.getAxis("bottom").setTicks(
            [[(float(x), name) for x, name in zip(xs, self.run_names, strict=True)]]
        )
        self.plot_item.setLabel("left", f"estimated σ_TS, the paper's limits (7) [{sym}]")
        worst = trial.worst
        self.plot_item.setTitle(
            f"Trial verdict: <b>{worst.verdict.label}</b> ({', '.join(worst.verdict_runs)}) — "
            f"limits of the TS total error {fmt_value(worst.low, unit)} … {fmt_value(worst.up, unit)}",
            size="10pt",
        )
        self.plot_item.setRange(
            xRange=(-0.6, len(runs) - 0.4),
            yRange=(bottom - 0.05 * span, top + 0.3 * span),
            padding=0.0,
        )

    def _add(self, item: QtWidgets.QGraphicsItem) -> None:
        self.plot_item.addItem(item)
        self._items.append(item)


# --------------------------------------------------------------------------------------------
# Decision risk (issue 11): the operating characteristic
# --------------------------------------------------------------------------------------------

_OC_VERDICTS = (Verdict.GOOD, Verdict.UNDECIDED, Verdict.BAD)
_OC_FIELDS = {Verdict.GOOD: "p_good", Verdict.UNDECIDED: "p_undecided", Verdict.BAD: "p_bad"}
#: The closed form is drawn on a finer grid than the result's 31 points (computed by
#: analysis.risk.oc_criterion5, the same function): with many degrees of freedom the curves are
#: steps, which straight lines between 0.05-wide points would turn into slopes.
FINE_RATIOS: tuple[float, ...] = tuple(round(0.5 + 0.005 * i, 10) for i in range(301))


@dataclasses.dataclass(frozen=True)
class OCMark:
    """A vertical line on the operating characteristic: at `value` (a ratio σ_TS/σ_max), a short
    `label` beside the line and a longer `legend` entry."""

    value: float
    label: str
    legend: str
    color: str = "#000000"
    style: str = "solid"
    height: float = 0.9  # of the label, as a fraction of the view's height


class OCPlot(_PlotBase):
    """The operating characteristic: P(GOOD), P(UNDECIDED), P(BAD) against the true σ_TS / σ_max.

    Colour (and marker) is the verdict, the line style the method: solid for criterion (5) alone in
    closed form, dashed with markers for criteria (5)+(6) by Monte Carlo. Every number drawn is a
    risk.OCCurves / CombinedOC field; vertical (or horizontal) marks label points of interest. The
    legend has its own column right of the view, so it never covers a curve.
    """

    X_RANGE = (0.45, 2.05)  # the OC grid 0.5 .. 2.0 and a margin

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent, with_readout=True)
        self.readout.setWordWrap(True)
        pi = self.plot_item
        pi.setMouseEnabled(x=True, y=False)
        self.c5_curves: dict[Verdict, pg.PlotDataItem] = {}
        self.mc_curves: dict[Verdict, pg.PlotDataItem] = {}
        for v in _OC_VERDICTS:
            c5 = pg.PlotDataItem(pen=pen(VERDICT_COLORS[v], 2.5))
            mc = pg.PlotDataItem(
                pen=pen(VERDICT_COLORS[v], 1.5, "dash"),
                symbol=VERDICT_SYMBOLS[v],
                symbolSize=6,
                symbolPen=pen(VERDICT_COLORS[v], 1),
                symbolBrush=brush("#ffffff"),
            )
            pi.addItem(c5)
            pi.addItem(mc)
            self.c5_curves[v], self.mc_curves[v] = c5, mc
        self.norm_line = pg.InfiniteLine(
            pos=1.0,
            angle=90,
            pen=pen("#999999", 1),
            label="σ_TS = σ_max",
            labelOpts=_vline_label_opts("#555555", 0.04),
        )
        pi.addItem(self.norm_line, ignoreBounds=True)
        self.marks: list[pg.InfiniteLine] = []
        legend = pg.LegendItem(offset=None, brush=pg.mkBrush(255, 255, 255, 0), pen=pg.mkPen(None))
        pi.layout.addItem(legend, 2, 3)
        pi.layout.setColumnStretchFactor(3, 0)
        pi.layout.setAlignment(legend, QtCore.Qt.AlignmentFlag.AlignTop)
        legend.setSizePolicy(QtWidgets.QSizePolicy.Policy.Fixed, QtWidgets.QSizePolicy.Policy.Fixed)
        self.legend = legend
        pi.setLabel("bottom", "true σ_TS / σ_max")
        pi.setLabel("left", "probability of the verdict")
        pi.getAxis("left").setTicks([[(v / 10, f"{v / 10:g}") for v in range(0, 11, 2)]])
        self.curve_data: dict[str, dict[Verdict, tuple[np.ndarray, np.ndarray]]] = {}
        self.show_empty("No run selected")

    # What the plot shows, by method and verdict (x, y) (for tests and a reader of the picture).
    def _store(self) -> None:
        self.curve_data = {
            kind: {v: c.getData() for v, c in curves.items() if c.getData()[0] is not None}
            for kind, curves in (("criterion5", self.c5_curves), ("combined", self.mc_curves))
        }

    def show_empty(self, text: str) -> None:
        """No curves, no marks, no legend: only `text` as the title."""
        for c in (*self.c5_curves.values(), *self.mc_curves.values()):
            c.clear()
        self._set_marks([])
        self.norm_line.setVisible(False)
        self.legend.clear()
        self.readout.setText(" ")
        self._clear_title(text)
        self._store()

    def _set_marks(self, marks: list[OCMark]) -> None:
        """One labelled vertical line per mark; the marks of the last call are removed."""
        for ln in self.marks:
            self.plot_item.removeItem(ln)
        self.marks = []
        for m in marks:
            ln = pg.InfiniteLine(
                pos=m.value,
                angle=90,
                pen=pen(m.color, 2, m.style),
                label=m.label,
                labelOpts=_vline_label_opts(m.color, m.height),
            )
            ln.setZValue(10)
            self.plot_item.addItem(ln, ignoreBounds=True)
            self.marks.append(ln)

    def set_curves(
        self,
        ratios: tuple[float, ...],
        criterion5: Any,
        combined: Any = None,
        *,
        criterion5_ratios: tuple[float, ...] | None = None,
        nu: float | None = None,
        marks: list[OCMark] | None = None,
        title: str = "",
        text: str = "",
    ) -> None:
        """Draw criterion5 (risk.OCCurves, at criterion5_ratios if given, else at ratios) and, if
        given, combined (risk.CombinedOC, at ratios)."""
        x = np.asarray(ratios, dtype=float)
        x5 = np.asarray(criterion5_ratios if criterion5_ratios is not None else ratios, dtype=float)
        self.legend.clear()
        for v in _OC_VERDICTS:
            self.c5_curves[v].setData(x5, np.asarray(getattr(criterion5, _OC_FIELDS[v]), dtype=float))
            if combined is not None:
                self.mc_curves[v].setData(x, np.asarray(getattr(combined, _OC_FIELDS[v]), dtype=float))
            else:
                self.mc_curves[v].clear()
            self.legend.addItem(
                pg.ScatterPlotItem(
                    symbol=VERDICT_SYMBOLS[v], size=10, brush=brush(VERDICT_COLORS[v]), pen=pen("#000")
                ),
                f"P({v.label})",
            )
        nu_text = f", ν = {_nu_text(nu)}" if nu is not None else ""
        self.legend.addItem(
            _legend_proxy_line(pen("#000000", 2.5)), f"criterion (5), closed form (χ²{nu_text})"
        )
        if combined is not None:
            proxy = pg.PlotDataItem(
                pen=pen("#000000", 1.5, "dash"), symbol="o", symbolSize=6, symbolBrush=brush("#ffffff")
            )
            self.legend.addItem(
                proxy, f"criteria (5)+(6), Monte Carlo ({fmt_count(combined.replicas)} replicas)"
            )
        marks = list(marks or [])
        self._set_marks(marks)
        for m in marks:
            self.legend.addItem(_legend_proxy_line(pen(m.color, 2, m.style)), m.legend)
        self.norm_line.setVisible(True)
        # Its natural size, at the top of its column: the layout would spread its rows over the
        # view's height, and squeeze its width (cutting the text) in a narrow plot.
        self.legend.setMaximumHeight(16_777_215)
        self.legend.setMinimumWidth(0)
        self.legend.updateSize()
        box = self.legend.boundingRect()
        self.legend.setMaximumHeight(box.height())
        self.legend.setMinimumWidth(box.width())
        # Lay out now rather than in a later event: a picture taken at once (Save plot PNG, a
        # test) would otherwise show the new legend at the layout's corner, over the curves.
        self.plot_item.layout.activate()
        self.plot_item.setTitle(title, size="10pt")
        self.readout.setText(text or " ")
        self._place(marks)
        self._store()

    def _place(self, marks: list[OCMark]) -> None:
        """The view: the OC grid, widened to show the marks (up to 4·σ_max); each mark's label on
        the side of its line that faces the middle of the view, so it is never cut off."""
        fitted = getattr(self, "x_range", None)  # set by a subclass that fits its view itself
        if fitted is not None:
            lo, hi = fitted
        else:
            shown = [min(m.value, 4.0) * 1.06 for m in marks if math.isfinite(m.value)]
            lo, hi = self.X_RANGE[0], max([self.X_RANGE[1], *shown])
        self.plot_item.setRange(xRange=(lo, hi), yRange=(-0.02, 1.04), padding=0.0)
        mid = 0.5 * (lo + hi)
        for ln, m in zip(self.marks, marks, strict=True):
            anchor = (0.0, 0.5) if m.value < mid else (1.0, 0.5)
            ln.label.anchors = [anchor, anchor]
            ln.label.updatePosition()


def _nu_text(nu: float) -> str:
    from ..analysis.units import format_dof

    return format_dof(nu)


#: Where neither P(GOOD) nor P(BAD) of criterion (5) reaches this, the OC is in its transition.
OC_TRANSITION = (0.01, 0.99)
#: The widest ratio the decision-risk view shows (a mark beyond it is said to be off the plot).
OC_MAX_RATIO = 4.0


def fit_oc_range(nu: float, settings: Settings, marks: Sequence[float]) -> tuple[float, float]:
    """The decision-risk view's σ_TS/σ_max range (issue 26, item 4): the marks (the run's estimate
    and its upper bound) and the OC's transition, where criterion (5) is neither surely GOOD nor
    surely BAD (P(GOOD) and P(BAD) both under 0.99), with a margin; never beyond OC_MAX_RATIO."""
    from ..analysis.risk import oc_criterion5

    grid = np.linspace(0.0, OC_MAX_RATIO, 801)
    c5 = oc_criterion5(nu, settings, tuple(float(v) for v in grid))
    good, bad = np.asarray(c5.p_good, dtype=float), np.asarray(c5.p_bad, dtype=float)
    b = OC_TRANSITION[1]
    moving = np.flatnonzero((good < b) & (bad < b))
    points = [float(grid[moving[0]]), float(grid[moving[-1]])] if moving.size else [1.0]
    points += [min(float(v), OC_MAX_RATIO) for v in marks if math.isfinite(v)]
    points.append(1.0)  # σ_TS = σ_max, the norm's line
    lo, hi = min(points), max(points)
    margin = max(0.08 * (hi - lo), 0.05)
    return max(0.0, lo - margin), min(OC_MAX_RATIO * 1.03, hi + margin)


class DecisionRiskPlot(OCPlot):
    """The "Decision risk" tab: the operating characteristic of the selected run or of the worst
    case (RiskResult.oc), with the run's own estimate σ̂_TS/σ_max and its upper confidence bound
    sigma_ts_upper/σ_max marked, and the risk sentence above. Says so when the risk is off."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self._trial: TrialResult | None = None
        self.chooser = QtWidgets.QWidget()
        row = QtWidgets.QHBoxLayout(self.chooser)
        row.setContentsMargins(4, 0, 4, 0)
        row.addWidget(QtWidgets.QLabel("Show:"))
        self.show_run = QtWidgets.QRadioButton("selected run")
        self.show_worst = QtWidgets.QRadioButton("worst case")
        self.show_run.setChecked(True)
        group = QtWidgets.QButtonGroup(self)
        for b in (self.show_run, self.show_worst):
            group.addButton(b)
            row.addWidget(b)
            b.toggled.connect(self._redraw)
        row.addStretch(1)
        lay = self.layout()
        assert isinstance(lay, QtWidgets.QVBoxLayout)
        lay.insertWidget(0, self.chooser)
        self.message = QtWidgets.QLabel("")
        self.message.setWordWrap(True)
        self.message.setAlignment(QtCore.Qt.AlignmentFlag.AlignCenter)
        self.message.setStyleSheet("color: #444; font-size: 12pt; padding: 24px;")
        self.message.setVisible(False)
        lay.addWidget(self.message, 1)
        self.shown: RunResult | None = None  # whose curves are drawn
        self.shown_risk: Any = None

    @property
    def estimate_line(self) -> pg.InfiniteLine | None:
        return self.marks[0] if self.marks else None

    @property
    def upper_line(self) -> pg.InfiniteLine | None:
        return self.marks[1] if len(self.marks) > 1 else None

    def set_result(self, run_result: RunResult | None, settings: Settings | None) -> None:
        self._result, self._settings = run_result, settings
        self._redraw()

    def set_trial(self, trial: TrialResult | None) -> None:
        self._trial = trial
        self._redraw()

    def grab_plot(self) -> QtGui.QPixmap:
        return self.message.grab() if self.message.isVisible() else super().grab_plot()

    def save_png(self, path: str | os.PathLike[str], width: int | None = None) -> Path:
        # With the risk off the message is the picture (the hidden plot would render empty).
        return super().save_png(path, None if self.message.isVisible() else width)

    def _say(self, text: str | None) -> None:
        """A plain message instead of the plot (None: the plot)."""
        self.message.setText(text or "")
        self.message.setVisible(text is not None)
        self.plot_widget.setVisible(text is None)
        self.readout.setVisible(text is None)
        self.chooser.setVisible(text is None)

    def _redraw(self, *_: Any) -> None:
        trial, run = self._trial, self._result
        settings = self._settings or (trial.settings if trial is not None else None)
        worst_run = None
        if trial is not None and trial.worst.risk_run is not None:
            try:
                worst_run = trial.run(trial.worst.risk_run)
            except KeyError:
                worst_run = None
        self.show_run.setText(f"selected run ({run.name})" if run is not None else "selected run (none)")
        self.show_worst.setText(
            f"worst case ({worst_run.name}: the trial's {trial.verdict.label})"
            if worst_run is not None and trial is not None
            else "worst case"
        )
        r = worst_run if (self.show_worst.isChecked() or run is None) else run
        self.shown, self.shown_risk = r, None
        if settings is not None and not settings.risk and (r is None or r.risk is None):
            self.show_empty("Decision risk switched off")
            self._say(
                "The decision risk is switched off in this trial's settings (risk: off; on the "
                "command line --no-risk), so there is no operating characteristic to show.\n"
                "Switch it on to see how sure each verdict is."
            )
            return
        if r is None:
            self._say(None)
            self.show_empty("No run selected" if trial is None else "Select a run (or show the worst case)")
            return
        if r.risk is None:
            self.show_empty(f"{run_title(r.name)}: no decision risk")
            self._say(
                f"{run_title(r.name)} has no decision risk computed (it was analysed with the risk off)."
            )
            return
        self._say(None)
        risk = self.shown_risk = r.risk
        oc = risk.oc
        settings = settings or trial.settings  # type: ignore[union-attr]
        e = settings.effective()
        upper = risk.sigma_ts_upper / e.sigma_max
        # (pyqtgraph's text drops the combining hat of σ̂: "estimated" in words, as elsewhere)
        marks = [
            OCMark(
                oc.estimate_ratio,
                f"estimate {oc.estimate_ratio:.3g}",
                f"this run: estimated σ_TS/σ_max = {oc.estimate_ratio:.3g}",
                height=0.93,
            ),
            OCMark(
                upper,
                f"upper bound {upper:.3g}",
                f"its upper confidence bound at P = {settings.p:g}: {upper:.3g}",
                OKABE_ITO["blue"],
                "dash",
                0.83,
            ),
        ]
        beyond = [m for m in marks if m.value > 4.0]
        text = f"{r.name}: {risk.sentence}"
        if oc.note:
            text += f" ({oc.note}.)"
        if beyond:
            text += " The marks beyond 4·σ_max are off the plot."
        from ..analysis.risk import oc_criterion5

        self.x_range = fit_oc_range(risk.nu_eff, settings, [m.value for m in marks])
        fine = tuple(float(v) for v in np.linspace(self.x_range[0], self.x_range[1], len(FINE_RATIOS)))
        self.set_curves(
            oc.sigma_ratio,
            oc_criterion5(risk.nu_eff, settings, fine, risk.bias_factor),
            oc.combined,
            criterion5_ratios=fine,
            nu=risk.nu_eff,
            marks=marks,
            title=(
                f"{run_title(r.name)} ({r.verdict.label}): operating characteristic for "
                f"n = {fmt_count(r.n)}, "
                f"ν_eff = {_nu_text(risk.nu_eff)}, P = {settings.p:g}, M = {settings.m:g}"
            ),
            text=text,
        )


# --------------------------------------------------------------------------------------------
# Panel
# --------------------------------------------------------------------------------------------


class PlotPanel(QtWidgets.QTabWidget):
    """The six plots as tabs. Hidden run tabs are refreshed when first shown (they each cost up
    to ~0.1 s on 4 M samples); the Differences tab, the overview and the decision risk (a few
    dozen points) always update at once."""

    trim_region_changed = Signal(float)
    TAB_NAMES: tuple[str, ...] = (
        "Differences",
        "Histogram",
        "Headings",
        "Q-Q",
        "Overview",
        "Decision risk",
        "Noise",
    )

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.differences = DifferencePlot()
        self.histogram = HistogramPlot()
        self.headings = HeadingsPlot()
        self.qq = QQPlot()
        self.overview = OverviewPlot()
        self.risk = DecisionRiskPlot()
        from .noise_plot import NoisePlot  # here: noise_plot builds on this module's _PlotBase

        self.noise = NoisePlot()
        self._widgets: tuple[_PlotBase, ...] = (
            self.differences,
            self.histogram,
            self.headings,
            self.qq,
            self.overview,
            self.risk,
            self.noise,
        )
        for w, name in zip(self._widgets, self.TAB_NAMES, strict=True):
            self.addTab(w, name)
        self._stale: set[_PlotBase] = set()
        self._result: RunResult | None = None
        self._settings: Settings | None = None
        self.differences.trim_region_changed.connect(self.trim_region_changed)
        self._last_time_tab: _PlotBase = self.differences
        self.currentChanged.connect(self._on_tab_changed)

    def current_plot(self) -> _PlotBase:
        return self._widgets[self.currentIndex()]

    def set_result(self, run_result: RunResult | None, settings: Settings | None) -> None:
        self._result, self._settings = run_result, settings
        self.differences.set_result(run_result, settings)
        self.risk.set_result(run_result, settings)
        self.noise.set_result(run_result, settings)  # a few dozen points, or "computing…"
        self._stale = {self.histogram, self.headings, self.qq}
        cur = self.current_plot()
        if cur in self._stale:
            self._refresh(cur)

    def set_trial(self, trial: TrialResult | None) -> None:
        self.overview.set_trial(trial)
        self.risk.set_trial(trial)

    def noise_updated(self) -> None:
        """The runs' noise arrived (computed after the verdict): the Noise tab draws it."""
        self.noise.set_result(self._result, self._settings)

    def set_time_mode(self, mode: TimeMode) -> None:
        self.differences.set_time_mode(mode)
        self.headings.set_time_mode(mode)

    def refresh_all(self) -> None:
        """Bring every hidden tab up to date now (e.g. before reading their items in a test)."""
        for w in list(self._stale):
            self._refresh(w)

    def save_png(self, path: str | os.PathLike[str], width: int | None = None) -> Path:
        """Save the current tab's plot as PNG (atomically)."""
        return self.current_plot().save_png(path, width)

    def _refresh(self, w: _PlotBase) -> None:
        self._stale.discard(w)
        w.set_result(self._result, self._settings)  # type: ignore[attr-defined]

    def _on_tab_changed(self, index: int) -> None:
        w = self._widgets[index]
        if w in self._stale:
            self._refresh(w)
        # The two time plots show the same interval: carry a zoom over when switching between them.
        if w in (self.differences, self.headings):
            other = self.headings if w is self.differences else self.differences
            if other is self._last_time_tab and other._result is w._result and w._result is not None:
                w.plot_item.setXRange(*other.plot_item.viewRange()[0], padding=0.0)
            self._last_time_tab = w
