"""The protocol's plots: pyqtgraph scenes rendered as vectors into the protocol's QPainter.

A raw 4 M-sample curve would make a PDF of tens of MB and take seconds to draw, so the difference
series is min/max ("peak") decimated first: every bin keeps its lowest and its highest sample, which
keeps the envelope and every outlier that criterion (6) counts. The histogram is computed in numpy;
the scene only ever holds a few thousand points.

Two pyqtgraph details matter for paper output:
- pyqtgraph's AxisItem paints through a cached QPicture, which is replayed with the wrong font size
  and offsets on a 1200 dpi PDF device; ``_DirectAxis`` draws the same specs straight into the painter.
- Fonts in the scene are pixel-sized (scene units), so the text scales with the plot whatever the
  device resolution; pens are cosmetic (device pixels) with widths computed from the device's dpi, so
  a 0.25 mm line is 0.25 mm on the PDF and on paper.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QRectF, Qt
from PySide6.QtGui import QColor, QFont, QImage, QPainter, QPen
from PySide6.QtWidgets import QApplication

from ..analysis.kfactor import composition_pdf
from ..analysis.results import RunResult
from ..analysis.units import SYMBOL
from .layout import no_ligatures

#: Points per decimated curve: 1000 bins, each giving its minimum and its maximum.
MAX_POINTS = 2000
#: Scene pixels per millimetre of paper: fixes the size of the plot text relative to the page.
SCENE_PX_PER_MM = 4.0
HIST_BINS = 80

# The window's roles (Okabe-Ito, colour-blind safe), so paper and screen agree; the histogram fill is
# a light tint so that it prints.
COLORS = {
    "data": "#5fa3d6",  # the window's blue, lighter: on paper the dense envelope must not hide the bands
    "star": "#D55E00",  # band (*)
    "star_star": "#CC79A7",  # band (**)
    "center": "#000000",
    "hist_fill": "#cfe8f7",
    "hist_edge": "#0072B2",
    "model": "#000000",
    "norm": "#000000",
    # The operating characteristic: the window's verdict colours (Okabe-Ito)
    # wide in the colour: criterion (5) in closed form; narrow, dashed, in a darker shade of it:
    # (5)+(6) by Monte Carlo, which often lies on the closed form and must still show
    "oc_good": "#009E73",
    "oc_undecided": "#E69F00",
    "oc_bad": "#D55E00",
    "oc_good_mc": "#00553e",
    "oc_undecided_mc": "#8a5f00",
    "oc_bad_mc": "#7a3600",
    "oc_estimate": "#000000",
    "oc_limit": "#7F7F7F",
}
#: One colour per sensor under test in the overview figure (Okabe-Ito, colour-blind safe; the
#: colours of the verdicts, green and vermillion, come last so that a sensor is not read as a verdict).
SENSOR_COLORS = ("#0072B2", "#E69F00", "#CC79A7", "#56B4E9", "#000000", "#009E73", "#D55E00")
SENSOR_COLOR_NAMES = ("blue", "orange", "purple", "sky blue", "black", "green", "vermillion")
#: More runs than this and only every k-th run is named under the overview's axis.
MAX_RUN_LABELS = 12
#: The overview's axis ends at this many times the largest estimate or norm: an upper bound from a
#: handful of degrees of freedom can be a hundred times the estimate and would flatten every dot.
OVERVIEW_CEILING = 3.0


class _DirectAxis(pg.AxisItem):
    """An AxisItem that draws into the painter it is given instead of replaying a QPicture."""

    def tickStrings(self, values: list[float], scale: float, spacing: float) -> list[str]:
        # Negative numbers for people with the minus sign U+2212, as in the protocol's tables.
        return [t.replace("-", "\u2212") for t in super().tickStrings(values, scale, spacing)]

    def paint(self, p: QPainter, opt: object, widget: object) -> None:
        p.save()
        try:
            if self.style["tickFont"] is not None:
                p.setFont(self.style["tickFont"])
            specs = self.generateDrawSpecs(p)
            if specs is not None:
                self.drawPicture(p, *specs)
        finally:
            p.restore()


def peak_decimate(
    t: np.ndarray, x: np.ndarray, max_points: int = MAX_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) reduced to about max_points points: each bin's minimum and maximum, in time order.

    Gaps in time (excluded intervals, dropouts) split the series into segments that are decimated
    separately and separated by NaN, so the curve is not drawn across a gap.
    """
    n = x.size
    if n <= max_points:
        return t.astype(np.float64, copy=True), x.astype(np.float64, copy=True)
    dt = np.diff(t)
    step = float(np.median(dt[: min(dt.size, 100_000)])) if dt.size else 0.0
    span = float(t[-1] - t[0]) if n > 1 else 0.0
    gap = max(10.0 * step, span / max_points * 4.0)
    breaks = np.flatnonzero(dt > gap) + 1 if gap > 0 else np.empty(0, dtype=np.intp)
    if breaks.size > max_points // 8:
        # Hundreds of gaps are invisible at the width of a page; one segment keeps the point budget.
        breaks = np.empty(0, dtype=np.intp)
    bounds = np.concatenate(([0], breaks, [n]))
    bins_total = max_points // 2
    ts_out: list[np.ndarray] = []
    xs_out: list[np.ndarray] = []
    for a, b in itertools.pairwise(bounds):
        m = int(b - a)
        bins = max(1, round(bins_total * m / n))
        if m <= 2 * bins:
            tt, xx = t[a:b], x[a:b]
        else:
            k = m // bins  # samples per bin; the remainder goes into one extra bin at the end
            full = k * bins
            seg = x[a : a + full].reshape(bins, k)
            lo, hi = seg.min(axis=1), seg.max(axis=1)
            tb = t[a : a + full : k] + 0.5 * (t[a + k - 1] - t[a])
            if full < m:
                rest = x[a + full : b]
                lo = np.append(lo, rest.min())
                hi = np.append(hi, rest.max())
                tb = np.append(tb, 0.5 * (t[a + full] + t[b - 1]))
            tt = np.repeat(tb, 2)
            xx = np.empty(tt.size)
            xx[0::2], xx[1::2] = lo, hi
        if ts_out:
            ts_out.append(np.array([np.nan]))
            xs_out.append(np.array([np.nan]))
        ts_out.append(np.asarray(tt, dtype=np.float64))
        xs_out.append(np.asarray(xx, dtype=np.float64))
    return np.concatenate(ts_out), np.concatenate(xs_out)


@dataclass(frozen=True)
class HistogramData:
    edges: np.ndarray
    density: np.ndarray
    lo: float
    hi: float
    outside: int  # samples beyond the plotted range


def histogram(
    x: np.ndarray, center: float, mean: float, std: float, limit_star: float, bins: int = HIST_BINS
) -> HistogramData:
    """Density histogram over a range that shows the bands (*) and the bulk of the data.

    The range is centred on c and wide enough for the bands and for x̄ ± 4.5 standard deviations;
    outliers further out are counted (and stated in the caption) rather than squashing the plot.
    """
    half = max(1.15 * limit_star, abs(mean - center) + 4.5 * std)
    if not math.isfinite(half) or half <= 0:
        half = 1.0
    lo, hi = center - half, center + half
    # A fixed range with equal bins takes numpy's fast path (no sorting of the 4 M samples).
    counts, edges = np.histogram(x, bins=bins, range=(lo, hi))
    inside = int(counts.sum())
    width = (hi - lo) / bins
    density = counts / (x.size * width) if x.size else counts.astype(float)
    return HistogramData(edges, density.astype(np.float64), lo, hi, int(x.size - inside))


@dataclass(frozen=True)
class RunPlotData:
    """What the plots of one run need: a few thousand numbers, not the run's series."""

    t: np.ndarray
    x: np.ndarray
    time_unit: str  # "s", "min" or "h"
    n: int
    hist: HistogramData
    center: float
    limit_star: float
    limit_star_star: float
    mean: float
    sigma_ts: float
    sigma_ref: float
    sigma_max: float
    sigma_ref_max: float
    ts_model: str
    rs_model: str
    unit: str


def time_unit_for(span_s: float) -> tuple[str, float]:
    if span_s >= 3 * 3600:
        return "h", 3600.0
    if span_s >= 180:
        return "min", 60.0
    return "s", 1.0


def run_plot_data(run: RunResult, settings: object) -> RunPlotData | None:
    """Decimate and bin one run's series (None when the result carries no series)."""
    s = run.series
    if s is None or s.x.size == 0:
        return None
    eff = settings.effective()  # type: ignore[attr-defined]
    span = float(s.t[-1] - s.t[0]) if s.t.size > 1 else 0.0
    tu, div = time_unit_for(span)
    td, xd = peak_decimate(s.t, s.x)
    td /= div
    c6 = run.criterion6
    hist = histogram(s.x, c6.center, run.mean, run.std, c6.limit_star)
    return RunPlotData(
        t=td,
        x=xd,
        time_unit=tu,
        n=int(s.x.size),
        hist=hist,
        center=c6.center,
        limit_star=c6.limit_star,
        limit_star_star=c6.limit_star_star,
        mean=run.mean,
        sigma_ts=run.sigma_ts,
        sigma_ref=eff.sigma_ref,
        sigma_max=eff.sigma_max,
        sigma_ref_max=eff.sigma_ref_max,
        ts_model=settings.ts_model,
        rs_model=settings.rs_model,
        unit=run.unit,  # type: ignore[attr-defined]
    )


@dataclass(frozen=True)
class OCPlotData:
    """The operating characteristic of one run as drawn: P(GOOD), P(UNDECIDED), P(BAD) against
    the true σ_TS/σ_max, criterion (5) in closed form and criteria (5)+(6) by Monte Carlo."""

    ratio: np.ndarray
    criterion5: dict[str, np.ndarray]  # "good", "undecided", "bad"
    combined: dict[str, np.ndarray]
    replicas: int
    estimate: float  # the run's σ̂_TS/σ_max
    good_limit_ratio: float  # σ_TS/σ_max at which D_x equals the GOOD limit ...
    bad_limit_ratio: float  # ... and the BAD limit (the dead zone lies between)


def oc_plot_data(risk: object, settings: object) -> OCPlotData | None:
    """The curves of a RiskResult's operating characteristic (None without a risk)."""
    if risk is None:
        return None
    oc = risk.oc  # type: ignore[attr-defined]
    eff = settings.effective()  # type: ignore[attr-defined]

    def curves(c: object) -> dict[str, np.ndarray]:
        return {k: np.asarray(getattr(c, f"p_{k}"), dtype=np.float64) for k in ("good", "undecided", "bad")}

    def at(limit: float) -> float:
        return math.sqrt(max(limit - eff.sigma_ref**2, 0.0)) / eff.sigma_max

    return OCPlotData(
        ratio=np.asarray(oc.sigma_ratio, dtype=np.float64),
        criterion5=curves(oc.criterion5),
        combined=curves(oc.combined),
        replicas=int(oc.combined.replicas),
        estimate=float(oc.estimate_ratio),
        good_limit_ratio=at(risk.limit_good),  # type: ignore[attr-defined]
        bad_limit_ratio=at(risk.limit_bad),  # type: ignore[attr-defined]
    )


@dataclass(frozen=True)
class OverviewSeries:
    """One sensor under test in the overview: σ̂_TS of each of its runs and its upper bound."""

    name: str
    color: str
    runs: tuple[str, ...]
    sigma_ts: np.ndarray
    upper: np.ndarray  # NaN where the run has no decision risk (no bound)
    sigma_max: float


@dataclass(frozen=True)
class OverviewPlotData:
    series: tuple[OverviewSeries, ...]
    unit: str

    @property
    def common_norm(self) -> float | None:
        """The one σ_max of every sensor, or None when the sensors have norms of their own."""
        norms = {s.sigma_max for s in self.series}
        return norms.pop() if len(norms) == 1 else None

    @property
    def has_bounds(self) -> bool:
        return any(bool(np.isfinite(s.upper).any()) for s in self.series)

    @property
    def ceiling(self) -> float:
        """The top of the axis; an upper bound above it is drawn to it, with an arrow head."""
        top = max(max(float(np.max(s.sigma_ts)), s.sigma_max) for s in self.series)
        bounds = [
            float(np.max(s.upper[np.isfinite(s.upper)])) for s in self.series if np.isfinite(s.upper).any()
        ]
        top_all = max([top, *bounds])
        high = OVERVIEW_CEILING * top if top > 0 else top_all
        return 1.08 * min(top_all, high) if min(top_all, high) > 0 else 1.0

    def beyond(self) -> list[tuple[str, float]]:
        """(run, upper bound) of every bound above the axis' top."""
        c = self.ceiling
        return [
            (r, float(u))
            for s in self.series
            for r, u in zip(s.runs, s.upper, strict=True)
            if math.isfinite(u) and u > c
        ]


def overview_plot_data(groups: Sequence[tuple[str, object]]) -> OverviewPlotData | None:
    """(sensor name, its TrialResult) of each sensor under test, in the protocol's order."""
    series = []
    unit = ""
    for i, (name, trial) in enumerate(groups):
        runs = tuple(trial.runs)  # type: ignore[attr-defined]
        if not runs:
            continue
        unit = trial.settings.units  # type: ignore[attr-defined]
        series.append(
            OverviewSeries(
                name=name,
                color=SENSOR_COLORS[i % len(SENSOR_COLORS)],
                runs=tuple(r.name for r in runs),
                sigma_ts=np.array([float(r.sigma_ts) for r in runs]),
                upper=np.array(
                    [float(r.risk.sigma_ts_upper) if r.risk is not None else math.nan for r in runs]
                ),
                sigma_max=float(trial.settings.effective().sigma_max),  # type: ignore[attr-defined]
            )
        )
    return OverviewPlotData(tuple(series), unit) if series else None


def overview_positions(d: OverviewPlotData) -> list[np.ndarray]:
    """x of each run: runs side by side, one empty place between two sensors."""
    out, x = [], 0.0
    for s in d.series:
        out.append(x + np.arange(len(s.runs), dtype=np.float64))
        x += len(s.runs) + 1.0
    return out


class PlotRenderer:
    """Two offscreen plot widgets (series, histogram), reused for every run of a protocol."""

    def __init__(self, dpi: float, font_family: str) -> None:
        if not isinstance(QApplication.instance(), QApplication):
            raise RuntimeError("the protocol's plots need a QApplication")
        self.dpi = dpi
        self.font_family = font_family
        self._widgets: dict[str, pg.PlotWidget] = {}

    def close(self) -> None:
        for w in self._widgets.values():
            w.close()
            w.deleteLater()
        self._widgets.clear()

    # Cosmetic pens are sized in device pixels: convert from millimetres at the device resolution.
    def _pen(self, color: str, width_mm: float, style: Qt.PenStyle = Qt.PenStyle.SolidLine) -> QPen:
        pen = QPen(QColor(color))
        pen.setCosmetic(True)
        pen.setWidthF(max(1.0, width_mm * self.dpi / 25.4))
        pen.setStyle(style)
        pen.setCapStyle(Qt.PenCapStyle.FlatCap)
        pen.setJoinStyle(Qt.PenJoinStyle.RoundJoin)
        return pen

    def _size(self, mm: float) -> float:
        """A scatter symbol's size: like the cosmetic pens, in device pixels."""
        return mm * self.dpi / 25.4

    def _widget(self, key: str, w_px: int, h_px: int) -> pg.PlotWidget:
        pw = self._widgets.get(key)
        if pw is None:
            pw = pg.PlotWidget(
                background="w", axisItems={"left": _DirectAxis("left"), "bottom": _DirectAxis("bottom")}
            )
            # Shown but never on screen: the view must exist and be laid out for the axes to place
            # their ticks (AxisItem maps through the view), without ever flashing a window.
            pw.setAttribute(Qt.WidgetAttribute.WA_DontShowOnScreen)
            pw.setFrameStyle(0)
            plot = pw.getPlotItem()
            plot.hideButtons()
            plot.setMenuEnabled(False)
            plot.setMouseEnabled(False, False)
            tick_font = no_ligatures(QFont(self.font_family))
            tick_font.setPixelSize(9)
            label_font = no_ligatures(QFont(self.font_family))
            label_font.setPixelSize(10)
            for name in ("left", "bottom"):
                ax = plot.getAxis(name)
                ax.label.setFont(label_font)
                ax.setPen(self._pen("#000000", 0.18))
                ax.setTextPen(QColor("#000000"))
                ax.setStyle(tickFont=tick_font, tickLength=-4, tickTextOffset=3)
                ax.enableAutoSIPrefix(False)
            plot.showGrid(x=True, y=True, alpha=0.18)
            plot.getViewBox().setBorder(self._pen("#000000", 0.18))
            self._widgets[key] = pw
            pw.show()
        if pw.width() != w_px or pw.height() != h_px:
            pw.resize(w_px, h_px)
            QApplication.processEvents()
        return pw

    def _label(self, plot: pg.PlotItem, side: str, text: str, units: str) -> None:
        style = {"font-size": "10px", "color": "#000000"}
        # Units in brackets written by hand: pyqtgraph's own unit handling would add SI prefixes
        # ("m°") to small angles.
        plot.setLabel(side, f"{text} ({units})", **style)

    def render_series(self, painter: QPainter, target: QRectF, d: RunPlotData) -> None:
        w_px, h_px = self._scene_size(target)
        pw = self._widget("series", w_px, h_px)
        plot = pw.getPlotItem()
        plot.clear()
        u = SYMBOL[d.unit]
        self._label(plot, "left", "x = TS − RS", u)
        self._label(plot, "bottom", "time from the run's first sample", d.time_unit)
        plot.addItem(pg.PlotCurveItem(d.t, d.x, pen=self._pen(COLORS["data"], 0.12), connect="finite"))
        t_lo, t_hi = float(np.nanmin(d.t)), float(np.nanmax(d.t))
        if t_hi <= t_lo:
            t_hi = t_lo + 1.0
        lines = [
            (d.center, COLORS["center"], 0.3, Qt.PenStyle.SolidLine),
            (d.center + d.limit_star, COLORS["star"], 0.3, Qt.PenStyle.DashLine),
            (d.center - d.limit_star, COLORS["star"], 0.3, Qt.PenStyle.DashLine),
            (d.center + d.limit_star_star, COLORS["star_star"], 0.3, Qt.PenStyle.DashDotLine),
            (d.center - d.limit_star_star, COLORS["star_star"], 0.3, Qt.PenStyle.DashDotLine),
        ]
        for y, color, wmm, style in lines:
            plot.addItem(pg.PlotCurveItem([t_lo, t_hi], [y, y], pen=self._pen(color, wmm, style)))
        x_lo, x_hi = float(np.nanmin(d.x)), float(np.nanmax(d.x))
        band = 1.25 * d.limit_star
        y_lo = min(x_lo, d.center - band)
        y_hi = max(x_hi, d.center + band)
        pad = 0.04 * (y_hi - y_lo)
        plot.setXRange(t_lo, t_hi, padding=0)
        plot.setYRange(y_lo - pad, y_hi + pad, padding=0)
        self._render(pw, painter, target)

    def render_histogram(self, painter: QPainter, target: QRectF, d: RunPlotData) -> None:
        w_px, h_px = self._scene_size(target)
        pw = self._widget("hist", w_px, h_px)
        plot = pw.getPlotItem()
        plot.clear()
        u = SYMBOL[d.unit]
        self._label(plot, "left", "density", f"1/{u}")
        self._label(plot, "bottom", "x = TS − RS", u)
        h = d.hist
        plot.addItem(
            pg.PlotCurveItem(
                h.edges,
                h.density,
                stepMode="center",
                fillLevel=0.0,
                brush=pg.mkBrush(COLORS["hist_fill"]),
                pen=self._pen(COLORS["hist_edge"], 0.15),
            )
        )
        grid = np.linspace(h.lo, h.hi, 401)
        model = composition_pdf(grid - d.mean, d.ts_model, d.sigma_ts, d.rs_model, d.sigma_ref)
        norm = composition_pdf(grid - d.center, d.ts_model, d.sigma_max, d.rs_model, d.sigma_ref_max)
        plot.addItem(pg.PlotCurveItem(grid, model, pen=self._pen(COLORS["model"], 0.3)))
        plot.addItem(pg.PlotCurveItem(grid, norm, pen=self._pen(COLORS["norm"], 0.3, Qt.PenStyle.DashLine)))
        top = float(max(np.max(h.density) if h.density.size else 0.0, np.max(model), np.max(norm)))
        top = top * 1.08 if top > 0 else 1.0
        for xv, color, style in (
            (d.center - d.limit_star, COLORS["star"], Qt.PenStyle.DashLine),
            (d.center + d.limit_star, COLORS["star"], Qt.PenStyle.DashLine),
            (d.center - d.limit_star_star, COLORS["star_star"], Qt.PenStyle.DashDotLine),
            (d.center + d.limit_star_star, COLORS["star_star"], Qt.PenStyle.DashDotLine),
        ):
            plot.addItem(pg.PlotCurveItem([xv, xv], [0.0, top], pen=self._pen(color, 0.3, style)))
        plot.setXRange(h.lo, h.hi, padding=0)
        plot.setYRange(0.0, top, padding=0)
        self._render(pw, painter, target)

    def render_oc(self, painter: QPainter, target: QRectF, d: OCPlotData) -> None:
        """Solid: criterion (5) alone (closed form); dashed: (5) and (6) combined (Monte Carlo);
        the run's estimate a black vertical line, the limits of criterion (5) grey dotted ones."""
        w_px, h_px = self._scene_size(target)
        pw = self._widget("oc", w_px, h_px)
        plot = pw.getPlotItem()
        plot.clear()
        plot.setLabel("left", "probability of the verdict", **{"font-size": "10px", "color": "#000000"})
        plot.setLabel(
            "bottom", "true σ<sub>TS</sub> / σ<sub>max</sub>", **{"font-size": "10px", "color": "#000000"}
        )
        lo, hi = float(d.ratio[0]), float(d.ratio[-1])
        for xv in (d.good_limit_ratio, d.bad_limit_ratio):
            if lo < xv < hi:
                pen = self._pen(COLORS["oc_limit"], 0.2, Qt.PenStyle.DotLine)
                plot.addItem(pg.PlotCurveItem([xv, xv], [0.0, 1.0], pen=pen))
        for key in ("good", "undecided", "bad"):
            color = COLORS[f"oc_{key}"]
            plot.addItem(pg.PlotCurveItem(d.ratio, d.criterion5[key], pen=self._pen(color, 0.7)))
        for key in ("good", "undecided", "bad"):
            dashed = self._pen(COLORS[f"oc_{key}_mc"], 0.25, Qt.PenStyle.DashLine)
            plot.addItem(pg.PlotCurveItem(d.ratio, d.combined[key], pen=dashed))
        est = min(max(d.estimate, lo), hi)
        plot.addItem(pg.PlotCurveItem([est, est], [0.0, 1.0], pen=self._pen(COLORS["oc_estimate"], 0.3)))
        pad = 0.015 * (hi - lo)  # room for the first and the last tick label
        plot.setXRange(lo - pad, hi + pad, padding=0)
        plot.setYRange(-0.05, 1.05, padding=0)
        self._render(pw, painter, target)

    def render_overview(self, painter: QPainter, target: QRectF, d: OverviewPlotData) -> None:
        """σ̂_TS of every run (dots) with its one-sided upper bound (a whisker up to a cap), one colour
        per sensor, against σ_max (dashed: black when common, else each sensor's over its runs)."""
        w_px, h_px = self._scene_size(target)
        pw = self._widget("overview", w_px, h_px)
        plot = pw.getPlotItem()
        plot.clear()
        self._label(plot, "left", "σ<sub>TS</sub>: estimate, upper bound", SYMBOL[d.unit])
        plot.setLabel("bottom", "run", **{"font-size": "10px", "color": "#000000"})
        xs = overview_positions(d)
        ticks: list[tuple[float, str]] = []
        n_runs = sum(len(s.runs) for s in d.series)
        every = max(1, math.ceil(n_runs / MAX_RUN_LABELS))
        common = d.common_norm
        cap = 0.16
        ceiling = d.ceiling
        for s, x in zip(d.series, xs, strict=True):
            pen = self._pen(s.color, 0.35)
            ok = np.isfinite(s.upper)
            inside = ok & (s.upper <= ceiling)
            out = ok & ~inside
            if ok.any():
                wx = np.repeat(x[ok], 2)
                wy = np.column_stack((s.sigma_ts[ok], np.minimum(s.upper[ok], ceiling))).ravel()
                plot.addItem(pg.PlotCurveItem(wx, wy, pen=pen, connect="pairs"))
            if inside.any():
                cx = np.column_stack((x[inside] - cap, x[inside] + cap)).ravel()
                cy = np.repeat(s.upper[inside], 2)
                plot.addItem(pg.PlotCurveItem(cx, cy, pen=pen, connect="pairs"))
            if out.any():  # beyond the top: an arrow head at the edge (the caption gives the value)
                plot.addItem(
                    pg.ScatterPlotItem(
                        x[out],
                        np.full(int(out.sum()), ceiling * 0.985),
                        symbol="t1",
                        useCache=False,  # drawn as paths: vectors in the PDF, no pixmaps
                        size=self._size(2.2),
                        pen=pen,
                        brush=pg.mkBrush(s.color),
                    )
                )
            plot.addItem(
                pg.ScatterPlotItem(
                    x,
                    s.sigma_ts,
                    symbol="o",
                    useCache=False,
                    size=self._size(1.6),
                    pen=self._pen("#000000", 0.12),
                    brush=pg.mkBrush(s.color),
                )
            )
            if common is None:
                dashed = self._pen(s.color, 0.3, Qt.PenStyle.DashLine)
                plot.addItem(pg.PlotCurveItem([x[0] - 0.45, x[-1] + 0.45], [s.sigma_max] * 2, pen=dashed))
            ticks += [(float(xv), name) for xv, name in zip(x, s.runs, strict=True)]
        x_lo, x_hi = -0.6, float(xs[-1][-1]) + 0.6
        if common is not None:
            dashed = self._pen(COLORS["norm"], 0.3, Qt.PenStyle.DashLine)
            plot.addItem(pg.PlotCurveItem([x_lo, x_hi], [common, common], pen=dashed))
        plot.getAxis("bottom").setTicks([ticks[::every], []])
        plot.showGrid(x=False, y=True, alpha=0.18)
        plot.setXRange(x_lo, x_hi, padding=0)
        plot.setYRange(0.0, ceiling, padding=0)
        self._render(pw, painter, target)

    def _scene_size(self, target: QRectF) -> tuple[int, int]:
        px_per_mm_device = self.dpi / 25.4
        w_mm, h_mm = target.width() / px_per_mm_device, target.height() / px_per_mm_device
        return max(50, round(w_mm * SCENE_PX_PER_MM)), max(40, round(h_mm * SCENE_PX_PER_MM))

    @staticmethod
    def _render(pw: pg.PlotWidget, painter: QPainter, target: QRectF) -> None:
        plot = pw.getPlotItem()
        # A dry run first: the axes size their tick-label space while painting, so one paint into a
        # scratch image and a layout pass put the axis labels clear of the tick labels.
        scratch = QImage(max(1, pw.width()), max(1, pw.height()), QImage.Format.Format_ARGB32_Premultiplied)
        dry = QPainter(scratch)
        try:
            pw.scene().render(dry, QRectF(scratch.rect()), plot.sceneBoundingRect())
        finally:
            dry.end()
        plot.layout.activate()
        source = plot.sceneBoundingRect()
        painter.save()
        try:
            painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
            pw.scene().render(painter, target, source, Qt.AspectRatioMode.IgnoreAspectRatio)
        finally:
            painter.restore()
